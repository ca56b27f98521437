"""Tests of sentinel batch (sentinel_slam.fleet)."""
