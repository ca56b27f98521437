"""Boundary types: immutability, conversions, transforms."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from sentinel_slam.types import (
    CameraModel,
    DepthFrame,
    GateState,
    Pose2D,
    Scan,
    Transform,
    Verdict,
    VerdictKind,
)


def _scan(**kw):
    base = {"ranges": np.array([1.0, 2.0, np.nan], np.float32), "angle_min": -1.0,
            "angle_increment": 0.5, "range_min": 0.1, "range_max": 10.0,
            "stamp_ns": 1_500_000_000}
    base.update(kw)
    return Scan(**base)


def test_scan_is_read_only_without_touching_the_callers_array():
    r = np.array([1.0, 2.0], np.float32)
    s = _scan(ranges=r)
    assert not s.ranges.flags.writeable
    assert r.flags.writeable  # the caller's array is not frozen
    with pytest.raises(ValueError):
        s.ranges[0] = 5.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.stamp_ns = 0  # type: ignore[misc]


def test_scan_helpers():
    s = _scan()
    assert s.stamp == 1.5
    assert s.n_beams == 3
    np.testing.assert_allclose(s.angles(), [-1.0, -0.5, 0.0])
    assert s.intensities.size == 0


def test_depth_frame_shape():
    d = DepthFrame(image=np.zeros((4, 6), np.uint16), encoding="16UC1", stamp_ns=2_000_000_000)
    assert (d.height, d.width, d.stamp) == (4, 6, 2.0)
    assert not d.image.flags.writeable
    empty = DepthFrame(image=np.zeros(0, np.uint16), encoding="16UC1", stamp_ns=0)
    assert (empty.height, empty.width) == (0, 0)


def test_camera_from_fov():
    cam = CameraModel.from_fov(848, 480, math.radians(90))
    assert cam.fx == pytest.approx(424.0)
    assert cam.fy == cam.fx
    assert (cam.cx, cam.cy) == (423.5, 239.5)
    cam2 = CameraModel.from_fov(640, 480, math.radians(90), math.radians(60))
    assert cam2.fy == pytest.approx(240 / math.tan(math.radians(30)))
    assert cam.k.shape == (3, 3)


def test_transform_rpy_and_quaternion_agree():
    rpy = (0.1, -0.2, 0.3)
    a = Transform.from_rpy((1, 2, 3), rpy)
    b = Transform.from_quat((1, 2, 3), a.quaternion())
    np.testing.assert_allclose(a.matrix, b.matrix, atol=1e-12)
    # yaw only: a quarter turn about z maps x to y
    t = Transform.from_rpy((0, 0, 0), (0, 0, math.pi / 2))
    np.testing.assert_allclose(t.apply(np.array([[1.0, 0, 0]])), [[0, 1, 0]], atol=1e-12)


_BRANCH_QUATS = [(0, 0, 0, 1), (1, 0, 0, 0), (0, 1, 0, 0), (0, 0, 1, 0)]  # trace > 0; x, y, z


@pytest.mark.parametrize("seed", range(14))
def test_quaternion_round_trip(seed):
    if seed < len(_BRANCH_QUATS):
        q = np.array(_BRANCH_QUATS[seed], float)
    else:
        q = np.random.default_rng(seed).normal(size=4)
        q /= np.linalg.norm(q)
    t = Transform.from_quat((0, 0, 0), q)
    q2 = np.array(t.quaternion())
    assert np.allclose(q2, q) or np.allclose(q2, -q)


def test_transform_inverse_and_composition():
    a = Transform.from_rpy((0.5, -0.2, 0.1), (0.3, 0.2, -1.0), "cam", "laser")
    inv = a.inverse()
    assert (inv.target, inv.source) == ("laser", "cam")
    np.testing.assert_allclose((a @ inv).matrix, np.eye(4), atol=1e-12)
    p = np.array([[1.0, 2.0, 3.0], [-1.0, 0.5, 0.0]])
    np.testing.assert_allclose(inv.apply(a.apply(p)), p, atol=1e-12)
    b = Transform.from_rpy((1, 0, 0), (0, 0, 0), "laser", "base")
    c = a @ b
    assert (c.target, c.source) == ("cam", "base")
    with pytest.raises(ValueError, match="cannot compose"):
        b @ a


def test_zero_quaternion_rejected():
    with pytest.raises(ValueError):
        Transform.from_quat((0, 0, 0), (0, 0, 0, 0))


def test_verdict_is_frozen_and_adapted_read_only():
    out = np.array([1.0, 2.0], np.float32)
    v = Verdict(stamp_ns=3_000_000_000, r_geo=0.9, r_cross=0.0, r=0.9, validity=1.0,
                variance=0.1, n_beams=2, n_valid=2, n_compare=0, n_agree=0,
                gate=GateState.PASS, adapted=out)
    assert v.stamp == 3.0
    assert not v.adapted.flags.writeable
    assert not v.is_timeout
    assert v.kind is VerdictKind.SCAN
    with pytest.raises(dataclasses.FrozenInstanceError):
        v.r = 0.0  # type: ignore[misc]


def test_enum_values_are_the_csv_strings():
    assert [g.value for g in GateState] == ["pass", "degraded", "reject"]
    assert VerdictKind.WATCHDOG.value == "watchdog"
    assert GateState("reject") is GateState.REJECT


def test_pose2d():
    p = Pose2D(1.0, 2.0, 0.5, stamp_ns=250_000_000)
    assert p.stamp == 0.25
