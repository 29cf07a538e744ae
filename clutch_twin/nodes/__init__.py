"""clutch_twin/nodes."""
