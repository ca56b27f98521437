"""`sentinel experiment` end to end on a reduced experiment (2 conditions x 1 trial, 8 s)."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

from sentinel_slam.cli import main
from sentinel_slam.paper.analysis.aggregate import state_of
from sentinel_slam.paper.analysis.summary import PERTILE_COLUMNS
from sentinel_slam.paper.analysis.table import read_scans_csv
from sentinel_slam.params import get_profile, load_params
from sentinel_slam.records import EXPERIMENT_COLUMNS, EXPERIMENT_KEYS, scan_columns

ARGS = ["--conditions", "clean,glass", "--trials", "1", "--duration", "8", "--seed", "3",
        "--corridor-trials", "1", "--quiet"]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    base = tmp_path_factory.mktemp("exp")
    a, b = base / "jobs2", base / "jobs1"
    assert main(["experiment", "--out", str(a), "--jobs", "2", *ARGS]) == 0
    assert main(["experiment", "--out", str(b), "--jobs", "1", *ARGS]) == 0
    return a, b


def test_files_and_columns(runs):
    out, _ = runs
    for name in ("summary.json", "pertile.csv", "scans.csv", "report.md", "params.yaml"):
        assert (out / name).stat().st_size > 0, name
    pngs = sorted(p.name for p in (out / "figures").glob("*.png"))
    assert {"reliability_grid.png", "reliability_map.png", "timeseries_clean.png",
            "timeseries_glass.png"} <= set(pngs)
    for p in (out / "figures").glob("*.png"):
        data = p.read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n"
        assert len(data) > 10_000, p.name
    with open(out / "pertile.csv", newline="") as fh:
        assert tuple(next(csv.reader(fh))) == PERTILE_COLUMNS
    with open(out / "scans.csv", newline="") as fh:
        header = tuple(next(csv.reader(fh)))
    # the experiment's keys, the ten, the counts, then every detector's (empty where it did
    # not run: the same columns as every other per-scan CSV)
    assert header[:len(EXPERIMENT_COLUMNS)] == EXPERIMENT_COLUMNS
    assert header == scan_columns(prefix=EXPERIMENT_KEYS)
    assert load_params(out / "params.yaml") == get_profile("paper")


def test_summary_keys(runs):
    s = json.loads((runs[0] / "summary.json").read_text())
    assert set(s["conditions"]) == {"clean", "glass"}
    for c in s["conditions"].values():
        assert set(c["tiles"]) == {f"T{i}" for i in range(1, 11)}
        assert {"mean", "min", "failure_zone_mean", "states"} <= set(c)
        assert set(c["states"]) == {"pass", "noise", "reject"}
    assert "separation" in s
    assert s["separation"] is None or s["separation"] > 0
    assert set(s["paper"]) == {"clean", "glass", "mirror", "shining", "mixed"}
    assert s["config"]["seed"] == 3
    assert s["profile"] == "paper"
    assert s["params"]["geometric"]["alpha"] == 0.6
    assert {r["verdict"] for r in s["claims"]} <= {"reproduced", "not reproduced",
                                                   "not evaluated"}


def test_tables_consistent_with_scans_csv(runs):
    out, _ = runs
    s = json.loads((out / "summary.json").read_text())
    t = read_scans_csv(out / "scans.csv")
    assert len(t) == s["verdicts"]
    assert int(np.count_nonzero(~t.watchdog)) == s["scans"]
    # 8 s at 10 Hz per run.
    assert s["scans"] == pytest.approx(2 * 80, abs=2)
    with open(out / "pertile.csv", newline="") as fh:
        pertile = {(r["condition"], r["tile"]): r for r in csv.DictReader(fh)}
    for cond, c in s["conditions"].items():
        covered = []
        for tile, value in c["tiles"].items():
            m = (t.condition == cond) & (t.tile == tile) & ~t.watchdog
            row = pertile[(cond, tile)]
            assert int(row["n_scans"]) == int(m.sum())
            if m.sum() == 0:
                assert value is None
                assert row["r_geo"] == ""
                assert row["state"] == ""
                continue
            covered.append(value)
            assert value == pytest.approx(float(t.r_geo[m].mean()), rel=1e-12)
            assert float(row["r_geo"]) == value
            assert row["state"] == state_of(value)
            assert tile in c["states"][state_of(value)]
            pt = c["pertile"][tile]
            assert pt["r_cross"] == pytest.approx(float(t.r_cross[m].mean()), rel=1e-12)
            assert pt["r"] == pytest.approx(float(t.r[m].mean()), rel=1e-12)
            shares = [pt["gate"][g] for g in ("pass", "degraded", "reject")]
            assert sum(shares) == pytest.approx(1.0)
            assert pt["gate"]["reject"] == pytest.approx(float((t.gate[m] == "reject").mean()))
        assert covered, "an 8 s run covers at least one tile"
        assert c["mean"] == pytest.approx(float(np.mean(covered)))
        assert c["min"] == min(covered)
    # Time order within each run; stamps in seconds with 9 decimals.
    for cond in ("clean", "glass"):
        st = t.stamp_ns[t.condition == cond]
        assert np.all(np.diff(st) >= 0)
    sep = s["separation_detail"]
    if s["separation"] is not None:
        assert s["separation"] == pytest.approx(sep["clean_min"] / sep["glass_min"])
        assert math.isclose(sep["clean_min"], s["conditions"]["clean"]["min"])


def test_deterministic_across_jobs(runs):
    a, b = runs
    for name in ("summary.json", "scans.csv", "pertile.csv", "report.md", "params.yaml"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name


def test_report_has_the_comparison(runs):
    text = (runs[0] / "report.md").read_text()
    assert "State agreement with the paper:" in text
    assert "of 20 tiles" in text or "of " in text
    assert "Reachability" in text
    assert "figures/reliability_map.png" in text


@pytest.mark.parametrize(
    ("extra", "needle"),
    [(["--conditions", "clean,plastic"], "unknown condition 'plastic'"),
     (["--trials", "0"], "--trials"),
     (["--jobs", "0"], "--jobs"),
     (["--duration", "-1"], "--duration"),
     (["--params", "/nonexistent/params.yaml"], "params.yaml"),
     (["--depth-preset", "nope"], "unknown depth preset 'nope'"),
     (["--depth-model", "nope"], "--depth-model"),
     (["--detection-trials", "-1"], "--detection-trials"),
     (["--real-data", "/nonexistent/recordings"], "real-data folder not found")],
)
def test_bad_input_exit_2(tmp_path, capsys, extra, needle):
    out = tmp_path / "out"
    assert main(["experiment", "--out", str(out), "--quiet", *extra]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0
    assert needle in err
    assert not out.exists()


def test_existing_output_refused(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    assert main(["experiment", "--out", str(out), "--quiet", "--trials", "1"]) == 2
    assert "exists" in capsys.readouterr().err
    assert list(out.iterdir()) == []


def test_corridor_outputs(runs):
    out, _ = runs
    s = json.loads((out / "summary.json").read_text())
    phases = s["corridor"]["phases"]
    assert list(phases) == ["normal", "acrylic", "recovery"]
    for ph in phases.values():
        assert ph["n_scans"] == pytest.approx(100, abs=2)  # 10 s per phase at 10 Hz
        assert ph["r_geo"]["p10"] <= ph["r_geo"]["mean"] <= ph["r_geo"]["p90"]
    ct = read_scans_csv(out / "corridor_scans.csv")
    m = (ct.tile == "acrylic") & ~ct.watchdog
    assert phases["acrylic"]["r_geo"]["mean"] == pytest.approx(float(ct.r_geo[m].mean()))
    assert (out / "figures" / "corridor_timeseries.png").stat().st_size > 10_000
    assert "Corridor scenario" in (out / "report.md").read_text()


def test_report_from_bags_matches_experiment(tmp_path):
    exp, rep = tmp_path / "exp", tmp_path / "rep"
    assert main(["experiment", "--out", str(exp), "--conditions", "glass", "--trials", "1",
                 "--duration", "6", "--corridor-trials", "0", "--bags", "--quiet"]) == 0
    bags = sorted((exp / "bags").iterdir())
    assert [b.name for b in bags] == ["arena_glass_00"]
    assert main(["report", str(bags[0]), "--world", "arena", "--out", str(rep), "--quiet",
                 "--profile", "paper"]) == 0  # the experiment's profile
    # Simulated in memory or read back from the bag: the same verdicts, the same tiles.
    assert (exp / "scans.csv").read_bytes() == (rep / "scans.csv").read_bytes()
    a = json.loads((exp / "summary.json").read_text())
    b = json.loads((rep / "summary.json").read_text())
    assert a["conditions"]["glass"]["tiles"] == b["conditions"]["glass"]["tiles"]
    assert (rep / "pertile.csv").read_bytes() == (exp / "pertile.csv").read_bytes()
    assert (rep / "figures" / "reliability_map.png").exists()
    assert b["config"]["recorded_bags"][0]["pose_topic"] == "/ground_truth/odom"


def test_report_bad_input(tmp_path, capsys):
    out = tmp_path / "rep"
    assert main(["report", str(tmp_path / "missing"), "--world", "arena", "--out",
                 str(out)]) == 2
    assert "bag not found" in capsys.readouterr().err
    bags = tmp_path / "bags"  # an input folder beside the output (never around it)
    bags.mkdir()
    assert main(["report", str(bags), "--world", str(tmp_path / "w.yaml"), "--out",
                 str(out)]) == 2
    assert "world file not found" in capsys.readouterr().err
    assert not out.exists()


def test_watchdog_ticks_are_placed_by_interpolated_ground_truth(monkeypatch):
    """A 2 s USB dropout: timeout verdicts get the tile under the interpolated true pose."""
    from sentinel_slam.paper import experiment as ex
    from sentinel_slam.sim.world import FaultSpec

    real = ex.load_sim_world

    def with_dropout(*args):
        return real(*args).with_faults(FaultSpec(dropouts=((3.0, 2.0),)))

    monkeypatch.setattr(ex, "load_sim_world", with_dropout)
    out = ex.run_one(ex.RunTask("arena", "clean", 0, 0, 8.0, get_profile("paper")))
    t = out.table
    wd = t.watchdog
    assert wd.sum() >= 5  # 2 s gap, 1 s timeout, ticks at the 0.1 s scan period
    assert set(t.reason[wd]) == {"timeout"}
    assert np.all(t.r_geo[wd] == 0.0)
    assert np.all(np.diff(t.stamp_ns) >= 0)
    # Every tick lies inside the run and the arena: it has a tile, like its neighbours.
    assert np.all(t.tile[wd] != "")
    k = np.flatnonzero(wd)
    neighbours = set(t.tile[k[0] - 1:k[-1] + 2])
    assert set(t.tile[wd]) <= neighbours
    assert out.info["n_watchdog"] == int(wd.sum())
    # The gate sees the ticks as frames: a 1 s+ silence ends in REJECT.
    assert "reject" in set(t.gate[wd])


def test_detection_runs_on_the_first_detection_trials():
    from sentinel_slam.paper.experiment import ExperimentConfig, plan

    params = get_profile("paper")
    tasks = plan(ExperimentConfig(conditions=("clean", "glass"), trials=4, corridor_trials=0,
                                  detection_trials=2), params)
    assert [(t.condition, t.trial) for t in tasks if t.detection] == [
        ("clean", 0), ("clean", 1), ("glass", 0), ("glass", 1)]
    every = plan(ExperimentConfig(conditions=("clean",), trials=4, corridor_trials=0,
                                  detection_trials=None), params)
    assert all(t.detection for t in every)


def test_sensitivity_section(runs):
    out, _ = runs
    s = json.loads((out / "summary.json").read_text())
    sens = s["sensitivity"]
    assert set(sens["families"]) == {"paper", "deployment"}
    paper = sens["families"]["paper"]
    # the closed form reproduces the engine's R_geo and R at the profile's own point
    assert paper["checks"]["sim_r_geo_max_abs_diff"] <= 1e-12
    assert paper["checks"]["sim_r_max_abs_diff"] <= 1e-12
    assert sens["families"]["deployment"]["checks"]["sim_r_geo_max_abs_diff"] <= 1e-12
    ax = paper["axes"]
    assert len(paper["separation"]) == len(ax["alpha"])
    # 8 s runs never reach the failure zone: no AUROC to compute, none made up
    assert paper["auroc"] == {}
    assert sens.get("real_note") or sens["families"]["paper"]["false_alarm"]
    text = (out / "report.md").read_text()
    assert "## Sensitivity of the hand-set weights and thresholds" in text
    assert "figures/sensitivity.png" in text
    assert (out / "figures" / "sensitivity.png").stat().st_size > 10_000


def test_mapless_section_by_default(runs, tmp_path):
    """The map-less detectors' numbers on the detection trials are in the summary and the
    report by default; `--no-mapless` leaves them out (and says so in the robot summary)."""
    default, _ = runs
    out = tmp_path / "no_ml"
    assert main(["experiment", "--out", str(out), "--no-mapless", "--no-sensitivity",
                 *ARGS]) == 0
    assert "mapless" not in json.loads((out / "summary.json").read_text())
    text = (out / "report.md").read_text()
    assert "Detection without a map" not in text
    assert "not run in this experiment (--no-mapless or --no-detection)" in text
    out = default
    doc = json.loads((out / "summary.json").read_text())["mapless"]
    glass = next(v for k, v in doc.items() if k.endswith("/glass"))
    clean = next(v for k, v in doc.items() if k.endswith("/clean"))
    union = glass["beam_pr"]["mapless"]
    # the union flags wrong beams on glass, and no more wrong beams than there are
    assert union["tp"] > 0
    assert union["tp"] + union["fn"] <= glass["beams"]["wrong"]
    # each detector's flags are inside the union's
    for name in ("evidence", "mirror", "flicker"):
        pr = glass["beam_pr"][name]
        assert pr["tp"] + pr["fp"] <= union["tp"] + union["fp"], name
    # the shipping rule for these detectors: under 1 % of valid beams on a clean run
    assert clean["flagged_share_of_valid"]["mapless"] < 0.01
    report = (out / "report.md").read_text()
    assert "## Detection without a map" in report
    row = next(line for line in report.splitlines()
               if line.startswith("| ") and "/glass | mapless |" in line)
    assert f"{union['precision']:.3f} | {union['recall']:.3f}" in row
