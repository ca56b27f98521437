"""Single-scan glass and mirror cues (scan_glass, scan_mirror): a plain-loop reference of both
detectors from the raw ranges up, matched on random and synthetic scans, and synthetic scenes
cast here from first principles (a mirror with its ghost room, a pane set in a wall: flagged; a
clean rectangular room, a corridor, a doorway, a person: not flagged)."""

from __future__ import annotations

import importlib.util
import math

import numpy as np
import pytest

from real_recordings import real_recording
from sentinel_slam.core import kernels
from sentinel_slam.core.detectors import REGISTRY, build_detectors
from sentinel_slam.core.detectors.base import ScanContext
from sentinel_slam.core.detectors.scan_glass import ScanGlass
from sentinel_slam.core.detectors.scan_mirror import (
    CONTRADICTED,
    HIDDEN,
    MATCHED,
    SELF,
    UNJUDGED,
    ScanMirror,
)
from sentinel_slam.core.detectors.single_scan import BEYOND, FRONT, NONE, ON
from sentinel_slam.errors import ParameterError
from sentinel_slam.params import Params, get_profile
from sentinel_slam.types import Scan

N = 1440
INC = 2 * math.pi / N


def _params(**kv) -> Params:
    base = {"detection.scan_mirror.enabled": True, "detection.scan_glass.enabled": True}
    return Params().with_values({**base, **kv})


# ---------------------------------------------------------------------------- scenes


def _segments_hit(o, u, segs):
    """Nearest hit of the ray (o, u) on `segs` [(x0, y0, x1, y1, kind)]: (t, index)."""
    best, idx = math.inf, -1
    for k, (ax, ay, bx, by, _) in enumerate(segs):
        ex, ey = bx - ax, by - ay
        den = u[0] * ey - u[1] * ex
        if abs(den) < 1e-12:
            continue
        qx, qy = ax - o[0], ay - o[1]
        t = (qx * ey - qy * ex) / den
        s = (qx * u[1] - qy * u[0]) / den
        if t > 1e-9 and 0.0 <= s <= 1.0 and t < best:
            best, idx = t, k
    return best, idx


def cast(segs, x, y, yaw=0.0, glass_cone_deg=4.0, mirror_cone_deg=2.0, noise=0.0,
         rng=None, dust_every=0):
    """Ranges of a full-circle scan at (x, y, yaw) among `segs` of kind 'wall', 'glass'
    (returns within its cone of normal, else transmits; with `dust_every` > 0 every that
    many transmitted beams returns from the pane's surface instead) or 'mirror' (returns
    within its cone, else folds). Returns (ranges, wrong): wrong = off the range the scene
    with every surface opaque gives by more than 5 cm."""
    r = np.full(N, np.inf)
    truth = np.full(N, np.inf)
    n_through = 0
    for i in range(N):
        th = yaw - math.pi + i * INC
        u = (math.cos(th), math.sin(th))
        t0, _ = _segments_hit((x, y), u, segs)
        truth[i] = t0
        o, acc = (x, y), 0.0
        for _ in range(4):
            t, k = _segments_hit(o, u, segs)
            if k < 0:
                acc = math.inf
                break
            ax, ay, bx, by, kind = segs[k]
            ln = math.hypot(bx - ax, by - ay)
            tx, ty = (bx - ax) / ln, (by - ay) / ln
            inc = math.degrees(math.acos(min(1.0, abs(u[0] * ty - u[1] * tx))))
            acc += t
            hit = (o[0] + t * u[0], o[1] + t * u[1])
            if kind == "wall":
                break
            if kind == "glass":
                if inc <= glass_cone_deg:
                    break
                n_through += 1
                if dust_every and n_through % dust_every == 0:
                    break
                o = (hit[0] + 1e-6 * u[0], hit[1] + 1e-6 * u[1])
                continue
            if inc <= mirror_cone_deg:
                break
            dot = u[0] * tx + u[1] * ty
            u = (2 * dot * tx - u[0], 2 * dot * ty - u[1])
            o = (hit[0] + 1e-6 * u[0], hit[1] + 1e-6 * u[1])
        r[i] = acc
    if noise:
        r = r + rng.normal(0.0, noise, N)
    wrong = np.isfinite(r) & ~(np.abs(r - truth) <= 0.05)
    return r.astype(np.float32), wrong


def _box(x0, y0, x1, y1, kind="wall"):
    return [(x0, y0, x1, y0, kind), (x1, y0, x1, y1, kind), (x1, y1, x0, y1, kind),
            (x0, y1, x0, y0, kind)]


def ctx_of(r, stamp=1):
    sc = Scan(ranges=r, angle_min=-math.pi, angle_increment=INC, range_min=0.05,
              range_max=12.0, stamp_ns=stamp)
    valid = np.isfinite(r) & (r > 0.05) & (r < 12.0)
    return ScanContext(scan=sc, valid=valid, limits=(0.05, 12.0))


ROOM = _box(0.0, 0.0, 6.0, 4.0)


def mirror_room():
    """A 6 x 4 m room with a 2 m mirror on its north wall (x 2-4)."""
    return [s for s in ROOM if s[1] != 4.0 or s[3] != 4.0] + [
        (6.0, 4.0, 4.0, 4.0, "wall"), (4.0, 4.0, 2.0, 4.0, "mirror"),
        (2.0, 4.0, 0.0, 4.0, "wall")]


def glass_room():
    """The same room with a 2 m pane in its north wall (x 2-4) and a 5 m deep room behind."""
    return [s for s in ROOM if s[1] != 4.0 or s[3] != 4.0] + [
        (6.0, 4.0, 4.0, 4.0, "wall"), (4.0, 4.0, 2.0, 4.0, "glass"),
        (2.0, 4.0, 0.0, 4.0, "wall"), (0.0, 4.0, 0.0, 9.0, "wall"),
        (0.0, 9.0, 6.0, 9.0, "wall"), (6.0, 9.0, 6.0, 4.0, "wall")]


def _pr(det, scenes):
    tp = fp = fn = 0
    for r, wrong in scenes:
        f = det.score(ctx_of(r)).flags
        tp += int(np.count_nonzero(f & wrong))
        fp += int(np.count_nonzero(f & ~wrong))
        fn += int(np.count_nonzero(~f & wrong))
    return tp, fp, fn


POSES = [(3.0, 1.5), (2.8, 2.0), (3.3, 1.0), (3.1, 2.6)]


def test_a_mirror_and_its_ghost_room_are_flagged():
    rng = np.random.default_rng(1)
    scenes = [cast(mirror_room(), x, y, noise=0.005, rng=rng) for x, y in POSES]
    assert all(w.sum() > 50 for _, w in scenes)
    tp, fp, fn = _pr(ScanMirror(_params()), scenes)
    assert tp / (tp + fp) >= 0.9
    assert tp / (tp + fn) >= 0.5


def test_a_pane_in_a_wall_is_seen_through_and_flagged():
    rng = np.random.default_rng(2)
    scenes = [cast(glass_room(), x, y, noise=0.005, rng=rng) for x, y in POSES]
    tp, fp, fn = _pr(ScanGlass(_params()), scenes)
    assert tp / (tp + fp) >= 0.9
    assert tp / (tp + fn) >= 0.5


def test_a_free_standing_pane_is_flagged_up_to_its_dust():
    # no frame: the pane is known to go on only as far as it is seen again on its line
    pane = [*ROOM, (2.0, 1.5, 4.0, 1.5, "glass")]
    rng = np.random.default_rng(3)
    scenes = [cast(pane, x, 0.7, noise=0.005, rng=rng, dust_every=15)
              for x in (2.7, 3.0, 3.3)]
    tp, fp, _fn = _pr(ScanGlass(_params()), scenes)
    assert tp > 0
    assert tp / (tp + fp) >= 0.9
    none = [cast(pane, x, 0.7, noise=0.005, rng=rng) for x in (2.7, 3.0, 3.3)]
    assert _pr(ScanGlass(_params()), none)[0:2] == (0, 0)


CLEAN = {
    "rectangular room": (ROOM, [(3.0, 2.0), (1.0, 1.0), (5.0, 3.0), (3.0, 0.5)]),
    "corridor": ([(0.0, 0.0, 20.0, 0.0, "wall"), (0.0, 2.0, 20.0, 2.0, "wall"),
                  (0.0, 0.0, 0.0, 2.0, "wall"), (20.0, 0.0, 20.0, 2.0, "wall")],
                 [(5.0, 1.0), (10.0, 0.6), (15.0, 1.4)]),
    # a doorway (x 2.6-3.4) in the north wall into a deeper room
    "doorway": ([s for s in ROOM if s[1] != 4.0 or s[3] != 4.0]
                + [(6.0, 4.0, 3.4, 4.0, "wall"), (2.6, 4.0, 0.0, 4.0, "wall"),
                   (0.0, 4.0, 0.0, 9.5, "wall"), (0.0, 9.5, 6.0, 9.5, "wall"),
                   (6.0, 9.5, 6.0, 4.0, "wall")],
                 [(3.0, 1.5), (2.5, 2.5), (3.5, 3.0)]),
    # a person: two legs (12 cm across, 16-gons) in front of the room's wall
    "person": (ROOM + [seg for cx in (2.9, 3.15) for seg in (
        (cx + 0.06 * math.cos(2 * math.pi * k / 16), 2.8 + 0.06 * math.sin(2 * math.pi * k / 16),
         cx + 0.06 * math.cos(2 * math.pi * (k + 1) / 16),
         2.8 + 0.06 * math.sin(2 * math.pi * (k + 1) / 16), "wall") for k in range(16))],
               [(3.0, 2.0), (3.0, 1.0), (2.0, 1.8)]),
}


@pytest.mark.parametrize("name", sorted(CLEAN))
def test_clean_scenes_are_not_flagged(name):
    segs, poses = CLEAN[name]
    rng = np.random.default_rng(4)
    p = _params()
    for x, y in poses:
        r, wrong = cast(segs, x, y, noise=0.01, rng=rng)
        assert not wrong.any()
        c = ctx_of(r)
        for det in (ScanMirror(p), ScanGlass(p)):
            assert det.score(c).n_flagged == 0, (name, x, y, det.name)


# ---------------------------------------------------------------------------- plain loops


def _ref_geometry(r32, valid, p: Params):
    d = p.detection
    n = r32.shape[0]
    r = [float(r32[i]) if valid[i] else math.nan for i in range(n)]
    th = [-math.pi + i * INC for i in range(n)]
    sig = [max(d.range_sigma_m, d.range_sigma_rel * (r[i] if valid[i] else 0.0))
           for i in range(n)]
    return r, th, sig


def _ref_surfaces(r, th, sig, valid, d, max_gap):
    vi = [i for i in range(len(r)) if valid[i]]
    surf = [-1] * len(r)
    groups: list[list[int]] = []
    for k, i in enumerate(vi):
        if k > 0:
            j = vi[k - 1]
            gap = i - j
            step = math.hypot(r[i] * math.cos(th[i]) - r[j] * math.cos(th[j]),
                              r[i] * math.sin(th[i]) - r[j] * math.sin(th[j]))
            span = gap * INC
            room = math.sin(d.object_break_angle_rad - span)
            allowed = (r[j] * math.sin(span) / room if room > 0 else math.inf) \
                + d.n_sigma * sig[j]
            if gap <= 1 + max_gap and step <= allowed:
                groups[-1].append(i)
                surf[i] = len(groups) - 1
                continue
        groups.append([i])
        surf[i] = len(groups) - 1
    return groups, surf


def _ref_patches(groups, r, th, sig, min_beams, k_sigma, lo, hi):
    out = []      # (alpha, d, anchor, step, patch)
    for gi, grp in enumerate(groups):
        a, b = grp[0], grp[-1]
        half = 0.5 * (b - a) * INC
        if len(grp) < min_beams or not lo <= half <= hi:
            continue
        alpha = 0.5 * (th[a] + th[b])
        proj = [r[i] * math.cos(th[i] - alpha) for i in grp]
        dd = sum(proj) / len(grp)
        res = [v - dd for v in proj]
        rms = math.sqrt(sum(v * v for v in res) / len(grp))
        s = sum(sig[i] for i in grp) / len(grp)
        tau = [r[i] * math.sin(th[i] - alpha) for i in grp]
        mt = sum(tau) / len(grp)
        vt = sum((t - mt) ** 2 for t in tau)
        num = sum((t - mt) * v for t, v in zip(tau, res, strict=True))
        if vt > 0:
            slope, se = num / vt, s / math.sqrt(vt)
            tilt_bad = abs(slope) > math.tan(min(hi + 3 * math.atan(se), 1.5))
        else:
            tilt_bad = False
        if rms <= k_sigma * s and not tilt_bad:
            out.append((alpha, dd, a, -1, gi))
            out.append((alpha, dd, b, 1, gi))
    return out


def _ref_end_lines(groups, r, th, sig, fit_m, k_sigma):
    out = []
    pts = {i: (r[i] * math.cos(th[i]), r[i] * math.sin(th[i])) for grp in groups for i in grp}
    for grp in groups:
        for side in (1, -1):
            order = grp[::-1] if side == 1 else grp
            end = order[0]
            cap = min(len(grp), math.ceil(2.0 * fit_m / (r[end] * INC)))
            win = []
            for i in order[:cap]:
                if math.hypot(pts[i][0] - pts[end][0], pts[i][1] - pts[end][1]) > fit_m:
                    break
                win.append(i)
            kx = len(win)
            mx = sum(pts[i][0] for i in win) / kx
            my = sum(pts[i][1] for i in win) / kx
            sxx = sum((pts[i][0] - mx) ** 2 for i in win) / kx
            syy = sum((pts[i][1] - my) ** 2 for i in win) / kx
            sxy = sum((pts[i][0] - mx) * (pts[i][1] - my) for i in win) / kx
            tr = 0.5 * (sxx + syy)
            minor = max(tr - math.sqrt((0.5 * (sxx - syy)) ** 2 + sxy * sxy), 0.0)
            alpha = 0.5 * math.atan2(2 * sxy, sxx - syy) + 0.5 * math.pi
            dd = mx * math.cos(alpha) + my * math.sin(alpha)
            if dd < 0:
                alpha, dd = alpha + math.pi, -dd
            lo, hi = min(win), max(win)
            span = math.hypot(pts[hi][0] - pts[lo][0], pts[hi][1] - pts[lo][1])
            s = max(sig[lo], sig[hi])
            if kx >= 3 and span >= 0.9 * fit_m and math.sqrt(minor) <= k_sigma * s and dd > 0:
                out.append((alpha, dd, end, side, -1))
    return out


def _tol(t_line, cos_b, d):
    base = max(d.n_sigma * max(d.range_sigma_m, d.range_sigma_rel * t_line), d.min_error_m)
    return base / max(cos_b, 1.0 / 3.0)


def _ref_class(r, th, alpha, dd, b, d, min_depth=0.0):
    cos_b = math.cos(th[b] - alpha)
    if cos_b <= 0.05:
        return NONE, math.nan
    t_line = dd / cos_b
    if math.isnan(r[b]):
        return NONE, math.nan
    tol = _tol(t_line, cos_b, d)
    dr = r[b] - t_line
    if dr > max(tol, min_depth):
        return BEYOND, dr
    if dr < -tol:
        return FRONT, dr
    return ON, dr


def _ref_first(r, th, line, d, max_gap, min_depth):
    alpha, dd, a, step, _ = line
    n = len(r)
    for k in range(1, max_gap + 2):
        b = (a + step * k) % n
        if not math.isnan(r[b]):
            c = _ref_class(r, th, alpha, dd, b, d, min_depth)[0]
            # and a clear jump along the beam itself
            return c if c != BEYOND or r[b] - r[a] > min_depth else ON
    return NONE


def _ref_walk(r, th, line, d, max_extent, frame_m):
    """[(beam, class, dr)] of the steps inside the walk, and whether it ended on a frame."""
    alpha, dd, a, step, _ = line
    n = len(r)
    rel_a = math.atan2(math.sin(th[a] - alpha), math.cos(th[a] - alpha))
    tau_a = dd * math.tan(th[a] - alpha)
    lim = math.atan2(tau_a + max_extent, dd) if step > 0 else math.atan2(tau_a - max_extent, dd)
    want = math.ceil(abs(lim - rel_a) / INC)
    steps, run_start, run_tau = [], None, 0.0
    for k in range(1, min(want, n // 2) + 1):
        b = (a + step * k) % n
        rel = th[b] - alpha
        if math.cos(rel) <= 0.05 or abs(dd * math.tan(rel) - tau_a) > max_extent + 1e-9:
            return steps, False
        c, dr = _ref_class(r, th, alpha, dd, b, d)
        if c == FRONT:
            return steps, False
        cos_b = math.cos(rel)
        if c == ON and abs(dr) * cos_b <= _tol(dd / cos_b, cos_b, d) * max(cos_b, 1.0 / 3.0):
            tp = r[b] * math.sin(rel)
            if run_start is None:
                run_start, run_tau = len(steps), tp
            if abs(tp - run_tau) >= frame_m:
                return steps[:run_start], True
        else:
            run_start = None
        steps.append((b, c, dr))
    return steps, False


def _ref_fold(r, th, alpha, dd, b, d, q, tangent, surf):
    n = len(r)
    gx, gy = r[b] * math.cos(th[b]), r[b] * math.sin(th[b])
    nx, ny = math.cos(alpha), math.sin(alpha)
    s = gx * nx + gy * ny - dd
    qx, qy = gx - 2 * s * nx, gy - 2 * s * ny
    rq = math.hypot(qx, qy)
    sg = max(d.range_sigma_m, d.range_sigma_rel * r[b])
    sq = max(d.range_sigma_m, d.range_sigma_rel * rq)
    tol = max(q.match_n_sigma * math.sqrt(sg * sg + sq * sq), d.min_error_m)
    j0 = round((math.atan2(qy, qx) + math.pi) / INC)
    best, bj, past, seen = math.inf, 0, True, False
    for dj in (-1, 0, 1):
        j = (j0 + dj) % n
        if math.isnan(r[j]):
            past = False
            continue
        diff = r[j] - rq
        if abs(diff) < best:
            best, bj = abs(diff), j
        past &= diff > tol
        seen = True
    if not (s > tol and rq < 12.0):
        return UNJUDGED
    if best <= tol:
        tx, ty = tangent[bj]
        square = not (abs(tx * nx + ty * ny) < math.cos(q.square_rad)) or surf[bj] == surf[b]
        return SELF if square else MATCHED
    return CONTRADICTED if past and seen else HIDDEN


def _ref_tangent(r, th, chord):
    n = len(r)
    out = []
    for i in range(n):
        ri = r[i] if not math.isnan(r[i]) else 1.0
        k = int(np.clip(np.rint(0.5 * chord / (ri * INC)), 1, n // 8))
        hi, lo = (i + k) % n, (i - k) % n
        if math.isnan(r[hi]) or math.isnan(r[lo]):
            out.append((math.nan, math.nan))
            continue
        dx = r[hi] * math.cos(th[hi]) - r[lo] * math.cos(th[lo])
        dy = r[hi] * math.sin(th[hi]) - r[lo] * math.sin(th[lo])
        h = math.hypot(dx, dy)
        out.append((dx / h, dy / h) if h > 0 else (math.nan, math.nan))
    return out


def ref_mirror(r32, valid, p: Params) -> np.ndarray:
    """Plain-loop reference of ScanMirror's flags."""
    d, q = p.detection, p.detection.scan_mirror
    r, th, sig = _ref_geometry(r32, valid, p)
    groups, surf = _ref_surfaces(r, th, sig, valid, d, q.max_gap_beams)
    ends = _ref_end_lines(groups, r, th, sig, q.min_line_m, q.straight_n_sigma)
    patches = _ref_patches(groups, r, th, sig, 2, q.straight_n_sigma, 0.0, q.cone_rad)
    first = {id(ln): _ref_first(r, th, ln, d, q.max_gap_beams, q.min_depth_m)
             for ln in ends + patches}
    cands = [(ln, False) for ln in ends if first[id(ln)] == BEYOND]
    for ln in patches:
        both = [m for m in patches if m[4] == ln[4]]
        if all(first[id(m)] == BEYOND for m in both):
            cands.append((ln, True))
    tangent = _ref_tangent(r, th, q.chord_m)
    k_off = round(q.angle_search_rad / q.angle_step_rad)
    offs = [q.angle_step_rad * k for k in range(-k_off, k_off + 1)]
    flags = np.zeros(len(r), dtype=bool)
    results = []
    for ln, is_patch in cands:
        steps, framed = _ref_walk(r, th, ln, d, q.max_extent_m, q.frame_m)
        beams = [b for b, c, _ in steps if c == BEYOND]
        if not beams:
            continue
        best = None
        mid = [_ref_fold(r, th, ln[0], ln[1], b, d, q, tangent, surf) for b in beams]
        search = is_patch and mid.count(MATCHED) >= q.min_support_beams
        for off in (offs if search else [0.0]):
            alpha = ln[0] + off
            jd = [_ref_fold(r, th, alpha, ln[1], b, d, q, tangent, surf) for b in beams]
            last = max([e for e, v in enumerate(jd) if v == MATCHED], default=-1)
            cut = next((e for e in range(len(jd) - 1)
                        if jd[e] == CONTRADICTED and jd[e + 1] == CONTRADICTED), len(jd))
            if is_patch:
                jd = [v if e <= last else UNJUDGED for e, v in enumerate(jd)]
            m, c = jd.count(MATCHED), jd.count(CONTRADICTED)
            longest, reach, run = 0.0, -1, []
            for e, v in enumerate([*jd, HIDDEN]):
                if v in (CONTRADICTED, HIDDEN, SELF):
                    if run:
                        a, b = beams[run[0]], beams[run[-1]]
                        span = math.hypot(r[a] * math.cos(th[a]) - r[b] * math.cos(th[b]),
                                          r[a] * math.sin(th[a]) - r[b] * math.sin(th[b]))
                        if span >= q.min_support_m and len(run) >= q.min_support_beams:
                            longest = max(longest, span)
                            reach = max(reach, run[-1])
                    run = []
                elif v == MATCHED:
                    run.append(e)
            ok = longest >= q.min_support_m and m >= q.match_share * (m + c) \
                and (is_patch or framed)
            if ok and (best is None or m > best[0]):
                best = (m, jd, cut, reach)
        if best is not None:
            results.append((ln, is_patch, beams, best))
    for ln, is_patch, beams, best in results:
        if is_patch and sum(m[1] and m[0][4] == ln[4] for m in results) < 2:
            continue          # a patch needs its ghosts on both sides
        _, jd, cut, reach = best
        hit = [e for e, v in enumerate(jd) if v in (MATCHED, HIDDEN, SELF)
               and (not is_patch or (e < cut and e <= reach))]
        for s in {surf[beams[e]] for e in hit}:
            on = [e for e in hit if surf[beams[e]] == s]
            mk = sum(jd[e] == MATCHED for e in on)
            jk = sum(jd[e] != HIDDEN for e in on)
            if mk >= 1 and 2 * mk >= jk:
                for e in on:
                    flags[beams[e]] = True
    return flags


def ref_glass(r32, valid, p: Params) -> np.ndarray:
    """Plain-loop reference of ScanGlass's flags."""
    d, q = p.detection, p.detection.scan_glass
    r, th, sig = _ref_geometry(r32, valid, p)
    groups, _ = _ref_surfaces(r, th, sig, valid, d, q.max_gap_beams)
    patches = _ref_patches(groups, r, th, sig, q.min_patch_beams, q.straight_n_sigma,
                           q.cone_min_rad, q.cone_max_rad)
    flags = np.zeros(len(r), dtype=bool)
    by_patch: dict[int, list] = {}
    for ln in patches:
        by_patch.setdefault(ln[4], []).append(ln)
    for sides in by_patch.values():
        if not all(_ref_first(r, th, ln, d, q.max_gap_beams, q.min_depth_m) == BEYOND
                   for ln in sides):
            continue
        walks = [_ref_walk(r, th, ln, d, q.max_extent_m, q.frame_m) for ln in sides]
        n_beyond = [sum(c == BEYOND for _, c, _ in st) for st, _ in walks]
        if not all(nb >= q.min_through_beams for nb in n_beyond):
            continue
        for st, framed in walks:
            clear = [c == BEYOND and dr > q.min_depth_m for _, c, dr in st]
            seen = [k for k in range(1, len(st) - 1)
                    if st[k][1] == ON and clear[k - 1] and clear[k + 1]]
            reach = len(st) if framed else (seen[-1] + 1 if seen else 0)
            for k in range(min(reach, len(st))):
                if st[k][1] == BEYOND:
                    flags[st[k][0]] = True
    return flags


def _scenes_for_reference():
    rng = np.random.default_rng(7)
    out = [cast(mirror_room(), x, y, noise=0.005, rng=rng)[0] for x, y in POSES[:2]]
    out += [cast(glass_room(), x, y, noise=0.005, rng=rng)[0] for x, y in POSES[:2]]
    out += [cast([*ROOM, (2.0, 1.5, 4.0, 1.5, "glass")], 3.0, 0.7, noise=0.005, rng=rng,
                 dust_every=15)[0]]
    # random scans: rooms of random range steps, with dropped beams and spikes
    for _ in range(4):
        base = np.repeat(rng.uniform(0.3, 6.0, N // 40), 40)
        r = base + rng.normal(0.0, 0.01, N)
        r[rng.random(N) < 0.08] = np.inf
        spike = rng.random(N) < 0.03
        r[spike] = rng.uniform(0.2, 8.0, int(spike.sum()))
        out.append(r.astype(np.float32))
    return out


def test_mirror_matches_its_plain_loop_reference():
    p = _params()
    det = ScanMirror(p)
    total = 0
    for r in _scenes_for_reference():
        c = ctx_of(r)
        got = det.score(c).flags
        np.testing.assert_array_equal(got, ref_mirror(r, c.valid, p))
        total += int(got.sum())
    assert total > 100


def test_glass_matches_its_plain_loop_reference():
    p = _params()
    det = ScanGlass(p)
    total = 0
    for r in _scenes_for_reference():
        c = ctx_of(r)
        got = det.score(c).flags
        np.testing.assert_array_equal(got, ref_glass(r, c.valid, p))
        total += int(got.sum())
    assert total > 100


@pytest.mark.skipif(importlib.util.find_spec("numba") is None, reason="numba is not installed")
def test_the_geometry_kernels_match_the_numpy_path_bit_for_bit():
    # the returns and surfaces both cues take on every scan: compiled against numpy, on the
    # reference scenes, partial and clockwise scans, float64 ranges, every gap rule, a scan
    # without returns; then both cues' flags on both paths (each checked by its loop above)
    from sentinel_slam.core.detectors.single_scan import jumps, scan_geometry, walk

    d = _params().detection
    scans = [(r, 0.0, INC) for r in _scenes_for_reference()]
    r0 = scans[0][0]
    scans += [(r0[: N // 2], -1.0, INC), (r0[::-1].copy(), math.pi, -INC),
              (r0.astype(np.float64), 0.0, INC), (np.full(N, np.inf, np.float32), 0.0, INC)]
    fields = ("r", "sigma", "vi", "first", "last", "surface", "x", "y", "th")
    for r, a0, inc in scans:
        valid = np.isfinite(r) & (r > 0.05) & (r < 12.0)
        for gap in (0, 2, 3, 7):
            fast, slow = kernels.on_both(lambda r=r, a0=a0, inc=inc, valid=valid, gap=gap:
                                         scan_geometry(r, valid, a0, inc, d.range_sigma_m,
                                                       d.range_sigma_rel, d.n_sigma,
                                                       d.object_break_angle_rad, gap))
            for f in fields:
                a, b = getattr(fast, f), getattr(slow, f)
                assert a.dtype == b.dtype, f
                np.testing.assert_array_equal(a, b, err_msg=f)
            assert fast.full == slow.full
            for depth in (0.0, 0.15):
                jf, js = kernels.on_both(lambda g=slow, gap=gap, depth=depth:
                                         jumps(g, gap, depth))
                for a, b in zip(jf, js, strict=True):
                    assert a.dtype == b.dtype
                    np.testing.assert_array_equal(a, b)
    p = _params()
    det = ScanMirror(p)
    n_walks = 0
    for r in _scenes_for_reference():
        valid = np.isfinite(r) & (r > 0.05) & (r < 12.0)
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            g = scan_geometry(r, valid, 0.0, INC, d.range_sigma_m, d.range_sigma_rel, d.n_sigma,
                              d.object_break_angle_rad, 2)
            lines, _ = det.candidates(g)
            for first_steps in (2, 48):    # walked on past their first steps, or not
                wf, ws = kernels.on_both(lambda g=g, lines=lines, k=first_steps: walk(
                    g, lines, 3.0, 0.3, d.n_sigma, d.min_error_m, d.range_sigma_m,
                    d.range_sigma_rel, first_steps=k))
                for f in ("beam", "cls", "tol", "inside", "framed", "frame_at", "dr"):
                    a, b = getattr(wf, f), getattr(ws, f)
                    assert a.dtype == b.dtype, f
                    np.testing.assert_array_equal(a, b, err_msg=f)
        n_walks += lines.size
    assert n_walks > 10
    for r in _scenes_for_reference()[:5]:
        for cls in (ScanMirror, ScanGlass):
            fast, slow = kernels.on_both(lambda r=r, cls=cls: cls(p).score(ctx_of(r)).flags)
            np.testing.assert_array_equal(fast, slow)


@pytest.mark.skipif(importlib.util.find_spec("numba") is None, reason="numba is not installed")
@pytest.mark.parametrize(("world", "condition"), [("arena", "mirror"), ("office", "office")])
def test_the_mirror_kernels_match_the_numpy_path_on_simulated_runs(world, condition):
    # the walks, the folds and the lines' judging compiled against numpy, on every scan of
    # the first 2 s of a simulated run (the office's scans all have candidate lines; both
    # runs flag ghosts)
    from sentinel_slam.paper.analysis.mapless import run_contexts
    from sentinel_slam.sim import simulate_run
    from sentinel_slam.sim.world import builtin_world

    p = get_profile("deployment").with_values({"detection.scan_mirror.enabled": True})
    w = builtin_world(world, condition).with_sensors(depth_enabled=False).with_duration(2.0)
    det, glass = ScanMirror(p), ScanGlass(p)
    with kernels.use("numba"):      # the warm-up loads the signatures the scans call
        ScanMirror.warm_up()
        kern = kernels.compiled()
    names = ("scan_walk", "mirror_fold", "mirror_judge")
    warmed = {k: len(getattr(kern, k).signatures) for k in names}
    flagged = lines = 0
    for c in run_contexts(simulate_run(w, 0, 0), p):
        gf, gs = kernels.on_both(lambda c=c: glass.score(c).flags)  # its walks are compiled too
        np.testing.assert_array_equal(gf, gs)
        fast, slow = kernels.on_both(lambda c=c: det.score(c))
        np.testing.assert_array_equal(fast.flags, slow.flags)
        assert fast.values == slow.values
        assert fast.score == slow.score
        flagged += int(fast.flags.sum())
        lines += int(fast.values["scan_mirror_lines"])
    assert flagged > 20
    assert lines >= 1
    assert {k: len(getattr(kern, k).signatures) for k in names} == warmed


# ---------------------------------------------------------------------------- plumbing


def test_registered_off_in_the_paper_with_their_own_switches():
    assert {"scan_mirror", "scan_glass"} <= set(REGISTRY)
    assert not {"scan_mirror", "scan_glass"} & {d.name for d in build_detectors(Params())}
    names = {d.name for d in build_detectors(_params())}
    assert {"scan_mirror", "scan_glass"} <= names
    only = Params().with_values({"detection.scan_glass.enabled": True})
    assert "scan_mirror" not in {d.name for d in build_detectors(only)}
    assert get_profile("paper").detection.scan_mirror.enabled is False
    # on in the shipping profile, with a map stepping aside (the map-aware detectors decide)
    dep = {d.name for d in build_detectors(get_profile("deployment"))}
    assert {"scan_mirror", "scan_glass"} <= dep
    assert get_profile("deployment").detection.scan_glass.when_map is False


def test_unknown_and_out_of_range_keys_are_rejected():
    with pytest.raises(ParameterError, match=r"detection\.scan_mirror\.nonsense"):
        Params().with_values({"detection.scan_mirror.nonsense": 1})
    with pytest.raises(ParameterError):
        Params().with_values({"detection.scan_glass.cone_max_rad": -0.1})
    with pytest.raises(ParameterError):
        Params().with_values({"detection.scan_mirror.match_share": 1.5})


def test_with_a_map_they_step_aside_unless_asked():
    r, _ = cast(mirror_room(), 3.0, 1.5)
    c = ctx_of(r)
    mapped = ScanContext(scan=c.scan, valid=c.valid, limits=c.limits, ref_map=object())
    for cls, key in ((ScanMirror, "scan_mirror"), (ScanGlass, "scan_glass")):
        res = cls(_params()).score(mapped)
        assert res.reason == "map given"
        assert res.flags is None
        res = cls(_params(**{f"detection.{key}.when_map": True})).score(mapped)
        assert res.flags is not None


def test_values_and_score_follow_the_flags():
    r, _ = cast(mirror_room(), 3.0, 1.5)
    c = ctx_of(r)
    res = ScanMirror(_params()).score(c)
    assert res.values["n_scan_mirror"] == res.n_flagged > 0
    assert res.values["scan_mirror_lines"] >= 1
    assert res.score == pytest.approx(1.0 - res.n_flagged / int(c.valid.sum()))
    assert not (res.flags & ~c.valid).any()


def test_a_clockwise_scan_flags_the_same_beams():
    # a scanner turning the other way (negative increment) sees the same returns in reverse
    r, _ = cast(mirror_room(), 3.0, 1.5)
    c = ctx_of(r)
    rev = r[::-1].copy()
    sc = Scan(ranges=rev, angle_min=math.pi - INC, angle_increment=-INC, range_min=0.05,
              range_max=12.0, stamp_ns=1)
    cw = ScanContext(scan=sc, valid=c.valid[::-1].copy(), limits=(0.05, 12.0))
    for cls in (ScanMirror, ScanGlass):
        a, b = cls(_params()).score(c).flags, cls(_params()).score(cw).flags
        assert abs(int(a.sum()) - int(b.sum())) <= 0.02 * max(int(a.sum()), 1)
        assert np.count_nonzero(a & b[::-1]) >= 0.98 * a.sum()
    assert ScanMirror(_params()).score(c).n_flagged > 50


def test_a_fold_past_the_bearing_seam_is_found_in_a_partial_scan():
    # a 270 deg scan from bearing 0 to 270 deg: a fold landing at 200 deg (atan2's -160 deg)
    # must be looked up there, not taken for a bearing outside the scan
    from sentinel_slam.core.detectors.scan_mirror import fold_match
    from sentinel_slam.core.detectors.single_scan import scan_geometry

    n = 3 * N // 4
    r = np.full(n, 2.0, np.float32)            # a round room of 2 m seen directly
    ib = round(math.radians(20.0) / INC)
    r[ib] = 3.0                                # a ghost at 20 deg, 3 m
    g_pt = np.array([3.0 * math.cos(ib * INC), 3.0 * math.sin(ib * INC)])
    q_pt = 2.0 * np.array([math.cos(math.radians(200.0)), math.sin(math.radians(200.0))])
    nrm = (g_pt - q_pt) / np.linalg.norm(g_pt - q_pt)  # the mirror: their bisector
    d = float(nrm @ (g_pt + q_pt) / 2.0)
    d_par = _params().detection
    geo = scan_geometry(r, np.ones(n, bool), 0.0, INC, d_par.range_sigma_m,
                        d_par.range_sigma_rel, d_par.n_sigma, d_par.object_break_angle_rad, 2)
    q = _params().detection.scan_mirror
    with np.errstate(invalid="ignore", divide="ignore"):
        got = fold_match(geo, np.array([math.atan2(nrm[1], nrm[0])]), np.array([d]),
                         np.array([ib]), q.match_n_sigma, d_par.min_error_m,
                         d_par.range_sigma_m, d_par.range_sigma_rel, 12.0, q.square_rad,
                         q.chord_m)
    assert got[0] in (MATCHED, SELF)


def test_a_partial_scan_and_an_empty_scan_are_handled():
    r, _ = cast(mirror_room(), 3.0, 1.5)
    half = r[N // 4: 3 * N // 4].copy()
    sc = Scan(ranges=half, angle_min=-math.pi / 2, angle_increment=INC, range_min=0.05,
              range_max=12.0, stamp_ns=1)
    valid = np.isfinite(half)
    c = ScanContext(scan=sc, valid=valid, limits=(0.05, 12.0))
    for cls in (ScanMirror, ScanGlass):
        res = cls(_params()).score(c)
        assert res.flags.shape == half.shape
    empty = np.full(N, np.inf, np.float32)
    for cls in (ScanMirror, ScanGlass):
        assert cls(_params()).score(ctx_of(empty)).n_flagged == 0


# ---------------------------------------------------------------------------- real recordings


@pytest.mark.parametrize("name", ["intel-lab", "aces3"])
def test_real_buildings_are_rarely_flagged(name):
    # the default path's budget is 0.5 % of valid beams for everything; the two cues were
    # measured at 0.02-0.11 % together (benchmarks/bench_single_scan.py)
    from sentinel_slam.paper.analysis.mapless import bag_contexts

    p = _params()
    dets = (ScanMirror(p), ScanGlass(p))
    flagged = valid = 0
    for c in bag_contexts(real_recording(name), p):
        valid += int(c.valid.sum())
        for d in dets:
            flagged += int((d.score(c).flags & c.valid).sum())
    assert valid > 0
    assert flagged / valid <= 0.0025
