"""R_geo's compiled kernel (:mod:`.geometric` calls it through :func:`.kernels.compiled`; the
numpy path is :func:`.geometric.score_geometric`'s own arithmetic).

Every kernel performs the same IEEE-754 operations in the same order as the numpy path it
replaces (see :mod:`.kernels_numba` for the rules), so the results are bit-identical.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .kernels_numpy_ops import pairwise_sum

__all__ = ["geo_log_prepare", "geo_log_score", "geo_row"]


@njit(cache=True, nogil=True, error_model="numpy")
def geo_row(x, r_min, r_max, alpha, var_max, plan, valid):
    """R_geo of one scan (absolute variance, validity floor 1); writes its valid mask into
    `valid` ((N,) bool, the caller's: returning a new array from numba costs a Python-level
    call per scan to box it).

    Returns (r_geo, v, var, n_valid); `x` float32 or float64 ranges, N >= 1, `plan` its
    summation tree (``pairwise_plan(N)``).
    """
    n = x.shape[0]
    # the masked terms, 0 where not valid (numpy's where), then the pairwise walk's scratch
    t = np.empty(n, dtype=np.float64)
    vals = np.empty(64, dtype=np.float64)  # tree depth < 64 for any n < 2^63
    depths = np.empty(64, dtype=np.int64)
    n_valid = 0
    # branch-free bodies (`&`, selects) so that LLVM vectorises both passes
    for i in range(n):
        b = np.float64(x[i])
        ok = (b > r_min) & (b < r_max)
        valid[i] = ok
        t[i] = b if ok else 0.0
        n_valid += np.int64(ok)
    n_safe = max(n_valid, 1)
    mean = pairwise_sum(t, plan, vals, depths) / n_safe
    for i in range(n):
        # the same comparison again rather than a load of valid[i]: it keeps the body
        # free of byte loads, and the result is the same mask
        b = np.float64(x[i])
        ok = (b > r_min) & (b < r_max)
        d = b - mean
        t[i] = d * d if ok else 0.0
    var = pairwise_sum(t, plan, vals, depths) / n_safe
    if math.isnan(var):
        var = math.inf  # only reachable by float64 overflow
    v = n_valid / n
    s = max(0.0, 1.0 - var / var_max) if n_valid >= 2 else 0.0
    return min(alpha * v + (1.0 - alpha) * s, 1.0), v, var, n_valid



@njit(cache=True, nogil=True, error_model="numpy")
def geo_log_prepare(x, r_min, r_max, plan, valid, w):
    """The log variance model's first half: the valid mask into `valid`, the population
    variance of the valid beams, and into `w` ((N,) float64, the caller's) each valid
    positive range, 1.0 elsewhere (what numpy's ``log(where(pos, x, 1.0))`` takes: the caller
    takes that logarithm with numpy, whose SIMD log this kernel does not reproduce).

    Returns (n_valid, var, n_pos). As :func:`geo_row`'s first two passes.
    """
    n = x.shape[0]
    t = np.empty(n, dtype=np.float64)
    vals = np.empty(64, dtype=np.float64)
    depths = np.empty(64, dtype=np.int64)
    n_valid = 0
    n_pos = 0
    for i in range(n):
        b = np.float64(x[i])
        ok = (b > r_min) & (b < r_max)
        pos = ok & (b > 0.0)
        valid[i] = ok
        t[i] = b if ok else 0.0
        w[i] = b if pos else 1.0
        n_valid += np.int64(ok)
        n_pos += np.int64(pos)
    n_safe = max(n_valid, 1)
    mean = pairwise_sum(t, plan, vals, depths) / n_safe
    for i in range(n):
        b = np.float64(x[i])
        ok = (b > r_min) & (b < r_max)
        d = b - mean
        t[i] = d * d if ok else 0.0
    var = pairwise_sum(t, plan, vals, depths) / n_safe
    if math.isnan(var):
        var = math.inf
    return n_valid, var, n_pos


@njit(cache=True, nogil=True, error_model="numpy")
def geo_log_score(x, r_min, r_max, y, n_valid, n_pos, alpha, var_max, plan):
    """The log variance model's second half: q, the variance of `y` (the logarithms of
    :func:`geo_log_prepare`'s `w`) over the valid positive beams, and R_geo
    (validity floor 1). Returns (r_geo, v, q); numpy's operations of
    :func:`.scale.dispersion_rows` and :func:`.geometric.geometric_rows_full` in order
    (np.maximum / np.minimum keep a NaN, as here)."""
    n = x.shape[0]
    t = np.empty(n, dtype=np.float64)
    vals = np.empty(64, dtype=np.float64)
    depths = np.empty(64, dtype=np.int64)
    for i in range(n):
        b = np.float64(x[i])
        pos = (b > r_min) & (b < r_max) & (b > 0.0)
        t[i] = y[i] if pos else 0.0
    n_safe = max(n_pos, 1)
    mean = pairwise_sum(t, plan, vals, depths) / n_safe
    for i in range(n):
        b = np.float64(x[i])
        pos = (b > r_min) & (b < r_max) & (b > 0.0)
        d = y[i] - mean if pos else 0.0
        t[i] = d * d
    q = pairwise_sum(t, plan, vals, depths) / n_safe
    if math.isnan(q) or n_pos < 2:
        q = math.inf
    v = n_valid / n
    s = 0.0
    if n_valid >= 2:
        s = 1.0 - q / var_max
        if not (s > 0.0 or math.isnan(s)):
            s = 0.0
    r = alpha * v + (1.0 - alpha) * s
    if not (r <= 1.0 or math.isnan(r)):
        r = 1.0
    return r, v, q
