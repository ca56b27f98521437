"""The compiled kernels (numba, compiled on first use and cached on disk).

Import this module only through :mod:`.kernels`, which decides whether numba is used at all.
Every kernel performs the same IEEE-754 operations in the same order as the numpy path it
replaces, so the results are bit-identical (the tests run both paths against the loop
references and against each other):

- sums follow numpy's pairwise summation (blocks of at most 128 values summed with 8
  accumulators, halves split at a multiple of 8), so mean and variance are numpy's to the bit;
- no fast-math: LLVM neither reassociates nor contracts a * b + c into one fused multiply-add;
- float32 ranges are widened to float64 exactly before any arithmetic;
- numpy's error model: a division by zero gives inf or NaN as in numpy, it does not raise.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["cross_counts", "cross_detail", "geo_row", "median5_inconsistent"]

_PW_BLOCK = 128  # numpy's PW_BLOCKSIZE


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _block(a, start, n):
    """numpy's pairwise sum of one block of n <= 128 terms."""
    if n < 8:
        res = 0.0
        for i in range(start, start + n):
            res += a[i]
        return res
    r0 = a[start]
    r1 = a[start + 1]
    r2 = a[start + 2]
    r3 = a[start + 3]
    r4 = a[start + 4]
    r5 = a[start + 5]
    r6 = a[start + 6]
    r7 = a[start + 7]
    i = 8
    stop = n - n % 8
    while i < stop:
        j = start + i
        r0 += a[j]
        r1 += a[j + 1]
        r2 += a[j + 2]
        r3 += a[j + 3]
        r4 += a[j + 4]
        r5 += a[j + 5]
        r6 += a[j + 6]
        r7 += a[j + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[start + i]
        i += 1
    return res


_STACK = 64  # pairwise tree depth bound (n < 2^63)


@njit(cache=True, nogil=True, error_model="numpy")
def _pairwise(a, n, st):
    """numpy's pairwise sum of a[:n]; `st` is scratch of at least 3 * _STACK floats.

    numpy recurses: sum(a, n) = sum(a, n2) + sum(a + n2, n - n2) with n2 = n // 2 rounded
    down to a multiple of 8, down to blocks of at most 128. The same tree walked with an
    explicit stack (numba's on-disk cache does not handle recursive functions), held in the
    caller's scratch so the walk allocates nothing. Entry j: st[3j] start, st[3j + 1] length
    (negated once the left half is summed), st[3j + 2] that left half's sum.
    """
    if n <= _PW_BLOCK:
        return _block(a, 0, n)
    sp = 1
    st[0] = 0.0
    st[1] = n
    while True:
        s0 = np.int64(st[3 * sp - 3])
        m = np.int64(st[3 * sp - 2])
        if m > _PW_BLOCK:
            h = m // 2
            h -= h % 8
            st[3 * sp] = s0
            st[3 * sp + 1] = h
            sp += 1
            continue
        val = _block(a, s0, m)
        sp -= 1
        while sp > 0:
            pm = np.int64(st[3 * sp - 2])
            if pm > 0:
                # the left half is val: descend into the right half
                st[3 * sp - 2] = -pm
                st[3 * sp - 1] = val
                h = pm // 2
                h -= h % 8
                st[3 * sp] = np.int64(st[3 * sp - 3]) + h
                st[3 * sp + 1] = pm - h
                sp += 1
                break
            val = st[3 * sp - 1] + val
            sp -= 1
        if sp == 0:
            return val


@njit(cache=True, nogil=True, error_model="numpy")
def geo_row(x, r_min, r_max, alpha, var_max):
    """R_geo of one scan (absolute variance, validity floor 1) and its valid mask.

    Returns (r_geo, v, var, n_valid, valid); `x` float32 or float64 ranges, N >= 1.
    """
    n = x.shape[0]
    valid = np.empty(n, dtype=np.bool_)
    # the masked terms, 0 where not valid (numpy's where), then the pairwise walk's scratch
    buf = np.empty(n + 3 * _STACK, dtype=np.float64)
    t = buf[:n]
    st = buf[n:]
    n_valid = 0
    # branch-free bodies (`&`, selects) so that LLVM vectorises both passes
    for i in range(n):
        b = np.float64(x[i])
        ok = (b > r_min) & (b < r_max)
        valid[i] = ok
        t[i] = b if ok else 0.0
        n_valid += np.int64(ok)
    n_safe = max(n_valid, 1)
    mean = _pairwise(t, n, st) / n_safe
    for i in range(n):
        d = t[i] - mean
        d = d if valid[i] else 0.0
        t[i] = d * d
    var = _pairwise(t, n, st) / n_safe
    if math.isnan(var):
        var = math.inf  # only reachable by float64 overflow
    v = n_valid / n
    s = max(0.0, 1.0 - var / var_max) if n_valid >= 2 else 0.0
    return min(alpha * v + (1.0 - alpha) * s, 1.0), v, var, n_valid, valid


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
def cross_detail(ranges, valid, cand, dz, au, av, tz, bu, bv, cu, cv, min_z, width, height,
                 image, window, mm, threshold):
    """Per-beam comparison of the comparable beams: (beam, row, col, z, d_cam, agree).

    A beam is comparable when it is valid, z > min_z, its rounded pixel is inside the image
    and the window around it holds a valid pixel.
    """
    ks, rows, cols, z, d_cam = _window_medians(ranges, valid, cand, dz, au, av, tz, bu, bv,
                                               cu, cv, min_z, width, height, image, window, mm)
    agree = np.empty(ks.shape[0], dtype=np.bool_)
    for j in range(ks.shape[0]):
        agree[j] = abs(z[j] - d_cam[j]) < threshold
    return cand[ks], rows, cols, z, d_cam, agree


@njit(cache=True, nogil=True, error_model="numpy")
def cross_counts(ranges, valid, cand, dz, au, av, tz, bu, bv, cu, cv, min_z, width, height,
                 image, window, mm, threshold):
    """(n_compare, n_agree) of R_cross over the candidate beams `cand` (as `cross_detail`)."""
    ks, _, _, z, d_cam = _window_medians(ranges, valid, cand, dz, au, av, tz, bu, bv, cu, cv,
                                         min_z, width, height, image, window, mm)
    n_agree = 0
    for j in range(ks.shape[0]):
        if abs(z[j] - d_cam[j]) < threshold:
            n_agree += 1
    return ks.shape[0], n_agree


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
        lo = _fmax(_fmin(a, b), _fmin(c, d))
        hi = _fmin(_fmax(a, b), _fmax(c, d))
        med[i] = _fmax(_fmin(lo, hi), _fmin(_fmax(lo, hi), e))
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


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _fmin(a, b):
    # numpy.fmin: a NaN operand yields the other one
    if math.isnan(a):
        return b
    if math.isnan(b):
        return a
    return a if a <= b else b


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _fmax(a, b):
    if math.isnan(a):
        return b
    if math.isnan(b):
        return a
    return a if a >= b else b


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


@njit(cache=True, nogil=True, error_model="numpy")
def degrade(ranges, valid, noise):
    """The gate's DEGRADED output: a float32 copy of `ranges` with noise[j] added to the j-th
    valid beam, in float64 and rounded to float32 once (numpy's
    ``out[valid] = ranges[valid].astype(float64) + noise`` in one pass)."""
    n = ranges.shape[0]
    out = np.empty(n, dtype=np.float32)
    j = 0
    for i in range(n):
        if valid[i]:
            out[i] = np.float32(np.float64(ranges[i]) + noise[j])
            j += 1
        else:
            out[i] = np.float32(ranges[i])
    return out


# --- map-less odom evidence grid (core/odom_grid.py) -----------------------------------------
# The grid's update (a scan's returns and pass-throughs added or forgotten) and the sampling of
# every beam every cell length against it. Same operations as the numpy path in odom_grid.py:
# the float32 direction sums add each value in index order (np.add.at's order; a float32 sum
# computed in float64 and rounded is the correctly rounded float32 sum), sample positions are
# ox + d * cos(phi) with numpy's own cos / sin passed in, cells floor(x * (1 / cell)).


@njit(cache=True, nogil=True, error_model="numpy")
def odom_apply(hits, passes, dir_c, dir_s, any_mask, ox0, oy0, n, gx, gy, bins, c, s,
               px, py, pbin, sign):
    """Add (sign +1) or forget (-1) one scan's returns and pass-throughs (global cells)."""
    one = np.uint64(1)
    for i in range(gx.shape[0]):
        lx = gx[i] - ox0
        ly = gy[i] - oy0
        if lx < 0 or lx >= n or ly < 0 or ly >= n:
            continue
        cell = ly * n + lx
        b = bins[i]
        if sign > 0:
            hits[cell, b] += 1
            any_mask[cell] |= one << np.uint64(b)
        else:
            hits[cell, b] -= 1
            if hits[cell, b] == 0:
                any_mask[cell] &= ~(one << np.uint64(b))
        dir_c[cell] += sign * c[i]
        dir_s[cell] += sign * s[i]
    for i in range(px.shape[0]):
        lx = px[i] - ox0
        ly = py[i] - oy0
        if lx < 0 or lx >= n or ly < 0 or ly >= n:
            continue
        if sign > 0:
            passes[ly * n + lx, pbin[i]] += 1
        else:
            passes[ly * n + lx, pbin[i]] -= 1


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _odom_cell(ox, oy, cphi, sphi, d, inv, ox0, oy0, n):
    gx = np.int64(math.floor((ox + d * cphi) * inv))
    gy = np.int64(math.floor((oy + d * sphi) * inv))
    lx = gx - ox0
    ly = gy - oy0
    if lx < 0 or lx >= n or ly < 0 or ly >= n:
        return gx, gy, np.int64(-1)
    return gx, gy, ly * n + lx


@njit(cache=True, nogil=True, error_model="numpy")
def odom_crossings(ox, oy, cphi, sphi, n_s, bins, cell_m, ox0, oy0, n, nb, full, hits, passes,
                   any_mask, thr, hit_share, free_cells, flagged, first_loc, first_d,
                   pgx, pgy, pbin):
    """Sample each ray every cell length (n_s[i] samples at (j + 0.5) cell_m); per surface
    threshold thr[t], flag the rays crossing a narrow-band surface cell away from their own
    direction and none near it, followed by `free_cells` cells without returns (see
    odom_grid.crossings). Writes the pass-throughs of cells with returns into pgx, pgy, pbin
    and returns their count."""
    inv = 1.0 / cell_m
    one = np.uint64(1)
    nbu = np.uint64(nb)
    zero = np.uint64(0)
    nt = thr.shape[0]
    m = 0
    for i in range(ox.shape[0]):
        b = bins[i]
        near = (one << np.uint64(b)) | (one << np.uint64((b + 1) % nb)) \
            | (one << np.uint64((b + nb - 1) % nb))
        done = 0
        for j in range(n_s[i]):
            d = (j + 0.5) * cell_m
            gx, gy, cell = _odom_cell(ox[i], oy[i], cphi[i], sphi[i], d, inv, ox0, oy0, n)
            if cell < 0 or any_mask[cell] == zero:
                continue
            pgx[m] = gx
            pgy[m] = gy
            pbin[m] = b
            m += 1
            if done == nt:
                continue
            out = True
            for k in range(1, free_cells + 1):
                if j + k >= n_s[i]:
                    out = False
                    break
                d2 = (j + k + 0.5) * cell_m
                _, _, c2 = _odom_cell(ox[i], oy[i], cphi[i], sphi[i], d2, inv, ox0, oy0, n)
                if c2 < 0 or any_mask[c2] != zero:
                    out = False
                    break
            if not out:
                continue
            for t in range(nt):
                if flagged[t, i]:
                    continue
                hm = zero
                for k in range(nb):
                    h = hits[cell, k]
                    if h >= thr[t] and h >= hit_share * (h + passes[cell, k]):
                        hm |= one << np.uint64(k)
                pc = 0
                x = hm
                while x != zero:
                    x &= x - one
                    pc += 1
                rot = ((hm << one) | (hm >> (nbu - one))) & full
                narrow = pc == 1 or (pc == 2 and (hm & rot) != zero)
                if narrow and (hm & ~near) != zero and (hm & near) == zero:
                    flagged[t, i] = True
                    first_loc[t, i] = cell
                    first_d[t, i] = d
                    done += 1
    return m
