"""Summaries that name the failure: the mask per detector in words and every REJECT / DEGRADED
share by cause, from score, batch and live alike (checked against the per-scan CSV)."""

from __future__ import annotations

import csv
import dataclasses

import pytest

from real_recordings import real_recording
from sentinel_slam.apps.findings import Findings, cause_lines, detector_lines, merge
from sentinel_slam.apps.scoring import score_bag
from sentinel_slam.params import get_profile
from sentinel_slam.sim import builtin_world, simulate_run, write_bag
from sentinel_slam.types import GateState, Verdict, VerdictKind


@pytest.fixture(scope="module")
def office(tmp_path_factory):
    run = simulate_run(builtin_world("office").with_duration(6.0), trial=0, seed=1)
    path = tmp_path_factory.mktemp("office") / "office.mcap"
    write_bag(run, path)
    return path


def _rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_score_summary_names_each_detector_with_the_csvs_counts(office, tmp_path):
    res = score_bag(office, None, get_profile("deployment"), csv_path=tmp_path / "s.csv")
    rows = _rows(tmp_path / "s.csv")
    text = res.summary()
    checked = 0
    for name, col, words in (("evidence", "n_evidence", "probable glass"),
                             ("flicker", "n_flicker", "flickering ranges"),
                             ("mirror", "n_mirror", "mirror ghosts")):
        beams = sum(int(float(r[col])) for r in rows if r[col])
        scans = sum(1 for r in rows if r[col] and float(r[col]) > 0)
        if not beams:
            continue
        assert f"found    {words}" in text
        assert f"{beams:,} beams in {scans:,} scans" in text, (name, beams, scans)
        checked += 1
    assert checked >= 2                                    # the office's glass and foil
    glass = sum(1 for r in rows if r["n_glass_cells"] and float(r["n_glass_cells"]) > 0)
    if glass:
        assert f"probable-glass cells in view in {glass:,} scans" in text
    assert "mostly between" in text
    assert "-p gate.mode:=mask removes them" in text


def _v(i, gate, r, kind=VerdictKind.SCAN):
    return Verdict(stamp_ns=i * 100_000_000, r_geo=r, r_cross=0.0, r=r, validity=1.0,
                   variance=0.0, n_beams=10, n_valid=10, n_compare=0, n_agree=0, gate=gate,
                   reason="timeout" if kind is VerdictKind.WATCHDOG else "", kind=kind,
                   adapted=None, scan=None)


def test_causes_split_own_score_dropout_and_held():
    P, D, R = GateState.PASS, GateState.DEGRADED, GateState.REJECT
    W = VerdictKind.WATCHDOG
    seq = [_v(0, P, 0.9), _v(1, D, 0.5),                       # own score
           _v(2, D, 0.0, W), _v(3, R, 0.0, W),                 # a dropout enters REJECT
           _v(4, R, 0.9), _v(5, R, 0.9),                       # held after it
           _v(6, P, 0.9), _v(7, D, 0.1), _v(8, R, 0.1),        # own low score enters REJECT
           _v(9, R, 0.7), _v(10, R, 0.2)]                      # held after low scores; own
    f = Findings(get_profile("paper"))
    for v in seq:
        f.add(v)
    res = f.result()
    assert res["causes"]["reject"] == {"dropout": 2, "own": 2, "held": 1}
    assert res["causes"]["degraded"] == {"own": 2}
    lines = cause_lines(res)
    assert lines[0] == ("reject 55.6%: 22.2% gate held after a dropout, 22.2% own score, "
                        "11.1% gate held after low scores")
    assert lines[1] == "degraded 22.2%: 22.2% own score"
    assert lines[2] == "watchdog 2 ticks with no scan (1 degraded, 1 reject)"
    pooled = merge([res, res])
    assert pooled["causes"]["reject"]["dropout"] == 4
    assert cause_lines(pooled)[0].startswith("reject 55.6%")


def test_dropout_reject_is_explained_in_the_score_summary(tmp_path):
    world = builtin_world("arena", "clean").with_duration(8.0)
    world = world.with_faults(dataclasses.replace(world.faults, dropouts=((3.0, 2.0),)))
    run = simulate_run(world, trial=0, seed=0)
    path = tmp_path / "drop.mcap"
    write_bag(run, path)
    res = score_bag(path, None, get_profile("deployment"), csv_path=tmp_path / "d.csv")
    assert res.gate["reject"] > 0
    why = [x for x in res.summary().splitlines() if x.startswith("why      reject")]
    assert why
    assert "gate held after a dropout" in why[0]
    assert any(x.startswith("why      watchdog") for x in res.summary().splitlines())


def test_detector_lines_skip_silent_detectors_and_say_flags_only():
    res = {"detectors": {"map": {"beams": 0, "scans": 0}, "beam_cross": {
        "beams": 12, "scans": 3, "per_s": {"2": 10, "3": 2}, "masks": False}}}
    lines = detector_lines(res)
    assert lines == ["contradicted by the depth camera: 12 beams in 3 scans, mostly between 2 "
                     "and 4 s (flags only, not in the mask)"]


def test_mask_gate_names_its_detectors_and_says_when_none_runs(office, capsys):
    res = score_bag(office, None, get_profile("deployment").with_values({"gate.mode": "mask"}))
    line = next(x for x in res.summary().splitlines() if x.startswith("mask "))
    assert ("masked by evidence, mirror, flicker, scan_mirror, scan_glass (gate.mode mask"
            in line)
    notes = []
    res = score_bag(office, None, get_profile("paper").with_values({"gate.mode": "mask"}),
                    log=notes.append)
    assert res.beams_masked == 0
    assert any("no masking detector runs without a map" in n for n in notes)
    assert "(no masking detector ran)" in res.summary()


def test_aces_rejects_are_the_gate_held_after_its_silences():
    """The ACES recording has silences (the watchdog fires); every REJECT scan passed on its own
    score, and the summary says so instead of leaving 'reject 2.0%' unexplained."""
    res = score_bag(real_recording("aces3"), None, get_profile("deployment"))
    assert res.gate["reject"] > 0
    causes = res.findings["causes"]["reject"]
    assert causes == {"dropout": res.gate["reject"]}
    why = [x for x in res.summary().splitlines() if x.startswith("why      reject")]
    assert why == [f"why      reject {100 * res.share('reject'):.1f}%: "
                   f"{100 * res.share('reject'):.1f}% gate held after a dropout"]
