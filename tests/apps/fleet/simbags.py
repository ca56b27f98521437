"""A small simulated fleet for the integration tests, built on the Dask workers in parallel.

Short runs (10 s) with the 424x240 depth preset keep a dozen bags to a few seconds per core; the
module is pickled by value so the workers need not import the tests.
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path
from typing import Any

import cloudpickle

cloudpickle.register_pickle_by_value(sys.modules[__name__])

DURATION_S = 10.0
DEPTH_PRESET = "d435i_424x240"

# name -> (condition, trial, storage, layout, extra): layout "dir" = bag directory,
# "file" = a bare .mcap file; extra "lidar-only" = no depth camera, "dropout" = a 2.5 s USB
# dropout from t = 4 s.
FLEET: dict[str, tuple[str, int, str, str, str]] = {
    "r1/clean_00": ("clean", 0, "mcap", "dir", ""),
    "r1/glass_00": ("glass", 0, "sqlite3", "dir", ""),
    "r1/mirror_00": ("mirror", 0, "mcap", "file", ""),
    "r1/shining_00": ("shining", 0, "mcap", "dir", "dropout"),
    "r2/clean_01": ("clean", 1, "sqlite3", "dir", ""),
    "r2/glass_01": ("glass", 1, "mcap", "file", ""),
    "r2/mixed_00": ("mixed", 0, "mcap", "dir", ""),
    "r2/glass_02": ("glass", 2, "mcap", "dir", "lidar-only"),
    "r3/clean_02": ("clean", 2, "mcap", "file", "dropout"),
    "r3/mirror_01": ("mirror", 1, "sqlite3", "dir", ""),
    "r3/shining_01": ("shining", 1, "mcap", "dir", ""),
}
CORRUPT = "r3/corrupt"  # a truncated copy of r1/mirror_00.mcap


def make_sim_bag(root: str, name: str) -> str:
    """Simulate one bag of FLEET under `root`; returns its path."""
    from sentinel_slam.sim import builtin_world, simulate_run, write_bag
    from sentinel_slam.sim.world import FaultSpec

    condition, trial, storage, layout, extra = FLEET[name]
    world = builtin_world("arena", condition=condition).with_duration(DURATION_S)
    world = world.with_sensors(depth_preset=DEPTH_PRESET, depth_enabled=extra != "lidar-only")
    if extra == "dropout":
        world = world.with_faults(FaultSpec(dropouts=((4.0, 2.5),)))
    run = simulate_run(world, trial=trial, seed=0)
    target = Path(root) / name
    target.parent.mkdir(parents=True, exist_ok=True)
    if layout == "dir":
        return str(write_bag(run, target, storage=storage))
    tmp = Path(root) / ".build" / name.replace("/", "_")
    tmp.parent.mkdir(parents=True, exist_ok=True)
    write_bag(run, tmp, storage=storage)
    bare = target.with_suffix(".mcap")
    shutil.move(str(next(tmp.glob("*.mcap"))), bare)
    return str(bare)


def build_sim_fleet(root: Path, client: Any) -> dict[str, Path]:
    """All FLEET bags plus the corrupt one; returns batch name -> input path."""
    futures = client.map(make_sim_bag, [str(root)] * len(FLEET), list(FLEET), pure=False)
    paths = {name: Path(p) for name, p in zip(FLEET, client.gather(futures), strict=True)}
    shutil.rmtree(root / ".build", ignore_errors=True)
    good = paths["r1/mirror_00"]
    data = good.read_bytes()
    corrupt = (root / CORRUPT).with_suffix(".mcap")
    corrupt.write_bytes(data[: len(data) // 2])
    paths[CORRUPT] = corrupt
    return {name.replace("/", "__"): p for name, p in paths.items()}
