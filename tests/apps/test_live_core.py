"""NodeCore without a transport: payloads in, payloads out, on a fake clock.

The node must produce exactly what the Engine decides (same gates, same scores), stamp outputs
with the scan's stamp, run the watchdog on its own clock in the scans' stamp domain, configure
the camera from /tf_static + CameraInfo, and survive malformed input.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sentinel_slam.apps.live import OUTPUTS, NodeCore
from sentinel_slam.core import Engine
from sentinel_slam.params import get_profile
from sentinel_slam.ros import messages as m
from sentinel_slam.types import DepthFrame, GateState, Scan

from .live_support import (
    ANGLE_INC,
    ANGLE_MIN,
    T0_NS,
    TF_BASE_CAMLINK,
    TF_BASE_LASER,
    TF_CAMLINK_OPT,
    camera_model,
    clean_ranges,
    depth_image,
    glass_ranges,
)

S = 1_000_000_000


class Clock:
    def __init__(self) -> None:
        self.mono = 10 * S
        self.wall = 1_800_000_000 * S

    def advance(self, seconds: float) -> None:
        self.mono += round(seconds * S)
        self.wall += round(seconds * S)


class Sink:
    def __init__(self) -> None:
        self.items: list[tuple[str, bytes]] = []

    def __call__(self, key: str, payload) -> None:
        self.items.append((key, bytes(payload)))

    def decoded(self, key: str) -> list:
        return [m.deserialize(p, OUTPUTS[key]) for k, p in self.items if k == key]

    def sentinel_diags(self) -> list:
        return [d for d in self.decoded("diagnostics") if d.status[0].name == "sentinel"]


def _core(params=None):
    clock, sink, logs = Clock(), Sink(), []
    core = NodeCore(params or get_profile("paper"), sink, log=logs.append,
                    mono_ns=lambda: clock.mono, wall_ns=lambda: clock.wall)
    return core, clock, sink, logs


def _scan(i: int, ranges=None, stamp=None) -> Scan:
    return Scan(clean_ranges() if ranges is None else ranges, ANGLE_MIN, ANGLE_INC, 0.15, 12.0,
                T0_NS + i * S // 10 if stamp is None else stamp, "laser", scan_time=0.1)


def _payload(msg) -> bytes:
    return m.serialize(msg)


def _values(diag) -> dict[str, str]:
    return {kv.key: kv.value for kv in diag.status[0].values}


def test_before_any_scan_reports_no_publisher():
    core, clock, sink, logs = _core()
    core.tick()
    (d,) = sink.sentinel_diags()
    assert d.status[0].level == 3  # STALE
    assert d.status[0].message == "no publisher on /scan"
    clock.advance(0.5)
    core.tick()
    assert len(sink.sentinel_diags()) == 1  # once a second
    clock.advance(4.6)
    core.tick()
    assert logs == ["no publisher on /scan after 5 s"]
    transport = [d for d in sink.decoded("diagnostics") if d.status[0].name == "sentinel/transport"]
    assert transport[-1].status[0].message == "no publisher on /scan after 5 s"
    core.on_publishers("scan", 1)
    clock.advance(1.0)
    core.tick()
    assert "waiting for the first scan on /scan (1 publisher)" in \
        sink.sentinel_diags()[-1].status[0].message


def test_publisher_matched_in_time_gives_no_warning():
    core, clock, _sink, logs = _core()
    clock.advance(1.0)
    core.on_publishers("scan", 1)
    clock.advance(10.0)
    core.tick()
    assert not any("no publisher" in x for x in logs)


def test_lidar_only_outputs_match_the_engine():
    params = get_profile("paper").with_values({"topics.depth": ""})
    core, clock, sink, _ = _core(params)
    rng = np.random.default_rng(1)
    scans = [_scan(i, glass_ranges(rng) if 10 <= i < 25 else None) for i in range(40)]
    for s in scans:
        core.handle("scan", _payload(m.scan_to_msg(s)))
        clock.advance(0.1)
        core.tick()
    ref = Engine(params)
    expected = [v for s in scans for v in ref.feed_scan(s)]
    diags = sink.sentinel_diags()
    assert len(diags) == len(expected) == 40
    for d, v in zip(diags, expected, strict=True):
        vals = _values(d)
        assert m.stamp_ns(d.header.stamp) == v.stamp_ns
        assert vals["gate"] == v.gate.value
        assert float(vals["r_geo"]) == v.r_geo
        assert float(vals["r"]) == v.r
        assert vals["reason"] == "lidar-only"
        assert d.status[0].level == {"pass": 0, "degraded": 1, "reject": 2}[v.gate.value]
    gates = [v.gate for v in expected]
    assert GateState.REJECT in gates
    assert gates[-1] is GateState.PASS
    adapted = sink.decoded("scan_adapted")
    assert len(adapted) == 40
    for a, v in zip(adapted, expected, strict=True):
        np.testing.assert_array_equal(a.ranges, v.adapted)
        assert m.stamp_ns(a.header.stamp) == v.stamp_ns
    assert [f.data for f in sink.decoded("reliability")] == \
        [float(np.float32(v.r)) for v in expected]
    assert len(sink.decoded("r_geo")) == len(sink.decoded("r_cross")) == 40


def test_watchdog_runs_on_the_node_clock_in_the_stamp_domain():
    """Stamps are from 2023, the clock is 2027: the timeout still fires 1 s after the last scan
    arrived, with the tick stamped last + 1 s, and then once per scan period."""
    core, clock, sink, _ = _core(get_profile("paper").with_values({"topics.depth": ""}))
    for i in range(10):
        core.handle("scan", _payload(m.scan_to_msg(_scan(i))))
        clock.advance(0.1)
        core.tick()
    last = T0_NS + 9 * S // 10
    clock.advance(0.85)  # 0.95 s since the last scan
    core.tick()
    assert all(_values(d)["reason"] != "timeout" for d in sink.sentinel_diags())
    clock.advance(0.05)
    core.tick()
    d = sink.sentinel_diags()[-1]
    vals = _values(d)
    assert vals["reason"] == "timeout"
    assert float(vals["r_geo"]) == 0.0
    assert d.status[0].level == 3
    assert m.stamp_ns(d.header.stamp) == last + S
    clock.advance(0.55)
    core.tick()
    ticks = [d for d in sink.sentinel_diags() if _values(d)["reason"] == "timeout"]
    period = core.engine.watchdog.period_ns()  # the scans' scan_time, as the engine reads it
    assert abs(period - S // 10) <= 1000
    assert [m.stamp_ns(t.header.stamp) - last for t in ticks] == \
        [S + k * period for k in range(len(ticks))]
    assert len(ticks) == 6
    # No /scan_adapted for a tick; the gate rejects after 5 ticks.
    assert len(sink.decoded("scan_adapted")) == 10
    assert _values(ticks[4])["gate"] == "reject"


def test_resumed_stream_far_ahead_does_not_flood_catch_up_ticks():
    core, clock, sink, logs = _core(get_profile("paper").with_values({"topics.depth": ""}))
    for i in range(5):
        core.handle("scan", _payload(m.scan_to_msg(_scan(i))))
        clock.advance(0.1)
    clock.advance(2.0)
    core.tick()
    n_ticks = sum(_values(d)["reason"] == "timeout" for d in sink.sentinel_diags())
    # Ticks at 1.0 s + k periods after the last scan, up to the 2.1 s elapsed.
    period = core.engine.watchdog.period_ns()
    assert n_ticks == (round(2.1 * S) - S) // period + 1
    # The stream resumes with stamps a year ahead (a restamped replay).
    core.handle("scan", _payload(m.scan_to_msg(_scan(0, stamp=T0_NS + 365 * 86400 * S))))
    n_after = sum(_values(d)["reason"] == "timeout" for d in sink.sentinel_diags())
    assert n_after - n_ticks <= 1
    assert any("catch-up timeout verdicts not emitted" in x for x in logs)


def _cross_inputs(core, cam, i):
    img = depth_image(cam, glass=False)
    stamp = T0_NS + i * S // 10 + 3_000_000
    core.handle("depth", _payload(m.depth_to_msg(DepthFrame(img, "16UC1", stamp, cam.frame))))
    core.handle("camera_info", _payload(m.camera_to_msg(cam, stamp)))


def test_camera_from_tf_static_and_camera_info():
    core, clock, sink, logs = _core()
    cam = camera_model(160, 90)
    tf = m.transforms_to_tfmsg([TF_BASE_LASER, TF_BASE_CAMLINK, TF_CAMLINK_OPT], T0_NS)
    core.handle("tf_static", _payload(tf))
    for i in range(12):
        core.handle("scan", _payload(m.scan_to_msg(_scan(i))))
        _cross_inputs(core, cam, i)
        clock.advance(0.1)
    expected = (TF_CAMLINK_OPT.inverse() @ TF_BASE_CAMLINK.inverse() @ TF_BASE_LASER).matrix
    np.testing.assert_allclose(core.extrinsic.matrix, expected, atol=1e-12)
    assert core.extrinsic_source == "/tf_static"
    assert any("extrinsic camera_depth_optical_frame <- laser from /tf_static" in x for x in logs)
    vals = [_values(d) for d in sink.sentinel_diags()]
    assert vals[0]["reason"] == "lidar-only"  # the first scan came before the CameraInfo
    assert int(vals[-1]["n_compare"]) >= 10
    assert float(vals[-1]["r_cross"]) == 1.0  # the scan agrees with the depth image
    assert vals[-1]["gate"] == "pass"


def test_extrinsic_from_parameters():
    params = get_profile("paper").with_values({
        "extrinsic.source": "parameters",
        "extrinsic.camera_in_laser_rpy": [-math.pi / 2, 0.0, -math.pi / 2],
    })
    core, _clock, _sink, _ = _core(params)
    cam = camera_model(160, 90)
    core.handle("scan", _payload(m.scan_to_msg(_scan(0))))
    _cross_inputs(core, cam, 0)
    assert core.extrinsic_source == "parameters"
    # Laser +x (forward) is the optical +z.
    p = core.extrinsic.apply(np.array([[2.0, 0.0, 0.0]]))[0]
    np.testing.assert_allclose(p, [0.0, 0.0, 2.0], atol=1e-12)


def test_malformed_payloads_are_counted_not_raised():
    core, _clock, sink, logs = _core()
    core.handle("scan", b"\x00\x01\x00\x00garbage")
    core.handle("scan", b"")
    core.handle("depth", b"\x00\x09\x00\x00" + bytes(20))
    assert core.stats.malformed == {"scan": 2, "depth": 1, "camera_info": 0, "tf_static": 0,
                                    "tf": 0, "map": 0, "clock": 0}
    assert sum("malformed message on /scan" in x for x in logs) == 1
    assert sink.items == []
    core.handle("scan", _payload(m.scan_to_msg(_scan(0))))
    assert len(sink.sentinel_diags()) == 1


def test_problems_reported_once_and_in_status():
    core, _clock, sink, logs = _core()
    core.on_problem("qos reader /scan", "incompatible QoS on /scan: reliability")
    core.on_problem("qos reader /scan", "incompatible QoS on /scan: reliability")
    assert logs == ["incompatible QoS on /scan: reliability"]
    (d,) = sink.decoded("diagnostics")
    assert d.status[0].name == "sentinel/transport"
    assert d.status[0].level == 1
    assert "incompatible QoS on /scan: reliability" in core.status_line()


def test_status_line_rates_and_shares():
    core, clock, _sink, _ = _core(get_profile("paper").with_values({"topics.depth": ""}))
    snap = core.window_snapshot()
    for i in range(20):
        core.handle("scan", _payload(m.scan_to_msg(_scan(i))))
        clock.advance(0.1)
    line = core.status_line(snap, 2.0)
    assert line.startswith("10.0 scans/s, 0.0 depth/s | pass 100% degraded 0% reject 0%")
    assert "last R 1.000 pass" in line


@pytest.mark.parametrize("depth_topic", ["", "/camera/depth/image_rect_raw"])
def test_lidar_only_ignores_camera_topics(depth_topic):
    params = get_profile("paper").with_values({"topics.depth": depth_topic})
    core, _c, _s, _l = _core(params)
    assert core.use_camera is bool(depth_topic)


def test_depth_without_extrinsic_is_reported_and_scored_lidar_only():
    core, clock, sink, logs = _core()
    cam = camera_model(160, 90)
    for i in range(35):  # no /tf_static at all
        core.handle("scan", _payload(m.scan_to_msg(_scan(i))))
        _cross_inputs(core, cam, i)
        clock.advance(0.1)
    assert core.extrinsic is None
    (warning,) = [x for x in logs if "camera is not configured" in x]
    assert "no camera_depth_optical_frame <- laser chain on /tf_static" in warning
    assert {_values(d)["reason"] for d in sink.sentinel_diags()} == {"lidar-only"}
    # The chain arrives late: from then on R_cross is computed.
    core.handle("tf_static", _payload(m.transforms_to_tfmsg(
        [TF_BASE_LASER, TF_BASE_CAMLINK, TF_CAMLINK_OPT], T0_NS)))
    for i in range(35, 40):
        core.handle("scan", _payload(m.scan_to_msg(_scan(i))))
        _cross_inputs(core, cam, i)
        clock.advance(0.1)
    assert core.extrinsic_source == "/tf_static"
    assert float(_values(sink.sentinel_diags()[-1])["r_cross"]) == 1.0


def test_node_outputs_are_the_verdict_messages_topics():
    """Both transports create their writers from node_outputs: the verdict messages' topics,
    /sentinel/beams only when a per-beam detector runs, reflections with the session map."""
    from sentinel_slam.apps.live_endpoints import node_outputs

    plain = node_outputs(_core(get_profile("paper"))[0])
    assert list(plain) == ["scan_adapted", "r_geo", "r_cross", "reliability", "diagnostics"]
    assert plain["scan_adapted"] == ("/scan_adapted", m.MSGTYPES["scan"])
    deployed = get_profile("deployment").with_values(
        {"session_map.enabled": True, "detection.localizability.enabled": True})
    outs = node_outputs(_core(deployed)[0])
    assert list(outs) == ["scan_adapted", "r_geo", "r_cross", "reliability", "diagnostics",
                          "localizability", "beams", "reflections"]
    assert outs["beams"][0] == "/sentinel/beams"
    assert outs["reflections"] == ("/sentinel/reflections", "nav_msgs/msg/OccupancyGrid")
