"""clutch_twin."""
