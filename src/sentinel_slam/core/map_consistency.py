"""Map consistency (issue 9): measured ranges against a reference map at the pose estimate.

The paper ran slam_toolbox in localisation mode on a map made in the clean arena. With such a
map and a pose estimate, every beam has an expected range: the distance to the first map wall
along it. A beam that returns far from it (through glass, folded by a mirror, scattered by foil)
is wrong, whatever the scan's statistics say, and on every side of the robot, not only inside
the camera's view.

Per scan (all lengths in metres, angles in radians):

1. Pose. The laser pose (map frame, at the scan's first beam) is the estimate composed with the
   correction the previous scan found (warm start; none after `pose_stale_s` without a pose).
2. Ray cast. Every beam against every map segment in the laser frame; beam i is deskewed by
   the laser's motion during the sweep (its origin and direction at time i x time_increment,
   from the given twist), so an in-place turn (45 deg/s, 4.5 deg per 0.1 s sweep) does not
   smear the expected scan. Result: t_i, the hit segment s_i, den_i = n_s . d_i.
3. Pose refinement (``refine``): the signed distance of each return to its expected segment's
   line, e_i = (r_i - t_i) den_i, is linear in a small pose change; a few Gauss-Newton steps on
   the returns within a gate of n_sigma x their noise (sensor, map and pose-prior terms) with a
   Gaussian prior (pose_sigma_xy_m, pose_sigma_yaw_rad) on the total correction. Ghosts and
   see-through returns lie far outside the gate and do not pull the pose; noise on foil is
   symmetric and averages out. This is what a localiser does; here it makes the test robust to
   a pose estimate a few centimetres and a degree off.
4. Tests, at the refined pose, with the tolerance tol_i = n_sigma sqrt(sigma_r(r_i)^2 +
   map_sigma_m^2) on the distance of the return from its surface, |r_i - t_i| max(|den_i|, 1/3)
   (the along-beam error projected on the wall's normal; at grazing incidence, where range
   noise grows as 1 / cos, the projection stops at 1/3 as the noise growth does):
   - inconsistent: a valid return beyond tol_i from its expected wall, or a return where the
     map has no wall within range (a phantom);
   - behind: a valid return more than tol_i *behind* its expected wall (used by the ghost score);
   - missing: no valid return although the map expects a wall inside the validity limits.
   Near an occlusion edge (the hit segment changes within ``neighbourhood_beams``) a beam is
   also tested against the neighbours' walls and passes if it fits any of them: a residual yaw
   of a fraction of a degree moves an edge by a beam or two.

Nothing here raises on data: a map without segments, a pose with non-finite values or a scan
that cannot be interpreted yield no flags and a reason.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..params import DetectionParams

__all__ = [
    "LaserMotion",
    "MapConsistency",
    "MapResult",
    "SegmentMap",
    "cast_segments",
]

REASON_NO_MAP = "empty map"
REASON_BAD_POSE = "bad pose"
REASON_FEW_MATCHES = "few map matches"

_COS_CAP = 1.0 / 3.0
_MIN_INLIERS = 10
_STEP_DONE_M = 5e-4       # Gauss-Newton converged: translation step below 0.5 mm ...
_STEP_DONE_RAD = 2e-4     # ... and rotation step below 0.01 deg
_EPS_T = 1e-6


@dataclass(frozen=True, eq=False)
class SegmentMap:
    """A reference map: wall segments (S, 4) [x0, y0, x1, y1] in the map frame (m).

    Build it from a world's walls in the LiDAR plane, or from a floor plan. Degenerate
    (zero-length) or non-finite segments are dropped.
    """

    segments: np.ndarray
    frame: str = "map"
    events: np.ndarray = field(init=False, repr=False)  # end points and crossings (K, 2)

    def __post_init__(self) -> None:
        seg = np.asarray(self.segments, dtype=np.float64).reshape(-1, 4)
        e = seg[:, 2:] - seg[:, :2]
        length = np.hypot(e[:, 0], e[:, 1])
        keep = np.all(np.isfinite(seg), axis=1) & (length > 1e-9)
        seg = np.ascontiguousarray(seg[keep])
        seg.flags.writeable = False
        object.__setattr__(self, "segments", seg)
        ev = np.vstack([seg[:, :2], seg[:, 2:], _segment_crossings(seg)])
        ev = np.unique(np.round(ev, 9), axis=0) if ev.shape[0] else ev
        ev.flags.writeable = False
        object.__setattr__(self, "events", ev)

    @property
    def n_segments(self) -> int:
        return int(self.segments.shape[0])


@dataclass(frozen=True)
class LaserMotion:
    """The laser's pose in the map frame at the scan's first beam (x, y m; yaw rad) and its
    velocity during the sweep: vx, vy (m/s) in the laser frame, w (rad/s)."""

    x: float
    y: float
    yaw: float
    vx: float = 0.0
    vy: float = 0.0
    w: float = 0.0

    def is_finite(self) -> bool:
        return all(math.isfinite(v) for v in (self.x, self.y, self.yaw, self.vx, self.vy, self.w))


@dataclass(frozen=True, eq=False)
class MapResult:
    """Per-beam map tests of one scan (see the module docstring); `pose` is the refined laser
    pose (x, y, yaw), `expected` the expected ranges at it (inf: no wall), `n_inliers` the
    returns the refinement used, `reason` "" when the tests ran."""

    inconsistent: np.ndarray
    behind: np.ndarray
    missing: np.ndarray
    expected: np.ndarray
    pose: tuple[float, float, float]
    n_inliers: int
    reason: str = ""


def _segment_crossings(seg: np.ndarray) -> np.ndarray:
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


def _cast_rays(cos_r: np.ndarray, sin_r: np.ndarray, seg: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
    """Brute force: first segment along each ray from the origin, (t, index) (inf, -1 none).
    (R, S) arrays: meant for few rays."""
    ax, ay = seg[:, 0], seg[:, 1]
    ex, ey = seg[:, 2] - ax, seg[:, 3] - ay
    cb, sb = cos_r[:, None], sin_r[:, None]
    den = cb * ey - sb * ex                    # d x E
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (ax * ey - ay * ex) / den          # (A x E) / (d x E)
        u = (ax * sb - ay * cb) / den          # (A x d) / (d x E)
    hit = (t > _EPS_T) & (u >= 0.0) & (u <= 1.0)
    t = np.where(hit, t, np.inf)
    idx = np.argmin(t, axis=1)
    tmin = t[np.arange(t.shape[0]), idx]
    return tmin, np.where(np.isfinite(tmin), idx, -1)


def cast_segments(
    angles: np.ndarray, cos_b: np.ndarray, sin_b: np.ndarray, seg_laser: np.ndarray,
    events: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """First segment along each ray from the origin: (t (N,), segment index (N,), den (N,)).

    `angles` (N,) increasing ray angles spanning less than 2 pi, `cos_b`/`sin_b` their unit
    directions, `seg_laser` (S, 4) segments in the same frame, `events` (K, 2) the segments'
    end points and crossings in that frame. t = inf and index -1 where nothing is hit; den =
    n_s . d with n_s the segment direction turned +90 deg (0 where nothing is hit).

    Angular sweep: seen from the origin, which segment is nearest can only change at the
    bearing of an end point or a crossing, so one ray per interval between consecutive event
    bearings finds the visible segment, and each beam takes its interval's segment with the
    exact line distance t = c_s / (n_s . d). A ray exactly at an event bearing may take either
    neighbouring interval; the two agree there up to the corner it passes.
    """
    n = cos_b.shape[0]
    if seg_laser.shape[0] == 0 or n == 0:
        return np.full(n, np.inf), np.full(n, -1, dtype=np.intp), np.zeros(n)
    a0 = float(angles[0])
    bear = np.arctan2(events[:, 1], events[:, 0])
    bear = np.sort(np.mod(bear - a0, 2.0 * math.pi)) + a0     # in [a0, a0 + 2 pi)
    k = bear.shape[0]
    nxt = np.empty(k)
    nxt[:-1] = bear[1:]
    nxt[-1] = bear[0] + 2.0 * math.pi
    mid = 0.5 * (bear + nxt)
    _, vis = _cast_rays(np.cos(mid), np.sin(mid), seg_laser)
    # interval of each beam: the last event at or before it (wrapping to the last interval)
    # beams are in increasing angle: the first beam at or after each event bearing splits the
    # beams into runs of one interval each (beams before the first event belong to the last
    # interval, which wraps; so do beams of a deskewed sweep past a0 + 2 pi)
    cut = np.searchsorted(angles, bear, side="left")
    top = np.searchsorted(angles, bear[0] + 2.0 * math.pi, side="left")
    bounds = np.concatenate([[0], cut, [top, n]])
    owner = np.concatenate([[k - 1], np.arange(k), [0]])
    sid = np.repeat(vis[owner], np.diff(bounds))
    if top < n:
        slot = np.searchsorted(bear, angles[top:] - 2.0 * math.pi, side="right") - 1
        sid[top:] = vis[slot]                                 # slot -1 reads the last one
    hit = sid >= 0
    ax, ay = seg_laser[:, 0], seg_laser[:, 1]
    ex, ey = seg_laser[:, 2] - ax, seg_laser[:, 3] - ay
    length = np.hypot(ex, ey)
    snx, sny = -ey / length, ex / length
    sc = snx * ax + sny * ay
    sidc = np.where(hit, sid, 0)
    den = snx[sidc] * cos_b
    den += sny[sidc] * sin_b
    with np.errstate(divide="ignore", invalid="ignore"):
        t = sc[sidc] / den
    bad = ~hit | ~(t > _EPS_T)
    if bad.any():
        t[bad] = np.inf
        sid = np.where(bad, -1, sid)
        den[bad] = 0.0
    return t, sid, den


def _to_laser(points: np.ndarray, x: float, y: float, yaw: float) -> np.ndarray:
    """(K, 2m) map-frame coordinates (x, y pairs) in the laser frame at (x, y, yaw)."""
    c, s = math.cos(yaw), math.sin(yaw)
    px, py = points[:, 0::2] - x, points[:, 1::2] - y
    out = np.empty_like(points)
    out[:, 0::2] = c * px + s * py
    out[:, 1::2] = -s * px + c * py
    return out


class MapConsistency:
    """Map tests for one scan stream against one reference map (holds the pose correction)."""

    def __init__(self, params: DetectionParams, ref_map: SegmentMap) -> None:
        self.params = params
        self.map = ref_map
        self._geo: dict[tuple[int, float, float, float], tuple[np.ndarray, ...]] = {}
        self.correction = np.zeros(3)  # laser-frame (dx, dy, dyaw) found on the last scan
        self.correction_stamp_ns: int | None = None

    def reset(self) -> None:
        self.correction = np.zeros(3)
        self.correction_stamp_ns = None

    def _geometry(self, n: int, angle_min: float, inc: float, dt_beam: float
                  ) -> tuple[np.ndarray, ...]:
        key = (n, angle_min, inc, dt_beam)
        g = self._geo.get(key)
        if g is None:
            theta = angle_min + np.arange(n) * inc
            g = (theta, np.cos(theta), np.sin(theta), np.arange(n) * dt_beam)
            if len(self._geo) > 8:
                self._geo.clear()
            self._geo[key] = g
        return g

    def check(
        self,
        ranges: np.ndarray,
        valid: np.ndarray,
        angle_min: float,
        angle_increment: float,
        time_increment: float,
        limits: tuple[float, float],
        motion: LaserMotion,
        stamp_ns: int,
    ) -> MapResult:
        """Test one scan (`ranges` (N,), `valid` its geometric mask) at `motion`."""
        p = self.params
        mp = p.map
        n = ranges.shape[0]
        none = np.zeros(n, dtype=bool)
        if self.map.n_segments == 0:
            return MapResult(none, none, none, np.full(n, np.inf), (math.nan,) * 3, 0,
                             REASON_NO_MAP)
        if not motion.is_finite():
            return MapResult(none, none, none, np.full(n, np.inf), (math.nan,) * 3, 0,
                             REASON_BAD_POSE)
        if (self.correction_stamp_ns is not None
                and abs(stamp_ns - self.correction_stamp_ns) > mp.pose_stale_s * 1e9):
            self.reset()
        dt_beam = float(time_increment) if math.isfinite(time_increment) else 0.0
        theta, cos0, sin0, tb = self._geometry(n, float(angle_min), float(angle_increment),
                                               dt_beam)
        # pose at the first beam: the estimate with the held correction (laser frame)
        cx, cy, cyaw = self.correction
        c0, s0 = math.cos(motion.yaw), math.sin(motion.yaw)
        x0 = motion.x + c0 * cx - s0 * cy
        y0 = motion.y + s0 * cx + c0 * cy
        yaw0 = motion.yaw + cyaw
        seg = _to_laser(self.map.segments, x0, y0, yaw0)
        events = _to_laser(self.map.events, x0, y0, yaw0)
        # deskew: beam i leaves from o_i = v t_i (laser frame of the first beam) at angle
        # theta_i + w t_i (first order in the sweep's motion)
        moving = dt_beam > 0.0 and (motion.w != 0.0 or motion.vx != 0.0 or motion.vy != 0.0)
        if moving and motion.w != 0.0:
            phi = theta + motion.w * tb
            cb, sb = np.cos(phi), np.sin(phi)
        else:
            phi, cb, sb = theta, cos0, sin0
        t, sid, den = cast_segments(phi, cb, sb, seg, events)
        hit = sid >= 0
        sidc = np.where(hit, sid, 0)
        ax, ay = seg[:, 0], seg[:, 1]
        ex, ey = seg[:, 2] - ax, seg[:, 3] - ay
        length = np.hypot(ex, ey)
        snx, sny = -ey / length, ex / length
        nx, ny = snx[sidc], sny[sidc]
        r = ranges.astype(np.float64)
        if moving:
            ox, oy = motion.vx * tb, motion.vy * tb
            # the first wall along the deskewed beam, from its own origin
            with np.errstate(divide="ignore", invalid="ignore"):
                t = np.where(hit, t - (nx * ox + ny * oy) / den, t)
        else:
            ox = oy = 0.0
        usable = valid & hit
        with np.errstate(invalid="ignore"):
            e = np.where(usable, (r - t) * den, 0.0)   # signed distance to the expected line
        # A pose change (dx, dy, dyaw) in the laser frame moves a point q by
        # (dx, dy) + dyaw perp(q): the residual of a return, and the expected range of any
        # beam (q its expected point), change by jac . (dx, dy, dyaw).
        rq = np.where(usable, r, np.where(hit, t, 0.0))
        qx = rq * cb + ox
        qy = rq * sb + oy
        jac = np.stack([nx, ny, qx * ny - qy * nx])            # (3, N)
        sig_r = np.maximum(p.range_sigma_m, p.range_sigma_rel * np.where(valid, r, 0.0))
        noise2 = sig_r * sig_r + mp.map_sigma_m ** 2
        delta = np.zeros(3)
        n_in = 0
        reason = ""
        if mp.refine:
            delta, n_in = self._refine(rq, jac, e, usable, noise2)
            if n_in < _MIN_INLIERS:
                reason = REASON_FEW_MATCHES
        if not reason:
            self.correction = self.correction + delta
            self.correction_stamp_ns = int(stamp_ns)
        shift = delta @ jac
        e = np.where(usable, e + shift, 0.0)
        tol = p.n_sigma * np.sqrt(noise2)
        with np.errstate(divide="ignore", invalid="ignore"):
            # along-beam error r - t = e / den; its projection on the wall normal, capped
            resid = np.abs(e) * np.maximum(1.0, _COS_CAP / np.abs(den))
            t_final = np.where(hit, t - shift / den, np.inf)
        off = usable & (resid > tol)
        behind = off & (e * den > 0.0)          # r > t
        inconsistent = off | (valid & ~hit)
        w = mp.neighbourhood_beams
        if w > 0 and off.any():
            ok = self._edge_fit(off, sid, r, cb, sb, ox, oy, seg, delta, tol, w, n)
            inconsistent &= ~ok
            behind &= ~ok
        lo, hi = limits
        missing = ~valid & hit & (t_final > lo) & (t_final < hi)
        c1, s1 = math.cos(yaw0), math.sin(yaw0)
        pose = (x0 + c1 * delta[0] - s1 * delta[1], y0 + s1 * delta[0] + c1 * delta[1],
                yaw0 + delta[2])
        return MapResult(inconsistent, behind, missing, t_final, pose, n_in, reason)

    def _refine(
        self, rq: np.ndarray, jac: np.ndarray, e: np.ndarray, usable: np.ndarray,
        noise2: np.ndarray,
    ) -> tuple[np.ndarray, int]:
        """Gauss-Newton on the point-to-line residuals `e`; returns (step, inliers used)."""
        p = self.params
        mp = p.map
        prior = np.array([mp.pose_sigma_xy_m, mp.pose_sigma_xy_m, mp.pose_sigma_yaw_rad])
        p_inv = 1.0 / (prior * prior)
        # the gate admits what a pose this far off could do to a return, and no more
        gate2 = p.n_sigma ** 2 * (noise2 + mp.pose_sigma_xy_m ** 2
                                  + (rq * mp.pose_sigma_yaw_rad) ** 2)
        w_all = 1.0 / noise2
        delta = np.zeros(3)
        n_in = 0
        res = e
        for _ in range(mp.max_iterations):
            inl = usable & (res * res < gate2)
            n_in = int(np.count_nonzero(inl))
            if n_in < _MIN_INLIERS:
                return np.zeros(3), n_in
            jw = jac * np.where(inl, w_all, 0.0)
            h = jw @ jac.T
            h[np.diag_indices(3)] += p_inv
            g = jw @ res + p_inv * (self.correction + delta)
            step = -np.linalg.solve(h, g)
            delta = delta + step
            res = e + delta @ jac
            if math.hypot(step[0], step[1]) < _STEP_DONE_M and abs(step[2]) < _STEP_DONE_RAD:
                break
        return delta, n_in

    def _edge_fit(
        self, off: np.ndarray, sid: np.ndarray, r: np.ndarray, cb: np.ndarray, sb: np.ndarray,
        ox: np.ndarray | float, oy: np.ndarray | float, seg: np.ndarray, delta: np.ndarray,
        tol: np.ndarray, w: int, n: int,
    ) -> np.ndarray:
        """(N,) bool: flagged beams near an occlusion edge that fit a neighbour's wall."""
        ok = np.zeros(n, dtype=bool)
        # beams whose hit segment differs from a neighbour's within w beams
        change = np.zeros(n, dtype=bool)
        diff = sid[1:] != sid[:-1]
        near = np.zeros(n + 1, dtype=bool)
        near[1:n] = diff
        idx = np.flatnonzero(near)
        if idx.size == 0:
            return ok
        span = np.arange(-w, w)
        cand_edges = (idx[:, None] + span[None, :]).ravel()
        cand_edges = cand_edges[(cand_edges >= 0) & (cand_edges < n)]
        change[cand_edges] = True
        cand = np.flatnonzero(off & change)
        if cand.size == 0:
            return ok
        # the refined pose: the segments seen from the laser moved by -delta
        dx, dy, dyaw = delta
        c, s = math.cos(dyaw), math.sin(dyaw)
        pts = seg.copy()
        px, py = pts[:, 0::2] - dx, pts[:, 1::2] - dy
        pts[:, 0::2] = c * px + s * py
        pts[:, 1::2] = -s * px + c * py
        ax, ay = pts[:, 0], pts[:, 1]
        ex, ey = pts[:, 2] - ax, pts[:, 3] - ay
        length = np.hypot(ex, ey)
        snx, sny = -ey / length, ex / length
        sc = snx * ax + sny * ay
        offs = np.arange(-w, w + 1)
        nb = cand[:, None] + offs[None, :]
        nb = np.clip(nb, 0, n - 1)
        s_nb = sid[nb]                                          # (M, 2w+1)
        valid_nb = s_nb >= 0
        s_nb = np.where(valid_nb, s_nb, 0)
        qx = r[cand] * cb[cand] + (ox[cand] if isinstance(ox, np.ndarray) else ox)
        qy = r[cand] * sb[cand] + (oy[cand] if isinstance(oy, np.ndarray) else oy)
        d_line = np.abs(snx[s_nb] * qx[:, None] + sny[s_nb] * qy[:, None] - sc[s_nb])
        den = np.abs(snx[s_nb] * cb[cand][:, None] + sny[s_nb] * sb[cand][:, None])
        with np.errstate(divide="ignore", invalid="ignore"):
            resid = d_line * np.maximum(1.0, _COS_CAP / np.maximum(den, 1e-12))
        fits = valid_nb & (resid <= tol[cand][:, None])
        ok[cand[fits.any(axis=1)]] = True
        return ok
