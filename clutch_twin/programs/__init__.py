"""clutch_twin/programs."""
