"""The session map in one scan stream (``sentinel score``, ``live``, ``batch``; built by
:class:`~.stream.Stream`).

    layer = SessionLayer.create(engine, params, map_given=False)   # None when switched off
    feed = OdomFeed(layer or engine)     # the layer forwards the odometry poses to the engine
    ...
    verdicts = driver.feed(ScanEvent(scan))
    layer.after_scan(verdict)            # the scored scan joins the map (never before scoring)
    grid = layer.take_reflections()      # a changed reflections grid to publish, or None

Without a reference map the session map is the map detector's map. Its frame is the
odometry frame as the robot's own scans correct it: odometry drifts with the distance travelled
(a few centimetres and a fraction of a degree per metre), so a room seen again after a loop
would sit beside its first view. The map test refines every scan's pose on the map (as a
localiser does); the layer keeps that correction (`correction`, a rigid transform session
frame <- odom), places each keyframe at the refined pose, and gives the engine the odometry
pose corrected by it (the map-less detectors keep the raw odom pose). The correction is taken
only from a scan whose refinement matched at least `session_map.min_match_beams` returns, and
a scan whose refinement moved the pose by more than `max_step_m` / `max_step_rad` leaves it
unchanged (a wrong match is not followed). ``/sentinel/reflections`` is published in odom: the
session frame's grid resampled on odom's axes through the inverse correction. With a
reference map given the map detector keeps that map; the session map is kept in the reference
map's frame (the TF pose, not corrected) only for ``/sentinel/reflections``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, fields
from types import SimpleNamespace

import numpy as np

from ..core.beam_rays import beam_rays
from ..core.grid_map import GridMap, GridSegmentMap
from ..core.poses import FRAME_MAP, FRAME_ODOM
from ..core.session_map import SessionMap, SessionSnapshot
from ..types import Pose2D, Transform

__all__ = ["SessionLayer", "SessionSegmentMap", "reflections_in_odom"]


@dataclass(frozen=True, eq=False)
class SessionSegmentMap(GridSegmentMap):
    """The map detector's view of a session snapshot (the map-less detectors keep running
    beside it: it knows only what the robot has seen)."""

    from_session: bool = True
    # where the session map's walls can be: the tracked pose's drift since they were seen
    map_sigma_m: float = 0.0

    def matcher(self, detection):
        """The map test with the session map's own placement uncertainty in its tolerance."""
        from ..core.map_consistency import MapConsistency

        sigma = max(detection.map.map_sigma_m, self.map_sigma_m)
        d = dataclasses.replace(detection, map=dataclasses.replace(detection.map,
                                                                     map_sigma_m=sigma))
        return MapConsistency(d, self)


def _segment_map(grid: GridMap, map_sigma_m: float) -> SessionSegmentMap:
    sm = grid.to_segment_map()
    kw = {f.name: getattr(sm, f.name) for f in fields(sm)
          if f.init and f.name not in ("from_session", "map_sigma_m")}
    return SessionSegmentMap(**kw, map_sigma_m=map_sigma_m)


def _mat(x: float, y: float, yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, x], [s, c, y], [0.0, 0.0, 1.0]])


def reflections_in_odom(grid: GridMap, correction: np.ndarray) -> GridMap:
    """The session frame's grid resampled on odom's axes (nearest cell; -1 where it has no
    cell): a costmap's static layer places a grid by its origin's position only, so a rotated
    origin would draw it turned by the session's yaw correction."""
    inv = np.linalg.inv(correction)
    h, w, res = grid.height, grid.width, grid.resolution_m
    cx, cy = grid.to_map(np.array([0.0, w, 0.0, w]), np.array([0.0, 0.0, h, h]))
    ox = inv[0, 0] * cx + inv[0, 1] * cy + inv[0, 2]
    oy = inv[1, 0] * cx + inv[1, 1] * cy + inv[1, 2]
    x0, y0 = float(ox.min()), float(oy.min())
    nx = max(1, math.ceil((float(ox.max()) - x0) / res))
    ny = max(1, math.ceil((float(oy.max()) - y0) / res))
    xs = x0 + (np.arange(nx) + 0.5) * res
    ys = y0 + (np.arange(ny) + 0.5) * res
    gx, gy = np.meshgrid(xs, ys)
    sx = correction[0, 0] * gx + correction[0, 1] * gy + correction[0, 2]
    sy = correction[1, 0] * gx + correction[1, 1] * gy + correction[1, 2]
    col, row = grid.to_grid(sx, sy)
    col, row = np.floor(col).astype(np.intp), np.floor(row).astype(np.intp)
    inside = (col >= 0) & (col < w) & (row >= 0) & (row < h)
    data = np.full((ny, nx), -1, np.int8)
    data[inside] = grid.data[row[inside], col[inside]]
    return GridMap(data, res, (x0, y0, 0.0), FRAME_ODOM, grid.stamp_ns)


def _apply(t: np.ndarray, x: float, y: float, yaw: float) -> tuple[float, float, float]:
    """A 2D pose moved by the rigid transform `t` (3x3)."""
    m = t @ _mat(x, y, yaw)
    return float(m[0, 2]), float(m[1, 2]), float(math.atan2(m[1, 0], m[0, 0]))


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
        sp = params.session_map
        self._track = bool(sp.track_pose) and not self.map_given
        self._min_match = int(sp.min_match_beams)
        self._max_step = (float(sp.max_step_m), float(sp.max_step_rad))
        self._map_sigma_m = float(sp.map_sigma_m)
        self.correction = np.eye(3)   # session frame <- odom, the latest accepted
        self._fed = np.eye(3)         # the correction the engine's map-frame poses carry
        self.corrections = 0

    @classmethod
    def create(cls, engine, params, map_given: bool) -> SessionLayer | None:
        return cls(engine, params, map_given) if params.session_map.enabled else None

    # ------------------------------------------------------------------ the odometry feed

    def feed_pose(self, pose: Pose2D, v_mps: float = 0.0, w_rps: float = 0.0,
                  frame: str = FRAME_MAP) -> None:
        self.engine.feed_pose(pose, v_mps, w_rps, frame)
        if frame == FRAME_ODOM and not self.map_given:
            x, y, yaw = _apply(self._fed, pose.x, pose.y, pose.yaw)
            self.engine.feed_pose(Pose2D(x, y, yaw, pose.stamp_ns), v_mps, w_rps, FRAME_MAP)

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
        if self._track:
            est = self.engine.poses.laser_in(FRAME_MAP, stamp)  # what the map test started from
            if est is not None and est.is_finite():
                self._follow(verdict, est)
            # the laser where the session map has it: the odom pose, corrected
            odom = self.engine.poses.laser_in(FRAME_ODOM, stamp)
            if odom is not None and odom.is_finite():
                x, y, yaw = _apply(self.correction, odom.x, odom.y, odom.yaw)
                lm = dataclasses.replace(odom, x=x, y=y, yaw=yaw)
        r = np.asarray(scan.ranges)
        if r.ndim != 1 or r.size == 0:
            return None
        if self.session.travel_to(lm.x, lm.y):
            self.session.add_keyframe(self._rays(scan, r, lm), lm.x, lm.y)
        snap = self.session.refresh(stamp)
        if snap is None:
            return None
        if not self.map_given:
            self.engine.set_map(_segment_map(snap.occupancy, self._map_sigma_m))
            self.maps_set += 1
            # a new map starts a new matcher (no warm start): its estimates carry the
            # correction so far
            self._fed = self.correction.copy()
        refl = snap.reflections
        if self._track:
            refl = reflections_in_odom(refl, self.correction)
        last = self._published
        if last is None or last.data.shape != refl.data.shape \
                or not np.array_equal(last.data, refl.data):
            self._to_publish = refl
        return snap

    def _rays(self, scan, r: np.ndarray, lm):
        """A keyframe's valid beams in the session's frame (`lm` the laser there)."""
        lo, hi = (float(scan.range_min), float(scan.range_max)) \
            if not self._limits.override_range_limits else \
            (float(self._limits.r_min), float(self._limits.r_max))
        with np.errstate(invalid="ignore"):
            valid = np.isfinite(r) & (r > lo) & (r < hi)
        return beam_rays(SimpleNamespace(scan=scan, valid=valid, laser_in_odom=lm))

    def _follow(self, verdict, estimate) -> None:
        """Take the map test's refined pose of this scan as the new correction (module
        docstring for when)."""
        det = getattr(verdict, "detection", None) or {}
        res = getattr(det.get("map"), "detail", None)
        if res is None or getattr(res, "reason", "x") or res.n_inliers < self._min_match:
            return
        est, ref = _mat(estimate.x, estimate.y, estimate.yaw), _mat(*res.pose)
        # how far the refinement moved the laser, in the laser's own frame (a frame-level
        # rotation far from the origin is not a large move of the robot)
        move = np.linalg.inv(est) @ ref
        if math.hypot(move[0, 2], move[1, 2]) > self._max_step[0] \
                or abs(math.atan2(move[1, 0], move[0, 0])) > self._max_step[1]:
            return
        self.correction = ref @ np.linalg.inv(est) @ self._fed
        self.corrections += 1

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
        self.correction = np.eye(3)
        self._fed = np.eye(3)
        if not self.map_given and self.maps_set:
            self.engine.set_map(None)
