"""The simulator's compiled kernels: the LiDAR's ray / segment cast and the depth camera's
painting and millimetre conversion (numba, compiled on first use and cached on disk).

Import only through :func:`.kernels.compiled`, which follows the package's kernel switch
(:mod:`sentinel_slam.core.kernels`). Each kernel performs the float32 operations of the numpy
path it replaces in the same order, so the results are bit-identical (tests/sim/test_kernels.py).
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["cast_all", "depth_mm", "paint_columns"]


@njit(cache=True, nogil=True, error_model="numpy")
def paint_columns(img, value, top, bot, r0, r1):
    """img[r, c] = value[c] for the rows r0 <= r < r1 with top[c] <= r <= bot[c]: numpy's
    ``copyto(img[r0:r1], value[None, :], where=(rows >= top) & (rows <= bot))`` in one pass."""
    w = img.shape[1]
    for r in range(r0, r1):
        for c in range(w):
            if top[c] <= r <= bot[c]:
                img[r, c] = value[c]


@njit(cache=True, nogil=True, error_model="numpy")
def depth_mm(img, noise, fac, use_fac):
    """uint16 millimetres of a metre image with its noise: the float32 operations of the numpy
    expression ``clip(img * img * noise [* fac] + img * 1000 + 0.5, 0, 65535)`` in its order,
    truncated to uint16, in one pass (no temporaries)."""
    h, w = img.shape
    out = np.empty((h, w), dtype=np.uint16)
    k = np.float32(1000.0)
    half = np.float32(0.5)
    lo = np.float32(0.0)
    hi = np.float32(65535.0)
    for r in range(h):
        for c in range(w):
            z = img[r, c]
            mm = z * z
            mm *= noise[r, c]
            if use_fac:
                mm *= fac[r, c]
            mm += z * k
            mm += half
            # numpy.clip then the cast; a NaN (never rendered) would become 0 either way
            mm = mm if mm > lo else lo
            mm = mm if mm < hi else hi
            out[r, c] = np.uint16(mm)
    return out


@njit(cache=True, nogil=True, error_model="numpy")
def cast_all(oxc, oyc, dxc, dyc, px, py, ex, ey, eps_t):
    """`sim.geometry.cast_all`'s (N, S) float32 ray parameters: the same float32 operations in
    the same order per (ray, segment) pair, without the (N, S) temporaries. Inputs are the
    float32 columns it builds (origins relative to the first ray's, segment starts and edge
    vectors); `eps_t` is its minimum ray parameter rounded to float32."""
    n, m = oxc.shape[0], px.shape[0]
    out = np.empty((n, m), dtype=np.float32)
    one = np.float32(1.0)
    for i in range(n):
        ox, oy, dx, dy = oxc[i], oyc[i], dxc[i], dyc[i]
        for j in range(m):
            qx = px[j] - ox
            qy = py[j] - oy
            den = dx * ey[j]
            den -= dy * ex[j]
            inv = one / den
            t = qx * ey[j]
            t -= qy * ex[j]
            t *= inv
            s = qx * dy
            s -= qy * dx
            s *= inv
            ok = (s >= 0.0) & (s <= 1.0) & (t > eps_t)
            out[i, j] = t if ok else np.inf
    return out

