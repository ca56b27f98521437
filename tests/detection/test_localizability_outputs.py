"""Localizability through the engine and every output: verdict results, the gate option,
the scored bag's topic, CSV columns and diagnostics keys, the live node's topic."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest

from sentinel_slam.apps.live import NodeCore, outputs_for
from sentinel_slam.core import Engine
from sentinel_slam.params import get_profile
from sentinel_slam.ros import messages as m
from sentinel_slam.types import GateState

from .test_localizability import BOX, CORRIDOR, noisy_scan

S = 1_000_000_000


def lp(**over):
    values = {"detection.localizability.enabled": True,
              # low thresholds, so that the corridor's scans pass the reliability gate
              "gate.pass_above": 0.2, "gate.reject_below": 0.1}
    values.update(over)
    return get_profile("paper").with_values(values)


def stamped(scan, i):
    from dataclasses import replace

    return replace(scan, stamp_ns=1_700_000_000 * S + i * S // 10, scan_time=0.1)


def test_engine_verdict_carries_the_result():
    eng = Engine(lp())
    v = eng.feed_scan(stamped(noisy_scan(CORRIDOR, 0.0, 0.3, 0.0), 0))[-1]
    res = v.detection["localizability"]
    assert res.score < 1.0
    assert abs(res.values["degenerate_dir_deg"]) < 10.0
    assert v.gate is GateState.PASS  # a degenerate scan is not wrong: nothing by default
    box = eng.feed_scan(stamped(noisy_scan(BOX, 1.3, 1.7, 0.2), 1))[-1]
    assert box.detection["localizability"].score == 1.0
    assert math.isnan(box.detection["localizability"].values["degenerate_dir_deg"])


def test_off_by_default():
    eng = Engine(get_profile("paper"))
    v = eng.feed_scan(stamped(noisy_scan(CORRIDOR, 0.0, 0.3, 0.0), 0))[-1]
    assert not v.detection or "localizability" not in v.detection


def test_degrade_option_marks_degenerate_scans_degraded():
    eng = Engine(lp(**{"detection.localizability.degrade": True}))
    corridor = noisy_scan(CORRIDOR, 0.0, 0.3, 0.0)
    box = noisy_scan(BOX, 1.3, 1.7, 0.2)
    v0 = eng.feed_scan(stamped(box, 0))[-1]
    assert v0.gate is GateState.PASS
    v1 = eng.feed_scan(stamped(corridor, 1))[-1]
    assert v1.gate is GateState.DEGRADED
    assert v1.adapted is not None
    assert not np.array_equal(v1.adapted[np.isfinite(corridor.ranges)],
                              corridor.ranges[np.isfinite(corridor.ranges)])
    # the reliability gate itself is untouched: the next constrained scan passes at once
    v2 = eng.feed_scan(stamped(box, 2))[-1]
    assert v2.gate is GateState.PASS
    assert eng.counters.gate["degraded"] == 1


def test_degrade_never_raises_a_rejected_scan():
    eng = Engine(lp(**{"detection.localizability.degrade": True, "gate.pass_above": 0.99,
                       "gate.reject_below": 0.98, "gate.reject_after": 1}))
    v = eng.feed_scan(stamped(noisy_scan(CORRIDOR, 0.0, 0.3, 0.0), 0))[-1]
    assert v.gate is GateState.REJECT


@pytest.fixture(scope="module")
def corridor_bag(tmp_path_factory):
    from sentinel_slam.sim import builtin_world, simulate_run, write_bag

    world = builtin_world("corridor_long").with_duration(2.0)
    run = simulate_run(world, trial=0, seed=0)
    path = tmp_path_factory.mktemp("loc") / "corridor"
    write_bag(run, path)
    return path, len(run.scans)


def test_score_writes_topic_csv_and_diagnostics(corridor_bag, tmp_path):
    from rosbags.highlevel import AnyReader

    from sentinel_slam.apps.scoring import score_bag

    bag, n_scans = corridor_bag
    params = get_profile("deployment").with_values({"detection.localizability.enabled": True})
    res = score_bag(bag, tmp_path / "out", params, csv_path=tmp_path / "scans.csv")
    assert res.loc_scans == n_scans
    assert res.loc_degenerate >= 0.9 * n_scans
    assert f"{res.loc_degenerate} of {n_scans} scans do not fix the pose" in res.summary()
    with AnyReader([tmp_path / "out"], default_typestore=m.TYPESTORE) as r:
        conns = [c for c in r.connections if c.topic == "/sentinel/localizability"]
        assert len(conns) == 1
        assert conns[0].msgtype == "std_msgs/msg/Float32"
        values = [r.deserialize(d, c.msgtype).data for c, _, d in r.messages(conns)]
        diags = [r.deserialize(d, c.msgtype) for c, _, d in r.messages(
            [c for c in r.connections if c.topic == "/diagnostics"])]
    assert len(values) == n_scans
    assert np.mean(np.array(values) < 1.0) >= 0.9  # the corridor does not fix its axis
    kv = {k.key: k.value for k in diags[-1].status[0].values}
    assert "localizability" in kv
    assert "degenerate_dir_deg" in kv
    with open(tmp_path / "scans.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    scan_rows = [row for row in rows if row["reason"] != "timeout"]
    assert len(scan_rows) == n_scans
    assert {"localizability", "loc_x", "loc_y", "loc_yaw", "degenerate_dir_deg"} <= set(rows[0])
    assert np.allclose([float(r["localizability"]) for r in scan_rows], values, atol=1e-6)


def test_score_without_the_detector_adds_no_topic(corridor_bag, tmp_path):
    from rosbags.highlevel import AnyReader

    from sentinel_slam.apps.scoring import score_bag

    bag, _ = corridor_bag
    res = score_bag(bag, tmp_path / "out", get_profile("deployment"))
    assert res.loc_scans == 0
    assert "fix the pose" not in res.summary()
    with AnyReader([tmp_path / "out"], default_typestore=m.TYPESTORE) as r:
        assert "/sentinel/localizability" not in {c.topic for c in r.connections}


def test_live_core_publishes_localizability():
    items = []
    params = lp()
    assert "localizability" in outputs_for(params)
    assert "localizability" not in outputs_for(get_profile("paper"))
    core = NodeCore(params, lambda k, p: items.append((k, bytes(p))), log=lambda _: None,
                    mono_ns=lambda: 10 * S, wall_ns=lambda: 1_800_000_000 * S)
    for i, scan in enumerate([noisy_scan(CORRIDOR, 0.0, 0.3, 0.0),
                              noisy_scan(BOX, 1.3, 1.7, 0.2)]):
        core.handle("scan", m.serialize(m.scan_to_msg(stamped(scan, i))))
    got = [m.deserialize(p, outputs_for(params)["localizability"]).data for k, p in items
           if k == "localizability"]
    assert len(got) == 2
    assert got[0] < 1.0
    assert got[1] == 1.0
    assert "localizability 1.00 |" in core.status_line()
    core.handle("scan", m.serialize(m.scan_to_msg(stamped(noisy_scan(CORRIDOR, 0, 0.3, 0), 2))))
    assert "free along " in core.status_line()
