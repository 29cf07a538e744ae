"""clutch_twin/bench."""
