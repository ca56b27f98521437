"""Geometric reliability R_geo from a scan's own statistics.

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

Outside the paper profile (real buildings, :mod:`.scale`): ``geometric.variance_model`` may replace
var(B_valid) in s by a dimensionless dispersion compared with ``rel_var_max`` (or with a limit
the online baseline learned), and ``geometric.validity_floor`` f replaces v in R_geo by
min(1, v / f). With the paper's values (absolute, f = 1) the arithmetic is the one above.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ..params import GeometricParams
from ..types import Scan
from .kernels import compiled
from .scale import dispersion_rows, model_limit, validity_term

__all__ = [
    "GeoResult",
    "GeometricScorer",
    "effective_limits",
    "geometric_rows",
    "geometric_rows_full",
    "scan_problem",
    "score_geometric",
]

# native-endian floats go to the compiled kernel (same arithmetic); anything else to numpy
_KERNEL_DTYPES = (np.dtype(np.float32), np.dtype(np.float64))
_F32, _F64 = _KERNEL_DTYPES
_BOOL = np.dtype(np.bool_)
_empty = np.empty
_INF = math.inf

REASON_EMPTY = "empty scan"
REASON_RANGES = "bad ranges"
REASON_ANGLE_MIN = "bad angle_min"
REASON_INCREMENT = "bad angle_increment"
REASON_LIMITS = "bad range limits"
REASON_INTENSITIES = "intensities length mismatch"


class GeoResult(NamedTuple):
    """R_geo and its ingredients for one scan (a NamedTuple: built on every scan, cheaply).

    `validity` is v, `variance` is var(B_valid) in m^2 (0 with no valid beam; +inf if it
    overflows float64), `reason` is "" for an interpretable scan.
    """

    r_geo: float
    validity: float
    variance: float
    n_valid: int
    n_beams: int
    reason: str = ""
    dispersion: float = 0.0  # the variance model's statistic (= variance for "absolute")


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
    *,
    variance_model: str = "absolute",
    validity_floor: float = 1.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Vectorised R_geo over an (S, N) float64 block, N >= 1.

    `r_min` / `r_max` are scalars or (S, 1) columns, finite with r_min < r_max (callers check).
    `var_max` is the limit in the variance model's units (m^2 for "absolute").
    Returns (r_geo, v, var, n_valid, valid) with shapes (S,), (S,), (S,), (S,), (S, N).
    """
    return geometric_rows_full(
        x, r_min, r_max, alpha, var_max,
        variance_model=variance_model, validity_floor=validity_floor,
    )[:5]


def geometric_rows_full(
    x: np.ndarray,
    r_min: float | np.ndarray,
    r_max: float | np.ndarray,
    alpha: float,
    var_max: float | np.ndarray,
    *,
    variance_model: str = "absolute",
    validity_floor: float = 1.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`geometric_rows` plus the dispersion statistic q (S,) of the variance model."""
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
        q = dispersion_rows(x, valid, var, variance_model)
        s = np.where(n_valid >= 2, np.maximum(0.0, 1.0 - q / var_max), 0.0)
        r_geo = np.minimum(alpha * validity_term(v, validity_floor) + (1.0 - alpha) * s, 1.0)
    return r_geo, v, var, n_valid, valid, q


def _geometric_row(
    x: np.ndarray, r_min: float, r_max: float, alpha: float, var_max: float
) -> tuple[float, float, float, int, np.ndarray]:
    """`geometric_rows` for one float64 row (absolute model, validity floor 1), with the scalar
    tail in Python floats.

    The array reductions are the ones `geometric_rows` runs per row, and the scalar steps are the
    same IEEE-754 operations in the same order, so the results are bit-identical (tested); this
    is the streaming hot path, where numpy's per-call overhead on 1-element arrays dominates.
    """
    valid = (x > r_min) & (x < r_max)
    n_valid = int(np.count_nonzero(valid))
    n_safe = max(n_valid, 1)
    mean = float(np.where(valid, x, 0.0).sum()) / n_safe
    d = np.where(valid, x - mean, 0.0)
    var = float((d * d).sum()) / n_safe
    if math.isnan(var):
        var = math.inf
    v = n_valid / x.shape[0]
    s = max(0.0, 1.0 - var / var_max) if n_valid >= 2 else 0.0
    return min(alpha * v + (1.0 - alpha) * s, 1.0), v, var, n_valid, valid


def score_geometric(
    scan: Scan, params: GeometricParams | None = None, limit: float | None = None
) -> tuple[GeoResult, np.ndarray]:
    """Score one scan. Returns (result, valid mask of shape (N,), all False if malformed).

    `limit` overrides the variance model's configured limit (var_max for the paper's absolute
    model), as the online baseline of :mod:`.scale` does; None = configured.
    """
    scorer = _SCORERS.get(id(params))
    if scorer is None or (scorer.params is not params and params is not None):
        # one scorer per parameter object (it holds the object, so the id stays unique)
        if len(_SCORERS) >= 16:
            _SCORERS.clear()
        scorer = _SCORERS[id(params)] = GeometricScorer(params)
    return scorer.score(scan, limit)


def _score_any(
    scan: Scan, params: GeometricParams, limit: float | None
) -> tuple[GeoResult, np.ndarray]:
    """:func:`score_geometric` for every scan and configuration (the checks in full, the
    variance models, the numpy path)."""
    problem = scan_problem(scan, params)
    if problem:
        n = int(scan.ranges.shape[0]) if scan.ranges.ndim == 1 else int(scan.ranges.size)
        return GeoResult(0.0, 0.0, 0.0, 0, n, problem), np.zeros(n, dtype=bool)
    ranges = scan.ranges
    if params.override_range_limits:
        lo, hi = float(params.r_min), float(params.r_max)
    else:
        lo, hi = float(scan.range_min), float(scan.range_max)
    kern = compiled()
    if (kern is not None and params.variance_model == "absolute"
            and params.validity_floor == 1.0 and ranges.dtype in _KERNEL_DTYPES):
        lim = float(params.var_max) if limit is None else float(limit)
        n = ranges.shape[0]
        valid = np.empty(n, dtype=np.bool_)
        r_geo, v, var, n_valid = kern.geo_row(ranges, lo, hi, float(params.alpha), lim,
                                              kern.pairwise_plan(n), valid)
        return _new_result(GeoResult, (r_geo, v, var, n_valid, n, "", var)), valid
    lim = model_limit(params) if limit is None else float(limit)
    x = ranges.astype(np.float64)
    if params.variance_model != "absolute" or params.validity_floor != 1.0:
        rg, v, var, nv, valid, q = geometric_rows_full(
            x[None, :], lo, hi, params.alpha, lim,
            variance_model=params.variance_model, validity_floor=params.validity_floor,
        )
        result = GeoResult(float(rg[0]), float(v[0]), float(var[0]), int(nv[0]),
                           int(x.shape[0]), dispersion=float(q[0]))
        return result, valid[0]
    if ranges.dtype.itemsize > 4:
        # only wider-than-float32 input can overflow float64 in (x - mean)^2
        with np.errstate(over="ignore", invalid="ignore"):
            row = _geometric_row(x, lo, hi, params.alpha, lim)
    else:
        row = _geometric_row(x, lo, hi, params.alpha, lim)
    r_geo, v, var, n_valid, valid = row
    return GeoResult(r_geo, v, var, n_valid, int(x.shape[0]), dispersion=var), valid


_new_result = tuple.__new__  # GeoResult without its Python-level __new__ (the hot path)


class GeometricScorer:
    """:func:`score_geometric` for one parameter set, its constants resolved once (the
    streaming engine holds one; the function keeps one per parameter object).

    On the compiled kernels, a scan whose fields are plain floats and whose ranges are a 1-D
    native float array is checked with a few comparisons here and scored by one kernel call;
    every other scan (and the numpy path) goes through the full checks, which also find the
    reason a malformed scan cannot be interpreted. Both give the same result.
    """

    __slots__ = ("_alpha", "_hi", "_lo", "_log", "_log_w", "_n", "_override", "_plain", "_plan",
                 "_rel_var_max", "_var_max", "params")

    def __init__(self, params: GeometricParams | None = None) -> None:
        p = params if params is not None else GeometricParams()
        self.params = p
        self._plain = p.variance_model == "absolute" and p.validity_floor == 1.0
        # the log model (the deployment profile's) has kernels of its own around numpy's log
        self._log = p.variance_model == "log" and p.validity_floor == 1.0
        self._rel_var_max = float(model_limit(p))
        self._log_w: np.ndarray | None = None
        self._override = bool(p.override_range_limits)
        self._lo, self._hi = float(p.r_min), float(p.r_max)
        self._alpha = float(p.alpha)
        self._var_max = float(p.var_max)
        self._n = -1
        self._plan: np.ndarray | None = None

    def score(self, scan: Scan, limit: float | None = None) -> tuple[GeoResult, np.ndarray]:
        """As ``score_geometric(scan, params, limit)``."""
        kern = compiled() if self._plain or self._log else None
        if kern is not None:
            ranges = scan.ranges
            dt = ranges.dtype
            ai, am = scan.angle_increment, scan.angle_min
            if self._override:
                lo, hi = self._lo, self._hi
            else:
                lo, hi = scan.range_min, scan.range_max
            # scan_problem's checks for the common case: plain finite floats, lo < hi, a
            # non-zero increment, intensities empty or one per beam
            if ((dt is _F32 or dt is _F64) and ranges.ndim == 1 and type(ai) is float
                    and type(am) is float and type(lo) is float and type(hi) is float
                    and -_INF < lo < hi < _INF and -_INF < ai < _INF and ai != 0.0
                    and -_INF < am < _INF):
                n = ranges.shape[0]
                m = scan.intensities.size
                if n and m in (0, n):
                    if n != self._n:
                        self._plan, self._n = kern.pairwise_plan(n), n
                        self._log_w = _empty(n, np.float64)
                    valid = _empty(n, _BOOL)
                    if self._log:
                        return self._score_log(kern, ranges, lo, hi, limit, valid), valid
                    lim = self._var_max if limit is None else float(limit)
                    r_geo, v, var, n_valid = kern.geo_row(ranges, lo, hi, self._alpha, lim,
                                                          self._plan, valid)
                    return _new_result(GeoResult, (r_geo, v, var, n_valid, n, "", var)), valid
        return _score_any(scan, self.params, limit)

    def _score_log(self, kern, ranges: np.ndarray, lo: float, hi: float, limit: float | None,
                   valid: np.ndarray) -> GeoResult:
        """The log model's R_geo on the kernels: the same operations as
        :func:`geometric_rows_full` (its logarithm taken by numpy, as there)."""
        w = self._log_w
        n_valid, var, n_pos = kern.geo_log_prepare(ranges, lo, hi, self._plan, valid, w)
        y = np.log(w)
        lim = self._rel_var_max if limit is None else float(limit)
        r_geo, v, q = kern.geo_log_score(ranges, lo, hi, y, n_valid, n_pos, self._alpha, lim,
                                         self._plan)
        return _new_result(GeoResult, (r_geo, v, var, n_valid, ranges.shape[0], "", q))


_SCORERS: dict[int, GeometricScorer] = {}
