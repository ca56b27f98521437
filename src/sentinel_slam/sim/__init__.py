"""The material-aware simulator: worlds, optics, sensors, robot, faults, runs and bags.

```python
from sentinel_slam.sim import builtin_world, simulate_run, write_bag
world = builtin_world("arena", condition="glass")
run = simulate_run(world, trial=0, seed=0)
write_bag(run, "glass_00", storage="mcap")
```
"""

from __future__ import annotations

from .bag import write_bag
from .depth import DEPTH_PRESETS, DepthSpec
from .lidar import LIDAR_PRESETS, LidarSpec
from .materials import BANDS, BeamEvent, Material, MaterialLibrary, load_materials
from .robot import DEFAULT_VARIABILITY, PathVariability
from .run import TOPICS, ImuSample, OdomSample, SimRun, simulate_run, trial_trajectory
from .world import (
    BUILTIN_WORLDS,
    Tile,
    Wall,
    World,
    builtin_world,
    load_world,
)

__all__ = [
    "BANDS",
    "BUILTIN_WORLDS",
    "DEFAULT_VARIABILITY",
    "DEPTH_PRESETS",
    "LIDAR_PRESETS",
    "TOPICS",
    "BeamEvent",
    "DepthSpec",
    "ImuSample",
    "LidarSpec",
    "Material",
    "MaterialLibrary",
    "OdomSample",
    "PathVariability",
    "SimRun",
    "Tile",
    "Wall",
    "World",
    "builtin_world",
    "load_materials",
    "load_world",
    "simulate_run",
    "trial_trajectory",
    "write_bag",
]
