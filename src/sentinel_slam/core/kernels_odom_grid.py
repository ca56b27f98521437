"""The map-less odom evidence grid's compiled kernels (:mod:`.odom_grid` calls them through
:func:`.kernels.compiled`; the beams' sweep, ``odom_sweep``, is :mod:`.beam_rays`').

The grid's update (a scan's returns and pass-throughs added or forgotten) and the sampling of
every beam every cell length against it. Same operations as the numpy path in odom_grid.py:
the float32 direction sums add each value in index order (np.add.at's order; a float32 sum
computed in float64 and rounded is the correctly rounded float32 sum), sample positions are
ox + d * cos(phi) with numpy's own cos / sin passed in, cells floor(x * (1 / cell)).

Every kernel performs the same IEEE-754 operations in the same order as the numpy path it
replaces (see :mod:`.kernels_numba` for the rules), so the results are bit-identical.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["odom_any_near", "odom_apply", "odom_crossings", "odom_glass_count", "odom_mirror",
           "odom_scan", "odom_sweep"]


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
    """beam_rays._sweep_numpy: every beam's firing pose and direction into out (8, n)."""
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



@njit(cache=True, nogil=True, error_model="numpy")
def odom_scan(hits, passes, dir_c, dir_s, any_mask, occ, mom, ox0, oy0, n, nb, full, cell_m,
              ox, oy, ex, ey, phi, cphi, sphi, r, bin_scale, margin, max_range, extent_margin,
              thr, hit_share, free_cells, flagged, first_loc, first_d, pgx, pgy, pbin):
    """One scan of odom_grid.OdomEvidence.observe in one call: the rays' direction bins
    (odom_grid.direction_bin), their returns added to the grid (OdomGrid.add_returns and
    odom_apply), the samples per ray (odom_grid._samples_per_ray) and odom_crossings, the
    same expressions in the same order. Returns (the returns' global cells gx, gy, moments,
    float32 cos / sin and bins: the window entry; the pass-throughs written to pgx, pgy,
    pbin), or, when those buffers hold fewer than the scan's samples, nothing done and
    -(samples) - 1 in place of their count."""
    k = ex.shape[0]
    n_s = np.empty(k, np.int64)
    total = 0
    for i in range(k):
        reach = min(r[i] - margin, max_range)
        n_s[i] = np.int64(max(math.ceil(reach / cell_m - 0.5), 0.0))
        total += n_s[i]
    gx = np.empty(k, np.int64)
    gy = np.empty(k, np.int64)
    m = np.empty((k, 6))
    c32 = np.empty(k, np.float32)
    s32 = np.empty(k, np.float32)
    bins = np.empty(k, np.int64)
    if total > pgx.shape[0]:
        return gx, gy, m, c32, s32, bins, -total - 1
    inv = 1.0 / cell_m
    two_pi = 2.0 * math.pi
    for i in range(k):
        b = np.int64(math.floor((phi[i] % two_pi) * bin_scale))
        bins[i] = min(b, nb - 1)
        x = ex[i]
        y = ey[i]
        gx[i] = np.int64(math.floor(x * inv))
        gy[i] = np.int64(math.floor(y * inv))
        u = x - gx[i] * cell_m
        v = y - gy[i] * cell_m
        m[i, 0] = 1.0
        m[i, 1] = u
        m[i, 2] = v
        m[i, 3] = u * u
        m[i, 4] = v * v
        m[i, 5] = u * v
        c32[i] = np.float32(cphi[i])
        s32[i] = np.float32(sphi[i])
    none = np.zeros(0, np.int64)
    odom_apply(hits, passes, dir_c, dir_s, any_mask, occ, mom, ox0, oy0, n, gx, gy, bins,
               c32, s32, m, none, none, none, 1)
    if total == 0:
        return gx, gy, m, c32, s32, bins, np.int64(0)
    count = odom_crossings(ox, oy, cphi, sphi, n_s, bins, cell_m, ox0, oy0, n, nb, full,
                           hits, passes, occ, dir_c, dir_s, mom, extent_margin, thr,
                           hit_share, free_cells, flagged, first_loc, first_d, pgx, pgy, pbin)
    return gx, gy, m, c32, s32, bins, np.int64(count)


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _surface_mask(hits, passes, cell, nb, min_hits, hit_share):
    """OdomGrid.surface for one cell: bins with at least min_hits returns that are at least
    hit_share of what the bin saw."""
    hm = np.uint64(0)
    for k in range(nb):
        h = np.int64(hits[cell, k])
        if h >= min_hits and h >= hit_share * (h + np.int64(passes[cell, k])):
            hm |= np.uint64(1) << np.uint64(k)
    return hm


@njit(cache=True, nogil=True, error_model="numpy")
def odom_glass_count(flagged, first_loc, hits, passes, nb, full, min_hits, hit_share,
                     min_passes):
    """Evidence.score's probable glass cells: of the distinct first crossed cells of the
    flagged rays, those whose surface bins are a narrow band (OdomGrid.narrow) seen through
    at least min_passes times from bins more than one away (OdomGrid.oblique_passes)."""
    one = np.uint64(1)
    nbu = np.uint64(nb)
    k = 0
    for i in range(flagged.shape[0]):
        k += flagged[i]
    locs = np.empty(k, np.int64)
    k = 0
    for i in range(flagged.shape[0]):
        if flagged[i]:
            locs[k] = first_loc[i]
            k += 1
    locs.sort()
    count = 0
    for t in range(k):
        cell = locs[t]
        if t > 0 and cell == locs[t - 1]:
            continue
        hm = _surface_mask(hits, passes, cell, nb, min_hits, hit_share)
        pc = 0
        x = hm
        while x != 0:
            x &= x - one
            pc += 1
        rotl = ((hm << one) | (hm >> (nbu - one))) & full
        if not (pc == 1 or (pc == 2 and (hm & rotl) != 0)):
            continue
        rotr = ((hm >> one) | (hm << (nbu - one))) & full
        away = ~(hm | rotl | rotr)
        oblique = 0
        for b in range(nb):
            if (away >> np.uint64(b)) & one:
                oblique += np.int64(passes[cell, b])
        count += oblique >= min_passes
    return count


@njit(cache=True, nogil=True, error_model="numpy")
def odom_mirror(sel, index, ox, oy, ex, ey, cphi, sphi, first_d, nx, ny, cell_m, occ, ox0, oy0,
                n, reach, flags):
    """Mirror.score after the normals: each selected ray's endpoint folded about the line
    through its first crossing with normal (nx, ny) (mirror.fold), flagged when the folded
    point lies on the laser's side of that line and within `reach` cells of a return
    (OdomGrid.any_near), the numpy path's expressions."""
    inv = 1.0 / cell_m
    gx = np.empty(1, np.int64)
    gy = np.empty(1, np.int64)
    seen = np.zeros(1, np.bool_)
    for t in range(sel.shape[0]):
        i = sel[t]
        d = first_d[i]
        cx = ox[i] + d * cphi[i]
        cy = oy[i] + d * sphi[i]
        dd = (ex[i] - cx) * nx[t] + (ey[i] - cy) * ny[t]
        fx = ex[i] - 2.0 * dd * nx[t]
        fy = ey[i] - 2.0 * dd * ny[t]
        if not (fx - cx) * cphi[i] + (fy - cy) * sphi[i] < 0:
            continue
        gx[0] = np.int64(math.floor(fx * inv))
        gy[0] = np.int64(math.floor(fy * inv))
        seen[0] = False
        odom_any_near(occ, ox0, oy0, n, gx, gy, reach, seen)
        if seen[0]:
            flags[index[i]] = True
