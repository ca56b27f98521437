"""The session map layer of a scan stream; it lives beside the stream it belongs to, in
:mod:`sentinel_slam.ros.session_layer` (kept importable from here)."""

from ..ros.session_layer import SessionLayer, SessionSegmentMap, reflections_in_odom

__all__ = ["SessionLayer", "SessionSegmentMap", "reflections_in_odom"]
