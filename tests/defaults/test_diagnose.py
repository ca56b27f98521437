"""The not-passed warning: synthetic verdicts per cause, and the real recordings."""

from __future__ import annotations

import json

import numpy as np
import pytest

from real_recordings import real_recording
from sentinel_slam.apps.diagnose import Diagnoser, diagnose
from sentinel_slam.apps.scoring import score_bag
from sentinel_slam.cli import main
from sentinel_slam.params import get_profile
from sentinel_slam.types import GateState, Verdict, VerdictKind

PAPER, DEPLOY = get_profile("paper"), get_profile("deployment")


def _v(params, *, v=1.0, s=1.0, r_cross=None, n_compare=0, gate=GateState.DEGRADED,
       variance=0.1, reason="", kind=VerdictKind.SCAN, r=None):
    """A verdict whose scores follow the formulas from (v, s, R_cross)."""
    g = params.geometric
    r_geo = g.alpha * min(1.0, v / g.validity_floor) + (1 - g.alpha) * s
    if r_cross is None:
        reason = "; ".join(x for x in (reason, "lidar-only") if x)
        rr = r_geo
    else:
        b = params.fusion.beta
        rr = b * r_geo + (1 - b) * r_cross
    return Verdict(stamp_ns=0, r_geo=r_geo, r_cross=r_cross or 0.0, r=rr if r is None else r,
                   validity=v, variance=variance, n_beams=360, n_valid=int(360 * v),
                   n_compare=n_compare, n_agree=0, gate=gate, reason=reason, kind=kind)


def _tick():
    return Verdict(stamp_ns=0, r_geo=0.0, r_cross=0.0, r=0.0, validity=0.0, variance=0.0,
                   n_beams=0, n_valid=0, n_compare=0, n_agree=0, gate=GateState.REJECT,
                   reason="timeout", kind=VerdictKind.WATCHDOG)


def test_no_warning_when_most_scans_pass():
    vs = [_v(PAPER, gate=GateState.PASS)] * 6 + [_v(PAPER, s=0.0)] * 4
    d = diagnose(vs, PAPER)
    assert d.share_not_passed == pytest.approx(0.4)
    assert d.lines == ()


def test_variance_at_zero_in_the_paper_profile_names_var_max():
    vs = [_v(PAPER, s=0.0, variance=7.0)] * 9 + [_v(PAPER, gate=GateState.PASS)]
    d = diagnose(vs, PAPER)
    assert d.lines[0].startswith("90.0% of the 10 scans were not passed")
    cause = d.causes[0]
    assert "variance term is at 0 on 100%" in cause
    assert "median range variance 7 m^2" in cause
    assert "paper profile's var_max = 2 m^2 is the cause" in cause
    assert "--profile deployment or sentinel calibrate" in cause


def test_variance_low_in_the_log_model_points_to_calibrate():
    d = diagnose([_v(DEPLOY, v=0.9, s=0.1)] * 10, DEPLOY)
    assert "rel_var_max = 3.2" in d.causes[0]
    assert "sentinel calibrate" in d.causes[0]


def test_low_validity():
    d = diagnose([_v(DEPLOY, v=0.2, s=0.9)] * 10, DEPLOY)
    assert "few valid beams" in d.causes[0]
    assert "median validity 0.20" in d.causes[0]


def test_camera_sees_too_few_beams_means_extrinsic_or_topic():
    d = diagnose([_v(PAPER, s=0.6, r_cross=0.0, n_compare=3)] * 10, PAPER)
    assert "few comparable beams" in d.causes[0]
    assert "extrinsic" in d.causes[0]
    assert "camera_info topic" in d.causes[0]


def test_camera_disagrees_with_many_beams():
    d = diagnose([_v(PAPER, s=0.5, r_cross=0.1, n_compare=300)] * 10, PAPER)
    assert "disagrees with the laser" in d.causes[0]
    assert "over 300 compared beams" in d.causes[0]


def test_stale_camera():
    d = diagnose([_v(PAPER, s=0.6, r_cross=0.0, n_compare=0, reason="stale cross")] * 10, PAPER)
    assert "stale or missing" in d.causes[0]


def test_gate_held_after_timeouts():
    vs = [_tick()] * 6 + [_v(DEPLOY, gate=GateState.REJECT)] * 8 + \
        [_v(DEPLOY, gate=GateState.PASS)] * 2
    d = diagnose(vs, DEPLOY)
    assert d.ticks == 6
    assert "passed on their own score but the gate was still held after 6 timeout" \
        in d.causes[0]


def test_timeouts_added_when_many():
    vs = [_tick()] * 20 + [_v(PAPER, s=0.0, variance=9.0)] * 10
    d = diagnose(vs, PAPER)
    assert "var_max" in d.lines[1]
    assert "20 timeout verdicts" in d.lines[-1]


def test_malformed_scans():
    vs = [_v(DEPLOY, v=0.0, s=0.0, reason="bad angle_increment")] * 10
    d = diagnose(vs, DEPLOY)
    assert "could not be interpreted ('bad angle_increment')" in d.causes[0]


def test_two_causes_named_when_both_are_common():
    vs = [_v(PAPER, s=0.0, variance=5.0)] * 5 + [_v(PAPER, v=0.1, s=1.0)] * 5
    d = diagnose(vs, PAPER)
    assert len(d.causes) == 2


def test_memory_is_bounded():
    from sentinel_slam.apps import diagnose as mod

    dg = Diagnoser(PAPER)
    for _ in range(mod.RESERVOIR + 500):
        dg.add(_v(PAPER, s=0.0, variance=5.0))
    assert len(dg.variance.values) == mod.RESERVOIR
    assert dg.result().causes


# ------------------------------------------------------------------ real recordings


@pytest.mark.parametrize("name", ["intel-lab", "aces3"])
def test_real_building_paper_profile_warns_about_var_max(name):
    res = score_bag(real_recording(name), None, PAPER, lidar_only=True)
    assert res.diagnosis, name
    assert "var_max = 2 m^2 is the cause" in res.diagnosis[1]
    text = res.summary()
    assert "\nwarning  " in text
    assert "--profile deployment" in text
    # the deployment profile passes them: no warning
    assert score_bag(real_recording(name), None, DEPLOY, lidar_only=True).diagnosis == ()


def test_cli_score_prints_the_warning(capsys, tmp_path):
    assert main(["score", str(real_recording("aces3")), "--csv", str(tmp_path / "a.csv"),
                 "--no-progress", "--profile", "paper"]) == 0
    err = capsys.readouterr().err
    assert "warning  100.0% of the 440 scans were not passed" in err
    assert "cause    the variance term is at 0" in err


def test_batch_per_bag_report_carries_the_diagnosis(tmp_path):
    from tests.apps.fleet.conftest import write_scan_bag

    from sentinel_slam.apps.fleet.jobs import BagJob, config_hash, run_job
    from sentinel_slam.apps.fleet.summary import collect, render_markdown, summarize

    bad = write_scan_bag(tmp_path / "glassy", n=40, bad=(0, 40))
    good = write_scan_bag(tmp_path / "fine", n=40)
    jobs = [BagJob(name=p.name, source=str(p), out_dir=str(tmp_path / "out" / p.name),
                   params=DEPLOY, config_hash=config_hash(DEPLOY, None)) for p in (bad, good)]
    for job in jobs:
        assert run_job(job).status == "ok"
    manifest = json.loads((tmp_path / "out" / "glassy" / "manifest.json").read_text())
    assert manifest["score"]["diagnosis"]
    doc = summarize(collect(jobs))
    assert doc["bags"]["glassy"]["diagnosis"]
    assert doc["bags"]["fine"]["diagnosis"] == []
    md = render_markdown(doc)
    assert "## Bags mostly not passed" in md
    assert "- glassy: " in md
    assert "few valid beams" in md
    assert "- fine: " not in md


@pytest.mark.slow
def test_simulated_office_default_passes_paper_warns():
    """A building the profiles were not tuned on (the simulator's clean office, LiDAR-only):
    the shipping default passes it with no flags; the paper profile does not, and says why."""
    from sentinel_slam.core import score_batch
    from sentinel_slam.sim import builtin_world, simulate_run

    world = builtin_world("office", condition="clean").with_sensors(depth_enabled=False)
    run = simulate_run(world, trial=0, seed=0)
    default = score_batch(run.scans, get_profile("deployment")).verdicts()
    scans = [v for v in default if v.kind is VerdictKind.SCAN]
    assert np.mean([v.gate is GateState.PASS for v in scans]) >= 0.99  # measured: 100%
    assert diagnose(default, DEPLOY).lines == ()
    paper = score_batch(run.scans, PAPER).verdicts()
    d = diagnose(paper, PAPER)
    assert d.share_not_passed > 0.9  # measured: 96.4%
    assert "var_max = 2 m^2 is the cause" in d.causes[0]
