"""Fleet summary from per-bag outputs: pooling, ranking, robots, failures, files."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import pytest

from sentinel_slam.apps.fleet import jobs
from sentinel_slam.apps.fleet.jobs import BagJob, config_hash, run_job
from sentinel_slam.apps.fleet.summary import write_summary
from sentinel_slam.errors import BagError
from sentinel_slam.params import Params

from .conftest import csv_rows, write_csv

# bag -> (robot, gates, R); "bad" fails. Scoring mode and per-scan beam counts of each bag:
MODES = {"good": "lidar-only", "glass": "cross-modal", "mirror": "cross-modal"}
MASKED_PER_SCAN = {"good": 0, "glass": 5, "mirror": 2}  # of 100 valid beams a scan
BAGS = {
    "good": ("r1", ["pass"] * 9 + ["degraded"], [0.9] * 9 + [0.5]),
    "glass": ("r1", ["pass"] * 2 + ["degraded"] * 3 + ["reject"] * 5, [0.9] * 2 + [0.4] * 3
              + [0.1] * 5),
    "mirror": ("r2", ["pass"] * 5 + ["degraded"] * 5, [0.8] * 5 + [0.5, 0.45, 0.4, 0.5, 0.5]),
    "bad": ("r2", [], []),
}


@pytest.fixture
def batch(tmp_path, monkeypatch):
    def scorer(src, out, params, csv_path=None, progress=False, **kw):
        name = Path(src).name
        if name == "bad":
            raise BagError(f"cannot read bag {src}: database disk image is malformed")
        _, gates, r = BAGS[name]
        rows = [{**row, "n_beams": 120, "n_valid": 100, "n_masked": MASKED_PER_SCAN[name]}
                for row in csv_rows(gates, r)]
        write_csv(Path(csv_path), rows, counts=True)
        return SimpleNamespace(as_dict=lambda: {"mode": MODES[name], "profile": "paper"})

    monkeypatch.setattr(jobs, "load_scorer", lambda: scorer)
    params = Params()
    chash = config_hash(params, None)
    out = tmp_path / "out"
    js = []
    for name, (robot, _, _) in BAGS.items():
        (tmp_path / "in" / name).mkdir(parents=True)
        (tmp_path / "in" / name / "metadata.yaml").write_text("x")
        js.append(BagJob(name=name, source=str(tmp_path / "in" / name),
                         out_dir=str(out / "bags" / name), params=params, config_hash=chash,
                         robot=robot, adapted=False))
    for j in js:
        run_job(j)
    return out, js


def test_summary_pools_ranks_and_lists_failures(batch):
    out, js = batch
    doc = write_summary(out, js, {"profile": "paper", "config_hash": js[0].config_hash})
    f = doc["fleet"]
    assert (f["bags"], f["scored"], f["failed"], f["missing"]) == (4, 3, 1, 0)
    assert f["verdicts"] == 30
    assert f["counts"] == {"pass": 16, "degraded": 9, "reject": 5}
    assert f["states"]["reject"] == pytest.approx(5 / 30)
    assert [x["bag"] for x in doc["ranking"]] == ["glass", "mirror", "good"]
    assert doc["ranking"][0]["unreliability"] == pytest.approx(0.8)
    assert doc["failed"] == [{"bag": "bad", "path": js[3].source, "robot": "r2",
                              "error": f"cannot read bag {js[3].source}: database disk image "
                                       "is malformed"}]
    r1 = doc["robots"]["r1"]
    assert (r1["bags"], r1["scored"], r1["verdicts"]) == (2, 2, 20)
    assert r1["counts"] == {"pass": 11, "degraded": 4, "reject": 5}
    assert r1["worst_bag"] == "glass"
    assert r1["r_mean"] == pytest.approx((0.9 * 9 + 0.5 + 0.9 * 2 + 0.4 * 3 + 0.1 * 5) / 20)
    r2 = doc["robots"]["r2"]
    assert (r2["bags"], r2["scored"], r2["failed"]) == (2, 1, 1)
    worst = f["worst_stretches"][0]
    assert (worst["bag"], worst["n"], worst["min_r"]) == ("glass", 8, pytest.approx(0.1))
    # Files: strict JSON (no NaN), markdown naming the failure, figures.
    on_disk = json.loads((out / "fleet.json").read_text(), parse_constant=pytest.fail)
    assert on_disk["ranking"] == doc["ranking"]
    md = (out / "fleet.md").read_text()
    assert "## Failed bags" in md
    assert "database disk image is malformed" in md
    assert "| 1 | glass | r1 |" in md
    assert (out / "figures" / "ranking.png").stat().st_size > 1000
    assert (out / "figures" / "robots.png").stat().st_size > 1000
    assert "figures/ranking.png" in md


def test_mode_profile_and_mask_totals_per_robot_and_fleet(batch):
    out, js = batch
    doc = write_summary(out, js, {"profile": "paper", "config_hash": js[0].config_hash},
                        figures=False)
    f, r1, r2 = doc["fleet"], doc["robots"]["r1"], doc["robots"]["r2"]
    # 10 scans a bag, 100 valid beams a scan; the failed bag adds nothing
    assert (f["beams_valid"], f["beams_masked"]) == (3000, 10 * (0 + 5 + 2))
    assert (r1["beams_valid"], r1["beams_masked"]) == (2000, 50)
    assert (r2["beams_valid"], r2["beams_masked"]) == (1000, 20)
    assert f["modes"] == {"cross-modal": 2, "lidar-only": 1}
    assert r1["modes"] == {"cross-modal": 1, "lidar-only": 1}
    assert r2["modes"] == {"cross-modal": 1}
    assert f["profiles"] == r1["profiles"] == [Params().profile_label]
    assert doc["bags"]["good"]["mode"] == "lidar-only"
    md = (out / "fleet.md").read_text()
    assert "Mode: cross-modal (2 bags), lidar-only (1 bag)." in md
    assert "Beams masked by the detectors / valid beams: 70 / 3000 (2.33%) (flags in" in md
    assert "only `gate.mode: mask` also removes them from /scan_adapted" in md
    robots = {line.split(" | ")[0].lstrip("| "): line for line in md.splitlines()
              if line.startswith(("| r1 |", "| r2 |"))}
    assert robots["r1"].endswith(
        f"| cross-modal (1 bag), lidar-only (1 bag) | {Params().profile_label} "
        "| 50 / 2000 (2.50%) |")
    assert robots["r2"].endswith("| 20 / 1000 (2.00%) |")
    assert "| cross-modal | 50 / 1000 (5.00%) |" in md  # the glass bag's ranking row


def test_mask_totals_absent_from_old_csvs_show_as_a_dash(tmp_path, monkeypatch):
    def scorer(src, out, params, csv_path=None, progress=False, **kw):
        write_csv(Path(csv_path), csv_rows(["pass"] * 3, [0.9] * 3))  # no count columns

    monkeypatch.setattr(jobs, "load_scorer", lambda: scorer)
    params = Params()
    (tmp_path / "in" / "old").mkdir(parents=True)
    (tmp_path / "in" / "old" / "metadata.yaml").write_text("x")
    job = BagJob(name="old", source=str(tmp_path / "in" / "old"),
                 out_dir=str(tmp_path / "out" / "bags" / "old"), params=params,
                 config_hash=config_hash(params, None), robot="r1", adapted=False)
    run_job(job)
    doc = write_summary(tmp_path / "out", [job], figures=False)
    assert doc["fleet"]["modes"] == {}
    md = (tmp_path / "out" / "fleet.md").read_text()
    assert "Mode: -. Beams masked by the detectors / valid beams: - (flags" in md


def test_bag_without_outputs_is_missing(batch):
    out, js = batch
    (Path(js[0].out_dir) / "manifest.json").unlink()
    doc = write_summary(out, js, figures=False)
    assert doc["fleet"]["missing"] == 1
    assert doc["missing"] == ["good"]
    assert doc["bags"]["good"]["status"] == "missing"
    assert [x["bag"] for x in doc["ranking"]] == ["glass", "mirror"]
