"""The two real clean recordings (Intel Research Lab, UT Austin ACES), read in place
(tests/real_recordings.py says where); skipped when they are not there."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from real_recordings import real_recording
from sentinel_slam.apps.calibrate import collect, learn
from sentinel_slam.apps.scoring import score_bag
from sentinel_slam.cli import main
from sentinel_slam.params import get_profile, load_params
from sentinel_slam.types import GateState, VerdictKind


def _bag(name: str) -> Path:
    return real_recording(name)


@pytest.fixture(scope="module", params=["intel-lab", "aces3"])
def building(request):
    return request.param, _bag(request.param)


def _run(path, params, after_ns=None):
    out = []

    def on(v):
        out.append(v)

    score_bag(path, None, params, lidar_only=True, on_verdict=on, progress=False)
    scans = [v for v in out if v.kind is VerdictKind.SCAN
             and (after_ns is None or v.stamp_ns >= after_ns)]
    notp = np.array([v.gate is not GateState.PASS for v in scans])
    own = np.array([v.r <= params.gate.pass_above for v in scans])
    return {"verdicts": out, "scans": scans, "total": notp.mean(), "score": (notp & own).mean()}


def test_paper_profile_distrusts_clean_buildings(building):
    _name, path = building
    m = _run(path, get_profile("paper"))
    assert m["score"] > 0.75  # the finding: 80% (Intel) and 98% (ACES)


def test_deployment_profile_passes_clean_buildings(building):
    name, path = building
    m = _run(path, get_profile("deployment"))
    assert m["score"] <= 0.10
    # As gated, dropouts included: ACES has 17 silences of 10-38 s (10-22 local scan periods);
    # the watchdog calls 11 of them dropouts and 9 end in REJECT. With the paper's hysteresis
    # as time constants (1 s to restore = 2 frames at 3 s) each holds one scan, not ten.
    assert m["total"] <= 0.10
    if name == "aces3":
        frames = get_profile("deployment").with_values(
            {"gate.reject_after_s": 0.0, "gate.restore_after_s": 0.0})
        assert _run(path, frames)["total"] > m["total"]  # 10-frame restore: 14.3%


def test_backward_stamps_and_slow_scans_are_no_dropout_storm():
    path = _bag("intel-lab")
    ticks = [v for v in _run(path, get_profile("deployment"))["verdicts"]
             if v.kind is VerdictKind.WATCHDOG]
    # 910 scans ~3 s apart with 4 backward stamps: only the start-up ticks before the
    # period is known (the paper profile emits over a thousand)
    assert len(ticks) <= 3


def test_calibrated_on_first_half_holds_on_second_half(building):
    _name, path = building
    base = get_profile("deployment")
    stats = collect([path], base, lidar_only=True, progress=False)[0]
    first, _rest = stats.split(0.5)
    cal = learn([first], base, 0.05, tighten=True)
    stamps = [v.stamp_ns for v in _run(path, base)["scans"]]
    m = _run(path, cal.params, after_ns=stamps[len(stamps) // 2])
    assert m["score"] <= 0.05
    assert cal.params.gate.pass_above > base.gate.pass_above  # and it is stricter than before


def test_leave_one_building_out():
    """Calibrated on one building, measured through the engine on the other: the default
    (gate never stricter than the base) transfers; tightening fits the first building only."""
    paths = {name: _bag(name) for name in ("intel-lab", "aces3")}
    base = get_profile("deployment")
    stats = {n: collect([p], base, lidar_only=True, progress=False)[0] for n, p in paths.items()}
    for held, path in paths.items():
        (train,) = [s for n, s in stats.items() if n != held]
        default = _run(path, learn([train], base, 0.05).params)
        tight = _run(path, learn([train], base, 0.05, tighten=True).params)
        untouched = _run(path, base)
        # measured: 0.0% (Intel) and 2.0% (ACES), the untouched profile's own rates
        assert default["total"] <= 0.05, held
        assert default["total"] <= untouched["total"] + 0.01, held
        # measured: 12.4% (Intel, from ACES) and 3.6% (ACES, from Intel)
        assert tight["total"] > default["total"], held
    # both at once: the report's cross-building estimate is the leave-one-out of the above
    both = learn(list(stats.values()), base, 0.05)
    assert set(both.held_out) == {"intel-lab", "aces3"}
    assert both.held_out_mean <= 0.05


def test_cli_calibrate_two_buildings_reports_cross_building(tmp_path, capsys):
    out = tmp_path / "params.yaml"
    assert main(["calibrate", str(_bag("intel-lab")), str(_bag("aces3")), "--out", str(out),
                 "--no-progress", "--lidar-only"]) == 0
    err = capsys.readouterr().err
    assert "expected " in err
    assert "other building " in err
    assert "belongs to the building" in err
    assert load_params(out).gate.pass_above == get_profile("deployment").gate.pass_above


def test_cli_calibrate_writes_a_loadable_file(tmp_path, capsys):
    path = _bag("intel-lab")
    out = tmp_path / "params.yaml"
    assert main(["calibrate", str(path), "--out", str(out), "--no-progress"]) == 0
    err = capsys.readouterr().err
    assert "expected" in err
    assert "pass_above" in err
    p = load_params(out)
    assert p.profile_label == "deployment+calibrated"
    assert p.calibration.startswith("1 clean bag(s) (intel-lab)")
    # an existing output is refused before anything is scored
    assert main(["calibrate", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert "exists" in err[0]
