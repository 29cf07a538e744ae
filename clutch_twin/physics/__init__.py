"""clutch_twin/physics."""
