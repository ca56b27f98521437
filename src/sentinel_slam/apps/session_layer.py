"""The session map in one scan stream (``sentinel score``, ``live``, ``batch``).

    layer = SessionLayer.create(engine, params, map_given=False)   # None when switched off
    feed = OdomFeed(layer or engine)     # the layer forwards the odometry poses to the engine
    ...
    verdicts = driver.feed(ScanEvent(scan))
    layer.after_scan(verdict)            # the scored scan joins the map (never before scoring)
    grid = layer.take_reflections()      # a changed reflections grid to publish, or None

Without a reference map the session map is the map detector's map, in the odometry frame:
the layer forwards each odometry pose to the engine both as the odom pose (the map-less
detectors) and as the pose in the map's frame (the map's frame is odom), and hands the engine
every new snapshot. The map test's pose refinement then follows the odometry's drift on the
robot's own map. With a reference map given the map detector keeps that map; the session map
is kept in the reference map's frame (the TF pose) only for ``/sentinel/reflections``.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from types import SimpleNamespace

import numpy as np

from ..core.grid_map import GridMap, GridSegmentMap
from ..core.odom_grid import beam_rays
from ..core.poses import FRAME_MAP, FRAME_ODOM
from ..core.session_map import SessionMap, SessionSnapshot
from ..types import Pose2D, Transform

__all__ = ["SessionLayer", "SessionSegmentMap", "session_params"]


@dataclass(frozen=True, eq=False)
class SessionSegmentMap(GridSegmentMap):
    """The map detector's view of a session snapshot (the map-less detectors keep running
    beside it: it knows only what the robot has seen)."""

    from_session: bool = True


def _segment_map(grid: GridMap) -> SessionSegmentMap:
    sm = grid.to_segment_map()
    kw = {f.name: getattr(sm, f.name) for f in fields(sm) if f.init and f.name != "from_session"}
    return SessionSegmentMap(**kw)


def session_params(params, map_given: bool):
    """`params` with what the session map needs switched on: the map detector is built only
    under the detection master switch, as a reference map does (``score --map``)."""
    if params.session_map.enabled and not map_given and not params.detection.enabled:
        return params.with_values({"detection.enabled": True})
    return params


class SessionLayer:
    """A :class:`~sentinel_slam.core.session_map.SessionMap` fed from one engine's scans
    (module docstring). Duck-types the engine's ``feed_pose`` / ``set_mount`` for the
    odometry feed."""

    def __init__(self, engine, params, map_given: bool) -> None:
        self.engine = engine
        self.map_given = bool(map_given)
        self.frame = FRAME_MAP if map_given else FRAME_ODOM
        self.session = SessionMap(params.session_map, params.detection.reflections,
                                  frame=self.frame)
        self._limits = params.geometric
        self._to_publish: GridMap | None = None
        self._published: GridMap | None = None
        self.maps_set = 0

    @classmethod
    def create(cls, engine, params, map_given: bool) -> SessionLayer | None:
        return cls(engine, params, map_given) if params.session_map.enabled else None

    # ------------------------------------------------------------------ the odometry feed

    def feed_pose(self, pose: Pose2D, v_mps: float = 0.0, w_rps: float = 0.0,
                  frame: str = FRAME_MAP) -> None:
        self.engine.feed_pose(pose, v_mps, w_rps, frame)
        if frame == FRAME_ODOM and not self.map_given:
            self.engine.feed_pose(pose, v_mps, w_rps, FRAME_MAP)

    def set_mount(self, laser_in_base: Transform | None) -> None:
        self.engine.set_mount(laser_in_base)

    # ------------------------------------------------------------------ per scan

    def after_scan(self, verdict) -> SessionSnapshot | None:
        """Add a scored scan (a verdict of kind SCAN) to the session; the new snapshot when
        it made one."""
        scan = getattr(verdict, "scan", None)
        if scan is None:
            return None
        stamp = int(scan.stamp_ns)
        lm = self.engine.poses.laser_in(self.frame, stamp)
        if lm is None or not lm.is_finite():
            return None
        r = np.asarray(scan.ranges)
        if r.ndim != 1 or r.size == 0:
            return None
        lo, hi = (float(scan.range_min), float(scan.range_max)) \
            if not self._limits.override_range_limits else \
            (float(self._limits.r_min), float(self._limits.r_max))
        with np.errstate(invalid="ignore"):
            valid = np.isfinite(r) & (r > lo) & (r < hi)
        rays = beam_rays(SimpleNamespace(scan=scan, valid=valid, laser_in_odom=lm))
        if rays is None:
            return None
        self.session.observe(rays, lm.x, lm.y)
        snap = self.session.refresh(stamp)
        if snap is None:
            return None
        if not self.map_given:
            self.engine.set_map(_segment_map(snap.occupancy))
            self.maps_set += 1
        last = self._published
        if last is None or last.data.shape != snap.reflections.data.shape \
                or last.origin != snap.reflections.origin \
                or not np.array_equal(last.data, snap.reflections.data):
            self._to_publish = snap.reflections
        return snap

    def take_reflections(self) -> GridMap | None:
        """The reflections grid when it changed since the last one taken (at most one per
        refresh), else None."""
        g, self._to_publish = self._to_publish, None
        if g is not None:
            self._published = g
        return g

    def reset(self) -> None:
        """Forget the session (a clock jump): the map detector loses the session's map."""
        self.session.reset()
        if not self.map_given and self.maps_set:
            self.engine.set_map(None)
