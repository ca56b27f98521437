"""The per-beam reliability mask (issue 9): the in-scan detectors combined, one scan at a time.

    det = Detector(params)                      # params.detection.enabled
    det.set_map(SegmentMap(...), laser_in_base) # optional: map and ghost scores
    det.feed_pose(pose, v_mps, w_rps)           # optional: map-frame pose estimate of base_link
    det.on_comparison(comparison, paired_scan)  # per-beam cross, from the engine's R_cross step
    mask, detection = det.scan(scan, valid, problem)

A beam is unreliable when any enabled detector (``detection.mask.use_*``) flags it: the camera
contradicts it (inside its view), it is inconsistent with the reference map, it lies behind a
known wall, or (off by default) it is off its local median. Only valid returns are ever masked:
a beam without a return carries nothing to remove. The scores of :class:`~..types.Detection`
are computed for every enabled detector whether or not the mask uses it.

Poses: the latest fed pose, extrapolated to the scan's stamp with its twist (a pose older than
``map.pose_stale_s`` gives no map scores, reason "no pose"), composed with the laser's mount.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from ..params import Params
from ..types import Detection, Pose2D, Scan, Transform
from .beam_cross import REASON_NO_CROSS, BeamCrossHold
from .cross_modal import Comparison
from .geometric import effective_limits
from .ghost import ghost_flags, ghost_score
from .map_consistency import LaserMotion, MapConsistency, SegmentMap
from .sector import score_sectors

__all__ = ["Detector", "masked_ranges"]

REASON_NO_POSE = "no pose"
REASON_NO_MAP = "no map"


def masked_ranges(ranges: np.ndarray, mask: np.ndarray | None) -> np.ndarray:
    """`ranges` with the masked beams set to +inf; every other value bit-identical (the input
    itself when nothing is masked)."""
    if mask is None or not mask.any():
        return ranges
    out = np.array(ranges, copy=True)
    out[mask] = np.inf
    return out


def _join(*reasons: str) -> str:
    return "; ".join(r for r in reasons if r)


class Detector:
    """Sector, per-beam cross, map and ghost scores and the mask for one scan stream."""

    def __init__(self, params: Params) -> None:
        self.params = params
        d = params.detection
        self.hold = BeamCrossHold(d.beam_cross.hold_s)
        self._map: MapConsistency | None = None
        self._mount = (0.0, 0.0, 0.0)  # laser in base_link: x, y (m), yaw (rad)
        self._pose: tuple[int, float, float, float, float, float] | None = None
        self._poses: deque[tuple[int, tuple[float, float, float]]] = deque(maxlen=32)
        # per-beam flags of each detector for the last scan (diagnostics and analysis)
        self.last_flags: dict[str, np.ndarray] = {}

    # ------------------------------------------------------------------ inputs

    @property
    def has_map(self) -> bool:
        return self._map is not None

    def set_map(self, ref_map: SegmentMap | None, laser_in_base: Transform | None = None) -> None:
        """Use `ref_map` (map frame) from now on; `laser_in_base` is T_base_link<-laser (the
        LiDAR's mount; identity when None). None for the map switches the map scores off."""
        if laser_in_base is not None:
            m = laser_in_base.matrix
            self._mount = (float(m[0, 3]), float(m[1, 3]), math.atan2(m[1, 0], m[0, 0]))
        self._map = None if ref_map is None else MapConsistency(self.params.detection, ref_map)

    def feed_pose(self, pose: Pose2D, v_mps: float = 0.0, w_rps: float = 0.0) -> None:
        """A pose estimate of base_link in the map frame with its body twist (forward speed
        m/s, yaw rate rad/s), e.g. a localiser's output. Feed in time order."""
        self._pose = (int(pose.stamp_ns), float(pose.x), float(pose.y), float(pose.yaw),
                      float(v_mps), float(w_rps))

    def laser_motion(self, stamp_ns: int) -> LaserMotion | None:
        """The laser's pose and velocity at `stamp_ns` from the latest pose, or None."""
        p = self._pose
        if p is None:
            return None
        t0, x, y, yaw, v, w = p
        dt = (int(stamp_ns) - t0) * 1e-9
        if abs(dt) > self.params.detection.map.pose_stale_s:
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

    def on_comparison(self, comp: Comparison | str, paired: Scan, extrinsic: Transform) -> None:
        """The per-beam comparison the engine made for R_cross against `paired` with the
        extrinsic T_cam<-laser."""
        if not self.params.detection.beam_cross.enabled:
            return
        if isinstance(comp, str) or paired.ranges.ndim != 1:
            self.hold.reset()
            return
        x, y, yaw = self._pose_at(int(paired.stamp_ns))
        self.hold.update(comp, paired.ranges, int(paired.stamp_ns), yaw, extrinsic, (x, y))

    def _pose_at(self, stamp_ns: int) -> tuple[float, float, float]:
        for s, pose in reversed(self._poses):
            if s == stamp_ns:
                return pose
        return (math.nan, math.nan, math.nan)

    # ------------------------------------------------------------------ per scan

    def scan(self, scan: Scan, valid: np.ndarray, problem: str
             ) -> tuple[np.ndarray | None, Detection]:
        """The mask ((N,) bool, True = unreliable; None for a scan that cannot be interpreted)
        and the scores of `scan` (`valid` its geometric mask, `problem` its geometric reason)."""
        d = self.params.detection
        if problem:
            return None, Detection(reason=problem)
        stamp = int(scan.stamp_ns)
        ranges = scan.ranges
        n = int(ranges.shape[0])
        inc = float(scan.angle_increment)
        reasons: list[str] = []
        mask = np.zeros(n, dtype=bool)
        kw: dict[str, object] = {}
        flags: dict[str, np.ndarray] = {}
        self.last_flags = flags
        if d.sector.enabled:
            lim = effective_limits(scan, self.params.geometric)
            sec = score_sectors(ranges, valid, inc, lim, d, self.params.geometric)
            kw.update(sector=sec.score, sectors=sec.sectors)
            flags["local"] = sec.inconsistent
            if d.mask.use_local:
                mask |= sec.inconsistent
        motion = self.laser_motion(stamp)
        xyyaw = (motion.x, motion.y, motion.yaw) if motion is not None else (math.nan,) * 3
        self._poses.append((stamp, xyyaw))
        if d.beam_cross.enabled:
            held = self.hold.lookup(stamp, n, xyyaw[2], inc, xyyaw[:2])
            if held is None:
                reasons.append(REASON_NO_CROSS)
            else:
                dis = held.disagree(ranges, valid, self.params.cross_modal.agree_threshold,
                                    float(scan.angle_min), inc)
                flags["cross"] = dis
                n_dis = int(np.count_nonzero(dis))
                kw.update(beam_cross=1.0 - n_dis / n,
                          n_cross_compared=int(np.count_nonzero(held.covered & valid)),
                          n_cross_disagree=n_dis)
                if d.mask.use_cross:
                    mask |= dis
        if self._map is not None and (d.map.enabled or d.ghost.enabled):
            if motion is None:
                reasons.append(REASON_NO_POSE)
            else:
                res = self._map.check(ranges, valid, float(scan.angle_min), inc,
                                      float(scan.time_increment),
                                      effective_limits(scan, self.params.geometric), motion,
                                      stamp)
                if res.reason:
                    reasons.append(res.reason)
                if d.map.enabled:
                    n_inc = int(np.count_nonzero(res.inconsistent))
                    n_mis = int(np.count_nonzero(res.missing))
                    kw.update(map=1.0 - (n_inc + n_mis) / n, n_map_inconsistent=n_inc,
                              n_map_missing=n_mis)
                    flags["map"] = res.inconsistent
                    if d.mask.use_map:
                        mask |= res.inconsistent
                if d.ghost.enabled:
                    g = ghost_flags(res)
                    flags["ghost"] = g
                    kw.update(ghost=ghost_score(g), n_ghost=int(np.count_nonzero(g)))
                    if d.mask.use_ghost:
                        mask |= g
        elif d.map.enabled or d.ghost.enabled:
            reasons.append(REASON_NO_MAP)
        mask &= valid
        flags["mask"] = mask
        n_masked = int(np.count_nonzero(mask))
        kw.update(mask=1.0 - n_masked / n, n_masked=n_masked)
        return mask, Detection(reason=_join(*reasons), **kw)  # type: ignore[arg-type]
