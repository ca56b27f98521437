"""Where the laser is: the pose interface the engine asks for every scan.

The map-based detectors need the laser's pose in the reference map's frame at the scan's first
beam (``ScanContext.laser_in_map``), map-less evidence the pose in the odometry frame
(``laser_in_odom``). The engine asks a :class:`PoseProvider` for both::

    motion = provider.laser_in("map", stamp_ns)   # LaserMotion or None (unknown / too old)

Two implementations: :class:`FedPoses` here (from fed base_link poses with their twist, e.g. a
localiser's output or the simulator's estimate, and the LiDAR's mount), and a TF-backed one at
the ROS boundary (the map -> ... -> laser chain interpolated at the stamp). The core stays free
of I/O: a provider is plain values in, a :class:`LaserMotion` out.
"""

from __future__ import annotations

import math
from typing import Protocol, runtime_checkable

from ..types import Pose2D, Transform
from .map_consistency import LaserMotion

__all__ = ["FRAME_MAP", "FRAME_ODOM", "FedPoses", "PoseProvider", "mount_of"]

FRAME_MAP = "map"
FRAME_ODOM = "odom"


@runtime_checkable
class PoseProvider(Protocol):
    """The laser's pose in `frame` ("map" or "odom") at `stamp_ns` with its sweep velocity,
    or None when unknown (no pose yet, too old, no transform)."""

    def laser_in(self, frame: str, stamp_ns: int) -> LaserMotion | None: ...


def mount_of(laser_in_base: Transform) -> tuple[float, float, float]:
    """(x m, y m, yaw rad) of the LiDAR in base_link from T_base_link<-laser."""
    m = laser_in_base.matrix
    return float(m[0, 3]), float(m[1, 3]), math.atan2(m[1, 0], m[0, 0])


class FedPoses:
    """Latest fed base_link pose per frame, extrapolated to the scan's stamp with its twist.

    A pose older than `stale_s` at the asked stamp gives None (the map detectors then say "no
    pose"). `set_mount(T_base_link<-laser)` places the LiDAR on the base (identity until then).
    """

    def __init__(self, stale_s: float) -> None:
        self.stale_s = float(stale_s)
        self._mount = (0.0, 0.0, 0.0)
        self._latest: dict[str, tuple[int, float, float, float, float, float]] = {}

    def set_mount(self, laser_in_base: Transform | None) -> None:
        self._mount = (0.0, 0.0, 0.0) if laser_in_base is None else mount_of(laser_in_base)

    def feed(self, pose: Pose2D, v_mps: float = 0.0, w_rps: float = 0.0,
             frame: str = FRAME_MAP) -> None:
        """A pose of base_link in `frame` with its body twist (forward speed m/s, yaw rate
        rad/s). Feed in time order; the latest replaces the previous."""
        self._latest[frame] = (int(pose.stamp_ns), float(pose.x), float(pose.y),
                               float(pose.yaw), float(v_mps), float(w_rps))

    def reset(self) -> None:
        self._latest.clear()

    def laser_in(self, frame: str, stamp_ns: int) -> LaserMotion | None:
        p = self._latest.get(frame)
        if p is None:
            return None
        t0, x, y, yaw, v, w = p
        dt = (int(stamp_ns) - t0) * 1e-9
        if abs(dt) > self.stale_s:
            return None
        # constant-twist extrapolation to the scan's first beam
        x += v * math.cos(yaw) * dt
        y += v * math.sin(yaw) * dt
        yaw += w * dt
        mx, my, myaw = self._mount
        c, s = math.cos(yaw), math.sin(yaw)
        lx, ly = x + c * mx - s * my, y + s * mx + c * my
        # velocity of the laser's origin in base_link (rigid body), then in the laser frame
        vbx, vby = v - w * my, w * mx
        cm, sm = math.cos(myaw), math.sin(myaw)
        return LaserMotion(lx, ly, yaw + myaw, cm * vbx + sm * vby, -sm * vbx + cm * vby, w)
