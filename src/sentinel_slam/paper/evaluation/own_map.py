"""The map a robot has: its own, built by `sentinel map` from another run of the same world.

The `mask_own_map` stream masks a run's beams with the map test against a map that no one drew:
a different trial of the same world and condition (another drive, other noise) is simulated,
written as a ROS 2 bag and turned into a reflection-aware map exactly as a user's
``sentinel map BAG --out DIR`` does (the scans placed by the bag's TF chain map -> laser, the
EKF's estimate, never ground truth), and the map file is read back as the user's
``sentinel score --map DIR/map.yaml`` reads it. Beside `mask` (the world's own walls, the best
case) and `mask_mapless` (no map at all), it shows what a robot that mapped its building once gets
downstream. The pose used to score against it is the same localiser-like pose as `mask`'s, so the
two differ by the map alone.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

__all__ = ["MAPPING_TRIAL_OFFSET", "own_map"]

# The mapping run's trial number is the scored run's plus this: the same world and condition,
# never the same random streams (the evaluation's trials are numbered from 0).
MAPPING_TRIAL_OFFSET = 1000

_CACHE: dict[tuple, object] = {}


def own_map(run, params):
    """The GridMap `sentinel map` builds from trial ``run.trial + MAPPING_TRIAL_OFFSET`` of
    `run`'s world (same condition, duration, sensors and seed). Cached per process."""
    from ...apps.mapping import build_map
    from ...ros.maps import load_map_file
    from ...sim import simulate_run, write_bag

    key = (id(run.world), run.condition, run.trial, run.seed)
    hit = _CACHE.get(key)
    if hit is not None:
        return hit
    mapping = simulate_run(run.world, trial=run.trial + MAPPING_TRIAL_OFFSET, seed=run.seed)
    with tempfile.TemporaryDirectory(prefix="sentinel-own-map-") as tmp:
        bag = write_bag(mapping, Path(tmp) / "mapping")
        path, _ = build_map(bag, Path(tmp) / "map", params=params)
        grid = load_map_file(path)
    _CACHE.clear()  # one run at a time: a worker evaluates its tasks in turn
    _CACHE[key] = grid
    return grid
