"""Surface lines refitted tile by tile: :meth:`~.reflection_grid.ReflectionGrid.update_lines`'s
rule for the tiles a session's keyframes changed, not the whole grid.

A cell's line depends on the returns of the cells within `radius_cells` of it, so a tile's
lines change only where returns were added to it or to the border of a neighbour, or where a
neighbour was dropped. :func:`refit_lines` fits the lines of given tiles; the caller names the
tiles whose returns changed (:func:`tiles_to_refit` adds their neighbours). The rule is
``update_lines``': only a cell with returns has a line; its returns narrow and about the
normal of the line the cells around draw: the line through their mean position across their
mean direction; else the line through the returns of the cells around it, across their
principal direction, where those hold at least `min_hits`.

The sums over the cells around each cell are taken from the cell's own corner, term by term
in a fixed order (the compiled kernel, ``refl_line_sums``, adds the same terms in the same
order as the numpy path here), not from a prefix sum over the whole grid: the result of a tile
then does not depend on which other tiles are held, so refitting a few tiles gives what
refitting all would. ``update_lines`` measures positions from the grid's window corner (metres
away: its variances lose digits to cancellation), so the two agree to rounding, not to the bit:
the same cells get a line, and the lines agree within 1e-8 (tested; 2e-9 on the test scenes),
their normals up to the sign where the cells around lie along a grid axis (there the sign of a
rounding-level covariance picks it, in either fit; a normal is an axis to the crossing rule and
to the surfaces' grouping, which take both sides).
"""

from __future__ import annotations

import numpy as np

from . import kernels

__all__ = ["refit_lines", "tiles_to_refit"]


def tiles_to_refit(changed, tiles) -> list[tuple[int, int]]:
    """The held tiles among `changed` (tile keys whose returns changed, or that were dropped)
    and their 8 neighbours, sorted."""
    out = set()
    for tx, ty in changed:
        for dy in (-1, 0, 1):
            for dx in (-1, 0, 1):
                key = (tx + dx, ty + dy)
                if key in tiles:
                    out.add(key)
    return sorted(out)


def _padded(grid, key, k: int) -> tuple[np.ndarray, np.ndarray]:
    """The tile's hits (float) and moments with the `k`-cell border of its neighbours around
    them (zero where a neighbour is not held)."""
    T = grid.T
    P = T + 2 * k
    hpad = np.zeros((P, P))
    mpad = np.zeros((P, P, 7))
    tx, ty = key
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            t = grid.tiles.get((tx + dx, ty + dy))
            if t is None:
                continue
            # the neighbour's cells that land in the padded block (its rows start at
            # k + dy * T there)
            r0, c0 = k + dy * T, k + dx * T
            r_a, r_b = max(r0, 0), min(r0 + T, P)
            c_a, c_b = max(c0, 0), min(c0 + T, P)
            h = t.hits.reshape(T, T)
            m = t.mom.reshape(T, T, 7)
            hpad[r_a:r_b, c_a:c_b] = h[r_a - r0:r_b - r0, c_a - c0:c_b - c0]
            mpad[r_a:r_b, c_a:c_b] = m[r_a - r0:r_b - r0, c_a - c0:c_b - c0]
    return hpad, mpad


def _sums_numpy(hpad, mpad, rows, cols, k: int, cell_m: float) -> np.ndarray:
    """(K, 6) per cell: sum of returns, of x, y, xx, yy, xy over the cells around it (the
    numpy path of the compiled ``refl_line_sums``: the same terms, the same order)."""
    acc = [np.zeros(rows.size) for _ in range(6)]
    for dj in range(-k, k + 1):
        dy = dj * cell_m
        for di in range(-k, k + 1):
            dx = di * cell_m
            r, c = rows + k + dj, cols + k + di
            h = hpad[r, c]
            m = mpad[r, c]
            su, sv = m[:, 2], m[:, 3]
            acc[0] = acc[0] + h
            acc[1] = acc[1] + (h * dx + su)
            acc[2] = acc[2] + (h * dy + sv)
            acc[3] = acc[3] + (h * dx * dx + 2.0 * dx * su + m[:, 4])
            acc[4] = acc[4] + (h * dy * dy + 2.0 * dy * sv + m[:, 5])
            acc[5] = acc[5] + (h * dx * dy + dx * sv + dy * su + m[:, 6])
    return np.column_stack(acc)


def refit_lines(grid, keys, radius_cells: int = 2, min_hits: int = 3,
                narrow_resultant: float = 0.9, agree_rad: float = 0.5236) -> None:
    """Fit the surface lines of the tiles `keys` (held tiles of `grid`; the parameters as
    :meth:`~.reflection_grid.ReflectionGrid.update_lines`)."""
    k = int(radius_cells)
    T = grid.T
    res = grid.cell_m
    compiled = kernels.compiled()
    for key in keys:
        tile = grid.tiles[key]
        tile.line[:] = np.nan
        cells = np.flatnonzero(tile.hits > 0)
        if cells.size == 0:
            continue
        rows, cols = np.divmod(cells, T)
        hpad, mpad = _padded(grid, key, k)
        if compiled is not None:
            box = np.empty((cells.size, 6))
            compiled.refl_line_sums(hpad, mpad, rows, cols, k, res, box)
        else:
            box = _sums_numpy(hpad, mpad, rows, cols, k, res)
        h = tile.hits[cells].astype(np.float64)
        m = tile.mom[cells]
        n = box[:, 0]
        with np.errstate(invalid="ignore", divide="ignore"):
            mx, my = box[:, 1] / n, box[:, 2] / n
            vxx = box[:, 3] / n - mx * mx
            vyy = box[:, 4] / n - my * my
            vxy = box[:, 5] / n - mx * my
            along = 0.5 * np.arctan2(2.0 * vxy, vxx - vyy)
            lx, ly = -np.sin(along), np.cos(along)
            rlen = np.hypot(m[:, 0], m[:, 1])
            agree = np.abs(m[:, 0] * lx + m[:, 1] * ly) >= np.cos(agree_rad) * rlen
            narrow = (h >= min_hits) & (rlen >= narrow_resultant * h) \
                & (agree | ~(n >= min_hits))
            mx = np.where(narrow, m[:, 2] / h, mx)
            my = np.where(narrow, m[:, 3] / h, my)
            lx = np.where(narrow, m[:, 0] / rlen, lx)
            ly = np.where(narrow, m[:, 1] / rlen, ly)
        ok = narrow | (n >= min_hits)
        gx = key[0] * T + cols
        gy = key[1] * T + rows
        sel = cells[ok]
        tile.line[sel, 0] = (grid.x0 + gx[ok] * res) + mx[ok]
        tile.line[sel, 1] = (grid.y0 + gy[ok] * res) + my[ok]
        tile.line[sel, 2] = lx[ok]
        tile.line[sel, 3] = ly[ok]
