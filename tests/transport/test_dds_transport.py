"""Cyclone DDS endpoints in one process on loopback: raw payloads, QoS events, USER_DATA.

Each test uses its own DDS domain (see live_support.domain_for) so parallel runs do not
cross-talk; everything stays on 127.0.0.1.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

pytest.importorskip("cyclonedds")

import itertools

from apps.live_support import domain_for
from sentinel_slam.ros import messages as m
from sentinel_slam.transport import idl
from sentinel_slam.transport import qos as Q
from sentinel_slam.transport.dds import DdsGraph
from sentinel_slam.transport.dds_codec import decode, encode
from sentinel_slam.types import DepthFrame, Scan, Transform

pytestmark = pytest.mark.dds

SCAN = "sensor_msgs/msg/LaserScan"
IMAGE = "sensor_msgs/msg/Image"


def _until(pred, timeout_s=5.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(0.02)
    return pred()


def _take_all(graph, reader, n, timeout_s=5.0):
    got = []
    deadline = time.monotonic() + timeout_s
    while len(got) < n and time.monotonic() < deadline:
        graph.wait(0.1)
        got.extend(reader.take())
    return got


@pytest.fixture
def graphs(request):
    d = domain_for(hash(request.node.name) % 50)
    a, b = DdsGraph(d, loopback=True), DdsGraph(d, loopback=True)
    yield a, b
    a.close()
    b.close()


def _scan_msg(i):
    r = np.linspace(0.2, 5.0, 1800, dtype=np.float32) + i
    return m.scan_to_msg(Scan(r, -np.pi, 2 * np.pi / 1800, 0.15, 12.0, 1_000 + i, "laser"))


def test_raw_payloads_cross_participants_unchanged(graphs):
    a, b = graphs
    w = a.writer("/scan", SCAN, Q.SENSOR_DATA)
    r = b.reader("/scan", SCAN, Q.SENSOR_DATA)
    assert _until(lambda: w.matched == 1 and r.matched == 1)
    sent = [bytes(encode(_scan_msg(i))) for i in range(5)]
    for p in sent:
        assert w.write(p)
    got = _take_all(b, r, 5)
    assert [s.data for s in got] == sent
    assert all(g.source_ns <= h.source_ns for g, h in itertools.pairwise(got))
    back = decode(got[3].data, SCAN)
    np.testing.assert_array_equal(back.ranges, _scan_msg(3).ranges)


def test_depth_image_848x480_over_loopback(graphs):
    a, b = graphs
    w = a.writer("/camera/depth/image_rect_raw", IMAGE, Q.SYSTEM_DEFAULT_IMAGE)
    r = b.reader("/camera/depth/image_rect_raw", IMAGE, Q.SENSOR_DATA)
    assert _until(lambda: w.matched == 1)
    img = np.random.default_rng(0).integers(0, 10000, (480, 848), dtype=np.uint16)
    w.publish(m.depth_to_msg(DepthFrame(img, "16UC1", 7, "cam")))
    (s,) = _take_all(b, r, 1)
    frame = m.msg_to_depth(decode(s.data, IMAGE))
    np.testing.assert_array_equal(frame.image, img)


def test_native_cyclone_peers_interoperate(graphs):
    """A peer using cyclonedds' own (de)serializer - what any Cyclone-based ROS-free tool does -
    reads our raw payloads and we read its samples."""
    from cyclonedds.pub import DataWriter
    from cyclonedds.sub import DataReader
    from cyclonedds.topic import Topic

    a, b = graphs
    w = a.writer("/scan", SCAN, Q.DEFAULT)
    topic = Topic(b.participant, "rt/scan", idl.LaserScan)
    native_r = DataReader(b.participant, topic, Q.DEFAULT.to_cyclone())
    native_w = DataWriter(b.participant, topic, Q.DEFAULT.to_cyclone())
    r = a.reader("/scan", SCAN, Q.DEFAULT)
    assert _until(lambda: w.matched == 2 and r.matched == 2)
    msg = _scan_msg(1)
    w.publish(msg)
    native: list = []
    assert _until(lambda: bool(native.extend(native_r.take()) or native))
    (got_native,) = [s for s in native if s.header.stamp.nanosec == 1_001]
    assert got_native.header.frame_id == "laser"
    np.testing.assert_array_equal(np.asarray(got_native.ranges, np.float32), msg.ranges)
    assert got_native.angle_increment == float(np.float32(msg.angle_increment))
    native_w.write(idl.to_idl(_scan_msg(2)))
    got = [decode(s.data, SCAN) for s in _take_all(a, r, 2)]
    assert any(np.array_equal(g.ranges, _scan_msg(2).ranges) for g in got)


def test_paper_qos_finding_best_effort_publisher(graphs):
    """A best-effort /scan publisher: a reliable subscriber gets nothing and its
    requested-incompatible-QoS event names reliability; a best-effort one receives."""
    a, b = graphs
    w = a.writer("/scan", SCAN, Q.SENSOR_DATA)
    reliable = b.reader("/scan", SCAN, Q.DEFAULT)
    best_effort = b.reader("/scan", SCAN, Q.SENSOR_DATA)
    assert _until(lambda: best_effort.matched == 1)
    for i in range(5):
        w.publish(_scan_msg(i))
        time.sleep(0.01)
    assert len(_take_all(b, best_effort, 5)) == 5
    assert reliable.take() == []
    assert reliable.matched == 0
    assert reliable.last_incompatible_policy == "reliability"
    evs = b.events()
    assert any(e.kind == "incompatible_qos" and e.policy == "reliability" and e.role == "reader"
               for e in evs)
    assert "incompatible QoS on /scan: reliability" in [e.describe() for e in evs]
    assert any(e.kind == "incompatible_qos" and e.role == "writer" for e in a.events())


def test_durability_mismatch_is_reported(graphs):
    a, b = graphs
    a.writer("/tf_static", "tf2_msgs/msg/TFMessage", Q.DEFAULT)  # volatile
    r = b.reader("/tf_static", "tf2_msgs/msg/TFMessage", Q.TF_STATIC_SUB)
    assert _until(lambda: r.incompatible > 0)
    assert r.last_incompatible_policy == "durability"


def test_transient_local_reaches_late_joiner(graphs):
    a, b = graphs
    w = a.writer("/tf_static", "tf2_msgs/msg/TFMessage", Q.TF_STATIC_PUB)
    tf = m.transforms_to_tfmsg([Transform.from_rpy((1, 0, 0), (0, 0, 0), "base_link", "laser")],
                               5)
    assert w.publish(tf)
    time.sleep(0.2)
    r = b.reader("/tf_static", "tf2_msgs/msg/TFMessage", Q.TF_STATIC_SUB)  # joins afterwards
    (s,) = _take_all(b, r, 1)
    assert decode(s.data, "tf2_msgs/msg/TFMessage").transforms[0].child_frame_id == "laser"


def test_typehash_in_endpoint_user_data(graphs):
    a, b = graphs
    a.writer("/sentinel/reliability", "std_msgs/msg/Float32", Q.DEFAULT)
    r = b.reader("/sentinel/reliability", "std_msgs/msg/Float32", Q.DEFAULT)
    assert _until(lambda: r.matched == 1)
    (pub,) = r.matched_publishers()
    assert pub.topic_name == "rt/sentinel/reliability"
    assert pub.type_name == "std_msgs::msg::dds_::Float32_"
    from cyclonedds.core import Policy

    ud = pub.qos[Policy.Userdata].data
    assert ud == f"typehash={m.TYPESTORE.hash_rihs01('std_msgs/msg/Float32')};".encode()


def test_peer_leaving_is_an_event_not_a_sample(graphs):
    a, b = graphs
    w = a.writer("/scan", SCAN, Q.SENSOR_DATA)
    r = b.reader("/scan", SCAN, Q.SENSOR_DATA)
    assert _until(lambda: r.matched == 1)
    w.publish(_scan_msg(0))
    assert len(_take_all(b, r, 1)) == 1
    b.events()
    a.close()
    assert _until(lambda: r.matched == 0)
    time.sleep(0.1)
    assert r.take() == []  # the "no writers" notice is not handed out as data
    assert [e.describe() for e in b.events()] == ["publisher on /scan left (0 now)"]


def test_graph_rejects_bad_domain_and_unknown_type():
    from sentinel_slam.errors import TransportError

    with pytest.raises(TransportError, match="domain id"):
        DdsGraph(500, loopback=True)
    g = DdsGraph(domain_for(99), loopback=True)
    try:
        with pytest.raises(TransportError, match="no DDS type"):
            g.writer("/x", "my_msgs/msg/Thing", Q.DEFAULT)
    finally:
        g.close()
