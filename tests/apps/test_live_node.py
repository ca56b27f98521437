"""`sentinel replay` -> `sentinel live` -> test subscribers, as real processes on loopback.

- The pipeline: every output topic arrives with the right stamps and levels, and the gate states
  equal what `sentinel score` (score_bag) computes offline on the same bag, up to the messages a
  best-effort link dropped (the node reports what it received).
- The paper's QoS finding: a reliable /scan subscriber gets nothing from the best-effort replay
  and its incompatible-QoS event fires, while the node (best effort) scores every scan.
- Dropout: stopping the replayer yields timeout verdicts (R_geo 0, STALE) within timeout + one
  period; a replayer resuming later in the bag is REJECTed until the 10th good frame.

Every process is started here with bounded timeouts and killed in teardown.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("cyclonedds")

from sentinel_slam.apps.scoring import score_bag
from sentinel_slam.params import get_profile
from sentinel_slam.transport import qos as Q
from sentinel_slam.transport.dds import DdsGraph
from sentinel_slam.types import VerdictKind

from .live_support import (
    Collector,
    Proc,
    diag_values,
    domain_for,
    processes,
    until,
    write_glass_run,
)

pytestmark = [pytest.mark.dds, pytest.mark.slow]

PARAMS = """\
sentinel:
  ros__parameters:
    profile: paper
    live:
      status_period_s: 2.0
"""


@pytest.fixture(scope="module")
def glass_bag(tmp_path_factory):
    path = tmp_path_factory.mktemp("live") / "glass_run"
    return write_glass_run(path, duration_s=12.0, glass=(4.0, 7.0))


@pytest.fixture
def params_file(tmp_path):
    p = tmp_path / "params.yaml"
    p.write_text(PARAMS)
    return p



def _collector(domain: int) -> Collector:
    g = DdsGraph(domain, loopback=True)
    c = Collector(g)
    c.add("adapted", "/scan_adapted", "sensor_msgs/msg/LaserScan", Q.SENSOR_DATA)  # slam_toolbox
    c.add("r_geo", "/sentinel/r_geo", "std_msgs/msg/Float32", Q.DEFAULT)
    c.add("r_cross", "/sentinel/r_cross", "std_msgs/msg/Float32", Q.DEFAULT)
    c.add("r", "/sentinel/reliability", "std_msgs/msg/Float32", Q.DEFAULT)
    c.add("diag", "/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", Q.DEFAULT)
    return c


def _sentinel(diags):
    return [d for d in diags if d.status[0].name == "sentinel" and diag_values(d).get("gate")]


def test_replay_live_pipeline_matches_offline(glass_bag, params_file, tmp_path):
    domain = domain_for(1)
    c = _collector(domain)
    c.add("scan_reliable", "/scan", "sensor_msgs/msg/LaserScan", Q.DEFAULT)  # the paper's mistake
    c.start()
    try:
        with processes() as procs:
            live = Proc(["live", "--loopback", "--domain-id", str(domain), "--params",
                         str(params_file), "--duration", "60"], tmp_path / "live.log")
            procs.append(live)
            assert live.wait_for("subscribed to", 20), live.output()
            assert until(lambda: all(c.readers[k].matched for k in ("adapted", "diag", "r")),
                          10), live.output()
            replay = Proc(["replay", str(glass_bag.path), "--loopback", "--domain-id",
                           str(domain), "--wait", "10", "--quiet"], tmp_path / "replay.log")
            procs.append(replay)
            assert replay.wait(40) == 0, replay.output()
            # The stream stopped: the watchdog must speak within timeout + one period.
            assert until(lambda: any(diag_values(d)["reason"] == "timeout"
                                      for d in _sentinel(c.decoded("diag"))), 3.0)
            assert live.terminate(10) == 0, live.output()
    finally:
        c.stop()
        c.graph.close()
    live_out, replay_out = live.output(), replay.output()
    assert "stopping:" in live_out
    assert "scans/s" in live_out  # the periodic status line
    assert "extrinsic camera_depth_optical_frame <- laser from /tf_static" in live_out

    # The paper's QoS finding, reproduced on the wire.
    assert c.samples["scan_reliable"] == []
    assert any(e.kind == "incompatible_qos" and e.policy == "reliability" and e.topic == "/scan"
               for e in c.events)
    assert "incompatible QoS on /scan: reliability" in replay_out

    diags = _sentinel(c.decoded("diag"))
    scans = [d for d in diags if diag_values(d)["kind"] == "scan"]
    last = diag_values(scans[-1])
    received_scans, received_depth = int(last["scans_received"]), int(last["depth_received"])
    n_scans, n_depth = len(glass_bag.scan_stamps), glass_bag.depth_count
    dropped = (n_scans - received_scans) + (n_depth - received_depth)
    assert len(scans) == received_scans
    assert received_scans >= 0.95 * n_scans, f"{n_scans - received_scans} scans lost"

    # Offline reference: `sentinel score` on the same bag.
    offline = []
    score_bag(glass_bag.path, None, get_profile("paper"), on_verdict=offline.append)
    ref = {v.stamp_ns: v for v in offline if v.kind is VerdictKind.SCAN}
    gate_mismatch = 0
    for d in scans:
        vals = diag_values(d)
        stamp = d.header.stamp.sec * 1_000_000_000 + d.header.stamp.nanosec
        v = ref[stamp]
        assert float(vals["r_geo"]) == v.r_geo  # same scan, same arithmetic
        gate_mismatch += vals["gate"] != v.gate.value
        if vals["reason"] != "lidar-only" and dropped == 0:
            assert float(vals["r"]) == v.r
            assert float(vals["r_cross"]) == v.r_cross
    # A dropped depth frame can shift one R_cross update; with the gate's hysteresis that can
    # change up to restore_after (10) later frames. Nothing dropped: identical gates.
    assert gate_mismatch <= 10 * dropped, (gate_mismatch, dropped)
    gates = [diag_values(d)["gate"] for d in scans]
    assert "reject" in gates
    assert gates[-1] == "pass"

    # Levels, stamps, and the other output topics.
    for d in diags:
        vals = diag_values(d)
        expect = 3 if vals["reason"] == "timeout" else \
            {"pass": 0, "degraded": 1, "reject": 2}[vals["gate"]]
        assert d.status[0].level == expect
    adapted = c.decoded("adapted")
    assert len(adapted) == len(scans)
    assert [a.header.stamp for a in adapted] == [d.header.stamp for d in scans]
    for a, d in zip(adapted, scans, strict=True):
        if diag_values(d)["gate"] == "reject":
            assert np.isinf(a.ranges).all()
    r = [x.data for x in c.decoded("r")]
    assert len(r) == len(diags)
    np.testing.assert_array_equal(np.float32([float(diag_values(d)["r"]) for d in diags]),
                                  np.float32(r))
    assert len(c.decoded("r_geo")) == len(c.decoded("r_cross")) == len(diags)
    timeouts = [d for d in diags if diag_values(d)["reason"] == "timeout"]
    assert timeouts
    assert all(float(diag_values(d)["r_geo"]) == 0.0 for d in timeouts)


def test_dropout_and_recovery(glass_bag, params_file, tmp_path):
    domain = domain_for(2)
    c = _collector(domain)
    c.start()
    try:
        with processes() as procs:
            live = Proc(["live", "--loopback", "--domain-id", str(domain), "--params",
                         str(params_file), "--duration", "60"], tmp_path / "live.log")
            procs.append(live)
            assert live.wait_for("subscribed to", 20), live.output()
            assert until(lambda: c.readers["diag"].matched, 10)
            a = Proc(["replay", str(glass_bag.path), "--loopback", "--domain-id", str(domain),
                      "--stop-at", "3.9", "--wait", "10", "--quiet"], tmp_path / "a.log")
            procs.append(a)
            assert a.wait(30) == 0, a.output()

            def timeouts():
                return [(t, d) for t, d in c.timed("diag") if d.status[0].name == "sentinel"
                        and diag_values(d).get("reason") == "timeout"]

            assert until(lambda: len(timeouts()) >= 8, 5.0), live.output()
            b = Proc(["replay", str(glass_bag.path), "--loopback", "--domain-id", str(domain),
                      "--start-at", "9.0", "--stop-at", "12.0", "--wait", "10", "--quiet"],
                     tmp_path / "b.log")
            procs.append(b)
            assert b.wait(30) == 0, b.output()
            time.sleep(0.3)
            live.p.send_signal(2)  # SIGINT: a clean stop as well
            assert live.wait(10) == 0, live.output()
    finally:
        c.stop()
        c.graph.close()
    live_out = live.output()
    assert "publisher on /scan left" in live_out
    assert "clock jump" not in live_out  # a stream resumed later in the bag jumps ahead only

    timed = [(t, d) for t, d in c.timed("diag") if d.status[0].name == "sentinel"
             and diag_values(d).get("gate")]
    kinds = [diag_values(d)["kind"] for _t, d in timed]
    first_tick = kinds.index("watchdog")
    t_last_scan, last_scan = timed[first_tick - 1]
    t_tick, tick = timed[first_tick]
    vals = diag_values(tick)
    assert vals["reason"] == "timeout"
    assert float(vals["r_geo"]) == 0.0
    assert tick.status[0].level == 3
    # Arrival of the first timeout verdict after the last scan's: timeout (1 s) + one period
    # (0.1 s), with 0.2 s for the transport and the node's 50 ms wake-up.
    assert (t_tick - t_last_scan) * 1e-9 <= 1.0 + 0.1 + 0.2
    assert (t_tick - t_last_scan) * 1e-9 >= 0.9
    stamp = lambda d: d.header.stamp.sec * 1_000_000_000 + d.header.stamp.nanosec  # noqa: E731
    assert stamp(tick) - stamp(last_scan) == 1_000_000_000  # stamped last + timeout_s
    # The dropout lasted > timeout + 5 periods: REJECT. The resumed stream needs 10 good frames.
    resumed = [diag_values(d) for _t, d in timed[first_tick:] if diag_values(d)["kind"] == "scan"]
    # One timeout verdict per period of the wall-clock gap: no flood when the resumed stream's
    # stamps are ahead of the elapsed time (the node skips catch-up ticks), none missing.
    first_back = kinds.index("scan", first_tick)
    n_ticks = first_back - first_tick
    gap_s = (timed[first_back][0] - t_last_scan) * 1e-9
    assert (gap_s - 1.0) / 0.1 - 3 <= n_ticks <= (gap_s - 1.0) / 0.1 + 3, (n_ticks, gap_s)
    assert diag_values(timed[first_tick + 5][1])["gate"] == "reject"
    assert len(resumed) >= 12
    assert [v["gate"] for v in resumed[:9]] == ["reject"] * 9
    assert resumed[9]["gate"] == "pass"
    assert all(float(v["r"]) > 0.6 for v in resumed[:10])


@pytest.fixture(scope="module")
def sim_glass_bag(tmp_path_factory):
    sim = pytest.importorskip("sentinel_slam.sim")
    run = sim.simulate_run(sim.builtin_world("arena", condition="glass"), trial=0, seed=0)
    path = tmp_path_factory.mktemp("sim") / "glass_00"
    sim.write_bag(run, path, storage="mcap")
    return path


def _bag_scans(path: Path, lo_s: float, hi_s: float) -> dict[int, bytes]:
    from rosbags.highlevel import AnyReader

    from sentinel_slam.ros import messages as m

    out = {}
    with AnyReader([path], default_typestore=m.TYPESTORE) as r:
        t0 = r.start_time
        conns = [c for c in r.connections if c.topic == "/scan"]
        for c, t, raw in r.messages(connections=conns):
            if t0 + lo_s * 1e9 <= t <= t0 + hi_s * 1e9:
                msg = m.deserialize(raw, c.msgtype)
                out[m.stamp_ns(msg.header.stamp)] = msg.ranges.tobytes()
    return out


def test_simulated_glass_run_matches_offline(sim_glass_bag, params_file, tmp_path):
    """A window of a simulated glass run (`sentinel simulate` data) through replay -> live:
    same R_geo / R_cross / R / gate as `sentinel score` on the whole bag, and /scan_adapted
    passes PASS scans through bit-identical."""
    lo, hi = 18.0, 26.0
    domain = domain_for(3)
    c = _collector(domain)
    c.start()
    try:
        with processes() as procs:
            live = Proc(["live", "--loopback", "--domain-id", str(domain), "--params",
                         str(params_file), "--duration", "60"], tmp_path / "live.log")
            procs.append(live)
            assert live.wait_for("subscribed to", 20), live.output()
            assert until(lambda: c.readers["adapted"].matched and c.readers["diag"].matched, 10)
            replay = Proc(["replay", str(sim_glass_bag), "--loopback", "--domain-id",
                           str(domain), "--start-at", str(lo), "--stop-at", str(hi), "--wait",
                           "10", "--quiet"], tmp_path / "replay.log")
            procs.append(replay)
            assert replay.wait(40) == 0, replay.output()
            time.sleep(0.3)
            assert live.terminate(10) == 0, live.output()
    finally:
        c.stop()
        c.graph.close()
    bag_scans = _bag_scans(sim_glass_bag, lo, hi)
    offline = []
    score_bag(sim_glass_bag, None, get_profile("paper"), on_verdict=offline.append)
    ref = {v.stamp_ns: v for v in offline if v.kind is VerdictKind.SCAN}
    diags = [d for d in _sentinel(c.decoded("diag")) if diag_values(d)["kind"] == "scan"]
    assert len(diags) >= 0.95 * len(bag_scans)
    received_depth = int(diag_values(diags[-1])["depth_received"])
    stamps = []
    for i, d in enumerate(diags):
        vals = diag_values(d)
        stamp = d.header.stamp.sec * 1_000_000_000 + d.header.stamp.nanosec
        stamps.append(stamp)
        v = ref[stamp]
        assert float(vals["r_geo"]) == v.r_geo
        assert vals["gate"] == v.gate.value
        # After the window's first depth frames both hold the same R_cross.
        if i >= 5 and received_depth > 0:
            assert float(vals["r_cross"]) == pytest.approx(v.r_cross, abs=1e-12)
            assert float(vals["r"]) == pytest.approx(v.r, abs=1e-12)
    adapted = {m_.header.stamp.sec * 1_000_000_000 + m_.header.stamp.nanosec: m_
               for m_ in c.decoded("adapted")}
    passed = [s for s, d in zip(stamps, diags, strict=True) if diag_values(d)["gate"] == "pass"]
    assert passed
    for s in passed:
        assert adapted[s].ranges.tobytes() == bag_scans[s]
