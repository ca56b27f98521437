"""Downstream evaluation: localisation and map quality for raw, gated and
odometry-only input, against the simulator's ground truth."""
