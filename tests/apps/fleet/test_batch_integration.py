"""`sentinel batch` end to end on a LocalCluster of two workers over a dozen bags, one corrupt.

Checks: every good bag scored exactly as `sentinel score` scores it (CSV and adapted bag byte for
byte), the corrupt bag reported with its one-line error, the summary consistent with the per-bag
CSVs, a second run skips everything, deleting one output re-scores only that bag, a killed batch
re-run finishes the rest, and the CLI's exit codes.
"""

from __future__ import annotations

import csv
import json
import logging
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from sentinel_slam.apps.fleet.run import run_batch
from sentinel_slam.cli import main
from sentinel_slam.params import Params
from sentinel_slam.ros.bag import BagReader

from .conftest import write_scan_bag
from .simbags import build_sim_fleet

distributed = pytest.importorskip("distributed")

pytestmark = pytest.mark.slow

ROBOT_PATTERN = r"/(?P<robot>r\d)/"


@pytest.fixture(scope="module")
def client():
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address="127.0.0.1:0",
        silence_logs=logging.ERROR,
    ) as cluster, distributed.Client(cluster) as c:
        yield c


@pytest.fixture(scope="module")
def fleet(tmp_path_factory, client):
    """11 simulated 10 s runs over three robots (directory bags in MCAP and sqlite3, bare .mcap
    files, all five conditions, one LiDAR-only, two with a USB dropout) and a truncated .mcap."""
    root = tmp_path_factory.mktemp("fleet")
    return root, build_sim_fleet(root, client)


@pytest.fixture(scope="module")
def reference(fleet, tmp_path_factory):
    """Each good bag scored by `sentinel score` (the CLI, in process)."""
    _, bags = fleet
    ref = tmp_path_factory.mktemp("ref")
    for name, path in bags.items():
        if name == "r3__corrupt":
            continue
        rc = main(["score", str(path), "--out", str(ref / name), "--csv", str(ref / f"{name}.csv"),
                   "--quiet", "--no-progress", "--profile", "paper"])  # = Params() below
        assert rc == 0
    return ref


@pytest.fixture(scope="module")
def first_run(fleet, client, tmp_path_factory):
    root, _ = fleet
    out = tmp_path_factory.mktemp("batch") / "out"
    result = run_batch([str(root)], out, Params(), client=client, robot_pattern=ROBOT_PATTERN,
                       progress=False)
    return out, result


def _messages(path: Path) -> list[tuple[str, str, int, bytes]]:
    with BagReader(path) as bag:
        return [(m.topic, m.msgtype, m.timestamp_ns, bytes(m.data)) for m in bag.messages()]


def test_good_bags_scored_exactly_as_sentinel_score(fleet, reference, first_run):
    _, bags = fleet
    out, result = first_run
    assert result.total == 12
    assert result.scored == 11
    assert result.workers == 2
    for name in bags:
        if name == "r3__corrupt":
            continue
        d = out / "bags" / name
        assert (d / "scans.csv").read_bytes() == (reference / f"{name}.csv").read_bytes(), name
        assert _messages(d / "adapted") == _messages(reference / name), name


def test_corrupt_bag_reported_and_the_batch_went_on(fleet, first_run):
    _, bags = fleet
    out, result = first_run
    assert [n for n, _ in result.failed] == ["r3__corrupt"]
    err = result.failed[0][1]
    assert str(bags["r3__corrupt"]) in err
    assert "\n" not in err
    rec = json.loads((out / "bags" / "r3__corrupt" / "error.json").read_text())
    assert rec["error"] == err
    assert rec["kind"] == "input"
    assert sorted(p.name for p in (out / "bags" / "r3__corrupt").iterdir()) == ["error.json"]
    doc = json.loads((out / "fleet.json").read_text())
    assert doc["failed"] == [{"bag": "r3__corrupt", "path": str(bags["r3__corrupt"]),
                              "robot": "r3", "error": err}]
    assert "r3__corrupt" in (out / "fleet.md").read_text()


def _csv_reference(path: Path) -> dict:
    """Plain-loop statistics of one per-scan CSV."""
    rows = list(csv.DictReader(path.open(newline="")))
    counts = {"pass": 0, "degraded": 0, "reject": 0}  # scans: shares are of scans
    timeout_counts = {"pass": 0, "degraded": 0, "reject": 0}  # watchdog ticks, apart
    timeouts = 0
    r_scans = []
    runs, cur = [], None
    for row in rows:
        t, r = float(row["stamp"]), float(row["r"])
        if row["reason"] == "timeout":
            timeouts += 1
            timeout_counts[row["gate"]] += 1
        else:
            counts[row["gate"]] += 1
            if "no depth yet" not in row["reason"].split("; "):
                r_scans.append(r)  # with a camera: R over the scans after the first frame
        if row["gate"] != "pass":
            if cur is None:
                cur = {"start": t, "end": t, "n": 0, "min_r": r}
            cur["end"], cur["n"], cur["min_r"] = t, cur["n"] + 1, min(cur["min_r"], r)
        elif cur is not None:
            runs.append(cur)
            cur = None
    if cur is not None:
        runs.append(cur)
    runs.sort(key=lambda x: (-(x["end"] - x["start"]), -x["n"], x["min_r"], x["start"]))
    return {"verdicts": len(rows), "counts": counts, "timeouts": timeouts,
            "timeout_counts": timeout_counts,
            "scans": len(rows) - timeouts, "r_min": min(r_scans),
            "r_sum": sum(r_scans), "r_scans": len(r_scans), "runs": runs}


def test_summary_consistent_with_the_csvs(fleet, first_run):
    _, bags = fleet
    out, _ = first_run
    doc = json.loads((out / "fleet.json").read_text())
    robots: dict[str, dict] = {}
    total = {"pass": 0, "degraded": 0, "reject": 0}
    for name in bags:
        if name == "r3__corrupt":
            continue
        ref = _csv_reference(out / "bags" / name / "scans.csv")
        got = doc["bags"][name]
        assert got["status"] == "ok"
        assert got["robot"] == name[:2]
        for key in ("verdicts", "counts", "timeouts", "timeout_counts", "scans"):
            assert got[key] == ref[key], (name, key)
        assert got["r_min"] == ref["r_min"]
        assert got["r_scans"] == ref["r_scans"]
        assert got["r_mean"] == pytest.approx(ref["r_sum"] / ref["r_scans"], rel=1e-12)
        assert got["n_stretches"] == len(ref["runs"])
        worst = [{k: s[k] for k in ("start", "end", "n", "min_r")}
                 for s in got["worst_stretches"]]
        assert worst == ref["runs"][:5], name
        agg = robots.setdefault(name[:2], {"pass": 0, "degraded": 0, "reject": 0, "bags": 0})
        agg["bags"] += 1
        for g in total:
            agg[g] += ref["counts"][g]
            total[g] += ref["counts"][g]
    assert doc["fleet"]["counts"] == total
    for robot, agg in robots.items():
        assert doc["robots"][robot]["scored"] == agg["bags"]
        assert doc["robots"][robot]["counts"] == {g: agg[g] for g in total}
    # The bags with glass-like stretches and dropouts are the least reliable ones.
    ranked = [x["bag"] for x in doc["ranking"]]
    assert len(ranked) == 11
    unrel = [x["unreliability"] for x in doc["ranking"]]
    assert unrel == sorted(unrel, reverse=True)
    assert doc["bags"]["r1__shining_00"]["counts"]["reject"] > 0  # the dropout ends in REJECT
    assert doc["bags"]["r1__shining_00"]["timeouts"] > 0  # a 2.5 s dropout
    assert doc["bags"]["r1__clean_00"]["timeouts"] == 0
    assert doc["fleet"]["timeouts"] == sum(doc["bags"][n]["timeouts"] for n in ranked)


def _manifests(out: Path) -> dict[str, float]:
    return {p.parent.name: json.loads(p.read_text())["finished_at"]
            for p in sorted((out / "bags").glob("*/manifest.json"))}


def test_second_run_skips_everything_and_deleting_one_output_rescored_only_that_bag(
        fleet, reference, first_run, client):
    root, _ = fleet
    out, _ = first_run
    before = _manifests(out)
    assert len(before) == 11
    again = run_batch([str(root)], out, Params(), client=client, robot_pattern=ROBOT_PATTERN,
                      progress=False)
    assert (again.scored, again.skipped, again.skipped_failed) == (0, 11, 1)
    assert again.workers == 0  # nothing to do: the cluster was not even asked
    assert _manifests(out) == before
    assert again.summary["fleet"]["counts"] == first_run[1].summary["fleet"]["counts"]

    (out / "bags" / "r2__mixed_00" / "scans.csv").unlink()
    shutil.rmtree(out / "bags" / "r1__shining_00" / "adapted")
    third = run_batch([str(root)], out, Params(), client=client, robot_pattern=ROBOT_PATTERN,
                      progress=False)
    assert (third.scored, third.skipped) == (2, 9)
    after = _manifests(out)
    changed = sorted(n for n in after if after[n] != before[n])
    assert changed == ["r1__shining_00", "r2__mixed_00"]
    for name in changed:
        assert (out / "bags" / name / "scans.csv").read_bytes() == \
            (reference / f"{name}.csv").read_bytes()
        assert _messages(out / "bags" / name / "adapted") == _messages(reference / name)


def test_changed_parameters_rescore_everything(fleet, client, tmp_path):
    _, bags = fleet
    out = tmp_path / "out"
    some = [str(bags["r1__clean_00"]), str(bags["r2__clean_01"])]  # named clean_00, clean_01
    run_batch(some, out, Params(), client=client, progress=False, adapted=False)
    again = run_batch(some, out, Params().with_values({"gate.pass_above": 0.9999}),
                      client=client, progress=False, adapted=False)
    assert again.scored == 2
    doc = json.loads((out / "fleet.json").read_text())
    assert doc["bags"]["clean_00"]["counts"]["pass"] == 0  # R < 0.9999 everywhere


def _sentinel(*args: str, **kw) -> subprocess.Popen:
    exe = Path(sys.executable).with_name("sentinel")
    return subprocess.Popen([str(exe), *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, **kw)


KILL_SET = ("r1__clean_00", "r1__glass_00", "r1__mirror_00", "r2__mixed_00", "r3__shining_01",
            "r3__corrupt")


def _stop_after(proc: subprocess.Popen, out: Path, manifests: int, sig: int) -> str:
    """Send `sig` to the batch (and, for SIGKILL, its workers) once `manifests` bags are done."""
    deadline = time.monotonic() + 60
    try:
        while len(list(out.glob("bags/*/manifest.json"))) < manifests \
                and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.02)
    finally:
        if proc.poll() is None:
            if sig == signal.SIGKILL:
                os.killpg(proc.pid, sig)  # the batch and its workers, nothing else
            else:
                proc.send_signal(sig)
    try:
        return proc.communicate(timeout=60)[1]
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        raise


def test_stopped_and_killed_batch_rerun_finishes_the_rest(fleet, reference, tmp_path):
    _, bags = fleet
    out = tmp_path / "out"
    # the reference's profile, named
    args = [str(bags[n]) for n in KILL_SET] + ["--profile", "paper"]
    # SIGTERM (a scheduler's time limit): a clean stop.
    proc = _sentinel("batch", *args, "--out", str(out), "--workers", "1", "--no-progress",
                     start_new_session=True)
    err = _stop_after(proc, out, 1, signal.SIGTERM)
    if proc.returncode != 1:  # 1: it finished before the signal
        assert proc.returncode == 128 + signal.SIGTERM, err
        assert "run the same command again to finish" in err
    assert not (out / ".sentinel-batch.lock").exists()
    # SIGKILL: no clean-up at all (a stale lock, perhaps a staging directory).
    proc = _sentinel("batch", *args, "--out", str(out), "--workers", "1",
                     start_new_session=True)
    _stop_after(proc, out, len(list(out.glob("bags/*/manifest.json"))) + 1, signal.SIGKILL)
    done = len(list(out.glob("bags/*/manifest.json")))
    assert done >= 1
    proc = _sentinel("batch", *args, "--out", str(out), "--workers", "1", "--no-progress")
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 1, err  # the corrupt bag
    doc = json.loads((out / "fleet.json").read_text())
    assert doc["run"]["skipped"] == done
    assert doc["run"]["scored"] == 5 - done
    assert doc["fleet"]["scored"] == 5
    assert f"failed: corrupt: cannot read bag {bags['r3__corrupt']}" in err
    assert not list(out.glob("bags/*/.staging-*"))
    for name in KILL_SET[:-1]:
        short = name.split("__")[1]
        assert (out / "bags" / short / "scans.csv").read_bytes() == \
            (reference / f"{name}.csv").read_bytes()
        assert _messages(out / "bags" / short / "adapted") == _messages(reference / name)


def test_cli_on_a_running_scheduler_all_good_exits_0(fleet, client, tmp_path, capsys):
    _, bags = fleet
    out = tmp_path / "out"
    rc = main(["batch", str(bags["r1__clean_00"]), str(bags["r3__clean_02"]), "--out", str(out),
               "--scheduler", client.scheduler.address, "--csv-only"])
    err = capsys.readouterr().err
    assert rc == 0, err
    assert "2 bags, 2 to score on 2 workers" in err
    assert "sentinel batch: 2/2 bags, 0 failed, " in err  # progress (stderr is not a terminal)
    assert "scans/s" in err
    assert "2 of 2 bags scored" in err
    assert not (out / "bags" / "clean_00" / "adapted").exists()
    assert (out / "bags" / "clean_02" / "scans.csv").is_file()
    assert len(client.scheduler_info()["workers"]) == 2  # the shared cluster is left running


def test_unplaceable_bag_is_reported_and_cached(client, tmp_path):
    seg = ((0.65, 0.306), (1.80, 0.306))  # T1 -> T2 of the arena
    for i in range(3):
        write_scan_bag(tmp_path / "fleet" / f"run{i}", n=100, seed=i, path_xy=seg,
                       bad=(70, 95) if i == 1 else None)
    write_scan_bag(tmp_path / "fleet" / "nopose", n=50)
    out = tmp_path / "out"
    res = run_batch([str(tmp_path / "fleet")], out, Params(), client=client, world="arena",
                    progress=False, figures=False)
    spatial = res.summary["spatial"]
    assert spatial["bags"] == 3
    assert spatial["located"] == 300
    assert [f["bag"] for f in spatial["failed"]] == ["nopose"]
    assert "no pose topic" in spatial["failed"][0]["error"]
    assert spatial["tiles"]["T1"]["scans"] + spatial["tiles"]["T2"]["scans"] == 300
    stamps = {p: p.stat().st_mtime_ns for p in out.glob("bags/*/spatial.json")}
    assert len(stamps) == 4  # the unplaceable bag is cached as such
    again = run_batch([str(tmp_path / "fleet")], out, Params(), client=client, world="arena",
                      progress=False, figures=False)
    assert again.summary["spatial"]["tiles"] == spatial["tiles"]
    assert {p: p.stat().st_mtime_ns for p in out.glob("bags/*/spatial.json")} == stamps
    assert again.workers == 0  # the bag without poses is cached as unplaceable too
    assert again.summary["spatial"]["failed"] == spatial["failed"]


def test_world_map_over_all_simulated_runs(fleet, first_run, client):
    root, _ = fleet
    out, _ = first_run
    res = run_batch([str(root)], out, Params(), client=client, robot_pattern=ROBOT_PATTERN,
                    world="arena", progress=False)
    assert res.scored == 0  # placing bags on the map does not re-score them
    doc = res.summary
    spatial = doc["spatial"]
    assert spatial["failed"] == []
    assert spatial["bags"] == 11
    assert spatial["pose_topic"] == "/ground_truth/odom"
    verdicts = sum(b["verdicts"] for b in doc["bags"].values() if b["status"] == "ok")
    assert spatial["scans"] == verdicts
    assert 0.95 * verdicts <= spatial["located"] <= verdicts
    in_tiles = sum(t["scans"] for t in spatial["tiles"].values())
    assert 0 < in_tiles <= spatial["located"]
    assert sum(c[2] for c in spatial["grid"]["cells"]) <= spatial["located"]
    assert (out / "figures" / "spatial.png").is_file()
    assert "## Spatial map" in (out / "fleet.md").read_text()
    stamps = {p: p.stat().st_mtime_ns for p in out.glob("bags/*/spatial.json")}
    again = run_batch([str(root)], out, Params(), client=client, robot_pattern=ROBOT_PATTERN,
                      world="arena", progress=False, figures=False)
    assert again.workers == 0
    assert {p: p.stat().st_mtime_ns for p in out.glob("bags/*/spatial.json")} == stamps
    assert again.summary["spatial"]["tiles"] == spatial["tiles"]
