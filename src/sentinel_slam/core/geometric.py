"""Geometric reliability R_geo from a scan's own statistics (SPEC 2.1).

A beam is valid iff it is finite and ``r_min < b < r_max`` (strict). With N beams and the valid
set B_valid::

    v = |B_valid| / N
    s = max(0, 1 - var(B_valid) / var_max)     population variance (ddof 0) in m^2;
                                                s = 0 with fewer than 2 valid beams
    R_geo = alpha * v + (1 - alpha) * s

All arithmetic is float64 on the float32 ranges widened exactly. The kernel works on an (S, N)
block so that the streaming engine (S = 1) and the batch scorer (S = many) run the very same
numpy reductions and give bit-identical values.

A scan that cannot be interpreted scores R_geo = 0 with a reason and an all-False valid mask;
nothing here raises on data.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..params import GeometricParams
from ..types import Scan

__all__ = ["GeoResult", "effective_limits", "geometric_rows", "scan_problem", "score_geometric"]

REASON_EMPTY = "empty scan"
REASON_RANGES = "bad ranges"
REASON_ANGLE_MIN = "bad angle_min"
REASON_INCREMENT = "bad angle_increment"
REASON_LIMITS = "bad range limits"
REASON_INTENSITIES = "intensities length mismatch"


@dataclass(frozen=True)
class GeoResult:
    """R_geo and its ingredients for one scan.

    `validity` is v, `variance` is var(B_valid) in m^2 (0 with no valid beam; +inf if it
    overflows float64), `reason` is "" for an interpretable scan.
    """

    r_geo: float
    validity: float
    variance: float
    n_valid: int
    n_beams: int
    reason: str = ""


def effective_limits(scan: Scan, params: GeometricParams) -> tuple[float, float]:
    """(r_min, r_max) in metres: the message's, or the parameters' when overridden."""
    if params.override_range_limits:
        return float(params.r_min), float(params.r_max)
    return float(scan.range_min), float(scan.range_max)


def _is_finite_number(x: object) -> bool:
    try:
        return math.isfinite(float(x))  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return False


def scan_problem(scan: Scan, params: GeometricParams) -> str:
    """Why `scan` cannot be interpreted, or "" if it can. Cheap (no pass over the ranges)."""
    ranges = scan.ranges
    if ranges.ndim != 1 or ranges.dtype.kind not in "fiu":
        return REASON_RANGES
    n = ranges.shape[0]
    if n == 0:
        return REASON_EMPTY
    if not _is_finite_number(scan.angle_increment) or float(scan.angle_increment) == 0.0:
        return REASON_INCREMENT
    if not _is_finite_number(scan.angle_min):
        return REASON_ANGLE_MIN
    if params.override_range_limits:
        lo, hi = params.r_min, params.r_max
    else:
        lo, hi = scan.range_min, scan.range_max
    if not (_is_finite_number(lo) and _is_finite_number(hi)) or not float(lo) < float(hi):
        return REASON_LIMITS
    m = scan.intensities.size
    if m not in (0, n):
        return REASON_INTENSITIES
    return ""


def geometric_rows(
    x: np.ndarray,
    r_min: float | np.ndarray,
    r_max: float | np.ndarray,
    alpha: float,
    var_max: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Vectorised R_geo over an (S, N) float64 block, N >= 1.

    `r_min` / `r_max` are scalars or (S, 1) columns, finite with r_min < r_max (callers check).
    Returns (r_geo, v, var, n_valid, valid) with shapes (S,), (S,), (S,), (S,), (S, N).
    """
    n_beams = x.shape[1]
    # NaN compares False and +-inf fails one side because the limits are finite, so the two
    # strict comparisons already implement "finite and r_min < b < r_max".
    valid = (x > r_min) & (x < r_max)
    n_valid = np.count_nonzero(valid, axis=1)
    n_safe = np.maximum(n_valid, 1)
    with np.errstate(over="ignore", invalid="ignore"):
        mean = np.where(valid, x, 0.0).sum(axis=1) / n_safe
        d = np.where(valid, x - mean[:, None], 0.0)
        var = (d * d).sum(axis=1) / n_safe
        var = np.where(np.isnan(var), np.inf, var)  # only reachable by float64 overflow
        v = n_valid / n_beams
        s = np.where(n_valid >= 2, np.maximum(0.0, 1.0 - var / var_max), 0.0)
        r_geo = np.minimum(alpha * v + (1.0 - alpha) * s, 1.0)
    return r_geo, v, var, n_valid, valid


def score_geometric(
    scan: Scan, params: GeometricParams | None = None
) -> tuple[GeoResult, np.ndarray]:
    """Score one scan. Returns (result, valid mask of shape (N,), all False if malformed)."""
    if params is None:
        params = GeometricParams()
    problem = scan_problem(scan, params)
    if problem:
        n = int(scan.ranges.shape[0]) if scan.ranges.ndim == 1 else int(scan.ranges.size)
        return GeoResult(0.0, 0.0, 0.0, 0, n, problem), np.zeros(n, dtype=bool)
    lo, hi = effective_limits(scan, params)
    x = scan.ranges.astype(np.float64)[None, :]
    r_geo, v, var, n_valid, valid = geometric_rows(x, lo, hi, params.alpha, params.var_max)
    result = GeoResult(
        r_geo=float(r_geo[0]),
        validity=float(v[0]),
        variance=float(var[0]),
        n_valid=int(n_valid[0]),
        n_beams=int(x.shape[1]),
    )
    return result, valid[0]
