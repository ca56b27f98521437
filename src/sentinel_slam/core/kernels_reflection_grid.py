"""The reflection grid's compiled kernels: one scan's returns and crossings
(:meth:`.reflection_grid.ReflectionGrid.add_returns` and ``add_passes`` call them through
:func:`.kernels.compiled`), and the sums a tile's surface lines are fitted to
(:mod:`.tile_lines`).

The numpy path samples every beam every half cell, keeps the first sample of each (beam, cell)
pair, drops the cells the scan returned from, groups the crossings by tile and judges each
against its cell's surface line. Here the same samples are walked beam by beam: a beam's cell
indices are monotone along it (floor of a monotone coordinate), so the first sample of a
(beam, cell) pair is one whose cell differs from the previous sample's; the returned-from cells
are a mask over their bounding box. The through test is the numpy path's
expressions, in the same order, with numpy's own cos / sin passed in; counts are integers, so
the order the crossings are counted in changes nothing (see :mod:`.kernels_numba` for the
rules that keep the floats bit-identical).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["refl_apply", "refl_bucket", "refl_crossings", "refl_line_sums", "refl_returns"]


@njit(cache=True, nogil=True, error_model="numpy")
def refl_crossings(ox, oy, r, c, s, x0, y0, cell_m, T, hx, hy, out_beam, out_px, out_py,
                   out_tx, out_ty):
    """A scan's (beam, cell) crossings, each beam's in order along it, and their tiles
    (`T` cells a side) into the out arrays (sized for every sample); returns how many.
    `hx, hy` the cells the scan returned from (not crossings)."""
    half = 0.5 * cell_m
    n_out = 0
    # the returned-from cells as a mask over their bounding box (a scan's reach: a few
    # hundred kB, cleared faster than a search per crossing)
    hx0 = hx.min()
    hy0 = hy.min()
    hw = hx.max() - hx0 + 1
    hh = hy.max() - hy0 + 1
    hit = np.zeros(hw * hh, np.bool_)
    for q in range(hx.shape[0]):
        hit[(hy[q] - hy0) * hw + (hx[q] - hx0)] = True
    for i in range(r.shape[0]):
        k = np.int64(math.floor((r[i] - half) / half))
        if k <= 0:
            continue
        lx = np.int64(0)
        ly = np.int64(0)
        tx = np.int64(0)
        ty = np.int64(0)
        for j in range(k):
            d = (j + 0.5) * 0.5 * cell_m
            px = np.int64(math.floor(((ox[i] + d * c[i]) - x0) / cell_m))
            py = np.int64(math.floor(((oy[i] + d * s[i]) - y0) / cell_m))
            if j > 0 and px == lx and py == ly:
                continue
            lx = px
            ly = py
            qx = px - hx0
            qy = py - hy0
            if 0 <= qx < hw and 0 <= qy < hh and hit[qy * hw + qx]:
                continue
            # a beam stays in a tile for many cells: divide only when it leaves one
            if j == 0 or px < tx * T or px >= tx * T + T:
                tx = px // T
            if j == 0 or py < ty * T or py >= ty * T + T:
                ty = py // T
            out_beam[n_out] = i
            out_px[n_out] = px
            out_py[n_out] = py
            out_tx[n_out] = tx
            out_ty[n_out] = ty
            n_out += 1
    return n_out


@njit(cache=True, nogil=True, error_model="numpy")
def refl_bucket(tx, ty, n):
    """The crossings grouped by tile (their tiles `tx, ty`): (order, tile x, tile y, starts)
    with `order[starts[k]:starts[k + 1]]` the crossings of tile (tile x[k], tile y[k]); tiles
    by tile x, then tile y (the order ReflectionGrid._by_tile visits and creates them),
    crossings in their original order within a tile."""
    if n == 0:
        e = np.zeros(0, np.int64)
        return e, e, e, np.zeros(1, np.int64)
    tx0 = tx[0]
    tx1 = tx0
    ty0 = ty[0]
    ty1 = ty0
    for i in range(n):
        tx0 = min(tx0, tx[i])
        tx1 = max(tx1, tx[i])
        ty0 = min(ty0, ty[i])
        ty1 = max(ty1, ty[i])
    w = ty1 - ty0 + 1
    slots = w * (tx1 - tx0 + 1)
    count = np.zeros(slots + 1, np.int64)
    for i in range(n):
        count[(tx[i] - tx0) * w + (ty[i] - ty0) + 1] += 1
    used = 0
    for k in range(slots):
        if count[k + 1] > 0:
            used += 1
        count[k + 1] += count[k]
    fill = count[:slots].copy()
    order = np.empty(n, np.int64)
    for i in range(n):
        k = (tx[i] - tx0) * w + (ty[i] - ty0)
        order[fill[k]] = i
        fill[k] += 1
    out_tx = np.empty(used, np.int64)
    out_ty = np.empty(used, np.int64)
    starts = np.empty(used + 1, np.int64)
    m = 0
    for k in range(slots):
        if count[k + 1] > count[k]:
            out_tx[m] = tx0 + k // w
            out_ty[m] = ty0 + k % w
            starts[m] = count[k]
            m += 1
    starts[used] = n
    return order, out_tx, out_ty, starts


@njit(cache=True, nogil=True, error_model="numpy")
def refl_apply(seen, passes_b, line, T, tx, ty, order, a, b, beam, px, py, ox, oy, ex, ey,
               c, s, pbin, x0, y0, cell_m, margin_m):
    """One tile's crossings `order[a:b]`: every crossed cell seen once more, and the direction
    count of each crossing that went through its cell's surface
    (ReflectionGrid._through's expressions), saturating at 65535."""
    sat = np.uint16(65535)
    cc = cell_m * cell_m
    for q in range(a, b):
        i = order[q]
        loc = (py[i] - ty * T) * T + (px[i] - tx * T)
        seen[loc] += 1
        j = beam[i]
        l0 = line[loc, 0]
        l1 = line[loc, 1]
        l2 = line[loc, 2]
        l3 = line[loc, 3]
        s_o = (ox[j] - l0) * l2 + (oy[j] - l1) * l3
        s_e = (ex[j] - l0) * l2 + (ey[j] - l1) * l3
        t = -s_o / (c[j] * l2 + s[j] * l3)
        qx = ox[j] + t * c[j] - (x0 + (px[i] + 0.5) * cell_m)
        qy = oy[j] + t * s[j] - (y0 + (py[i] + 0.5) * cell_m)
        if s_o * s_e < 0.0 and abs(s_e) > margin_m and qx * qx + qy * qy <= cc:
            bb = pbin[j]
            if passes_b[loc, bb] < sat:
                passes_b[loc, bb] += np.uint16(1)


@njit(cache=True, nogil=True, error_model="numpy")
def refl_line_sums(hpad, mpad, rows, cols, k, cell_m, out):
    """tile_lines._sums_numpy: per cell (`rows, cols` in a tile padded by `k` cells), the
    returns' count and their first and second moments over the (2k+1)^2 cells around it,
    positions from the cell's corner; every term added in the same order."""
    for q in range(rows.shape[0]):
        r0 = rows[q]
        c0 = cols[q]
        s0 = 0.0
        s1 = 0.0
        s2 = 0.0
        s3 = 0.0
        s4 = 0.0
        s5 = 0.0
        for dj in range(-k, k + 1):
            dy = dj * cell_m
            for di in range(-k, k + 1):
                dx = di * cell_m
                r = r0 + k + dj
                c = c0 + k + di
                h = hpad[r, c]
                su = mpad[r, c, 2]
                sv = mpad[r, c, 3]
                s0 = s0 + h
                s1 = s1 + (h * dx + su)
                s2 = s2 + (h * dy + sv)
                s3 = s3 + (h * dx * dx + 2.0 * dx * su + mpad[r, c, 4])
                s4 = s4 + (h * dy * dy + 2.0 * dy * sv + mpad[r, c, 5])
                s5 = s5 + (h * dx * dy + dx * sv + dy * su + mpad[r, c, 6])
        out[q, 0] = s0
        out[q, 1] = s1
        out[q, 2] = s2
        out[q, 3] = s3
        out[q, 4] = s4
        out[q, 5] = s5


@njit(cache=True, nogil=True, error_model="numpy")
def refl_returns(hits, seen, hit_scans, hits_b, mom, T, tx, ty, order, a, b, hx, hy, hbin, w):
    """One tile's returns `order[a:b]` (ReflectionGrid.add_returns' numpy path): hits and
    seen per return, hit scans once per cell, the direction count saturating at 65535, and
    the moments `w` (7, n) added return by return in the scan's order (np.add.at's)."""
    sat = np.uint16(65535)
    marked = np.zeros(T * T, np.bool_)
    for q in range(a, b):
        i = order[q]
        loc = (hy[i] - ty * T) * T + (hx[i] - tx * T)
        hits[loc] += 1
        seen[loc] += 1
        if not marked[loc]:
            marked[loc] = True
            hit_scans[loc] += 1
        if hits_b[loc, hbin[i]] < sat:
            hits_b[loc, hbin[i]] += np.uint16(1)
        for j in range(7):
            mom[loc, j] += w[j, i]
