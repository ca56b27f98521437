"""The robot's own evidence in the odom frame: one angle-binned hit / pass grid per stream.

The map-less detectors (:mod:`.detectors.evidence` for see-through surfaces,
:mod:`.detectors.mirror` for mirror ghosts) read the same evidence: per 5 cm cell and per
viewing-direction bin, how many returns ended there and how many beams passed through it over
a rolling time window, and the returns' mean direction. The odometry is locally consistent, so
evidence a few seconds old is still in the right cell, and older evidence is forgotten before
drift could turn it into false alarms. Memory is bounded: a square window of `size_m` around
the laser, re-centred (rebuilt from the retained scans) when the laser leaves its middle.

The grid keeps counts only. What makes a direction bin a *surface* (at least `min_hits`
returns, and returns at least `hit_share` of what that bin saw of the cell) is decided when a
beam is tested, so detectors that need different confidence (the evidence test two returns,
the mirror test one, its symmetry check supplying the rest) share one grid, updated once per
scan, and one sampling pass over the scan's beams (:class:`OdomEvidence`).

The per-scan work (adding and forgetting a scan's returns and pass-throughs, sampling every
beam every cell length) runs in compiled kernels when numba is available (see
:mod:`.kernels`); the numpy path gives the same counts and flags.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import kernels
from .beam_rays import Rays, beam_rays

__all__ = ["Crossings", "OdomEvidence", "OdomGrid", "ScanEvidence", "crossings", "direction_bin",
           "narrow_bits", "near_bits", "through_extent"]


def direction_bin(phi: np.ndarray, n_bins: int) -> np.ndarray:
    """Viewing-direction bin of beam directions `phi` (rad), 0..n_bins-1."""
    b = np.floor(np.mod(phi, 2.0 * math.pi) * (n_bins / (2.0 * math.pi))).astype(np.int64)
    return np.minimum(b, n_bins - 1)


def near_bits(bins: np.ndarray, n_bins: int) -> np.ndarray:
    """Bit mask of each bin and its two neighbours (circular), as uint64."""
    b = bins.astype(np.uint64)
    nb = np.uint64(n_bins)
    one = np.uint64(1)
    return (one << b) | (one << ((b + one) % nb)) | (one << ((b + nb - one) % nb))


def _rotl(m: np.ndarray, n_bins: int) -> np.ndarray:
    nb, one = np.uint64(n_bins), np.uint64(1)
    return ((m << one) | (m >> (nb - one))) & np.uint64((1 << n_bins) - 1)


def _dilate(m: np.ndarray, n_bins: int) -> np.ndarray:
    """Bit masks widened by one bin either side (circular)."""
    nb, one = np.uint64(n_bins), np.uint64(1)
    full = np.uint64((1 << n_bins) - 1)
    return m | _rotl(m, n_bins) | (((m >> one) | (m << (nb - one))) & full)


_POP8 = np.array([bin(i).count("1") for i in range(256)], dtype=np.int64)


def _popcount(m: np.ndarray) -> np.ndarray:
    """Set bits of each uint64 (byte lookup)."""
    b = np.ascontiguousarray(m, dtype=np.uint64).view(np.uint8).reshape(-1, 8)
    return _POP8[b].sum(axis=1).reshape(np.shape(m))


def narrow_bits(m: np.ndarray, n_bins: int) -> np.ndarray:
    """True where surface-bin masks `m` are one bin or two adjacent ones (a narrow band)."""
    pc = _popcount(m)
    return (pc == 1) | ((pc == 2) & ((m & _rotl(m, n_bins)) != 0))


# a window entry's empty parts (never written: the kernels and np.add.at only read them)
_NO_CELLS = np.zeros(0, np.int64)
_NO_MOMENTS = np.zeros((0, 6))
_NO_DIRS = np.zeros(0, np.float32)


class OdomGrid:
    """Rolling odom-frame evidence counts: per cell and viewing-direction bin, returns and
    pass-throughs, and the returns' mean direction, over the last `window_s` (see the module
    docstring). Pass-throughs are counted only on cells with returns (the only ones a test
    reads), which keeps the update sparse.

    Cells are addressed by global integer coordinates (floor(x / cell_m)); the dense arrays
    cover `size_m` around the laser."""

    def __init__(self, cell_m: float, size_m: float, n_bins: int, window_s: float,
                 hit_share: float = 0.5) -> None:
        if not 3 <= n_bins <= 64:
            raise ValueError("direction bins must be 3..64")
        self.cell_m = float(cell_m)
        self.n = max(4, math.ceil(size_m / cell_m))
        self.n_bins = int(n_bins)
        self.window_ns = int(window_s * 1e9)
        self.hit_share = float(hit_share)
        self._bitval = np.uint64(1) << np.arange(self.n_bins, dtype=np.uint64)
        self.reset()

    def reset(self) -> None:
        """Forget everything. The arrays (tens of MB at the defaults) are allocated on the
        first scan with a pose, so a stream without odometry never pays for them."""
        if getattr(self, "hits", None) is not None and self.hits.size:
            for a in (self.hits, self.passes, self.dir_c, self.dir_s, self.any_mask, self.occ,
                      self.mom):
                a.fill(0)
        else:
            self._allocate(0)
        self.origin: tuple[int, int] | None = None       # global cell of local (0, 0)
        self._scans: deque[dict[str, Any]] = deque()
        self._last_ns: int | None = None

    def _allocate(self, nn: int) -> None:
        self.hits = np.zeros((nn, self.n_bins), dtype=np.uint16)
        self.passes = np.zeros((nn, self.n_bins), dtype=np.uint16)
        self.dir_c = np.zeros(nn, dtype=np.float32)
        self.dir_s = np.zeros(nn, dtype=np.float32)
        self.any_mask = np.zeros(nn, dtype=np.uint64)    # bins with >= 1 return
        # any_mask != 0 in a byte per cell: what the sampling tests at every step, in an
        # array an eighth of any_mask's size (a 24 m window: 230 kB, in a core's L2 cache)
        self.occ = np.zeros(nn, dtype=np.uint8)
        # the returns' moments in the cell's own coordinates (from its lower-left corner):
        # count, sum u, sum v, sum u^2, sum v^2, sum u v: where in the cell the surface is
        self.mom = np.zeros((nn, 6), dtype=np.float64)

    # -- addressing ----------------------------------------------------------------------------
    def cells(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Global integer cell coordinates of points (m)."""
        inv = 1.0 / self.cell_m
        return (np.floor(x * inv).astype(np.int64), np.floor(y * inv).astype(np.int64))

    def local(self, gx: np.ndarray, gy: np.ndarray) -> np.ndarray:
        """Flat local index of global cells, -1 outside the window."""
        if self.origin is None:
            return np.full(np.shape(gx), -1, dtype=np.int64)
        lx = gx - self.origin[0]
        ly = gy - self.origin[1]
        inside = (lx >= 0) & (lx < self.n) & (ly >= 0) & (ly < self.n)
        return np.where(inside, ly * self.n + lx, -1)

    def any_near(self, gx: np.ndarray, gy: np.ndarray, reach: int) -> np.ndarray:
        """Whether any cell within `reach` cells (a square) of global cells (gx, gy) has a
        return."""
        seen = np.zeros(np.shape(gx), dtype=bool)
        if self.origin is None or not seen.size:
            return seen
        k = kernels.compiled()
        if k is not None:
            k.odom_any_near(self.occ, self.origin[0], self.origin[1], self.n, gx, gy,
                            int(reach), seen)
            return seen
        for ddx in range(-reach, reach + 1):
            for ddy in range(-reach, reach + 1):
                loc = self.local(gx + ddx, gy + ddy)
                ok = loc >= 0
                seen[ok] |= self.occ[loc[ok]] != 0
        return seen

    # -- window --------------------------------------------------------------------------------
    def advance(self, stamp_ns: int, x: float, y: float) -> None:
        """Forget evidence older than the window; re-centre on the laser at (x, y) when it
        has left the middle half of the window. Time going backwards starts afresh (the
        order of the evidence is lost)."""
        if not self.hits.size:
            self._allocate(self.n * self.n)
        if self._last_ns is not None and stamp_ns < self._last_ns:
            self.reset()
        self._last_ns = stamp_ns
        while self._scans and self._scans[0]["stamp_ns"] < stamp_ns - self.window_ns:
            self._apply(self._scans.popleft(), -1)
        gx, gy = (int(v[0]) for v in self.cells(np.array([x]), np.array([y])))
        half = self.n // 2
        if self.origin is None:
            self.origin = (gx - half, gy - half)
            return
        cx, cy = self.origin[0] + half, self.origin[1] + half
        if abs(gx - cx) > self.n // 4 or abs(gy - cy) > self.n // 4:
            kept = list(self._scans)
            self.reset()
            self._last_ns = stamp_ns
            self.origin = (gx - half, gy - half)
            for e in kept:
                self._apply(e, +1)
                self._scans.append(e)

    def add_returns(self, stamp_ns: int, x: np.ndarray, y: np.ndarray, phi: np.ndarray,
                    cos_sin: tuple[np.ndarray, np.ndarray] | None = None,
                    bins: np.ndarray | None = None) -> dict[str, Any]:
        """Add one scan's returns (endpoints, beam directions; their cos and sin, direction
        bins when known); returns its window entry."""
        gx, gy = self.cells(x, y)
        u, v = x - gx * self.cell_m, y - gy * self.cell_m
        c, s = (np.cos(phi), np.sin(phi)) if cos_sin is None else cos_sin
        e = {"stamp_ns": int(stamp_ns), "gx": gx, "gy": gy,
             "m": np.column_stack([np.ones_like(u), u, v, u * u, v * v, u * v]),
             "bin": direction_bin(phi, self.n_bins) if bins is None else bins,
             "c": c.astype(np.float32), "s": s.astype(np.float32),
             "px": np.zeros(0, np.int64), "py": np.zeros(0, np.int64),
             "pbin": np.zeros(0, np.int64)}
        self._apply(e, +1)
        self._scans.append(e)
        return e

    def record_returns(self, stamp_ns: int, gx: np.ndarray, gy: np.ndarray, m: np.ndarray,
                       bins: np.ndarray, c: np.ndarray, s: np.ndarray) -> dict[str, Any]:
        """The window entry of a scan whose returns a kernel has already added (global
        cells, moments, direction bins, float32 cos / sin: :meth:`add_returns`' arrays)."""
        e = {"stamp_ns": int(stamp_ns), "gx": gx, "gy": gy, "m": m, "bin": bins, "c": c,
             "s": s, "px": _NO_CELLS, "py": _NO_CELLS, "pbin": _NO_CELLS}
        self._scans.append(e)
        return e

    def add_passes(self, entry: dict[str, Any], gx: np.ndarray, gy: np.ndarray,
                   bins: np.ndarray) -> None:
        """Record a scan's pass-throughs of cells with returns (global cells, direction
        bins) with that scan's window entry."""
        e = {"gx": _NO_CELLS, "gy": _NO_CELLS, "m": _NO_MOMENTS, "bin": _NO_CELLS,
             "c": _NO_DIRS, "s": _NO_DIRS, "px": gx, "py": gy, "pbin": bins}
        self._apply(e, +1)
        entry["px"], entry["py"], entry["pbin"] = gx, gy, bins

    def _apply(self, e: dict[str, Any], sign: int) -> None:
        k = kernels.compiled()
        if k is not None:
            k.odom_apply(self.hits, self.passes, self.dir_c, self.dir_s, self.any_mask, self.occ,
                         self.mom, self.origin[0], self.origin[1], self.n, e["gx"], e["gy"],
                         e["bin"], e["c"], e["s"], e["m"], e["px"], e["py"], e["pbin"], sign)
            return
        loc = self.local(e["gx"], e["gy"])
        ok = loc >= 0
        cell = loc[ok]
        if cell.size:
            b = e["bin"][ok]
            (np.add if sign > 0 else np.subtract).at(self.hits, (cell, b), 1)
            np.add.at(self.dir_c, cell, sign * e["c"][ok])
            np.add.at(self.dir_s, cell, sign * e["s"][ok])
            mom = sign * e["m"][ok]
            for j in range(6):
                np.add.at(self.mom[:, j], cell, mom[:, j])
            if sign > 0:
                np.bitwise_or.at(self.any_mask, cell, self._bitval[b])
                self.occ[cell] = 1
            else:
                cells = np.unique(cell)
                self.any_mask[cells] = ((self.hits[cells] > 0) * self._bitval).sum(
                    axis=1, dtype=np.uint64)
                self.occ[cells] = self.any_mask[cells] != 0
        if e["px"].size:
            pl = self.local(e["px"], e["py"])
            pok = pl >= 0
            (np.add if sign > 0 else np.subtract).at(self.passes, (pl[pok], e["pbin"][pok]), 1)

    # -- reading -------------------------------------------------------------------------------
    def surface(self, loc: np.ndarray, min_hits: int) -> np.ndarray:
        """Surface-bin masks (uint64) of local cells `loc`: bins with at least `min_hits`
        returns that are at least `hit_share` of what the bin saw of the cell (a phantom that
        appears now and then where beams of the same direction usually pass is not a
        surface)."""
        h = self.hits[loc].astype(np.int64)
        q = self.passes[loc].astype(np.int64)
        surf = (h >= min_hits) & (h >= self.hit_share * (h + q))
        return (surf * self._bitval).sum(axis=1, dtype=np.uint64)

    def normal(self, loc: np.ndarray) -> np.ndarray:
        """Mean return direction (rad) of local cells `loc` (the normal of a pane)."""
        return np.arctan2(self.dir_s[loc], self.dir_c[loc]).astype(np.float64)

    def narrow(self, loc: np.ndarray, min_hits: int) -> np.ndarray:
        """True where a cell's surface bins are one bin or two adjacent ones."""
        return narrow_bits(self.surface(loc, min_hits), self.n_bins)

    def oblique_passes(self, loc: np.ndarray, min_hits: int) -> np.ndarray:
        """Pass-throughs of cells `loc` from bins more than one bin from their surface bins."""
        away = ~_dilate(self.surface(loc, min_hits), self.n_bins)
        bits = (away[:, None] & self._bitval[None, :]) != 0
        return (self.passes[loc] * bits).sum(axis=1)

    def glass_cells(self, min_hits: int, min_passes: int) -> np.ndarray:
        """(K, 2) centres (m, odom frame) of the window's probable glass cells: surface bins
        in a narrow band, seen through from the other directions."""
        if self.origin is None:
            return np.zeros((0, 2))
        loc = np.flatnonzero(self.any_mask != 0)
        loc = loc[self.narrow(loc, min_hits) & (self.surface(loc, min_hits) != 0)]
        loc = loc[self.oblique_passes(loc, min_hits) >= min_passes]
        ly, lx = np.divmod(loc, self.n)
        return np.column_stack([(lx + self.origin[0] + 0.5) * self.cell_m,
                                (ly + self.origin[1] + 0.5) * self.cell_m])

    @property
    def n_scans(self) -> int:
        return len(self._scans)


@dataclass(frozen=True, eq=False)
class Crossings:
    """Per ray (of a :class:`Rays`): flagged, the first crossed cell's local index (-1 none)
    and the along-beam distance of that crossing (m)."""

    flagged: np.ndarray
    first_loc: np.ndarray
    first_d: np.ndarray


@dataclass(frozen=True, eq=False)
class _Passes:
    gx: np.ndarray
    gy: np.ndarray
    bin: np.ndarray


def _samples_per_ray(grid: OdomGrid, rays: Rays, margin_m: float, max_range_m: float
                     ) -> np.ndarray:
    reach = np.minimum(rays.r - margin_m, max_range_m)
    return np.maximum(np.ceil(reach / grid.cell_m - 0.5), 0).astype(np.int64)


def crossings(grid: OdomGrid, rays: Rays, margin_m: float, max_range_m: float,
              free_cells: int, min_hits: tuple[int, ...], extent_margin_m: float = math.inf,
              bins: np.ndarray | None = None) -> tuple[list[Crossings], _Passes]:
    """For each surface threshold in `min_hits`: which rays cross, before their endpoint, a
    cell whose surface bins lie in a narrow band away from the ray's own direction and none
    near it (more than one bin apart), and then pass `free_cells` cells without any return:
    something there stops beams from elsewhere but not this one, and the beam came out on
    the other side (a beam grazing the wall it ends on never does); and the beam meets the
    line of the cell's returns (through their centroid, along the normal their mean direction
    gives) within the returns' extent along it plus `extent_margin_m`: a beam passing the
    empty corner of a cell whose surface ends inside it, or a thin object's edge, did not go
    through that surface (:func:`through_extent`). Also the pass-through
    evidence: the global cells and direction bins of every sample that passed a cell with
    returns. One sampling pass (every cell length along each ray up to min(r - margin,
    max_range)) serves every threshold."""
    nr = rays.r.size
    n_s = _samples_per_ray(grid, rays, margin_m, max_range_m)
    total = int(n_s.sum())
    thr = np.asarray(min_hits, dtype=np.int64)
    if bins is None:
        bins = direction_bin(rays.phi, grid.n_bins)
    if total == 0 or grid.origin is None:
        e = np.zeros(0, np.int64)
        return ([Crossings(np.zeros(nr, bool), np.full(nr, -1, np.int64), np.full(nr, np.nan))
                 for _ in thr], _Passes(e, e, e))
    k = kernels.compiled()
    cos_phi, sin_phi = rays.cos_phi, rays.sin_phi
    if k is not None:
        flagged = np.zeros((thr.size, nr), dtype=np.bool_)
        first_loc = np.full((thr.size, nr), -1, np.int64)
        first_d = np.full((thr.size, nr), np.nan)
        pgx = np.empty(total, np.int64)
        pgy = np.empty(total, np.int64)
        pbin = np.empty(total, np.int64)
        m = k.odom_crossings(rays.ox, rays.oy, cos_phi, sin_phi, n_s, bins, grid.cell_m,
                             grid.origin[0], grid.origin[1], grid.n, grid.n_bins,
                             np.uint64((1 << grid.n_bins) - 1), grid.hits,
                             grid.passes, grid.occ, grid.dir_c, grid.dir_s, grid.mom,
                             float(extent_margin_m), thr, grid.hit_share, free_cells,
                             flagged, first_loc, first_d, pgx, pgy, pbin)
        return ([Crossings(flagged[i], first_loc[i], first_d[i]) for i in range(thr.size)],
                _Passes(pgx[:m], pgy[:m], pbin[:m]))
    # the rays' samples one after another (ray-major), so a ray's samples are contiguous
    ray = np.repeat(np.arange(nr), n_s)
    start = np.cumsum(n_s) - n_s
    j = np.arange(total) - np.repeat(start, n_s)
    d = (j + 0.5) * grid.cell_m
    gx, gy = grid.cells(rays.ox[ray] + d * cos_phi[ray], rays.oy[ray] + d * sin_phi[ray])
    loc = grid.local(gx, gy)
    inside = loc >= 0
    locs = np.where(inside, loc, 0)
    am = grid.any_mask[locs]
    zero = np.uint64(0)
    occupied = np.flatnonzero(inside & (am != zero))
    # ... and the beam comes out into free space behind it
    free = inside & (am == zero)
    out_ok = np.ones(total, dtype=bool)
    for s in range(1, free_cells + 1):
        ok = np.zeros(total, dtype=bool)
        ok[:-s] = free[s:] & (ray[s:] == ray[:-s])
        out_ok &= ok
    cand = occupied[out_ok[occupied]]
    if math.isfinite(extent_margin_m) and cand.size:
        rc = ray[cand]
        cand = cand[through_extent(grid, locs[cand], gx[cand], gy[cand], rays.ox[rc],
                                   rays.oy[rc], cos_phi[rc], sin_phi[rc], extent_margin_m)]
    cells, inv = np.unique(locs[cand], return_inverse=True)
    near = near_bits(bins, grid.n_bins)[ray[cand]]
    out = []
    for t in thr:
        hm_c = grid.surface(cells, int(t))
        hm = hm_c[inv]
        cross = narrow_bits(hm_c, grid.n_bins)[inv] & ((hm & ~near) != zero) \
            & ((hm & near) == zero)
        hit = cand[cross]
        flagged = np.zeros(nr, dtype=bool)
        first_loc = np.full(nr, -1, np.int64)
        first_d = np.full(nr, np.nan)
        if hit.size:
            fr, first = np.unique(ray[hit], return_index=True)
            flagged[fr] = True
            first_loc[fr] = locs[hit[first]]
            first_d[fr] = d[hit[first]]
        out.append(Crossings(flagged, first_loc, first_d))
    return out, _Passes(gx[occupied], gy[occupied], bins[ray[occupied]])


def through_extent(grid: OdomGrid, loc: np.ndarray, gx: np.ndarray, gy: np.ndarray,
                   ox: np.ndarray, oy: np.ndarray, c: np.ndarray, s: np.ndarray,
                   margin_m: float) -> np.ndarray:
    """Whether rays (origin ox, oy; direction cos c, sin s) meet the line of the returns in
    cells `loc` (global gx, gy) within their extent: the line runs through the returns'
    centroid across their mean direction; the extent is sqrt(3) times their spread along it
    (half the length of a uniformly hit segment), plus `margin_m`. A ray parallel to the line
    never meets it. The compiled kernel computes the same expressions."""
    m = grid.mom[loc]
    n = m[:, 0]
    mu, mv = m[:, 1] / n, m[:, 2] / n
    vuu = m[:, 3] / n - mu * mu
    vvv = m[:, 4] / n - mv * mv
    vuv = m[:, 5] / n - mu * mv
    dc = grid.dir_c[loc].astype(np.float64)
    ds = grid.dir_s[loc].astype(np.float64)
    norm = np.sqrt(dc * dc + ds * ds)
    with np.errstate(invalid="ignore", divide="ignore"):
        nx, ny = dc / norm, ds / norm
        tx, ty = -ny, nx
        var_t = tx * tx * vuu + ty * ty * vvv + 2.0 * tx * ty * vuv
        ext = np.sqrt(np.maximum(var_t, 0.0) * 3.0)
        ou, ov = ox - gx * grid.cell_m, oy - gy * grid.cell_m
        un = c * nx + s * ny
        t = ((mu - ou) * nx + (mv - ov) * ny) / un
        qu, qv = ou + t * c, ov + t * s
        tau = (qu - mu) * tx + (qv - mv) * ty
        return (np.abs(un) > 1e-6) & (np.abs(tau) <= ext + margin_m)


@dataclass(frozen=True, eq=False)
class ScanEvidence:
    """What one scan made of the shared grid: its rays and, per surface threshold asked
    for, the crossings (computed before this scan's pass-throughs were added)."""

    rays: Rays
    crossings: dict[int, Crossings]


class OdomEvidence:
    """One odom grid for a stream's map-less detectors, updated and sampled once per scan.

    Each detector declares the surface threshold it tests with (:meth:`want`) at configure
    time; :meth:`observe` is called by every detector with the scan's context and does the
    work on the first call for that context (the engine passes one context object to all its
    detectors), returning the same :class:`ScanEvidence` to the others."""

    def __init__(self, cell_m: float, size_m: float, n_bins: int, window_s: float,
                 hit_share: float, margin_m: float, max_range_m: float, free_cells: int,
                 extent_margin_m: float = math.inf) -> None:
        self.grid = OdomGrid(cell_m, size_m, n_bins, window_s, hit_share)
        self.extent_margin_m = float(extent_margin_m)
        self.margin_m = float(margin_m)
        self.max_range_m = float(max_range_m)
        self.free_cells = int(free_cells)
        self.thresholds: tuple[int, ...] = ()
        self._thr = np.zeros(0, np.int64)
        # the compiled path's per-sample buffers (global cell x, y and direction bin of the
        # samples on cells with returns), grown to the largest scan's samples and kept: a
        # scan's new megabytes would each cost their page faults
        self._samples: tuple[np.ndarray, ...] = tuple(np.empty(0, np.int64) for _ in range(3))
        self._ctx: Any = None
        self._out: ScanEvidence | None = None
        self._pending: tuple[dict[str, Any], _Passes] | None = None

    @classmethod
    def from_params(cls, ev) -> OdomEvidence:
        """From the `detection.evidence` parameter block (the grid's geometry and window)."""
        return cls(ev.cell_m, ev.size_m, ev.direction_bins, ev.window_s, ev.hit_share,
                   ev.margin_m, ev.max_range_m, ev.free_cells, ev.extent_margin_m)

    def want(self, min_hits: int) -> None:
        """Also test crossings with surface bins of at least `min_hits` returns."""
        self.thresholds = tuple(sorted({*self.thresholds, int(min_hits)}))
        self._thr = np.asarray(self.thresholds, dtype=np.int64)

    def reset(self) -> None:
        self.grid.reset()
        self._ctx = self._out = self._pending = None

    def observe(self, ctx) -> ScanEvidence | None:
        """This scan's rays and crossings (None without an odom pose); the first call per
        context updates the grid."""
        if ctx is self._ctx:
            return self._out
        self.settle()
        self._ctx = ctx
        rays = beam_rays(ctx)
        if rays is None:
            self._out = None
            return None
        lm = ctx.laser_in_odom
        g = self.grid
        g.advance(ctx.stamp_ns, lm.x, lm.y)
        k = kernels.compiled()
        if k is not None:
            entry, crs, passes = self._observe_compiled(k, ctx.stamp_ns, rays)
        else:
            bins = direction_bin(rays.phi, g.n_bins)
            entry = g.add_returns(ctx.stamp_ns, rays.ex, rays.ey, rays.phi,
                                  (rays.cos_phi, rays.sin_phi), bins)
            crs, passes = crossings(g, rays, self.margin_m, self.max_range_m,
                                    self.free_cells, self.thresholds, self.extent_margin_m,
                                    bins)
        # the pass-throughs join the grid before the next scan, after every detector has
        # read this one's evidence
        self._pending = (entry, passes)
        self._out = ScanEvidence(rays, dict(zip(self.thresholds, crs, strict=True)))
        return self._out

    def _observe_compiled(self, k, stamp_ns: int, rays: Rays
                          ) -> tuple[dict[str, Any], list[Crossings], _Passes]:
        """The returns added and the crossings sampled in one kernel call (``odom_scan``:
        the numpy path's operations in its order), into sample buffers kept across scans."""
        g = self.grid
        nr = rays.r.size
        nt = len(self.thresholds)
        flagged = np.zeros((nt, nr), dtype=np.bool_)
        first_loc = np.full((nt, nr), -1, np.int64)
        first_d = np.full((nt, nr), np.nan)
        while True:
            pgx, pgy, pbin = self._samples
            gx, gy, m, c, s, bins, count = k.odom_scan(
                g.hits, g.passes, g.dir_c, g.dir_s, g.any_mask, g.occ, g.mom, g.origin[0],
                g.origin[1], g.n, g.n_bins, np.uint64((1 << g.n_bins) - 1), g.cell_m,
                rays.ox, rays.oy, rays.ex, rays.ey, rays.phi, rays.cos_phi, rays.sin_phi,
                rays.r, g.n_bins / (2.0 * math.pi), self.margin_m, self.max_range_m,
                self.extent_margin_m, self._thr, g.hit_share, self.free_cells, flagged,
                first_loc, first_d, pgx, pgy, pbin)
            if count >= 0:
                break
            size = max(-count - 1, 3 * pgx.shape[0] // 2)
            self._samples = tuple(np.empty(size, np.int64) for _ in range(3))
        entry = g.record_returns(stamp_ns, gx, gy, m, bins, c, s)
        crs = [Crossings(flagged[i], first_loc[i], first_d[i]) for i in range(nt)]
        return entry, crs, _Passes(pgx[:count].copy(), pgy[:count].copy(),
                                   pbin[:count].copy())

    def settle(self) -> None:
        """Add the last scan's pass-throughs now (they join the grid before the next scan)."""
        if self._pending is not None:
            entry, p = self._pending
            self._pending = None
            self.grid.add_passes(entry, p.gx, p.gy, p.bin)


def warm() -> None:
    """Load the compiled grid kernels (update and sampling) on a tiny synthetic stream, so a
    long-lived process's first scan with an odom pose does not wait for them."""
    from types import SimpleNamespace

    from ..types import Scan
    from .map_consistency import LaserMotion

    ev = OdomEvidence(0.05, 2.0, 8, 1.0, 0.3, 0.1, 8.0, 2, 0.01)
    ev.want(1)
    ranges = np.full(16, 0.8, dtype=np.float32)
    seen = None
    for k in range(3):
        scan = Scan(ranges=ranges, angle_min=-math.pi, angle_increment=2 * math.pi / 16,
                    range_min=0.05, range_max=10.0, stamp_ns=k * 100_000_000)
        seen = ev.observe(SimpleNamespace(scan=scan, valid=np.ones(16, dtype=bool),
                                          laser_in_odom=LaserMotion(0.01 * k, 0.0, 0.0, 0.0,
                                                                    0.0, 0.0),
                                          stamp_ns=scan.stamp_ns))
    cells = np.zeros(1, dtype=np.int64)
    g = ev.grid
    g.any_near(cells, cells, 1)             # the mirror's neighbourhood test
    k = kernels.compiled()
    if k is not None and seen is not None:
        # the evidence detector's glass count and the mirror's fold, with the argument types
        # a scan gives them (they run only on scans with flagged beams)
        rays, cr = seen.rays, seen.crossings[1]
        k.odom_glass_count(cr.flagged, cr.first_loc, g.hits, g.passes, g.n_bins,
                           np.uint64((1 << g.n_bins) - 1), 1, g.hit_share, 1)
        k.odom_mirror(np.zeros(0, np.int64), rays.index, rays.ox, rays.oy, rays.ex, rays.ey,
                      rays.cos_phi, rays.sin_phi, cr.first_d, np.zeros(0), np.zeros(0),
                      g.cell_m, g.occ, g.origin[0], g.origin[1], g.n, 1,
                      np.zeros(16, dtype=bool))
    ev.reset()
