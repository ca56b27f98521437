"""Hostile DDS input: malformed CDR, a LaserScan with 10^7 beams, a depth image whose data
disagrees with its header, a 100 MB message. The live node must not crash or stall: it counts
each, warns once per kind and goes on scoring the good scans.

First NodeCore directly (every kind, repeated, with the processing time of each bounded), then
real processes: `sentinel live --loopback` fed by a participant in this process."""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import pytest

from sentinel_slam.apps.live import NodeCore
from sentinel_slam.params import get_profile
from sentinel_slam.ros import messages as m
from sentinel_slam.transport.dds_codec import encode
from sentinel_slam.types import CameraModel, DepthFrame, Scan

F32 = np.float32
T0 = 1_700_000_000_000_000_000
BEAMS = 720


def _scan(i: int, n: int = BEAMS) -> Scan:
    return Scan(np.full(n, 3.0, F32), float(F32(-math.pi)), float(F32(2 * math.pi / n)), 0.15,
                12.0, T0 + i * 100_000_000, "laser", scan_time=float(F32(0.1)))


def _scan_payload(i: int, n: int = BEAMS) -> bytes:
    return bytes(encode(m.scan_to_msg(_scan(i, n)), "sensor_msgs/msg/LaserScan"))


def _depth_msg(i: int, w: int = 848, h: int = 480):
    img = np.full((h, w), 3000, np.uint16)
    return m.depth_to_msg(DepthFrame(img, "16UC1", T0 + i * 33_000_000, "cam"))


def _short_depth_payload(i: int) -> bytes:
    # The header says 848x480 16UC1 (step 1696) but the data holds 1000 bytes.
    msg = _depth_msg(i)
    msg.data = np.zeros(1000, np.uint8)
    return bytes(encode(msg, "sensor_msgs/msg/Image"))


def _bad_utf8_scan(i: int) -> bytes:
    """A LaserScan whose frame_id is not UTF-8: valid CDR framing (Cyclone's writer accepts
    it), not a valid ROS message (every ROS client rejects it)."""
    s = _scan(i)
    s = Scan(s.ranges, s.angle_min, s.angle_increment, s.range_min, s.range_max, s.stamp_ns,
             "QQQQQQ", scan_time=s.scan_time)
    p = bytes(encode(m.scan_to_msg(s), "sensor_msgs/msg/LaserScan"))
    return p.replace(b"QQQQQQ", b"\xff\xfe\xfd\xfc\xfb\xfa")


def _hostile(kind: str, i: int) -> tuple[str, bytes]:
    if kind == "malformed message":
        return "scan", b"\x00\x01\x00\x00" + bytes(range(256)) * 3
    if kind == "malformed string":
        return "scan", _bad_utf8_scan(i)
    if kind == "100 MB image":
        img = np.zeros((7240, 7240), np.uint16)  # a valid 16UC1 Image of 100 MiB
        return "depth", bytes(encode(m.depth_to_msg(DepthFrame(img, "16UC1", T0, "cam")),
                                     "sensor_msgs/msg/Image"))
    if kind == "scan with 10^5 beams":
        return "scan", _scan_payload(i, 100_000)
    if kind == "scan with too many beams":
        return "scan", _scan_payload(i, 10_000_000)
    if kind == "oversized message":
        return "depth", b"\x00\x01\x00\x00" + bytes(100 * 1024 * 1024)
    if kind == "depth image whose data disagrees with its header":
        return "depth", _short_depth_payload(i)
    if kind == "tf message with too many transforms":
        from sentinel_slam.types import Transform

        tr = Transform.from_rpy((0.1, 0.0, 0.2), (0.0, 0.0, 0.0), "base_link", "laser")
        return "tf_static", bytes(encode(m.transforms_to_tfmsg([tr] * 100_000, T0),
                                         "tf2_msgs/msg/TFMessage"))
    if kind == "oversized depth image":
        msg = _depth_msg(i, w=8, h=8)
        msg.width, msg.height, msg.step = 100_000, 100_000, 200_000
        return "depth", bytes(encode(msg, "sensor_msgs/msg/Image"))
    raise AssertionError(kind)


KINDS = ("malformed message", "malformed string", "scan with too many beams", "oversized message",
         "depth image whose data disagrees with its header", "oversized depth image",
         "tf message with too many transforms")


class _Sink:
    def __init__(self) -> None:
        self.items: list[tuple[str, bytes]] = []

    def __call__(self, key: str, payload) -> None:
        self.items.append((key, bytes(payload)))

    def adapted(self) -> int:
        return sum(k == "scan_adapted" for k, _ in self.items)


def test_node_core_drops_each_kind_counts_it_and_warns_once():
    # max_message_bytes raised so the 10^7-beam scan (40 MB) gets past the size bound and is
    # caught by the beam bound; the 100 MB message still exceeds it.
    params = get_profile("paper").with_values({"live.max_message_bytes": 64 * 1024 * 1024})
    sink, logs = _Sink(), []
    core = NodeCore(params, sink, log=logs.append)
    cam = CameraModel.from_fov(848, 480, math.radians(87), math.radians(58), frame="cam")
    core.handle("camera_info",
                bytes(encode(m.camera_to_msg(cam, T0), "sensor_msgs/msg/CameraInfo")))
    good = 0
    payloads = {k: _hostile(k, 0) for k in KINDS}
    for rep in range(5):
        for kind in KINDS:
            key, payload = payloads[kind]
            t0 = time.perf_counter()
            core.handle(key, payload)
            # Not a stall: the bounds are checked before anything is decoded or allocated
            # per element (the 10^7-beam scan is a zero-copy view).
            assert time.perf_counter() - t0 < 0.5, kind
            core.handle("scan", _scan_payload(good))
            good += 1
        core.handle("depth", bytes(encode(_depth_msg(rep), "sensor_msgs/msg/Image")))
    logged = {"malformed string": "malformed message"}  # the same kind to the node
    want: dict[str, int] = {}
    for kind in KINDS:
        want[logged.get(kind, kind)] = want.get(logged.get(kind, kind), 0) + 5
    assert core.stats.dropped == want
    for kind in want:
        assert sum(f"dropped {kind} on" in line for line in logs) == 1, (kind, logs)
    assert sink.adapted() == good  # every good scan was scored and published
    assert "dropped " in core.status_line()


def test_the_bounds_are_parameters_with_reasons():
    from dataclasses import fields

    from sentinel_slam.params import LiveParams

    docs = {f.name: f.metadata.get("doc", "") for f in fields(LiveParams)}
    for name in ("max_message_bytes", "max_beams", "max_image_pixels", "max_transforms"):
        assert len(docs[name]) > 40, name  # says why the default is what it is
    p = get_profile("paper").live
    assert p.max_message_bytes >= 848 * 480 * 4  # admits a D435i depth image, even 32FC1
    assert p.max_beams >= 6400


# --------------------------------------------------------------------------- real processes

PARAMS = """\
sentinel:
  ros__parameters:
    profile: paper
    topics:
      depth: /camera/depth/image_rect_raw
    live:
      status_period_s: 1.0
"""


@pytest.mark.dds
@pytest.mark.slow
def test_live_node_survives_hostile_participants(tmp_path: Path):
    pytest.importorskip("cyclonedds")
    # The process helpers of the live-node tests (tests/ is on sys.path under pytest).
    from apps.live_support import Collector, Proc, domain_for, processes
    from sentinel_slam.transport import qos as Q
    from sentinel_slam.transport.dds import DdsGraph

    domain = domain_for(71)
    params = tmp_path / "params.yaml"
    params.write_text(PARAMS)
    # Our side may send what the node must refuse.
    g = DdsGraph(domain, loopback=True, max_sample_bytes=256 * 1024 * 1024)
    scan_w = g.writer("/scan", "sensor_msgs/msg/LaserScan", Q.SENSOR_DATA)
    depth_w = g.writer("/camera/depth/image_rect_raw", "sensor_msgs/msg/Image",
                       Q.SYSTEM_DEFAULT_IMAGE)
    c = Collector(g)
    c.add("adapted", "/scan_adapted", "sensor_msgs/msg/LaserScan", Q.SENSOR_DATA)
    c.start()
    sent_good = 0
    try:
        with processes() as procs:
            live = Proc(["live", "--loopback", "--domain-id", str(domain), "--params",
                         str(params), "--duration", "60"], tmp_path / "live.log")
            procs.append(live)
            assert live.wait_for("subscribed to", 30), live.output()
            deadline = time.monotonic() + 15
            while not (scan_w.matched and c.readers["adapted"].matched):
                assert time.monotonic() < deadline, live.output()
                time.sleep(0.05)
            time.sleep(0.5)
            # A Cyclone writer refuses garbage CDR, so the malformed sample is one with a
            # non-UTF-8 string; the 10^7-beam scan (40 MB) and the 100 MB message exceed
            # live.max_message_bytes and are discarded by the node's Cyclone before they are
            # reassembled; a 10^5-beam scan (400 kB) passes that bound and meets max_beams.
            hostile = [_hostile(k, 0) for k in ("malformed string", "scan with too many beams",
                                                "depth image whose data disagrees with its "
                                                "header", "100 MB image",
                                                "scan with 10^5 beams")]
            for i in range(60):  # 6 s of 10 Hz scans, a hostile message every 5th period
                scan_w.write(_scan_payload(i))
                sent_good += 1
                if i % 5 == 2:
                    key, payload = hostile[(i // 5) % len(hostile)]
                    assert (scan_w if key == "scan" else depth_w).write(payload)
                time.sleep(0.1)
            time.sleep(1.0)
            assert live.p.poll() is None, live.output()  # still running
            assert live.terminate(15) == 0, live.output()
    finally:
        c.stop()
        g.close()
    out = live.output()
    assert "Traceback" not in out
    got = len(c.decoded("adapted"))
    # Best effort on loopback may lose a scan or two beside 100 MB bursts; not a stall.
    assert got >= 0.9 * sent_good, (got, sent_good, out)
    for kind in ("malformed message", "scan with too many beams",
                 "depth image whose data disagrees with its header"):
        assert out.count(f"dropped {kind} on") == 1, (kind, out)
    # The node's own count: each hostile kind that reached it was counted, not raised.
    assert "dropped " in out.splitlines()[-1]
    assert "stopping:" in out
