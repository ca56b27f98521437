"""An occupancy grid handed to the engine is tested through its walls, as the bag and live paths
test it: the same masks as the grid's segment map, not a map that silently tests nothing."""

from __future__ import annotations

import numpy as np

from sentinel_slam.core import Engine
from sentinel_slam.core.grid_map import GridMap
from sentinel_slam.params import get_profile
from sentinel_slam.types import Pose2D, Scan


def _room_grid() -> GridMap:
    occ = np.zeros((80, 80), dtype=np.int8)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = 100  # a 4 m box room, 5 cm cells
    return GridMap(data=occ, resolution_m=0.05, origin=(-2.0, -2.0, 0.0))


def _scan(i: int) -> Scan:
    n = 360
    ang = -np.pi + np.arange(n) * (2 * np.pi / n)
    # the box's walls seen from its centre, then returns from 1 m behind them (a ghost) over a
    # quarter of the scan
    r = np.minimum(1.975 / np.maximum(np.abs(np.cos(ang)), 1e-9),
                   1.975 / np.maximum(np.abs(np.sin(ang)), 1e-9)).astype(np.float32)
    r[:90] += 1.0
    return Scan(stamp_ns=i * 100_000_000, angle_min=-np.pi, angle_increment=2 * np.pi / n,
                range_min=0.1, range_max=12.0, ranges=r, frame="laser")


def _masks(ref_map) -> list[int]:
    params = get_profile("deployment").with_values({"detection.map.enabled": True,
                                                    "gate.mode": "mask"})
    engine = Engine(params)
    engine.set_map(ref_map)
    out = []
    for i in range(5):
        engine.feed_pose(Pose2D(0.0, 0.0, 0.0))
        v = engine.feed_scan(_scan(i))[-1]
        out.append(int(np.sum(~np.isfinite(v.adapted))))
    return out


def test_grid_map_masks_as_its_segment_map():
    grid = _room_grid()
    by_grid = _masks(grid)
    assert by_grid == _masks(grid.to_segment_map())
    assert all(n >= 60 for n in by_grid[1:])  # the phantom quarter is found
