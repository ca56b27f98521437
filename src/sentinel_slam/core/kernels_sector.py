"""The sector detector's compiled kernel: the 5-beam local median and its tolerance
(:mod:`.detectors.sector` calls it through :func:`.kernels.compiled`).

Every kernel performs the same IEEE-754 operations in the same order as the numpy path it
replaces (see :mod:`.kernels_numba` for the rules), so the results are bit-identical.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .kernels_numpy_ops import fmax, fmin

__all__ = ["median5_inconsistent"]


@njit(cache=True, nogil=True, error_model="numpy")
def median5_inconsistent(x, valid, wrap, k, sigma_m, sigma_rel, min_error_m, inc_abs, cos_cap,
                         floor):
    """`sector.local_inconsistency` for half = 2 (see there): the same min/max network and the
    same tolerance arithmetic per beam; `floor` is the smallest tolerance, already rounded to
    the ranges' dtype."""
    n = x.shape[0]
    out = np.zeros(n, dtype=np.bool_)
    # in the ranges' own dtype, as numpy computes dev = |x - med| and the slope
    med = np.empty(n, dtype=x.dtype)
    p = np.empty(n + 4, dtype=x.dtype)
    for i in range(n):
        p[i + 2] = x[i] if valid[i] else math.nan
    if wrap and n > 2:
        p[0], p[1] = p[n], p[n + 1]
        p[n + 2], p[n + 3] = p[2], p[3]
    else:
        p[0] = p[1] = p[2]
        p[n + 2] = p[n + 3] = p[n + 1]
    for i in range(n):
        a, b, c, d, e = p[i], p[i + 1], p[i + 2], p[i + 3], p[i + 4]
        lo = fmax(fmin(a, b), fmin(c, d))
        hi = fmin(fmax(a, b), fmax(c, d))
        med[i] = fmax(fmin(lo, hi), fmin(fmax(lo, hi), e))
    for i in range(n):
        if not valid[i]:
            continue
        dev = abs(x[i] - med[i])
        if not dev > floor:
            continue
        if wrap and n > 1:
            before = med[i - 1] if i > 0 else med[n - 1]
            after = med[i + 1] if i < n - 1 else med[0]
        else:
            before = med[i - 1] if i > 0 else med[0]
            after = med[i + 1] if i < n - 1 else med[n - 1]
        m = np.float64(med[i])
        tan_inc = abs(after - before) / (2.0 * inc_abs * m)
        if math.isnan(tan_inc):
            continue  # no valid neighbour: numpy's NaN tolerance flags nothing
        inv_cos = min(math.sqrt(1.0 + tan_inc * tan_inc), 1.0 / cos_cap)
        tol = max(k * max(sigma_m, sigma_rel * m) * inv_cos, min_error_m)
        if dev > tol:
            out[i] = True
    return out

