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
from llvmlite import ir
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic

__all__ = ["cross_counts", "cross_detail", "geo_row", "median5_inconsistent", "pairwise_plan"]

_PW_BLOCK = 128  # numpy's PW_BLOCKSIZE


@intrinsic
def _lanes8(typingctx, a, start, stop):
    """numpy's 8-accumulator loop over a[start:stop] (stop - start a positive multiple of 8)
    on one <8 x double> vector: lane k adds a[start + k], a[start + 8 + k], ... in order,
    then the lanes combine as ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7)).

    A vector add is eight IEEE additions lane by lane, so this is numpy's arithmetic to the
    bit; numba's scalar code for the same loop (eight named accumulators) is not vectorised
    by LLVM and takes about 6x as long. On machines with narrower vectors LLVM splits the
    vector into 2 x 4 or 4 x 2 lanes, which changes nothing in the result.
    """
    if not (isinstance(a, types.Array) and a.dtype == types.float64 and a.layout == "C"
            and a.ndim == 1):
        return None
    sig = types.float64(a, types.intp, types.intp)

    def codegen(context, builder, signature, args):
        data = context.make_array(signature.args[0])(context, builder, args[0]).data
        lo, hi = args[1], args[2]
        vty = ir.VectorType(ir.DoubleType(), 8)

        def load(idx):
            ptr = builder.bitcast(builder.gep(data, [idx]), vty.as_pointer())
            return builder.load(ptr, align=8)

        acc = cgutils.alloca_once_value(builder, load(lo))
        eight = ir.Constant(lo.type, 8)
        with cgutils.for_range_slice(builder, builder.add(lo, eight), hi, eight) as (idx, _):
            builder.store(builder.fadd(builder.load(acc), load(idx)), acc)
        v = builder.load(acc)
        r = [builder.extract_element(v, ir.Constant(ir.IntType(32), k)) for k in range(8)]
        return builder.fadd(builder.fadd(builder.fadd(r[0], r[1]), builder.fadd(r[2], r[3])),
                            builder.fadd(builder.fadd(r[4], r[5]), builder.fadd(r[6], r[7])))

    return sig, codegen


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _block(a, start, n):
    """numpy's pairwise sum of the n <= 128 terms a[start:start + n] (`a` C-contiguous
    float64)."""
    if n < 8:
        res = 0.0
        for i in range(start, start + n):
            res += a[i]
        return res
    stop = start + n - n % 8
    res = _lanes8(a, start, stop)
    for i in range(stop, start + n):
        res += a[i]
    return res


def pairwise_plan(n: int) -> np.ndarray:
    """The leaves of numpy's pairwise summation tree over n terms, left to right, as an
    (L, 3) int64 array of (start, length, depth).

    numpy recurses: sum(a, n) = sum(a, n2) + sum(a + n2, n - n2) with n2 = n // 2 rounded
    down to a multiple of 8, down to blocks of at most 128. The tree depends on n only, so
    the caller builds it once per scan length (cached here) and the kernel walks the leaves
    (:func:`_pairwise`).
    """
    plan = _PLANS.get(n)
    if plan is None:
        leaves: list[tuple[int, int, int]] = []
        todo = [(0, n, 0)]
        while todo:
            s, m, d = todo.pop()
            if m <= _PW_BLOCK:
                leaves.append((s, m, d))
                continue
            h = m // 2
            h -= h % 8
            todo.append((s + h, m - h, d + 1))  # popped after the left half
            todo.append((s, h, d + 1))
        plan = np.array(leaves, dtype=np.int64).reshape(-1, 3)
        plan.flags.writeable = False
        if len(_PLANS) >= 64:
            _PLANS.clear()
        _PLANS[n] = plan
    return plan


_PLANS: dict[int, np.ndarray] = {}


@njit(cache=True, nogil=True, error_model="numpy")
def _pairwise(a, plan, vals, depths):
    """numpy's pairwise sum of `a` along its tree `plan` (:func:`pairwise_plan`);
    `vals` / `depths` are float64 / int64 scratch of at least the tree's depth + 1.

    The leaves are summed left to right; a finished subtree at depth d whose left sibling
    (the stack top, also at depth d) is done merges with it as left + right, exactly the
    additions of numpy's recursion.
    """
    sp = 0
    for j in range(plan.shape[0]):
        val = _block(a, plan[j, 0], plan[j, 1])
        d = plan[j, 2]
        while sp > 0 and depths[sp - 1] == d:
            sp -= 1
            val = vals[sp] + val
            d -= 1
        vals[sp] = val
        depths[sp] = d
        sp += 1
    return vals[0]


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
    mean = _pairwise(t, plan, vals, depths) / n_safe
    for i in range(n):
        # the same comparison again rather than a load of valid[i]: it keeps the body
        # free of byte loads, and the result is the same mask
        b = np.float64(x[i])
        ok = (b > r_min) & (b < r_max)
        d = b - mean
        t[i] = d * d if ok else 0.0
    var = _pairwise(t, plan, vals, depths) / n_safe
    if math.isnan(var):
        var = math.inf  # only reachable by float64 overflow
    v = n_valid / n
    s = max(0.0, 1.0 - var / var_max) if n_valid >= 2 else 0.0
    return min(alpha * v + (1.0 - alpha) * s, 1.0), v, var, n_valid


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


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _cos_sin_small(a):
    """odom_grid.cos_sin_small for one angle (the same Horner expressions)."""
    a2 = a * a
    c = 1.0 + a2 * (-1.0 / 2.0 + a2 * (1.0 / 24.0 + a2 * (-1.0 / 720.0 + a2 * (
        1.0 / 40320.0 + a2 * (-1.0 / 3628800.0 + a2 * (1.0 / 479001600.0))))))
    s = a * (1.0 + a2 * (-1.0 / 6.0 + a2 * (1.0 / 120.0 + a2 * (-1.0 / 5040.0 + a2 * (
        1.0 / 362880.0 + a2 * (-1.0 / 39916800.0 + a2 * (1.0 / 6227020800.0)))))))
    return c, s


@njit(cache=True, nogil=True, error_model="numpy")
def odom_sweep(period, x, y, yaw0, vx, vy, w, a0, inc, cy0, sy0, cth, sth, taylor_max, out):
    """odom_grid._sweep_numpy: every beam's firing pose and direction into out (8, n)."""
    n = cth.shape[0]
    big = n > 0 and abs(w * ((n - 1) * period)) > taylor_max
    for j in range(n):
        t = j * period
        turn = w * t
        half = 0.5 * w * t
        if big:
            cd = math.cos(turn)
            sd = math.sin(turn)
            ch = math.cos(half)
            sh = math.sin(half)
        else:
            cd, sd = _cos_sin_small(turn)
            ch, sh = _cos_sin_small(half)
        cm = cy0 * ch - sy0 * sh
        sm = sy0 * ch + cy0 * sh
        out[0, j] = x + t * (cm * vx - sm * vy)
        out[1, j] = y + t * (sm * vx + cm * vy)
        yaw = yaw0 + turn
        out[2, j] = yaw
        out[3, j] = yaw + a0 + j * inc
        cyaw = cy0 * cd - sy0 * sd
        syaw = sy0 * cd + cy0 * sd
        out[4, j] = cyaw * cth[j] - syaw * sth[j]
        out[5, j] = syaw * cth[j] + cyaw * sth[j]
        out[6, j] = cd
        out[7, j] = sd


@njit(cache=True, nogil=True, error_model="numpy")
def odom_apply(hits, passes, dir_c, dir_s, any_mask, occ, mom, ox0, oy0, n, gx, gy, bins, c, s,
               m, px, py, pbin, sign):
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
            occ[cell] = 1
        else:
            hits[cell, b] -= 1
            if hits[cell, b] == 0:
                any_mask[cell] &= ~(one << np.uint64(b))
                if any_mask[cell] == 0:
                    occ[cell] = 0
        dir_c[cell] += sign * c[i]
        dir_s[cell] += sign * s[i]
        for j in range(6):
            mom[cell, j] += sign * m[i, j]
    for i in range(px.shape[0]):
        lx = px[i] - ox0
        ly = py[i] - oy0
        if lx < 0 or lx >= n or ly < 0 or ly >= n:
            continue
        if sign > 0:
            passes[ly * n + lx, pbin[i]] += 1
        else:
            passes[ly * n + lx, pbin[i]] -= 1


@njit(cache=True, nogil=True, error_model="numpy")
def odom_any_near(occ, ox0, oy0, n, gx, gy, reach, seen):
    """OdomGrid.any_near: seen[i] = a cell within `reach` of (gx[i], gy[i]) has a return."""
    for i in range(gx.shape[0]):
        for ddy in range(-reach, reach + 1):
            ly = gy[i] + ddy - oy0
            if ly < 0 or ly >= n:
                continue
            for ddx in range(-reach, reach + 1):
                lx = gx[i] + ddx - ox0
                if 0 <= lx < n and occ[ly * n + lx] != 0:
                    seen[i] = True
                    break
            if seen[i]:
                break


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _odom_cell(ox, oy, cphi, sphi, d, inv, ox0, oy0, n):
    gx = np.int64(math.floor((ox + d * cphi) * inv))
    gy = np.int64(math.floor((oy + d * sphi) * inv))
    lx = gx - ox0
    ly = gy - oy0
    if lx < 0 or lx >= n or ly < 0 or ly >= n:
        return gx, gy, np.int64(-1)
    return gx, gy, ly * n + lx


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _through_extent(mom, dir_c, dir_s, cell, gx, gy, ox, oy, c, s, cell_m, margin):
    """odom_grid.through_extent for one sample (the same expressions)."""
    k = mom[cell, 0]
    mu = mom[cell, 1] / k
    mv = mom[cell, 2] / k
    vuu = mom[cell, 3] / k - mu * mu
    vvv = mom[cell, 4] / k - mv * mv
    vuv = mom[cell, 5] / k - mu * mv
    dc = np.float64(dir_c[cell])
    ds = np.float64(dir_s[cell])
    norm = math.sqrt(dc * dc + ds * ds)
    nx = dc / norm
    ny = ds / norm
    tx = -ny
    ty = nx
    var_t = tx * tx * vuu + ty * ty * vvv + 2.0 * tx * ty * vuv
    ext = math.sqrt(max(var_t, 0.0) * 3.0)
    ou = ox - gx * cell_m
    ov = oy - gy * cell_m
    un = c * nx + s * ny
    t = ((mu - ou) * nx + (mv - ov) * ny) / un
    qu = ou + t * c
    qv = ov + t * s
    tau = (qu - mu) * tx + (qv - mv) * ty
    return abs(un) > 1e-6 and abs(tau) <= ext + margin


@njit(cache=True, nogil=True, error_model="numpy")
def odom_crossings(ox, oy, cphi, sphi, n_s, bins, cell_m, ox0, oy0, n, nb, full, hits, passes,
                   occ, dir_c, dir_s, mom, extent_margin, thr, hit_share, free_cells,
                   flagged, first_loc, first_d, pgx, pgy, pbin):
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
            if cell < 0 or occ[cell] == 0:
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
                if c2 < 0 or occ[c2] != 0:
                    out = False
                    break
            if not out:
                continue
            if extent_margin < math.inf and not _through_extent(
                    mom, dir_c, dir_s, cell, gx, gy, ox[i], oy[i], cphi[i], sphi[i], cell_m,
                    extent_margin):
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


# --- map consistency: the ray cast against the map's walls and the pose refinement ----------
# (map_kernels.py calls these; the numpy path is map_consistency.cast_segments / _refine)

__all__ += ["map_cast", "map_rays", "map_refine", "segment_cells"]

_TWO_PI = 2.0 * math.pi


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _clip_hits(x0, y0, x1, y1, lx, ly, hx, hy):
    """Does the segment (x0, y0)-(x1, y1) meet the rectangle [lx, hx] x [ly, hy]
    (Liang-Barsky clip)?"""
    lo, hi = 0.0, 1.0
    dx, dy = x1 - x0, y1 - y0
    for p, q in ((-dx, x0 - lx), (dx, hx - x0), (-dy, y0 - ly), (dy, hy - y0)):
        if p == 0.0:
            if q < 0.0:
                return False
        else:
            r = q / p
            if p < 0.0:
                lo = max(lo, r)
            else:
                hi = min(hi, r)
            if lo > hi:
                return False
    return True


@njit(cache=True, nogil=True, error_model="numpy")
def segment_cells(seg, ox, oy, h, nx, ny, eps_m):
    """Which segments (S, 4) meet each cell of an (ny, nx) grid of `h`-metre cells whose corner
    is (ox, oy), every cell widened by `eps_m` on all sides (so a wall through a cell's edge or
    corner is listed in every cell there): CSR (start (nx ny + 1,) int64, items int32)."""
    start = np.zeros(nx * ny + 1, dtype=np.int64)
    for fill in range(2):
        if fill:
            for k in range(nx * ny):
                start[k + 1] += start[k]
            items = np.empty(start[nx * ny], dtype=np.int32)
            pos = start[:-1].copy()
        else:
            items = np.empty(0, dtype=np.int32)
            pos = start[:-1]
        for j in range(seg.shape[0]):
            x0, y0, x1, y1 = seg[j, 0], seg[j, 1], seg[j, 2], seg[j, 3]
            c0 = max(0, math.floor((min(x0, x1) - eps_m - ox) / h))
            c1 = min(nx - 1, math.floor((max(x0, x1) + eps_m - ox) / h))
            r0 = max(0, math.floor((min(y0, y1) - eps_m - oy) / h))
            r1 = min(ny - 1, math.floor((max(y0, y1) + eps_m - oy) / h))
            for r in range(r0, r1 + 1):
                ly = oy + r * h - eps_m
                for c in range(c0, c1 + 1):
                    lx = ox + c * h - eps_m
                    if _clip_hits(x0, y0, x1, y1, lx, ly, lx + h + 2 * eps_m,
                                  ly + h + 2 * eps_m):
                        k = r * nx + c
                        if fill:
                            items[pos[k]] = j
                            pos[k] += 1
                        else:
                            start[k + 1] += 1
    return start, items


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _mod_2pi(v):
    """numpy.mod(v, 2 pi) (fmod, then moved into [0, 2 pi) with numpy's sign rules; +0.0 for
    a zero remainder), without numba's general np.mod, which costs ~5x an atan2."""
    if -_TWO_PI < v < _TWO_PI:
        if v > 0.0:
            return v
        if v < 0.0:
            return v + _TWO_PI
        return 0.0
    return np.mod(v, _TWO_PI)


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _ray_seg(seg, j, ox, oy, cb, sb, eps_t):
    """map_consistency.cast_rays' ray parameter of segment j (inf where it is not hit), its
    operations in its order."""
    ax = seg[j, 0] - ox
    ay = seg[j, 1] - oy
    ex = seg[j, 2] - seg[j, 0]
    ey = seg[j, 3] - seg[j, 1]
    den = cb * ey - sb * ex
    t = (ax * ey - ay * ex) / den
    u = (ax * sb - ay * cb) / den
    if t > eps_t and u >= 0.0 and u <= 1.0:
        return t
    return np.inf


@njit(cache=True, nogil=True, error_model="numpy")
def _first_brute(seg, ox, oy, cb, sb, eps_t):
    best, best_j = np.inf, -1
    for j in range(seg.shape[0]):
        t = _ray_seg(seg, j, ox, oy, cb, sb, eps_t)
        if t < best:
            best, best_j = t, j
    return best_j


@njit(cache=True, nogil=True, error_model="numpy")
def _first_dda(seg, ox, oy, cb, sb, eps_t, wx, wy, wdx, wdy, start, items, gx0, gy0, h, nx,
               ny, margin_m):
    """The segment brute force would find (lowest index among equal first hits), testing only
    the segments listed in the cells the ray crosses, in order (Amanatides-Woo cell march in
    the map frame: origin (wx, wy), unit direction (wdx, wdy)); the ray parameters themselves
    are computed as brute force computes them (laser frame). Stops once the best hit lies
    `margin_m` before the current cell's exit: every cell a nearer hit could lie in has been
    seen."""
    # enter the grid's box [gx0, gx0 + nx h] x [gy0, gy0 + ny h] (slab test)
    t_in, t_out = 0.0, np.inf
    for o, d, lo, n in ((wx, wdx, gx0, nx), (wy, wdy, gy0, ny)):
        hi = lo + n * h
        if d == 0.0:
            if o < lo or o > hi:
                return -1
        else:
            ta, tb = (lo - o) / d, (hi - o) / d
            if ta > tb:
                ta, tb = tb, ta
            t_in = max(t_in, ta)
            t_out = min(t_out, tb)
    if t_in > t_out:
        return -1
    px, py = wx + t_in * wdx, wy + t_in * wdy
    c = min(max(math.floor((px - gx0) / h), 0), nx - 1)
    r = min(max(math.floor((py - gy0) / h), 0), ny - 1)
    sc = 1 if wdx > 0.0 else -1
    sr = 1 if wdy > 0.0 else -1
    if wdx != 0.0:
        tx = (gx0 + (c + (1 if wdx > 0.0 else 0)) * h - wx) / wdx
        dtx = h / abs(wdx)
    else:
        tx, dtx = np.inf, np.inf
    if wdy != 0.0:
        ty = (gy0 + (r + (1 if wdy > 0.0 else 0)) * h - wy) / wdy
        dty = h / abs(wdy)
    else:
        ty, dty = np.inf, np.inf
    best, best_j = np.inf, -1
    while True:
        k = r * nx + c
        for q in range(start[k], start[k + 1]):
            j = items[q]
            t = _ray_seg(seg, j, ox, oy, cb, sb, eps_t)
            if t < best or (t == best and j < best_j):
                best, best_j = t, j
        t_exit = min(tx, ty)
        if best + margin_m <= t_exit:
            return best_j
        if tx < ty:
            c += sc
            tx += dtx
            if c < 0 or c >= nx:
                return best_j
        else:
            r += sr
            ty += dty
            if r < 0 or r >= ny:
                return best_j


@njit(cache=True, nogil=True, error_model="numpy")
def map_rays(seg, x, y, yaw, cr, sr, ox, oy, eps_t, start, items, gx0, gy0, h, nx, ny,
             margin_m, t, sid):
    """map_consistency.cast_rays for scattered rays (laser frame at pose (x, y, yaw): origins
    ox, oy, directions cr, sr; `seg` the walls in that frame): the first wall each meets by
    the cell march (every wall when `items` is empty) and its ray parameter, as brute force
    computes them."""
    c, s = math.cos(yaw), math.sin(yaw)
    indexed = items.shape[0] > 0
    for i in range(cr.shape[0]):
        if indexed:
            j = _first_dda(seg, ox[i], oy[i], cr[i], sr[i], eps_t,
                           x + c * ox[i] - s * oy[i], y + s * ox[i] + c * oy[i],
                           c * cr[i] - s * sr[i], s * cr[i] + c * sr[i],
                           start, items, gx0, gy0, h, nx, ny, margin_m)
        else:
            j = _first_brute(seg, ox[i], oy[i], cr[i], sr[i], eps_t)
        if j >= 0:
            t[i] = _ray_seg(seg, j, ox[i], oy[i], cr[i], sr[i], eps_t)
            sid[i] = j
        else:
            t[i] = np.inf
            sid[i] = -1


@njit(cache=True, nogil=True, error_model="numpy")
def map_cast(seg_map, ev_map, x, y, yaw, a0, inc, cb, sb, sx, sy, eps_t, start, items, gx0,
             gy0, h, nx, ny, margin_m):
    """map_consistency's ray cast at laser pose (x, y, yaw) for a counter-clockwise sweep
    (inc > 0): the walls and events to the laser frame (``_to_laser``), the angular sweep's run
    boundaries, one first-hit search per run (by cell march when `start` / `items` index the
    walls, else against every wall), every beam's exact line distance (``cast_segments``).
    Returns (walls in the laser frame (S, 4), t, segment index, den). Same operations in the
    same order as the numpy path, except the event bearings: libm's atan2 here, numpy's own
    (SIMD) arctan2 there, which can differ in the last bit (see map_kernels)."""
    n = cb.shape[0]
    n_seg = seg_map.shape[0]
    c, s = math.cos(yaw), math.sin(yaw)
    seg = np.empty((n_seg, 4))
    for j in range(n_seg):
        for q in range(0, 4, 2):
            px, py = seg_map[j, q] - x, seg_map[j, q + 1] - y
            seg[j, q] = c * px + s * py
            seg[j, q + 1] = -s * px + c * py
    # run boundaries: where a beam passes an event (end point or crossing)
    bound = np.zeros(n + 1, dtype=np.bool_)
    bound[0] = True
    bound[n] = True
    moving = sx != 0.0 or sy != 0.0
    again_still = _TWO_PI / inc
    # a standing sweep short of a full turn passes only the events within its wedge (bearing
    # b in (0, n inc), no second pass): skip those clearly outside it, 1e-6 rad to spare, by
    # two cross products instead of an atan2 (half the events of a 180 deg scanner)
    width = n * inc + 2e-6
    wedge = not moving and width < _TWO_PI
    u0x, u0y = math.cos(a0 - 1e-6), math.sin(a0 - 1e-6)
    u1x, u1y = math.cos(a0 + width - 1e-6), math.sin(a0 + width - 1e-6)
    for k in range(ev_map.shape[0]):
        px, py = ev_map[k, 0] - x, ev_map[k, 1] - y
        ex_ = c * px + s * py
        ey_ = -s * px + c * py
        if wedge:
            # strictly outside only (an event at the laser's origin is never skipped)
            before_start = u0x * ey_ - u0y * ex_ < 0.0     # clockwise of the start
            after_end = u1x * ey_ - u1y * ex_ > 0.0        # counter-clockwise of the end
            if width <= math.pi:
                if before_start or after_end:
                    continue
            elif before_start and after_end:
                continue
        b = _mod_2pi(math.atan2(ey_, ex_) - a0)
        if moving:
            g = (ey_ * sx - ex_ * sy) / _fmax(ex_ * ex_ + ey_ * ey_, 1e-12)
            rate = inc - g
            first = b / rate
            again = first + _TWO_PI / rate
        else:
            # g = +-0 without translation: inc - g is inc exactly
            first = b / inc
            again = first + again_still
        if first > 0.0 and first < n:
            bound[math.ceil(first)] = True
        if again > 0.0 and again < n:
            bound[math.ceil(again)] = True
    t = np.empty(n)
    sid = np.empty(n, dtype=np.intp)
    den = np.empty(n)
    indexed = items.shape[0] > 0
    lo = 0
    for hi in range(1, n + 1):
        if not bound[hi]:
            continue
        mid = (lo + hi - 1) // 2
        ox, oy = mid * sx, mid * sy
        if indexed:
            vis = _first_dda(seg, ox, oy, cb[mid], sb[mid], eps_t,
                             x + c * ox - s * oy, y + s * ox + c * oy,
                             c * cb[mid] - s * sb[mid], s * cb[mid] + c * sb[mid],
                             start, items, gx0, gy0, h, nx, ny, margin_m)
        else:
            vis = _first_brute(seg, ox, oy, cb[mid], sb[mid], eps_t)
        j = vis if vis >= 0 else 0
        ax, ay = seg[j, 0], seg[j, 1]
        ex, ey = seg[j, 2] - ax, seg[j, 3] - ay
        length = math.hypot(ex, ey)
        snx, sny = -ey / length, ex / length
        sc = snx * ax + sny * ay
        for i in range(lo, hi):
            d = snx * cb[i] + sny * sb[i]
            num = sc
            if moving:
                num = sc - i * (snx * sx + sny * sy)
            ti = num / d
            if vis < 0 or not ti > eps_t:
                t[i], sid[i], den[i] = np.inf, -1, 0.0
            else:
                t[i], sid[i], den[i] = ti, vis, d
        lo = hi
    return seg, t, sid, den


@njit(cache=True, nogil=True, error_model="numpy")
def map_refine(r, valid, cb, sb, ox, oy, moving, noise2, n_sigma2, pose_xy2, pose_yaw,
               max_points, ids, gx0, gy0, cell, table, x, y, yaw, x_est, y_est, yaw_est,
               p_inv0, p_inv1, p_inv2, max_iterations, min_inliers, done_m, done_rad):
    """map_consistency's pose refinement (``MapConsistency._refine``) in one call: the same
    returns, nearest-wall lookups, gate, Gauss-Newton steps and stopping rule. Returns
    (status, x, y, yaw, inliers): status 0 too few returns, 1 too few inliers, 2 singular
    normal equations, 3 refined. The nine sums of the normal equations run left to right
    (numpy's dot products use BLAS's order), so the pose agrees to rounding, not to the bit."""
    idx = np.flatnonzero(valid)
    if idx.size > max_points:
        idx = idx[:: idx.size // max_points]
    m = idx.size
    if m < min_inliers:
        return 0, x, y, yaw, m
    qx = np.empty(m)
    qy = np.empty(m)
    w_all = np.empty(m)
    gate2 = np.empty(m)
    for k in range(m):
        i = idx[k]
        rr = np.float64(r[i])
        qx[k] = rr * cb[i] + (ox[i] if moving else 0.0)
        qy[k] = rr * sb[i] + (oy[i] if moving else 0.0)
        w_all[k] = 1.0 / noise2[i]
        ry = rr * pose_yaw
        gate2[k] = n_sigma2 * (noise2[i] + pose_xy2 + ry * ry)
    gny, gnx = ids.shape
    last = table.shape[1] - 1
    n_in = 0
    for _ in range(max_iterations):
        c, s = math.cos(yaw), math.sin(yaw)
        h00 = h01 = h02 = h11 = h12 = h22 = 0.0
        g0 = g1 = g2 = 0.0
        n_in = 0
        for k in range(m):
            dxw = c * qx[k] - s * qy[k]
            dyw = s * qx[k] + c * qy[k]
            px, py = x + dxw, y + dyw
            ix = np.floor((px - gx0) / cell)
            iy = np.floor((py - gy0) / cell)
            j = last
            if ix >= 0 and ix < gnx and iy >= 0 and iy < gny:
                j = ids[int(iy), int(ix)]
                if j < 0:
                    j = last
            nx, ny, cc = table[0, j], table[1, j], table[2, j]
            e = nx * px + ny * py - cc
            if not (e * e < gate2[k] and table[3, j] > 0.0):
                continue
            n_in += 1
            jc = ny * dxw - nx * dyw
            wa, wb, wc = w_all[k] * nx, w_all[k] * ny, w_all[k] * jc
            h00 += wa * nx
            h01 += wa * ny
            h02 += wa * jc
            h11 += wb * ny
            h12 += wb * jc
            h22 += wc * jc
            g0 += wa * e
            g1 += wb * e
            g2 += wc * e
        if n_in < min_inliers:
            return 1, x, y, yaw, n_in
        a, b, cc, d, ee, f = h00 + p_inv0, h01, h02, h11 + p_inv1, h12, h22 + p_inv2
        r0 = g0 + p_inv0 * (x - x_est)
        r1 = g1 + p_inv1 * (y - y_est)
        r2 = g2 + p_inv2 * (yaw - yaw_est)
        # map_consistency._solve3 (Cramer's rule), its expressions
        det = a * (d * f - ee * ee) - b * (b * f - cc * ee) + cc * (b * ee - cc * d)
        if not (abs(det) > 0.0 and math.isfinite(det)):
            return 2, x, y, yaw, n_in
        s0 = (r0 * (d * f - ee * ee) - b * (r1 * f - ee * r2) + cc * (r1 * ee - d * r2)) / det
        s1 = (a * (r1 * f - ee * r2) - r0 * (b * f - cc * ee) + cc * (b * r2 - r1 * cc)) / det
        s2 = (a * (d * r2 - r1 * ee) - b * (b * r2 - r1 * cc) + r0 * (b * ee - cc * d)) / det
        x, y, yaw = x - s0, y - s1, yaw - s2
        if math.hypot(s0, s1) < done_m and abs(s2) < done_rad:
            break
    return 3, x, y, yaw, n_in


# --- per-beam cross-modal agreement: the held camera view against a later scan -------------
# (detectors/beam_cross.py calls it; the numpy path is BeamCross.disagree and its counts)

__all__ += ["beam_disagree"]


@njit(cache=True, nogil=True, error_model="numpy")
def beam_disagree(ranges, valid, r_cam, dz, threshold_m, bx, by, moved_m, angle_min,
                  angle_increment):
    """BeamCross.disagree with its parallax zones, and the two counts the detector reports,
    in one pass: (flags (N,) bool, flagged beams, valid beams the camera covers). The same
    float64 operations in the same order (ranges widened first), so the same flags."""
    n = ranges.shape[0]
    out = np.zeros(n, dtype=np.bool_)
    n_dis = 0
    n_cmp = 0
    for i in range(n):
        rc = r_cam[i]
        if valid[i]:
            if math.isfinite(rc):
                n_cmp += 1
            if abs(np.float64(ranges[i]) - rc) * abs(dz[i]) >= threshold_m:
                out[i] = True
                n_dis += 1
    if n_dis == 0 or n < 2 or angle_increment == 0.0:
        return out, n_dis, n_cmp
    # parallax_zone: beams within w of an occlusion edge (a jump of more than threshold_m)
    mark = np.zeros(n + 1, dtype=np.int64)
    inc_abs = abs(angle_increment)
    for j in range(n - 1):
        if not (valid[j] and valid[j + 1]):
            continue
        a, b = np.float64(ranges[j]), np.float64(ranges[j + 1])
        if not abs(b - a) > threshold_m:
            continue
        near, far = (a, b) if a <= b else (b, a)
        theta = angle_min + (j + 0.5) * angle_increment
        base = abs(bx * math.sin(theta) - by * math.cos(theta)) + moved_m
        w = np.int64(math.ceil(base * (1.0 / near - 1.0 / far) / inc_abs)) + 1
        mark[min(max(j + 1 - w, 0), n)] += 1
        mark[min(max(j + 1 + w, 0), n)] -= 1
    run = 0
    for i in range(n):
        run += mark[i]
        if run > 0 and out[i]:
            out[i] = False
            n_dis -= 1
    return out, n_dis, n_cmp
