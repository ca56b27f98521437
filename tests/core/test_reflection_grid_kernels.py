"""The reflection grid's crossings in the compiled kernels against the numpy path and the plain
loop, and the session map's per-tile entry points against the whole-grid ones."""

from __future__ import annotations

import numpy as np
import pytest

from sentinel_slam.core import kernels
from sentinel_slam.core.reflection_grid import ReflectionGrid

from .conftest import numba_missing
from .test_reflections import RES, P, _reference_counts, _scene

needs_numba = pytest.mark.skipif(numba_missing(), reason="numba is not installed")

NAMES = ("hits", "seen", "hit_scans", "hits_b", "passes_b")


def _grid(scans, tile_cells: int = 64) -> ReflectionGrid:
    g = ReflectionGrid(RES, -3.5, -1.5, direction_bins=P.direction_bins, tile_cells=tile_cells,
                       pass_margin_m=P.pass_margin_m)
    for rays in scans:
        g.add_returns(rays)
    g.update_lines(P.line_radius_cells, P.min_normal_hits, P.narrow_resultant,
                   P.normal_agree_rad)
    for rays in scans:
        g.add_passes(rays)
    return g


@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_crossings_match_the_plain_loop_on_either_path(backend):
    if backend == "numba" and numba_missing():
        pytest.skip("numba is not installed")
    scans = _scene("mirror", seed=5)[::9]
    with kernels.use(backend):
        g = _grid(scans, tile_cells=16)       # small tiles: beams cross many tile edges
    ref = _reference_counts(g, scans)
    for name, want in zip(NAMES, ref, strict=True):
        assert np.array_equal(g.dense(name).astype(np.int64), want), name
    assert ref[4].sum() > 100          # the mirror was crossed: the through rule was exercised


@needs_numba
def test_compiled_crossings_equal_the_numpy_path_tile_for_tile():
    scans = _scene("glass", seed=2)[::4]
    fast, slow = kernels.on_both(lambda: _grid(scans, tile_cells=20))
    assert sorted(fast.tiles) == sorted(slow.tiles)
    for key, t in fast.tiles.items():
        u = slow.tiles[key]
        assert np.array_equal(t.seen, u.seen), key
        assert np.array_equal(t.passes_b, u.passes_b), key


@needs_numba
def test_direction_counts_saturate_on_the_compiled_path():
    scans = _scene("glass", seed=1)[::20]
    with kernels.use("numba"):
        g = _grid(scans)
        for t in g.tiles.values():
            t.passes_b[:] = 65534
        g.add_passes(scans[0])
        g.add_passes(scans[0])
    top = np.concatenate([t.passes_b.ravel() for t in g.tiles.values()])
    assert top.max() == 65535
    assert top.min() == 65534
