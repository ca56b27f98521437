"""Fleet summary from per-bag outputs: pooling, ranking, robots, failures, files."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from sentinel_slam.apps.fleet import jobs
from sentinel_slam.apps.fleet.jobs import BagJob, config_hash, run_job
from sentinel_slam.apps.fleet.summary import write_summary
from sentinel_slam.errors import BagError
from sentinel_slam.params import Params

from .conftest import csv_rows, write_csv

# bag -> (robot, gates, R); "bad" fails.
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
        write_csv(Path(csv_path), csv_rows(gates, r))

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


def test_bag_without_outputs_is_missing(batch):
    out, js = batch
    (Path(js[0].out_dir) / "manifest.json").unlink()
    doc = write_summary(out, js, figures=False)
    assert doc["fleet"]["missing"] == 1
    assert doc["missing"] == ["good"]
    assert doc["bags"]["good"]["status"] == "missing"
    assert [x["bag"] for x in doc["ranking"]] == ["glass", "mirror"]
