"""Map-less glass detection: an angle-binned hit evidence grid in the odom frame.

Clear glass returns a range-only LiDAR's beam only near normal incidence (within a few degrees)
and transmits it otherwise. Seen from a moving robot, a pane is therefore a line of cells that
is *hit from one narrow band of viewing directions and seen through from the others*. A wall
cell is hit from every direction it is seen from and never seen through.

The grid keeps, per cell and per viewing-direction bin, how many returns ended there over a
rolling time window (`window_s`) in the odom frame: the odometry is locally consistent, so
evidence a few seconds old is still in the right cell, and older evidence is forgotten before
drift could turn it into false alarms. Memory is bounded: a square window of `size_m` around
the laser, re-centred (rebuilt from the retained scans) when the laser leaves its middle.

A beam is flagged when, before its endpoint, it crosses a cell that has consistent returns
(`min_hits`) from a direction bin away from the beam's own (more than one bin apart) and no
return at all from the beam's own direction (± one bin), and behind it passes `free_cells`
cells with no return at all: something there stops beams from elsewhere but not this one, and
the beam came out on the other side (a beam grazing the wall it ends on never does). Its
reported far end is then behind a see-through surface. Cells so
crossed whose returns all come from at most two adjacent bins are *probable glass*.

The same grid carries each cell's mean return direction (the surface normal for a pane, whose
returns are all near-normal), which the mirror detector uses to fold endpoints back.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from .base import DetectorResult, ScanContext, register

if TYPE_CHECKING:
    from ...params import Params

__all__ = ["Crossings", "Evidence", "OdomGrid", "Rays", "beam_period_s", "beam_rays", "crossings",
           "near_bits"]


@dataclass(frozen=True, eq=False)
class Rays:
    """The valid beams of one scan in the odom frame, deskewed with the sweep's twist.

    `index` are the beam indices; `ox, oy` the laser position when the beam fired, `phi` the
    beam's direction (rad), `r` its range (m), `ex, ey` its endpoint."""

    index: np.ndarray
    ox: np.ndarray
    oy: np.ndarray
    phi: np.ndarray
    r: np.ndarray
    ex: np.ndarray
    ey: np.ndarray


def beam_period_s(scan) -> float:
    """Time between consecutive beams: the driver's time_increment, else the sweep time
    spread over the beams, else 0 (no deskew)."""
    n = scan.ranges.shape[0]
    if scan.time_increment > 0:
        return float(scan.time_increment)
    if scan.scan_time > 0 and n > 1:
        return float(scan.scan_time) / (n - 1)
    return 0.0


def beam_rays(ctx: ScanContext) -> Rays | None:
    """The scan's valid beams in the odom frame, or None without an odom pose.

    The laser's pose moves during the sweep (0.1 s at 10 Hz: 4.5 deg while turning at 45
    deg/s), so each beam uses the pose at its own firing time under the constant twist of
    `ctx.laser_in_odom` (first-order, as a driver-side deskew does)."""
    lm = ctx.laser_in_odom
    if lm is None or not lm.is_finite():
        return None
    sc = ctx.scan
    idx = np.flatnonzero(ctx.valid)
    r = sc.ranges[idx].astype(np.float64)
    t = idx * beam_period_s(sc)
    yaw = lm.yaw + lm.w * t
    mid = lm.yaw + 0.5 * lm.w * t
    cm, sm = np.cos(mid), np.sin(mid)
    ox = lm.x + t * (cm * lm.vx - sm * lm.vy)
    oy = lm.y + t * (sm * lm.vx + cm * lm.vy)
    phi = yaw + sc.angle_min + idx * sc.angle_increment
    return Rays(idx, ox, oy, phi, r, ox + r * np.cos(phi), oy + r * np.sin(phi))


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


def _dilate(m: np.ndarray, n_bins: int) -> np.ndarray:
    """Bit masks widened by one bin either side (circular)."""
    nb = np.uint64(n_bins)
    one = np.uint64(1)
    full = np.uint64((1 << n_bins) - 1)
    rotl = ((m << one) | (m >> (nb - one))) & full
    rotr = ((m >> one) | (m << (nb - one))) & full
    return m | rotl | rotr


class OdomGrid:
    """Rolling odom-frame evidence: per cell and viewing-direction bin, returns and
    pass-throughs, and the returns' mean direction, over the last `window_s` (see the module
    docstring).

    A bin of a cell is a *surface* bin when it has at least `min_hits` returns and returns
    are at least `hit_share` of what that bin saw of the cell (returns + pass-throughs): a
    phantom that appears now and then where beams of the same direction usually pass is not
    a surface. Pass-throughs are counted only on cells with returns (the only ones a test
    reads), which keeps the update sparse.

    Cells are addressed by global integer coordinates (floor(x / cell_m)); the dense arrays
    cover `size_m` around the laser."""

    def __init__(self, cell_m: float, size_m: float, n_bins: int, window_s: float,
                 min_hits: int, hit_share: float = 0.5) -> None:
        if not 3 <= n_bins <= 64:
            raise ValueError("direction bins must be 3..64")
        self.cell_m = float(cell_m)
        self.n = max(4, math.ceil(size_m / cell_m))
        self.n_bins = int(n_bins)
        self.window_ns = int(window_s * 1e9)
        self.min_hits = int(min_hits)
        self.hit_share = float(hit_share)
        self._bitval = np.uint64(1) << np.arange(self.n_bins, dtype=np.uint64)
        self.reset()

    def reset(self) -> None:
        """Forget everything. The arrays (tens of MB at the defaults) are allocated on the
        first scan with a pose, so a stream without odometry never pays for them."""
        if getattr(self, "hits", None) is not None and self.hits.size:
            for a in (self.hits, self.passes, self.dir_c, self.dir_s, self.any_mask,
                      self.hit_mask, self.narrow_cell):
                a.fill(0)
        else:
            self._allocate(0)
        self.origin: tuple[int, int] | None = None       # global cell of local (0, 0)
        self._scans: deque[dict[str, Any]] = deque()
        self._last_ns: int | None = None

    def _allocate(self, nn: int) -> None:
        self.hits = np.zeros(nn * self.n_bins, dtype=np.uint16)
        self.passes = np.zeros(nn * self.n_bins, dtype=np.uint16)
        self.dir_c = np.zeros(nn, dtype=np.float32)
        self.dir_s = np.zeros(nn, dtype=np.float32)
        self.any_mask = np.zeros(nn, dtype=np.uint64)    # bins with >= 1 return
        self.hit_mask = np.zeros(nn, dtype=np.uint64)    # surface bins
        self.narrow_cell = np.zeros(nn, dtype=bool)      # surface bins in a narrow band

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

    def add_returns(self, stamp_ns: int, x: np.ndarray, y: np.ndarray, phi: np.ndarray
                    ) -> dict[str, Any]:
        """Add one scan's returns (endpoints, beam directions); returns its window entry."""
        gx, gy = self.cells(x, y)
        e = {"stamp_ns": int(stamp_ns), "gx": gx, "gy": gy,
             "bin": direction_bin(phi, self.n_bins),
             "c": np.cos(phi).astype(np.float32), "s": np.sin(phi).astype(np.float32),
             "px": np.zeros(0, np.int64), "py": np.zeros(0, np.int64),
             "pbin": np.zeros(0, np.int64)}
        self._apply(e, +1)
        self._scans.append(e)
        return e

    def add_passes(self, entry: dict[str, Any], gx: np.ndarray, gy: np.ndarray,
                   bins: np.ndarray) -> None:
        """Record a scan's pass-throughs of cells with returns (global cells, direction
        bins) with that scan's window entry."""
        e = {"gx": np.zeros(0, np.int64), "gy": np.zeros(0, np.int64),
             "bin": np.zeros(0, np.int64), "px": gx, "py": gy, "pbin": bins}
        self._apply(e, +1)
        entry["px"], entry["py"], entry["pbin"] = gx, gy, bins

    def _apply(self, e: dict[str, Any], sign: int) -> None:
        touched = []
        loc = self.local(e["gx"], e["gy"])
        ok = loc >= 0
        cell = loc[ok]
        if cell.size:
            flat = cell * self.n_bins + e["bin"][ok]
            (np.add if sign > 0 else np.subtract).at(self.hits, flat, 1)
            np.add.at(self.dir_c, cell, sign * e["c"][ok])
            np.add.at(self.dir_s, cell, sign * e["s"][ok])
            touched.append(cell)
        if e["px"].size:
            pl = self.local(e["px"], e["py"])
            ok = pl >= 0
            flat = pl[ok] * self.n_bins + e["pbin"][ok]
            (np.add if sign > 0 else np.subtract).at(self.passes, flat, 1)
            touched.append(pl[ok])
        if touched:
            self._update_masks(np.unique(np.concatenate(touched)))

    def _update_masks(self, cells: np.ndarray) -> None:
        h = self.hits.reshape(-1, self.n_bins)[cells].astype(np.int64)
        q = self.passes.reshape(-1, self.n_bins)[cells].astype(np.int64)
        surf = (h >= self.min_hits) & (h >= self.hit_share * (h + q))
        self.any_mask[cells] = ((h > 0) * self._bitval).sum(axis=1, dtype=np.uint64)
        self.hit_mask[cells] = (surf * self._bitval).sum(axis=1, dtype=np.uint64)
        self.narrow_cell[cells] = self.narrow(cells)

    # -- reading -------------------------------------------------------------------------------
    def normal(self, loc: np.ndarray) -> np.ndarray:
        """Mean return direction (rad) of local cells `loc` (the normal of a pane)."""
        return np.arctan2(self.dir_s[loc], self.dir_c[loc]).astype(np.float64)

    def narrow(self, loc: np.ndarray) -> np.ndarray:
        """True where a cell's surface bins are one bin or two adjacent ones."""
        m = self.hit_mask[loc]
        nb = np.uint64(self.n_bins)
        one = np.uint64(1)
        full = np.uint64((1 << self.n_bins) - 1)
        rotl = ((m << one) | (m >> (nb - one))) & full
        pc = _popcount(m)
        return (pc == 1) | ((pc == 2) & ((m & rotl) != 0))

    def oblique_passes(self, loc: np.ndarray) -> np.ndarray:
        """Pass-throughs of cells `loc` from bins more than one bin from their surface bins."""
        away = ~_dilate(self.hit_mask[loc], self.n_bins)
        bits = (away[:, None] & self._bitval[None, :]) != 0
        return (self.passes.reshape(-1, self.n_bins)[loc] * bits).sum(axis=1)

    def glass_cells(self, min_passes: int) -> np.ndarray:
        """(K, 2) centres (m, odom frame) of the window's probable glass cells: surface bins
        in a narrow band, seen through from the other directions."""
        if self.origin is None:
            return np.zeros((0, 2))
        loc = np.flatnonzero(self.hit_mask != 0)
        loc = loc[self.narrow(loc)]
        loc = loc[self.oblique_passes(loc) >= min_passes]
        ly, lx = np.divmod(loc, self.n)
        return np.column_stack([(lx + self.origin[0] + 0.5) * self.cell_m,
                                (ly + self.origin[1] + 0.5) * self.cell_m])

    @property
    def n_scans(self) -> int:
        return len(self._scans)


_POP8 = np.array([bin(i).count("1") for i in range(256)], dtype=np.int64)


def _popcount(m: np.ndarray) -> np.ndarray:
    """Set bits of each uint64 (byte lookup)."""
    b = np.ascontiguousarray(m, dtype=np.uint64).view(np.uint8).reshape(-1, 8)
    return _POP8[b].sum(axis=1).reshape(np.shape(m))


@dataclass(frozen=True, eq=False)
class Crossings:
    """Per ray (of a :class:`Rays`): flagged, the first crossed cell's local index (-1 none)
    and the along-beam distance of that crossing (m); plus the global cells and direction bins
    of every sample that passed a cell with returns (the pass-through evidence)."""

    flagged: np.ndarray
    first_loc: np.ndarray
    first_d: np.ndarray
    pass_gx: np.ndarray
    pass_gy: np.ndarray
    pass_bin: np.ndarray


def crossings(grid: OdomGrid, rays: Rays, margin_m: float, max_range_m: float,
              free_cells: int = 2) -> Crossings:
    """Which rays cross, before their endpoint, a narrow-band surface cell whose surface bins
    are away from the ray's own direction and none near it, and then pass `free_cells` cells
    without any return (see the module docstring). Samples every cell length along the ray
    up to min(r - margin, max_range)."""
    nr = rays.r.size
    step = grid.cell_m
    reach = np.minimum(rays.r - margin_m, max_range_m)
    n_s = np.maximum(np.ceil(reach / step - 0.5), 0).astype(np.int64)  # samples per ray
    total = int(n_s.sum())
    first_loc = np.full(nr, -1, np.int64)
    first_d = np.full(nr, np.nan)
    if total == 0 or grid.origin is None:
        e = np.zeros(0, np.int64)
        return Crossings(np.zeros(nr, dtype=bool), first_loc, first_d, e, e, e)
    # the rays' samples one after another (ray-major), so a ray's samples are contiguous
    ray = np.repeat(np.arange(nr), n_s)
    start = np.cumsum(n_s) - n_s
    j = np.arange(total) - np.repeat(start, n_s)
    d = (j + 0.5) * step
    x = rays.ox[ray] + d * np.cos(rays.phi)[ray]
    y = rays.oy[ray] + d * np.sin(rays.phi)[ray]
    gx, gy = grid.cells(x, y)
    loc = grid.local(gx, gy)
    inside = loc >= 0
    locs = np.where(inside, loc, 0)
    bins = direction_bin(rays.phi, grid.n_bins)
    near = near_bits(bins, grid.n_bins)[ray]
    hm = grid.hit_mask[locs]
    am = grid.any_mask[locs]
    zero = np.uint64(0)
    cross = inside & grid.narrow_cell[locs] & ((hm & ~near) != zero) & ((hm & near) == zero)
    # ... and the beam comes out into free space behind it: a beam grazing the wall it ends
    # on runs through that wall's cells up to its endpoint and never emerges
    free = inside & (am == zero)
    for k in range(1, free_cells + 1):
        ok = np.zeros(total, dtype=bool)
        ok[:-k] = free[k:] & (ray[k:] == ray[:-k])
        cross &= ok
    hit = np.flatnonzero(cross)
    flagged = np.zeros(nr, dtype=bool)
    if hit.size:
        fr, first = np.unique(ray[hit], return_index=True)
        flagged[fr] = True
        first_loc[fr] = locs[hit[first]]
        first_d[fr] = d[hit[first]]
    passed = inside & (am != zero)
    return Crossings(flagged, first_loc, first_d, gx[passed], gy[passed], bins[ray[passed]])


@register(lambda p: p.detection.evidence.enabled)
class Evidence:
    """The evidence-grid see-through detector (see the module docstring).

    Per scan: `evidence` = 1 - flagged share of valid beams (1 = nothing seen through; NaN
    without an odom pose), `n_evidence` flagged beams, `n_glass_cells` probable glass cells
    crossed by this scan."""

    name = "evidence"
    columns = ("n_evidence", "n_glass_cells")

    def __init__(self, params: Params) -> None:
        p = params.detection.evidence
        self.p = p
        self.masks = bool(p.mask)
        self.grid = OdomGrid(p.cell_m, p.size_m, p.direction_bins, p.window_s, p.min_hits,
                             p.hit_share)

    def reset(self) -> None:
        self.grid.reset()

    def score(self, ctx: ScanContext) -> DetectorResult:
        n = ctx.n_beams
        if ctx.ref_map is not None and not self.p.when_map:
            return DetectorResult(reason="map given")
        rays = beam_rays(ctx)
        if rays is None:
            return DetectorResult(reason="no odom pose")
        lm = ctx.laser_in_odom
        self.grid.advance(ctx.stamp_ns, lm.x, lm.y)
        entry = self.grid.add_returns(ctx.stamp_ns, rays.ex, rays.ey, rays.phi)
        cr = crossings(self.grid, rays, self.p.margin_m, self.p.max_range_m, self.p.free_cells)
        flags = np.zeros(n, dtype=bool)
        flags[rays.index[cr.flagged]] = True
        n_glass = 0
        if np.any(cr.flagged):
            loc = np.unique(cr.first_loc[cr.flagged])
            n_glass = int(np.count_nonzero(
                self.grid.narrow(loc) & (self.grid.oblique_passes(loc) >= self.p.min_passes)))
        self.grid.add_passes(entry, cr.pass_gx, cr.pass_gy, cr.pass_bin)
        nf = int(np.count_nonzero(flags))
        nv = max(int(rays.index.size), 1)
        return DetectorResult(score=1.0 - nf / nv, flags=flags,
                              values={"n_evidence": float(nf), "n_glass_cells": float(n_glass)})
