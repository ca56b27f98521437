"""Where the laser is: the pose interface the engine asks for every scan.

The map-based detectors need the laser's pose in the reference map's frame at the scan's first
beam (``ScanContext.laser_in_map``), map-less evidence the pose in the odometry frame
(``laser_in_odom``). The engine asks a :class:`PoseProvider` for both::

    motion = provider.laser_in("map", stamp_ns)   # LaserMotion or None (unknown / too old)

Two implementations: :class:`FedPoses` here (from fed base_link poses with their twist, e.g. a
localiser's output or the simulator's estimate, and the LiDAR's mount), and a TF-backed one at
the ROS boundary (the map -> ... -> laser chain interpolated at the stamp). The core stays free
of I/O: a provider is plain values in, a :class:`LaserMotion` out.

The sweep. A spinning scanner fires its beams over the whole scan period (0.1 s at 10 Hz, 1 s
at 1 Hz); a robot turning during it places the last beams where the first beam's twist does
not (a turn that starts mid-sweep at 1 Hz: degrees off). Asked with the sweep's end
(``laser_in(frame, stamp_ns, end_ns)``), :class:`FedPoses` interpolates the fed poses that
bracket the sweep when it holds them: the pose at the first beam, the chord's constant twist
from it to the pose at the last beam, and the poses in between as knots each beam's pose is
interpolated from (:attr:`LaserMotion.knots`, ``deskew == "interpolated"``). Without a fed pose
at or after the sweep's end (live before it arrives, a stalled odometry) but with one inside
the sweep, it interpolates up to the latest pose and extrapolates only the rest of the sweep
with that pose's twist (:data:`DESKEW_PARTIAL`): a live node that does not wait for the next
odometry message still follows a turn that started mid-sweep, off by what the robot does in
less than one odometry period. With no pose inside the sweep, or samples further apart than
`max_gap_s`, it extrapolates the latest pose with its own twist, as before
(``deskew == "extrapolated"``).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections import deque
from typing import Protocol, runtime_checkable

import numpy as np

from ..types import Pose2D, Transform
from .map_consistency import (
    DESKEW_EXTRAPOLATED,
    DESKEW_INTERPOLATED,
    DESKEW_PARTIAL,
    LaserMotion,
    SweepKnots,
)

__all__ = ["FRAME_MAP", "FRAME_ODOM", "HISTORY_SAMPLES", "FedPoses", "PoseProvider", "mount_of"]

FRAME_MAP = "map"
FRAME_ODOM = "odom"


@runtime_checkable
class PoseProvider(Protocol):
    """The laser's pose in `frame` ("map" or "odom") at `stamp_ns` with its sweep velocity,
    or None when unknown (no pose yet, too old, no transform). `end_ns`, when given, is the
    sweep's last beam: a provider may describe the motion over the whole sweep."""

    def laser_in(self, frame: str, stamp_ns: int, end_ns: int | None = None
                 ) -> LaserMotion | None: ...


def mount_of(laser_in_base: Transform) -> tuple[float, float, float]:
    """(x m, y m, yaw rad) of the LiDAR in base_link from T_base_link<-laser."""
    m = laser_in_base.matrix
    return float(m[0, 3]), float(m[1, 3]), math.atan2(m[1, 0], m[0, 0])


# Fed poses kept per frame: a 1 s sweep of a 100 Hz odometry, the wait after it and margin.
HISTORY_SAMPLES = 256

_Sample = tuple[int, float, float, float, float, float]  # stamp ns, x, y, yaw, v, w


class FedPoses:
    """The fed base_link poses per frame, at a scan's stamp and over its sweep.

    `laser_in(frame, stamp, end)` interpolates the poses that bracket the sweep [stamp, end]
    when every gap between them is at most `max_gap_s` (module docstring), else extrapolates
    the pose nearest `stamp` (the latest fed, unless the scan waited for later ones) to `stamp`
    with its twist. A pose further than `stale_s` from the asked stamp gives None (the map
    detectors then say "no pose"). `set_mount(T_base_link<-laser)`
    places the LiDAR on the base (identity until then).
    """

    def __init__(self, stale_s: float, max_gap_s: float = 1.0) -> None:
        self.stale_s = float(stale_s)
        self.max_gap_ns = round(float(max_gap_s) * 1e9)
        self._mount = (0.0, 0.0, 0.0)
        self._history: dict[str, deque[_Sample]] = {}

    def set_mount(self, laser_in_base: Transform | None) -> None:
        self._mount = (0.0, 0.0, 0.0) if laser_in_base is None else mount_of(laser_in_base)

    def feed(self, pose: Pose2D, v_mps: float = 0.0, w_rps: float = 0.0,
             frame: str = FRAME_MAP) -> None:
        """A pose of base_link in `frame` with its body twist (forward speed m/s, yaw rate
        rad/s). Feed in time order; one stamped before the latest starts the frame's history
        again (a clock jump back)."""
        h = self._history.get(frame)
        if h is None:
            h = self._history[frame] = deque(maxlen=HISTORY_SAMPLES)
        stamp = int(pose.stamp_ns)
        if h and stamp < h[-1][0]:
            h.clear()
        h.append((stamp, float(pose.x), float(pose.y), float(pose.yaw), float(v_mps),
                  float(w_rps)))

    def reset(self) -> None:
        self._history.clear()

    def newest_ns(self, frame: str) -> int | None:
        """The stamp of the latest pose fed in `frame` (None: none yet)."""
        h = self._history.get(frame)
        return h[-1][0] if h else None

    def laser_in(self, frame: str, stamp_ns: int, end_ns: int | None = None
                 ) -> LaserMotion | None:
        h = self._history.get(frame)
        if not h:
            return None
        if end_ns is not None and int(end_ns) > int(stamp_ns):
            t0, t1, newest = int(stamp_ns), int(end_ns), h[-1]
            got = None
            if newest[0] >= t1:
                got = self._over_sweep(h, t0, t1)
            elif newest[0] > t0 and t1 - newest[0] <= self.max_gap_ns:
                got = self._over_sweep([*h, _extrapolate(newest, t1)], t0, t1)
                if got is not None:
                    got = dataclasses.replace(got, deskew=DESKEW_PARTIAL)
            if got is not None:
                return got
        t0, x, y, yaw, v, w = self._nearest(h, int(stamp_ns))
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
        return LaserMotion(lx, ly, yaw + myaw, cm * vbx + sm * vby, -sm * vbx + cm * vby, w,
                           deskew=DESKEW_EXTRAPOLATED)

    @staticmethod
    def _nearest(h: deque[_Sample], stamp_ns: int) -> _Sample:
        """The sample nearest `stamp_ns` of the latest at or before it and the first after it
        (the earlier on a tie): the latest of all unless later poses arrived before the scan
        was scored (it waited for them)."""
        after = None
        for smp in reversed(h):
            if smp[0] <= stamp_ns:
                if after is not None and after[0] - stamp_ns < stamp_ns - smp[0]:
                    return after
                return smp
            after = smp
        return h[0]

    def _over_sweep(self, h: deque[_Sample], t0: int, t1: int) -> LaserMotion | None:
        """The laser's motion over [t0, t1] from the samples bracketing it, or None when no
        sample is at or before t0 or two consecutive ones are more than max_gap_s apart."""
        inside: list[_Sample] = []
        before = None
        for smp in reversed(h):  # newest first: a sweep's samples are the last few
            if smp[0] <= t0:
                before = smp
                break
            inside.append(smp)
        if before is None:
            return None
        inside.reverse()
        # up to the first sample at or after the sweep's end (a held scan sees later ones)
        last = next(i for i, smp in enumerate(inside) if smp[0] >= t1)
        del inside[last + 1:]
        stamps = [before[0]] + [smp[0] for smp in inside]
        if max(b - a for a, b in itertools.pairwise(stamps)) > self.max_gap_ns:
            return None
        # unwrapped yaw along the samples, so a turn through +-pi interpolates the short way
        chain = [before, *inside]
        yaw_u = [before[3]]
        for smp in inside:
            yaw_u.append(yaw_u[-1] + math.remainder(smp[3] - yaw_u[-1], math.tau))
        st = np.asarray(stamps, np.float64)
        bx = np.asarray([smp[1] for smp in chain])
        by = np.asarray([smp[2] for smp in chain])
        byaw = np.asarray(yaw_u)
        # knots: the first beam, the samples strictly inside the sweep, the last beam
        mid = (st > t0) & (st < t1)
        kt = np.concatenate(([float(t0)], st[mid], [float(t1)]))
        kx, ky, kyaw = (np.interp(kt, st, a) for a in (bx, by, byaw))
        mx, my, myaw = self._mount
        c, s = np.cos(kyaw), np.sin(kyaw)
        lx, ly, lyaw = kx + c * mx - s * my, ky + s * mx + c * my, kyaw + myaw
        # the chord's constant twist (laser frame) lands on the last beam's pose exactly under
        # the sweep's motion model (the position advances along the mid-sweep heading)
        span_s = (t1 - t0) * 1e-9
        dyaw = float(lyaw[-1] - lyaw[0])
        dx, dy = float(lx[-1] - lx[0]), float(ly[-1] - ly[0])
        head = float(lyaw[0]) + 0.5 * dyaw
        ch, sh = math.cos(head), math.sin(head)
        rel_s = (kt - float(t0)) * 1e-9
        for a in (rel_s, kx, ky, kyaw):
            a.flags.writeable = False
        knots = SweepKnots(rel_s, kx, ky, kyaw, (mx, my, myaw))
        return LaserMotion(float(lx[0]), float(ly[0]), float(lyaw[0]),
                           (ch * dx + sh * dy) / span_s, (-sh * dx + ch * dy) / span_s,
                           dyaw / span_s, knots=knots, deskew=DESKEW_INTERPOLATED)


def _extrapolate(smp: _Sample, t_ns: int) -> _Sample:
    """`smp` carried to `t_ns` with its own twist (constant, as the extrapolation to a first
    beam): the stand-in for the pose not yet fed at a sweep's end."""
    t, x, y, yaw, v, w = smp
    dt = (t_ns - t) * 1e-9
    return (t_ns, x + v * math.cos(yaw) * dt, y + v * math.sin(yaw) * dt, yaw + w * dt, v, w)
