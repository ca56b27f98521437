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

__all__ = ["geo_row"]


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

