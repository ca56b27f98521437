"""The `mask_own_map` stream: the map test against the map `sentinel map` makes of another trial
of the same world (no one's drawn map), beside the reference-map mask."""

from __future__ import annotations

import numpy as np

from sentinel_slam.core.grid_map import GridMap
from sentinel_slam.paper.evaluation.own_map import MAPPING_TRIAL_OFFSET, own_map
from sentinel_slam.paper.evaluation.streams import STREAMS, StreamContext
from sentinel_slam.params import get_profile
from sentinel_slam.sim import builtin_world, simulate_run


def test_own_map_masks_the_glass_beams_the_reference_map_masks():
    # a mapping run that drives past the panes, not only towards them: `sentinel map` draws a
    # surface crossed obliquely from both sides of its normal (a 12 s run masks a sixth of
    # what the reference map does, a 30 s one over half)
    run = simulate_run(builtin_world("arena", condition="glass").with_duration(30.0), trial=0,
                       seed=3)
    params = get_profile("paper")
    grid = own_map(run, params)
    assert isinstance(grid, GridMap)
    assert own_map(run, params) is grid  # built once per run
    assert MAPPING_TRIAL_OFFSET > 0
    ctx = StreamContext(run, params)
    wrong = run.corrupted_beams(0.05)
    raw_inf = np.array([~np.isfinite(s.ranges) for s in run.scans])

    def masked(name: str) -> np.ndarray:
        out = STREAMS[name].build(ctx)
        return np.array([~np.isfinite(r) for r in out]) & ~raw_inf

    own, ref = masked("mask_own_map"), masked("mask")
    assert own.sum() > 0.5 * ref.sum() > 0
    # what the own map masks is mostly wrong beams, as the reference map's mask is
    assert (own & wrong).sum() / own.sum() > 0.8
