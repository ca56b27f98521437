"""The spatial map: verdicts placed on the arena's tiles from a pose topic, summed over runs."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from sentinel_slam.apps.fleet.jobs import BagJob, config_hash, run_job
from sentinel_slam.apps.fleet.spatial import (
    SPATIAL,
    resolve_world,
    run_spatial,
    spatial_state,
    spatial_summary,
)
from sentinel_slam.apps.fleet.summary import write_summary
from sentinel_slam.errors import WorldError
from sentinel_slam.params import Params
from sentinel_slam.sim.world import builtin_world

from .conftest import write_scan_bag

# Along the bottom row of the arena: T1 (x 0.62-1.23) then T2 (x 1.23-1.85), at y = 0.306.
SEGMENT = ((0.65, 0.306), (1.80, 0.306))


@pytest.fixture
def scored(tmp_path):
    params = Params()
    chash = config_hash(params, None)
    js = []
    for name, kw in {"clean": {}, "glass": {"bad": (100, 140)},
                     "odom": {"pose_topic": "/odometry/filtered"}}.items():
        src = write_scan_bag(tmp_path / "in" / name, n=150, path_xy=SEGMENT, **kw)
        job = BagJob(name=name, source=str(src), out_dir=str(tmp_path / "out" / "bags" / name),
                     params=params, config_hash=chash, adapted=False)
        assert run_job(job).status == "ok"
        js.append(job)
    return tmp_path / "out", js


def manual_tiles(job: BagJob) -> dict[str, dict[str, int]]:
    """Tile of each verdict from the segment's known motion, with a plain loop."""
    world = builtin_world("arena")
    with open(Path(job.out_dir) / "scans.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    t0 = float(rows[0]["stamp"])
    duration = (2 * 150 - 1) * 0.05  # the pose track spans the odometry samples
    (x0, y0), (x1, y1) = SEGMENT
    out: dict[str, dict[str, int]] = {}
    for row in rows:
        f = min(max((float(row["stamp"]) - t0) / duration, 0.0), 1.0)
        tile = world.tile_at(x0 + f * (x1 - x0), y0 + f * (y1 - y0))
        counts = out.setdefault(tile, {"pass": 0, "degraded": 0, "reject": 0})
        counts[row["gate"]] += 1
    return out


def test_bags_are_placed_on_the_tiles_their_poses_cross(scored):
    out, js = scored
    spec = resolve_world("arena")
    clean, glass, _ = js
    for job in (clean, glass):
        assert not spatial_state(job, spec)
        assert run_spatial(job, spec).status == "ok"
        assert spatial_state(job, spec)
        doc = json.loads((Path(job.out_dir) / SPATIAL).read_text())
        assert doc["pose_topic"] == "/ground_truth/odom"
        assert doc["located"] == doc["verdicts"] == 150
        assert {k: v["counts"] for k, v in doc["tiles"].items()} == manual_tiles(job)
    summary = spatial_summary([clean, glass], spec)
    assert summary["bags"] == 2
    assert summary["located"] == 300
    t1, t2 = summary["tiles"]["T1"], summary["tiles"]["T2"]
    assert t1["bags"] == t2["bags"] == 2
    assert t1["scans"] + t2["scans"] == 300
    assert t1["states"]["pass"] == 1.0  # the glass stretch (scans 100-140) is in T2
    assert t2["states"]["pass"] < 0.8
    assert t2["r_mean"] < t1["r_mean"]
    assert summary["tiles"]["T5"]["scans"] == 0
    cells = summary["grid"]["cells"]
    assert sum(c[2] for c in cells) == 300
    # Figures and markdown.
    doc = write_summary(out, [clean, glass], {}, summary)
    assert (out / "figures" / "spatial.png").stat().st_size > 1000
    md = (out / "fleet.md").read_text()
    assert "## Spatial map" in md
    assert "| T2 | " in md
    assert doc["spatial"]["tiles"]["T2"]["scans"] == t2["scans"]


def test_rescoring_invalidates_the_cached_placement(scored):
    _, js = scored
    spec = resolve_world("arena")
    run_spatial(js[0], spec)
    assert spatial_state(js[0], spec)
    run_job(js[0])
    assert not spatial_state(js[0], spec)


def test_missing_pose_topic_fails_that_bag_only(scored):
    _, js = scored
    spec = resolve_world("arena")
    res = run_spatial(js[2], spec)  # poses on /odometry/filtered... which is the fallback
    assert res.status == "ok"
    res = run_spatial(js[2], resolve_world("arena", "/amcl_pose"))
    assert res.status == "failed"
    assert "no pose topic /amcl_pose" in res.error


def test_bad_world_is_an_error():
    with pytest.raises(WorldError, match="world file not found"):
        resolve_world("no-such-world.yaml")
