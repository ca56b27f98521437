"""Summaries count scans and watchdog ticks apart: shares are of scans, ticks are their own
count, and "min R" says what it is over (with a camera: the scans after the first depth frame;
LiDAR-only: all scans). Checked against plain loops over the per-verdict stream."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import pytest

from sentinel_slam.apps.fleet.stats import R_OVER_ALL, R_OVER_DEPTH, bag_stats_from_csv
from sentinel_slam.apps.fleet.summary import aggregate, render_markdown, summarize
from sentinel_slam.apps.scoring import score_bag
from sentinel_slam.params import get_profile
from sentinel_slam.sim import builtin_world, simulate_run, write_bag
from sentinel_slam.sim.world import FaultSpec
from sentinel_slam.types import VerdictKind


@pytest.fixture(scope="module")
def sim_bag(tmp_path_factory) -> Path:
    """A simulated glass run with a 2.5 s USB dropout: cross-modal, ticks, scans before the
    first depth frame."""
    world = builtin_world("arena", "glass").with_duration(8.0)
    world = world.with_faults(FaultSpec(dropouts=((3.0, 2.5),)))
    return write_bag(simulate_run(world, 0, 0), tmp_path_factory.mktemp("sim") / "run")


def _rows(path: Path) -> list[dict]:
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


@pytest.mark.parametrize("lidar_only", [False, True], ids=["cross_modal", "lidar_only"])
def test_score_result_counts_scans_and_ticks_apart(sim_bag, tmp_path, lidar_only):
    got: list = []
    res = score_bag(sim_bag, None, get_profile("paper"), csv_path=tmp_path / "v.csv",
                    lidar_only=lidar_only, on_verdict=got.append)
    scans = [v for v in got if v.kind is VerdictKind.SCAN]
    ticks = [v for v in got if v.kind is VerdictKind.WATCHDOG]
    assert len(ticks) > 10
    assert res.scans == len(scans)
    assert res.watchdog == len(ticks)
    for state in ("pass", "degraded", "reject"):
        assert res.gate[state] == sum(v.gate.value == state for v in scans)
        assert res.watchdog_gate[state] == sum(v.gate.value == state for v in ticks)
        assert math.isclose(res.share(state), res.gate[state] / len(scans), rel_tol=1e-12)
    # R statistics: over the scans after the first depth frame (cross-modal), else all.
    if lidar_only:
        over = scans
        assert res.r_over == "scans (all: LiDAR-only)"
    else:
        over = [v for v in scans if "no depth yet" not in v.reason.split("; ")]
        assert len(over) < len(scans)  # the first scans come before the first depth frame
        assert res.r_over == "scans after the first depth frame"
    assert res.r_scans == len(over)
    assert res.r_min == min(v.r for v in over)
    assert math.isclose(res.r_mean, sum(v.r for v in over) / len(over), rel_tol=1e-12)
    text = res.summary()
    assert f"of {len(scans)} scans" in text
    assert f"{len(ticks)} watchdog ticks" in text
    assert f"over {len(over)} {res.r_over}" in text
    assert "verdicts" not in text.split("gate", 1)[1].split("\n", 1)[0]


def _reference_stats(rows: list[dict]) -> dict:
    """Plain loop over the CSV rows."""
    scans = [r for r in rows if "timeout" not in r["reason"].split("; ")]
    ticks = [r for r in rows if "timeout" in r["reason"].split("; ")]
    lidar = bool(scans) and all("lidar-only" in r["reason"].split("; ") for r in scans)
    over = scans if lidar else [r for r in scans if "no depth yet" not in r["reason"].split("; ")]
    out = {"scans": len(scans), "timeouts": len(ticks), "r_scans": len(over)}
    for g in ("pass", "degraded", "reject"):
        n = 0
        for r in scans:
            if r["gate"] == g:
                n += 1
        out[g] = n / len(scans)
        out["tick_" + g] = sum(1 for r in ticks if r["gate"] == g)
    rs = [float(r["r"]) for r in over]
    out["r_min"], out["r_mean"] = min(rs), sum(rs) / len(rs)
    out["r_over"] = R_OVER_ALL if lidar else R_OVER_DEPTH
    return out


@pytest.mark.parametrize("lidar_only", [False, True], ids=["cross_modal", "lidar_only"])
def test_fleet_bag_stats_count_scans_and_ticks_apart(sim_bag, tmp_path, lidar_only):
    csv_path = tmp_path / "v.csv"
    score_bag(sim_bag, None, get_profile("paper"), csv_path=csv_path, lidar_only=lidar_only)
    ref = _reference_stats(_rows(csv_path))
    st = bag_stats_from_csv(csv_path)
    assert st["scans"] == ref["scans"]
    assert st["timeouts"] == ref["timeouts"] > 10
    assert st["verdicts"] == ref["scans"] + ref["timeouts"]
    assert sum(st["counts"].values()) == st["scans"]
    for g in ("pass", "degraded", "reject"):
        assert math.isclose(st["states"][g], ref[g], rel_tol=1e-12)
        assert st["timeout_counts"][g] == ref["tick_" + g]
    assert math.isclose(st["unreliability"], 1.0 - ref["pass"], rel_tol=1e-12, abs_tol=1e-15)
    assert st["r_over"] == ref["r_over"]
    assert st["r_scans"] == ref["r_scans"]
    assert st["r_min"] == ref["r_min"]
    assert math.isclose(st["r_mean"], ref["r_mean"], rel_tol=1e-12)


def _record(name: str, robot: str, stats: dict) -> dict:
    return {"name": name, "path": name, "robot": robot, "output": name, "status": "ok", **stats}


def test_fleet_summary_pools_scans_and_names_the_r_set(sim_bag, tmp_path):
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    score_bag(sim_bag, None, get_profile("paper"), csv_path=a)
    score_bag(sim_bag, None, get_profile("paper"), csv_path=b, lidar_only=True)
    sa, sb = bag_stats_from_csv(a), bag_stats_from_csv(b)
    recs = [_record("cam", "r1", sa), _record("lidar", "r1", sb)]
    agg = aggregate(recs)
    assert agg["scans"] == sa["scans"] + sb["scans"]
    assert agg["timeouts"] == sa["timeouts"] + sb["timeouts"]
    for g in ("pass", "degraded", "reject"):
        assert agg["counts"][g] == sa["counts"][g] + sb["counts"][g]
        assert math.isclose(agg["states"][g], agg["counts"][g] / agg["scans"], rel_tol=1e-12)
    assert agg["r_min"] == min(sa["r_min"], sb["r_min"])
    assert agg["r_scans"] == sa["r_scans"] + sb["r_scans"]
    assert R_OVER_DEPTH in agg["r_over"]
    assert R_OVER_ALL in agg["r_over"]
    doc = summarize(recs, {"profile": "paper"})
    md = render_markdown(doc)
    assert f"{agg['scans']} scans: pass" in md
    assert f"{agg['timeouts']} watchdog ticks" in md
    assert "shares of scans" in md
    # The per-robot row: its scans column is the denominator of its shares.
    robot = doc["robots"]["r1"]
    assert sum(robot["counts"].values()) == robot["scans"]


def test_old_manifests_are_recounted(tmp_path, monkeypatch):
    # A bag scored by a version whose shares pooled scans and ticks is recounted from its CSV.
    from sentinel_slam.apps.fleet.summary import collect

    class Job:
        name, source, robot = "old", "old", "r"
        out_dir = str(tmp_path)

    csv_path = tmp_path / "scans.csv"
    csv_path.write_text(
        "stamp,r_geo,r_cross,r,validity,variance,n_compare,n_agree,gate,reason\n"
        "1.0,0.9,0,0.9,1,0,0,0,pass,lidar-only\n"
        "2.0,0,0,0,0,0,0,0,degraded,timeout\n", encoding="utf-8")
    (tmp_path / "manifest.json").write_text(json.dumps({"stats": {"verdicts": 2, "scans": 1}}))
    from sentinel_slam.apps.fleet import summary as summary_mod

    monkeypatch.setattr(summary_mod, "job_state", lambda job, *a: "complete")
    (rec,) = collect([Job()])
    assert rec["states"]["pass"] == 1.0
    assert rec["timeouts"] == 1
    assert rec["timeout_counts"]["degraded"] == 1
