"""The raw-CDR fast path: encode/decode, padding, malformed payloads, header re-stamping."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("cyclonedds")

from sentinel_slam.ros import messages as m
from sentinel_slam.transport import dds_codec as codec
from sentinel_slam.transport import idl
from sentinel_slam.types import DepthFrame, Scan, Transform


def _scan(stamp=1_700_000_000_999_999_999, frame="laser"):
    return m.scan_to_msg(Scan(np.linspace(0.2, 5, 361, dtype=np.float32), -1.5, 0.01, 0.1,
                              10.0, stamp, frame, scan_time=0.1))


def _image(h=48, w=64, stamp=42):
    img = np.arange(h * w, dtype=np.uint16).reshape(h, w)
    return m.depth_to_msg(DepthFrame(img, "16UC1", stamp, "cam"))


def _pad_like_cyclone(b: bytes) -> bytes:
    # What cyclonedds' DataWriter.write does to its own serialisation before handing it to C.
    return b.ljust((len(b) + 3) & ~3, b"\0")


@pytest.mark.parametrize("frame", ["", "l", "la", "las", "lase"])
def test_encode_is_the_padded_cyclone_serialisation(frame):
    """Whatever the string lengths, the raw payload is byte-for-byte what cyclonedds would
    have written for the same message through its own serializer."""
    msg = _scan(frame=frame)
    raw = bytes(codec.encode(msg))
    assert len(raw) % 4 == 0
    assert raw == _pad_like_cyclone(idl.to_idl(msg).serialize())


def test_decode_round_trip_and_zero_copy():
    msg = _image()
    raw = bytes(codec.encode(msg))
    back = codec.decode(raw, "sensor_msgs/msg/Image")
    assert back.height == 48
    assert back.encoding == "16UC1"
    np.testing.assert_array_equal(back.data, msg.data)
    assert not back.data.flags.owndata  # a view into the payload, not a copy
    frame = m.msg_to_depth(back)
    assert frame.image[1, 2] == 66


def test_decode_tolerates_padding_but_not_garbage():
    msg = m.float32_msg(1.5)
    raw = bytes(codec.encode(msg)) + b"\0\0\0"
    assert codec.decode(raw, "std_msgs/msg/Float32").data == 1.5
    with pytest.raises(codec.DecodeError, match="shorter than a CDR header"):
        codec.decode(b"\0\1", "std_msgs/msg/Float32")
    with pytest.raises(codec.DecodeError, match="unsupported encapsulation"):
        codec.decode(b"\x00\x09\x00\x00" + bytes(8), "std_msgs/msg/Float32")  # XCDR2
    truncated = bytes(codec.encode(_scan()))[:40]
    with pytest.raises(codec.DecodeError, match="LaserScan: malformed"):
        codec.decode(truncated, "sensor_msgs/msg/LaserScan")


def test_big_endian_payload_decodes():
    msg = _scan()
    be = bytes(m.TYPESTORE.serialize_cdr(msg, msg.__msgtype__, little_endian=False))
    assert be[:2] == b"\x00\x00"
    back = codec.decode(be, msg.__msgtype__)
    np.testing.assert_array_equal(back.ranges, msg.ranges)
    assert codec.header_stamp_ns(be) == 1_700_000_000_999_999_999


@pytest.mark.parametrize("little", [True, False])
def test_shift_header_stamp_carries_nanoseconds(little):
    msg = _image(stamp=1_700_000_000_999_999_999)
    raw = bytes(m.TYPESTORE.serialize_cdr(msg, msg.__msgtype__, little_endian=little))
    out = codec.shift_stamps(raw, msg.__msgtype__, 2)
    assert codec.header_stamp_ns(out) == 1_700_000_001_000_000_001
    back = codec.decode(out, msg.__msgtype__)
    assert (back.header.stamp.sec, back.header.stamp.nanosec) == (1_700_000_001, 1)
    np.testing.assert_array_equal(back.data, msg.data)
    assert codec.header_stamp_ns(codec.shift_stamps(out, msg.__msgtype__, -2)) == \
        1_700_000_000_999_999_999


def test_shift_stamps_tf_and_headerless():
    tf = m.transforms_to_tfmsg([Transform.identity("base_link", "laser"),
                                Transform.identity("base_link", "camera_link")], 5)
    out = codec.shift_stamps(m.serialize(tf), tf.__msgtype__, 10)
    back = codec.decode(out, tf.__msgtype__)
    assert [m.stamp_ns(t.header.stamp) for t in back.transforms] == [15, 15]
    f = m.serialize(m.float32_msg(2.0))
    assert codec.shift_stamps(f, "std_msgs/msg/Float32", 10) == f


def test_pad4_no_copy_when_aligned():
    b = bytearray(8)
    assert codec.pad4(b) is b
    assert codec.pad4(b"12345") == b"12345\0\0\0"


@pytest.mark.parametrize("n", [0, 1, 7, 1800])
def test_encode_gives_rosbags_bytes_for_the_per_scan_outputs(n):
    """The live node's LaserScan and DiagnosticArray outputs go through the direct encoders:
    the payload must be rosbags' own CDR, padded, to the byte."""
    import numpy as np

    from sentinel_slam.ros import messages as m
    from sentinel_slam.transport.dds_codec import encode, pad4
    from sentinel_slam.types import Scan

    rng = np.random.default_rng(n)
    scan = m.scan_to_msg(Scan(rng.uniform(0.1, 5, n).astype(np.float32), -1.0, 0.01, 0.1, 12.0,
                              1_700_000_000_123_456_789, "laser" * (n % 3 + 1)))
    T = m.TYPESTORE.types
    kv = T["diagnostic_msgs/msg/KeyValue"]
    st = T["diagnostic_msgs/msg/DiagnosticStatus"](
        level=1, name="sentinel", message="é" * n, hardware_id="laser",
        values=[kv(key=f"k{i}", value="v" * i) for i in range(n % 5)])
    diag = T["diagnostic_msgs/msg/DiagnosticArray"](
        header=T["std_msgs/msg/Header"](stamp=m.ns_to_time(5), frame_id="x" * n), status=[st])
    for msg in (scan, diag, m.float32_msg(0.25)):
        want = pad4(m.TYPESTORE.serialize_cdr(msg, msg.__msgtype__))
        assert bytes(encode(msg)) == bytes(want)
        assert bytes(encode(msg, msg.__msgtype__)) == bytes(want)
