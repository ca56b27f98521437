"""The flicker detector's compiled path: re-projection of the window's returns and the pooled
consensus, in one call per scan (numba, compiled on first use and cached on disk).

Import only through :func:`.detectors.flicker.compiled_kernel`, which follows the package's
kernel switch (:mod:`.kernels`). What it changes against the numpy path
(:func:`.detectors.flicker.reproject`, :func:`.detectors.flicker.consensus`), and what not:

- Re-projection. numpy takes an arctan2 per earlier return and pass (the beam the first beam's
  origin sees it in, then that beam's own origin and yaw, until the beam stays). Here the beam
  is found without arctan2:
  an earlier scan's returns come in bearing order, so the beam the previous return fell in
  (advanced by the beam-index step between the two returns) is the first guess, and it is
  confirmed by which side of the beam's two edges the point lies on (two cross products with
  the edges' directions, numpy's cos / sin passed in), walking a few beams when it is off. A
  guess that does not settle within a few beams, lies at a full turn's seam or at the edge of
  a partial scan's field of view takes the numpy path's arithmetic (libm's atan2, which
  differs from numpy's SIMD arctan2 in the last bit for a few per cent of arguments). The two
  can name different beams only for a return within ~1e-15 rad of a beam edge. The range is
  the same sqrt(dx * dx + dy * dy) of the same differences, so every view is the numpy
  path's to the bit.
- The walk's start. The guess corrected by the sight line's angle (a division) is where the
  walk is judged from, but the walk itself runs from the uncorrected guess (pass 1) or from
  where the last return's beam moved to (pass 2): with the division off the chain from one
  return's beam to the next return's guess the re-projection takes half to two thirds of
  the time. The beam a walk settles on does not depend on where it starts: it is the one
  beam whose left edge has the direction on its left (or on it) and whose right edge does
  not, each edge's side test is one fixed expression, and only the one edge nearest the
  direction can come out on the wrong side by rounding (the next is a beam's width away),
  so the test changes side once along the beams. A walk from the cheap start that settles
  is therefore the walk from the corrected one, provided that one would have reached the
  beam within its steps (checked; else, or when the cheap walk does not settle, the walk from
  the corrected guess and the exact arithmetic follow as before): the beams, and so the
  flags, are those of the walk from the corrected guess.
- Registration. An earlier scan's views are dropped from a stretch of beams where they agree
  with too few current returns (flicker.Flicker._misregistered, the same expressions).
- Consensus. Each beam's views are sorted once; the pooled median of a beam and its
  neighbours is read off a merge of the pooled beams' sorted views (the same two order
  statistics np.sort gives, averaged the same way), and the tolerance, incidence and agreement
  are the numpy path's expressions in its order: flags and counts are identical.
- Objects. The short flagged beams on one surface with their short neighbours are unflagged
  inside the kernel (flicker.Flicker._objects through surfaces.unmapped_objects on the numpy
  path: the same expressions; numba's math.hypot and np.hypot are both libm's hypot).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["flicker_scan"]

_TWO_PI = 2.0 * math.pi
_MAX_WALK = 4        # beams a guess may be off before the point takes the exact path


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _exact_pass(px, py, i, ox, oy, yaw, a0, inc, full, n):
    """One pass of flicker.reproject for one point seen from beam i: its beam, or -1."""
    a = math.atan2(py - oy[i], px - ox[i]) - yaw[i] - a0
    if full:
        a = a % _TWO_PI
    else:
        a = (a + math.pi) % _TWO_PI - math.pi
    j = np.int64(np.rint(a / inc))
    if full:
        j = j % n
    if j < 0 or j >= n:
        return np.int64(-1)
    return j


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _walk(ux, uy, g, edge_c, edge_s, mid_c, mid_s, lo, hi):
    """The beam g' (lo <= g' <= hi) whose wedge holds direction (ux, uy), found from guess g,
    or -1 when it does not settle within _MAX_WALK beams inside [lo, hi]. Beam g spans
    edges g and g + 1 (at (g -+ 0.5) x increment from the reference bearing, counter-clockwise),
    and the direction must face the beam (not the opposite wedge)."""
    if g < lo:
        g = lo
    elif g > hi:
        g = hi
    for _ in range(_MAX_WALK + 1):
        if edge_c[g] * uy - edge_s[g] * ux < 0.0:
            if g == lo:
                return np.int64(-1)
            g -= 1
            continue
        if edge_c[g + 1] * uy - edge_s[g + 1] * ux >= 0.0:
            if g == hi:
                return np.int64(-1)
            g += 1
            continue
        if mid_c[g] * ux + mid_s[g] * uy > 0.0:
            return g
        return np.int64(-1)
    return np.int64(-1)


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _corrected(base, cross, dot, inc):
    """A walk's reference start: `base` moved by the sight line's angle off its centre in
    beams (tan ~ angle: cross / dot), when the point lies in front of it."""
    if dot > 0.0:
        return base + np.int64(np.rint(cross / (dot * inc)))
    return base


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _near_reference(found, base, cross, dot, inc, lo, hi):
    """Whether beam `found` lies within _MAX_WALK beams of the reference start
    _corrected(base, ...) clamped to lo..hi, so that a walk from there settles on it too.
    When the angle is clearly within _MAX_WALK - 1/2 beams of found - base (rounding is
    ~1e-15 of a beam), rint cannot put the start further than _MAX_WALK away, and clamping
    only brings it nearer found (inside lo..hi): no division then."""
    if dot > 0.0:
        d = dot * inc
        if abs(cross - (found - base) * d) <= (_MAX_WALK - 0.5) * d:
            return True
    return abs(found - min(max(_corrected(base, cross, dot, inc), lo), hi)) <= _MAX_WALK


@njit(cache=True, nogil=True, error_model="numpy")
def _views(bx, by, bidx, cnt, order, ox, oy, yaw, rot_c, rot_s, edge_c, edge_s, mid_c, mid_s,
           a0, inc, full, max_passes, views):
    """views[i, s] = the nearest return of earlier scan order[s] re-projected into beam i
    (inf where none)."""
    n = ox.shape[0]
    # The walk decides the beams whose wedge lies well inside the range numpy's wrap of the
    # bearing leaves unambiguous: beams 1..n-2 of a full turn (not the seam) and of a partial
    # scan those within half a turn of its first beam (numpy's [-pi, pi) wrap sends the rest
    # outside the field of view); a clockwise scan (inc < 0) takes the exact path throughout.
    lo = np.int64(1 if full else 0)
    hi = np.int64(-1)
    if inc > 0.0:
        limit = _TWO_PI if full else math.pi
        hi = min(np.int64(n - 2 if full else n - 1), np.int64(limit / inc - 1.5))
    beam = np.empty(bx.shape[1], np.int64)
    rng = np.empty(bx.shape[1])
    for s in range(order.shape[0]):
        slot = order[s]
        guess = np.int64(0)
        prev_idx = np.int64(0)
        shift = np.int64(0)     # the last return's beam change from pass 1 to its last pass
        # each return's beam and range first, into a buffer, the z-buffer after: a store
        # to a beam known only late would stall the loads of the next returns
        for q in range(cnt[slot]):
            beam[q] = -1
            px = bx[slot, q]
            py = by[slot, q]
            own = bidx[slot, q]
            guess += own - prev_idx     # the next return's beam, if nothing moved
            prev_idx = own
            # pass 1: from the first beam's origin and yaw
            ux = px - ox[0]
            uy = py - oy[0]
            if hi >= lo:
                # corrected by the sight line's angle off the guessed beam's centre, as below
                guess = min(max(guess, lo), hi)
                dot = mid_c[guess] * ux + mid_s[guess] * uy
                cross = mid_c[guess] * uy - mid_s[guess] * ux
                # the walk runs from the uncorrected guess: no division on the chain from
                # one return's beam to the next one's guess. What it settles on is what the
                # walk from the corrected guess would (see the module docstring); when that
                # walk would not settle, or this one does not, that walk runs
                i1 = _walk(ux, uy, guess, edge_c, edge_s, mid_c, mid_s, lo, hi)
                if i1 < 0 or not _near_reference(i1, guess, cross, dot, inc, lo, hi):
                    guess = _corrected(guess, cross, dot, inc)
                    i1 = _walk(ux, uy, guess, edge_c, edge_s, mid_c, mid_s, lo, hi)
                    if i1 < 0:
                        i1 = _exact_pass(px, py, 0, ox, oy, yaw, a0, inc, full, n)
            else:
                i1 = _exact_pass(px, py, 0, ox, oy, yaw, a0, inc, full, n)
            if i1 < 0:
                continue
            guess = i1
            # pass 2 and on: from the beam's own origin and yaw (rotated back to the first
            # beam's), until the beam no longer changes (flicker.reproject)
            cur = np.int64(0)
            i2 = i1
            passes = 1
            while i2 != cur and passes < max_passes:
                cur = i2
                passes += 1
                vx = px - ox[cur]
                vy = py - oy[cur]
                if hi >= lo:
                    # the sight line from beam cur's origin, turned back by the laser's turn
                    # since the first beam; its angle off beam cur's centre (small: tan ~
                    # angle) guesses the beam, so that the walk usually confirms it at once
                    u2x = rot_c[cur] * vx + rot_s[cur] * vy
                    u2y = rot_c[cur] * vy - rot_s[cur] * vx
                    dot = mid_c[cur] * u2x + mid_s[cur] * u2y
                    cross = mid_c[cur] * u2y - mid_s[cur] * u2x
                    # the walk starts where the last return's beam moved to in its second
                    # pass (the sweep moves neighbouring returns alike) and is checked
                    # against the corrected start as in pass 1
                    i2 = _walk(u2x, u2y, cur + shift if passes == 2 else cur, edge_c, edge_s,
                               mid_c, mid_s, lo, hi)
                    if i2 < 0 or not _near_reference(i2, cur, cross, dot, inc, lo, hi):
                        i2 = _walk(u2x, u2y, _corrected(cur, cross, dot, inc), edge_c,
                                   edge_s, mid_c, mid_s, lo, hi)
                        if i2 < 0:
                            i2 = _exact_pass(px, py, cur, ox, oy, yaw, a0, inc, full, n)
                else:
                    i2 = _exact_pass(px, py, cur, ox, oy, yaw, a0, inc, full, n)
                if i2 < 0:
                    break
            if i2 < 0:
                continue
            shift = i2 - i1
            vx = px - ox[i2]
            vy = py - oy[i2]
            beam[q] = i2
            rng[q] = math.sqrt(vx * vx + vy * vy)
        for q in range(cnt[slot]):
            i = beam[q]
            if i >= 0:
                views[i, s] = min(views[i, s], rng[q])


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _wrap(j, n):
    if j < 0:
        return j + n
    if j >= n:
        return j - n
    return j


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _pooled(c, i, n, full):
    """Beam of the c-th pooled column of beam i (0: itself, then +1, -1, +2, -2, ...), -1
    when it falls off a partial scan."""
    if c == 0:
        return i
    s = (c + 1) >> 1
    j = i + s if c & 1 else i - s
    if full:
        return _wrap(j, n)
    if j < 0 or j >= n:
        return np.int64(-1)
    return j


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _tolerances(med, i, n, full, two_inc, n_sigma, sigma_m, sigma_rel, min_error_m, cos_cap,
                step_share):
    """flicker.Flicker.tolerances at beam i (med[i] finite): (flag, agreement)."""
    mi = med[i]
    # _cos_incidence: the consensus range's change across the neighbouring beams
    if full:
        nxt = med[_wrap(i + 1, n)]
        prv = med[_wrap(i - 1, n)]
    else:
        nxt = med[min(i + 1, n - 1)]
        prv = med[max(i - 1, 0)]
    tan_i = abs(nxt - prv) / (two_inc * mi)
    cos_i = 1.0 / math.sqrt(1.0 + tan_i * tan_i)
    if not math.isfinite(cos_i):
        cos_i = 1.0
    tol = max(n_sigma * max(sigma_m, sigma_rel * mi), min_error_m)
    tol_along = tol / max(cos_i, cos_cap)
    # flicker._consensus_step: the beam spacing's share of the tolerances
    d_next = abs(nxt - mi)
    d_prev = abs(mi - prv)
    step = 0.0 if math.isnan(d_next) else d_next
    if not math.isnan(d_prev):
        step = max(step, d_prev)
    return tol_along + step, tol_along + step_share * step


@njit(cache=True, nogil=True, error_model="numpy")
def _drop_misregistered(views, ranges, valid, w, full, inc, n_sigma, sigma_m, sigma_rel,
                        min_error_m, cos_cap, sectors, align_share):
    """flicker.Flicker._misregistered on the views (n, earlier scans + 1; inf = none): the
    views of an earlier scan in a sector of beams where fewer than align_share of them agree
    with the current scan's own ranges are set to inf."""
    n, k1 = views.shape
    cur = np.empty(n)
    for i in range(n):
        cur[i] = np.float64(ranges[i]) if valid[i] else math.nan
    tol_a = np.zeros(n)
    two_inc = 2.0 * abs(inc)
    step_share = w + 0.5
    for i in range(n):
        if valid[i]:
            tol_a[i] = _tolerances(cur, i, n, full, two_inc, n_sigma, sigma_m, sigma_rel,
                                   min_error_m, cos_cap, step_share)[0]
    sectors = min(sectors, n)
    for s in range(k1 - 1):
        start = 0
        for g in range(sectors):
            stop = ((g + 1) * n) // sectors
            common = 0
            agree = 0
            for i in range(start, stop):
                v = views[i, s]
                if valid[i] and v < math.inf:
                    common += 1
                    agree += abs(v - cur[i]) <= tol_a[i]
            if agree < align_share * common:
                for i in range(start, stop):
                    views[i, s] = math.inf
            start = stop


@njit(cache=True, nogil=True, error_model="numpy")
def _sort_rows(views, cnt):
    """Each row's finite views sorted to its front, inf after them (a sentinel: the rows have
    one slot more than there are earlier scans); cnt[i] = row i's finite views."""
    n, width = views.shape
    for i in range(n):
        m = 0
        for s in range(width - 1):
            v = views[i, s]
            if v < math.inf:
                j = m
                while j > 0 and views[i, j - 1] > v:
                    views[i, j] = views[i, j - 1]
                    j -= 1
                views[i, j] = v
                m += 1
        for s in range(m, width):
            views[i, s] = math.inf
        cnt[i] = m


@njit(cache=True, nogil=True, error_model="numpy")
def _consensus(views, ranges, valid, w, full, inc, n_sigma, sigma_m, sigma_rel, min_error_m,
               cos_cap, agree_share, min_views, flags, short):
    """flicker.Flicker.score's pooled median, tolerance, agreement and flags from the views
    (n, earlier scans + 1; inf = none); returns the number of judged beams."""
    n, k1 = views.shape
    step_share = w + 0.5
    cnt = np.empty(n, np.int64)
    _sort_rows(views, cnt)
    width = 2 * w + 1
    cols = np.empty(width, np.int64)
    ptr = np.empty(width, np.int64)
    merged = np.empty(width * k1)
    med = np.empty(n)
    pooled_cnt = np.zeros(n, np.int64)
    for i in range(n):
        tot = 0
        for c in range(width):
            j = _pooled(c, i, n, full)
            cols[c] = j
            if j >= 0:
                tot += cnt[j]
        pooled_cnt[i] = tot
        if tot == 0:
            med[i] = math.nan
            continue
        lo = (tot - 1) >> 1
        hi = tot >> 1
        if width == 3 and cols[1] >= 0 and cols[2] >= 0:
            # beam i and its two neighbours: merge two sorted rows (inf-terminated, without
            # branches), then take the order statistics from that and the third row
            j1 = cols[1]
            j2 = cols[2]
            # the order statistics need the first hi + 1 of the three rows' values at most:
            # the merge of the first two stops there (the inf after it is then never read)
            m_ab = min(cnt[i] + cnt[j1], hi + 1)
            ia = 0
            ib = 0
            for t in range(m_ab):
                va = views[i, ia]
                vb = views[j1, ib]
                take = va <= vb
                merged[t] = va if take else vb
                ia += take
                ib += 1 - take
            merged[m_ab] = math.inf
            ia = 0
            ib = 0
            v_lo = 0.0
            v = 0.0
            for t in range(hi + 1):
                va = merged[ia]
                vb = views[j2, ib]
                take = va <= vb
                v = va if take else vb
                ia += take
                ib += 1 - take
                if t == lo:
                    v_lo = v
            med[i] = 0.5 * (v_lo + v)
            continue
        for c in range(width):
            ptr[c] = 0
        v_lo = 0.0
        v_hi = 0.0
        for t in range(hi + 1):
            best = -1
            bv = math.inf
            for c in range(width):
                j = cols[c]
                if j >= 0 and ptr[c] < cnt[j]:
                    v = views[j, ptr[c]]
                    if best < 0 or v < bv:
                        best = c
                        bv = v
            ptr[best] += 1
            if t == lo:
                v_lo = bv
            if t == hi:
                v_hi = bv
        med[i] = 0.5 * (v_lo + v_hi)
    judged = 0
    two_inc = 2.0 * abs(inc)
    for i in range(n):
        if not valid[i] or pooled_cnt[i] < min_views:
            continue
        mi = med[i]
        tol_flag, tol_agree = _tolerances(med, i, n, full, two_inc, n_sigma, sigma_m,
                                          sigma_rel, min_error_m, cos_cap, step_share)
        agree = 0
        for c in range(width):
            j = _pooled(c, i, n, full)
            if j < 0:
                continue
            # every slot, the inf after a row's views never agreeing: a fixed trip count
            for q in range(k1):
                agree += abs(views[j, q] - mi) <= tol_agree
        if agree < agree_share * max(pooled_cnt[i], 1):
            continue
        judged += 1
        r = np.float64(ranges[i])
        if abs(r - mi) > tol_flag:
            flags[i] = True
            if r < mi:
                short[i] = True
    return judged


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _linked(ranges, cb, sb, a, b, n_sigma, sigma_m, sigma_rel, gap_ratio, gap_inf):
    """surfaces.surface_runs' link from beam a to the next beam b: b's return within the gap
    a surface leaves after a's (surfaces.surface_gaps, entry b; the same expressions)."""
    ra = np.float64(ranges[a])
    rb = np.float64(ranges[b])
    dx = (rb * cb[b] + 0.0) - (ra * cb[a] + 0.0)
    dy = (rb * sb[b] + 0.0) - (ra * sb[a] + 0.0)
    if gap_inf:
        return math.hypot(dx, dy) <= math.inf
    return math.hypot(dx, dy) <= ra * gap_ratio + n_sigma * max(sigma_m, sigma_rel * rb)


@njit(cache=True, nogil=True, error_model="numpy")
def _keep_objects(flags, short, ranges, cb, sb, n_sigma, sigma_m, sigma_rel, gap_ratio,
                  gap_inf, min_beams, circular):
    """flicker.Flicker._objects: the `short` beams in a run of at least `min_beams` on one
    surface (surfaces.unmapped_objects, laser frame) are unflagged. A full circle is walked
    from its first beam that is not short, so a run may cross the seam (none can when every
    beam is short: surfaces.surface_runs cuts it at beam 0 then)."""
    n = short.shape[0]
    if min_beams <= 0:
        return
    start = -1
    for i in range(n):
        if not short[i]:
            start = i
            break
    if start < 0 or not circular:
        start = 0
    first = 0           # position (from start) of the current run's first beam
    length = 0
    prev = np.int64(-1)
    for t in range(n + 1):
        i = np.int64(-1)
        if t < n:
            i = start + t
            if i >= n:
                i -= n
        if i >= 0 and short[i] and length > 0 and _linked(
                ranges, cb, sb, prev, i, n_sigma, sigma_m, sigma_rel, gap_ratio, gap_inf):
            length += 1
        else:
            if length >= min_beams:
                for u in range(first, first + length):
                    j = start + u
                    flags[j - n if j >= n else j] = False
            length = 0
            if i >= 0 and short[i]:
                first = t
                length = 1
        prev = i


@njit(cache=True, nogil=True, error_model="numpy")
def flicker_scan(bx, by, bidx, cnt, order, ox, oy, yaw, rot_c, rot_s, half_c, half_s, a0, inc,
                 full, ranges, valid, w, n_sigma, sigma_m, sigma_rel, min_error_m, cos_cap,
                 agree_share, min_views, max_passes, sectors, align_share, cb, sb, gap_ratio,
                 gap_inf, min_beams, circular, work, flags, short):
    """One scan of the flicker detector against its window (see the module docstring):
    fills `flags` (the short ones on one surface with their neighbours left out:
    :func:`_keep_objects`) and `short` (flagged beams in front of the consensus), returns
    the number of judged beams. `half_c, half_s` are cos / sin of the laser-frame bearings
    a0 + (h / 2 - 1 / 2) inc, h = 0..2n: the beams' edges (even h) and centres (odd h),
    turned here by the first beam's yaw; `cb, sb` those of the beams themselves. `work`
    holds the views (n x (earlier scans + 1) floats at least), kept by the caller across
    scans: a new array of that size each scan would be mapped and faulted in afresh."""
    n = ox.shape[0]
    cy = math.cos(yaw[0])
    sy = math.sin(yaw[0])
    edge_c = np.empty(n + 1)
    edge_s = np.empty(n + 1)
    mid_c = np.empty(n)
    mid_s = np.empty(n)
    for h in range(2 * n + 1):
        c = cy * half_c[h] - sy * half_s[h]
        s = sy * half_c[h] + cy * half_s[h]
        if h & 1:
            mid_c[h >> 1] = c
            mid_s[h >> 1] = s
        else:
            edge_c[h >> 1] = c
            edge_s[h >> 1] = s
    views = work[:n * (order.shape[0] + 1)].reshape((n, order.shape[0] + 1))
    views[:] = math.inf
    _views(bx, by, bidx, cnt, order, ox, oy, yaw, rot_c, rot_s, edge_c, edge_s, mid_c, mid_s,
           a0, inc, full, max_passes, views)
    if sectors > 0:
        _drop_misregistered(views, ranges, valid, w, full, inc, n_sigma, sigma_m, sigma_rel,
                            min_error_m, cos_cap, sectors, align_share)
    judged = _consensus(views, ranges, valid, w, full, inc, n_sigma, sigma_m, sigma_rel,
                        min_error_m, cos_cap, agree_share, min_views, flags, short)
    _keep_objects(flags, short, ranges, cb, sb, n_sigma, sigma_m, sigma_rel, gap_ratio,
                  gap_inf, min_beams, circular)
    return judged
