"""Map and pose inputs of the map detector for one scan stream (bag, live, in memory).

    aware = MapAware(engine, grid=load_map_file("map.yaml"))   # or map_topic="/map"
    aware.on_tf(transforms, static=False)      # every /tf and /tf_static message
    aware.on_map(grid)                         # every OccupancyGrid on the map topic
    aware.on_pose(pose, frame, child)          # with pose_topic: every pose message
    note = aware.before_scan(scan)             # before engine.feed_scan(scan); "" = map used

Pose of the scan, by one of two sources:

- TF (default): the chain map -> ... -> the scan's frame at the scan's stamp (``map -> odom ->
  base_link -> laser``). The robot's base is the first frame above the scan's frame reached by
  a dynamic edge (``base_link``): the detector gets the base's pose, the static mount base <-
  laser and the base's twist from its odometry edge (the last two samples). A scan whose stamp
  lies past the newest /tf sample by at most `max_gap_s` (odometry publishes at 20-50 Hz and
  arrives after the scan it brackets) gets the pose at that newest sample, which the detector
  moves on to the scan's stamp with the twist; beyond that, or without a chain, the scan is
  scored without the map and its reason says why.
- `pose_topic`: a localiser's pose of the base in the map (AMCL's PoseWithCovarianceStamped,
  or Odometry in the map frame), carried to the scan's stamp by the odometry TF (``odom ->
  base``) between pose updates; without odometry TF the latest pose is used for up to the
  detector's ``pose_stale_s``.

A newer map (a map topic republished by map_server or slam_toolbox) replaces the old one.
In a stream (:class:`~.stream.Stream`) `engine` is the stream's event face, so the map, the
mount and the pose reach the engine as its driver's events, and `tf` is the stream's one
transform buffer, which the stream fills (:meth:`on_tf` is then not called).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..core.grid_map import GridMap
from ..types import Pose2D, Scan, Transform
from .tf import TfBuffer, rigid_inverse

__all__ = ["REASON_NO_MAP", "REASON_NO_POSE", "MapAware", "MapAwareCounts"]

REASON_NO_MAP = "no map yet"
REASON_NO_POSE = "no map pose"
_TWIST_MAX_DT_NS = 1_000_000_000  # odometry samples further apart give no twist (deskew off)
_NAN_POSE = (math.nan, math.nan, math.nan)


@dataclass
class MapAwareCounts:
    """What the map inputs did over a run."""

    maps: int = 0
    scans_with_map: int = 0
    scans_without_pose: int = 0
    scans_without_map: int = 0

    def as_dict(self) -> dict[str, int]:
        return dict(self.__dict__)


def _yaw(m: np.ndarray) -> float:
    return math.atan2(float(m[1, 0]), float(m[0, 0]))


class MapAware:
    """Feeds an engine's map detector with a map and the scan's pose (module docstring)."""

    def __init__(self, engine, *, grid: GridMap | None = None, map_topic: str | None = None,
                 pose_topic: str | None = None, base_frame: str = "base_link",
                 odom_frame: str = "odom", max_gap_s: float = 0.1,
                 tf: TfBuffer | None = None) -> None:
        self.engine = engine
        self.map_topic = map_topic
        self.pose_topic = pose_topic
        self.base_frame = base_frame
        self.odom_frame = odom_frame
        self.max_gap_ns = int(max_gap_s * 1e9)
        self.tf = TfBuffer() if tf is None else tf
        self.counts = MapAwareCounts()
        self.grid: GridMap | None = None
        self._mount: tuple[str, str, bytes] | None = None   # (base, laser, mount bytes) set
        self._pose: tuple[int, np.ndarray, str] | None = None  # pose topic: stamp, T, base
        if grid is not None:
            self.on_map(grid)

    # ------------------------------------------------------------------ inputs

    def on_tf(self, transforms: list[tuple[int, Transform]], static: bool = False) -> None:
        for stamp, tr in transforms:
            self.tf.add(tr, stamp, static=static)

    def on_map(self, grid: GridMap) -> None:
        self.grid = grid
        self.counts.maps += 1
        self._mount = None  # set_map again at the next scan

    def on_pose(self, pose: Pose2D, frame: str, child: str | None = None) -> None:
        """A localiser's pose of `child` (default `base_frame`) in `frame` (the map's)."""
        if self.grid is not None and frame.lstrip("/") != self.grid.frame:
            return
        m = Transform.from_rpy((pose.x, pose.y, 0.0), (0.0, 0.0, pose.yaw)).matrix
        self._pose = (int(pose.stamp_ns), m, (child or self.base_frame).lstrip("/"))

    # ------------------------------------------------------------------ per scan

    def before_scan(self, scan: Scan) -> str:
        """Give the engine the map and the pose for `scan`; the reason when it has none."""
        eng = self.engine
        if self.grid is None:
            self.counts.scans_without_map += 1
            return REASON_NO_MAP
        laser = scan.frame.lstrip("/")
        stamp = int(scan.stamp_ns)
        got = self._pose_from_topic(laser, stamp) if self.pose_topic else \
            self._pose_from_tf(laser, stamp)
        if isinstance(got, str):
            self.counts.scans_without_pose += 1
            # a NaN pose makes the detector skip the map tests for this scan
            eng.feed_pose(Pose2D(*_NAN_POSE, stamp))
            return f"{REASON_NO_POSE}: {got}"
        base, mount, t_q, pose, v, w = got
        key = (base, laser, mount.matrix.tobytes())
        if self._mount != key:
            eng.set_map(self.grid.to_segment_map(), mount)
            self._mount = key
        eng.feed_pose(Pose2D(float(pose[0, 3]), float(pose[1, 3]), _yaw(pose), t_q), v, w)
        self.counts.scans_with_map += 1
        return ""

    def _base_of(self, laser: str) -> str | None:
        """The first frame above `laser` reached by a dynamic edge (the robot's base)."""
        f, seen = laser, {laser}
        while True:
            p = self.tf.parent(f)
            if p is None:
                return f if f != laser else None
            parent, static = p
            if not static or parent in seen:
                return f
            seen.add(parent)
            f = parent

    def _twist(self, base: str, t_q: int) -> tuple[float, float]:
        """Forward speed (m/s) and yaw rate (rad/s) of `base` from its odometry edge."""
        p = self.tf.parent(base)
        if p is None or p[1]:
            return 0.0, 0.0
        prev = self.tf.sample_before(base, t_q)
        if prev is None or t_q - prev > _TWIST_MAX_DT_NS:
            return 0.0, 0.0
        a = self.tf.lookup(p[0], base, prev)
        b = self.tf.lookup(p[0], base, t_q)
        if a is None or b is None:
            return 0.0, 0.0
        rel = rigid_inverse(a.matrix) @ b.matrix
        dt = (t_q - prev) * 1e-9
        return float(rel[0, 3]) / dt, _yaw(rel) / dt

    def _at_or_latest(self, target: str, source: str, stamp: int
                      ) -> tuple[Transform, int] | str:
        tr = self.tf.lookup(target, source, stamp)
        if tr is not None:
            return tr, stamp
        latest = self.tf.latest_ns(target, source)
        if latest is None:
            return f"no transform {target} -> {source}"
        if latest < stamp and stamp - latest <= self.max_gap_ns:
            tr = self.tf.lookup(target, source, latest)
            if tr is not None:
                return tr, latest
        return f"no transform {target} -> {source} at the scan's stamp"

    def _pose_from_tf(self, laser: str, stamp: int):
        assert self.grid is not None
        base = self._base_of(laser)
        if base is None:
            return f"no transform {self.grid.frame} -> {laser}"
        mount = self.tf.lookup(base, laser, stamp)
        if mount is None:
            return f"no transform {base} -> {laser}"
        got = self._at_or_latest(self.grid.frame, base, stamp)
        if isinstance(got, str):
            return got
        tr, t_q = got
        v, w = self._twist(base, t_q)
        return base, mount, t_q, tr.matrix, v, w

    def _pose_from_topic(self, laser: str, stamp: int):
        if self._pose is None:
            return f"no pose on {self.pose_topic} yet"
        t_k, pose_k, base = self._pose
        mount = self.tf.lookup(base, laser, stamp)
        if mount is None:
            if base != laser:
                return f"no transform {base} -> {laser}"
            mount = Transform.identity(base, laser)
        odom = self.odom_frame
        o_k = self.tf.lookup(odom, base, t_k)
        got = self._at_or_latest(odom, base, stamp) if o_k is not None else None
        if o_k is not None and not isinstance(got, tuple):
            o_k = None
        if o_k is None or got is None or isinstance(got, str):
            # no odometry TF: the latest pose as it is (the detector bounds its age)
            v, w = 0.0, 0.0
            return base, mount, t_k, pose_k, v, w
        o_q, t_q = got
        pose = pose_k @ rigid_inverse(o_k.matrix) @ o_q.matrix
        v, w = self._twist(base, t_q)
        return base, mount, t_q, pose, v, w
