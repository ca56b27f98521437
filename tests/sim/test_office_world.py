"""The office world: building scale, failure surfaces in view for part of the path only."""

from __future__ import annotations

import numpy as np

from sentinel_slam.sim import simulate_run
from sentinel_slam.sim.run import trial_trajectory
from sentinel_slam.sim.world import builtin_world


def test_office_has_each_failure_material_and_a_clean_twin():
    w = builtin_world("office")
    mats = {x.material for x, f in zip(w.walls, w.failure_wall_mask(), strict=True) if f}
    assert mats == {"glass", "mirror", "foil"}
    clean = w.with_condition("clean")
    assert not clean.failure_wall_mask().any()
    assert [x.name for x in clean.walls] == [x.name for x in w.walls]


def test_trials_drive_different_paths_that_keep_clear_of_walls():
    w = builtin_world("office")
    ends = []
    for t in range(3):
        tr, _ = trial_trajectory(w, t, 0)
        ts = np.arange(0.0, w.duration_s, 0.5)
        x, y, *_ = tr.sample(ts)
        assert 0.3 < x.min() < x.max() < 23.7
        assert 0.3 < y.min() < y.max() < 13.7
        ends.append((x[40], y[40]))
    assert len({(round(a, 3), round(b, 3)) for a, b in ends}) == 3


def test_failure_surfaces_are_in_view_for_part_of_the_run_only():
    run = simulate_run(builtin_world("office").with_sensors(depth_enabled=False)
                       .with_duration(40.0), 0, 0)
    share = (run.failure_beams() & run.corrupted_beams()).mean(axis=1)
    on = share >= 0.05
    assert 0.2 < on.mean() < 0.9    # positives and negatives inside one run
