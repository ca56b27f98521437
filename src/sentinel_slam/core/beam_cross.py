"""Per-beam cross-modal agreement (issue 9): the R_cross comparison kept beam by beam.

R_cross (SPEC 2.2) counts how many of the comparable beams agree with the depth camera. The
comparison itself is per beam (`CrossModalScorer.compare`, the very projection and window
median R_cross uses; the engine derives R_cross from it with `comparison_result`, so it
compares once), so it also says *which* beams the camera contradicts: a beam disagrees
when it is comparable and |z_lidar - d_cam| >= agree_threshold (0.3 m, the paper's threshold).
Only beams inside the camera's view can be judged; the others are "not covered".

Timing. R_cross is computed when a depth frame arrives, against the nearest scan already fed,
so the verdict of that scan is already out. The per-beam result is therefore held and applied
to the following scans for at most ``hold_s``: beam i of a later scan looks where beam
i + round(dyaw / angle_increment) of the compared scan looked when the laser's yaw changed by
dyaw in between (known when poses are fed; 0 otherwise). The translation in between (2 cm at
0.2 m/s) is ignored.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .cross_modal import Comparison

__all__ = ["BeamCross", "BeamCrossHold", "disagreement"]

REASON_NO_CROSS = "no per-beam cross"


def disagreement(comp: Comparison, n_beams: int) -> tuple[np.ndarray, np.ndarray]:
    """(disagree, covered), (N,) bool each: the beams the camera contradicts, and the beams it
    could judge at all."""
    covered = np.zeros(n_beams, dtype=bool)
    disagree = np.zeros(n_beams, dtype=bool)
    covered[comp.beam] = True
    disagree[comp.beam[~comp.agree]] = True
    return disagree, covered


@dataclass(frozen=True, eq=False)
class BeamCross:
    """The held per-beam comparison as it applies to one scan."""

    disagree: np.ndarray
    covered: np.ndarray


def _shift(a: np.ndarray, k: int, wrap: bool) -> np.ndarray:
    """out[i] = a[i + k] (wrapping for a full-circle scan, False beyond the ends otherwise)."""
    if k == 0:
        return a
    if wrap:
        return np.roll(a, -k)
    out = np.zeros_like(a)
    n = a.shape[0]
    if abs(k) < n:
        if k > 0:
            out[:n - k] = a[k:]
        else:
            out[-k:] = a[:n + k]
    return out


class BeamCrossHold:
    """The last per-beam comparison, its stamp and the laser yaw of the compared scan."""

    def __init__(self, hold_s: float) -> None:
        self.hold_ns = round(hold_s * 1e9)
        self._held: tuple[int, int, float, np.ndarray, np.ndarray] | None = None

    def reset(self) -> None:
        self._held = None

    def update(self, comp: Comparison, n_beams: int, stamp_ns: int, yaw: float) -> None:
        """Hold `comp` (of a scan with `n_beams` beams stamped `stamp_ns`, laser yaw `yaw` rad,
        NaN if unknown)."""
        disagree, covered = disagreement(comp, n_beams)
        self._held = (int(stamp_ns), int(n_beams), float(yaw), disagree, covered)

    def lookup(self, stamp_ns: int, n_beams: int, yaw: float, angle_increment: float
               ) -> BeamCross | None:
        """The held comparison shifted onto a scan stamped `stamp_ns` (laser yaw `yaw`, NaN if
        unknown), or None when there is none, it is older than hold_s or has another size."""
        h = self._held
        if h is None:
            return None
        t0, n0, yaw0, disagree, covered = h
        if n0 != n_beams or abs(int(stamp_ns) - t0) > self.hold_ns:
            return None
        k = 0
        if math.isfinite(yaw) and math.isfinite(yaw0) and angle_increment != 0.0:
            dyaw = math.remainder(yaw - yaw0, 2.0 * math.pi)
            k = round(dyaw / angle_increment)
        wrap = abs(n_beams * angle_increment) >= 2.0 * math.pi - 1.5 * abs(angle_increment)
        return BeamCross(_shift(disagree, k, wrap), _shift(covered, k, wrap))
