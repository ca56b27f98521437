"""Ray casting against line segments: the map test's expected ranges.

Three casts of the same geometry, each tested against the others: :func:`cast_rays`, brute
force over every segment (few rays, tests); :func:`cast_rays_pruned`, the same for scattered
rays near the frame's origin against only the segments their bearings can reach; and
:func:`cast_segments`, a whole deskewed scan by an angular sweep over the segments' end points
and crossings (:func:`segment_crossings`). Lengths in metres, angles in radians.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["EPS_T", "cast_rays", "cast_rays_pruned", "cast_segments", "segment_crossings"]

EPS_T = 1e-6              # a hit nearer than this along a ray is its own origin, not a wall
_RAY_CHUNK = 32           # rays per brute-force cast of a pruned cast (by bearing)


def segment_crossings(seg: np.ndarray) -> np.ndarray:
    """(K, 2) points where two segments cross in their interiors (walls usually meet only at
    end points, which are events anyway)."""
    n = seg.shape[0]
    if n < 2:
        return np.zeros((0, 2))
    i, j = np.triu_indices(n, 1)
    a0, a1, b0, b1 = seg[i, :2], seg[i, 2:], seg[j, :2], seg[j, 2:]
    da, db = a1 - a0, b1 - b0
    den = da[:, 0] * db[:, 1] - da[:, 1] * db[:, 0]
    q = b0 - a0
    with np.errstate(divide="ignore", invalid="ignore"):
        ta = (q[:, 0] * db[:, 1] - q[:, 1] * db[:, 0]) / den
        tb = (q[:, 0] * da[:, 1] - q[:, 1] * da[:, 0]) / den
    eps = 1e-9
    ok = (np.abs(den) > 1e-12) & (ta > eps) & (ta < 1 - eps) & (tb > eps) & (tb < 1 - eps)
    return a0[ok] + ta[ok, None] * da[ok]


def cast_rays(cos_r: np.ndarray, sin_r: np.ndarray, seg: np.ndarray,
               ox: np.ndarray | float = 0.0, oy: np.ndarray | float = 0.0
               ) -> tuple[np.ndarray, np.ndarray]:
    """Brute force: first segment along each ray from (ox, oy) (default the origin): (t, index)
    (inf, -1 none). (R, S) arrays: meant for few rays (and for tests)."""
    cb, sb = cos_r[:, None], sin_r[:, None]
    ax = seg[:, 0] - np.asarray(ox, dtype=np.float64).reshape(-1, 1)
    ay = seg[:, 1] - np.asarray(oy, dtype=np.float64).reshape(-1, 1)
    ex, ey = seg[:, 2] - seg[:, 0], seg[:, 3] - seg[:, 1]
    den = cb * ey - sb * ex                    # d x E
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (ax * ey - ay * ex) / den          # (A x E) / (d x E)
        u = (ax * sb - ay * cb) / den          # (A x d) / (d x E)
    hit = (t > EPS_T) & (u >= 0.0) & (u <= 1.0)
    t = np.where(hit, t, np.inf)
    idx = np.argmin(t, axis=1)
    tmin = t[np.arange(t.shape[0]), idx]
    return tmin, np.where(np.isfinite(tmin), idx, -1)


def _wrap(a: np.ndarray) -> np.ndarray:
    """Angles wrapped to [-pi, pi)."""
    return np.mod(a + math.pi, 2.0 * math.pi) - math.pi


def cast_rays_pruned(cos_r: np.ndarray, sin_r: np.ndarray, seg: np.ndarray, ox: np.ndarray,
                     oy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`cast_rays` for scattered rays from origins (ox, oy) near the frame's origin (the
    sweep's centimetres), the same result at a fraction of the cost on a large map: the rays,
    sorted by bearing, are cast in groups of _RAY_CHUNK against only the segments whose
    bearing span (seen from the frame's origin, widened by what the rays' origins can shift
    it) overlaps the group's."""
    n = cos_r.shape[0]
    t_out, id_out = np.full(n, np.inf), np.full(n, -1, dtype=np.intp)
    if n == 0 or seg.shape[0] == 0:
        return t_out, id_out
    o_max = float(np.max(np.hypot(ox, oy)))
    b0 = np.arctan2(seg[:, 1], seg[:, 0])
    span = _wrap(np.arctan2(seg[:, 3], seg[:, 2]) - b0)    # the shorter arc: < pi off origin
    mid, half = _wrap(b0 + 0.5 * span), 0.5 * np.abs(span)
    # the nearest point of each segment to the frame's origin bounds how far a ray's origin
    # offset can turn the segment's bearing
    e = seg[:, 2:] - seg[:, :2]
    u = np.clip(-(seg[:, 0] * e[:, 0] + seg[:, 1] * e[:, 1])
                / np.maximum((e * e).sum(axis=1), 1e-18), 0.0, 1.0)
    d_min = np.hypot(seg[:, 0] + u * e[:, 0], seg[:, 1] + u * e[:, 1])
    near = d_min <= 2.0 * o_max + 1e-9
    margin = np.where(near, np.pi, np.arcsin(np.minimum(1.0, o_max / np.maximum(d_min, 1e-12))))
    margin = margin + 1e-9
    bearing = np.arctan2(sin_r, cos_r)
    order = np.argsort(bearing, kind="stable")
    for k in range(0, n, _RAY_CHUNK):
        idx = order[k:k + _RAY_CHUNK]
        lo, hi = float(bearing[idx[0]]), float(bearing[idx[-1]])
        c_mid, c_half = 0.5 * (lo + hi), 0.5 * (hi - lo)
        gap = np.abs(_wrap(mid - c_mid))
        keep = np.flatnonzero(near | (gap <= half + c_half + margin))
        if keep.size == 0:
            continue
        t, sid = cast_rays(cos_r[idx], sin_r[idx], seg[keep], ox[idx], oy[idx])
        t_out[idx] = t
        id_out[idx] = np.where(sid >= 0, keep[np.maximum(sid, 0)], -1)
    return t_out, id_out


def cast_segments(
    a0: float, inc: float, cos_b: np.ndarray, sin_b: np.ndarray, seg_laser: np.ndarray,
    events: np.ndarray, step: tuple[float, float] = (0.0, 0.0),
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """First segment along each beam: (t (N,), segment index (N,), den (N,)).

    Beam i leaves from o_i = i step (m; the sweep's translation, laser frame of the first beam)
    at angle a0 + i inc (`inc` > 0, the sweep's rotation included; N inc <= 2 pi + a few
    increments); `cos_b`/`sin_b` are its unit direction. `seg_laser` (S, 4) segments and
    `events` (K, 2) their end points and crossings, in the same frame. t = inf and index -1
    where nothing is hit; den = n_s . d, n_s the segment direction turned +90 deg.

    Angular sweep: seen from the beams' origin, which segment is nearest can only change where
    a beam passes an end point or a crossing. The bearing of event P from o_i is, to first
    order in the (centimetre) sweep translation, b_P + i g_P, so the beam passes it at
    i* = ((b_P - a0) mod 2 pi) / (inc - g_P). Between consecutive passes every beam sees the
    same segment: one brute-force ray per run (its middle beam) finds it, and each beam takes
    that segment's exact line distance t_i = (c_s - n_s . o_i) / (n_s . d_i).
    """
    n = cos_b.shape[0]
    if seg_laser.shape[0] == 0 or n == 0:
        return np.full(n, np.inf), np.full(n, -1, dtype=np.intp), np.zeros(n)
    if inc < 0.0:
        # a clockwise scan is a counter-clockwise one in the mirrored plane (y -> -y)
        mirror = np.array([1.0, -1.0, 1.0, -1.0])
        t, sid, _ = cast_segments(-a0, -inc, cos_b, -sin_b, seg_laser * mirror,
                                  events * mirror[:2], (step[0], -step[1]))
        hit = sid >= 0
        e = seg_laser[np.where(hit, sid, 0)]
        ex, ey = e[:, 2] - e[:, 0], e[:, 3] - e[:, 1]
        length = np.hypot(ex, ey)
        den = np.where(hit, (-ey * cos_b + ex * sin_b) / length, 0.0)
        return t, sid, den
    sx, sy = step
    ex_, ey_ = events[:, 0], events[:, 1]
    b = np.mod(np.arctan2(ey_, ex_) - a0, 2.0 * math.pi)
    g = (ey_ * sx - ex_ * sy) / np.maximum(ex_ * ex_ + ey_ * ey_, 1e-12)  # d(bearing)/d(beam)
    rate = inc - g
    first = b / rate
    again = first + 2.0 * math.pi / rate                      # a sweep past 2 pi
    cuts = np.concatenate([first, again])
    cuts = np.ceil(cuts[(cuts > 0.0) & (cuts < n)]).astype(np.intp)
    bounds = np.sort(np.concatenate([[0], cuts, [n]]))
    bounds = bounds[np.concatenate([[True], bounds[1:] != bounds[:-1]])]
    lo, hi = bounds[:-1], bounds[1:]
    mid = (lo + hi - 1) // 2
    _, vis = cast_rays(cos_b[mid], sin_b[mid], seg_laser, mid * sx, mid * sy)
    sid = np.repeat(vis, hi - lo)
    hit = sid >= 0
    ax, ay = seg_laser[:, 0], seg_laser[:, 1]
    ex, ey = seg_laser[:, 2] - ax, seg_laser[:, 3] - ay
    length = np.hypot(ex, ey)
    snx, sny = -ey / length, ex / length
    sc = snx * ax + sny * ay
    sidc = np.where(hit, sid, 0)
    nx, ny = snx[sidc], sny[sidc]
    den = nx * cos_b
    den += ny * sin_b
    num = sc[sidc]
    if sx != 0.0 or sy != 0.0:
        num = num - np.arange(n) * (nx * sx + ny * sy)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = num / den
    bad = ~hit | ~(t > EPS_T)
    if bad.any():
        t[bad] = np.inf
        sid = np.where(bad, -1, sid)
        den[bad] = 0.0
    return t, sid, den
