"""Per-beam cross-modal agreement: the R_cross comparison kept beam by beam.

R_cross counts how many of the comparable beams agree with the depth camera. The
comparison itself is per beam (`CrossModalScorer.compare`, the very projection and window
median R_cross uses; the engine derives R_cross from it with `comparison_result`, so it
compares once), so it also says *which* beams the camera contradicts: a beam disagrees
when it is comparable and |z_lidar - d_cam| >= agree_threshold (0.3 m, the paper's threshold).
Only beams inside the camera's view can be judged; the others are "not covered".

Timing. R_cross is computed when a depth frame arrives, against the nearest scan already fed,
so the verdict of that scan is already out. What is held for the following scans (at most
``hold_s``) is therefore not that scan's agreement, which says where *that* scan was wrong
(foil scatters differently in every sweep), but what the camera saw along each beam: the range
r_cam at which the beam's line meets the camera's surface. A later scan's beam i is then judged
on its own range against r_cam of the beam that looked the same way: i + round(dyaw /
angle_increment) when the laser's yaw changed by dyaw in between (known when poses are fed; 0
otherwise). The translation in between (2 cm at 0.2 m/s) only widens the parallax zones.

Parallax. The camera sits a few centimetres from the laser, so near an occlusion edge the
beam's point and the pixel it projects to can lie on different surfaces (the far wall beside
an obstacle is hidden from the camera, or the window straddles the edge). Beams inside such a
zone (:func:`parallax_zone`, its width from the baseline and the two ranges) are not judged.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from ...paramfields import param
from ...types import Scan, Transform
from .. import kernels
from ..cross_modal import Comparison
from .base import REASON_NO_MAP, DetectorResult, ScanContext

if TYPE_CHECKING:
    from ...params import Params

__all__ = ["BeamCross", "BeamCrossDetector", "BeamCrossHold", "BeamCrossParams", "parallax_zone"]


@dataclass(frozen=True)
class BeamCrossParams:
    """Per-beam cross-modal agreement: the R_cross comparison kept per beam."""

    enabled: bool = param(True, source="paper eq. 4, kept per beam",
                          doc="run the per-beam cross-modal detector (needs a depth camera)")
    without_map: bool = param(False, source="false = paper: without a map, R_cross per scan only",
                              doc="also run without a reference map (false: only when --map "
                                  "gives one)")
    mask: bool = param(True, source="the camera sees what the laser misses",
                       doc="the beams the camera contradicts join the mask")
    hold_s: float = param(0.25, "s", "2.5 scan periods at 10 Hz (depth used at 5 Hz)",
                          lo=0.0, lo_open=True,
                          doc="the last per-beam comparison applies to later scans for this long "
                              "(shifted by the yaw change when poses are fed)")

REASON_NO_CROSS = "no per-beam cross"


@dataclass(frozen=True, eq=False)
class BeamCross:
    """What the held depth frame says along each beam of a later scan: `r_cam` the range (m)
    at which the camera saw a surface along the beam (NaN: not covered), `dz` the beam's
    optical-axis depth per metre of range (z = r dz + tz)."""

    r_cam: np.ndarray
    dz: np.ndarray
    baseline: tuple[float, float] = (0.0, 0.0)  # camera origin in the laser plane (m)
    moved_m: float = 0.0                        # laser translation since the comparison

    @property
    def covered(self) -> np.ndarray:
        return np.isfinite(self.r_cam)

    def disagree(self, ranges: np.ndarray, valid: np.ndarray, threshold_m: float,
                 angle_min: float, angle_increment: float) -> np.ndarray:
        """(N,) bool: valid beams whose range the camera contradicts: |z_lidar - d_cam| =
        |r - r_cam| |dz| >= threshold_m (the R_cross rule, in the camera's depth units),
        except inside a parallax zone (:func:`parallax_zone`), where the two sensors need not
        see the same surface."""
        with np.errstate(invalid="ignore"):
            err = np.abs(ranges - self.r_cam) * np.abs(self.dz)
            out = valid & (err >= threshold_m)  # NaN (not covered) compares False
        if out.any():
            out &= ~parallax_zone(ranges, valid, threshold_m, self.baseline, self.moved_m,
                                  angle_min, angle_increment)
        return out


def parallax_zone(ranges: np.ndarray, valid: np.ndarray, jump_m: float,
                  baseline: tuple[float, float], moved_m: float, angle_min: float,
                  angle_increment: float) -> np.ndarray:
    """(N,) bool: beams near an occlusion edge of the scan that the camera sees elsewhere.

    Two viewpoints a distance b apart (perpendicular to the line of sight) see an occlusion
    edge between a near surface at r_n and a far one at r_f at bearings up to
    b (1 / r_n - 1 / r_f) apart, so near an edge the beam and the pixel it projects to can
    look at different surfaces. b = the camera's offset from the laser across the beam, plus
    the laser's translation since the depth frame was compared (`moved_m`). An edge is a jump
    of more than `jump_m` between neighbouring valid beams.
    """
    n = ranges.shape[0]
    zone = np.zeros(n, dtype=bool)
    if n < 2 or angle_increment == 0.0:
        return zone
    r = ranges.astype(np.float64)
    both = valid[:-1] & valid[1:]
    with np.errstate(invalid="ignore"):
        k = np.flatnonzero(both & (np.abs(r[1:] - r[:-1]) > jump_m))
    if k.size == 0:
        return zone
    near = np.minimum(r[k], r[k + 1])
    far = np.maximum(r[k], r[k + 1])
    theta = angle_min + (k + 0.5) * angle_increment
    bx, by = baseline
    b = np.abs(bx * np.sin(theta) - by * np.cos(theta)) + moved_m
    w = np.ceil(b * (1.0 / near - 1.0 / far) / abs(angle_increment)).astype(np.intp) + 1
    lo = np.clip(k + 1 - w, 0, n)
    hi = np.clip(k + 1 + w, 0, n)
    mark = np.zeros(n + 1, dtype=np.int32)
    np.add.at(mark, lo, 1)
    np.add.at(mark, hi, -1)
    return np.cumsum(mark[:-1]) > 0


def _shift(a: np.ndarray, k: int, wrap: bool, fill: float) -> np.ndarray:
    """out[i] = a[i + k] (wrapping for a full-circle scan, `fill` beyond the ends otherwise)."""
    if k == 0:
        return a
    if wrap:
        k %= a.shape[0]
        return np.concatenate([a[k:], a[:k]])  # np.roll(a, -k), without its overhead
    out = np.full_like(a, fill)
    n = a.shape[0]
    if abs(k) < n:
        if k > 0:
            out[:n - k] = a[k:]
        else:
            out[-k:] = a[:n + k]
    return out


class BeamCrossHold:
    """The camera's view along the beams of the last compared scan, with its stamp and yaw."""

    def __init__(self, hold_s: float) -> None:
        self.hold_ns = round(hold_s * 1e9)
        self._held: tuple[int, int, float, np.ndarray, np.ndarray] | None = None
        self._baseline = (0.0, 0.0)
        self._xy = (math.nan, math.nan)

    def reset(self) -> None:
        self._held = None

    def update(self, comp: Comparison, ranges: np.ndarray, stamp_ns: int, yaw: float,
               extrinsic: Transform, xy: tuple[float, float] = (math.nan, math.nan)) -> None:
        """Hold `comp`, made against a scan with `ranges` stamped `stamp_ns` (laser pose `xy`,
        `yaw` in the map frame, NaN if unknown) with `extrinsic` T_cam<-laser. Each compared
        beam j with range d_j projected to optical depth z_j = d_j dz_j + tz, so dz_j =
        (z_j - tz) / d_j, and the camera's surface lies at range (d_cam_j - tz) / dz_j
        along it."""
        tz = float(extrinsic.translation[2])
        cam = -extrinsic.rotation.T @ extrinsic.translation   # camera origin, laser frame
        self._baseline = (float(cam[0]), float(cam[1]))
        self._xy = (float(xy[0]), float(xy[1]))
        n = int(ranges.shape[0])
        r_cam = np.full(n, np.nan)
        dz = np.zeros(n)
        if comp.beam.size:
            d = ranges[comp.beam].astype(np.float64)
            dzj = (comp.z - tz) / d
            dz[comp.beam] = dzj
            r_cam[comp.beam] = (comp.d_cam - tz) / dzj
        self._held = (int(stamp_ns), n, float(yaw), r_cam, dz)

    def lookup(self, stamp_ns: int, n_beams: int, yaw: float, angle_increment: float,
               xy: tuple[float, float] = (math.nan, math.nan)) -> BeamCross | None:
        """The held view shifted onto a scan stamped `stamp_ns` (laser pose `xy`, `yaw`, NaN
        if unknown), or None when there is none, it is older than hold_s or has another
        size."""
        h = self._held
        if h is None:
            return None
        t0, n0, yaw0, r_cam, dz = h
        if n0 != n_beams or abs(int(stamp_ns) - t0) > self.hold_ns:
            return None
        k = 0
        if math.isfinite(yaw) and math.isfinite(yaw0) and angle_increment != 0.0:
            dyaw = math.remainder(yaw - yaw0, 2.0 * math.pi)
            k = round(dyaw / angle_increment)
        wrap = abs(n_beams * angle_increment) >= 2.0 * math.pi - 1.5 * abs(angle_increment)
        moved = math.hypot(xy[0] - self._xy[0], xy[1] - self._xy[1])
        if not math.isfinite(moved):
            moved = 0.0
        return BeamCross(_shift(r_cam, k, wrap, math.nan), _shift(dz, k, wrap, 0.0),
                         self._baseline, moved)


_NO_POSE = (math.nan, math.nan, math.nan)


class BeamCrossDetector:
    """Per-beam cross-modal agreement as a detector: flags = the valid beams the held depth
    view contradicts; score = 1 - their share of the scan's beams. Needs the engine's depth
    comparison (the `on_comparison` hook); without one held, reason "no per-beam cross"."""

    name = "beam_cross"
    parameters = BeamCrossParams  # detection.beam_cross
    finding = "contradicted by the depth camera"  # what its flags mean, in summaries
    finding_short = "camera"
    needs = ("camera",)
    label = "per-beam cross"  # in reports
    columns = ("n_cross_compared", "n_cross_disagree")
    column_docs: ClassVar[dict[str, str]] = {
        "beam_cross": "1 - share of the beams the depth camera contradicts",
        "n_cross_compared": "beams compared with the held depth view",
        "n_cross_disagree": "compared beams the depth view contradicts (flagged)",
    }

    def __init__(self, params: Params) -> None:
        self.params = params
        self.masks = bool(params.detection.beam_cross.mask)
        self._without_map = bool(params.detection.beam_cross.without_map)
        self.needs_map = not self._without_map
        self.hold = BeamCrossHold(params.detection.beam_cross.hold_s)
        # the laser's map pose at recent scans: the comparison arrives for an earlier scan
        self._poses: deque[tuple[int, tuple[float, float, float]]] = deque(maxlen=32)

    def reset(self) -> None:
        self.hold.reset()
        self._poses.clear()

    def _pose_at(self, stamp_ns: int) -> tuple[float, float, float]:
        for s, pose in reversed(self._poses):
            if s == stamp_ns:
                return pose
        return _NO_POSE

    def on_comparison(self, comp: Comparison | str, paired: Scan, extrinsic: Transform) -> None:
        """The per-beam comparison the engine made for R_cross against `paired` with the
        extrinsic T_cam<-laser (a string: the comparison could not be made)."""
        if isinstance(comp, str) or paired.ranges.ndim != 1:
            self.hold.reset()
            return
        x, y, yaw = self._pose_at(int(paired.stamp_ns))
        self.hold.update(comp, paired.ranges, int(paired.stamp_ns), yaw, extrinsic, (x, y))

    def score(self, ctx: ScanContext) -> DetectorResult:
        if ctx.ref_map is None and not self._without_map:
            return DetectorResult(reason=REASON_NO_MAP)
        scan = ctx.scan
        m = ctx.laser_in_map
        xyyaw = (m.x, m.y, m.yaw) if m is not None else _NO_POSE
        self._poses.append((ctx.stamp_ns, xyyaw))
        n = ctx.n_beams
        inc = float(scan.angle_increment)
        held = self.hold.lookup(ctx.stamp_ns, n, xyyaw[2], inc, xyyaw[:2])
        if held is None:
            return DetectorResult(reason=REASON_NO_CROSS)
        threshold = self.params.cross_modal.agree_threshold
        fast = kernels.compiled()
        if fast is not None:   # the same flags and counts in one compiled pass
            dis, n_dis, n_cmp = fast.beam_disagree(
                scan.ranges, ctx.valid, held.r_cam, held.dz, threshold, held.baseline[0],
                held.baseline[1], held.moved_m, float(scan.angle_min), inc)
        else:
            dis = held.disagree(scan.ranges, ctx.valid, threshold, float(scan.angle_min), inc)
            n_dis = int(np.count_nonzero(dis))
            n_cmp = int(np.count_nonzero(held.covered & ctx.valid))
        values = {"n_cross_compared": int(n_cmp), "n_cross_disagree": int(n_dis)}
        return DetectorResult(score=1.0 - n_dis / n, flags=dis, values=values)
