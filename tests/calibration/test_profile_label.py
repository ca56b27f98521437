"""Every output names the profile it was made with, calibrated runs included (issue 8)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sentinel_slam.apps.live import OUTPUTS, NodeCore
from sentinel_slam.paper import experiment as ex
from sentinel_slam.params import dump_params, get_profile, params_from_yaml
from sentinel_slam.ros import messages as m
from sentinel_slam.types import Scan

S = 1_000_000_000
CALIBRATED = get_profile("deployment").replace(calibration="2 clean bag(s) (test)")
LABEL = "deployment+calibrated"


def test_parameter_file_names_the_label():
    text = dump_params(CALIBRATED)
    assert f"# Profile '{LABEL}'" in text
    assert params_from_yaml(text).profile_label == LABEL


def test_score_result_names_the_label(tmp_path):
    from sentinel_slam.apps.scoring import score_bag
    from sentinel_slam.sim import builtin_world, simulate_run, write_bag

    run = simulate_run(builtin_world("arena", condition="clean").with_duration(3.0), trial=0,
                       seed=0)
    bag = tmp_path / "bag"
    write_bag(run, bag, storage="mcap")
    res = score_bag(bag, None, CALIBRATED, progress=False)
    assert res.profile == LABEL
    assert f"profile {LABEL}" in res.summary()


def test_experiment_summary_names_the_label():
    config = ex.ExperimentConfig(conditions=("clean",), trials=1, duration_s=3.0,
                                 corridor_trials=0, compare_profiles=())
    outputs = [ex.run_one(t) for t in ex.plan(config, CALIBRATED)]
    res = ex.analyse(outputs, config, CALIBRATED)
    assert res.summary["profile"] == LABEL
    from sentinel_slam.paper.analysis.report import render_report

    assert f"Profile `{LABEL}`" in render_report(res.summary)


def test_live_diagnostics_and_status_line_name_the_label():
    items = []
    core = NodeCore(CALIBRATED.with_values({"topics.depth": ""}),
                    lambda k, p: items.append((k, bytes(p))), log=lambda _line: None,
                    mono_ns=lambda: 10 * S, wall_ns=lambda: 1_800_000_000 * S)
    ranges = np.full(360, 2.0, np.float32)
    scan = Scan(ranges, -math.pi, 2 * math.pi / 360, 0.15, 12.0, 1_700_000_000 * S, "laser",
                scan_time=0.1)
    core.handle("scan", m.serialize(m.scan_to_msg(scan)))
    diags = [m.deserialize(p, OUTPUTS["diagnostics"]) for k, p in items if k == "diagnostics"]
    sentinel = [d for d in diags if d.status[0].name == "sentinel"]
    assert sentinel
    values = {kv.key: kv.value for kv in sentinel[-1].status[0].values}
    assert values["profile"] == LABEL
    assert f"| profile {LABEL}" in core.status_line()


@pytest.mark.parametrize("name", ["paper", "deployment"])
def test_uncalibrated_label_is_the_profile_name(name):
    assert get_profile(name).profile_label == name
