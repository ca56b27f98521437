"""`sentinel live` with the session map over real DDS on loopback: /sentinel/reflections is
offered reliable and transient local, so a subscriber that joins after it was published (a
costmap started later) still receives the latest grid, in the odom frame."""

from __future__ import annotations

import time

import numpy as np
import pytest

pytest.importorskip("cyclonedds")

from sentinel_slam.ros import messages as m
from sentinel_slam.ros.maps import OCCUPANCY_GRID
from sentinel_slam.ros.reflections_topic import REFLECTIONS_TOPIC
from sentinel_slam.transport import qos as Q
from sentinel_slam.transport.dds import DdsGraph
from sentinel_slam.types import Scan, Transform

from .live_support import (
    ANGLE_INC,
    ANGLE_MIN,
    Collector,
    Proc,
    clean_ranges,
    domain_for,
    processes,
    until,
)

pytestmark = [pytest.mark.dds, pytest.mark.slow]

PARAMS = ("sentinel:\n  ros__parameters:\n    profile: paper\n    topics:\n      depth: ''\n"
          "    live:\n      status_period_s: 1.0\n    session_map:\n      enabled: true\n")
TF = m.MSGTYPES["tf"]


def _drive(graph: DdsGraph, n: int) -> None:
    """/tf_static, then /tf (odom -> base_link, 2 cm a scan) and a round room's scans."""
    static = graph.writer("/tf_static", TF, Q.TF_STATIC_PUB)
    tf = graph.writer("/tf", TF, Q.TF)
    scan = graph.writer("/scan", m.MSGTYPES["scan"], Q.SENSOR_DATA)
    mount = Transform.from_rpy((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), "base_link", "laser")
    static.publish(m.transforms_to_tfmsg([mount], time.time_ns()))
    assert until(lambda: scan.matched and tf.matched, 30)
    for k in range(n):
        st = time.time_ns()
        odom = Transform.from_rpy((0.02 * k, 0.0, 0.0), (0.0, 0.0, 0.0), "odom", "base_link")
        tf.publish(m.transforms_to_tfmsg([odom], st))
        scan.publish(m.scan_to_msg(Scan(clean_ranges(), ANGLE_MIN, ANGLE_INC, 0.15, 12.0, st,
                                        "laser", scan_time=0.1)))
        time.sleep(0.1)


def test_reflections_reach_a_late_subscriber_latched(tmp_path):
    domain = domain_for(31)
    pub = DdsGraph(domain, loopback=True)
    late = DdsGraph(domain, loopback=True)
    c = Collector(late)
    try:
        params = tmp_path / "params.yaml"
        params.write_text(PARAMS)
        with processes() as procs:
            live = Proc(["live", "--loopback", "--domain-id", str(domain), "--params",
                         str(params), "--duration", "60"], tmp_path / "live.log")
            procs.append(live)
            assert live.wait_for("subscribed to", 120), live.output()
            _drive(pub, 15)
            # the node has published by now; this reader joins afterwards
            c.add("refl", REFLECTIONS_TOPIC, OCCUPANCY_GRID, Q.MAP)
            c.start()
            assert until(lambda: len(c.decoded("refl")) >= 1, 15), live.output()
            assert live.terminate(10) == 0, live.output()
    finally:
        c.stop()
        late.close()
        pub.close()
    grid = c.decoded("refl")[-1]
    assert grid.header.frame_id == "odom"
    assert grid.info.width > 0
    assert grid.info.height > 0
    data = np.asarray(grid.data)
    assert set(np.unique(data).tolist()) <= {-1, 0, 100}
    assert (data == 0).any()                 # the room's walls were seen
    assert m.stamp_ns(grid.header.stamp) > 0
