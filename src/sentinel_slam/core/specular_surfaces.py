"""Specular surfaces of a reflection grid: which cells return only from near their normal, and
the straight segments they form.

A cell's *signature* (:func:`cell_signature`) compares, per viewing direction, the returns that
ended in it with the beams that passed through it: a pane or a mirror's face returns from a
narrow band of directions around its normal and is crossed from the others. Cells specular to
the same direction of travel are grouped (:func:`specular_groups`; the direction, not the
normal's axis, so two faces back to back stay apart), and each group is cut into runs and
fitted with lines (:func:`find_surfaces`): the :class:`Surface` segments that
:func:`~.reflections.classify` then classes as glass, mirror or other specular.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .reflection_grid import ReflectionGrid

__all__ = ["Surface", "cell_signature", "find_surfaces", "line_share", "segment_cells",
           "signatures", "specular_groups", "two_sided"]


@dataclass(frozen=True, eq=False)
class Surface:
    """One specular surface: a straight segment in the map frame.

    `kind` glass / mirror / other_specular; `p0`, `p1` its ends (m); `normal_rad` the
    direction of the returns that came back from it; `cells` (K, 2) the cell indices (ix, iy)
    it covers; `behind` the returns seen through it, `fold_share` the share of those whose fold
    about its line lands on directly seen structure, `direct_share` the share that land on it
    unfolded; `confidence` in [0, 1]: the share that decided its kind (for a mirror, of the
    behind-returns not on directly seen structure the share that fold onto it; for glass
    the share on directly seen structure, or where few are, one minus the mirror's share;
    0 for other specular)."""

    sid: int
    kind: str
    p0: tuple[float, float]
    p1: tuple[float, float]
    normal_rad: float
    cells: np.ndarray
    behind: int = 0
    fold_share: float = math.nan
    direct_share: float = math.nan
    confidence: float = 0.0

    @property
    def length_m(self) -> float:
        return math.hypot(self.p1[0] - self.p0[0], self.p1[1] - self.p0[1])


def segment_cells(s: Surface, x0: float, y0: float, cell_m: float,
                  window: tuple[int, int, int, int] | None = None) -> np.ndarray:
    """(K, 2) the cells (ix, iy, unique) a surface's segment crosses (a grid origin `x0, y0`,
    cells of `cell_m`), sampled every quarter cell; within `window` when given. The segment's
    ends lie half a cell beyond the returns of its outermost cells (the surface ends anywhere
    in them): it is drawn up to those returns, so its last cell is the one they fell in, not
    the next one past a corner."""
    length = s.length_m
    trim = min(0.5 * cell_m, 0.5 * length) / max(length, 1e-12)
    k = max(math.ceil(length / (0.25 * cell_m)), 1)
    f = trim + (1.0 - 2.0 * trim) * (np.arange(k + 1) / k)
    px = s.p0[0] + f * (s.p1[0] - s.p0[0])
    py = s.p0[1] + f * (s.p1[1] - s.p0[1])
    c = np.unique(np.column_stack([np.floor((px - x0) / cell_m),
                                   np.floor((py - y0) / cell_m)]).astype(np.int64), axis=0)
    if window is not None:
        ix0, iy0, nx, ny = window
        ok = (c[:, 0] >= ix0) & (c[:, 0] < ix0 + nx) & (c[:, 1] >= iy0) & (c[:, 1] < iy0 + ny)
        c = c[ok]
    return c


def two_sided(beams_b: np.ndarray, normal_rad: float, p) -> bool:
    """Whether a run of specular cells (`beams_b` (bins,): the returns and through-crossings
    of its cells summed per direction bin) was crossed obliquely from both sides of its normal
    (`normal_rad`, the direction of the beams it returned): the smaller side holds at least
    `oblique_side_share` of its oblique beams. A robot passing a pane or a mirror sees it
    obliquely ahead and behind; the cells a wall's end or face was drawn into beside the real
    one (pose error) are crossed only by the beams going round it, all turned one way from
    the normal. Judged on the whole run: a pane's last cells, where the path ends beside it,
    are seen from one side only."""
    B = beams_b.shape[0]
    theta = (np.arange(B) + 0.5) * (2.0 * math.pi / B)
    d = _wrap(theta - normal_rad)
    a = np.abs(d)
    o = (a > p.band_rad) & (a <= p.grazing_rad)
    n_left = float(beams_b[o & (d > 0.0)].sum())
    n_right = float(beams_b[o & (d < 0.0)].sum())
    total = n_left + n_right
    return total > 0.0 and min(n_left, n_right) >= p.oblique_side_share * total


def line_share(direct_hits: np.ndarray, rows: np.ndarray, cols: np.ndarray,
               normal_rad: float, reach_cells: int) -> float:
    """Of the direct returns (`direct_hits`, a dense (ny, nx) array) in the cells within
    `reach_cells` of a run's cells (`rows`, `cols`) along its normal, the share within one
    cell: how thin the run's returns are. A pane or a mirror's face is a line; foil's
    multipath haze in front of its face is tens of centimetres deep, and the face itself
    returns just behind it."""
    ny, nx = direct_hits.shape
    ux, uy = math.cos(normal_rad), math.sin(normal_rad)
    cells = {}
    for j in range(-int(reach_cells), int(reach_cells) + 1):
        c = np.floor(cols + 0.5 + j * ux).astype(np.int64)
        r = np.floor(rows + 0.5 + j * uy).astype(np.int64)
        ok = (c >= 0) & (c < nx) & (r >= 0) & (r < ny)
        for rr, cc in zip(r[ok].tolist(), c[ok].tolist(), strict=True):
            cells[(rr, cc)] = min(cells.get((rr, cc), abs(j)), abs(j))
    if not cells:
        return 0.0
    rc = np.array(list(cells.keys()), np.int64)
    dist = np.array(list(cells.values()))
    h = np.maximum(direct_hits[rc[:, 0], rc[:, 1]], 0).astype(np.float64)
    total = h.sum()
    return float(h[dist <= 1].sum() / total) if total > 0 else 0.0


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _axial(d: np.ndarray) -> np.ndarray:
    """Angle to an axis (0..pi/2) of directed angle differences `d`."""
    a = np.abs(_wrap(d))
    return np.minimum(a, math.pi - a)


def cell_signature(hits_b: np.ndarray, passes_b: np.ndarray, normal: np.ndarray, p
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Per cell (rows of the (N, bins) direction counts, `normal` the axis of the cell's
    surface line, rad): is it specular to beams travelling along +normal, and to beams
    travelling along -normal (see the module docstring)? Each side is judged on its own
    beams: a mirror's image of a wall can lie where a real face is, seen from the other
    side. Bins are judged by the incidence of their centre direction; the best pair of
    adjacent bins within the band, with the opposite pair (a pane returns beams from its other
    side too; a mirror's image of a wall is crossed by them), must hold at least
    `peak_return_share` returns."""
    H = hits_b.astype(np.int64)
    P = passes_b.astype(np.int64)
    _n, B = H.shape
    theta = (np.arange(B) + 0.5) * (2.0 * math.pi / B)
    d = theta[None, :] - normal[:, None]
    inc = _axial(d)
    band = inc <= p.band_rad
    obl = (inc > p.band_rad) & (inc <= p.grazing_rad)
    H2 = H + np.roll(H, -1, axis=1)
    P2 = P + np.roll(P, -1, axis=1)
    H2 = H2 + np.roll(H2, -(B // 2), axis=1)
    P2 = P2 + np.roll(P2, -(B // 2), axis=1)
    pair_in = band & np.roll(band, -1, axis=1)
    share2 = np.where(pair_in, H2 / np.maximum(H2 + P2, 1), 0.0)
    peak_ok = share2.max(axis=1) >= p.peak_return_share
    out = []
    for forward in (np.cos(d) > 0.0, np.cos(d) < 0.0):
        h_in = (H * (band & forward)).sum(axis=1)
        o = obl & forward
        h_ob = (H * o).sum(axis=1)
        n_ob = ((H + P) * o).sum(axis=1)
        bins_ob = (((H + P) > 0) & o).sum(axis=1)
        out.append((h_in >= p.min_normal_hits) & peak_ok & (n_ob >= p.min_oblique_beams)
                   & (h_ob <= p.oblique_return_share * n_ob) & (bins_ob >= p.min_oblique_bins))
    return out[0], out[1]


def signatures(grid: ReflectionGrid, p, window) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Dense specular flags per side (beams along +normal, along -normal) and the cells'
    surface-line normals (rad) over `window`, tile by tile."""
    ix0, iy0, nx, ny = window
    spec = np.zeros((2, ny, nx), bool)
    normal = np.zeros((ny, nx))
    T = grid.T
    for (tx, ty), t in grid.tiles.items():
        # judged on the returns that reached the cell directly: a mirror's image of a wall
        # is returned from only the few directions its fold works and crossed from every
        # other, as a pane is, but every one of its returns came through the mirror
        # ... and without the returns of beams that went through opaque structure before
        # them (ReflectionGrid.attribute): foil's or a pane's image of a wall, drawn beyond
        # the surface that folded it, is returned and crossed as a pane is
        direct = t.hits - t.via_hits - t.blocked_hits
        cand = np.flatnonzero((direct >= p.min_normal_hits) & np.isfinite(t.line[:, 2]))
        if cand.size == 0:
            continue
        nrm = np.arctan2(t.line[cand, 3], t.line[cand, 2])
        hb = t.hits_b[cand].astype(np.int64) - t.via_hits_b[cand]
        if t.blocked_hits_b is not None:
            hb -= t.blocked_hits_b[cand]
        sides = cell_signature(np.maximum(hb, 0), t.passes_b[cand], nrm, p)
        r, c = np.divmod(cand, T)
        gx, gy = tx * T + c - ix0, ty * T + r - iy0
        ok = (gx >= 0) & (gx < nx) & (gy >= 0) & (gy < ny)
        for k, sd in enumerate(sides):
            spec[k, gy[ok & sd], gx[ok & sd]] = True
        normal[gy[ok], gx[ok]] = nrm[ok]
    return spec[0], spec[1], normal


def specular_groups(rows: np.ndarray, cols: np.ndarray, side: np.ndarray, shape, agree_rad: float
            ) -> np.ndarray:
    """Group label per specular entry (cell `rows, cols`, `side` the direction, rad, of the
    beams the cell is specular to; a cell holds one entry per side at most): entries of
    neighbouring cells (8-neighbours) join when their sides agree within `agree_rad`, as
    directions, not axes (a mirror's face and the image of the opposite wall can lie on one
    line, one returned by beams travelling one way, the other by beams travelling the other
    way; a cell's line normal, an axis, may point either way along it)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    k = rows.size
    ny, nx = shape
    # two layers: an entry goes in the first free one of its cell
    index = np.full((2, ny, nx), -1, np.int64)
    _, pos = np.unique(rows * nx + cols, return_index=True)
    first = np.zeros(k, bool)
    first[pos] = True
    index[0, rows[first], cols[first]] = np.flatnonzero(first)
    index[1, rows[~first], cols[~first]] = np.flatnonzero(~first)
    a_list, b_list = [], []
    for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):
        r2, c2 = rows + dr, cols + dc
        inside = (r2 >= 0) & (r2 < ny) & (c2 >= 0) & (c2 < nx)
        for layer in (0, 1):
            j = np.full(k, -1, np.int64)
            j[inside] = index[layer, r2[inside], c2[inside]]
            ok = j >= 0
            ok[ok] &= np.abs(_wrap(side[ok] - side[j[ok]])) <= agree_rad
            a_list.append(np.flatnonzero(ok))
            b_list.append(j[ok])
    a, b = np.concatenate(a_list), np.concatenate(b_list)
    g = coo_matrix((np.ones(a.size), (a, b)), shape=(k, k))
    _, label = connected_components(g, directed=False)
    return label


def _runs(s: np.ndarray, gap: float) -> list[np.ndarray]:
    """Indices of `s` split where sorted neighbours are more than `gap` apart."""
    order = np.argsort(s, kind="stable")
    cut = np.flatnonzero(np.diff(s[order]) > gap) + 1
    return np.split(order, cut)


def _lines(x, y, w, axis: float, p, res: float) -> list[np.ndarray]:
    """Straight runs in one group of cells (positions x, y, weights w, their common normal
    axis): repeatedly the densest band of offsets along the normal, `max_surface_spread_m`
    either side, split where its cells leave a gap of more than one cell along it; runs of
    at least `min_surface_cells` cells. Indices into x."""
    nx, ny = math.cos(axis), math.sin(axis)
    off = x * nx + y * ny
    along = -x * ny + y * nx
    left = np.arange(x.size)
    out: list[np.ndarray] = []
    half = p.max_surface_spread_m
    while left.size >= p.min_surface_cells:
        o, ww = off[left], w[left]
        # the weight within +-half of each cell's offset; the best one's band
        dens = np.array([ww[np.abs(o - v) <= half].sum() for v in o])
        centre = o[int(np.argmax(dens))]
        band = np.abs(o - centre) <= half
        inl = left[band]
        if inl.size < p.min_surface_cells:
            break
        for run in _runs(along[inl], 1.5 * res):
            if run.size >= p.min_surface_cells:
                out.append(inl[run])
        left = left[~band]
    return out


def find_surfaces(grid: ReflectionGrid, p, window, spec_pos, spec_neg, normal, *,
                  both_sides: bool = False) -> list[Surface]:
    """Straight one-sided segments through the specular cells, each side on its own: groups
    of neighbours whose normals agree, then straight runs within each (:func:`_lines`) and a
    weighted line fit of the mean return position of the run's cells; none whose segment
    the laser itself crossed (within a cell). A surface's `normal_rad` is the direction of
    the beams it returned. `both_sides`: only runs crossed obliquely from both sides of their
    normal (:func:`two_sided`); that needs every crossing judged against the lines of all the
    returns, as ``sentinel map`` judges a recording's (online, a pane passed once is crossed,
    against the lines known at the time, only by the beams behind the robot)."""
    ix0, iy0, _, _ = window
    out: list[Surface] = []
    # where the robot drove: a segment whose line it crossed within its extent is no pane
    # (a mirror's image of a wall lies in the room the robot is in)
    from scipy.ndimage import binary_dilation

    driven = binary_dilation(grid.dense("laser", window), iterations=1)
    hits_all = grid.dense("hits", window)
    mom_all = grid.dense("mom", window)
    # per cell and direction, the direct returns and the through-crossings (two_sided)
    beams_all = (grid.dense("hits_b", window).astype(np.int64)
                 - grid.dense("via_hits_b", window) + grid.dense("passes_b", window)
                 ) if both_sides else None
    direct_all = (hits_all - grid.dense("via_hits", window)
                  - grid.dense("blocked_hits", window)) if both_sides else None
    reach = max(round(grid.pass_margin_m / grid.cell_m), 1)
    res = grid.cell_m
    # one entry per cell and side it is specular to, the side as the direction of its beams
    rp, cp = np.nonzero(spec_pos)
    rn, cn = np.nonzero(spec_neg)
    rows, cols = np.concatenate([rp, rn]), np.concatenate([cp, cn])
    side = np.mod(np.concatenate([normal[rp, cp], normal[rn, cn] + math.pi]), 2 * math.pi)
    if rows.size:
        label = specular_groups(rows, cols, side, spec_pos.shape, p.normal_agree_rad)
        hits = hits_all[rows, cols].astype(np.float64)
        mom = mom_all[rows, cols]
        px = grid.x0 + (cols + ix0) * res + mom[:, 2] / np.maximum(hits, 1)
        py = grid.y0 + (rows + iy0) * res + mom[:, 3] / np.maximum(hits, 1)
        for g in np.unique(label):
            grp = np.flatnonzero(label == g)
            if grp.size < p.min_surface_cells:
                continue
            nr = normal[rows[grp], cols[grp]]
            axis = 0.5 * math.atan2((hits[grp] * np.sin(2 * nr)).sum(),
                                    (hits[grp] * np.cos(2 * nr)).sum())
            for run in _lines(px[grp], py[grp], hits[grp], axis, p, res):
                m = grp[run]
                w = hits[m]
                x, y = px[m], py[m]
                cx, cy = np.average(x, weights=w), np.average(y, weights=w)
                cov = np.cov(np.vstack([x - cx, y - cy]), aweights=w, bias=True)
                evals, evecs = np.linalg.eigh(cov)
                tx, ty = evecs[0, 1], evecs[1, 1]          # principal direction
                if math.sqrt(max(evals[0], 0.0)) > p.max_surface_spread_m:
                    continue
                s = (x - cx) * tx + (y - cy) * ty
                lo, hi = s.min() - 0.5 * res, s.max() + 0.5 * res
                # across the line, towards where the side's beams travel
                nrm = math.atan2(tx, -ty)
                if math.cos(nrm - math.atan2(np.sin(side[m]).sum(), np.cos(side[m]).sum())) < 0:
                    nrm += math.pi
                if both_sides and not two_sided(beams_all[rows[m], cols[m]].sum(axis=0),
                                                nrm, p):
                    continue
                if both_sides and line_share(direct_all, rows[m], cols[m], nrm,
                                             reach) < p.line_return_share:
                    continue
                k = max(math.ceil((hi - lo) / (0.25 * res)), 1)
                f = lo + (hi - lo) * (np.arange(k + 1) / k)
                sx, sy = grid.cell_of(cx + f * tx, cy + f * ty)
                sx, sy = sx - ix0, sy - iy0
                ok = (sx >= 0) & (sx < driven.shape[1]) & (sy >= 0) & (sy < driven.shape[0])
                if driven[sy[ok], sx[ok]].any():
                    continue
                cells = np.column_stack([cols[m] + ix0, rows[m] + iy0]).astype(np.int64)
                out.append(Surface(len(out), "other_specular", (cx + lo * tx, cy + lo * ty),
                                   (cx + hi * tx, cy + hi * ty),
                                   float(np.mod(nrm, 2 * math.pi)), cells))
    return out
