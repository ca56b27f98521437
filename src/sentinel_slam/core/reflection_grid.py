"""A recording's evidence per map cell and viewing direction, in fixed-size tiles.

What a reflection-aware map is made from (:mod:`.reflections` classifies it): per cell of the
map grid,

- the plain occupancy counts a Karto / slam_toolbox map is made from, exactly as
  ``sentinel map`` counts them (a *hit* where a valid return ends; *seen* once per hit and once
  per beam that crosses the cell up to half a cell short of its return, a cell this scan hits
  not also passed; *hit scans*, the scans that returned from it);
- per viewing-direction bin (the beam's direction in the map frame), the returns that ended in
  the cell and the beams that passed through it more than `pass_margin_m` before their return
  (a beam grazing the wall it ends on crosses that wall's neighbour cells; the margin keeps
  those crossings out of the directional evidence);
- the returns' summed direction and position within the cell (the surface's normal and where
  in the cell it lies);
- after :meth:`ReflectionGrid.attribute`: the returns (also per direction) and crossings of
  beams that had crossed a specular surface before (their *via* counts), and which surface
  that was.

The grid is a dictionary of square tiles of `tile_cells` cells a side, allocated when a beam
first touches them. Offline every tile a recording touches is kept; online a session can drop
the tiles far from the robot (:meth:`ReflectionGrid.drop_tiles_outside`), which bounds its
memory to the tiles around it. Cells are addressed by integer indices from a fixed frame origin
(``floor((x - x0) / cell_m)``, the arithmetic ``sentinel map`` uses for its grid), so a grid
whose origin is a plain map's origin counts the same cells.

Offline (``sentinel map``, :func:`sentinel_slam.apps.mapping.reflection_map`): every scan's
:meth:`ReflectionGrid.add_returns`, one :meth:`ReflectionGrid.update_lines`, every scan's
:meth:`ReflectionGrid.add_passes`, then rounds of :func:`~.reflections.classify`,
:meth:`ReflectionGrid.clear_via` and every scan's :meth:`ReflectionGrid.attribute`. Online, one
scan at a time and in bounded memory: :meth:`ReflectionGrid.add` per scan (its crossings judged
against the lines of the last :meth:`ReflectionGrid.update_lines`, called every few seconds),
:func:`~.reflections.classify` over a window around the robot now and then, and
:meth:`ReflectionGrid.attribute` of each new scan against that classification;
:meth:`ReflectionGrid.drop_tiles_outside` keeps the tiles near the robot. Every count is a sum
over scans, so the order of the scans changes nothing but which lines a crossing was judged
against.

Direction counts are uint16 and saturate at 65535 (a share computed from two saturated counts is
still bounded by them); the plain counts are int64.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from . import kernels
from .beam_rays import Rays
from .odom_grid import direction_bin

__all__ = ["ReflectionGrid", "Tile", "map_rays"]

_SAT = np.uint16(65535)


def map_rays(ox: np.ndarray, oy: np.ndarray, phi: np.ndarray, r: np.ndarray) -> Rays:
    """A scan's valid beams in the map frame (origins, directions rad, ranges m) as
    :class:`~.beam_rays.Rays` (endpoints computed as ``sentinel map`` computes them)."""
    ox, oy, phi, r = (np.asarray(v, dtype=np.float64) for v in (ox, oy, phi, r))
    c, s = np.cos(phi), np.sin(phi)
    return Rays(np.arange(r.size), ox, oy, phi, r, ox + r * c, oy + r * s, c, s)


@dataclass(eq=False)
class Tile:
    """One tile's counts (cells row-major: index = row * tile_cells + col)."""

    n: int
    bins: int
    hits: np.ndarray = field(init=False)
    seen: np.ndarray = field(init=False)
    hit_scans: np.ndarray = field(init=False)
    hits_b: np.ndarray = field(init=False)
    passes_b: np.ndarray = field(init=False)
    mom: np.ndarray = field(init=False)
    line: np.ndarray = field(init=False)
    via_hits: np.ndarray = field(init=False)
    via_hits_b: np.ndarray = field(init=False)
    via_seen: np.ndarray = field(init=False)
    via_sid: np.ndarray = field(init=False)
    blocked_hits: np.ndarray = field(init=False)
    blocked_seen: np.ndarray = field(init=False)
    blocked_hits_b: np.ndarray | None = field(init=False)
    laser: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        nn = self.n * self.n
        # cells the laser itself passed through: the robot drove there, nothing stands there
        self.laser = np.zeros(nn, bool)
        self.hits = np.zeros(nn, np.int64)
        self.seen = np.zeros(nn, np.int64)
        self.hit_scans = np.zeros(nn, np.int64)
        self.hits_b = np.zeros((nn, self.bins), np.uint16)
        self.passes_b = np.zeros((nn, self.bins), np.uint16)
        # the returns' sums of cos(phi), sin(phi), and of their position (u, v) from the
        # cell's corner: u, v, uu, vv, uv
        self.mom = np.zeros((nn, 7), np.float64)
        # the surface line each cell's returns lie on (from the returns of the cells around
        # it, :meth:`ReflectionGrid.update_lines`): a point (x, y) and a unit normal; NaN none
        self.line = np.full((nn, 4), np.nan)
        self.clear_via()

    def clear_via(self) -> None:
        nn = self.n * self.n
        self.via_hits = np.zeros(nn, np.int64)
        self.via_hits_b = np.zeros((nn, self.bins), np.uint16)
        self.via_seen = np.zeros(nn, np.int64)
        self.via_sid = np.full(nn, -1, np.int32)
        # returns and crossings (seen, a return included, as via_seen) of direct beams that
        # went through opaque structure first (ReflectionGrid.attribute): a reflection's, not
        # evidence of the cell
        self.blocked_hits = np.zeros(nn, np.int32)
        self.blocked_seen = np.zeros(nn, np.int32)
        # per direction: allocated by the first blocked return (an online session has none)
        self.blocked_hits_b = None

    def blocked_b(self) -> np.ndarray:
        """The per-direction blocked returns, allocated on first use."""
        if self.blocked_hits_b is None:
            self.blocked_hits_b = np.zeros((self.n * self.n, self.bins), np.uint16)
        return self.blocked_hits_b

    @property
    def nbytes(self) -> int:
        return sum(a.nbytes for a in (self.hits, self.seen, self.hit_scans, self.hits_b,
                                      self.passes_b, self.mom, self.line, self.via_hits,
                                      self.via_hits_b, self.via_seen, self.via_sid,
                                      self.blocked_hits, self.blocked_seen,
                                      self.blocked_hits_b, self.laser) if a is not None)


def _box_sum(a: np.ndarray, k: int) -> np.ndarray:
    """Sum of `a` (2D) over the (2k+1)^2 square around each cell (zero outside)."""
    p = np.pad(a, ((k + 1, k), (k + 1, k)))
    c = p.cumsum(axis=0).cumsum(axis=1)
    n = 2 * k + 1
    return c[n:, n:] - c[:-n, n:] - c[n:, :-n] + c[:-n, :-n]


def _saturating_add(a: np.ndarray, idx: np.ndarray) -> None:
    """a.flat[idx] += 1 per occurrence, saturating at the dtype's maximum (uint16)."""
    if idx.size == 0:
        return
    u, cnt = np.unique(idx, return_counts=True)
    flat = a.reshape(-1)
    flat[u] = np.minimum(flat[u].astype(np.int64) + cnt, int(_SAT)).astype(a.dtype)


@dataclass(frozen=True, eq=False)
class _Samples:
    """One scan's cells: the returns' cells and the (beam, cell) crossings."""

    hx: np.ndarray           # returns' cell indices
    hy: np.ndarray
    beam: np.ndarray          # crossings: beam, cell, along-beam distance of the first sample
    px: np.ndarray
    py: np.ndarray
    d: np.ndarray


class ReflectionGrid:
    """Per-cell, per-direction hit and pass evidence of a recording (see the module
    docstring). `x0, y0` is the map-frame corner of cell (0, 0); cells may have negative
    indices (tiles are allocated wherever beams go)."""

    def __init__(self, cell_m: float, x0: float = 0.0, y0: float = 0.0, *,
                 direction_bins: int = 36, tile_cells: int = 64,
                 pass_margin_m: float = 0.10) -> None:
        if not cell_m > 0.0:
            raise ValueError("cell size must be positive")
        if not 3 <= direction_bins <= 360:
            raise ValueError("direction bins must be 3..360")
        if tile_cells < 4:
            raise ValueError("tiles must be at least 4 cells a side")
        self.cell_m = float(cell_m)
        self.x0, self.y0 = float(x0), float(y0)
        self.bins = int(direction_bins)
        self.T = int(tile_cells)
        self.pass_margin_m = float(pass_margin_m)
        self.tiles: dict[tuple[int, int], Tile] = {}
        self.scans = 0
        self.via_surfaces: tuple = ()
        # per tile, (cells, bins) bool: opaque to beams of that direction (clear_via)
        self._opaque: dict[tuple[int, int], np.ndarray] = {}

    @classmethod
    def from_params(cls, cell_m: float, x0: float, y0: float, p) -> ReflectionGrid:
        """From a `detection.reflections` parameter block."""
        return cls(cell_m, x0, y0, direction_bins=p.direction_bins, tile_cells=p.tile_cells,
                   pass_margin_m=p.pass_margin_m)

    # -- addressing ----------------------------------------------------------------------------
    def cell_of(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Integer cell indices of map points (m)."""
        return (np.floor((x - self.x0) / self.cell_m).astype(np.int64),
                np.floor((y - self.y0) / self.cell_m).astype(np.int64))

    def _tile(self, key: tuple[int, int]) -> Tile:
        t = self.tiles.get(key)
        if t is None:
            t = self.tiles[key] = Tile(self.T, self.bins)
        return t

    def _by_tile(self, ix: np.ndarray, iy: np.ndarray, create: bool = True):
        """Yield (tile, positions into ix, local flat indices) per tile the cells touch."""
        if ix.size == 0:
            return
        tx, ty = ix // self.T, iy // self.T
        loc = (iy - ty * self.T) * self.T + (ix - tx * self.T)
        key = (tx - tx.min()) * (ty.max() - ty.min() + 1) + (ty - ty.min())
        order = np.argsort(key, kind="stable")
        ks = key[order]
        starts = np.flatnonzero(np.r_[True, ks[1:] != ks[:-1]])
        ends = np.r_[starts[1:], ks.size]
        for a, b in zip(starts, ends, strict=True):
            pos = order[a:b]
            k = (int(tx[pos[0]]), int(ty[pos[0]]))
            tile = self._tile(k) if create else self.tiles.get(k)
            if tile is not None:
                yield tile, pos, loc[pos]

    def extent(self) -> tuple[int, int, int, int] | None:
        """(ix_min, iy_min, nx, ny) of the cells covered by allocated tiles, or None."""
        if not self.tiles:
            return None
        tx = np.array([k[0] for k in self.tiles])
        ty = np.array([k[1] for k in self.tiles])
        return (int(tx.min()) * self.T, int(ty.min()) * self.T,
                int(tx.max() - tx.min() + 1) * self.T, int(ty.max() - ty.min() + 1) * self.T)

    @property
    def nbytes(self) -> int:
        """Memory held by the tiles."""
        return sum(t.nbytes for t in self.tiles.values())

    def drop_tiles_outside(self, x: float, y: float, radius_m: float) -> int:
        """Forget the tiles whose centre is farther than `radius_m` from (x, y) (an online
        session's bound on memory); returns how many were dropped."""
        side = self.T * self.cell_m
        drop = [k for k in self.tiles
                if math.hypot(self.x0 + (k[0] + 0.5) * side - x,
                              self.y0 + (k[1] + 0.5) * side - y) > radius_m]
        for k in drop:
            del self.tiles[k]
        return len(drop)

    # -- accumulation --------------------------------------------------------------------------
    def _samples(self, rays: Rays, keep_hit_cells: bool = False) -> _Samples:
        """The returns' cells and the unique (beam, cell) crossings of one scan, sampled every
        half cell up to half a cell short of each return as ``sentinel map`` samples them,
        without the cells this scan returned from (with them: `keep_hit_cells`)."""
        res = self.cell_m
        hx, hy = self.cell_of(rays.ex, rays.ey)
        r = rays.r
        k = np.maximum(np.floor((r - 0.5 * res) / (0.5 * res)).astype(np.int64), 0)
        beam = np.repeat(np.arange(r.size), k)
        step = np.arange(beam.size) - np.repeat(np.cumsum(k) - k, k)
        d = (step + 0.5) * 0.5 * res
        c, s = np.cos(rays.phi), np.sin(rays.phi)
        px, py = self.cell_of(rays.ox[beam] + d * c[beam], rays.oy[beam] + d * s[beam])
        if beam.size:
            # unique (beam, cell), keeping the first sample: samples are beam-major in order
            # of d, so the first occurrence of a (beam, cell) pair is its nearest sample
            span_x = int(px.max() - px.min() + 1)
            span_y = int(py.max() - py.min() + 1)
            cell = (py - py.min()) * span_x + (px - px.min())
            key = beam.astype(np.int64) * (span_x * span_y) + cell
            _, first = np.unique(key, return_index=True)
            beam, px, py, d = beam[first], px[first], py[first], d[first]
            if not keep_hit_cells:
                hit_key = np.unique(hy * (1 << 31) + hx)
                keep = ~np.isin(py * (1 << 31) + px, hit_key)
                beam, px, py, d = beam[keep], px[keep], py[keep], d[keep]
        return _Samples(hx, hy, beam, px, py, d)

    def add(self, rays: Rays) -> None:
        """Add one scan's valid beams (map frame): :meth:`add_returns` then
        :meth:`add_passes` (an online session's one call per scan)."""
        self.add_returns(rays)
        self.add_passes(rays)

    def add_returns(self, rays: Rays) -> None:
        """Add one scan's returns: hits, hit scans, direction and position of the returns, and
        the cells the laser was in."""
        self.scans += 1
        if rays.r.size == 0:
            return
        lx, ly = self.cell_of(rays.ox, rays.oy)
        for tile, _, loc in self._by_tile(lx, ly):
            tile.laser[loc] = True
        hx, hy = self.cell_of(rays.ex, rays.ey)
        hbin = direction_bin(rays.phi, self.bins)
        u = rays.ex - (self.x0 + hx * self.cell_m)
        v = rays.ey - (self.y0 + hy * self.cell_m)
        cphi, sphi = np.cos(rays.phi), np.sin(rays.phi)
        k = kernels.compiled()
        if k is not None:
            w = np.vstack([cphi, sphi, u, v, u * u, v * v, u * v])
            order, tx, ty, starts = k.refl_bucket(hx // self.T, hy // self.T, hx.size)
            for m in range(tx.size):
                t = self._tile((int(tx[m]), int(ty[m])))
                k.refl_returns(t.hits, t.seen, t.hit_scans, t.hits_b, t.mom, self.T, tx[m],
                               ty[m], order, starts[m], starts[m + 1], hx, hy, hbin, w)
            return
        for tile, pos, loc in self._by_tile(hx, hy):
            np.add.at(tile.hits, loc, 1)
            np.add.at(tile.seen, loc, 1)
            tile.hit_scans[np.unique(loc)] += 1
            _saturating_add(tile.hits_b, loc * self.bins + hbin[pos])
            uu, vv = u[pos], v[pos]
            for j, w in enumerate((cphi[pos], sphi[pos], uu, vv, uu * uu, vv * vv, uu * vv)):
                np.add.at(tile.mom[:, j], loc, w)

    def add_passes(self, rays: Rays) -> None:
        """Add one scan's crossings: the plain *seen* counts of every crossed cell, and the
        direction counts of the crossings that went through a surface (:meth:`_through`).

        Offline, call it for every scan after :meth:`add_returns` was called for every scan:
        the surfaces' lines are then those of the whole recording, whatever the order."""
        if rays.r.size == 0:
            return
        k = kernels.compiled()
        if k is not None:
            self._add_passes_compiled(k, rays)
            return
        sm = self._samples(rays)
        if not sm.beam.size:
            return
        pbin = direction_bin(rays.phi, self.bins)[sm.beam]
        for tile, pos, loc in self._by_tile(sm.px, sm.py):
            np.add.at(tile.seen, loc, 1)
            f = self._through(tile, loc, rays, sm, pos)
            _saturating_add(tile.passes_b, loc[f] * self.bins + pbin[pos[f]])

    def _add_passes_compiled(self, k, rays: Rays) -> None:
        """:meth:`add_passes` in the compiled kernels (:mod:`.kernels_reflection_grid`): the
        same crossings, judged by the same expressions."""
        res = self.cell_m
        hx, hy = self.cell_of(rays.ex, rays.ey)
        c, s = np.cos(rays.phi), np.sin(rays.phi)
        n_max = int(np.maximum(np.floor((rays.r - 0.5 * res) / (0.5 * res)), 0).sum())
        buf = self.__dict__.get("_crossing_buf")
        if buf is None or buf.shape[1] < n_max:
            # kept between scans: a scan's samples are ~100k, allocating them is a third of
            # the work
            buf = self._crossing_buf = np.empty((5, max(n_max, 1 << 16)), np.int64)
        beam, px, py, ptx, pty = buf
        n = k.refl_crossings(rays.ox, rays.oy, rays.r, c, s, self.x0, self.y0, res, self.T,
                             hx, hy, beam, px, py, ptx, pty)
        if n == 0:
            return
        order, tx, ty, starts = k.refl_bucket(ptx, pty, n)
        pbin = direction_bin(rays.phi, self.bins)
        for m in range(tx.size):
            tile = self._tile((int(tx[m]), int(ty[m])))
            k.refl_apply(tile.seen, tile.passes_b, tile.line, self.T, tx[m], ty[m], order,
                         starts[m], starts[m + 1], beam, px, py, rays.ox, rays.oy, rays.ex,
                         rays.ey, c, s, pbin, self.x0, self.y0, res, self.pass_margin_m)

    def _through(self, tile: Tile, loc: np.ndarray, rays: Rays, sm: _Samples,
                 pos: np.ndarray) -> np.ndarray:
        """Which crossings (`pos` into the samples, `loc` their cells in `tile`) went through
        the surface the cell lies on: the cell has a surface line (:meth:`update_lines`), the
        beam starts on one side of it and returns from the other, more than `pass_margin_m`
        behind it, and meets it within a cell of this cell's centre (a beam crossing a cell
        in front of a surface, or meeting its line beyond the surface's end, did not go
        through it). A beam grazing a wall
        drawn a few cells thick (pose error), or cutting a corner's cells on its way to the
        next wall, ends on or near that wall's line; a beam through a pane, or folded by a
        mirror, ends well behind it."""
        ln = tile.line[loc]
        b = sm.beam[pos]
        with np.errstate(invalid="ignore"):
            s_o = (rays.ox[b] - ln[:, 0]) * ln[:, 2] + (rays.oy[b] - ln[:, 1]) * ln[:, 3]
            s_e = (rays.ex[b] - ln[:, 0]) * ln[:, 2] + (rays.ey[b] - ln[:, 1]) * ln[:, 3]
            # where the beam meets the line: within a cell of this cell's centre (a beam
            # crossing the line beyond the surface's end and passing this cell in front of it
            # did not go through it)
            c, s = np.cos(rays.phi[b]), np.sin(rays.phi[b])
            t = -s_o / (c * ln[:, 2] + s * ln[:, 3])
            qx = rays.ox[b] + t * c - (self.x0 + (sm.px[pos] + 0.5) * self.cell_m)
            qy = rays.oy[b] + t * s - (self.y0 + (sm.py[pos] + 0.5) * self.cell_m)
            near = qx * qx + qy * qy <= self.cell_m * self.cell_m
            # the beam starts on one side of the line and returns from the other
            return (s_o * s_e < 0.0) & (np.abs(s_e) > self.pass_margin_m) & near

    def update_lines(self, radius_cells: int = 2, min_hits: int = 3,
                     narrow_resultant: float = 0.9, agree_rad: float = 0.5236) -> None:
        """Fit each cell's surface line. A cell whose returns came from a narrow spread of
        directions (the mean resultant length of their directions at least
        `narrow_resultant`, and at least `min_hits` of them, their mean direction within
        `agree_rad` of the normal of the line the cells around draw: a pane or a mirror seen
        near its normal) lies on the line through their mean position across their mean
        direction.
        Any other cell with returns lies on the line through the returns of the cells within
        `radius_cells` (a square), across their principal direction, where those hold at
        least `min_hits`: a few stray returns in front of a wall (pose error, noise) then lie
        on the wall's line, not on one of their own."""
        window = self.extent()
        if window is None:
            return
        ix0, iy0, nx, ny = window
        res = self.cell_m
        h = self.dense("hits", window).astype(np.float64)
        m = self.dense("mom", window)
        cx = (np.arange(nx) * res)[None, :]
        cy = (np.arange(ny) * res)[:, None]
        su, sv, suu, svv, suv = (m[..., j] for j in range(2, 7))
        sums = [h, h * cx + su, h * cy + sv, h * cx * cx + 2 * cx * su + suu,
                h * cy * cy + 2 * cy * sv + svv, h * cx * cy + cx * sv + cy * su + suv]
        k = int(radius_cells)
        box = [_box_sum(a, k) for a in sums]
        n = box[0]
        with np.errstate(invalid="ignore", divide="ignore"):
            mx, my = box[1] / n, box[2] / n
            vxx = box[3] / n - mx * mx
            vyy = box[4] / n - my * my
            vxy = box[5] / n - mx * my
            along = 0.5 * np.arctan2(2.0 * vxy, vxx - vyy)
            lx, ly = -np.sin(along), np.cos(along)
            rlen = np.hypot(m[..., 0], m[..., 1])
            # narrow, and about the normal of the line the cells around it draw: a wall seen
            # from one side only, obliquely, returns a narrow spread too, but off its normal
            agree = np.abs(m[..., 0] * lx + m[..., 1] * ly) >= np.cos(agree_rad) * rlen
            narrow = (h >= min_hits) & (rlen >= narrow_resultant * h) \
                & (agree | ~(n >= min_hits))
            mx = np.where(narrow, cx + su / h, mx)
            my = np.where(narrow, cy + sv / h, my)
            lx = np.where(narrow, m[..., 0] / rlen, lx)
            ly = np.where(narrow, m[..., 1] / rlen, ly)
        ok = (narrow | (n >= min_hits)) & (h > 0)
        line = np.full((ny, nx, 4), np.nan)
        line[..., 0] = np.where(ok, self.x0 + ix0 * res + mx, np.nan)
        line[..., 1] = np.where(ok, self.y0 + iy0 * res + my, np.nan)
        line[..., 2] = np.where(ok, lx, np.nan)
        line[..., 3] = np.where(ok, ly, np.nan)
        T = self.T
        for (tx, ty), t in self.tiles.items():
            cxo, cyo = tx * T - ix0, ty * T - iy0
            t.line[:] = line[cyo:cyo + T, cxo:cxo + T].reshape(T * T, 4)

    def clear_via(self, surfaces: tuple = (), min_hits: int = 0) -> None:
        """Forget every tile's via counts before a new attribution pass against `surfaces`
        (the :class:`~.reflections.Surface` tuple whose ids the via counts will hold: the next
        classification renumbers its surfaces, and reads these to know which old surface a
        via count names).

        With `min_hits` > 0, also note where structure is opaque, per cell and direction bin,
        for the attribution to come: a cell whose direct returns of that direction number at
        least `min_hits` and at least its crossings through its line of that direction (a
        wall returns the beams that travel into it), but for a surface's cells the directions
        that travel into its front (a pane returns up to most of its near-normal beams and
        lets the rest through; from its back a face can be as opaque as any wall: a foil box's
        far face, imaged onto its near one from inside, is no pane seen through the near
        one)."""
        self.via_surfaces = tuple(surfaces)
        self._opaque = {}
        if min_hits > 0:
            T = self.T
            theta = (np.arange(self.bins) + 0.5) * (2.0 * math.pi / self.bins)
            front: dict[tuple[int, int], list[tuple[int, np.ndarray]]] = {}
            for s in surfaces:
                into = np.cos(theta - s.normal_rad) > 0.0
                for ix, iy in np.asarray(s.cells).tolist():
                    key = (ix // T, iy // T)
                    front.setdefault(key, []).append(((iy - key[1] * T) * T
                                                      + (ix - key[0] * T), into))
            for key, t in self.tiles.items():
                direct = t.hits_b.astype(np.int64) - t.via_hits_b
                op = (direct >= min_hits) & (direct >= t.passes_b)
                for loc, into in front.get(key, ()):
                    op[loc, into] = False
                if op.any():
                    self._opaque[key] = op
        for t in self.tiles.values():
            t.clear_via()

    def attribute(self, rays: Rays, first_crossing) -> np.ndarray:
        """Count one scan's beams that crossed a specular surface before their return.

        `first_crossing(rays, margin_m)` gives per beam the surface it went through first and
        the distance along the beam where it met it (-1 and inf: none;
        :meth:`~.reflections.ReflectionMap.first_crossing`, called with `pass_margin_m`). A
        beam through a surface is *via* that surface: its return and every cell it crosses
        beyond the surface count in the via counts, with the surface's id. Returns the
        surface id per beam (-1 for a direct beam)."""
        out = np.full(rays.r.size, -1, np.int64)
        if rays.r.size == 0:
            return out
        sid, d_cross = first_crossing(rays, self.pass_margin_m)
        out[:] = sid
        via = out >= 0
        if not np.any(via) and not self._opaque:
            return out
        if self._opaque:
            # a wall this scan returned from stops its other beams all the same
            self._add_blocked(rays, self._samples(rays, keep_hit_cells=True),
                              np.where(via, d_cross, 0.0))
        if not np.any(via):
            return out
        sm = self._samples(rays)
        if sm.beam.size:
            beyond = sm.d > d_cross[sm.beam]
            self._add_via(sm.px[beyond], sm.py[beyond], out[sm.beam[beyond]], hit=False)
        hx, hy = self.cell_of(rays.ex[via], rays.ey[via])
        self._add_via(hx, hy, out[via], hit=True,
                      bins=direction_bin(rays.phi[via], self.bins))
        return out

    def _add_blocked(self, rays: Rays, sm: _Samples, after_m: np.ndarray) -> None:
        """Count the beams that went through opaque structure (:meth:`clear_via`) more than
        `after_m` along them (per beam: 0, or where it went through a surface) and before
        their return: through a cell's line, from one side to the other, their return more
        than `pass_margin_m` behind it (:meth:`_through`), where the cell returns beams of
        their direction. Glass and mirrors aside, nothing returns from behind a wall along a
        beam the wall stops, and a beam through a pane is stopped by the wall behind it as
        any other: such a return is a reflection's (a pane's grazing image drawn beyond the
        room's wall, multipath). Their returns and the cells they crossed beyond the wall go
        to the blocked counts."""
        n = rays.r.size
        if sm.beam.size == 0:
            return
        d_block = np.full(n, np.inf)
        pbin = direction_bin(rays.phi, self.bins)[sm.beam]
        for key, op in self._opaque.items():
            tx, ty = key
            ix0, iy0 = tx * self.T, ty * self.T
            inside = ((sm.px >= ix0) & (sm.px < ix0 + self.T) & (sm.py >= iy0)
                      & (sm.py < iy0 + self.T))
            pos = np.flatnonzero(inside & (sm.d > after_m[sm.beam]))
            if pos.size == 0:
                continue
            loc = (sm.py[pos] - iy0) * self.T + (sm.px[pos] - ix0)
            hit = op[loc, pbin[pos]]
            pos, loc = pos[hit], loc[hit]
            if pos.size == 0:
                continue
            f = self._through(self.tiles[key], loc, rays, sm, pos)
            np.minimum.at(d_block, sm.beam[pos[f]], sm.d[pos[f]])
        blocked = np.isfinite(d_block)
        if not blocked.any():
            return
        beyond = blocked[sm.beam] & (sm.d > d_block[sm.beam])
        for tile, _, loc in self._by_tile(sm.px[beyond], sm.py[beyond], create=False):
            np.add.at(tile.blocked_seen, loc, 1)
        hx, hy = self.cell_of(rays.ex[blocked], rays.ey[blocked])
        hbin = direction_bin(rays.phi[blocked], self.bins)
        for tile, pos, loc in self._by_tile(hx, hy, create=False):
            np.add.at(tile.blocked_hits, loc, 1)
            np.add.at(tile.blocked_seen, loc, 1)
            _saturating_add(tile.blocked_b(), loc * self.bins + hbin[pos])

    def _add_via(self, ix: np.ndarray, iy: np.ndarray, sid: np.ndarray, hit: bool,
                 bins: np.ndarray | None = None) -> None:
        for tile, pos, loc in self._by_tile(ix, iy, create=False):
            np.add.at(tile.via_seen, loc, 1)
            tile.via_sid[loc] = sid[pos].astype(np.int32)
            if hit:
                np.add.at(tile.via_hits, loc, 1)
                _saturating_add(tile.via_hits_b, loc * self.bins + bins[pos])

    # -- reading -------------------------------------------------------------------------------
    def dense(self, name: str, window: tuple[int, int, int, int] | None = None) -> np.ndarray:
        """One count as a dense array (ny, nx[, bins]) over `window` = (ix0, iy0, nx, ny)
        (default: :meth:`extent`); cells of tiles not allocated are 0 (-1 for `via_sid`)."""
        window = window if window is not None else self.extent()
        if window is None:
            raise ValueError("the grid is empty")
        ix0, iy0, nx, ny = window
        proto = Tile(4, self.bins).blocked_b() if name == "blocked_hits_b" \
            else getattr(Tile(4, self.bins), name)
        shape = (ny, nx, *proto.shape[1:])
        out = np.full(shape, -1 if name == "via_sid" else 0, dtype=proto.dtype)
        T = self.T
        for (tx, ty), t in self.tiles.items():
            cx, cy = tx * T - ix0, ty * T - iy0
            x_a, x_b = max(cx, 0), min(cx + T, nx)
            y_a, y_b = max(cy, 0), min(cy + T, ny)
            if x_a >= x_b or y_a >= y_b:
                continue
            a = getattr(t, name)
            if a is None:               # not allocated: zero
                continue
            a = a.reshape((T, T, *proto.shape[1:]))
            out[y_a:y_b, x_a:x_b] = a[y_a - cy:y_b - cy, x_a - cx:x_b - cx]
        return out
