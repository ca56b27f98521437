"""Round trips through the rosbags message layer (`sentinel_slam.ros.messages`)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sentinel_slam.ros import messages as m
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


def _trip(msg):
    """Serialise to CDR and back, as a bag or the wire would."""
    return m.deserialize(m.serialize(msg), msg.__msgtype__)


def _scan(n=360, stamp_ns=1_700_000_000_123_456_789, **kw):
    rng = np.random.default_rng(0)
    ranges = rng.uniform(0.1, 5.0, n).astype(np.float32)
    if n > 7:
        ranges[::17] = np.inf
        ranges[5] = np.nan
        ranges[7] = -np.inf
    args = {
        "ranges": ranges,
        "angle_min": -math.pi,
        "angle_increment": 2 * math.pi / max(n, 1),
        "range_min": 0.15,
        "range_max": 12.0,
        "stamp_ns": stamp_ns,
        "frame": "laser",
        "scan_time": 0.1,
        "time_increment": 0.1 / max(n, 1),
    }
    args.update(kw)
    return Scan(**args)


# --------------------------------------------------------------------------- LaserScan


def test_scan_round_trip_keeps_ranges_bit_identical():
    scan = _scan()
    back = m.msg_to_scan(_trip(m.scan_to_msg(scan)))
    assert back.ranges.dtype == np.float32
    assert back.ranges.tobytes() == scan.ranges.tobytes()  # inf, -inf and NaN included
    assert back.stamp_ns == scan.stamp_ns
    assert back.frame == "laser"
    # Float fields travel as float32: the value read back is the float32 nearest the input.
    assert back.angle_min == float(np.float32(scan.angle_min))
    assert back.angle_increment == float(np.float32(scan.angle_increment))
    assert back.range_min == float(np.float32(0.15))
    assert back.range_max == 12.0
    assert back.scan_time == float(np.float32(0.1))


def test_scan_second_trip_is_exact():
    # After one trip every float is float32-representable, so the next trip changes nothing:
    # the bag path and the in-memory path see the same numbers.
    once = m.msg_to_scan(_trip(m.scan_to_msg(_scan())))
    twice = m.msg_to_scan(_trip(m.scan_to_msg(once)))
    assert m.serialize(m.scan_to_msg(once)) == m.serialize(m.scan_to_msg(twice))


def test_scan_angle_max_computed_when_missing():
    scan = _scan(n=10, angle_min=0.0, angle_increment=0.1)
    msg = m.scan_to_msg(scan)
    assert msg.angle_max == pytest.approx(0.9)
    assert m.scan_to_msg(_scan(n=0, angle_min=0.5)).angle_max == 0.5


def test_scan_replacement_ranges_and_intensities():
    inten = np.arange(360, dtype=np.float64)
    scan = _scan(intensities=inten)
    repl = np.full(360, np.inf, np.float32)
    back = _trip(m.scan_to_msg(scan, repl))
    assert np.all(np.isinf(back.ranges))
    assert back.intensities.dtype == np.float32
    assert np.array_equal(back.intensities, inten.astype(np.float32))


def test_scan_from_big_endian_ranges_keeps_values():
    # A big-endian array handed to rosbags is silently misread; the converter must fix it.
    ranges = np.array([1.0, 2.5, np.inf], dtype=">f4")
    scan = _scan(n=3, ranges=ranges)
    back = _trip(m.scan_to_msg(scan))
    assert np.array_equal(back.ranges, [1.0, 2.5, np.inf])


def test_scan_bytes_match_typestore_serializer():
    msg = m.scan_to_msg(_scan())
    assert m.serialize(msg) == bytes(m.TYPESTORE.serialize_cdr(msg, "sensor_msgs/msg/LaserScan"))


# --------------------------------------------------------------------------- stamps


@pytest.mark.parametrize(
    ("ns", "sec", "nsec"),
    [
        (0, 0, 0),
        (1_500_000_000, 1, 500_000_000),
        (999_999_999, 0, 999_999_999),
        (-1, -1, 999_999_999),
        (-1_500_000_000, -2, 500_000_000),
        (1_700_000_000_000_000_001, 1_700_000_000, 1),
    ],
)
def test_ns_to_time_normalised(ns, sec, nsec):
    t = m.ns_to_time(ns)
    assert (t.sec, t.nanosec) == (sec, nsec)
    assert 0 <= t.nanosec < 1_000_000_000
    assert m.stamp_ns(t) == ns


def test_stamp_ns_tolerates_unnormalised_nanosec():
    t = m.TYPESTORE.types["builtin_interfaces/msg/Time"](sec=10, nanosec=2_500_000_000)
    assert m.stamp_ns(t) == 12_500_000_000
    header = m.TYPESTORE.types["std_msgs/msg/Header"](stamp=t, frame_id="x")
    assert m.stamp_ns(_trip(header).stamp) == 12_500_000_000


def test_negative_stamp_survives_serialisation():
    scan = _scan(stamp_ns=-1_250_000_000)
    assert m.msg_to_scan(_trip(m.scan_to_msg(scan))).stamp_ns == -1_250_000_000


# --------------------------------------------------------------------------- depth


def _image_msg(img_bytes, h, w, step, encoding, bigendian, stamp_ns=5):
    return m.TYPESTORE.types["sensor_msgs/msg/Image"](
        header=m.header_msg(stamp_ns, "cam"),
        height=h,
        width=w,
        encoding=encoding,
        is_bigendian=bigendian,
        step=step,
        data=np.frombuffer(img_bytes, np.uint8).copy(),
    )


def test_depth_16uc1_round_trip():
    img = np.arange(12, dtype=np.uint16).reshape(3, 4) * 1000
    frame = DepthFrame(img, "16UC1", 123, "cam")
    msg = m.depth_to_msg(frame)
    assert (msg.height, msg.width, msg.step, msg.is_bigendian) == (3, 4, 8, 0)
    back = m.msg_to_depth(_trip(msg))
    assert back.encoding == "16UC1"
    assert back.image.dtype == np.uint16
    assert np.array_equal(back.image, img)
    assert (back.stamp_ns, back.frame) == (123, "cam")


def test_depth_32fc1_round_trip_with_nan():
    img = np.array([[0.5, np.nan, 0.0], [1.25, 3.0, np.inf]], dtype=np.float32)
    back = m.msg_to_depth(_trip(m.depth_to_msg(DepthFrame(img, "32FC1", 1))))
    assert back.image.dtype == np.float32
    assert back.image.tobytes() == img.tobytes()


def test_depth_from_big_endian_or_wider_arrays_keeps_values():
    img = np.array([[1, 2], [3, 65535]], dtype=">u2")
    back = m.msg_to_depth(_trip(m.depth_to_msg(DepthFrame(img, "16UC1", 1))))
    assert back.image.tolist() == [[1, 2], [3, 65535]]
    imgf = np.array([[1.5, 2.0]], dtype=np.float64)
    back = m.msg_to_depth(_trip(m.depth_to_msg(DepthFrame(imgf, "32FC1", 1))))
    assert back.image.dtype == np.float32
    assert back.image.tolist() == [[1.5, 2.0]]


@pytest.mark.parametrize("encoding", ["16UC1", "mono16"])
def test_depth_big_endian_message_16bit(encoding):
    img = np.array([[1000, 2000, 65535], [0, 1, 258]], dtype=">u2")
    msg = _image_msg(img.tobytes(), 2, 3, 6, encoding, 1)
    back = m.msg_to_depth(_trip(msg))
    assert back.encoding == "16UC1"
    assert back.image.dtype.byteorder in ("=", "|", "<")
    assert back.image.tolist() == img.tolist()


def test_depth_big_endian_message_32fc1():
    img = np.array([[0.25, 1.5], [np.nan, 7.0]], dtype=">f4")
    back = m.msg_to_depth(_trip(_image_msg(img.tobytes(), 2, 2, 8, "32FC1", 1)))
    assert back.image.dtype == np.float32
    assert back.image[0].tolist() == [0.25, 1.5]
    assert math.isnan(back.image[1, 0])
    assert back.image[1, 1] == 7.0


def test_depth_row_padding_is_dropped():
    # step > width * itemsize: each row carries 4 padding bytes.
    img = np.array([[1, 2, 3], [4, 5, 6]], dtype="<u2")
    padded = b"".join(row.tobytes() + b"\xff" * 4 for row in img)
    back = m.msg_to_depth(_trip(_image_msg(padded, 2, 3, 10, "16UC1", 0)))
    assert back.image.tolist() == img.tolist()


@pytest.mark.parametrize(
    ("encoding", "nbytes", "step"),
    [
        ("rgb8", 2 * 3 * 3, 9),      # unsupported encoding
        ("16UC1", 5, 6),             # data shorter than height * step
        ("16UC1", 12, 4),            # step shorter than a row
        ("32FC1", 12, 6),            # 2x3 floats need 24 bytes
    ],
)
def test_depth_unusable_message_is_carried_empty_with_encoding(encoding, nbytes, step):
    back = m.msg_to_depth(_trip(_image_msg(bytes(nbytes), 2, 3, step, encoding, 0, stamp_ns=77)))
    assert back.image.shape == (0, 0)
    assert back.encoding == encoding
    assert back.stamp_ns == 77
    assert back.frame == "cam"


def test_depth_to_msg_rejects_non_2d():
    with pytest.raises(ValueError, match="2-D"):
        m.depth_to_msg(DepthFrame(np.zeros(4, np.uint16), "16UC1", 0))


# --------------------------------------------------------------------------- CameraInfo / TF


def test_camera_info_round_trip():
    cam = CameraModel.from_fov(848, 480, math.radians(87), math.radians(58), frame="cam_opt")
    msg = _trip(m.camera_to_msg(cam, 42))
    assert msg.k.dtype == np.float64
    assert msg.p.size == 12
    assert msg.d.size == 5
    back = m.msg_to_camera(msg)
    assert np.array_equal(back.k, cam.k)
    assert (back.width, back.height, back.frame) == (848, 480, "cam_opt")
    assert m.stamp_ns(msg.header.stamp) == 42


def test_tf_round_trip_and_slash_stripping():
    a = Transform.from_rpy((0.1, -0.2, 0.3), (0.0, 0.1, 1.2), target="base_link", source="laser")
    b = Transform.from_rpy((0.05, 0.0, 0.2), (-math.pi / 2, 0.0, -math.pi / 2),
                           target="/base_link", source="/camera_depth_optical_frame")
    msg = _trip(m.transforms_to_tfmsg([a, b], 9))
    out = m.tfmsg_to_transforms(msg)
    assert [ns for ns, _ in out] == [9, 9]
    (_, ra), (_, rb) = out
    assert (ra.target, ra.source) == ("base_link", "laser")
    assert (rb.target, rb.source) == ("base_link", "camera_depth_optical_frame")
    np.testing.assert_allclose(ra.matrix, a.matrix, atol=1e-12)
    np.testing.assert_allclose(rb.matrix, b.matrix, atol=1e-12)


def test_tf_invalid_quaternion_is_skipped():
    good = Transform.from_rpy((1, 2, 3), (0, 0, 0.5), target="odom", source="base_link")
    msg = m.transforms_to_tfmsg([good, good], 0)
    msg.transforms[0].transform.rotation.w = 0.0
    msg.transforms[0].transform.rotation.z = 0.0
    out = m.tfmsg_to_transforms(_trip(msg))
    assert len(out) == 1
    np.testing.assert_allclose(out[0][1].matrix, good.matrix, atol=1e-12)


def test_odometry_round_trip():
    pose = Pose2D(1.5, -0.25, 2.9, stamp_ns=1_000_000_001)
    back = m.odometry_to_pose(_trip(m.odometry_msg(pose, vx=0.2, wz=0.1)))
    assert back.x == 1.5
    assert back.y == -0.25
    assert back.yaw == pytest.approx(2.9, abs=1e-12)
    assert back.stamp_ns == 1_000_000_001


def test_imu_message_serialises():
    msg = _trip(m.imu_msg(5, 0.3))
    assert msg.angular_velocity.z == 0.3
    assert msg.orientation_covariance[0] == -1.0


# --------------------------------------------------------------------------- outputs


def _verdict(gate=GateState.PASS, kind=VerdictKind.SCAN, reason="", adapted=True):
    scan = _scan(n=8, intensities=np.ones(8, np.float32)) if kind is VerdictKind.SCAN else None
    return Verdict(
        stamp_ns=2_000_000_003,
        r_geo=0.7,
        r_cross=0.1,
        r=0.514,
        validity=0.875,
        variance=0.25,
        n_beams=8 if scan else 0,
        n_valid=7 if scan else 0,
        n_compare=12,
        n_agree=3,
        gate=gate,
        reason=reason,
        kind=kind,
        adapted=(np.full(8, np.inf, np.float32) if adapted and scan else None),
        scan=scan,
    )


def test_adapted_scan_keeps_header_and_drops_intensities_unless_pass():
    v = _verdict(GateState.REJECT)
    msg = _trip(m.adapted_scan_msg(v))
    assert m.stamp_ns(msg.header.stamp) == v.scan.stamp_ns
    assert msg.header.frame_id == "laser"
    assert msg.ranges.size == 8
    assert np.all(np.isinf(msg.ranges))
    assert msg.intensities.size == 0
    assert _trip(m.adapted_scan_msg(_verdict(GateState.PASS))).intensities.size == 8


def test_adapted_scan_none_without_output():
    assert m.adapted_scan_msg(_verdict(kind=VerdictKind.WATCHDOG)) is None
    assert m.adapted_scan_msg(_verdict(adapted=False)) is None


@pytest.mark.parametrize(
    ("gate", "kind", "level"),
    [
        (GateState.PASS, VerdictKind.SCAN, 0),
        (GateState.DEGRADED, VerdictKind.SCAN, 1),
        (GateState.REJECT, VerdictKind.SCAN, 2),
        (GateState.REJECT, VerdictKind.WATCHDOG, 3),
    ],
)
def test_diagnostics_level_and_keys(gate, kind, level):
    v = _verdict(gate, kind, reason="timeout" if kind is VerdictKind.WATCHDOG else "")
    msg = _trip(m.diagnostics_msg(v))
    assert m.stamp_ns(msg.header.stamp) == v.stamp_ns
    (status,) = msg.status
    assert status.name == "sentinel"
    assert status.level == level
    kv = {x.key: x.value for x in status.values}
    for key in ("r_geo", "r_cross", "r", "validity", "variance", "n_compare", "n_agree", "gate",
                "reason"):
        assert key in kv
    assert float(kv["r"]) == v.r
    assert kv["gate"] == gate.value
    assert int(kv["n_agree"]) == 3


def test_float32_message():
    msg = _trip(m.float32_msg(0.1))
    assert msg.data == pytest.approx(0.1, abs=1e-7)


def test_qos_profiles_round_trip_through_v8_metadata():
    from rosbags.rosbag2.metadata import dump_qos_v8, parse_qos

    for qos in (m.qos_sensor_data(), m.qos_reliable(), m.qos_transient_local()):
        assert parse_qos(dump_qos_v8([qos])) == [qos]
