"""Reflection-aware mapping: which cells of a recording are glass, a mirror's face, or a ghost.

Reads the evidence a :class:`~.reflection_grid.ReflectionGrid` holds (per cell and viewing
direction, the returns and the pass-throughs of the whole recording) and classifies every cell:

- **specular surface** (a glass pane, a mirror's face). Such a surface returns a beam only near
  its normal and lets every other beam through (glass transmits it, a mirror folds it: the
  sensor reports a point behind the mirror, so in the map the beam crosses the mirror's line).
  A cell is specular when its returns come from a band of directions around their mean
  (the normal), `band_rad` either side, and from the directions between `band_rad` and
  `grazing_rad` off that normal it was crossed far more often than it returned
  (`oblique_return_share` at most). A wall returns from every direction it is seen from; the
  passes of a wall's own cells by beams grazing it (steeper than `grazing_rad`) are expected
  and not counted. The band is wide on purpose: a sensitive time-of-flight scanner sees glass up
  to ~30 deg off its normal, a triangulation scanner a few degrees; either way the beams beyond
  the band pass. Connected specular cells whose normals agree become one straight
  :class:`Surface` (a line fit), dropped when shorter than `min_surface_cells` cells or not
  straight (`max_surface_spread_m`).
- **what lies behind a surface.** After an attribution pass
  (:meth:`~.reflection_grid.ReflectionGrid.attribute`), the returns of beams that crossed a
  surface before their return are known per cell and direction (a beam went through a
  surface when it meets its segment from the front and returns more than `pass_margin_m`
  behind its line: :meth:`ReflectionMap.first_crossing`). Folded about the surface's line,
  point and direction, a mirror's ghost lands on structure the robot saw directly that
  returns the folded direction (the virtual room is the real one mirrored); a return through
  glass comes from real structure behind the pane, which returns, directly too, beams of the
  direction it was drawn with. Per surface, the shares of its behind-returns explained as
  drawn and only as folded (within `match_m`, a direction bin either side) decide: folded at
  least `mirror_fold_share` of those not explained as drawn: **mirror**; at most
  `glass_fold_share`: **glass**; in between, or fewer than `min_behind_returns`: **other
  specular**.
- **ghost**: a cell whose returns arrived (at least `ghost_via_share` of them) through a
  surface, that is not itself directly seen structure, and whose fold about a surface (from
  either side: through a pane, then folded by the box's far side from within) lands on
  directly seen structure. Not occupied: free where
  direct beams saw it, unknown where nothing else did. Cells seen only through a mirror (its
  virtual room) lose those counts: a mirror shows nothing about what is behind it.

The reflection-aware occupancy is the plain rule of ``sentinel map`` (hits / seen above
`occupied_ratio`, seen at least `min_seen` times, returned from in at least `min_hit_scans`
scans) on the counts that remain, with every surface cell occupied and every ghost not.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .odom_grid import direction_bin
from .reflection_grid import ReflectionGrid
from .specular_surfaces import (
    Surface,
    cell_signature,
    find_surfaces,
    segment_cells,
    signatures,
    specular_groups,
)

__all__ = ["CLASS_CODES", "ReflectionMap", "Surface", "cell_signature", "classify",
           "specular_groups"]

# class codes of ReflectionMap.classes (the map files give each its own grey value)
CLASS_CODES = {"none": 0, "glass": 1, "mirror": 2, "ghost": 3, "other_specular": 4}
_KIND = {1: "glass", 2: "mirror", 4: "other_specular"}


@dataclass(frozen=True, eq=False)
class ReflectionMap:
    """The classified grid over `window` = (ix0, iy0, nx, ny) cells of the grid's frame
    (origin `x0, y0`, `cell_m`): arrays (ny, nx), row 0 the lowest y.

    `classes` uint8 :data:`CLASS_CODES`; `occupancy` int8 (-1 unknown, 0 free, 100 occupied)
    reflection-aware; `plain` the same rule on the raw counts (``sentinel map --plain``);
    `surface_id` int32 (-1 none) indexing `surfaces` by their `sid`, `surface_id2` a cell's
    second surface (the other side's, -1 none); `attributed` whether the
    behind-returns were counted (else every surface is other specular and no cell a ghost);
    `discounted` bool: cells judged without some of their counts, not classed (beams that
    went through opaque structure before reaching them, or a surface's scatter beside its
    line, free)."""

    cell_m: float
    x0: float
    y0: float
    window: tuple[int, int, int, int]
    classes: np.ndarray
    occupancy: np.ndarray
    plain: np.ndarray
    surface_id: np.ndarray
    surfaces: tuple[Surface, ...]
    attributed: bool
    surface_id2: np.ndarray | None = None
    discounted: np.ndarray | None = None

    def count(self, kind: str) -> int:
        """Cells of one class."""
        return int(np.count_nonzero(self.classes == CLASS_CODES[kind]))

    def surface_lookup(self, ix: np.ndarray, iy: np.ndarray, phi: np.ndarray | None = None
                       ) -> np.ndarray:
        """Surface id of grid cells (global indices; -1 none or outside the window). With
        beam directions `phi` (rad), only where the beam meets the surface from its front
        (the side its returns came from): a mirror shows its images only on that side, and
        a beam crossing a mirror's image of a wall from behind went through empty space."""
        ix0, iy0, nx, ny = self.window
        cx, cy = ix - ix0, iy - iy0
        ok = (cx >= 0) & (cx < nx) & (cy >= 0) & (cy < ny)
        out = np.full(np.shape(ix), -1, np.int64)
        out[ok] = self.surface_id[cy[ok], cx[ok]]
        if phi is None or not self.surfaces:
            return out
        second = np.full(np.shape(ix), -1, np.int64)
        if self.surface_id2 is not None:
            second[ok] = self.surface_id2[cy[ok], cx[ok]]
        normal = np.zeros(max(s.sid for s in self.surfaces) + 1)
        normal[[s.sid for s in self.surfaces]] = [s.normal_rad for s in self.surfaces]
        phi = np.asarray(phi, dtype=np.float64)
        for ids in (out, second):
            hit = ids >= 0
            nr = np.zeros(ids.shape)
            nr[hit] = normal[ids[hit]]
            ids[hit & (np.cos(phi - nr) <= 0.0)] = -1
        return np.where(out >= 0, out, second)

    def first_crossing(self, rays, margin_m: float) -> tuple[np.ndarray, np.ndarray]:
        """Per beam of `rays` (map frame), the surface it went through first and how far along
        the beam it met it: (sid, distance m), -1 and inf for a beam that crossed none.

        A beam went through a surface (glass transmits it, a mirror folds it; either way the
        point drawn lies behind the surface's line) when it meets the surface's segment from
        its front (the side its returns came from), within the segment's ends and half a cell
        beyond them (its cells' extent), and its return lies more than `margin_m` behind the
        line: a beam grazing the surface's own cells (pose error, noise) ends on or near it.
        Judged on the segment, not cell by cell: a beam crossing a pane's two-cell-thick run
        between the cells' fitted lines, or at a corner, went through it all the same."""
        n = rays.r.size
        sid = np.full(n, -1, np.int64)
        dist = np.full(n, np.inf)
        if n == 0 or not self.surfaces:
            return sid, dist
        c, s = np.cos(rays.phi)[:, None], np.sin(rays.phi)[:, None]
        nx = np.cos([f.normal_rad for f in self.surfaces])[None, :]
        ny = np.sin([f.normal_rad for f in self.surfaces])[None, :]
        mx = np.array([0.5 * (f.p0[0] + f.p1[0]) for f in self.surfaces])[None, :]
        my = np.array([0.5 * (f.p0[1] + f.p1[1]) for f in self.surfaces])[None, :]
        half = np.array([0.5 * f.length_m for f in self.surfaces])[None, :] + 0.5 * self.cell_m
        den = c * nx + s * ny                      # > 0: travelling into the surface's front
        s_o = (rays.ox[:, None] - mx) * nx + (rays.oy[:, None] - my) * ny
        s_e = (rays.ex[:, None] - mx) * nx + (rays.ey[:, None] - my) * ny
        with np.errstate(invalid="ignore", divide="ignore"):
            t = -s_o / den
            along = (rays.ox[:, None] + t * c - mx) * -ny + (rays.oy[:, None] + t * s - my) * nx
        ok = (den > 0.0) & (s_o < 0.0) & (s_e > margin_m) & (np.abs(along) <= half)
        t = np.where(ok, t, np.inf)
        k = np.argmin(t, axis=1)
        best = t[np.arange(n), k]
        hit = np.isfinite(best)
        sid[hit] = np.array([f.sid for f in self.surfaces])[k[hit]]
        dist[hit] = best[hit]
        return sid, dist


def _fold(x, y, s: Surface) -> tuple[np.ndarray, np.ndarray]:
    """Reflect points about a surface's line."""
    nx, ny = math.cos(s.normal_rad), math.sin(s.normal_rad)
    cx, cy = 0.5 * (s.p0[0] + s.p1[0]), 0.5 * (s.p0[1] + s.p1[1])
    dd = (x - cx) * nx + (y - cy) * ny
    return x - 2.0 * dd * nx, y - 2.0 * dd * ny


@dataclass(frozen=True, eq=False)
class _Behind:
    """The attributed returns: per via cell (rows `r`, cols `c`, via surface `sid`, its via
    returns `w`): the share of them that structure seen directly explains as they were drawn
    (`on_direct`), and the share only their fold explains (`folds`)."""

    r: np.ndarray
    c: np.ndarray
    sid: np.ndarray
    w: np.ndarray
    on_direct: np.ndarray      # share of w: direct structure there returns that direction
    folds: np.ndarray          # share of w: only folded (point and direction) is it explained
    ghost: np.ndarray          # its fold about any surface lands on direct structure
    near_direct: np.ndarray    # (ny, nx): within match_m of directly seen structure


def _disk(radius_cells: int) -> np.ndarray:
    k = int(radius_cells)
    yy, xx = np.mgrid[-k:k + 1, -k:k + 1]
    return xx * xx + yy * yy <= k * k


def _direct_bins(grid: ReflectionGrid, window, direct: np.ndarray, radius_cells: int
                 ) -> np.ndarray:
    """(ny, nx, bins) bool: a cell within `radius_cells` of directly seen structure that
    returned, directly, beams of this direction bin or a neighbouring one (a wall returns
    the beams that travel into its face; a box's far face, seen from inside, returns
    none)."""
    from scipy.ndimage import binary_dilation

    d = (grid.dense("hits_b", window).astype(np.int32) - grid.dense("via_hits_b", window)
         - grid.dense("blocked_hits_b", window)) > 0
    d &= direct[..., None]
    d = d | np.roll(d, 1, axis=2) | np.roll(d, -1, axis=2)
    if radius_cells > 0 and d.any():
        d = binary_dilation(d, structure=_disk(radius_cells)[..., None])
    return d


def _behind(grid: ReflectionGrid, p, window, surfaces, via_surfaces, candidate, counts, rule
            ) -> _Behind:
    """Judge the returns behind each surface by where and from which direction they were
    drawn. A return through a pane comes from real structure and was drawn travelling as it
    travelled: structure seen directly there returns beams of that direction. A mirror's
    ghost is the fold of real structure: folded, point and direction, it lands on structure
    seen directly that returns beams of the folded direction. A box of mirrors as wide as the
    corridor round it puts the image of the corridor's wall onto its own far face, seen from
    the other side: where the ghost was drawn lies structure, but it returns only beams
    travelling the other way."""
    from scipy.ndimage import distance_transform_edt

    ix0, iy0, nx, ny = window
    hits, seen, hit_scans, via_hits, via_seen, via_sid = counts
    res = grid.cell_m
    B = grid.bins
    d_hits = hits - via_hits
    direct = (_occupancy(d_hits, seen - via_seen, np.minimum(hit_scans, d_hits), **rule)
              == 100) & ~candidate
    dist = distance_transform_edt(~direct) * res if direct.any() else np.full((ny, nx), np.inf)
    near_direct = dist <= p.match_m
    vr, vc = np.nonzero((via_hits > 0) & (via_sid >= 0))
    vs = via_sid[vr, vc]
    w = via_hits[vr, vc]
    vb = grid.dense("via_hits_b", window)[vr, vc].astype(np.float64)      # (K, B)
    dirb = _direct_bins(grid, window, direct, round(p.match_m / res))
    theta = (np.arange(B) + 0.5) * (2.0 * math.pi / B)
    cx = grid.x0 + (vc + ix0 + 0.5) * res
    cy = grid.y0 + (vr + iy0 + 0.5) * res
    # as drawn: structure seen directly at the cell returns the via returns' directions
    as_drawn = (vb * dirb[vr, vc]).sum(axis=1)
    as_folded = np.zeros(vr.size)
    for s in via_surfaces:
        m = vs == s.sid
        fx, fy = _fold(cx[m], cy[m], s)
        c = np.floor((fx - grid.x0) / res).astype(np.int64) - ix0
        r = np.floor((fy - grid.y0) / res).astype(np.int64) - iy0
        ok = (c >= 0) & (c < nx) & (r >= 0) & (r < ny)
        fb = direction_bin(2.0 * s.normal_rad + math.pi - theta, B)     # folded directions
        sup = np.zeros(m.sum())
        sup[ok] = (vb[m][ok] * dirb[r[ok][:, None], c[ok][:, None], fb[None, :]]
                   * ~dirb[vr[m][ok][:, None], vc[m][ok][:, None], np.arange(B)[None, :]]
                   ).sum(axis=1)
        as_folded[m] = sup
    # a ghost may come from a later surface than the first one its beam crossed (through a
    # pane, then folded by the box's far side from within): fold about every surface
    fold_any = np.zeros(vr.size, bool)
    for s in (*via_surfaces, *surfaces):
        m = ~fold_any
        fx, fy = _fold(cx[m], cy[m], s)
        c = np.floor((fx - grid.x0) / res).astype(np.int64) - ix0
        r = np.floor((fy - grid.y0) / res).astype(np.int64) - iy0
        ok = (c >= 0) & (c < nx) & (r >= 0) & (r < ny)
        f = np.zeros(m.sum(), bool)
        f[ok] = near_direct[r[ok], c[ok]]
        fold_any[m] = f
    wf = np.maximum(vb.sum(axis=1), 1.0)
    # a ghost is judged on its own cell: structure seen directly is real even where glass
    # also shows it, but a cell every return of which came through a surface is not made
    # real by a wall beside it (an image of a room's wall lies just beyond that wall's end)
    return _Behind(vr, vc, vs, w, np.minimum(as_drawn / wf, 1.0),
                   np.minimum(as_folded / wf, 1.0), fold_any & ~direct[vr, vc], near_direct)


def _images(grid: ReflectionGrid, window, surfaces, near_direct, p) -> set[int]:
    """Surfaces that are another one's image of a wall: facing the same way (the beams that
    drew it travelled as the beams into the other did), behind it where beams through it
    can reach, and folded about its line lying (most of their length) on directly seen
    structure. A mirror's image of a wall is
    crossed from every side but its own and returned from that one: it looks like a surface."""
    ix0, iy0, nx, ny = window
    out: set[int] = set()
    for s in surfaces:
        k = max(math.ceil(s.length_m / (0.5 * grid.cell_m)), 1)
        f = (np.arange(k) + 0.5) / k
        px = s.p0[0] + f * (s.p1[0] - s.p0[0])
        py = s.p0[1] + f * (s.p1[1] - s.p0[1])
        for t in surfaces:
            if t.sid == s.sid or math.cos(s.normal_rad - t.normal_rad) <= 0.0:
                continue
            tx, ty = math.cos(t.normal_rad), math.sin(t.normal_rad)
            mx, my = 0.5 * (t.p0[0] + t.p1[0]), 0.5 * (t.p0[1] + t.p1[1])
            depth = np.mean((px - mx) * tx + (py - my) * ty)
            if depth <= p.match_m:
                continue
            # seen through t: a point behind it shows only along beams that crossed t, so
            # within t's half length plus its depth behind t (the widest view, from the side)
            along = np.mean((px - mx) * -ty + (py - my) * tx)
            if abs(along) > 0.5 * t.length_m + depth:
                continue
            fx, fy = _fold(px, py, t)
            c = np.floor((fx - grid.x0) / grid.cell_m).astype(np.int64) - ix0
            r = np.floor((fy - grid.y0) / grid.cell_m).astype(np.int64) - iy0
            ok = (c >= 0) & (c < nx) & (r >= 0) & (r < ny)
            on = np.zeros(k, bool)
            on[ok] = near_direct[r[ok], c[ok]]
            if on.mean() >= p.mirror_fold_share:
                out.add(s.sid)
                break
    return out


def _same(s: Surface, t: Surface) -> bool:
    """Whether two surfaces (of two classifications) are one: a cell in common, facing the
    same way."""
    if math.cos(s.normal_rad - t.normal_rad) <= 0.0:
        return False
    a = s.cells[:, 0] * (1 << 31) + s.cells[:, 1]
    b = t.cells[:, 0] * (1 << 31) + t.cells[:, 1]
    return bool(np.isin(a, b).any())


def _kind(s: Surface, bh: _Behind, p, via_surfaces) -> Surface:
    """Name a surface from its behind-returns (see the module docstring): those of the
    surfaces of the attribution that are it."""
    m = np.isin(bh.sid, [t.sid for t in via_surfaces if _same(s, t)])
    w = bh.w[m]
    n = int(w.sum())
    a = float((w * bh.on_direct[m]).sum() / n) if n else math.nan
    b = float((w * bh.folds[m]).sum() / n) if n else math.nan
    kind, conf = "other_specular", 0.0
    if n >= p.min_behind_returns:
        off = 1.0 - a          # the share not landing on structure seen directly
        ratio = b / off if off > 0 else 0.0
        if off >= p.glass_fold_share and ratio >= p.mirror_fold_share:
            kind, conf = "mirror", ratio
        elif off < p.glass_fold_share:
            kind, conf = "glass", a          # real structure behind it, seen directly too
        elif ratio <= p.glass_fold_share:
            kind, conf = "glass", 1.0 - ratio
    return Surface(s.sid, kind, s.p0, s.p1, s.normal_rad, s.cells, n, b, a, conf)


def classify(grid: ReflectionGrid, p, *, occupied_ratio: float = 0.1, min_seen: int = 2,
             min_hit_scans: int = 2, window: tuple[int, int, int, int] | None = None,
             both_sides: bool = False) -> ReflectionMap:
    """Classify the grid's cells (see the module docstring); `p` is a
    `detection.reflections` parameter block, the occupancy rule's numbers as ``sentinel
    map``'s. Over `window` (default: every allocated tile).

    A surface that is another one's image of a wall (:func:`_images`) is no surface: its
    cells are ghosts.

    Cells are judged specular on the returns that reached them directly (after an
    attribution, without the via returns): a mirror's image of a wall looks specular until
    its returns are known to have come through the mirror. So a map is made by rounds:
    classify, attribute every scan to the surfaces found, classify again, until the surfaces
    stay the same (:func:`sentinel_slam.apps.mapping.reflection_map`).

    `both_sides`: a surface must have been crossed obliquely from both sides of its normal
    (see :func:`~.specular_surfaces.find_surfaces`; for a grid whose crossings were all judged
    against the lines of all its returns)."""
    window = window if window is not None else grid.extent()
    if window is None:
        raise ValueError("the grid is empty: add scans first")
    ix0, iy0, nx, ny = window
    rule = {"occupied_ratio": occupied_ratio, "min_seen": min_seen,
            "min_hit_scans": min_hit_scans}
    spec_pos, spec_neg, normal = signatures(grid, p, window)
    surfaces = find_surfaces(grid, p, window, spec_pos, spec_neg, normal,
                             both_sides=both_sides)
    candidate = np.zeros((ny, nx), bool)
    for s in surfaces:
        candidate[s.cells[:, 1] - iy0, s.cells[:, 0] - ix0] = True
    counts = tuple(grid.dense(k, window) for k in ("hits", "seen", "hit_scans", "via_hits",
                                                   "via_seen", "via_sid"))
    hits, seen, hit_scans, via_hits, via_seen, via_sid = counts
    plain = _occupancy(hits, seen, hit_scans, **rule)
    attributed = bool(via_seen.any())
    # the returns of beams that went through opaque structure before them (a reflection's)
    # are evidence of nothing: the cells are judged without them, and a cell nearly all of
    # whose returns came so is a ghost
    blocked_h = grid.dense("blocked_hits", window).astype(np.int64)
    blocked_s = grid.dense("blocked_seen", window).astype(np.int64)
    ghost = (blocked_h > 0) & (blocked_h >= p.ghost_via_share * hits) & (plain == 100)
    hits, seen = hits - blocked_h, seen - blocked_s
    counts = (hits, seen, hit_scans, via_hits, via_seen, via_sid)
    h_t, s_t = hits, seen
    if attributed and surfaces:
        # the via counts name the surfaces of the attribution pass (renumbered since)
        via_surfaces = grid.via_surfaces or tuple(surfaces)
        bh = _behind(grid, p, window, surfaces, via_surfaces, candidate, counts, rule)
        ghost[bh.r, bh.c] |= bh.ghost & (bh.w >= p.ghost_via_share * hits[bh.r, bh.c])
        images = _images(grid, window, surfaces, bh.near_direct, p)
        for s in surfaces:
            if s.sid in images:
                rr, cc = s.cells[:, 1] - iy0, s.cells[:, 0] - ix0
                candidate[rr, cc] = False
                ghost[rr, cc] = True
        for s in surfaces:           # a cell also on a real surface stays that surface's
            if s.sid not in images:
                candidate[s.cells[:, 1] - iy0, s.cells[:, 0] - ix0] = True
        ghost &= ~candidate
        surfaces = [_kind(s, bh, p, via_surfaces) for s in surfaces if s.sid not in images]
        # a mirror shows nothing of what lies behind it: the counts of beams that crossed
        # one, and every ghost's returns, are not evidence of the cells they reached
        mirror_ids = np.array([t.sid for t in via_surfaces
                               if any(s.kind == "mirror" and _same(s, t) for s in surfaces)],
                              np.int64)
        behind_mirror = np.isin(via_sid, mirror_ids) & ~candidate
        # (a beam through a surface and then through a wall is in both counts: clipped)
        h_t = np.maximum(np.where(behind_mirror | ghost, hits - via_hits, hits), 0)
        s_t = np.maximum(np.where(behind_mirror, seen - via_seen,
                                  np.where(ghost, seen - via_hits, seen)), 0)
    ghost &= ~candidate
    occ = _occupancy(h_t, s_t, np.minimum(hit_scans, h_t), **rule)
    # judged without the beams that went through a wall first, a cell loses evidence: it does
    # not become a wall the plain rule did not draw (its few returns left are as likely a
    # reflection's that no wall was found to stop), it becomes unknown
    occ[(blocked_s > 0) & (occ == 100) & (plain != 100)] = -1
    classes = np.zeros((ny, nx), np.uint8)
    sid = np.full((2, ny, nx), -1, np.int32)
    # a surface is drawn as its segment: the cells its line crosses. Its specular cells beside
    # the line hold the scatter of its returns (range noise, pose error), not glass: drawn
    # occupied, a pane two cells thick would reach a cell past its corner and stop the beams
    # that pass just outside it. They are free where seen (beams cross them).
    off_line = np.zeros((ny, nx), bool)
    for s in surfaces:
        off_line[s.cells[:, 1] - iy0, s.cells[:, 0] - ix0] = True
    drawn = [segment_cells(s, grid.x0, grid.y0, grid.cell_m, window) for s in surfaces]
    for cells in drawn:
        off_line[cells[:, 1] - iy0, cells[:, 0] - ix0] = False
    for s, cells in zip(surfaces, drawn, strict=True):
        rr, cc = cells[:, 1] - iy0, cells[:, 0] - ix0
        # a cell can be on two surfaces, one per side: the second id goes second
        k = (sid[0, rr, cc] >= 0).astype(np.intp)
        sid[k, rr, cc] = s.sid
        named = classes[rr, cc]
        classes[rr, cc] = np.where((named == 0) | (named == CLASS_CODES["other_specular"]),
                                   CLASS_CODES[s.kind], named)
    classes[ghost] = CLASS_CODES["ghost"]
    # a ghost is free where beams that reached it directly saw it often enough, unknown where
    # only beams through a surface did (behind a wall, nothing seen says the space is free)
    direct_seen = seen - via_seen
    occ[ghost] = np.where(direct_seen[ghost] >= min_seen, 0, -1)
    occ[off_line] = np.where(seen[off_line] >= min_seen, 0, -1)
    occ[sid[0] >= 0] = 100
    discounted = ((blocked_s > 0) | off_line) & (classes == 0)
    return ReflectionMap(grid.cell_m, grid.x0, grid.y0, window, classes, occ, plain, sid[0],
                         tuple(surfaces), attributed, sid[1], discounted)


def _occupancy(hits, seen, hit_scans, occupied_ratio, min_seen, min_hit_scans) -> np.ndarray:
    """``sentinel map``'s rule: int8 -1 unknown, 0 free, 100 occupied."""
    ratio = np.divide(hits, seen, out=np.zeros(seen.shape), where=seen > 0)
    known = seen >= min_seen
    data = np.full(seen.shape, -1, np.int8)
    data[known] = 0
    data[known & (ratio > occupied_ratio) & (hit_scans >= min_hit_scans)] = 100
    return data
