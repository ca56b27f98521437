"""Tests of sentinel batch (sentinel_slam.apps.fleet)."""
