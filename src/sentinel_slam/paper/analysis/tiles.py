"""Tile assignment: each verdict goes to the tile holding the robot at its time.

Scans take the ground-truth pose at the scan stamp (simulation) or the pose topic interpolated
at the stamp (recorded bags). Watchdog ticks have no scan but the robot keeps moving, so they
take the pose interpolated at the tick's time; a tick outside the pose record's time span (or
a pose outside every tile) gets tile "" and is left out of the per-tile numbers.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

__all__ = ["FAILURE_ZONE", "PAPER_TILES", "TileMap", "interpolate_xy"]

PAPER_TILES: tuple[str, ...] = tuple(f"T{i}" for i in range(1, 11))
FAILURE_ZONE: tuple[str, ...] = ("T4", "T5", "T6", "T7", "T8")


@dataclass(frozen=True, eq=False)
class TileMap:
    """Named polygons in the world (map) frame, metres. The first tile containing a point wins."""

    names: tuple[str, ...]
    polygons: tuple[np.ndarray, ...]  # each (K, 2), K >= 3, vertices in order

    def __post_init__(self) -> None:
        if len(self.names) != len(self.polygons):
            raise ValueError("one polygon per tile name")
        polys = tuple(np.asarray(p, dtype=np.float64).reshape(-1, 2) for p in self.polygons)
        for name, p in zip(self.names, polys, strict=True):
            if p.shape[0] < 3:
                raise ValueError(f"tile {name} needs at least 3 vertices")
        object.__setattr__(self, "polygons", polys)

    @classmethod
    def from_mapping(cls, tiles: Mapping[str, Sequence[Sequence[float]]]) -> TileMap:
        return cls(tuple(tiles), tuple(np.asarray(p, np.float64) for p in tiles.values()))

    @classmethod
    def from_rects(cls, rects: Mapping[str, tuple[float, float, float, float]]) -> TileMap:
        """Axis-aligned rectangles given as (x0, y0, x1, y1)."""
        polys = {
            n: [(x0, y0), (x1, y0), (x1, y1), (x0, y1)] for n, (x0, y0, x1, y1) in rects.items()
        }
        return cls.from_mapping(polys)

    def centroid(self, name: str) -> tuple[float, float]:
        """Vertex mean of a tile (good enough for labels on convex cells)."""
        p = self.polygons[self.names.index(name)]
        return float(p[:, 0].mean()), float(p[:, 1].mean())

    def assign(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Tile name for each point (vectorised even-odd ray casting); "" outside every tile.

        Points exactly on a shared edge go to the tile whose half-open edge test includes them,
        so adjacent rectangles never both claim (or both drop) a boundary point.
        """
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        width = max((len(n) for n in self.names), default=1)
        out = np.full(x.shape, "", dtype=f"<U{width}")
        free = np.isfinite(x) & np.isfinite(y)
        for name, poly in zip(self.names, self.polygons, strict=True):
            inside = _inside(poly, x, y) & free
            out[inside] = name
            free &= ~inside
        return out


def _inside(poly: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    inside = np.zeros(x.shape, dtype=bool)
    xs, ys = poly[:, 0], poly[:, 1]
    xj, yj = np.roll(xs, 1), np.roll(ys, 1)
    for xi, yi, xk, yk in zip(xs, ys, xj, yj, strict=True):
        crosses = (yi > y) != (yk > y)
        with np.errstate(divide="ignore", invalid="ignore"):
            x_at = (xk - xi) * (y - yi) / (yk - yi) + xi
        inside ^= crosses & (x < x_at)
    return inside


def interpolate_xy(
    t_ns: np.ndarray, pose_t_ns: np.ndarray, pose_x: np.ndarray, pose_y: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Linear interpolation of a pose track (sorted stamps) at `t_ns`; NaN outside its span."""
    t = np.asarray(t_ns, dtype=np.int64)
    pt = np.asarray(pose_t_ns, dtype=np.int64)
    if pt.size == 0:
        nan = np.full(t.shape, np.nan)
        return nan, nan.copy()
    # Interpolate in float seconds relative to the first pose: int64 ns would lose nothing, but
    # np.interp works in float64 and ns since the epoch (1.7e18) would lose sub-microsecond bits.
    t0 = pt[0]
    tf = (t - t0) * 1e-9
    ptf = (pt - t0) * 1e-9
    x = np.interp(tf, ptf, np.asarray(pose_x, np.float64))
    y = np.interp(tf, ptf, np.asarray(pose_y, np.float64))
    outside = (t < pt[0]) | (t > pt[-1])
    x[outside] = np.nan
    y[outside] = np.nan
    return x, y
