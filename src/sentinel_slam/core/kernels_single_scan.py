"""The single-scan cues' compiled kernels (:mod:`.detectors.single_scan` and
:mod:`.detectors.scan_mirror` call them through :func:`.kernels.compiled`; their numpy paths
are the reference): a scan's returns and its surfaces, the part both cues compute on every
scan whatever the scan shows; the walks beyond candidate lines (both cues); scan_mirror's
folds and its judging of each line.

The same IEEE-754 operations in the same order as the numpy path (see :mod:`.kernels_numba`):
products and sums one by one, ``hypot`` from the C library as numpy's, numpy's maximum. The
trigonometry (the walks' bearings off each normal, the folds' normals and bearings) stays
numpy's, taken before the kernels: numba's libm ``cos`` / ``tan`` / ``atan2`` may differ from
numpy's SIMD ones in the last bit.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["mirror_fold", "mirror_judge", "scan_jumps", "scan_returns", "scan_surfaces",
           "scan_walk"]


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


@njit(cache=True, nogil=True, error_model="numpy")
def mirror_fold(j0, rq, tol, s, r_g, nx, ny, surf_g, r, x, y, surface, full, inc,
                chord_m, cos_square, range_max, out):
    """The judging half of :func:`.detectors.scan_mirror.fold_match` (flat arrays, the
    folds' nearest beam index `j0` and their folded range `rq`, tolerance `tol` and signed
    distance `s` beyond the line already taken by numpy): the direct returns within +-1 beam,
    the surface's direction at the nearest one, the class of each fold into `out` (int8)."""
    n = r.shape[0]
    ainc = abs(inc)
    k_cap = max(n // 8, 1)
    for e in range(j0.shape[0]):
        best = np.inf
        best_j = 0
        past = True
        seen = False
        for dj in range(-1, 2):
            j = j0[e] + dj
            if full:
                j = j % n
                inside = True
            else:
                inside = 0 <= j < n
                if not inside:
                    j = 0
            rj = r[j]
            fin = inside and math.isfinite(rj)
            diff = rj - rq[e] if fin else np.inf
            ad = abs(diff)
            if ad < best:
                best = ad
                best_j = j
            past = past and fin and diff > tol[e]
            seen = seen or fin
        matched = best <= tol[e]
        # the surface's direction at the nearest direct return (ScanGeometry.tangent)
        rb = r[best_j]
        kf = np.rint(0.5 * chord_m / ((rb if math.isfinite(rb) else 1.0) * ainc))
        if math.isnan(kf):
            kf = 1.0
        kf = min(max(kf, 1.0), float(k_cap))    # numpy's nan_to_num, then clip
        k = np.int64(kf)
        hi, lo = best_j + k, best_j - k
        if full:
            ok = True
            hi, lo = hi % n, lo % n
        else:
            ok = lo >= 0 and hi < n
            if not ok:
                hi, lo = 0, 0
        if ok:
            dx, dy = x[hi] - x[lo], y[hi] - y[lo]
        else:
            dx, dy = np.nan, np.nan
        h = math.hypot(dx, dy)
        tx, ty = dx / h, dy / h
        square = (not abs(tx * nx[e] + ty * ny[e]) < cos_square) \
            or surface[best_j] == surf_g[e]
        judged = math.isfinite(r_g[e]) and s[e] > tol[e] and rq[e] < range_max
        if not judged:
            out[e] = 0
        elif matched and not square:
            out[e] = 1
        elif matched:
            out[e] = 4
        elif past and seen:
            out[e] = 3
        else:
            out[e] = 2


@njit(cache=True, nogil=True, error_model="numpy")
def mirror_judge(judged, ci, beam, n_l, is_patch, framed, pid, x, y, surface, n_surf,
                 min_support_m, min_support_beams, match_share, flags):
    """What :meth:`.detectors.scan_mirror.ScanMirror.judge` decides from the folds'
    classes `judged` (n_h, n_u) of the walks' beyond returns `beam` (n_u,) of lines `ci`
    (non-decreasing): which lines are mirrors (their count returned) and their flags, set
    in `flags` (see the module docstring of :mod:`.detectors.scan_mirror`)."""
    n_h, n_u = judged.shape
    start = np.zeros(n_l + 1, dtype=np.int64)
    for u in range(n_u):
        start[ci[u] + 1] += 1
    for li in range(n_l):
        start[li + 1] += start[li]
    score = np.full((n_h, n_l), -1, dtype=np.int64)
    cut = np.empty((n_h, n_l), dtype=np.int64)
    last = np.empty((n_h, n_l), dtype=np.int64)
    reach = np.empty((n_h, n_l), dtype=np.int64)
    for h in range(n_h):
        for li in range(n_l):
            a, b = start[li], start[li + 1]
            openw = is_patch[li]
            lm = -1
            ct = n_u
            for u in range(a, b):
                if judged[h, u] == 1:
                    lm = u
                if ct == n_u and u + 1 < b and judged[h, u] == 3 and judged[h, u + 1] == 3:
                    ct = u
            last[h, li], cut[h, li] = lm, ct
            m = 0
            c = 0
            v = 0
            has_long = False
            rc = -1
            # runs of matches: any judged fold that does not match breaks one
            lo = -1
            hi = -1
            nm = 0
            for u in range(a, b + 1):
                if u < b:
                    v = judged[h, u]
                    if openw and u > lm:
                        v = 0
                    if v == 1:
                        m += 1
                    elif v == 3:
                        c += 1
                brk = u == b or v >= 2   # hidden, contradicted or self
                if brk or u == a:
                    if nm > 0:
                        span = math.hypot(x[beam[hi]] - x[beam[lo]], y[beam[hi]] - y[beam[lo]])
                        if span >= min_support_m and nm >= min_support_beams:
                            has_long = True
                            rc = hi
                    lo, hi, nm = -1, -1, 0
                if u < b and v == 1:
                    if nm == 0:
                        lo = u
                    hi = u
                    nm += 1
            reach[h, li] = rc
            ok = has_long and m >= match_share * (m + c) and (openw or framed[li])
            if h > 0 and not openw:
                ok = False
            if ok:
                score[h, li] = m
    best_h = np.zeros(n_l, dtype=np.int64)
    found = np.zeros(n_l, dtype=np.bool_)
    n_pid = 0
    for li in range(n_l):
        for h in range(1, n_h):
            if score[h, li] > score[best_h[li], li]:
                best_h[li] = h
        found[li] = score[best_h[li], li] >= 0
        n_pid = max(n_pid, pid[li] + 1)
    # a patch is a mirror's face only when its ghosts go on to both sides
    both = np.zeros(max(n_pid, 1), dtype=np.int64)
    for li in range(n_l):
        if is_patch[li] and found[li]:
            both[pid[li]] += 1
    n_found = 0
    for li in range(n_l):
        if is_patch[li] and both[pid[li]] != 2:
            found[li] = False
        if found[li]:
            n_found += 1
    if n_found == 0:
        return 0
    mk = np.zeros(max(n_surf, 1), dtype=np.int64)
    jk = np.zeros(max(n_surf, 1), dtype=np.int64)
    hit = np.zeros(n_u, dtype=np.bool_)
    for li in range(n_l):
        if not found[li]:
            continue
        a, b = start[li], start[li + 1]
        h = best_h[li]
        openw = is_patch[li]
        for u in range(a, b):
            v = judged[h, u]
            if openw and u > last[h, li]:
                v = 0
            use = (not openw or u < cut[h, li]) and (not openw or u <= reach[h, li])
            hit[u] = use and v > 0 and v != 3   # matched, hidden or self
            if hit[u]:
                sf = surface[beam[u]]
                if v == 1:
                    mk[sf] += 1
                if v != 2:
                    jk[sf] += 1
        # surface by surface: at least half of its judged folds match
        for u in range(a, b):
            if hit[u]:
                sf = surface[beam[u]]
                if mk[sf] >= 1 and 2 * mk[sf] >= jk[sf]:
                    flags[beam[u]] = True
        for u in range(a, b):
            sf = surface[beam[u]]
            mk[sf] = 0
            jk[sf] = 0
    return n_found


@njit(cache=True, nogil=True, error_model="numpy")
def scan_walk(beam, in_scan, cos_b, tan_b, sin_b, d, tau_a, want, r, n_sigma, min_error_m,
              sigma_m, sigma_rel, max_extent_m, frame_m, cos_cap, cos_meets, cls, tol, dr,
              inside, framed, frame_at):
    """The walks of :func:`.detectors.single_scan.walk` over (m, k) steps whose beams
    `beam` (in the scan where `in_scan`) and the cosine, tangent and sine of their bearings
    off each line's normal are taken by numpy: fill `cls`, `tol`, `dr` (NaN where the beam
    does not meet the line), `inside` (m, k) and `framed`, `frame_at` (m,)."""
    m, k_max = beam.shape
    reach = max_extent_m + 1e-9
    for li in range(m):
        stop_at = k_max
        frame_first = k_max
        run0 = -1
        tau0 = 0.0
        prev_on = False
        fa = k_max
        for k in range(k_max):
            c = cos_b[li, k]
            t_line = d[li] / c
            tau = d[li] * tan_b[li, k]
            meets = in_scan[li, k] and c > cos_meets and k + 1 <= want[li] \
                and abs(tau - tau_a[li]) <= reach
            t = t_line if meets else 0.0
            # numpy's maximum (no NaN reaches here: the bearings and ranges are finite)
            t_sig = sigma_rel * t
            t_sig = sigma_m if sigma_m >= t_sig else t_sig
            base = n_sigma * t_sig
            base = base if base >= min_error_m else min_error_m
            tl = base / (c if c >= cos_cap else cos_cap)
            tol[li, k] = tl
            rk = r[beam[li, k]]
            drk = rk - t_line
            if not meets or not math.isfinite(rk):
                ck = 0
            elif drk > tl:
                ck = 1
            elif drk < -tl:
                ck = 3
            else:
                ck = 2
            cls[li, k] = ck
            dr[li, k] = drk if meets else np.nan
            if stop_at == k_max and (ck == 3 or not meets):
                stop_at = k
            # a frame: consecutive returns on the line reaching frame_m along it
            on = ck == 2 and abs(drk) * c <= tl * (c if c >= cos_cap else cos_cap)
            if on:
                tau_p = rk * sin_b[li, k]
                if not prev_on:
                    run0 = k
                    tau0 = tau_p
                if frame_first == k_max and abs(tau_p - tau0) >= frame_m:
                    frame_first = k
                    fa = run0
            prev_on = on
        framed[li] = fa < stop_at
        frame_at[li] = fa
        end = min(fa, stop_at)
        for k in range(k_max):
            inside[li, k] = k < end
