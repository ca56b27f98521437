"""The single-scan cues' compiled kernels (:mod:`.detectors.single_scan` calls them through
:func:`.kernels.compiled`; its numpy path is the reference): a scan's returns and its
surfaces, the part both cues compute on every scan whatever the scan shows.

The same IEEE-754 operations in the same order as the numpy path (see :mod:`.kernels_numba`):
products and sums one by one, ``hypot`` from the C library as numpy's, numpy's maximum.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["scan_jumps", "scan_returns", "scan_surfaces"]


@njit(cache=True, nogil=True, error_model="numpy")
def scan_returns(ranges, valid, cth, sth, sigma_m, sigma_rel, r, sig, x, y, vi, step):
    """Fill the caller's (N,) arrays: `r` the valid ranges (float64, NaN elsewhere), `sig`
    their noise max(sigma_m, sigma_rel r) (0 range without a return), `x`, `y` the returns
    in the laser frame; `vi` the valid beams' indices and `step` the distance between
    consecutive returns (their first m and m - 1 entries). Returns m."""
    n = ranges.shape[0]
    m = 0
    for i in range(n):
        if valid[i]:
            ri = np.float64(ranges[i])
            vi[m] = i
            m += 1
        else:
            ri = np.nan
        r[i] = ri
        t = sigma_rel * (ri if math.isfinite(ri) else 0.0)
        # numpy's maximum: NaN from either side, else the first when not smaller
        if math.isnan(sigma_m) or math.isnan(t):
            sig[i] = np.nan
        elif sigma_m >= t:
            sig[i] = sigma_m
        else:
            sig[i] = t
        x[i] = ri * cth[i]
        y[i] = ri * sth[i]
    for k in range(m - 1):
        a, b = vi[k], vi[k + 1]
        step[k] = math.hypot(x[b] - x[a], y[b] - y[a])
    return m


@njit(cache=True, nogil=True, error_model="numpy")
def scan_surfaces(vi, r, sig, step, per_m, max_gap_beams, n_sigma, n):
    """(first, last, surface) of the surfaces over the m >= 1 returns `vi` (see
    :func:`.detectors.single_scan.scan_geometry`): consecutive returns are linked when at
    most max_gap_beams + 1 beams apart and no farther than the breakpoint rule allows."""
    m = vi.shape[0]
    new = np.empty(m, dtype=np.bool_)
    new[0] = True
    n_new = 1
    for k in range(m - 1):
        gap = vi[k + 1] - vi[k]
        link = False
        if gap <= 1 + max_gap_beams:
            allowed = r[vi[k]] * per_m[gap] + n_sigma * sig[vi[k]]
            link = step[k] <= allowed
        new[k + 1] = not link
        n_new += not link
    first = np.empty(n_new, dtype=np.int64)
    last = np.empty(n_new, dtype=np.int64)
    surface = np.full(n, -1, dtype=np.int64)
    s = -1
    for k in range(m):
        if new[k]:
            s += 1
            first[s] = k
            if s > 0:
                last[s - 1] = k - 1
        surface[vi[k]] = s
    last[n_new - 1] = m - 1
    return first, last, surface


@njit(cache=True, nogil=True, error_model="numpy")
def scan_jumps(vi, r, first, last, n, full, max_gap_beams, min_depth_m):
    """(left, right) of :func:`.detectors.single_scan.jumps` over m >= 1 returns: whether the
    next return outward from each surface's first / last one, within max_gap_beams + 1
    beams, lies more than `min_depth_m` farther along its beam."""
    m = vi.shape[0]
    k = first.shape[0]
    left = np.empty(k, dtype=np.bool_)
    right = np.empty(k, dtype=np.bool_)
    for s in range(k):
        nxt = last[s] + 1
        prv = first[s] - 1
        if full:
            nxt, prv = nxt % m, prv % m
            gap_r = (vi[nxt] - vi[last[s]]) % n
            gap_l = (vi[first[s]] - vi[prv]) % n
            has_r = has_l = True
        else:
            has_r, has_l = nxt < m, prv >= 0
            nxt, prv = min(nxt, m - 1), max(prv, 0)
            gap_r = vi[nxt] - vi[last[s]]
            gap_l = vi[first[s]] - vi[prv]
        right[s] = (has_r and 1 <= gap_r <= max_gap_beams + 1
                    and r[vi[nxt]] - r[vi[last[s]]] > min_depth_m)
        left[s] = (has_l and 1 <= gap_l <= max_gap_beams + 1
                   and r[vi[prv]] - r[vi[first[s]]] > min_depth_m)
    return left, right
