"""Map consistency: measured ranges against a reference map at the pose estimate.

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
4. Tests, at the refined pose, on the distance of the return from its surface,
   |r_i - t_i| max(|den_i|, 1/3) (the along-beam error projected on the wall's normal; at
   grazing incidence, where range noise grows as 1 / cos, the projection stops at 1/3 as the
   noise growth does), against the tolerance
   tol_i = max(n_sigma sqrt(sigma_r(r_i)^2 + map_sigma_m^2) + h + (r_i beam_divergence_rad / 2)
   sin(incidence_i), min_error_m): the range noise and the refinement's residual at n_sigma,
   where the map's wall can be (h: half a cell of an occupancy grid, whose wall lies anywhere
   within its cells; 0 for a floor plan's exact walls), and the part of the beam's footprint
   across the wall (a return comes from anywhere in it):
   - inconsistent: a valid return beyond tol_i from its expected wall, or a return where the
     map has no wall within range (a phantom);
   - behind: a valid return more than tol_i *behind* its expected wall (used by the ghost score);
   - missing: no valid return although the map expects a wall inside the validity limits.
5. What the map cannot tell apart is not flagged (each rule only clears beams):
   - short returns (in front of the expected wall, or with none expected) contradict the map
     only in space it knows is free: not within tol_i + h of a cell that is occupied or
     unobserved (or outside the grid). A return behind a known wall counts wherever it lands.
   - Near an occlusion edge (the hit segment changes within ``neighbourhood_beams``, or within
     h at the edge's range for a grid) a beam passes if it fits a neighbour's wall (a residual
     yaw of a fraction of a degree moves an edge by a beam or two) or lies between the walls
     the neighbours see (a mixed pixel: a footprint across the edge returns a range anywhere
     between the near and the far surface).
   - Laterally the beam meets the map only to h and half its footprint: two rays that far
     either side (at the expected wall's range) show what it may have met instead. It passes
     if it fits their wall, lies between their walls and its own (a mixed pixel), or lies in
     front of their wall and lands where the map does not know the space is free. A grid cell
     is occupied when something in it returned: a beam crossing a one-cell speck (a chair leg)
     or a wall's last cell may have passed beside the object; across a long wall both rays
     meet the wall too and a see-through return stays flagged. A grid extends a wall's
     free end to its last cell's outer edge, and the real end lies anywhere in that cell: a
     return behind its wall that lands in space the map never observed is tested again
     with the rays a whole cell either side (it contradicts nothing the map knows if the
     beam passed the real end).
   - A return behind its expected wall that lies inside that wall's own occupied cells
     (every cell from the wall to the return occupied) is where the map itself recorded
     returns: a grid draws a wall as deep as the returns it was built from landed. A
     see-through or a ghost lands beyond the pane's cells and stays flagged.
   - A short return that lies on one surface with its neighbours (at least
     ``detection.object_min_beams`` consecutive short returns, each within the adaptive breakpoint
     distance of the next) is an object the map lacks: a person, a chair, an opened door's
     leaf, a pane the map missed. It is a true return, and masking it would hide an obstacle
     from whatever reads the adapted scan. None of the failures this test is for makes one:
     glass and mirrors return behind the wall, and foil's spurious ranges are independent
     per beam.

Nothing here raises on data: a map without segments, a pose with non-finite values or a scan
that cannot be interpreted yield no flags and a reason.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..params import DetectionParams
from .map_kernels import (
    cast_compiled,
    cast_rays_compiled,
    edge_fit_compiled,
    lateral_compiled,
    noise_compiled,
    refine_compiled,
    tests_compiled,
)
from .ray_cast import EPS_T, cast_rays, cast_rays_pruned, cast_segments, segment_crossings
from .surfaces import unmapped_objects

__all__ = [
    "DESKEW_EXTRAPOLATED",
    "DESKEW_INTERPOLATED",
    "DESKEW_PARTIAL",
    "LaserMotion",
    "MapConsistency",
    "MapResult",
    "SegmentMap",
    "SweepKnots",
    "cast_rays",
    "cast_rays_pruned",
    "cast_segments",
]

REASON_NO_MAP = "empty map"
# how a LaserMotion's sweep was found: poses bracketing it, or the first beam's twist
DESKEW_INTERPOLATED = "interpolated"
DESKEW_EXTRAPOLATED = "extrapolated"
DESKEW_PARTIAL = "interpolated, its tail extrapolated"
REASON_BAD_POSE = "bad pose"
REASON_FEW_MATCHES = "few map matches"

_COS_CAP = 1.0 / 3.0
_MIN_INLIERS = 10
_STEP_DONE_M = 1e-3       # Gauss-Newton converged: translation step below 1 mm ...
_STEP_DONE_RAD = 5e-4     # ... and rotation step below 0.03 deg (tolerances are centimetres)
_EDGE_BEAMS_MAX = 32      # widest occlusion-edge window of a grid map (beams)
_BAND_MAX_CELLS = 20      # deepest wall band a return may lie inside (1 m at 5 cm)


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
        ev = np.vstack([seg[:, :2], seg[:, 2:], segment_crossings(seg)])
        ev = np.unique(np.round(ev, 9), axis=0) if ev.shape[0] else ev
        ev.flags.writeable = False
        object.__setattr__(self, "events", ev)

    @property
    def n_segments(self) -> int:
        return int(self.segments.shape[0])

    def nearest_grid(self) -> NearestGrid:
        """The nearest-wall lookup grid (built on first use, then cached)."""
        g = self.__dict__.get("_grid")
        if g is None:
            g = NearestGrid.build(self.segments)
            object.__setattr__(self, "_grid", g)
        return g


@dataclass(frozen=True, eq=False)
class NearestGrid:
    """Index of the nearest wall segment for every cell of a square grid over the map (and a
    margin of `margin_m`): a point is matched to a wall by one lookup (the likelihood-field
    association AMCL uses), which is what the pose refinement needs. Cells are `cell_m` (2 cm),
    coarser if the map would need more than `max_cells`; near a corner a cell may name the
    other wall, whose line passes within a cell or two there, so the residual stays small."""

    origin: tuple[float, float]
    cell_m: float
    ids: np.ndarray            # (ny, nx) int32, -1 without segments

    @classmethod
    def build(cls, seg: np.ndarray, cell_m: float = 0.02, margin_m: float = 1.0,
              max_cells: int = 4_000_000) -> NearestGrid:
        if seg.shape[0] == 0:
            return cls((0.0, 0.0), 1.0, np.full((1, 1), -1, dtype=np.int32))
        lo = np.minimum(seg[:, :2], seg[:, 2:]).min(axis=0) - margin_m
        hi = np.maximum(seg[:, :2], seg[:, 2:]).max(axis=0) + margin_m
        span = hi - lo
        cell = max(cell_m, math.sqrt(float(span[0] * span[1]) / max_cells))
        nx, ny = (math.ceil(v / cell) for v in span)
        xs = lo[0] + (np.arange(nx) + 0.5) * cell
        ids = np.empty((ny, nx), dtype=np.int32)
        a, e = seg[:, :2], seg[:, 2:] - seg[:, :2]
        ee = np.maximum((e * e).sum(axis=1), 1e-18)
        rows = max(1, 200_000 // max(nx * seg.shape[0], 1))
        for r0 in range(0, ny, rows):                         # chunks bound the memory
            ys = lo[1] + (np.arange(r0, min(ny, r0 + rows)) + 0.5) * cell
            px = np.broadcast_to(xs[None, :], (ys.size, nx))[..., None]
            py = np.broadcast_to(ys[:, None], (ys.size, nx))[..., None]
            u = np.clip(((px - a[:, 0]) * e[:, 0] + (py - a[:, 1]) * e[:, 1]) / ee, 0.0, 1.0)
            dx = px - (a[:, 0] + u * e[:, 0])
            dy = py - (a[:, 1] + u * e[:, 1])
            ids[r0:r0 + ys.size] = np.argmin(dx * dx + dy * dy, axis=-1)
        ids.flags.writeable = False
        return cls((float(lo[0]), float(lo[1])), float(cell), ids)

    def lookup(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Nearest segment index of map-frame points (-1 outside the grid)."""
        ny, nx = self.ids.shape
        ix = np.floor((x - self.origin[0]) / self.cell_m)
        iy = np.floor((y - self.origin[1]) / self.cell_m)
        inside = (ix >= 0) & (ix < nx) & (iy >= 0) & (iy < ny)
        flat = np.where(inside, iy * nx + ix, 0).astype(np.intp)
        return np.where(inside, self.ids.reshape(-1)[flat], -1)


@dataclass(frozen=True, eq=False)
class SweepKnots:
    """The base's poses over one sweep: `t_s` after the first beam (0 first, the last beam's
    time last), `x, y` (m) and unwrapped `yaw` (rad) in the pose's frame, and the laser's
    `mount` (x m, y m, yaw rad) on the base. A beam's pose: the base interpolated linearly in
    time between the knots around it, then the mount (as TF chains an interpolated odometry
    edge with the static mount)."""

    t_s: np.ndarray
    x: np.ndarray
    y: np.ndarray
    yaw: np.ndarray
    mount: tuple[float, float, float]


@dataclass(frozen=True)
class LaserMotion:
    """The laser's pose in the map frame at the scan's first beam (x, y m; yaw rad) and its
    velocity during the sweep: vx, vy (m/s) in the laser frame, w (rad/s).

    `knots`, when the pose provider had poses bracketing the sweep: the base's poses along
    it (:class:`SweepKnots`), which each beam's pose is interpolated from; the velocity is
    then the chord's from the first beam to the last. `deskew` says which it was
    (:data:`DESKEW_INTERPOLATED`, :data:`DESKEW_PARTIAL`, :data:`DESKEW_EXTRAPOLATED`; "" when
    not said)."""

    x: float
    y: float
    yaw: float
    vx: float = 0.0
    vy: float = 0.0
    w: float = 0.0
    knots: SweepKnots | None = field(default=None, compare=False, repr=False)
    deskew: str = ""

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


def _solve3(h: tuple[tuple[float, ...], ...], g: tuple[float, ...]
            ) -> tuple[float, float, float] | None:
    """x with h x = g for a symmetric positive-definite 3x3 `h` (Cramer's rule in floats: a
    numpy solve costs more than the whole arithmetic at this size); None if singular."""
    (a, b, c), (_, d, e), (_, _, f) = h
    det = a * (d * f - e * e) - b * (b * f - c * e) + c * (b * e - c * d)
    if not (abs(det) > 0.0 and math.isfinite(det)):
        return None
    x0 = (g[0] * (d * f - e * e) - b * (g[1] * f - e * g[2]) + c * (g[1] * e - d * g[2])) / det
    x1 = (a * (g[1] * f - e * g[2]) - g[0] * (b * f - c * e) + c * (b * g[2] - g[1] * c)) / det
    x2 = (a * (d * g[2] - g[1] * e) - b * (b * g[2] - g[1] * c) + g[0] * (b * e - c * d)) / det
    return x0, x1, x2


def _to_laser(points: np.ndarray, x: float, y: float, yaw: float) -> np.ndarray:
    """(K, 2m) map-frame coordinates (x, y pairs) in the laser frame at (x, y, yaw)."""
    c, s = math.cos(yaw), math.sin(yaw)
    px, py = points[:, 0::2] - x, points[:, 1::2] - y
    out = np.empty_like(points)
    out[:, 0::2] = c * px + s * py
    out[:, 1::2] = -s * px + c * py
    return out


@dataclass(frozen=True, eq=False)
class _Cast:
    """One ray cast at a pose: segments in the laser frame, per-beam t / segment / den."""

    seg: np.ndarray
    t: np.ndarray
    sid: np.ndarray
    den: np.ndarray


class MapConsistency:
    """Map tests for one scan stream against one reference map (holds the pose correction)."""

    def __init__(self, params: DetectionParams, ref_map: SegmentMap) -> None:
        self.params = params
        self.map = ref_map
        self._geo: dict[tuple[int, float, float, float], tuple[np.ndarray, ...]] = {}
        self.correction = np.zeros(3)  # map-frame (dx, dy, dyaw) found on the last scan
        self.correction_stamp_ns: int | None = None
        seg = ref_map.segments
        e = seg[:, 2:] - seg[:, :2]
        length = np.maximum(np.hypot(e[:, 0], e[:, 1]), 1e-12)
        self._nx, self._ny = -e[:, 1] / length, e[:, 0] / length
        self._c = self._nx * seg[:, 0] + self._ny * seg[:, 1]
        # rows nx, ny, c, known; the extra last column answers index -1 (outside the grid)
        self._table = np.vstack([np.append(self._nx, 0.0), np.append(self._ny, 0.0),
                                 np.append(self._c, 0.0), np.append(np.ones(seg.shape[0]), 0.0)])
        # an occupancy grid places a wall anywhere within its cells: half a cell either side of
        # the line through their centres (0 for a floor plan's exact walls)
        self._place_m = float(getattr(ref_map, "edge_tolerance_m", 0.0))
        grid = getattr(ref_map, "grid", None)
        self._grid = grid
        self._free_dist = None if grid is None else _free_space_distance(grid)
        self._occupied = None if grid is None else grid.occupied()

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
        if self.map.n_segments == 0 or not motion.is_finite():
            none = np.zeros(n, dtype=bool)
            return MapResult(none, none, none, np.full(n, np.inf), (math.nan,) * 3, 0,
                             REASON_NO_MAP if self.map.n_segments == 0 else REASON_BAD_POSE)
        if (self.correction_stamp_ns is not None
                and abs(stamp_ns - self.correction_stamp_ns) > mp.pose_stale_s * 1e9):
            self.reset()
        dt_beam = float(time_increment) if math.isfinite(time_increment) else 0.0
        theta, cos0, sin0, tb = self._geometry(n, float(angle_min), float(angle_increment),
                                               dt_beam)

        # deskew: beam i leaves from o_i = v t_i (laser frame of the first beam) at angle
        # theta_i + w t_i (first order in the sweep's motion)
        moving = dt_beam > 0.0 and (motion.w != 0.0 or motion.vx != 0.0 or motion.vy != 0.0)
        if moving and motion.w != 0.0:
            phi = theta + motion.w * tb
            cb, sb = np.cos(phi), np.sin(phi)
        else:
            cb, sb = cos0, sin0
        step = (motion.vx * dt_beam, motion.vy * dt_beam) if moving else (0.0, 0.0)
        inc_eff = float(angle_increment) + (motion.w * dt_beam if moving else 0.0)
        if moving:
            ox, oy = step[0] * np.arange(n), step[1] * np.arange(n)
        else:
            ox = oy = 0.0
        beams = (float(angle_min), inc_eff, cb, sb, step, ox, oy)
        # pose at the first beam: the estimate with the held correction (map frame)
        cx, cy, cyaw = self.correction
        pose = (motion.x + cx, motion.y + cy, motion.yaw + cyaw)
        r = ranges.astype(np.float64)
        fast = noise_compiled(r, valid, p)
        if fast is not None:
            sig_r, noise2 = fast
        else:
            sig_r = np.maximum(p.range_sigma_m, p.range_sigma_rel * np.where(valid, r, 0.0))
            noise2 = sig_r * sig_r + mp.map_sigma_m ** 2
        n_in = 0
        reason = ""
        if mp.refine:
            refined, n_in = self._refine(pose, r, valid, cb, sb, ox, oy, noise2)
            if refined is None:
                reason = REASON_FEW_MATCHES
            else:
                pose = refined
                self.correction = np.array([pose[0] - motion.x, pose[1] - motion.y,
                                            pose[2] - motion.yaw])
                self.correction_stamp_ns = int(stamp_ns)
        cast = self._cast(pose, beams)
        t, sid, den = cast.t, cast.sid, cast.den
        lo, hi = limits
        fast = tests_compiled(r, valid, t, sid, den, noise2, cb, sb, ox, oy, limits, p,
                              self._place_m, _COS_CAP, pose, self._grid, self._free_dist)
        if fast is not None:
            e, tol, off, behind, inconsistent, missing, any_off, flagged = fast
        else:
            hit = sid >= 0
            usable = valid & hit
            with np.errstate(invalid="ignore"):
                e = np.where(usable, (r - t) * den, 0.0)   # signed distance to the wall line
            tol = self._tolerance(r, valid, den, noise2)
            with np.errstate(divide="ignore", invalid="ignore"):
                # along-beam error r - t = e / den; its projection on the wall normal, capped
                resid = np.abs(e) * np.maximum(1.0, _COS_CAP / np.abs(den))
            off = usable & (resid > tol)
            behind = off & (e * den > 0.0)          # r > t
            inconsistent = off | (valid & ~hit)
            if self._free_dist is not None:
                # a return short of its expected wall (or with none expected) contradicts the
                # map only where the map knows the space is free: not within the tolerance of a
                # cell that is occupied or unobserved (or outside the grid); a return behind a
                # known wall still does, wherever it lands
                cand = np.flatnonzero(inconsistent & ~behind)
                if cand.size:
                    near = self._near_unfree(cand, pose, r, cb, sb, ox, oy, tol)
                    inconsistent[cand[near]] = False
            missing = ~valid & hit & (t > lo) & (t < hi)
            any_off, flagged = bool(off.any()), bool(inconsistent.any())
        w = mp.neighbourhood_beams
        if w > 0 and any_off:
            left = edge_fit_compiled(off, sid, t, r, cb, sb, ox, oy, cast.seg, tol, w,
                                     self._place_m, inc_eff, _EDGE_BEAMS_MAX, _COS_CAP,
                                     inconsistent, behind)
            if left is None:
                ok = self._edge_fit(off, sid, t, r, cb, sb, ox, oy, cast.seg, tol, w, n,
                                    self._edge_windows(sid, t, inc_eff, w))
                inconsistent &= ~ok
                behind &= ~ok
                left = int(np.count_nonzero(inconsistent))
            flagged = left > 0
        if flagged:
            flagged = self._lateral_clear(inconsistent, pose, t, r, cb, sb, ox, oy,
                                          cast.seg, tol, inconsistent, behind)
        if flagged and self._grid is not None and (inconsistent & behind).any():
            # a grid extends a wall's free end to its last cell's outer edge, and the real end
            # lies anywhere in that cell: a beam within a whole cell of the end may have passed
            # it. Only for returns in space the map never observed (they contradict nothing
            # it knows); one that crosses known-free space beyond a pane stays flagged
            far = np.flatnonzero(inconsistent & behind)
            far = far[self._lands_unknown(far, pose, r, cb, sb, ox, oy)]
            if far.size:
                sel = np.zeros(n, dtype=bool)
                sel[far] = True
                flagged = self._lateral_clear(sel, pose, t, r, cb, sb, ox, oy, cast.seg, tol,
                                              inconsistent, behind, 2.0 * self._place_m)
        if flagged and self._grid is not None and (inconsistent & behind).any():
            ok = self._inside_wall(np.flatnonzero(inconsistent & behind), pose, t, r, cb, sb,
                                   ox, oy)
            inconsistent[ok] = False
            behind[ok] = False
            flagged = bool(inconsistent.any())
        if p.object_min_beams > 0 and flagged:
            # a short return is an object the map lacks when it lies on one surface with its
            # neighbours (what a person, a chair or a door leaf returns); no failure the test
            # is for puts consecutive returns on one surface in free space: glass and mirrors
            # return behind the wall, foil's spurious ranges are independent per beam
            short = valid & ((off & (e * den <= 0.0)) | (sid < 0))
            inconsistent &= ~unmapped_objects(short, r, cb, sb, ox, oy, sig_r, inc_eff, p)
        return MapResult(inconsistent, behind, missing, t, pose, n_in, reason)

    def _tolerance(self, r: np.ndarray, valid: np.ndarray, den: np.ndarray,
                   noise2: np.ndarray) -> np.ndarray:
        """(N,) distance a return may lie from its wall (m, along the wall's normal): the
        range noise and the refinement's residual at n_sigma, plus where the map's wall can
        be (half a cell of a grid), plus the part of the beam's footprint across the wall
        (half its width, r x beam_divergence_rad / 2, times the sine of the incidence); at
        least min_error_m."""
        p = self.params
        half_fp = 0.5 * p.map.beam_divergence_rad * np.where(valid, r, 0.0)
        sin_i = np.sqrt(np.maximum(0.0, 1.0 - den * den))
        return np.maximum(p.n_sigma * np.sqrt(noise2) + self._place_m + half_fp * sin_i,
                          p.min_error_m)

    def _near_unfree(self, cand: np.ndarray, pose: tuple[float, float, float],
                     r: np.ndarray, cb: np.ndarray, sb: np.ndarray, ox: np.ndarray | float,
                     oy: np.ndarray | float, tol: np.ndarray) -> np.ndarray:
        """(K,) bool: the returns of beams `cand` lie within their tolerance (and the half
        cell of their own cell) of a cell the map does not know to be free (occupied,
        unobserved, or outside the grid). False for every beam of a map without a grid."""
        if self._free_dist is None:
            return np.zeros(cand.size, dtype=bool)
        flat, inside = self._cells_at(pose, cand, r[cand], cb, sb, ox, oy)
        d = np.where(inside, self._free_dist.reshape(-1)[flat], 0.0)
        return d <= tol[cand] + self._place_m

    def _cells_at(self, pose: tuple[float, float, float], beams: np.ndarray, d: np.ndarray,
                  cb: np.ndarray, sb: np.ndarray, ox: np.ndarray | float,
                  oy: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """Flat grid index (0 outside) and inside-the-grid flag of the points `d` metres along
        beams `beams` (laser frame, the laser at `pose` in the map)."""
        g = self._grid
        c, s = math.cos(pose[2]), math.sin(pose[2])
        qx = d * cb[beams] + (ox[beams] if isinstance(ox, np.ndarray) else ox)
        qy = d * sb[beams] + (oy[beams] if isinstance(oy, np.ndarray) else oy)
        col, row = g.to_grid(pose[0] + c * qx - s * qy, pose[1] + s * qx + c * qy)
        col, row = np.floor(col), np.floor(row)
        inside = (col >= 0) & (col < g.width) & (row >= 0) & (row < g.height)
        return np.where(inside, row * g.width + col, 0).astype(np.intp), inside

    def _lands_unknown(self, cand: np.ndarray, pose: tuple[float, float, float],
                       r: np.ndarray, cb: np.ndarray, sb: np.ndarray, ox: np.ndarray | float,
                       oy: np.ndarray | float) -> np.ndarray:
        """(K,) bool: the returns of beams `cand` lie in a cell the map never observed
        (unknown, or outside the grid)."""
        flat, inside = self._cells_at(pose, cand, r[cand], cb, sb, ox, oy)
        return ~inside | (self._grid.data.reshape(-1)[flat] < 0)

    def _inside_wall(self, cand: np.ndarray, pose: tuple[float, float, float], t: np.ndarray,
                     r: np.ndarray, cb: np.ndarray, sb: np.ndarray, ox: np.ndarray | float,
                     oy: np.ndarray | float) -> np.ndarray:
        """(K,) indices of the beams `cand` (returns behind their expected wall) whose return
        lies inside that wall's own occupied cells: every cell from the expected wall to the
        return is occupied. A grid draws a wall as deep as the returns it was built from
        landed (a wall mapped from passes whose poses differed by a centimetre, a recess, a
        shelf): a return there is where the map itself recorded returns. A see-through
        return or a mirror's ghost lands beyond the pane's cells, across free or unknown
        space, and stays flagged. At most _BAND_MAX_CELLS deep."""
        g = self._grid
        res = g.resolution_m
        depth = r[cand] - t[cand]
        step = 0.5 * res
        k = np.ceil(depth / step).astype(np.int64)
        near = (k >= 1) & (k <= 2 * _BAND_MAX_CELLS)
        cand, depth, k = cand[near], depth[near], k[near]
        if cand.size == 0:
            return cand
        # samples every half cell from the wall into the band, and the return itself
        j = np.repeat(np.arange(cand.size), k + 1)
        first = np.repeat(np.cumsum(k + 1) - (k + 1), k + 1)
        idx = np.arange(j.size) - first
        d = np.where(idx < k[j], t[cand][j] + (idx + 0.5) * step, r[cand][j])
        flat, inside = self._cells_at(pose, cand[j], d, cb, sb, ox, oy)
        occ = inside & self._occupied.reshape(-1)[flat]
        bad = np.bincount(j, weights=~occ, minlength=cand.size)
        return cand[bad == 0]

    def _lateral_angles(self, cand: np.ndarray, t: np.ndarray, r: np.ndarray,
                        place_m: float | None) -> np.ndarray:
        """(K,) half-angle (rad) between each of the beams `cand` and its two lateral rays:
        `place_m` (default the map's placement) at the range where the beam meets its wall
        (its return where it meets none), plus half the beam's width."""
        at = np.where(np.isfinite(t[cand]), np.minimum(t[cand], r[cand]), r[cand])
        place = self._place_m if place_m is None else place_m
        return np.arctan2(place, np.maximum(at, EPS_T)) \
            + 0.5 * self.params.map.beam_divergence_rad

    def _lateral_clear(self, flagged: np.ndarray, pose: tuple[float, float, float],
                       t: np.ndarray, r: np.ndarray, cb: np.ndarray, sb: np.ndarray,
                       ox: np.ndarray | float, oy: np.ndarray | float, seg: np.ndarray,
                       tol: np.ndarray, inconsistent: np.ndarray, behind: np.ndarray,
                       place_m: float | None = None) -> bool:
        """:meth:`_lateral_fit` of the `flagged` beams, the beams that pass cleared from
        `inconsistent` and `behind` (in place; compiled where it can be); whether any beam is
        still inconsistent."""
        cand = np.flatnonzero(flagged)
        if cand.size and seg.shape[0]:
            alpha = self._lateral_angles(cand, t, r, place_m)
            left = lateral_compiled(self, cand, np.cos(alpha), np.sin(alpha), pose, t, r, cb,
                                    sb, ox, oy, seg, tol, EPS_T, _COS_CAP, inconsistent,
                                    behind)
            if left is not None:
                return left > 0
        ok = self._lateral_fit(flagged, pose, t, r, cb, sb, ox, oy, seg, tol, place_m)
        inconsistent &= ~ok
        behind &= ~ok
        return bool(inconsistent.any())

    def _lateral_fit(self, flagged: np.ndarray, pose: tuple[float, float, float],
                     t: np.ndarray, r: np.ndarray, cb: np.ndarray, sb: np.ndarray,
                     ox: np.ndarray | float, oy: np.ndarray | float, seg: np.ndarray,
                     tol: np.ndarray, place_m: float | None = None) -> np.ndarray:
        """(N,) bool: flagged beams whose return is consistent with what a beam beside them
        sees (the rays `place_m`, default the map's placement, either side).

        Where the beam meets the map is known only laterally to the map's placement (half a
        cell of a grid) and half the beam's footprint. Two rays either side, through the
        points that far from where the beam meets its expected wall (at its return for a
        beam that meets none), show what the beam may have met instead: an object a grid
        knows only to a cell that the beam passes beside (a one-cell speck, the end of a wall,
        a corner). The return passes if it fits the wall either ray meets (tested as on the
        beam's own wall, its foot on that wall), or if it lies in front of that wall (or the
        ray meets none) and lands where the map does not know the space is free, the rule
        of a short return.
        """
        ok = np.zeros(r.shape[0], dtype=bool)
        cand = np.flatnonzero(flagged)
        if cand.size == 0 or seg.shape[0] == 0:
            return ok
        alpha = self._lateral_angles(cand, t, r, place_m)
        o_x = ox[cand] if isinstance(ox, np.ndarray) else np.full(cand.size, float(ox))
        o_y = oy[cand] if isinstance(oy, np.ndarray) else np.full(cand.size, float(oy))
        c0, s0 = cb[cand], sb[cand]
        ca, sa = np.cos(alpha), np.sin(alpha)
        ray_c = np.concatenate([c0 * ca - s0 * sa, c0 * ca + s0 * sa])   # +alpha, -alpha
        ray_s = np.concatenate([s0 * ca + c0 * sa, s0 * ca - c0 * sa])
        side = cast_rays_compiled(self.map, pose, seg, ray_c, ray_s, np.tile(o_x, 2),
                                  np.tile(o_y, 2), EPS_T)
        if side is None:
            side = cast_rays_pruned(ray_c, ray_s, seg, np.tile(o_x, 2), np.tile(o_y, 2))
        side_t, side_id = side
        side_t, side_id = side_t.reshape(2, cand.size).T, side_id.reshape(2, cand.size).T
        tc = tol[cand]
        fits = _fits_walls(side_id, r[cand] * c0 + o_x, r[cand] * s0 + o_y, c0, s0, seg, tc)
        # in front of the side's wall beyond the tolerance (its along-beam bound: 1 / cap)
        short = np.any(r[cand][:, None] < side_t - tc[:, None] / _COS_CAP, axis=1)
        # a footprint across an occlusion edge (the rays either side meet walls at different
        # ranges) returns anywhere between the near and the far surface (a mixed pixel)
        fits |= _between(r[cand], np.column_stack([t[cand], side_t]), tc)
        left = np.flatnonzero(~fits & short)
        if left.size:
            fits[left] = self._near_unfree(cand[left], pose, r, cb, sb, ox, oy, tol)
        ok[cand[fits]] = True
        return ok

    def _cast(self, pose: tuple[float, float, float], beams: tuple) -> _Cast:
        """Expected ranges with the laser at `pose`."""
        a0, inc_eff, cb, sb, step, _, _ = beams
        fast = cast_compiled(self.map, pose, a0, inc_eff, cb, sb, step, EPS_T)
        if fast is not None:
            seg, t, sid, den = fast
        else:
            seg = _to_laser(self.map.segments, *pose)
            events = _to_laser(self.map.events, *pose)
            t, sid, den = cast_segments(a0, inc_eff, cb, sb, seg, events, step)
        return _Cast(seg, t, sid, den)

    def _refine(
        self, pose: tuple[float, float, float], r: np.ndarray, valid: np.ndarray,
        cb: np.ndarray, sb: np.ndarray, ox: np.ndarray | float, oy: np.ndarray | float,
        noise2: np.ndarray,
    ) -> tuple[tuple[float, float, float] | None, int]:
        """Gauss-Newton on point-to-line residuals; returns (refined pose or None, inliers).

        Each return is matched to its nearest wall (:class:`NearestGrid`) at the current pose
        and the signed distance e = n . p - c to that wall's line is minimised over the pose,
        with the returns within the gate (n_sigma x their noise plus what the pose prior
        allows) and a Gaussian prior on the total correction. A return matched to the wall
        behind a pane, or a ghost that happens to lie on a wall, is where that wall is: it
        does not bias the pose. At most ~600 returns are used (every k-th): the pose of a
        scan of 1 cm noise is settled to a fraction of a millimetre long before that.
        """
        p = self.params
        mp = p.map
        fast = refine_compiled(pose, self.correction, r, valid, cb, sb, ox, oy, noise2,
                               self.map.nearest_grid(), self._table, p.n_sigma, mp, 600,
                               _MIN_INLIERS, _STEP_DONE_M, _STEP_DONE_RAD)
        if fast is not None:
            return fast
        idx = np.flatnonzero(valid)
        if idx.size > 600:
            idx = idx[:: idx.size // 600]
        if idx.size < _MIN_INLIERS:
            return None, int(idx.size)
        rr = r[idx]
        qx = rr * cb[idx] + (ox[idx] if isinstance(ox, np.ndarray) else ox)  # laser frame
        qy = rr * sb[idx] + (oy[idx] if isinstance(oy, np.ndarray) else oy)
        w_all = 1.0 / noise2[idx]
        gate2 = p.n_sigma ** 2 * (noise2[idx] + mp.pose_sigma_xy_m ** 2
                                  + (rr * mp.pose_sigma_yaw_rad) ** 2)
        prior = np.array([mp.pose_sigma_xy_m, mp.pose_sigma_xy_m, mp.pose_sigma_yaw_rad])
        p_inv = 1.0 / (prior * prior)
        grid = self.map.nearest_grid()
        table = self._table
        x, y, yaw = pose
        x_est, y_est, yaw_est = x - self.correction[0], y - self.correction[1], \
            yaw - self.correction[2]
        n_in = 0
        for _ in range(mp.max_iterations):
            c, s = math.cos(yaw), math.sin(yaw)
            dxw = c * qx - s * qy                               # R q (map frame offsets)
            dyw = s * qx + c * qy
            px, py = x + dxw, y + dyw
            sid = grid.lookup(px, py)                           # -1 outside: table's last row
            nx, ny, cc, ok = table[:, sid]
            e = nx * px + ny * py - cc
            inl = (e * e < gate2) & (ok > 0.0)
            n_in = int(np.count_nonzero(inl))
            if n_in < _MIN_INLIERS:
                return None, n_in
            jc = ny * dxw - nx * dyw                            # d e / d yaw
            wi = np.where(inl, w_all, 0.0)
            wa, wb, wc = wi * nx, wi * ny, wi * jc
            h = ((float(wa @ nx) + p_inv[0], float(wa @ ny), float(wa @ jc)),
                 (float(wa @ ny), float(wb @ ny) + p_inv[1], float(wb @ jc)),
                 (float(wa @ jc), float(wb @ jc), float(wc @ jc) + p_inv[2]))
            g = (float(wa @ e) + p_inv[0] * (x - x_est), float(wb @ e) + p_inv[1] * (y - y_est),
                 float(wc @ e) + p_inv[2] * (yaw - yaw_est))
            step = _solve3(h, g)
            if step is None:
                return None, n_in
            x, y, yaw = x - step[0], y - step[1], yaw - step[2]
            if math.hypot(step[0], step[1]) < _STEP_DONE_M and abs(step[2]) < _STEP_DONE_RAD:
                break
        return (x, y, yaw), n_in

    def _edge_windows(self, sid: np.ndarray, t: np.ndarray, inc: float, w: int
                      ) -> tuple[np.ndarray, np.ndarray]:
        """Occlusion edges (beam k's hit segment differs from beam k - 1's) and the window of
        beams around each: `w`, or for a map whose wall ends are known only to a cell
        (``edge_tolerance_m`` of a grid map) the beams within that distance at the nearer
        side's range, at most _EDGE_BEAMS_MAX."""
        edge = np.flatnonzero(sid[1:] != sid[:-1]) + 1
        wins = np.full(edge.size, w, dtype=np.intp)
        tol_m = float(getattr(self.map, "edge_tolerance_m", 0.0))
        if tol_m > 0.0 and edge.size and inc != 0.0:
            near = np.minimum(t[edge - 1], t[edge])
            with np.errstate(divide="ignore", invalid="ignore"):
                k = np.ceil(tol_m / (near * abs(inc)))
            k = np.where(np.isfinite(k), k, w)
            wins = np.maximum(wins, np.minimum(k, _EDGE_BEAMS_MAX).astype(np.intp))
        return edge, wins

    def _edge_fit(
        self, off: np.ndarray, sid: np.ndarray, t: np.ndarray, r: np.ndarray, cb: np.ndarray,
        sb: np.ndarray,
        ox: np.ndarray | float, oy: np.ndarray | float, seg: np.ndarray, tol: np.ndarray,
        w: int, n: int, edges: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> np.ndarray:
        """(N,) bool: flagged beams within an edge's window (`w` beams unless `edges` gives
        (edge beams, windows)) of an occlusion edge (where the hit segment changes) that fit
        the wall a neighbour within that window sees, or lie between the walls the window's
        beams see (a mixed pixel). `t`: the expected ranges; `seg`: the segments in the laser
        frame of the pose of the cast."""
        ok = np.zeros(n, dtype=bool)
        if edges is None:
            edge = np.flatnonzero(sid[1:] != sid[:-1]) + 1      # beam k differs from k - 1
            wins = np.full(edge.size, w, dtype=np.intp)
        else:
            edge, wins = edges
        if edge.size == 0:
            return ok
        reach = np.zeros(n + 1, dtype=np.int32)                 # beams within a window
        np.add.at(reach, np.clip(edge - wins, 0, n), 1)
        np.add.at(reach, np.clip(edge + wins, 0, n), -1)
        cand = np.flatnonzero(off & (np.cumsum(reach[:-1]) > 0))
        if cand.size == 0:
            return ok
        wmax = int(wins.max())
        nb = np.clip(cand[:, None] + np.arange(-wmax, wmax + 1)[None, :], 0, n - 1)
        qx = r[cand] * cb[cand] + (ox[cand] if isinstance(ox, np.ndarray) else ox)
        qy = r[cand] * sb[cand] + (oy[cand] if isinstance(oy, np.ndarray) else oy)
        fits = _fits_walls(sid[nb], qx, qy, cb[cand], sb[cand], seg, tol[cand])
        fits |= _between(r[cand], t[nb], tol[cand])
        ok[cand[fits]] = True
        return ok


def _free_space_distance(grid) -> np.ndarray:
    """(height, width) distance (m) from every cell's centre to the nearest cell's centre that
    is not known free (occupied or unknown; beyond the grid's border counts as unknown)."""
    from scipy.ndimage import distance_transform_edt

    free = np.pad((grid.data >= 0) & ~grid.occupied(), 1)  # the border: unknown
    return distance_transform_edt(free)[1:-1, 1:-1] * grid.resolution_m


def _between(r: np.ndarray, t_nb: np.ndarray, tol: np.ndarray) -> np.ndarray:
    """(M,) bool: returns `r` within `tol` of the span of the expected ranges `t_nb` (M, K)
    of the beams around them, where that span is an occlusion edge (at least two walls, their
    ranges more than `tol` apart): a footprint across the edge returns a range anywhere between
    the near and the far surface (a mixed pixel)."""
    fin = np.isfinite(t_nb)
    near = np.where(fin, t_nb, np.inf).min(axis=1)
    far = np.where(fin, t_nb, -np.inf).max(axis=1)
    return (fin.sum(axis=1) >= 2) & (far - near > tol) & (r >= near - tol) & (r <= far + tol)


def _fits_walls(s_nb: np.ndarray, qx: np.ndarray, qy: np.ndarray, cb: np.ndarray,
                sb: np.ndarray, seg: np.ndarray, tol: np.ndarray) -> np.ndarray:
    """(M,) bool: return points (qx, qy) of beams (cb, sb) that fit any of the segments
    `s_nb` (M, K; -1 none): within `tol` of the segment's line (the along-beam residual
    projected on its normal, capped as on the beam's own wall) with the foot on the segment,
    not on its extension (a ghost behind one face of a box sits near the extended line of the
    next face)."""
    has = s_nb >= 0
    # the walls' lines for the (M, K) walls asked about only, not for the whole map: the same
    # element-wise operations on the same values, whatever the map's size
    g = seg[np.where(has, s_nb, 0)]
    ax, ay = g[..., 0], g[..., 1]
    ex, ey = g[..., 2] - ax, g[..., 3] - ay
    length = np.hypot(ex, ey)
    snx, sny = -ey / length, ex / length
    sc = snx * ax + sny * ay
    d_line = np.abs(snx * qx[:, None] + sny * qy[:, None] - sc)
    den = np.abs(snx * cb[:, None] + sny * sb[:, None])
    u = ((qx[:, None] - ax) * ex + (qy[:, None] - ay) * ey) / (length * length)
    slack = tol[:, None] / length
    with np.errstate(divide="ignore", invalid="ignore"):
        resid = d_line * np.maximum(1.0, _COS_CAP / den)
    fits = has & (resid <= tol[:, None]) & (u >= -slack) & (u <= 1.0 + slack)
    return fits.any(axis=1)
