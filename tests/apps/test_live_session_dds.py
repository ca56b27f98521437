"""`sentinel live` with the session map over real DDS on loopback: /sentinel/reflections is
offered reliable and transient local, so a subscriber that joins after it was published (a
costmap started later) still receives the latest grid, in the odom frame."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("cyclonedds")

from sentinel_slam.ros import messages as m
from sentinel_slam.ros.maps import OCCUPANCY_GRID
from sentinel_slam.ros.reflections_topic import REFLECTIONS_TOPIC
from sentinel_slam.transport import qos as Q
from sentinel_slam.transport.dds import DdsGraph

from .live_support import Collector, domain_for, processes, until
from .test_live_map_dds import _Robot, _start_live

pytestmark = [pytest.mark.dds, pytest.mark.slow]

SESSION = "    session_map:\n      enabled: true\n"


def test_reflections_reach_a_late_subscriber_latched(tmp_path):
    domain = domain_for(31)
    pub = DdsGraph(domain, loopback=True)
    late = DdsGraph(domain, loopback=True)
    c = Collector(late)
    try:
        robot = _Robot(pub, with_map=False)
        with processes() as procs:
            live = _start_live(procs, tmp_path, domain, 60, extra=SESSION)
            assert live.wait_for("subscribed to", 120), live.output()
            assert until(lambda: robot.scan.matched and robot.tf.matched, 20), live.output()
            robot.drive(15)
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
