"""Score vs live through the one driver, without a transport: a simulated bag's payloads fed to
the live node's core in bag order on a clock that follows bag time give the verdicts that
`sentinel score` gives for the same bag (scans and timeout ticks alike)."""

from __future__ import annotations

import pytest

from sentinel_slam.apps.live import OUTPUTS, NodeCore
from sentinel_slam.apps.scoring import score_bag
from sentinel_slam.params import get_profile
from sentinel_slam.ros import messages as m
from sentinel_slam.ros.bag import BagReader

# The laser frame named up front: the live node then configures the camera from /tf_static and
# the first CameraInfo, before any depth frame, as the offline scorer's pre-pass does (without
# it the live node learns the laser frame from the first scan and ignores the depth frames
# before it).
PARAMS = get_profile("paper").with_values({"extrinsic.laser_frame": "laser"})


@pytest.fixture(scope="module")
def dropout_bag(tmp_path_factory):
    from sentinel_slam.sim import builtin_world, simulate_run, write_bag
    from sentinel_slam.sim.world import FaultSpec

    w = builtin_world("arena", condition="mirror").with_duration(8.0)
    w = w.with_faults(FaultSpec(dropouts=((3.0, 2.0),)))   # a USB dropout: timeout verdicts
    run = simulate_run(w, trial=2, seed=11)
    return write_bag(run, tmp_path_factory.mktemp("lvs") / "mirror_dropout")


def _live_diagnostics(bag_path):
    """Every /diagnostics message the live core publishes, fed the bag's input topics in order
    with its clock at bag time."""
    t = PARAMS.topics
    keys = {t.scan: "scan", t.depth: "depth", t.camera_info: "camera_info",
            t.tf_static: "tf_static"}
    now = {"ns": 0}
    out: list[bytes] = []
    core = NodeCore(PARAMS, lambda key, payload: out.append(bytes(payload))
                    if key == "diagnostics" else None,
                    log=lambda _line: None, mono_ns=lambda: now["ns"], wall_ns=lambda: now["ns"])
    with BagReader(bag_path) as bag:
        end_ns = bag.end_ns
        for raw in bag.messages():
            now["ns"] = raw.timestamp_ns
            core.tick()  # the wall clock moves on before each message, as it does live
            key = keys.get(raw.connection.topic)
            if key is not None:
                core.handle(key, raw.data)
    now["ns"] = end_ns
    core.tick()
    return [m.deserialize(payload, OUTPUTS["diagnostics"]) for payload in out]


def _verdict_statuses(diagnostics):
    """(stamp_ns, key-values) of the `sentinel` statuses of verdicts (not the "no publisher
    yet" ones)."""
    rows = []
    for d in diagnostics:
        st = d.status[0]
        kv = [(k.key, k.value) for k in st.values]
        if st.name == "sentinel" and dict(kv).get("gate"):
            rows.append((d.header.stamp.sec * 1_000_000_000 + d.header.stamp.nanosec, kv))
    return rows


def _live_verdicts(bag_path):
    """(stamp_ns, kind, r_geo, r_cross, r, gate, reason) of every verdict the live core
    publishes on /diagnostics."""
    rows = []
    for stamp, kv in _verdict_statuses(_live_diagnostics(bag_path)):
        kv = dict(kv)
        rows.append((stamp, kv["kind"], kv["r_geo"], kv["r_cross"], kv["r"], kv["gate"],
                     kv["reason"]))
    return rows


def test_live_core_gives_the_offline_verdicts(dropout_bag):
    offline = []
    score_bag(dropout_bag, None, PARAMS, on_verdict=offline.append)
    got = _live_verdicts(dropout_bag)
    assert len(got) == len(offline)
    # The scans before the first CameraInfo: live knows no camera yet (LiDAR-only, R = R_geo),
    # the scorer's pre-pass already does (R_cross 0 until the first depth frame). From the
    # first CameraInfo on, the two see the same thing.
    k = next(i for i, r in enumerate(got) if "lidar-only" not in r[6])
    assert 0 < k <= 2
    assert all(v.reason == "no depth yet" for v in offline[:k])
    got, offline = got[k:], offline[k:]
    want = [(v.stamp_ns, v.kind.value, v.gate.value, v.reason) for v in offline]
    assert sum(1 for r in got if r[1] == "watchdog") >= 10          # the dropout spoke
    # the same verdicts in the same order: stamps, kinds, gate states and reasons ...
    assert [(r[0], r[1], r[5], r[6]) for r in got] == want
    # ... and the same scores, as /diagnostics formats them
    diag = [m.diagnostics_msg(v) for v in offline]
    want_scores = [tuple({k.key: k.value for k in d.status[0].values}[x]
                         for x in ("r_geo", "r_cross", "r")) for d in diag]
    assert [r[2:5] for r in got] == want_scores


# what only the live node knows: its drop accounting and its latencies
LIVE_ONLY = ("scans_received", "depth_received", "proc_us", "wait_us", "transport_us")


def test_score_and_live_write_the_same_diagnostics(dropout_bag, tmp_path):
    """One code turns a verdict into its messages: the output bag's /diagnostics statuses have
    the live node's key-values in the same order, less the node's own, with the same values
    once both know the camera."""
    out = tmp_path / "scored"
    score_bag(dropout_bag, out, PARAMS)
    with BagReader(out) as bag:
        conns = bag.connections_for([PARAMS.topics.diagnostics])
        offline = [kv for _, kv in _verdict_statuses(bag.deserialize(raw)
                                                     for raw in bag.messages(conns))]
    live = [[(k, v) for k, v in kv if k not in LIVE_ONLY]
            for _, kv in _verdict_statuses(_live_diagnostics(dropout_bag))]
    assert len(live) == len(offline) > 50
    assert [[k for k, _ in kv] for kv in live] == [[k for k, _ in kv] for kv in offline]
    assert {k for kv in offline for k, _ in kv} >= {"kind", "n_beams", "n_valid", "profile"}
    k = next(i for i, kv in enumerate(live) if "lidar-only" not in dict(kv)["reason"])
    assert 0 < k <= 2
    assert live[k:] == offline[k:]
