"""The reflection grid's crossings in the compiled kernels against the numpy path and the plain
loop, and the session map's per-tile entry points against the whole-grid ones."""

from __future__ import annotations

import numpy as np
import pytest

from sentinel_slam.core import kernels
from sentinel_slam.core.reflection_grid import ReflectionGrid
from sentinel_slam.core.tile_lines import refit_lines, tiles_to_refit

from .conftest import numba_missing
from .test_reflections import RES, P, reference_counts, scene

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
    scans = scene("mirror", seed=5)[::9]
    with kernels.use(backend):
        g = _grid(scans, tile_cells=16)       # small tiles: beams cross many tile edges
    ref = reference_counts(g, scans)
    for name, want in zip(NAMES, ref, strict=True):
        assert np.array_equal(g.dense(name).astype(np.int64), want), name
    assert ref[4].sum() > 100          # the mirror was crossed: the through rule was exercised


@needs_numba
def test_compiled_returns_and_crossings_equal_the_numpy_path_tile_for_tile():
    scans = scene("glass", seed=2)[::4]
    fast, slow = kernels.on_both(lambda: _grid(scans, tile_cells=20))
    # the same tiles, created in the same order (the memory cap drops by distance, ties in
    # that order)
    assert list(fast.tiles) == list(slow.tiles)
    for key, t in fast.tiles.items():
        u = slow.tiles[key]
        for name in ("hits", "seen", "hit_scans", "hits_b", "passes_b", "laser", "mom",
                     "line"):
            assert getattr(t, name).tobytes() == getattr(u, name).tobytes(), (key, name)


@needs_numba
def test_direction_counts_saturate_on_the_compiled_path():
    scans = scene("glass", seed=1)[::20]
    with kernels.use("numba"):
        g = _grid(scans)
        for t in g.tiles.values():
            t.passes_b[:] = 65534
        g.add_passes(scans[0])
        g.add_passes(scans[0])
    top = np.concatenate([t.passes_b.ravel() for t in g.tiles.values()])
    assert top.max() == 65535
    assert top.min() == 65534


def _returns_only(scans, tile_cells: int) -> ReflectionGrid:
    g = ReflectionGrid(RES, -3.5, -1.5, direction_bins=P.direction_bins, tile_cells=tile_cells,
                       pass_margin_m=P.pass_margin_m)
    for rays in scans:
        g.add_returns(rays)
    return g


def _lines(g) -> dict:
    return {k: t.line.copy() for k, t in g.tiles.items()}


@pytest.mark.parametrize("kind", ["glass", "mirror", None])
def test_tile_lines_follow_the_whole_grid_rule(kind):
    """Refitting every tile gives update_lines' lines: the same cells have one, and the
    lines agree to rounding (positions from each cell's corner, not the window's)."""
    g = _returns_only(scene(kind, seed=3)[::5], tile_cells=16)
    args = (P.line_radius_cells, P.min_normal_hits, P.narrow_resultant, P.normal_agree_rad)
    g.update_lines(*args)
    whole = _lines(g)
    refit_lines(g, sorted(g.tiles), *args)
    tiled = _lines(g)
    assert sum(np.isfinite(v[:, 0]).sum() for v in whole.values()) > 500
    for k, v in whole.items():
        assert np.array_equal(np.isfinite(v), np.isfinite(tiled[k])), k
        np.testing.assert_allclose(tiled[k], v, rtol=0, atol=1e-8, err_msg=str(k))


@needs_numba
def test_tile_lines_are_the_same_on_either_path():
    g = _returns_only(scene("glass", seed=4)[::6], tile_cells=16)
    args = (P.line_radius_cells, P.min_normal_hits, P.narrow_resultant, P.normal_agree_rad)

    def run():
        refit_lines(g, sorted(g.tiles), *args)
        return _lines(g)

    fast, slow = kernels.on_both(run)
    for k, v in fast.items():
        assert v.tobytes() == slow[k].tobytes(), k


def test_tile_lines_of_a_tile_do_not_depend_on_the_tiles_far_from_it():
    """A tile's lines depend on itself and its neighbours' borders only: fitting it alone
    gives the lines fitting all gives, to the bit."""
    g = _returns_only(scene("mirror", seed=2)[::5], tile_cells=16)
    args = (P.line_radius_cells, P.min_normal_hits, P.narrow_resultant, P.normal_agree_rad)
    refit_lines(g, sorted(g.tiles), *args)
    want = _lines(g)
    for t in g.tiles.values():
        t.line[:] = 0.0
    for key in sorted(g.tiles)[::3]:
        refit_lines(g, [key], *args)
        assert want[key].tobytes() == g.tiles[key].line.tobytes(), key
    assert tiles_to_refit([(0, 0)], {(0, 0): 1, (1, 1): 1, (2, 0): 1}) == [(0, 0), (1, 1)]


def test_the_session_refits_exactly_the_tiles_whose_lines_changed():
    """Over a drive with tiles dropped behind the robot, the session's lines after each
    refresh (only the tiles its keyframes or drops touched refitted) are those of refitting
    every held tile."""
    import dataclasses

    from sentinel_slam.core.session_map import SessionMap
    from sentinel_slam.params import get_profile

    from .session_scenes import scan_rays, walls

    prof = get_profile("deployment")
    sp = dataclasses.replace(prof.session_map, enabled=True, radius_m=5.0, keyframe_m=0.3)
    refl = dataclasses.replace(prof.detection.reflections, tile_cells=16)
    sm = SessionMap(sp, refl)
    scene = walls(True)
    args = (refl.line_radius_cells, refl.min_normal_hits, refl.narrow_resultant,
            refl.normal_agree_rad)
    refits = 0
    for k in range(40):
        x = 1.0 + 0.15 * k
        rays, _ = scan_rays(x, 1.5, scene, n_beams=720)
        sm.observe(rays, x, 1.5)
        if k % 5 == 4:
            sm.refresh(k, force=True)
            held = _lines(sm.grid)
            refit_lines(sm.grid, sorted(sm.grid.tiles), *args)
            for key, v in _lines(sm.grid).items():
                assert v.tobytes() == held[key].tobytes(), (k, key)
            refits += 1
    assert sm.dropped_tiles > 0
    assert refits == 8
