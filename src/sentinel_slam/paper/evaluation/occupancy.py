"""Occupancy grids from a scan stream at estimated poses, the ground-truth map, map damage.

Built map: Karto's counting grid, the one slam_toolbox renders. Every valid beam (finite,
strictly inside (range_min, range_max); slam_toolbox ignores the rest, so a REJECT scan's +inf
ranges add and clear nothing) is traced from the laser to its endpoint; each cell the ray
crosses gets one pass, the endpoint cell a pass and a hit. A cell with more than
`min_pass_through` (2) passes is occupied if hits / passes > `occupancy_threshold` (0.1), else
free; cells with fewer passes are unknown (Karto's `MinPassThrough` / `OccupancyThreshold`
defaults). Rays are sampled every half cell, so a ray may skip a cell it only clips at a corner.

Ground truth: the world's walls rasterised into the same grid (every cell a wall passes
through), kept where the clean reference run saw them (`run.truth_map`): the room around the
arena is behind opaque walls and never scanned, a face the path never turns to is nothing a
map could lose, and time-varying walls are not part of a static map.

Damage, with a tolerance of `tol_cells` (Chebyshev) for pose error and rasterisation:
phantom cells = occupied in the built map, no true wall cell within the tolerance (a ghost);
lost cells = true wall cells with no built occupied cell within the tolerance (a wall the map
lost, e.g. glass seen through); IoU = |built ∩ truth| / |built ∪ truth| on exact cells.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from ...types import Scan
from .poses import compose, deskewed_points

__all__ = [
    "GridSpec",
    "MapCounts",
    "MapQuality",
    "build_counts",
    "dilate",
    "map_quality",
    "rasterise_segments",
]

_BATCH_SAMPLES = 2_000_000  # ray samples per vectorised batch (memory ~ 50 B each)


@dataclass(frozen=True)
class GridSpec:
    """A square-cell grid in the map frame: cell (iy, ix) covers
    [x0 + ix*res, x0 + (ix+1)*res) x [y0 + iy*res, y0 + (iy+1)*res)."""

    x0: float
    y0: float
    resolution_m: float
    nx: int
    ny: int

    @classmethod
    def around(cls, segments: np.ndarray, resolution_m: float = 0.05, margin_m: float = 3.0
               ) -> GridSpec:
        """A grid covering `segments` (K, 4) plus a margin.

        The origin sits half a cell off the resolution lattice, so walls on round coordinates
        (the arena's are multiples of 5 cm) run through cell centres instead of along cell
        edges, where range noise would split them over two rows.
        """
        seg = np.asarray(segments, dtype=np.float64).reshape(-1, 4)
        lo = np.minimum(seg[:, :2], seg[:, 2:]).min(axis=0) - margin_m
        hi = np.maximum(seg[:, :2], seg[:, 2:]).max(axis=0) + margin_m
        res = float(resolution_m)
        x0 = np.floor(lo[0] / res) * res - res / 2
        y0 = np.floor(lo[1] / res) * res - res / 2
        nx = int(np.ceil((hi[0] - x0) / res)) + 1
        ny = int(np.ceil((hi[1] - y0) / res)) + 1
        return cls(float(x0), float(y0), res, nx, ny)

    @property
    def shape(self) -> tuple[int, int]:
        return (self.ny, self.nx)

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(left, right, bottom, top) for matplotlib's imshow(origin='lower')."""
        return (self.x0, self.x0 + self.nx * self.resolution_m,
                self.y0, self.y0 + self.ny * self.resolution_m)

    def flat_index(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Row-major cell index of each point; -1 outside the grid."""
        ix = np.floor((np.asarray(x) - self.x0) / self.resolution_m)
        iy = np.floor((np.asarray(y) - self.y0) / self.resolution_m)
        inside = (ix >= 0) & (ix < self.nx) & (iy >= 0) & (iy < self.ny)
        out = np.full(ix.shape, -1, dtype=np.int64)
        out[inside] = iy[inside].astype(np.int64) * self.nx + ix[inside].astype(np.int64)
        return out


@dataclass(frozen=True, eq=False)
class MapCounts:
    """Karto's per-cell counters of one map (ny, nx) and the endpoints that left the grid."""

    grid: GridSpec
    hits: np.ndarray
    passes: np.ndarray
    off_grid_hits: int = 0

    def occupied(self, occupancy_threshold: float = 0.1, min_pass_through: int = 2
                 ) -> np.ndarray:
        known = self.passes > min_pass_through
        with np.errstate(invalid="ignore", divide="ignore"):
            ratio = np.where(known, self.hits / np.maximum(self.passes, 1), 0.0)
        return known & (ratio > occupancy_threshold)

    def free(self, occupancy_threshold: float = 0.1, min_pass_through: int = 2) -> np.ndarray:
        known = self.passes > min_pass_through
        return known & ~self.occupied(occupancy_threshold, min_pass_through)


def trace_counts(grid: GridSpec, origins: np.ndarray, ends: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, int]:
    """(hits, passes) flat counts of rays origin -> end, and the number of ends off the grid.

    Each ray is sampled at evenly spaced points (at most half a cell apart, both ends
    included) in grid units, float32; a cell is passed once per ray however many samples fall
    in it.
    """
    ncell = grid.nx * grid.ny
    res = grid.resolution_m
    passes = np.zeros(ncell, dtype=np.int64)
    go = ((origins - (grid.x0, grid.y0)) / res).astype(np.float32)
    ge = ((ends - (grid.x0, grid.y0)) / res).astype(np.float32)
    d = ge - go
    length = np.hypot(d[:, 0], d[:, 1])
    ns = (np.ceil(length * 2.0).astype(np.int64) + 1)  # samples incl. both ends
    # Batches of similar length (sorted) keep the padded (rays x samples) arrays small.
    order = np.argsort(ns, kind="stable")
    nx, ny = grid.nx, grid.ny
    a = 0
    while a < order.size:
        s_hint = int(ns[order[min(a + 1023, order.size - 1)]])
        b = min(order.size, a + max(1024, _BATCH_SAMPLES // max(s_hint, 1)))
        sel = order[a:b]
        a = b
        s_max = int(ns[sel[-1]])
        j = np.arange(s_max, dtype=np.float32)
        step = (d[sel] / np.maximum(ns[sel] - 1, 1)[:, None]).astype(np.float32)
        gx = go[sel, 0, None] + j[None, :] * step[:, 0, None]
        gy = go[sel, 1, None] + j[None, :] * step[:, 1, None]
        live = j[None, :] < ns[sel, None]
        inside = (gx >= 0) & (gx < nx) & (gy >= 0) & (gy < ny)
        cells = gy.astype(np.int32) * np.int32(nx) + gx.astype(np.int32)
        # A straight ray enters each (convex) cell at most once: count changes of cell only.
        take = live & inside
        take[:, 1:] &= cells[:, 1:] != cells[:, :-1]
        passes += np.bincount(cells[take], minlength=ncell)
    end_cells = grid.flat_index(ends[:, 0], ends[:, 1])
    on = end_cells >= 0
    hits = np.bincount(end_cells[on], minlength=ncell).astype(np.int64)
    return hits, passes, int(np.count_nonzero(~on))


def build_counts(
    grid: GridSpec,
    scans: Sequence[Scan],
    ranges: Sequence[np.ndarray | None],
    poses: np.ndarray,
    sweeps: np.ndarray,
    mount: np.ndarray,
) -> MapCounts:
    """The map of a scan stream: scan k's ranges placed at base pose `poses[k]` (map frame).

    `sweeps[k]` is the base motion over scan k's sweep (for motion compensation, zeros for
    none) and `mount` the laser on base_link; `ranges[k]` None adds nothing.
    """
    origins: list[np.ndarray] = []
    ends: list[np.ndarray] = []
    for k, r in enumerate(ranges):
        if r is None:
            continue
        pts, org, _ = deskewed_points(scans[k], r, mount, sweeps[k])
        if not len(pts):
            continue
        z = np.zeros((len(pts), 1))
        ends.append(compose(poses[k], np.hstack([pts, z]))[:, :2])
        origins.append(compose(poses[k], np.hstack([org, z]))[:, :2])
    if not ends:
        zero = np.zeros(grid.shape, dtype=np.int64)
        return MapCounts(grid, zero, zero.copy(), 0)
    hits, passes, off = trace_counts(grid, np.vstack(origins), np.vstack(ends))
    return MapCounts(grid, hits.reshape(grid.shape), passes.reshape(grid.shape), off)


def rasterise_segments(grid: GridSpec, segments: Iterable[Sequence[float]]) -> np.ndarray:
    """(ny, nx) bool: cells any segment (x0, y0, x1, y1) passes through."""
    out = np.zeros(grid.nx * grid.ny, dtype=bool)
    step = grid.resolution_m / 8
    for x0, y0, x1, y1 in segments:
        n = int(np.ceil(np.hypot(x1 - x0, y1 - y0) / step)) + 1
        u = np.linspace(0.0, 1.0, n)
        idx = grid.flat_index(x0 + u * (x1 - x0), y0 + u * (y1 - y0))
        out[idx[idx >= 0]] = True
    return out.reshape(grid.shape)


def dilate(mask: np.ndarray, cells: int) -> np.ndarray:
    """Cells within `cells` (Chebyshev) of a True cell."""
    if cells <= 0:
        return mask.copy()
    from scipy.ndimage import binary_dilation

    return binary_dilation(mask, structure=np.ones((2 * cells + 1, 2 * cells + 1), bool))


@dataclass(frozen=True)
class MapQuality:
    """Damage of one built map against the truth (cell counts; IoU in [0, 1])."""

    occupied_cells: int
    truth_cells: int
    phantom_cells: int
    lost_cells: int
    iou: float
    tol_cells: int

    def as_dict(self) -> dict[str, float | int]:
        return dict(self.__dict__)


def map_quality(built: np.ndarray, truth: np.ndarray, tol_cells: int = 1) -> MapQuality:
    """Phantom cells, lost wall cells (both with the tolerance) and exact-cell IoU."""
    built = np.asarray(built, dtype=bool)
    truth = np.asarray(truth, dtype=bool)
    if built.shape != truth.shape:
        raise ValueError(f"map shapes differ: {built.shape} vs {truth.shape}")
    phantom = built & ~dilate(truth, tol_cells)
    lost = truth & ~dilate(built, tol_cells)
    union = int(np.count_nonzero(built | truth))
    inter = int(np.count_nonzero(built & truth))
    return MapQuality(
        occupied_cells=int(built.sum()), truth_cells=int(truth.sum()),
        phantom_cells=int(phantom.sum()), lost_cells=int(lost.sum()),
        iou=inter / union if union else 1.0, tol_cells=int(tol_cells),
    )
