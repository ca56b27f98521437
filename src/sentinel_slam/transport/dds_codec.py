"""The fast serialisation path: payloads are CDR bytes made and read by rosbags.

cyclonedds' Python serializer walks every element of a ``sequence[uint8]`` in Python: an
848x480 16UC1 depth image costs ~27 ms to serialise and ~9 ms to deserialise (and it rejects
numpy arrays outright), too slow for 30 fps. rosbags' generated CDR codec packs numpy arrays in
one copy and deserialises arrays as zero-copy views, and its bytes are the same CDR a ROS 2 node
puts on the wire (the wire tests prove it for every type). So Cyclone carries opaque,
already-serialised samples (:mod:`.dds` writes and takes raw bytes) and this module converts
between those bytes and rosbags message objects. ``benchmarks/bench_live.py`` measures both
paths.

A payload is the 4-byte encapsulation header (``00 01 00 00``: CDR little endian) followed by
the body. Writers pad it to a multiple of 4 with zero bytes, as cyclonedds' own writer does;
readers (rosbags, rmw_cyclonedds) ignore the padding.
"""

from __future__ import annotations

import struct
from typing import Any

from ..errors import InputError
from ..ros.cdr_out import serialize_fast
from ..ros.messages import TYPESTORE

__all__ = [
    "DecodeError",
    "decode",
    "encode",
    "header_stamp_ns",
    "pad4",
    "shift_header_stamp",
    "shift_stamps",
]

_ENCAPSULATIONS = (b"\x00\x00", b"\x00\x01")  # CDR_BE, CDR_LE (plain CDR: what ROS 2 uses)


class DecodeError(InputError):
    """A received payload is not a valid CDR sample of the topic's type."""


def pad4(data: bytes | bytearray | memoryview) -> bytes | memoryview:
    """`data` padded with zero bytes to a multiple of 4 (no copy when already aligned)."""
    n = len(data)
    rem = n & 3
    if rem == 0:
        return data
    return bytes(data) + b"\x00" * (4 - rem)


def encode(msg: Any, msgtype: str | None = None) -> bytes | memoryview:
    """CDR payload (little endian, padded) of a rosbags message object. LaserScan and
    DiagnosticArray, which the live node publishes for every scan, go through the bag
    writer's direct encoders (the same bytes, a fraction of rosbags' generic walk)."""
    if msgtype is None or msgtype == msg.__msgtype__:
        return pad4(serialize_fast(msg))
    return pad4(TYPESTORE.serialize_cdr(msg, msgtype))


def decode(data: bytes | memoryview, msgtype: str) -> Any:
    """rosbags message object from a CDR payload; arrays are zero-copy, read-only views.

    Raises DecodeError naming the type for anything that is not a valid sample (truncated,
    wrong encapsulation, XCDR2 from a misconfigured peer, garbage).
    """
    if len(data) < 4:
        raise DecodeError(f"{msgtype}: payload of {len(data)} bytes is shorter than a CDR header")
    if bytes(data[:2]) not in _ENCAPSULATIONS:
        raise DecodeError(
            f"{msgtype}: unsupported encapsulation {bytes(data[:2]).hex()} (expected plain CDR)"
        )
    if not isinstance(data, memoryview):
        # rosbags slices off the header first: on bytes that copies the whole payload
        # (0.04-0.4 ms for a depth image), on a memoryview it is free and arrays stay views.
        data = memoryview(data)
    try:
        return TYPESTORE.deserialize_cdr(data, msgtype)
    except Exception as exc:  # rosbags raises SerdeError, struct.error, ValueError, ...
        raise DecodeError(f"{msgtype}: malformed payload ({exc})") from None


# --------------------------------------------------------------------------- header stamps
#
# Every stamped message starts with std_msgs/Header, whose first field is the stamp
# (int32 sec, uint32 nanosec) at body offset 0 -- so the stamp is bytes 4..12 of the payload
# whatever the type. That lets a replayer re-stamp a 800 kB image without decoding it.


def _fmt(data: bytes | bytearray | memoryview) -> str:
    return "<iI" if data[1] == 1 else ">iI"


def header_stamp_ns(data: bytes | memoryview) -> int:
    """Header stamp of a payload whose type starts with std_msgs/Header."""
    if len(data) < 12:
        raise DecodeError(f"payload of {len(data)} bytes has no header stamp")
    sec, nsec = struct.unpack_from(_fmt(data), data, 4)
    return sec * 1_000_000_000 + nsec


def shift_header_stamp(data: bytes | memoryview, offset_ns: int) -> bytes:
    """A copy of a header-first payload with its header stamp moved by `offset_ns`."""
    if len(data) < 12:
        raise DecodeError(f"payload of {len(data)} bytes has no header stamp")
    out = bytearray(data)
    fmt = _fmt(out)
    sec, nsec = struct.unpack_from(fmt, out, 4)
    sec, nsec = divmod(sec * 1_000_000_000 + nsec + int(offset_ns), 1_000_000_000)
    struct.pack_into(fmt, out, 4, sec, nsec)
    return bytes(out)


def _shift_time(stamp: Any, offset_ns: int) -> None:
    sec, nsec = divmod(int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec) + offset_ns,
                       1_000_000_000)
    stamp.sec, stamp.nanosec = sec, nsec


def shift_stamps(data: bytes | memoryview, msgtype: str, offset_ns: int) -> bytes | memoryview:
    """Move every header stamp of a payload by `offset_ns`: the message header, or each
    transform's header for tf2_msgs/TFMessage. Types without a header are returned as is."""
    if msgtype == "tf2_msgs/msg/TFMessage":
        msg = decode(data, msgtype)
        for t in msg.transforms:
            _shift_time(t.header.stamp, offset_ns)
        return encode(msg, msgtype)
    if _starts_with_header(msgtype):
        return shift_header_stamp(data, offset_ns)
    return data


_header_first: dict[str, bool] = {}


def _starts_with_header(msgtype: str) -> bool:
    if msgtype not in _header_first:
        try:
            fields = TYPESTORE.fielddefs[msgtype][1]
        except KeyError:
            _header_first[msgtype] = False
        else:
            first = fields[0][1] if fields else None
            _header_first[msgtype] = bool(
                first is not None and first[0].name == "NAME" and first[1] == "std_msgs/msg/Header"
            )
    return _header_first[msgtype]
