"""Sector score: look at the scan one angular sector at a time.

R_geo averages over the whole scan, so a failure surface that fills a sixth of it moves the
average by at most a sixth. Cut the scan into `sectors` equal sectors (by beam index, starting at
angle_min) and score each on its own; the scan's score is its worst sector, and the per-sector
scores say where the failure is.

Two statistics (``detection.sector.statistic``):

- ``consistency`` (default): the share of the sector's beams that are valid *and* locally
  consistent. A beam is locally consistent when it lies within its noise of the median of its
  2h+1 neighbours (h = ``window``), the noise being ``n_sigma`` x sigma_r(r) / cos(incidence)
  x sqrt(1 + pi / (2 (2h+1))): sigma_r = max(range_sigma_m, range_sigma_rel r) is the sensor's
  range noise on a diffuse surface, 1 / cos(incidence) its growth on oblique surfaces
  (incidence estimated from the local slope dr/dtheta, the factor capped at 3), and the
  square root adds the sampling noise of a median of 2h+1 values (asymptotic variance
  pi sigma^2 / (2n)); the tolerance is at least ``min_error_m`` (one map cell). Invalid beams
  (no return) and spikes (foil multipath, isolated ghosts, the few returns a glass pane gives
  amid see-through ones) both lower it; a smooth surface seen in the wrong place (a mirror's
  folded world) does not, which is what the map and the camera are for.
- ``geometric``: the paper's R_geo formula applied to each sector's beams: the value the
  analysis calls the worst-sector R_geo.

Invalid beams inside the median window are missing values (see `_median5`). A 360 deg scan
wraps around; a partial scan repeats its end beams.
"""

from __future__ import annotations

import itertools
import math
import warnings
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from ...paramfields import param
from ..geometric import geometric_rows
from ..kernels import compiled
from .base import REASON_NO_MAP, DetectorResult, ScanContext

if TYPE_CHECKING:
    from ...params import DetectionParams, GeometricParams, Params

__all__ = ["SectorDetector", "SectorParams", "SectorResult", "local_inconsistency",
           "score_sectors", "sector_bounds"]


@dataclass(frozen=True)
class SectorParams:
    """Sector score: the scan cut into equal angular sectors, scored one by one."""

    enabled: bool = param(True, source="where in the scan the failure is",
                          doc="run the sector detector")
    without_map: bool = param(False, source="false = paper: without a map, the paper's "
                              "whole-scan score only",
                              doc="also run without a reference map (false: only when --map "
                                  "gives one)")
    mask: bool = param(False, source="noisy surfaces make whole neighbourhoods disagree",
                       doc="the beams off their local median join the mask")
    sectors: int = param(36, "sectors", "10 deg for a 360 deg scan", lo=1,
                         doc="equal angular sectors (by beam index)")
    statistic: str = param("consistency", source="robust to room size",
                           choices=("consistency", "geometric"),
                           doc="consistency = share of beams valid and within n_sigma of their "
                               "local median; geometric = the paper's R_geo formula per sector")
    window: int = param(2, "beams", "smallest robust median (5 beams)", lo=1,
                        doc="half width of the local median (2 = 5 beams)")

_COS_CAP = 1.0 / 3.0  # oblique-incidence noise growth capped at 3x (beyond ~70 deg)
_KERNEL_DTYPES = (np.dtype(np.float32), np.dtype(np.float64))


@dataclass(frozen=True, eq=False)
class SectorResult:
    """`score` = min over `sectors` (the per-sector scores, angular order); `inconsistent`
    (N,) bool marks the valid beams off their local median (empty for ``geometric``)."""

    score: float
    sectors: np.ndarray
    inconsistent: np.ndarray


_BOUNDS: dict[tuple[int, int], np.ndarray] = {}


def sector_bounds(n_beams: int, sectors: int) -> np.ndarray:
    """Beam index bounds (k + 1,) of k = min(sectors, n_beams) near-equal sectors (cached)."""
    key = (int(n_beams), int(sectors))
    b = _BOUNDS.get(key)
    if b is None:
        k = max(1, min(key[1], key[0]))
        b = np.linspace(0, key[0], k + 1).astype(np.intp)
        b.flags.writeable = False
        if len(_BOUNDS) > 64:
            _BOUNDS.clear()
        _BOUNDS[key] = b
    return b


def _is_full_circle(n: int, angle_increment: float) -> bool:
    return abs(n * angle_increment) >= 2.0 * math.pi - 1.5 * abs(angle_increment)


def _padded(f: np.ndarray, h: int, wrap: bool) -> np.ndarray:
    if wrap and f.shape[0] > h:
        return np.concatenate([f[-h:], f, f[:h]])
    return np.concatenate([np.repeat(f[:1], h), f, np.repeat(f[-1:], h)])


def _median5(p: np.ndarray, n: int) -> np.ndarray:
    """Median of each 5-window of the padded `p`, NaN = missing.

    Six min/max drop the smallest and largest of the first four values (the median is neither)
    and take the median of the middle two and the fifth. fmin/fmax skip a NaN, which makes a
    missing value a copy of its partner: with one value missing this is the median of the
    other four with one of them counted twice; all missing gives NaN.
    """
    a, b, c, d, e = (p[j:j + n] for j in range(5))
    lo = np.fmax(np.fmin(a, b), np.fmin(c, d))
    hi = np.fmin(np.fmax(a, b), np.fmax(c, d))
    return np.fmax(np.fmin(lo, hi), np.fmin(np.fmax(lo, hi), e))


def local_median(x: np.ndarray, valid: np.ndarray, half: int, wrap: bool) -> np.ndarray:
    """Median (m) of the valid ranges among the 2 half + 1 beams around each beam (NaN where
    none is valid; for half = 2 see :func:`_median5` for how missing values count)."""
    n = x.shape[0]
    p = _padded(np.where(valid, x, np.nan), half, wrap)
    if half == 2:
        return _median5(p, n)
    win = np.lib.stride_tricks.sliding_window_view(p, 2 * half + 1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN windows give NaN
        return np.nanmedian(win, axis=1)


def local_inconsistency(
    x: np.ndarray, valid: np.ndarray, angle_increment: float, half: int, n_sigma: float,
    sigma_m: float, sigma_rel: float, min_error_m: float = 0.0,
) -> np.ndarray:
    """(N,) bool: valid beams farther from their local median than their noise allows (see the
    module docstring). `x` ranges (m, float32 or float64), `valid` the geometric valid mask."""
    n = x.shape[0]
    out = np.zeros(n, dtype=bool)
    if n < 2 * half + 1:
        return out
    wrap = _is_full_circle(n, angle_increment)
    k = n_sigma * math.sqrt(1.0 + math.pi / (2.0 * (2 * half + 1)))
    kern = compiled()
    if kern is not None and half == 2 and x.dtype in _KERNEL_DTYPES and valid.dtype == np.bool_:
        # the floor is compared in the ranges' dtype, as numpy compares with a Python float
        floor = float(x.dtype.type(max(k * sigma_m, min_error_m)))
        return kern.median5_inconsistent(x, valid, wrap, k, float(sigma_m), float(sigma_rel),
                                         float(min_error_m), abs(float(angle_increment)),
                                         _COS_CAP, floor)
    med = local_median(x, valid, half, wrap)
    dev = np.abs(x - med)  # NaN (no valid neighbour) and invalid beams fail the test below
    # the smallest tolerance any beam can have (normal incidence, noise floor) first; the
    # exact one only for the few candidates left
    cand = np.flatnonzero((dev > max(k * sigma_m, min_error_m)) & valid)
    if cand.size == 0:
        return out
    pm = _padded(med, 1, wrap)  # pm[i] = med[i - 1], pm[i + 2] = med[i + 1]
    m = med[cand].astype(np.float64)
    # |dr/dtheta| / r = tan(incidence); 1 / cos = sqrt(1 + tan^2), capped at 3
    tan_inc = np.abs(pm[cand + 2] - pm[cand]) / (2.0 * abs(angle_increment) * m)
    inv_cos = np.minimum(np.sqrt(1.0 + tan_inc * tan_inc), 1.0 / _COS_CAP)
    tol = np.maximum(k * np.maximum(sigma_m, sigma_rel * m) * inv_cos, min_error_m)
    out[cand[dev[cand] > tol]] = True  # NaN slope (no neighbour) -> NaN tol -> not flagged
    return out


def _sector_counts(good: np.ndarray, bounds: np.ndarray) -> np.ndarray:
    k = bounds.shape[0] - 1
    n = good.shape[0]
    if n % k == 0:
        return np.count_nonzero(good.reshape(k, n // k), axis=1) / (n // k)
    return np.add.reduceat(good, bounds[:-1], dtype=np.int64) / np.diff(bounds)


def score_sectors(
    x: np.ndarray,
    valid: np.ndarray,
    angle_increment: float,
    limits: tuple[float, float],
    params: DetectionParams,
    geometric: GeometricParams,
) -> SectorResult:
    """Sector scores of one scan: `x` float64 ranges (N,), `valid` its geometric valid mask,
    `limits` (r_min, r_max) the validity limits (for the ``geometric`` statistic)."""
    sp = params.sector
    n = x.shape[0]
    bounds = sector_bounds(n, sp.sectors)
    k = bounds.shape[0] - 1
    if sp.statistic == "geometric":
        if n % k == 0:
            block = x.reshape(k, n // k)
            sec = geometric_rows(block, limits[0], limits[1], geometric.alpha, geometric.var_max)[0]
        else:
            sec = np.array([
                geometric_rows(x[None, a:b], limits[0], limits[1], geometric.alpha,
                               geometric.var_max)[0][0]
                for a, b in itertools.pairwise(bounds)])
        return SectorResult(float(sec.min()), sec, np.zeros(n, dtype=bool))
    bad = local_inconsistency(x, valid, angle_increment, sp.window, params.n_sigma,
                              params.range_sigma_m, params.range_sigma_rel, params.min_error_m)
    good = valid & ~bad
    sec = _sector_counts(good, bounds)
    return SectorResult(float(sec.min()), sec, bad)


class SectorDetector:
    """The sector score as a detector: scan score = worst sector, flags = the beams off their
    local median (they join the mask only with ``detection.sector.mask``; noisy surfaces make
    whole neighbourhoods disagree), `detail` = the per-sector scores (angular order)."""

    name = "sector"
    parameters = SectorParams  # detection.sector
    # what its flags mean, in summaries
    finding = "off their local median (sector score; flags only)"
    finding_short = "sector"
    label = "sector (min of sectors)"  # in reports
    columns: tuple[str, ...] = ()
    column_docs: ClassVar[dict[str, str]] = {
        "sector": "worst sector's share of consistent beams (36 sectors of 10 deg)",
    }

    def __init__(self, params: Params) -> None:
        self.params = params
        self.masks = bool(params.detection.sector.mask)
        self._without_map = bool(params.detection.sector.without_map)
        self.needs_map = not self._without_map

    def reset(self) -> None:
        pass

    def score(self, ctx: ScanContext) -> DetectorResult:
        if ctx.ref_map is None and not self._without_map:
            return DetectorResult(reason=REASON_NO_MAP)
        p = self.params
        sec = score_sectors(ctx.scan.ranges, ctx.valid, float(ctx.scan.angle_increment),
                            ctx.limits, p.detection, p.geometric)
        return DetectorResult(score=sec.score, flags=sec.inconsistent, detail=sec.sectors)
