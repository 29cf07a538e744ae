"""clutch_twin/bag."""
