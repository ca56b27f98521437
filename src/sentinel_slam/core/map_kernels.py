"""The map test's compiled paths: its ray cast and its pose refinement in one call each.

:mod:`.map_consistency` asks these functions first; they return None where the numpy path is to
run (``SENTINEL_KERNELS=numpy``, numba absent, a clockwise scan, an empty map or scan). What
the compiled path changes, and what it does not:

- The ray cast (the angular sweep of ``cast_segments``: run boundaries where a beam passes an
  event, one first-hit search per run, each beam's exact line distance) performs the numpy
  path's operations in its order with one exception: the events' bearings come from libm's
  atan2, while numpy's arctan2 is its own SIMD routine on x86-64, and the two differ in the
  last bit for a few per cent of arguments. A run boundary (ceil of bearing / rate) can move
  only where an event lies within ~1e-15 rad of a beam's direction; there one beam may name
  the other of the two walls meeting at that event. Everywhere else t, the wall index and den
  are bit-identical (tested).
- The first-hit search walks the cells a ray crosses (a cell march through an index of which
  walls meet which cell, built once per map) instead of testing every wall, when the map has
  more than a few dozen walls, as an occupancy grid's centre lines do (thousands in a
  building): it returns the wall testing every wall returns (the lowest index among equal
  nearest hits), because every wall is listed in every cell it comes within a micrometre of
  and the march goes on until the best hit lies a micrometre before the current cell's exit.
- The refinement's nine sums (the normal equations) run left to right; numpy's dot products
  use BLAS's blocked order, so the refined pose agrees to rounding (a few 1e-16 relative per
  sum; tested within 1e-9 m and 1e-9 rad), not to the bit.
"""

from __future__ import annotations

import math

import numpy as np

from . import kernels

__all__ = ["INDEX_MIN_SEGMENTS", "cast_compiled", "cast_rays_compiled", "edge_fit_compiled",
           "index_map", "lateral_compiled", "noise_compiled", "refine_compiled",
           "tests_compiled"]

INDEX_MIN_SEGMENTS = 48   # below this many walls a ray tests them all (cheaper than a march)
_EPS_M = 1e-6             # index cells widened by this; the march's stopping margin
_MAX_CELLS = 4_000_000    # bound on the index's cells (memory), coarser cells beyond
_ZERO = np.zeros(1)       # the per-beam origins' stand-in when the laser does not move
# A grid map's index cell spans this many map cells a side: a ray crosses mostly free cells, and
# visiting one costs about what testing a wall does, so fewer, fuller cells march faster (the
# ray cast on 5 cm grids: a room 93 -> 78 us per 1800-beam scan, ACES 981 -> 355 us per
# 180-beam scan, Intel 231 -> 211 us; 2 and 3 in between). The result does not depend on it.
_INDEX_CELLS = 4


def cast_compiled(ref_map, pose: tuple[float, float, float], a0: float, inc: float,
                  cos_b: np.ndarray, sin_b: np.ndarray, step: tuple[float, float],
                  eps_t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
    """(walls in the laser frame, t, wall index, den) as ``_to_laser`` + ``cast_segments``
    give them for the laser at `pose` (map frame), or None: run the numpy path."""
    k = kernels.compiled()
    seg = ref_map.segments
    if k is None or not inc > 0.0 or seg.shape[0] == 0 or cos_b.shape[0] == 0:
        return None
    start, items, ox, oy, h, nx, ny = _cell_index(ref_map, k)
    return k.map_cast(seg, ref_map.events, float(pose[0]), float(pose[1]), float(pose[2]),
                      float(a0), float(inc), cos_b, sin_b, float(step[0]), float(step[1]),
                      eps_t, start, items, ox, oy, h, nx, ny, _EPS_M)


def cast_rays_compiled(ref_map, pose: tuple[float, float, float], seg_laser: np.ndarray,
                       cos_r: np.ndarray, sin_r: np.ndarray, ox: np.ndarray, oy: np.ndarray,
                       eps_t: float) -> tuple[np.ndarray, np.ndarray] | None:
    """(t, wall index) as ``cast_rays`` gives them for scattered rays (laser frame: origins
    `ox, oy`, directions `cos_r, sin_r`; `seg_laser` the map's walls in the laser frame at
    `pose`), each one by the cell march the scan's own cast uses (only the walls listed in the
    cells it crosses), or None: run the numpy path."""
    k = kernels.compiled()
    if k is None or seg_laser.shape[0] == 0 or cos_r.shape[0] == 0:
        return None
    start, items, gx0, gy0, h, nx, ny = _cell_index(ref_map, k)
    t = np.empty(cos_r.shape[0])
    sid = np.empty(cos_r.shape[0], dtype=np.intp)
    k.map_rays(seg_laser, float(pose[0]), float(pose[1]), float(pose[2]), cos_r, sin_r, ox, oy,
               eps_t, start, items, gx0, gy0, h, nx, ny, _EPS_M, t, sid)
    return t, sid


def refine_compiled(
    pose: tuple[float, float, float], correction: np.ndarray, r: np.ndarray,
    valid: np.ndarray, cos_b: np.ndarray, sin_b: np.ndarray, ox: np.ndarray | float,
    oy: np.ndarray | float, noise2: np.ndarray, nearest, table: np.ndarray, n_sigma: float,
    map_params, max_points: int, min_inliers: int, done_m: float, done_rad: float,
) -> tuple[tuple[float, float, float] | None, int] | None:
    """``MapConsistency._refine``'s result ((refined pose or None, inliers)) from the compiled
    kernel, or None: run the numpy path. `nearest` is the map's NearestGrid."""
    k = kernels.compiled()
    if k is None:
        return None
    mp = map_params
    moving = isinstance(ox, np.ndarray)
    sxy, syaw = float(mp.pose_sigma_xy_m), float(mp.pose_sigma_yaw_rad)
    # the prior's inverse variances: numpy's 1 / (prior * prior), the same two float operations
    inv_xy, inv_yaw = 1.0 / (sxy * sxy), 1.0 / (syaw * syaw)
    x, y, yaw = pose
    status, x, y, yaw, n_in = k.map_refine(
        r, valid, cos_b, sin_b, ox if moving else _ZERO, oy if moving else _ZERO, moving,
        noise2, n_sigma ** 2, sxy ** 2, syaw, max_points, nearest.ids,
        float(nearest.origin[0]), float(nearest.origin[1]), float(nearest.cell_m), table,
        float(x), float(y), float(yaw), float(x - correction[0]), float(y - correction[1]),
        float(yaw - correction[2]), inv_xy, inv_xy, inv_yaw, int(mp.max_iterations),
        min_inliers, done_m, done_rad)
    return ((x, y, yaw) if status == 3 else None), int(n_in)


def noise_compiled(r: np.ndarray, valid: np.ndarray, params
                   ) -> tuple[np.ndarray, np.ndarray] | None:
    """(sigma_r, noise2) of the ranges `r` (float64) as ``MapConsistency.check``'s numpy
    lines give them, bit for bit, or None: run the numpy path. `params`: the
    DetectionParams."""
    k = kernels.compiled()
    if k is None:
        return None
    return k.map_noise(r, valid, float(params.range_sigma_m), float(params.range_sigma_rel),
                       float(params.map.map_sigma_m ** 2))


def edge_fit_compiled(off: np.ndarray, sid: np.ndarray, t: np.ndarray, r: np.ndarray,
                      cos_b: np.ndarray, sin_b: np.ndarray, ox: np.ndarray | float,
                      oy: np.ndarray | float, seg_laser: np.ndarray, tol: np.ndarray, w: int,
                      place_m: float, inc: float, edge_beams_max: int, cos_cap: float,
                      inconsistent: np.ndarray, behind: np.ndarray) -> int | None:
    """``MapConsistency``'s occlusion-edge test (``_edge_windows`` and ``_edge_fit``, then
    the beams that pass cleared from `inconsistent` and `behind`, in place) as the numpy path
    gives it, bit for bit: the number of beams still inconsistent, or None (nothing
    changed): run the numpy path."""
    k = kernels.compiled()
    if k is None or seg_laser.shape[0] == 0:
        return None
    moving = isinstance(ox, np.ndarray)
    return int(k.map_edge_fit(off, sid, t, r, cos_b, sin_b, ox if moving else _ZERO,
                              oy if moving else _ZERO, moving, seg_laser, tol, int(w),
                              float(place_m), float(inc), int(edge_beams_max), cos_cap,
                              inconsistent, behind))


_NO_GRID = np.zeros((0, 0))   # free-space distances' stand-in for a map without a grid


def lateral_compiled(mc, cand: np.ndarray, cos_alpha: np.ndarray, sin_alpha: np.ndarray,
                     pose: tuple[float, float, float], t: np.ndarray, r: np.ndarray,
                     cos_b: np.ndarray, sin_b: np.ndarray, ox: np.ndarray | float,
                     oy: np.ndarray | float, seg_laser: np.ndarray, tol: np.ndarray,
                     eps_t: float, cos_cap: float, inconsistent: np.ndarray,
                     behind: np.ndarray) -> int | None:
    """``MapConsistency._lateral_fit`` of the beams `cand` (the rays' half-angles given by
    their cos and sin, numpy's), the beams that pass cleared from `inconsistent` and `behind`
    in place, as the numpy path gives it, bit for bit: the number of beams still
    inconsistent, or None (nothing changed): run the numpy path. `mc`: the MapConsistency."""
    k = kernels.compiled()
    if k is None or seg_laser.shape[0] == 0 or cand.shape[0] == 0:
        return None
    moving = isinstance(ox, np.ndarray)
    start, items, gx0, gy0, h, nx, ny = _cell_index(mc.map, k)
    fd, fgx0, fgy0, gc, gs, res = _grid_args(mc._grid, mc._free_dist)
    x, y, yaw = (float(v) for v in pose)
    return int(k.map_lateral(
        cand, cos_alpha, sin_alpha, t, r, cos_b, sin_b, ox if moving else _ZERO,
        oy if moving else _ZERO, moving, seg_laser, tol, x, y, yaw, math.cos(pose[2]),
        math.sin(pose[2]), eps_t, start, items, gx0, gy0, h, nx, ny, _EPS_M, cos_cap,
        float(mc._place_m), fd, fgx0, fgy0, gc, gs, res, inconsistent, behind))


def _grid_args(grid, free_dist: np.ndarray | None) -> tuple:
    """The free-space distances and the grid's corner, cos / sin of its yaw and resolution
    for the kernels (an empty field for a map without a grid)."""
    if grid is None or free_dist is None:
        return _NO_GRID, 0.0, 0.0, 1.0, 0.0, 1.0
    gx0, gy0, gyaw = grid.origin
    return (free_dist, float(gx0), float(gy0), math.cos(gyaw), math.sin(gyaw),
            float(grid.resolution_m))


def tests_compiled(r: np.ndarray, valid: np.ndarray, t: np.ndarray, sid: np.ndarray,
                   den: np.ndarray, noise2: np.ndarray, cos_b: np.ndarray, sin_b: np.ndarray,
                   ox: np.ndarray | float, oy: np.ndarray | float, limits: tuple[float, float],
                   params, place_m: float, cos_cap: float, pose: tuple[float, float, float],
                   grid, free_dist: np.ndarray | None) -> tuple | None:
    """The per-beam tests after the ray cast (residuals, tolerances, the inconsistent /
    behind / missing flags, a grid's free-space rule) as ``MapConsistency.check``'s numpy
    lines give them, bit for bit: (e, tol, off, behind, inconsistent, missing, any off, any
    inconsistent), or None: run the numpy path. `params`: the DetectionParams."""
    k = kernels.compiled()
    if k is None:
        return None
    moving = isinstance(ox, np.ndarray)
    c, s = math.cos(pose[2]), math.sin(pose[2])
    fd, gx0, gy0, gc, gs, res = _grid_args(grid, free_dist)
    e, tol, off, behind, inc, missing, n_off, n_inc = k.map_tests(
        r, valid, t, sid, den, noise2, cos_b, sin_b, ox if moving else _ZERO,
        oy if moving else _ZERO, moving, float(limits[0]), float(limits[1]),
        float(params.n_sigma), float(place_m), 0.5 * params.map.beam_divergence_rad,
        float(params.min_error_m), cos_cap, float(pose[0]), float(pose[1]), c, s, fd, gx0, gy0,
        gc, gs, res)
    return e, tol, off, behind, inc, missing, n_off > 0, n_inc > 0


def _cell_index(ref_map, k) -> tuple:
    """The map's wall-per-cell index for the cell march (built on first use, then cached on
    the map); empty arrays for a map with few walls (every ray tests them all)."""
    cached = ref_map.__dict__.get("_cell_index")
    if cached is not None:
        return cached
    seg = ref_map.segments
    if seg.shape[0] < INDEX_MIN_SEGMENTS:
        out = (np.zeros(1, np.int64), np.zeros(0, np.int32), 0.0, 0.0, 1.0, 0, 0)
    else:
        lo = np.minimum(seg[:, :2], seg[:, 2:]).min(axis=0)
        hi = np.maximum(seg[:, :2], seg[:, 2:]).max(axis=0)
        span = hi - lo
        grid = getattr(ref_map, "grid", None)
        if grid is not None:
            h = _INDEX_CELLS * float(grid.resolution_m)
        else:
            # about a wall's length per cell: a few walls listed in each
            length = np.hypot(seg[:, 2] - seg[:, 0], seg[:, 3] - seg[:, 1])
            h = float(max(length.mean(), span.max() / 2048.0, 1e-3))
        h = max(h, math.sqrt(float((span[0] + 2 * h) * (span[1] + 2 * h)) / _MAX_CELLS))
        ox, oy = float(lo[0] - h), float(lo[1] - h)
        nx, ny = (math.ceil(v / h) + 2 for v in span)
        start, items = k.segment_cells(seg, ox, oy, h, nx, ny, _EPS_M)
        out = (start, items, ox, oy, h, nx, ny)
    object.__setattr__(ref_map, "_cell_index", out)
    return out


# --------------------------------------------------------------------------- ahead of use


def index_map(ref_map) -> None:
    """Build the compiled cast's wall-per-cell index of `ref_map` now (it is cached on the map),
    so a long-lived process can do it off its scan path: the live node's map worker, for a map
    received while scans stream (0.1-0.3 s for a 100 m floor at 5 cm). Nothing on the numpy
    path."""
    k = kernels.compiled()
    if k is not None and ref_map.segments.shape[0] > 0:
        _cell_index(ref_map, k)
