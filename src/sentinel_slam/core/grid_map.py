"""An occupancy-grid reference map for the map detector (a robot's nav2 / slam_toolbox map).

The map detector (:mod:`.map_consistency`) works on wall segments: it ray-casts them, matches
returns to the nearest wall line and measures each return's distance from its expected wall. A
real robot's map is an occupancy grid; :class:`GridMap` holds one (values as
nav_msgs/OccupancyGrid carries them: -1 unknown, 0 free ... 100 occupied, row 0 = the lowest y)
and :meth:`GridMap.to_segment_map` turns it into the same interface.

Sub-cell rule: a wall runs through the centres of its occupied cells. Only boundary cells (an
occupied cell with a 4-neighbour that is not occupied) can be the first cell a ray from free
space meets, so only they are linked: to their right and upper 4-neighbours, and diagonally
where no 4-path joins the two cells (a staircase of a slanted wall); collinear links merge into
one segment. A ray's expected range is its distance to the first such line: for a wall along a
grid axis that is the distance to the centres of the wall's cells, and for any wall it lies
within half a cell of where the ray meets the occupied cell (the tests check this against a
plain cell-by-cell march). Isolated occupied cells (one-cell specks) become a cross of two
one-cell segments through their centre.

Pose refinement matches each return to its nearest wall; here that lookup is a distance field
over the grid (the nearest boundary cell of every cell, the likelihood field AMCL uses), built
once per map at the map's resolution, over the boundary cells next to a known-free cell only:
the back of a wall mapped several cells deep, or of an outer wall facing unknown space, never
returned a beam from where the laser is, and matching a return to it pulls the pose.

Nothing here reads files or messages: :mod:`sentinel_slam.ros.maps` does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .map_consistency import NearestGrid, SegmentMap

__all__ = ["OCCUPIED_MIN", "GridMap", "GridSegmentMap", "march_ray"]

OCCUPIED_MIN = 65  # cells >= 65 % are walls: nav2 map_server's default occupied_thresh 0.65
_MARGIN_M = 1.0    # the nearest-wall lookup reaches this far beyond the grid

# link directions (row step, column step): right, up, up-right, up-left
_DIRS = ((0, 1), (1, 0), (1, 1), (1, -1))


@dataclass(frozen=True, eq=False)
class GridMap:
    """An occupancy grid: `data` (height, width) int8 in OccupancyGrid order (row 0 at the
    origin, -1 unknown, 0..100 occupancy %), `resolution_m` per cell, `origin` the pose
    (x m, y m, yaw rad) of cell (0, 0)'s outer corner in `frame`."""

    data: np.ndarray
    resolution_m: float
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)
    frame: str = "map"
    stamp_ns: int = 0

    def __post_init__(self) -> None:
        d = np.asarray(self.data)
        if d.ndim != 2:
            raise ValueError(f"occupancy data must be 2-D, got shape {d.shape}")
        if not (math.isfinite(self.resolution_m) and self.resolution_m > 0.0):
            raise ValueError(f"resolution must be positive, got {self.resolution_m}")
        if not all(math.isfinite(v) for v in self.origin):
            raise ValueError(f"origin must be finite, got {self.origin}")
        d = np.ascontiguousarray(d, dtype=np.int8)
        d.flags.writeable = False
        object.__setattr__(self, "data", d)
        object.__setattr__(self, "origin", tuple(float(v) for v in self.origin))

    @property
    def height(self) -> int:
        return int(self.data.shape[0])

    @property
    def width(self) -> int:
        return int(self.data.shape[1])

    def occupied(self, occupied_min: int = OCCUPIED_MIN) -> np.ndarray:
        """(height, width) bool: the cells that are walls."""
        return self.data >= occupied_min

    def to_map(self, col: np.ndarray, row: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Map-frame coordinates of grid coordinates (col, row in cells; 0.5 = a cell's centre)."""
        x0, y0, yaw = self.origin
        c, s = math.cos(yaw), math.sin(yaw)
        u = np.asarray(col, dtype=np.float64) * self.resolution_m
        v = np.asarray(row, dtype=np.float64) * self.resolution_m
        return x0 + c * u - s * v, y0 + s * u + c * v

    def to_grid(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Grid coordinates (col, row in cells, fractional) of map-frame points."""
        x0, y0, yaw = self.origin
        c, s = math.cos(yaw), math.sin(yaw)
        dx, dy = np.asarray(x, dtype=np.float64) - x0, np.asarray(y, dtype=np.float64) - y0
        return (c * dx + s * dy) / self.resolution_m, (-s * dx + c * dy) / self.resolution_m

    @classmethod
    def from_segments(cls, segments: np.ndarray, resolution_m: float = 0.05,
                      margin_m: float = 0.5, frame: str = "map", stamp_ns: int = 0) -> GridMap:
        """Rasterise wall segments (S, 4) [x0, y0, x1, y1] (m) as a mapping run marks its hits:
        every cell a wall passes through is occupied (100), every other cell free (0). The grid
        is axis-aligned with cell centres on whole multiples of the resolution (a wall on a
        round coordinate runs through cell centres) and reaches `margin_m` beyond the walls."""
        seg = np.asarray(segments, dtype=np.float64).reshape(-1, 4)
        seg = seg[np.all(np.isfinite(seg), axis=1)]
        res = float(resolution_m)
        if seg.shape[0] == 0:
            return cls(np.zeros((1, 1), np.int8), res, (0.0, 0.0, 0.0), frame, stamp_ns)
        pts = seg.reshape(-1, 2)
        lo = (np.floor((pts.min(axis=0) - margin_m) / res) - 0.5) * res
        hi = pts.max(axis=0) + margin_m
        nx, ny = (math.ceil(v) for v in (hi - lo) / res)
        data = np.zeros((ny, nx), np.int8)
        length = np.hypot(seg[:, 2] - seg[:, 0], seg[:, 3] - seg[:, 1])
        # samples every quarter cell: no cell a wall crosses is skipped (at most a corner
        # clipped by less than a quarter cell, where a mapping run's hits are rare too)
        k = np.maximum(1, np.ceil(length / (0.25 * res)).astype(np.int64))
        idx = np.repeat(np.arange(seg.shape[0]), k + 1)
        u = np.concatenate([np.arange(n + 1) / n for n in k.tolist()])
        px = seg[idx, 0] + u * (seg[idx, 2] - seg[idx, 0])
        py = seg[idx, 1] + u * (seg[idx, 3] - seg[idx, 1])
        col = np.floor((px - lo[0]) / res).astype(np.intp)
        row = np.floor((py - lo[1]) / res).astype(np.intp)
        ok = (col >= 0) & (col < nx) & (row >= 0) & (row < ny)
        data[row[ok], col[ok]] = 100
        return cls(data, res, (float(lo[0]), float(lo[1]), 0.0), frame, stamp_ns)

    def to_segment_map(self, occupied_min: int = OCCUPIED_MIN) -> GridSegmentMap:
        """The map detector's view of this grid (see the module docstring); cached per
        threshold."""
        cache = self.__dict__.setdefault("_segment_maps", {})
        sm = cache.get(occupied_min)
        if sm is None:
            sm = _vectorise(self, occupied_min)
            cache[occupied_min] = sm
        return sm


@dataclass(frozen=True, eq=False)
class GridSegmentMap(SegmentMap):
    """A SegmentMap made from a :class:`GridMap`: its segments and events come from the grid
    (no pairwise crossing search: links meet only at cell centres, which are events), and the
    nearest-wall lookup is the grid's distance field."""

    given_events: np.ndarray | None = field(default=None, repr=False)
    nearest: NearestGrid | None = field(default=None, repr=False)
    grid: GridMap | None = field(default=None, repr=False)
    # where a wall ends or turns is known only to its cell: the map test lets a beam that
    # passes within half a cell of an occluding edge fit the wall its neighbours see
    edge_tolerance_m: float = 0.0

    def __post_init__(self) -> None:
        seg = np.ascontiguousarray(np.asarray(self.segments, dtype=np.float64).reshape(-1, 4))
        seg.flags.writeable = False
        object.__setattr__(self, "segments", seg)
        ev = np.zeros((0, 2)) if self.given_events is None else np.asarray(self.given_events)
        ev = np.ascontiguousarray(ev, dtype=np.float64).reshape(-1, 2)
        ev.flags.writeable = False
        object.__setattr__(self, "events", ev)

    def unknown_at(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """(K,) bool: the map-frame points lie in cells the map never observed (unknown, or
        outside the grid): a return there contradicts nothing the map knows."""
        g = self.grid
        if g is None:
            return np.zeros(np.shape(x), dtype=bool)
        col, row = g.to_grid(x, y)
        col, row = np.floor(col), np.floor(row)
        inside = (col >= 0) & (col < g.width) & (row >= 0) & (row < g.height)
        flat = np.where(inside, row * g.width + col, 0).astype(np.intp)
        return ~inside | (g.data.reshape(-1)[flat] < 0)

    def nearest_grid(self) -> NearestGrid:
        if self.nearest is not None:
            return self.nearest
        return super().nearest_grid()


def _shift(a: np.ndarray, dr: int, dc: int) -> np.ndarray:
    """b[r, c] = a[r + dr, c + dc] (False outside)."""
    h, w = a.shape
    out = np.zeros_like(a)
    r0, r1 = max(0, -dr), min(h, h - dr)
    c0, c1 = max(0, -dc), min(w, w - dc)
    if r1 > r0 and c1 > c0:
        out[r0:r1, c0:c1] = a[r0 + dr:r1 + dr, c0 + dc:c1 + dc]
    return out


def _boundary(occ: np.ndarray) -> np.ndarray:
    interior = occ.copy()
    for dr, dc in ((0, 1), (0, -1), (1, 0), (-1, 0)):
        interior &= _shift(occ, dr, dc)
    return occ & ~interior


def _links(b: np.ndarray) -> list[np.ndarray]:
    """Per direction of _DIRS, (h, w) bool: a link from the cell to its neighbour that way."""
    right, up = _shift(b, 0, 1), _shift(b, 1, 0)
    out = [b & right, b & up]
    out.append(b & _shift(b, 1, 1) & ~right & ~_shift(b, 1, 0))
    out.append(b & _shift(b, 1, -1) & ~_shift(b, 0, -1) & ~up)
    return out


def _runs(link: np.ndarray, dr: int, dc: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Maximal chains of links in direction (dr, dc): start rows, start cols, lengths (links)."""
    start = link & ~_shift(link, -dr, -dc)
    rs, cs = np.nonzero(start)
    h, w = link.shape
    length = np.zeros(rs.size, np.int64)
    alive = np.ones(rs.size, bool)
    r, c = rs.copy(), cs.copy()
    while alive.any():
        inside = (r >= 0) & (r < h) & (c >= 0) & (c < w)
        on = np.zeros(rs.size, bool)
        on[inside] = link[r[inside], c[inside]]
        alive &= on
        length += alive
        r, c = r + dr, c + dc
    return rs, cs, length


def _vectorise(g: GridMap, occupied_min: int) -> GridSegmentMap:
    occ = g.occupied(occupied_min)
    b = _boundary(occ)
    links = _links(b)
    seg_rows: list[np.ndarray] = []
    ends: list[np.ndarray] = []
    cell_seg = np.full(b.shape, -1, np.int64)       # one segment through each boundary cell
    touched = np.zeros(b.shape, np.int8)             # link directions meeting at each cell
    n_seg = 0
    for (dr, dc), link in zip(_DIRS, links, strict=True):
        touched += (link | _shift(link, -dr, -dc)).astype(np.int8)
    for (dr, dc), link in zip(_DIRS, links, strict=True):
        rs, cs, ln = _runs(link, dr, dc)
        if rs.size == 0:
            continue
        re, ce = rs + dr * ln, cs + dc * ln
        # a wall's free end reaches its last cell's outer edge (half a cell past the centre)
        out0 = 0.5 * (touched[rs, cs] == 1)
        out1 = 0.5 * (touched[re, ce] == 1)
        seg = np.column_stack([cs + 0.5 - dc * out0, rs + 0.5 - dr * out0,
                               ce + 0.5 + dc * out1, re + 0.5 + dr * out1])
        seg_rows.append(seg)
        ends.append(np.vstack([seg[:, :2], seg[:, 2:]]))
        ids = n_seg + np.arange(rs.size)
        k = np.repeat(np.arange(rs.size), ln + 1)
        step = np.concatenate([np.arange(n + 1) for n in ln.tolist()])
        rr, cc = rs[k] + dr * step, cs[k] + dc * step
        free = cell_seg[rr, cc] < 0
        cell_seg[rr[free], cc[free]] = ids[k][free]
        n_seg += rs.size
    lone_r, lone_c = np.nonzero(b & (cell_seg < 0))
    if lone_r.size:
        cx, cy = lone_c + 0.5, lone_r + 0.5
        seg_rows.append(np.column_stack([cx - 0.5, cy, cx + 0.5, cy]))
        seg_rows.append(np.column_stack([cx, cy - 0.5, cx, cy + 0.5]))
        cell_seg[lone_r, lone_c] = n_seg + np.arange(lone_r.size)
        n_seg += 2 * lone_r.size
    ev_r, ev_c = np.nonzero(touched >= 2)
    ev_cells = [np.column_stack([ev_c, ev_r]) + 0.5, np.column_stack([lone_c, lone_r]) + 0.5,
                *ends]
    ev = np.unique(np.vstack(ev_cells).astype(np.float64), axis=0)
    if seg_rows:
        s = np.vstack(seg_rows)
        x0, y0 = g.to_map(s[:, 0], s[:, 1])
        x1, y1 = g.to_map(s[:, 2], s[:, 3])
        seg = np.column_stack([x0, y0, x1, y1])
    else:
        seg = np.zeros((0, 4))
    # crosses of specks: their own ends are events too
    if lone_r.size:
        cx, cy = lone_c + 0.5, lone_r + 0.5
        ev = np.vstack([ev, np.column_stack([cx - 0.5, cy]), np.column_stack([cx + 0.5, cy]),
                        np.column_stack([cx, cy - 0.5]), np.column_stack([cx, cy + 0.5])])
    ex, ey = g.to_map(ev[:, 0], ev[:, 1]) if ev.size else (np.zeros(0), np.zeros(0))
    events = np.column_stack([ex, ey])
    nearest = _distance_field(g, _seen_faces(g, occ, b), cell_seg) if seg.shape[0] else None
    return GridSegmentMap(seg, frame=g.frame, given_events=events, nearest=nearest, grid=g,
                          edge_tolerance_m=0.5 * g.resolution_m)


def _seen_faces(g: GridMap, occ: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The boundary cells next to a cell known to be free: the faces a return from free space
    can have come from. The back of a wall band (facing unknown space, or the inside of a wall
    mapped several cells deep) never returned a beam from where the laser is. All boundary
    cells when none is next to free space (a map without free cells)."""
    free = (g.data >= 0) & ~occ
    near = np.zeros_like(free)
    for dr, dc in ((0, 1), (0, -1), (1, 0), (-1, 0)):
        near |= _shift(free, dr, dc)
    faces = b & near
    return faces if faces.any() else b


def _distance_field(g: GridMap, b: np.ndarray, cell_seg: np.ndarray,
                    rows_per_chunk: int = 256) -> NearestGrid:
    """Nearest boundary cell of every cell (Euclidean distance transform), as the index of a
    segment through it, over the grid and a margin. The lookup is axis-aligned in the map
    frame: a grid whose origin has a yaw has its field sampled at the cell centres of an
    axis-aligned grid of the same resolution over its extent (distances are the same in both
    frames; the sampling moves a cell's answer by at most a cell, as near a corner)."""
    from scipy.ndimage import distance_transform_edt

    pad = math.ceil(_MARGIN_M / g.resolution_m)
    bp = np.pad(b, pad)
    segp = np.pad(cell_seg, pad, constant_values=-1)
    _, (ir, ic) = distance_transform_edt(~bp, return_indices=True)
    ids = segp[ir, ic].astype(np.int32)
    x0, y0, yaw = g.origin
    res = g.resolution_m
    if yaw == 0.0:
        ids.flags.writeable = False
        return NearestGrid((x0 - pad * res, y0 - pad * res), res, ids)
    h, w = ids.shape
    cx, cy = g.to_map(np.array([0, w, 0, w]) - pad, np.array([0, 0, h, h]) - pad)
    lo = np.array([cx.min(), cy.min()])
    nx, ny = (math.ceil(v / res) for v in (np.array([cx.max(), cy.max()]) - lo))
    out = np.full((ny, nx), -1, dtype=np.int32)
    xs = lo[0] + (np.arange(nx) + 0.5) * res
    for r0 in range(0, ny, rows_per_chunk):          # chunks bound the memory on large maps
        ys = lo[1] + (np.arange(r0, min(ny, r0 + rows_per_chunk)) + 0.5) * res
        col, row = g.to_grid(xs[None, :], ys[:, None])
        col = np.floor(col).astype(np.intp) + pad
        row = np.floor(row).astype(np.intp) + pad
        inside = (col >= 0) & (col < w) & (row >= 0) & (row < h)
        out[r0:r0 + ys.size] = np.where(inside, ids[np.clip(row, 0, h - 1),
                                                    np.clip(col, 0, w - 1)], -1)
    out.flags.writeable = False
    return NearestGrid((float(lo[0]), float(lo[1])), res, out)


def march_ray(grid: GridMap, x: float, y: float, angle: float, max_range_m: float,
              occupied_min: int = OCCUPIED_MIN, step_frac: float = 0.01) -> float:
    """Plain reference (tests): march from (x, y) along `angle` in steps of `step_frac` cells
    and return the distance at which the ray first enters an occupied cell (inf: none within
    `max_range_m`)."""
    occ = grid.occupied(occupied_min)
    step = step_frac * grid.resolution_m
    c, s = math.cos(angle), math.sin(angle)
    t = 0.0
    while t <= max_range_m:
        gc, gr = grid.to_grid(np.array([x + t * c]), np.array([y + t * s]))
        col, row = math.floor(float(gc[0])), math.floor(float(gr[0]))
        if 0 <= row < grid.height and 0 <= col < grid.width and occ[row, col]:
            return t
        t += step
    return math.inf
