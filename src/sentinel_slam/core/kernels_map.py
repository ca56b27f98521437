"""The map consistency's compiled kernels: the ray cast against the map's walls and the pose
refinement (:mod:`.map_kernels` calls them; the numpy path is
:func:`.map_consistency.cast_segments` and its refinement).

Every kernel performs the same IEEE-754 operations in the same order as the numpy path it
replaces (see :mod:`.kernels_numba` for the rules), so the results are bit-identical.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .kernels_numpy_ops import fmax

__all__ = ["map_cast", "map_edge_fit", "map_lateral", "map_noise", "map_rays", "map_refine",
           "map_tests", "segment_cells"]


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
            g = (ey_ * sx - ex_ * sy) / fmax(ex_ * ex_ + ey_ * ey_, 1e-12)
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



@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _near_unfree_one(d, cb, sb, ox, oy, x, y, c, s, free_dist, gx0, gy0, gc, gs, res, within):
    """map_consistency._near_unfree (via ``_cells_at`` and the grid's ``to_grid``) for one
    return `d` metres along a beam (laser frame; the laser at x, y with cos / sin c, s of its
    yaw; the grid's corner gx0, gy0 and cos / sin gc, gs of its yaw): the free-space distance
    of its cell (0 outside the grid) is at most `within`."""
    gh, gw = free_dist.shape
    qx = d * cb + ox
    qy = d * sb + oy
    dx = x + c * qx - s * qy - gx0
    dy = y + s * qx + c * qy - gy0
    col = math.floor((gc * dx + gs * dy) / res)
    row = math.floor((-gs * dx + gc * dy) / res)
    dist = 0.0
    if col >= 0 and col < gw and row >= 0 and row < gh:
        dist = free_dist[int(row), int(col)]
    return dist <= within


@njit(cache=True, nogil=True, error_model="numpy")
def map_tests(r, valid, t, sid, den, noise2, cb, sb, ox, oy, moving, lo, hi, n_sigma, place_m,
              half_div, min_error_m, cos_cap, x, y, c, s, free_dist, gx0, gy0, gc, gs, res):
    """map_consistency's per-beam tests after the ray cast (``MapConsistency.check``: the
    residuals, ``_tolerance``, the inconsistent / behind / missing flags and, on a grid
    (`free_dist` not empty), ``_near_unfree`` clearing the short returns near space the map
    does not know to be free), in one pass with the numpy path's operations in its order.
    `c, s`: cos and sin of the laser's yaw; `gc, gs`: of the grid's. Returns (e, tol, off,
    behind, inconsistent, missing, n_off, n_inconsistent)."""
    n = r.shape[0]
    e = np.empty(n)
    tol = np.empty(n)
    off = np.empty(n, dtype=np.bool_)
    behind = np.empty(n, dtype=np.bool_)
    inc = np.empty(n, dtype=np.bool_)
    missing = np.empty(n, dtype=np.bool_)
    grid = free_dist.shape[1] > 0
    n_off = 0
    n_inc = 0
    for i in range(n):
        hit = sid[i] >= 0
        v = valid[i]
        usable = v and hit
        ri = r[i] if v else 0.0
        di = den[i]
        q = 1.0 - di * di
        sin_i = math.sqrt(q if q > 0.0 else 0.0)     # numpy.maximum(0, q): q is never NaN
        ti = n_sigma * math.sqrt(noise2[i]) + place_m + (half_div * ri) * sin_i
        ti = ti if ti >= min_error_m else min_error_m
        tol[i] = ti
        ei = 0.0
        o = False
        if usable:
            ei = (r[i] - t[i]) * di
            # usable: a hit, so den != 0 (its t is finite), cos_cap / |den| is finite
            a = cos_cap / abs(di)
            o = abs(ei) * (a if a > 1.0 else 1.0) > ti
        e[i] = ei
        b = o and ei * di > 0.0
        bad = o or (v and not hit)
        if bad and grid and not b and _near_unfree_one(
                r[i], cb[i], sb[i], ox[i] if moving else 0.0, oy[i] if moving else 0.0, x, y,
                c, s, free_dist, gx0, gy0, gc, gs, res, ti + place_m):
            bad = False
        off[i] = o
        behind[i] = b
        inc[i] = bad
        missing[i] = not v and hit and t[i] > lo and t[i] < hi
        n_off += o
        n_inc += bad
    return e, tol, off, behind, inc, missing, n_off, n_inc


@njit(cache=True, nogil=True, error_model="numpy")
def map_noise(r, valid, sigma_m, sigma_rel, map_sigma2):
    """map_consistency's range noise: sigma_r = max(sigma_m, sigma_rel r) (r counted 0 where
    not valid) and noise2 = sigma_r^2 + map_sigma2, in one pass with the numpy path's
    operations. Returns (sigma_r, noise2)."""
    n = r.shape[0]
    sig = np.empty(n)
    noise2 = np.empty(n)
    for i in range(n):
        x = sigma_rel * (r[i] if valid[i] else 0.0)
        si = sigma_m if sigma_m >= x else x      # numpy.maximum(sigma_m, x): x is never NaN
        sig[i] = si
        noise2[i] = si * si + map_sigma2
    return sig, noise2


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _fits_wall(seg, j, qx, qy, cb, sb, tol, cos_cap):
    """map_consistency._fits_walls for one return point (qx, qy) of a beam (cb, sb) and one
    wall j (laser frame), its operations in its order."""
    ax, ay = seg[j, 0], seg[j, 1]
    ex, ey = seg[j, 2] - ax, seg[j, 3] - ay
    length = math.hypot(ex, ey)
    snx, sny = -ey / length, ex / length
    sc = snx * ax + sny * ay
    d_line = abs(snx * qx + sny * qy - sc)
    den = abs(snx * cb + sny * sb)
    u = ((qx - ax) * ex + (qy - ay) * ey) / (length * length)
    slack = tol / length
    a = cos_cap / den
    resid = d_line * (a if a > 1.0 or math.isnan(a) else 1.0)   # numpy.maximum(1, a)
    return resid <= tol and u >= -slack and u <= 1.0 + slack


@njit(cache=True, nogil=True, error_model="numpy")
def map_edge_fit(off, sid, t, r, cb, sb, ox, oy, moving, seg, tol, w, place_m, inc,
                 edge_beams_max, cos_cap, inconsistent, behind):
    """map_consistency's occlusion-edge test (``_edge_windows`` + ``_edge_fit``) in one call,
    its operations in its order: the edges (beam k's wall differs from beam k - 1's), each
    one's window (`w` beams, or for a grid (`place_m` > 0) the beams within `place_m` at the
    nearer side's range, at most `edge_beams_max`), and each flagged (`off`) beam inside a
    window that fits a wall its neighbours within the widest window see or lies between
    their expected ranges is cleared from `inconsistent` and `behind` (in place). Returns
    the number of beams still inconsistent."""
    n = sid.shape[0]
    cover = np.zeros(n + 1, dtype=np.int64)
    wmax = -1
    grid = place_m > 0.0 and inc != 0.0
    for e in range(1, n):
        if sid[e] == sid[e - 1]:
            continue
        win = w
        if grid:
            near = min(t[e - 1], t[e])      # one of the two is a wall: never NaN
            kf = np.ceil(place_m / (near * abs(inc)))
            kw = w
            if np.isfinite(kf):
                kw = int(min(kf, edge_beams_max))
            win = max(win, kw)
        wmax = max(wmax, win)
        cover[min(max(e - win, 0), n)] += 1
        cover[min(max(e + win, 0), n)] -= 1
    if wmax >= 0:
        inside = 0
        for i in range(n):
            inside += cover[i]
            if not (off[i] and inside > 0):
                continue
            qx = r[i] * cb[i] + (ox[i] if moving else 0.0)
            qy = r[i] * sb[i] + (oy[i] if moving else 0.0)
            ti = tol[i]
            ok = False
            n_fin = 0
            near, far = np.inf, -np.inf
            for q in range(i - wmax, i + wmax + 1):
                k = min(max(q, 0), n - 1)
                j = sid[k]
                if not ok and j >= 0 and _fits_wall(seg, j, qx, qy, cb[i], sb[i], ti, cos_cap):
                    ok = True
                tk = t[k]
                if np.isfinite(tk):
                    n_fin += 1
                    near = min(near, tk)
                    far = max(far, tk)
            if not ok:
                ok = (n_fin >= 2 and far - near > ti and r[i] >= near - ti
                      and r[i] <= far + ti)
            if ok:
                inconsistent[i] = False
                behind[i] = False
    n_inc = 0
    for i in range(n):
        n_inc += inconsistent[i]
    return n_inc


@njit(cache=True, nogil=True, error_model="numpy")
def map_lateral(cand, ca, sa, t, r, cb, sb, ox, oy, moving, seg, tol, x, y, yaw, c, s, eps_t,
                start, items, gx0, gy0, h, nx, ny, margin_m, cos_cap, place_m, free_dist, fgx0,
                fgy0, gc, gs, res, inconsistent, behind):
    """map_consistency's lateral test (``_lateral_fit``) of the beams `cand` in one call, its
    operations in its order: the two rays at +-alpha beside each (`ca`, `sa`: cos and sin of
    alpha, numpy's), cast as :func:`map_rays` casts them; the return passes if it fits the
    wall either ray meets, lies between their walls and its own (a mixed pixel), or lies in
    front of a side wall and near space the map does not know to be free (``_near_unfree``,
    `free_dist` empty: never). The beams that pass are cleared from `inconsistent` and
    `behind` in place. Returns the number of beams still inconsistent."""
    m = cand.shape[0]
    cr = np.empty(2 * m)
    sr = np.empty(2 * m)
    o_x = np.empty(2 * m)
    o_y = np.empty(2 * m)
    for q in range(m):
        i = cand[q]
        c0, s0 = cb[i], sb[i]
        cr[q] = c0 * ca[q] - s0 * sa[q]
        cr[m + q] = c0 * ca[q] + s0 * sa[q]
        sr[q] = s0 * ca[q] + c0 * sa[q]
        sr[m + q] = s0 * ca[q] - c0 * sa[q]
        o_x[q] = o_x[m + q] = ox[i] if moving else 0.0
        o_y[q] = o_y[m + q] = oy[i] if moving else 0.0
    side_t = np.empty(2 * m)
    side_id = np.empty(2 * m, dtype=np.intp)
    map_rays(seg, x, y, yaw, cr, sr, o_x, o_y, eps_t, start, items, gx0, gy0, h, nx, ny,
             margin_m, side_t, side_id)
    for q in range(m):
        i = cand[q]
        ri, ti = r[i], tol[i]
        qx = ri * cb[i] + o_x[q]
        qy = ri * sb[i] + o_y[q]
        ok = False
        for k in (q, m + q):
            j = side_id[k]
            if j >= 0 and _fits_wall(seg, j, qx, qy, cb[i], sb[i], ti, cos_cap):
                ok = True
        if not ok:
            n_fin = 0
            near, far = np.inf, -np.inf
            for tk in (t[i], side_t[q], side_t[m + q]):
                if np.isfinite(tk):
                    n_fin += 1
                    near = min(near, tk)
                    far = max(far, tk)
            ok = n_fin >= 2 and far - near > ti and ri >= near - ti and ri <= far + ti
        if not ok:
            bound = ti / cos_cap
            short = ri < side_t[q] - bound or ri < side_t[m + q] - bound
            if short and free_dist.shape[1] > 0:
                ok = _near_unfree_one(ri, cb[i], sb[i], ox[i] if moving else 0.0,
                                      oy[i] if moving else 0.0, x, y, c, s, free_dist, fgx0,
                                      fgy0, gc, gs, res, ti + place_m)
        if ok:
            inconsistent[i] = False
            behind[i] = False
    n_inc = 0
    for i in range(inconsistent.shape[0]):
        n_inc += inconsistent[i]
    return n_inc
