"""TF chain lookup (`sentinel_slam.ros.tf.TfTree`) against explicit matrix products."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sentinel_slam.ros import messages as m
from sentinel_slam.ros.tf import TfTree
from sentinel_slam.types import Transform

# A typical mobile base: laser and camera both hang off base_link, the optical frame is the
# camera_link rotated so that z looks forward, x right, y down (REP 103 optical convention).
BASE_LASER = Transform.from_rpy((0.1, 0.0, 0.2), (0.0, 0.0, math.pi), "base_link", "laser")
BASE_CAMLINK = Transform.from_rpy((0.15, 0.02, 0.25), (0.0, 0.05, 0.0), "base_link", "camera_link")
CAMLINK_OPT = Transform.from_rpy(
    (0.0, -0.015, 0.0),
    (-math.pi / 2, 0.0, -math.pi / 2),
    "camera_link",
    "camera_depth_optical_frame",
)
ODOM_BASE = Transform.from_rpy((3.0, -1.0, 0.0), (0.0, 0.0, 0.7), "odom", "base_link")


def _tree(*, dynamic=True):
    t = TfTree()
    for tr in (BASE_LASER, BASE_CAMLINK, CAMLINK_OPT):
        t.add(tr, static=True)
    if dynamic:
        t.add(ODOM_BASE)
    return t


def _expected_cam_from_laser():
    return (CAMLINK_OPT.inverse() @ BASE_CAMLINK.inverse() @ BASE_LASER).matrix


def test_chain_through_base_link():
    tr = _tree().lookup("camera_depth_optical_frame", "laser")
    assert tr is not None
    assert (tr.target, tr.source) == ("camera_depth_optical_frame", "laser")
    np.testing.assert_allclose(tr.matrix, _expected_cam_from_laser(), atol=1e-12)


def test_optical_convention_forward_is_z():
    # A point 2 m straight ahead of the robot must come out with z ~ 2 in the optical frame.
    tree = _tree()
    cam_from_base = tree.lookup("camera_depth_optical_frame", "base_link")
    p = cam_from_base.apply(np.array([[2.15, 0.02, 0.25]]))[0]
    assert p[2] == pytest.approx(2.0 * math.cos(0.05), abs=0.03)
    assert abs(p[0]) < 0.05


def test_lookup_inverse_direction():
    tree = _tree()
    fwd = tree.lookup("camera_depth_optical_frame", "laser")
    back = tree.lookup("laser", "camera_depth_optical_frame")
    assert (back.target, back.source) == ("laser", "camera_depth_optical_frame")
    np.testing.assert_allclose(back.matrix @ fwd.matrix, np.eye(4), atol=1e-12)
    np.testing.assert_allclose(back.matrix, fwd.inverse().matrix, atol=1e-12)


def test_points_map_consistently_along_the_chain():
    tree = _tree()
    pts = np.array([[1.0, 0.5, 0.0], [-2.0, 3.0, 0.1], [0.0, 0.0, 0.0]])
    direct = tree.lookup("camera_depth_optical_frame", "laser").apply(pts)
    stepwise = CAMLINK_OPT.inverse().apply(BASE_CAMLINK.inverse().apply(BASE_LASER.apply(pts)))
    np.testing.assert_allclose(direct, stepwise, atol=1e-12)


def test_lookup_through_dynamic_parent():
    tr = _tree().lookup("odom", "laser")
    np.testing.assert_allclose(tr.matrix, (ODOM_BASE @ BASE_LASER).matrix, atol=1e-12)


def test_same_frame_is_identity_and_unknown_is_none():
    tree = _tree()
    ident = tree.lookup("laser", "/laser")
    np.testing.assert_array_equal(ident.matrix, np.eye(4))
    assert tree.lookup("camera_depth_optical_frame", "nowhere") is None
    assert tree.lookup("nowhere", "laser") is None
    assert TfTree().lookup("a", "b") is None


def test_disconnected_trees_give_none():
    tree = _tree(dynamic=False)
    tree.add(Transform.from_rpy((1, 0, 0), (0, 0, 0), "map", "other"), static=True)
    assert tree.lookup("map", "laser") is None


def test_leading_slashes_are_ignored():
    tree = TfTree()
    tree.add(Transform(BASE_LASER.matrix, "/base_link", "/laser"), static=True)
    tree.add(Transform(BASE_CAMLINK.matrix, "base_link", "camera_link"), static=True)
    tr = tree.lookup("/camera_link", "laser")
    assert tr is not None
    assert (tr.target, tr.source) == ("camera_link", "laser")
    np.testing.assert_allclose(
        tr.matrix, (BASE_CAMLINK.inverse() @ BASE_LASER).matrix, atol=1e-12
    )
    assert tree.frames() == {"base_link", "laser", "camera_link"}


def test_dynamic_does_not_override_static_but_static_overrides_static():
    tree = _tree(dynamic=False)
    moved = Transform.from_rpy((9.0, 9.0, 9.0), (0, 0, 0), "base_link", "laser")
    tree.add(moved)  # dynamic
    np.testing.assert_allclose(tree.lookup("base_link", "laser").matrix, BASE_LASER.matrix)
    tree.add(moved, static=True)
    np.testing.assert_allclose(tree.lookup("base_link", "laser").matrix, moved.matrix)


def test_latest_dynamic_wins():
    tree = TfTree()
    tree.add(Transform.from_rpy((1, 0, 0), (0, 0, 0), "odom", "base_link"))
    tree.add(Transform.from_rpy((2, 0, 0), (0, 0, 0), "odom", "base_link"))
    assert tree.lookup("odom", "base_link").translation[0] == 2.0


def test_cycle_in_user_data_terminates():
    tree = TfTree()
    tree.add(Transform.from_rpy((1, 0, 0), (0, 0, 0), "a", "b"), static=True)
    tree.add(Transform.from_rpy((1, 0, 0), (0, 0, 0), "b", "c"), static=True)
    tree.add(Transform.from_rpy((1, 0, 0), (0, 0, 0), "c", "a"), static=True)
    assert tree._path_to_root("a")  # bounded, no infinite loop
    assert tree.lookup("a", "c") is not None
    assert tree.lookup("a", "zzz") is None


def test_empty_frame_names_are_ignored():
    tree = TfTree()
    tree.add(Transform.identity("", "laser"), static=True)
    tree.add(Transform.identity("base_link", ""), static=True)
    assert tree.frames() == set()


def test_tree_from_tf_static_message():
    msg = m.deserialize(
        m.serialize(m.transforms_to_tfmsg([BASE_LASER, BASE_CAMLINK, CAMLINK_OPT], 0)),
        "tf2_msgs/msg/TFMessage",
    )
    tree = TfTree()
    for _, tr in m.tfmsg_to_transforms(msg):
        tree.add(tr, static=True)
    tr = tree.lookup("camera_depth_optical_frame", "laser")
    np.testing.assert_allclose(tr.matrix, _expected_cam_from_laser(), atol=1e-9)


def test_transform_quaternion_round_trip():
    for rpy in [(0, 0, 0), (0.3, -0.2, 2.5), (math.pi, 0, 0), (0, math.pi, 0), (0, 0, math.pi),
                (-math.pi / 2, 0.0, -math.pi / 2)]:
        tr = Transform.from_rpy((0.1, 0.2, 0.3), rpy)
        back = Transform.from_quat(tr.translation, tr.quaternion())
        np.testing.assert_allclose(back.matrix, tr.matrix, atol=1e-12)


def test_compose_checks_frame_names():
    with pytest.raises(ValueError, match="cannot compose"):
        _ = BASE_LASER @ BASE_CAMLINK
