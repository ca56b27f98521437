"""R_cross's compiled kernels: the projection of the candidate beams into the depth image and
the window medians (:mod:`.cross_modal` calls them through :func:`.kernels.compiled`).

Every kernel performs the same IEEE-754 operations in the same order as the numpy path it
replaces (see :mod:`.kernels_numba` for the rules), so the results are bit-identical.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["cross_counts", "cross_detail"]


@njit(cache=True, nogil=True, error_model="numpy")
def _project(ranges, cand, dz, au, av, tz, bu, bv, cu, cv):
    """z, u, v of every candidate beam: the numpy path's operations in its order, in one
    branch-free loop (so LLVM vectorises the divisions; IEEE division is exact either way)."""
    m = cand.shape[0]
    z = np.empty(m, dtype=np.float64)
    u = np.empty(m, dtype=np.float64)
    v = np.empty(m, dtype=np.float64)
    for k in range(m):
        d = np.float64(ranges[cand[k]])
        zk = d * dz[k]
        zk += tz
        uk = d * au[k]
        uk += bu
        uk /= zk
        vk = d * av[k]
        vk += bv
        vk /= zk
        z[k] = zk
        u[k] = uk + cu
        v[k] = vk + cv
    return z, u, v


@njit(cache=True, nogil=True, error_model="numpy")
def _window_medians(ranges, valid, cand, dz, au, av, tz, bu, bv, cu, cv, min_z, width,
                    height, image, window, mm):
    """(k, row, col, z, d_cam) of the comparable candidates, k their index in `cand`.

    Three passes, so the image reads do not wait on one another: project every candidate,
    gather the raw windows of the ones inside the image into one block (pixels outside the
    image read as invalid), then sort each window's valid values and take the middle.
    16UC1 (`mm`): median in millimetres, (a + b) / 2000 in float64 as the numpy path;
    32FC1: valid = finite and > 0, (a + b) / 2 in float64 of the two middle values.
    """
    z, u, v = _project(ranges, cand, dz, au, av, tz, bu, bv, cu, cv)
    m = cand.shape[0]
    keep = np.empty(m, dtype=np.intp)
    rows = np.empty(m, dtype=np.intp)
    cols = np.empty(m, dtype=np.intp)
    n = 0
    for k in range(m):
        uk, vk = u[k], v[k]
        if (valid[cand[k]] and z[k] > min_z and uk >= 0.0 and uk < width and vk >= 0.0
                and vk < height):
            keep[n] = k
            rows[n] = int(vk)  # truncation of a non-negative value: floor
            cols[n] = int(uk)
            n += 1
    half = window // 2
    side = 2 * half + 1
    w2 = side * side
    raw = np.empty((n, w2), dtype=image.dtype)
    for j in range(n):
        r0, c0 = rows[j] - half, cols[j] - half
        inside = r0 >= 0 and c0 >= 0 and r0 + side <= height and c0 + side <= width
        t = 0
        for dr in range(side):
            for dc in range(side):
                if inside:
                    raw[j, t] = image[r0 + dr, c0 + dc]
                else:
                    r, c = r0 + dr, c0 + dc
                    if r >= 0 and r < height and c >= 0 and c < width:
                        raw[j, t] = image[r, c]
                    else:
                        raw[j, t] = 0  # invalid in both encodings
                t += 1
    d_cam = np.empty(n, dtype=np.float64)
    out = 0
    for j in range(n):
        c = 0
        for t in range(w2):
            p = raw[j, t]
            if mm:
                ok = p != 0
            else:
                ok = p > 0 and p < np.inf
            if ok:
                # insertion sort into the front of the row (positions < t are done)
                q = c
                while q > 0 and raw[j, q - 1] > p:
                    raw[j, q] = raw[j, q - 1]
                    q -= 1
                raw[j, q] = p
                c += 1
        if c == 0:
            continue
        a = np.float64(raw[j, (c - 1) // 2])
        a += np.float64(raw[j, c // 2])
        keep[out] = keep[j]
        rows[out] = rows[j]
        cols[out] = cols[j]
        d_cam[out] = a / 2000.0 if mm else a / 2.0
        out += 1
    ks = keep[:out]
    return ks, rows[:out], cols[:out], z[ks], d_cam[:out]


@njit(cache=True, nogil=True, error_model="numpy")
def _medians3(ranges, valid, cand, dz, au, av, tz, bu, bv, cu, cv, min_z, width, height,
              image, mm):
    """(k, row, col, z, d_cam, n): `_window_medians` for the 3x3 window; the first n entries
    are the beams that land in the image, k their index in `cand`, d_cam NaN where the
    window holds no valid pixel.

    The numpy path's arithmetic: invalid pixels as 0, all nine sorted, the two middle ones
    of the c valid values at 9 - c + (c - 1) // 2 and 9 - c + c // 2, averaged in float64
    (16UC1 in millimetres, / 2000). Two passes: the first gathers each beam's nine pixels
    into nine rows (one per window position); the second sorts every column with a fixed
    25-comparator network of min / max (it sorts every 0-1 input, hence every input; the
    tests compare it with numpy's sort on windows of every valid count), which has no
    data-dependent branch, so LLVM runs it on 8 or 16 beams per vector instruction. An
    insertion sort per window mispredicts on nearly every pixel.
    """
    z, u, v = _project(ranges, cand, dz, au, av, tz, bu, bv, cu, cv)
    m = cand.shape[0]
    keep = np.empty(m, dtype=np.intp)
    rows = np.empty(m, dtype=np.intp)
    cols = np.empty(m, dtype=np.intp)
    zk = np.empty(m, dtype=np.float64)
    keys = np.zeros((9, m), dtype=image.dtype)  # 0 = invalid, sorts before every valid one
    n = 0
    for k in range(m):
        uk, vk = u[k], v[k]
        if not (valid[cand[k]] and z[k] > min_z and uk >= 0.0 and uk < width and vk >= 0.0
                and vk < height):
            continue
        row = int(vk)  # truncation of a non-negative value: floor
        col = int(uk)
        inside = row >= 1 and col >= 1 and row + 2 <= height and col + 2 <= width
        t = 0
        for r in range(row - 1, row + 2):
            for c in range(col - 1, col + 2):
                if inside or (r >= 0 and r < height and c >= 0 and c < width):
                    q = image[r, c]
                    # valid: 16UC1 non-zero; 32FC1 finite and > 0 (no NaN reaches the sort)
                    if (q > 0) & (q < np.inf):
                        keys[t, n] = q
                t += 1
        keep[n] = k
        rows[n] = row
        cols[n] = col
        zk[n] = z[k]
        n += 1
    d_cam = np.empty(n, dtype=np.float64)
    k0, k1, k2, k3, k4 = keys[0], keys[1], keys[2], keys[3], keys[4]
    k5, k6, k7, k8 = keys[5], keys[6], keys[7], keys[8]
    for j in range(n):
        p0, p1, p2, p3, p4 = k0[j], k1[j], k2[j], k3[j], k4[j]
        p5, p6, p7, p8 = k5[j], k6[j], k7[j], k8[j]
        c = (np.int32(p0 != 0) + np.int32(p1 != 0) + np.int32(p2 != 0) + np.int32(p3 != 0)
             + np.int32(p4 != 0) + np.int32(p5 != 0) + np.int32(p6 != 0) + np.int32(p7 != 0)
             + np.int32(p8 != 0))
        p0, p3 = min(p0, p3), max(p0, p3)
        p1, p7 = min(p1, p7), max(p1, p7)
        p2, p5 = min(p2, p5), max(p2, p5)
        p4, p8 = min(p4, p8), max(p4, p8)
        p0, p7 = min(p0, p7), max(p0, p7)
        p2, p4 = min(p2, p4), max(p2, p4)
        p3, p8 = min(p3, p8), max(p3, p8)
        p5, p6 = min(p5, p6), max(p5, p6)
        p0, p2 = min(p0, p2), max(p0, p2)
        p1, p3 = min(p1, p3), max(p1, p3)
        p4, p5 = min(p4, p5), max(p4, p5)
        p7, p8 = min(p7, p8), max(p7, p8)
        p1, p4 = min(p1, p4), max(p1, p4)
        p3, p6 = min(p3, p6), max(p3, p6)
        p5, p7 = min(p5, p7), max(p5, p7)
        p0, p1 = min(p0, p1), max(p0, p1)
        p2, p4 = min(p2, p4), max(p2, p4)
        p3, p5 = min(p3, p5), max(p3, p5)
        p6, p8 = min(p6, p8), max(p6, p8)
        p2, p3 = min(p2, p3), max(p2, p3)
        p4, p5 = min(p4, p5), max(p4, p5)
        p6, p7 = min(p6, p7), max(p6, p7)
        p1, p2 = min(p1, p2), max(p1, p2)
        p3, p4 = min(p3, p4), max(p3, p4)
        p5, p6 = min(p5, p6), max(p5, p6)
        # the middle two of the c valid values (sorted to the end, after the invalid 0s)
        lo = p4 if c >= 8 else (p5 if c >= 6 else (p6 if c >= 4 else (p7 if c >= 2 else p8)))
        hi = p4 if c >= 9 else (p5 if c >= 7 else (p6 if c >= 5 else (p7 if c >= 3 else p8)))
        a = np.float64(lo) + np.float64(hi)
        a = a / 2000.0 if mm else a / 2.0
        d_cam[j] = a if c > 0 else math.nan
    return keep, rows, cols, zk, d_cam, n


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _unpack(coef, consts):
    """The arguments of `cross_counts` / `cross_detail` in one block: `coef` rows dz, au, av
    of the candidate beams; `consts` tz, bu, bv, cu, cv, min_z, width, height, window,
    agree threshold (the integers exact in float64)."""
    return (coef[0], coef[1], coef[2], consts[0], consts[1], consts[2], consts[3], consts[4],
            consts[5], int(consts[6]), int(consts[7]), int(consts[8]), consts[9])


@njit(cache=True, nogil=True, error_model="numpy")
def cross_detail(ranges, valid, cand, coef, image, consts, mm):
    """Per-beam comparison of the comparable beams: (beam, row, col, z, d_cam, agree).

    A beam is comparable when it is valid, z > min_z, its rounded pixel is inside the image
    and the window around it holds a valid pixel. `coef` and `consts` as in `_unpack`; `mm`
    True for 16UC1.
    """
    dz, au, av, tz, bu, bv, cu, cv, min_z, width, height, window, threshold = _unpack(coef,
                                                                                     consts)
    if window == 3:
        keep, rows, cols, zk, d3, _ = _medians3(ranges, valid, cand, dz, au, av, tz, bu, bv, cu,
                                                cv, min_z, width, height, image, mm)
        has = np.flatnonzero(~np.isnan(d3))
        ks, rows, cols, z, d_cam = keep[has], rows[has], cols[has], zk[has], d3[has]
    else:
        ks, rows, cols, z, d_cam = _window_medians(ranges, valid, cand, dz, au, av, tz, bu,
                                                   bv, cu, cv, min_z, width, height, image,
                                                   window, mm)
    agree = np.empty(ks.shape[0], dtype=np.bool_)
    for j in range(ks.shape[0]):
        agree[j] = abs(z[j] - d_cam[j]) < threshold
    return cand[ks], rows, cols, z, d_cam, agree


@njit(cache=True, nogil=True, error_model="numpy")
def cross_counts(ranges, valid, cand, coef, image, consts, mm):
    """(n_compare, n_agree) of R_cross over the candidate beams `cand` (arguments as
    `cross_detail`)."""
    dz, au, av, tz, bu, bv, cu, cv, min_z, width, height, window, threshold = _unpack(coef,
                                                                                     consts)
    if window == 3:
        _, _, _, zk, d3, n = _medians3(ranges, valid, cand, dz, au, av, tz, bu, bv, cu, cv,
                                       min_z, width, height, image, mm)
        n_compare = 0
        n_agree = 0
        for j in range(n):
            d = d3[j]
            ok = not math.isnan(d)
            n_compare += np.int64(ok)
            n_agree += np.int64(ok & (abs(zk[j] - d) < threshold))
        return n_compare, n_agree
    ks, _, _, z, d_cam = _window_medians(ranges, valid, cand, dz, au, av, tz, bu, bv, cu, cv,
                                         min_z, width, height, image, window, mm)
    n_agree = 0
    for j in range(ks.shape[0]):
        if abs(z[j] - d_cam[j]) < threshold:
            n_agree += 1
    return ks.shape[0], n_agree

