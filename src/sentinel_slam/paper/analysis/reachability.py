"""How low can R_geo go, given how many beams met a failure surface?

The simulator knows what every ray met, so for each scan we know the share f of beams that hit a
failure surface (glass, mirror, foil). Everything else the scan contains is ordinary geometry.
Let N be the number of beams, O the other beams, V_O of them valid, s_O the variance score of
those V_O valid ranges (population variance, as in R_geo). Whatever a failure surface does to
its beams — loses them, or returns any wrong range inside (r_min, r_max) — it cannot touch O, so:

1. Every failure beam lost (pure transmission, the glass story): v = V_O / N and s = s_O,
   hence ``R_loss = alpha * V_O / N + (1 - alpha) * s_O``; with no other invalid beam,
   ``V_O / N = 1 - f`` and ``R_loss = alpha (1 - f) + (1 - alpha) s_O``.
2. Any behaviour at all: v >= V_O / N (lost failure beams can only be the invalid ones it adds)
   and s >= 0, hence the hard floor ``R_geo >= R_floor = alpha * V_O / N`` (about
   ``alpha (1 - f)``). The floor is nearly attainable: a few per cent of valid beams at a far
   wrong range push var(B_valid) past var_max and s to 0.

Both are per-scan; a tile value is a mean of scans, so it is bounded below by the mean of its
scans' floors. A paper value below that mean is out of reach of the formula in this geometry,
whatever the material model. Example (alpha = 0.6): R_geo < 0.55 needs v < (0.55 - 0.4 s) / 0.6,
i.e. v < 0.25 when the remaining ranges are tidy (s = 1; over 3/4 of the beams lost), v < 0.58
at s = 0.5, and v < 0.92 only if the variance term collapses to s = 0.

`r_geo_sector` is *not* SENTINEL's score: it is R_geo computed on each of `sectors` equal
angular sectors of the scan and the worst one kept, to show what a per-sector score would see
when a failure surface fills only a quarter of the scan.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence

import numpy as np

from ...core.geometric import effective_limits, geometric_rows
from ...params import GeometricParams
from ...types import Scan

__all__ = ["DEFAULT_SECTORS", "REACHABILITY_COLUMNS", "reachability_columns"]

DEFAULT_SECTORS = 8
REACHABILITY_COLUMNS: tuple[str, ...] = (
    "fail_share", "fail_lost", "r_geo_loss", "r_geo_floor", "r_geo_sector")


def reachability_columns(
    scans: Sequence[Scan],
    failure: Sequence[np.ndarray],
    params: GeometricParams,
    sectors: int = DEFAULT_SECTORS,
) -> dict[str, np.ndarray]:
    """Per-scan `fail_share`, `fail_lost`, `r_geo_loss`, `r_geo_floor`, `r_geo_sector`.

    `fail_lost` is the share of the failure beams that came back invalid (NaN without failure
    beams): near 1 when the surface swallows the beams, near 0 when it returns wrong ranges or
    lets them through to a wall behind. The others: see the module docstring.

    `failure[i]` is a boolean mask over the beams of `scans[i]`: the beam met a failure surface.
    Scans are processed in blocks of equal beam count, so a 600-scan run costs a few numpy
    reductions over a (600, N) block.
    """
    n = len(scans)
    out = {k: np.full(n, np.nan) for k in REACHABILITY_COLUMNS}
    if n == 0:
        return out
    if len(failure) != n:
        raise ValueError("one failure mask per scan")
    by_len: dict[tuple[int, float, float], list[int]] = {}
    for i, sc in enumerate(scans):
        m = np.asarray(failure[i])
        if sc.ranges.ndim != 1 or sc.ranges.size == 0 or m.shape != sc.ranges.shape:
            continue
        lo, hi = effective_limits(sc, params)
        if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
            continue
        by_len.setdefault((sc.ranges.size, lo, hi), []).append(i)
    for (nb, lo, hi), idx in by_len.items():
        x = np.stack([scans[i].ranges for i in idx]).astype(np.float64)
        fail = np.stack([np.asarray(failure[i], dtype=bool) for i in idx])
        lost = np.where(fail, np.inf, x)
        r_loss, v_o, _, _, _ = geometric_rows(lost, lo, hi, params.alpha, params.var_max)
        valid = (x > lo) & (x < hi)
        n_fail = fail.sum(axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            lost_share = np.where(n_fail > 0, (fail & ~valid).sum(axis=1) / n_fail, np.nan)
        k = max(1, min(sectors, nb))
        if nb % k == 0:
            # Equal sectors: one kernel call on the (S * k, N / k) block.
            r_sec, *_ = geometric_rows(x.reshape(-1, nb // k), lo, hi, params.alpha,
                                       params.var_max)
            worst = r_sec.reshape(len(idx), k).min(axis=1)
        else:
            bounds = np.linspace(0, nb, k + 1).astype(int)
            worst = np.full(len(idx), np.inf)
            for a, b in itertools.pairwise(bounds):
                if b > a:
                    r_sec, *_ = geometric_rows(x[:, a:b], lo, hi, params.alpha, params.var_max)
                    worst = np.minimum(worst, r_sec)
        ii = np.asarray(idx)
        out["fail_share"][ii] = fail.mean(axis=1)
        out["fail_lost"][ii] = lost_share
        out["r_geo_loss"][ii] = r_loss
        out["r_geo_floor"][ii] = params.alpha * v_o
        out["r_geo_sector"][ii] = worst
    return out
