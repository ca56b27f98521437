"""The session map on small synthetic scenes: a pane found, a clean room without one, bounded
memory, keyframes by travel, the reflections grid's values."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from sentinel_slam.core.session_map import (
    REFLECTION_SPECULAR,
    SessionMap,
    is_session_map,
    reflections_data,
)
from sentinel_slam.params import get_profile

from .session_scenes import PANE, drive, scan_rays, walls

P = get_profile("deployment")


def _session(**kw) -> SessionMap:
    sp = dataclasses.replace(P.session_map, enabled=True, **kw)
    return SessionMap(sp, P.detection.reflections)


def _fed(glass: bool, passes: int = 1, **kw) -> SessionMap:
    sm = _session(**kw)
    scene = walls(glass)
    for x, y in drive(passes):
        rays, _ = scan_rays(x, y, scene)
        sm.observe(rays, x, y)
    return sm


def _cells(grid, value):
    rows, cols = np.nonzero(grid.data == value)
    x, y = grid.to_map(cols + 0.5, rows + 0.5)
    return np.column_stack([x, y])


def test_a_pane_seen_from_a_passing_robot_is_specular_and_occupied():
    sm = _fed(glass=True)
    snap = sm.refresh(0, force=True)
    assert snap is not None
    assert snap.reflections.frame == "odom"
    spec = _cells(snap.reflections, REFLECTION_SPECULAR)
    assert spec.shape[0] > 0
    # every specular cell lies on the pane (within a cell and a half of its line)
    x0, y0, x1, _ = PANE
    assert np.all(np.abs(spec[:, 1] - y0) <= 0.075)
    assert np.all((spec[:, 0] >= x0 - 0.1) & (spec[:, 0] <= x1 + 0.1))
    # the pane is drawn along most of its length and is occupied in the detector's map
    covered = np.unique(np.floor(spec[:, 0] / 0.05))
    assert covered.size >= 0.6 * (x1 - x0) / 0.05
    occ = snap.occupancy
    col, row = occ.to_grid(spec[:, 0], spec[:, 1])
    assert np.all(occ.data[np.floor(row).astype(int), np.floor(col).astype(int)] == 100)


def test_a_clean_room_has_no_specular_cell():
    snap = _fed(glass=False, passes=2).refresh(0, force=True)
    assert snap is not None
    assert snap.specular_cells == 0
    assert not np.any(snap.reflections.data == REFLECTION_SPECULAR)
    # the walls are known: seen cells are 0, unseen -1
    assert np.any(snap.reflections.data == 0)
    assert np.any(snap.reflections.data == -1)


def test_reflections_values_follow_the_classes():
    classes = np.array([[0, 1, 2], [3, 4, 0]], np.uint8)
    occ = np.array([[-1, 100, 100], [0, 100, 0]], np.int8)
    assert reflections_data(classes, occ).tolist() == [[-1, 100, 100], [0, 100, 0]]


def test_keyframes_by_travel_only():
    sm = _session(keyframe_m=0.2)
    rays, _ = scan_rays(1.0, 1.5, walls(False))
    assert sm.observe(rays, 1.0, 1.5)
    for _ in range(20):                     # standing still (or turning in place)
        assert not sm.observe(rays, 1.0, 1.5)
    assert not sm.observe(rays, 1.1, 1.5)
    assert sm.observe(rays, 1.25, 1.5)
    assert sm.keyframes == 2
    assert sm.odometer_m == pytest.approx(0.25)


def test_refresh_waits_for_refresh_s_and_new_keyframes():
    sm = _fed(glass=False, refresh_s=2.0)
    assert sm.refresh(10_000_000_000) is not None
    assert sm.refresh(11_000_000_000) is None          # nothing new
    rays, _ = scan_rays(3.0, 2.0, walls(False))
    sm.observe(rays, 3.0, 2.0)
    assert sm.refresh(11_000_000_000) is None          # too soon
    assert sm.refresh(12_000_000_001) is not None


def test_memory_is_bounded_by_radius_and_cap():
    """A long drive: tiles far behind are dropped, and the cap holds."""
    sm = _session(radius_m=6.0, max_mb=8.0, keyframe_m=0.5)
    scene = walls(False)
    peak = 0
    for k in range(120):                    # 60 m east, the room's scan shifted along
        x = 1.0 + 0.5 * k
        rays, _ = scan_rays(4.0, 1.5, scene)
        shifted = dataclasses.replace(rays, ox=rays.ox + x - 4.0, ex=rays.ex + x - 4.0)
        sm.observe(shifted, x, 1.5)
        peak = max(peak, sm.nbytes)
    assert sm.dropped_tiles > 0
    assert peak <= 8e6 + next(iter(sm.grid.tiles.values())).nbytes
    side = sm.grid.T * sm.grid.cell_m
    for tx, ty in sm.grid.tiles:
        cx, cy = (tx + 0.5) * side, (ty + 0.5) * side
        assert np.hypot(cx - 60.5, cy - 1.5) <= 6.0


def test_evidence_older_than_max_travel_is_forgotten():
    sm = _session(max_travel_m=3.0, keyframe_m=0.1)
    scene = walls(False)
    for x, y in drive(1):
        rays, _ = scan_rays(x, y, scene)
        sm.observe(rays, x, y)
    # 6 m travelled: every tile still held was created within the last 3 m of travel
    assert sm.dropped_tiles > 0
    assert all(sm.odometer_m - b <= 3.0 for b in sm._born.values())


def test_session_flag():
    assert not is_session_map(None)
    assert not is_session_map(object())
