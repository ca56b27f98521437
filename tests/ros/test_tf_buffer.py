"""TfBuffer: chains at a time, interpolation, no extrapolation, bounded memory; MapAware's
poses from TF and from a pose topic."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sentinel_slam.core.grid_map import GridMap
from sentinel_slam.ros.map_aware import REASON_NO_POSE, MapAware
from sentinel_slam.ros.tf import TfBuffer
from sentinel_slam.types import Pose2D, Scan, Transform

S = 1_000_000_000


def _tf(x, y, yaw, parent, child):
    return Transform.from_rpy((x, y, 0.0), (0.0, 0.0, yaw), parent, child)


def _yaw(m):
    return math.atan2(m[1, 0], m[0, 0])


def _buffer():
    b = TfBuffer()
    b.add(_tf(0.1, 0.0, 0.0, "base_link", "laser"), 0, static=True)
    for k in range(11):                          # odom -> base_link at 10 Hz, 1 s
        b.add(_tf(0.5 * k / 10, 0.0, 0.2 * k / 10, "odom", "base_link"), k * S // 10)
    for k in range(3):                           # map -> odom at 2 Hz
        b.add(_tf(1.0, 2.0, 0.1 * k, "map", "odom"), k * S // 2)
    return b


def test_chain_at_a_sample_equals_the_composed_matrices():
    b = _buffer()
    got = b.lookup("map", "laser", S // 2)
    want = (_tf(1.0, 2.0, 0.1, "map", "odom").matrix @ _tf(0.25, 0, 0.1, "", "").matrix
            @ _tf(0.1, 0, 0, "", "").matrix)
    assert np.allclose(got.matrix, want, atol=1e-12)
    assert (got.target, got.source) == ("map", "laser")
    inv = b.lookup("laser", "map", S // 2)
    assert np.allclose(inv.matrix @ got.matrix, np.eye(4), atol=1e-12)


def test_interpolation_is_linear_in_translation_and_yaw():
    b = _buffer()
    t = b.lookup("odom", "base_link", S // 20)   # half way between samples 0 and 1
    assert np.isclose(t.matrix[0, 3], 0.025)
    assert np.isclose(_yaw(t.matrix), 0.01)
    t = b.lookup("map", "odom", S // 4)
    assert np.isclose(_yaw(t.matrix), 0.05)


def test_no_extrapolation_and_latest_common_time():
    b = _buffer()
    assert b.lookup("map", "laser", S + 1) is None          # map -> odom ends at 1 s
    assert b.lookup("map", "laser", -1) is None
    assert b.latest_ns("map", "laser") == S
    b.add(_tf(0.55, 0.0, 0.22, "odom", "base_link"), 11 * S // 10)
    assert b.latest_ns("map", "laser") == S                 # still bounded by map -> odom
    assert b.lookup("nowhere", "laser", 0) is None
    assert b.latest_ns("nowhere", "laser") is None


def test_static_edges_win_and_memory_is_bounded():
    b = TfBuffer(cache_s=1.0, max_samples=5)
    b.add(_tf(0, 0, 0, "base_link", "laser"), 0, static=True)
    b.add(_tf(9, 9, 0, "base_link", "laser"), 0)            # dynamic must not override
    assert b.lookup("base_link", "laser", 123).matrix[0, 3] == 0.0
    for k in range(100):
        b.add(_tf(k, 0, 0, "odom", "base_link"), k * S // 10)
    assert len(b._dynamic["base_link"].stamps) <= 5
    b2 = TfBuffer(cache_s=1.0)
    for k in range(100):
        b2.add(_tf(k, 0, 0, "odom", "base_link"), k * S // 10)
    st = b2._dynamic["base_link"].stamps
    assert st[-1] - st[0] <= S


def test_out_of_order_samples_are_sorted_and_repeats_replace():
    b = TfBuffer()
    for k in (0, 2, 1):
        b.add(_tf(k, 0, 0, "odom", "base_link"), k * S)
    b.add(_tf(5, 0, 0, "odom", "base_link"), S)
    assert b._dynamic["base_link"].stamps == [0, S, 2 * S]
    assert b.lookup("odom", "base_link", S).matrix[0, 3] == 5.0


class _Sink:
    def __init__(self):
        self.maps, self.poses = [], []

    def set_map(self, ref_map, laser_in_base):
        self.maps.append((ref_map, laser_in_base))

    def feed_pose(self, pose, v=0.0, w=0.0):
        self.poses.append((pose, v, w))


def _scan(stamp, frame="laser"):
    return Scan(ranges=np.ones(4, np.float32), angle_min=0.0, angle_increment=0.1,
                range_min=0.1, range_max=10.0, stamp_ns=stamp, frame=frame)


GRID = GridMap(np.zeros((2, 2), np.int8), 0.05)


def test_map_aware_feeds_the_base_pose_mount_and_twist():
    sink = _Sink()
    aware = MapAware(sink, grid=GRID)
    aware.tf = _buffer()
    assert aware.before_scan(_scan(S // 2)) == ""
    (_, mount), = sink.maps
    assert np.isclose(mount.matrix[0, 3], 0.1)               # base_link <- laser
    pose, v, w = sink.poses[-1]
    want = _tf(1.0, 2.0, 0.1, "", "").matrix @ _tf(0.25, 0, 0.1, "", "").matrix
    assert np.isclose(pose.x, want[0, 3])
    assert np.isclose(pose.yaw, _yaw(want))
    assert pose.stamp_ns == S // 2
    # from odom -> base_link over the last 0.1 s: 5 cm along odom x, heading 0.08-0.1 rad
    assert np.isclose(v, 0.5 * math.cos(0.08), rtol=1e-6)
    assert np.isclose(w, 0.2)


def test_map_aware_waits_for_late_tf_within_the_gap_then_says_why():
    sink = _Sink()
    aware = MapAware(sink, grid=GRID, max_gap_s=0.1)
    aware.tf = _buffer()
    assert aware.before_scan(_scan(S + S // 20)) == ""      # 50 ms past the newest sample
    assert sink.poses[-1][0].stamp_ns == S                   # pose at the newest sample
    note = aware.before_scan(_scan(S + S // 2))
    assert note.startswith(REASON_NO_POSE)
    assert "at the scan's stamp" in note
    assert math.isnan(sink.poses[-1][0].x)                   # the detector skips the map
    assert aware.before_scan(_scan(S // 2, "camera")).startswith(REASON_NO_POSE)
    assert aware.counts.scans_without_pose == 2
    assert aware.counts.scans_with_map == 1


def test_map_aware_pose_topic_carried_by_odometry():
    sink = _Sink()
    aware = MapAware(sink, grid=GRID, pose_topic="/amcl_pose")
    aware.tf = _buffer()
    assert aware.before_scan(_scan(S // 2)).startswith(REASON_NO_POSE)
    aware.on_pose(Pose2D(3.0, 4.0, 0.0, S // 10), "map")
    aware.before_scan(_scan(S // 2))
    pose = sink.poses[-1][0]
    # between 0.1 s and 0.5 s odometry moved 0.2 m forward and turned 0.04 rad
    o_k = _tf(0.05, 0, 0.02, "", "").matrix
    o_q = _tf(0.25, 0, 0.1, "", "").matrix
    want = _tf(3.0, 4.0, 0.0, "", "").matrix @ np.linalg.inv(o_k) @ o_q
    assert np.isclose(pose.x, want[0, 3])
    assert np.isclose(pose.yaw, _yaw(want))
    aware.on_pose(Pose2D(0.0, 0.0, 0.0, 0), "other_frame")   # not the map's frame: ignored
    assert aware._pose[0] == S // 10


def test_map_aware_without_a_map_says_so():
    sink = _Sink()
    aware = MapAware(sink, map_topic="/map")
    assert aware.before_scan(_scan(0)) == "no map yet"
    aware.on_map(GRID)
    aware.tf = _buffer()
    assert aware.before_scan(_scan(S // 2)) == ""
    aware.on_map(GridMap(np.zeros((3, 3), np.int8), 0.05))   # a newer map replaces it
    aware.before_scan(_scan(S // 2))
    assert len(sink.maps) == 2
    assert aware.counts.maps == 2


@pytest.mark.parametrize("u", [0.0, 0.3, 1.0])
def test_slerp_matches_planar_yaw_interpolation(u):
    b = TfBuffer()
    b.add(_tf(0, 0, -3.0, "odom", "base_link"), 0)
    b.add(_tf(0, 0, 3.0, "odom", "base_link"), S)            # across +-pi: the short way
    got = _yaw(b.lookup("odom", "base_link", round(u * S)).matrix)
    want = -3.0 - u * (2 * math.pi - 6.0)
    assert np.isclose(math.remainder(got - want, 2 * math.pi), 0.0, atol=1e-9)


def test_rigid_inverse_equals_the_general_inverse():
    import math

    import numpy as np

    from sentinel_slam.ros.tf import rigid_inverse
    from sentinel_slam.types import Transform

    rng = np.random.default_rng(3)
    for _ in range(20):
        t = Transform.from_rpy(rng.uniform(-5, 5, 3), rng.uniform(-math.pi, math.pi, 3))
        np.testing.assert_allclose(rigid_inverse(t.matrix), np.linalg.inv(t.matrix),
                                   rtol=0, atol=1e-12)
        np.testing.assert_allclose(rigid_inverse(t.matrix) @ t.matrix, np.eye(4), atol=1e-12)
