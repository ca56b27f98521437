"""The evaluation end to end on a short clean run, its files, and the command line."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from sentinel_slam.cli import main
from sentinel_slam.errors import InputError
from sentinel_slam.paper.evaluation.outputs import write_outputs
from sentinel_slam.paper.evaluation.run import EvaluationResult
from sentinel_slam.paper.evaluation.streams import STREAMS, Stream, register_stream, resolve_streams
from sentinel_slam.paper.evaluation.summary import summarise
from sentinel_slam.types import GateState


def test_clean_gated_equals_raw_and_both_beat_odometry(clean_eval):
    ev = clean_eval
    n = len(ev.stamps_ns)
    # The paper's gate passes every clean scan, so /scan_adapted is /scan bit for bit and the
    # gated stream reuses the raw stream's localisation and map.
    assert ev.gate == {GateState.PASS.value: n, GateState.DEGRADED.value: 0,
                       GateState.REJECT.value: 0}
    g, r, o = ev.streams["gated"], ev.streams["raw"], ev.streams["odometry"]
    assert g.same_as == "raw"
    assert g.scans_changed == 0
    np.testing.assert_array_equal(g.localisation.poses, r.localisation.poses)
    rmse = {k: float(np.sqrt(np.mean(s.errors.ape_trans_m ** 2))) for k, s in ev.streams.items()}
    assert rmse["raw"] < rmse["odometry"]
    assert rmse["gated"] < rmse["odometry"]
    assert rmse["raw"] < 0.01  # registration on a clean map: below a centimetre
    # Clean map: no phantom; a wall cell the reference saw with a handful of beams may stay
    # below Karto's pass-through minimum in a 10 s run.
    assert r.quality.phantom_cells == 0
    assert r.quality.lost_cells <= 0.02 * r.quality.truth_cells
    assert o.quality is None  # odometry alone maps nothing
    assert (r.localisation.status[1:] == 0).all()


def test_metrics_recomputed_from_the_written_trajectories(tmp_path, clean_eval, reference,
                                                          paper):
    ev = clean_eval
    result = EvaluationResult(ev.task.config, paper, reference, [ev])
    summary = summarise(result)
    names = write_outputs(result, tmp_path, summary=summary)
    for f in ("summary.json", "runs.csv", "pertile.csv", "trajectories.csv", "report.md",
              "figures/trajectories_clean.png", "figures/maps_clean.png"):
        assert f in names
        assert (tmp_path / f).is_file()
    with open(tmp_path / "trajectories.csv", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    by_stream: dict[str, list] = {}
    for row in rows:
        by_stream.setdefault(row["stream"], []).append(row)
    with open(tmp_path / "runs.csv", encoding="utf-8") as f:
        runs = {r["stream"]: r for r in csv.DictReader(f)}
    doc = json.loads((tmp_path / "summary.json").read_text())
    truth = ev.truth
    for name, rs in by_stream.items():
        xy = np.array([(float(r["x"]), float(r["y"])) for r in rs])
        gt = np.array([(float(r["x_gt"]), float(r["y_gt"])) for r in rs])
        yaw = np.array([float(r["yaw"]) for r in rs])
        yaw_gt = np.array([float(r["yaw_gt"]) for r in rs])
        np.testing.assert_allclose(gt, truth[:, :2])
        err = np.hypot(*(xy - gt).T)
        rot = np.degrees(np.abs(np.angle(np.exp(1j * (yaw - yaw_gt)))))
        rmse = np.sqrt(np.mean(err ** 2))
        assert float(runs[name]["ape_trans_rmse_m"]) == pytest.approx(rmse, rel=1e-5)
        assert float(runs[name]["ape_trans_max_m"]) == pytest.approx(err.max(), rel=1e-5)
        s = doc["conditions"]["clean"]["streams"][name]
        assert s["ape_trans_m"]["rmse"] == pytest.approx(rmse, rel=1e-9)
        assert s["ape_rot_deg"]["rmse"] == pytest.approx(np.sqrt(np.mean(rot ** 2)), rel=1e-6)
        # Per tile, from the tile column.
        tiles = np.array([r["tile"] for r in rs])
        for t, ts in s["tiles"].items():
            m = tiles == t
            assert ts["ape_trans_m"]["rmse"] == pytest.approx(np.sqrt(np.mean(err[m] ** 2)))
    assert by_stream["raw"][0]["stamp"] == (
        f"{ev.stamps_ns[0] // 10**9}.{ev.stamps_ns[0] % 10**9:09d}")
    report = (tmp_path / "report.md").read_text()
    assert "gated == raw" in report
    assert "| raw /scan |" in report


def test_stream_registry():
    assert resolve_streams("raw,gated") == ("raw", "gated")
    with pytest.raises(InputError, match="unknown stream 'nope'"):
        resolve_streams("raw,nope")
    with pytest.raises(InputError, match="twice"):
        resolve_streams(["raw", "raw"])
    s = Stream("test_half", "half", "observed", "every other scan", lambda ctx: [
        sc.ranges if i % 2 else None for i, sc in enumerate(ctx.run.scans)])
    try:
        register_stream(s)
        with pytest.raises(ValueError, match="already"):
            register_stream(s)
        assert resolve_streams("test_half") == ("test_half",)
    finally:
        STREAMS.pop("test_half", None)


@pytest.mark.parametrize(("argv", "message"), [
    (["--conditions", "clean,fog"], "unknown condition 'fog'"),
    (["--streams", "raw,bogus"], "unknown stream 'bogus'"),
    (["--trials", "0"], "--trials must be at least 1"),
    (["--duration", "-1"], "--duration must be > 0"),
    (["--jobs", "0"], "--jobs must be at least 1"),
])
def test_cli_rejects_bad_input(tmp_path, capsys, argv, message):
    out = tmp_path / "ev"
    assert main(["evaluate", "--out", str(out), *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert message in err[0]
    assert not out.exists()


def test_cli_writes_and_refuses_to_overwrite(tmp_path, capsys):
    out = tmp_path / "ev"
    argv = ["evaluate", "--out", str(out), "--conditions", "clean", "--trials", "1",
            "--duration", "3", "--streams", "raw,gated,odometry", "--jobs", "1", "--quiet"]
    assert main(argv) == 0
    doc = json.loads((out / "summary.json").read_text())
    assert doc["conditions"]["clean"]["runs"] == 1
    assert set(doc["conditions"]["clean"]["streams"]) == {"raw", "gated", "odometry"}
    assert main(argv) == 2
    assert "output exists" in capsys.readouterr().err
    assert main([*argv, "--force"]) == 0
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temp left


def test_experiment_evaluate_switch(tmp_path):
    out = tmp_path / "exp"
    assert main(["experiment", "--out", str(out), "--conditions", "clean", "--trials", "1",
                 "--duration", "3", "--corridor-trials", "0", "--jobs", "1", "--quiet",
                 "--evaluate"]) == 0
    assert (out / "evaluation" / "summary.json").is_file()
    assert (out / "evaluation" / "figures" / "maps_clean.png").is_file()
    report = (out / "report.md").read_text()
    assert "## Downstream evaluation" in report
    assert "evaluation/figures/trajectories_clean.png" in report
