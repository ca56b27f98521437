"""Compiled hot loops of the localizability detector (numba, compiled on first use, cached).

Import only through :func:`.localizability.kernels`, which follows the package's kernel switch
(:mod:`..kernels`: ``SENTINEL_KERNELS=numpy`` or no numba = the numpy path). The same
arithmetic as the numpy path, in one pass; sums are taken in a different order, so results
agree with it to rounding (tested against the same plain-loop reference, to 1e-6).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["information", "patches", "strengths"]


@njit(cache=True, nogil=True)
def patches(ranges, valid, cos_a, sin_a, b, sigma_m, sigma_rel, n_sigma, min_points):
    """Line fit of every block of `b` beams. Returns (k, out) with out[:, :k] the rows m, cx,
    cy, nx, ny, sigma_r, sigma_n of the k blocks that are surfaces."""
    n = ranges.shape[0]
    nb = (n + b - 1) // b
    out = np.empty((7, nb))
    k = 0
    for blk in range(nb):
        lo = blk * b
        hi = min(lo + b, n)
        m = 0
        sx = 0.0
        sy = 0.0
        sxx = 0.0
        syy = 0.0
        sxy = 0.0
        for i in range(lo, hi):
            if valid[i]:
                r = np.float64(ranges[i])
                x = r * cos_a[i]
                y = r * sin_a[i]
                m += 1
                sx += x
                sy += y
                sxx += x * x
                syy += y * y
                sxy += x * y
        if m < min_points:
            continue
        mx = sx / m
        my = sy / m
        cxx = sxx / m - mx * mx
        cyy = syy / m - my * my
        cxy = sxy / m - mx * my
        half_tr = 0.5 * (cxx + cyy)
        root = math.sqrt(0.25 * (cxx - cyy) ** 2 + cxy * cxy)
        lam_s = half_tr - root
        lam_b = half_tr + root
        sig = max(sigma_m, sigma_rel * math.hypot(mx, my))
        var_r = sig * sig
        ax = cxy
        ay = lam_s - cxx
        bx = lam_s - cyy
        by = cxy
        if ax * ax + ay * ay >= bx * bx + by * by:
            nx, ny = ax, ay
        else:
            nx, ny = bx, by
        norm = math.hypot(nx, ny)
        if not (lam_s <= n_sigma * n_sigma * var_r and lam_b >= 4.0 * var_r and norm > 0.0):
            continue
        out[0, k] = m
        out[1, k] = mx
        out[2, k] = my
        out[3, k] = nx / norm
        out[4, k] = ny / norm
        out[5, k] = sig
        out[6, k] = sig / (math.sqrt(m * lam_b) * (1.0 - var_r / lam_b))
        k += 1
    return k, out


@njit(cache=True, nogil=True)
def strengths(jac, jac_perp, w, sig_n, dirs, z, tolerance_m):
    """Filtered information along each row of `dirs` -> min(1, tolerance sqrt(lambda))."""
    nd = dirs.shape[0]
    kk = jac.shape[1]
    out = np.empty(nd)
    half_pi = 0.5 * math.pi
    for d in range(nd):
        d0, d1, d2 = dirs[d, 0], dirs[d, 1], dirs[d, 2]
        lam = 0.0
        for j in range(kk):
            bound = z * sig_n[j]
            if bound >= half_pi:
                continue
            a = d0 * jac[0, j] + d1 * jac[1, j] + d2 * jac[2, j]
            ap = d0 * jac_perp[0, j] + d1 * jac_perp[1, j] + d2 * jac_perp[2, j]
            if abs(a) > math.tan(bound) * abs(ap):
                lam += a * a * w[j]
        out[d] = min(1.0, tolerance_m * math.sqrt(lam))
    return out


@njit(cache=True, nogil=True)
def information(k, pat):
    """Jacobians, their normal-angle derivatives, weights and the 3x3 information of the first
    k patches (rows of `pat` as :func:`patches` returns them)."""
    jac = np.empty((3, k))
    jac_perp = np.empty((3, k))
    w = np.empty(k)
    num = 0.0
    den = 0.0
    for j in range(k):
        num += pat[0, j] * (pat[1, j] * pat[1, j] + pat[2, j] * pat[2, j])
        den += pat[0, j]
    lever = math.sqrt(num / den)
    h = np.zeros((3, 3))
    for j in range(k):
        m, mx, my, nx, ny, sig = pat[0, j], pat[1, j], pat[2, j], pat[3, j], pat[4, j], pat[5, j]
        wj = m * 0.5 / (sig * sig)
        j0, j1, j2 = nx, ny, (mx * ny - my * nx) / lever
        jac[0, j], jac[1, j], jac[2, j] = j0, j1, j2
        jac_perp[0, j] = -ny
        jac_perp[1, j] = nx
        jac_perp[2, j] = (mx * nx + my * ny) / lever
        w[j] = wj
        h[0, 0] += wj * j0 * j0
        h[0, 1] += wj * j0 * j1
        h[0, 2] += wj * j0 * j2
        h[1, 1] += wj * j1 * j1
        h[1, 2] += wj * j1 * j2
        h[2, 2] += wj * j2 * j2
    h[1, 0] = h[0, 1]
    h[2, 0] = h[0, 2]
    h[2, 1] = h[1, 2]
    return jac, jac_perp, w, h
