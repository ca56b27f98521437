"""The odometry pose the map-less detectors need, from a stream's TF (bag or live).

The map-less detectors accumulate evidence in the odom frame, so each scan needs the laser's
pose there: the dynamic ``odom -> base_link`` transform (what robot_localization or a driver's
odometry publishes on /tf) with the base's twist from its last two samples, and the static
``base_link -> laser`` mount from /tf_static. This turns those TF messages into the engine's
odom-frame pose feed::

    feed = OdomFeed(engine)              # when a detector that runs needs the odom pose
    feed.on_tf(transforms, static=...)   # every /tf and /tf_static message, in bag order
    feed.set_laser_frame(scan.frame)     # before each scan (cheap when unchanged)

In a stream (:class:`~.stream.Stream`) `engine` is the stream's event face and `tf` the
stream's one transform buffer, which the stream fills before calling :meth:`on_tf`.

The mount is the static chain from the odometry's child frame to the scan's frame. Until the
scan's frame is known it is taken only when the base has a single static child: a base_link
carrying a laser and a camera must not place the laser where the camera is (that put the
laser 9 cm forward in the simulator's bags and made turning scans disagree with each other).

A scan without a recent odom transform (older than the detectors' pose staleness) is scored
without, and its detectors say "no odom pose".
"""

from __future__ import annotations

import math

from ..core.poses import FRAME_ODOM
from ..types import Pose2D, Transform
from .tf import TfBuffer

__all__ = ["OdomFeed"]

_TWIST_MAX_DT_NS = 1_000_000_000  # samples further apart give no twist


class OdomFeed:
    """Feeds `engine` the base's pose in the odom frame from TF messages (module docstring)."""

    def __init__(self, engine, odom_frame: str = FRAME_ODOM, tf: TfBuffer | None = None) -> None:
        self.engine = engine
        self.odom = odom_frame.lstrip("/")
        self._last: tuple[int, float, float, float] | None = None
        self._base: str | None = None
        self._laser: str | None = None
        # the mount's static chain; a buffer shared with the stream is filled by the stream
        self._owns_tf = tf is None
        self.tf = TfBuffer() if tf is None else tf
        self._children: dict[str, set[str]] = {}
        self._mounted = False
        self.poses = 0

    def set_laser_frame(self, frame: str) -> None:
        """The scans' frame (`header.frame_id`): the mount is base -> this frame."""
        frame = frame.lstrip("/")
        if frame and frame != self._laser:
            self._laser = frame
            self._mounted = False
            self._mount()

    def on_tf(self, transforms: list[tuple[int, Transform]], static: bool = False) -> None:
        for stamp, tr in transforms:
            parent, child = tr.target.lstrip("/"), tr.source.lstrip("/")
            if static:
                if self._owns_tf:
                    self.tf.add(tr, stamp, static=True)
                self._children.setdefault(parent, set()).add(child)
                self._mounted = False
                self._mount()
                continue
            if parent != self.odom or (self._base is not None and child != self._base):
                continue
            self._base = child
            self._mount()
            m = tr.matrix
            x, y = float(m[0, 3]), float(m[1, 3])
            yaw = math.atan2(float(m[1, 0]), float(m[0, 0]))
            v = w = 0.0
            last = self._last
            if last is not None and 0 < stamp - last[0] <= _TWIST_MAX_DT_NS:
                dt = (stamp - last[0]) * 1e-9
                dyaw = math.atan2(math.sin(yaw - last[3]), math.cos(yaw - last[3]))
                v = (math.cos(yaw) * (x - last[1]) + math.sin(yaw) * (y - last[2])) / dt
                w = dyaw / dt
            if last is not None and stamp < last[0]:
                continue  # out of order: keep the newest
            self._last = (int(stamp), x, y, yaw)
            self.engine.feed_pose(Pose2D(x, y, yaw, int(stamp)), v, w, FRAME_ODOM)
            self.poses += 1

    def _mount(self) -> None:
        if self._mounted or self._base is None:
            return
        laser = self._laser
        if laser is None:
            children = self._children.get(self._base, set())
            if len(children) != 1:
                return  # which child is the laser is not known yet
            laser = next(iter(children))
        tr = self.tf.static_lookup(self._base, laser)
        if tr is not None:
            self.engine.set_mount(tr)
            self._mounted = True
