"""CDR bytes of the messages bag scoring writes for every scan, without rosbags' serialiser.

`sentinel score` writes a LaserScan (/scan_adapted), another (/sentinel/beams) and a
DiagnosticArray (/diagnostics) per scan; rosbags' generic serialiser spends most of its time
walking the type description. These encoders write the same bytes (little-endian CDR,
alignment counted from after the 4-byte encapsulation header; tested against rosbags) for the
two types; any other message goes through rosbags.
"""

from __future__ import annotations

import struct
from typing import Any

import numpy as np

from .messages import serialize

__all__ = ["diagnostics_cdr", "serialize_fast"]

_ENCAPSULATION = b"\x00\x01\x00\x00"  # CDR, little endian
_STAMP = struct.Struct("<iI")
_SCAN_FIELDS = struct.Struct("<7f")
_U32 = struct.Struct("<I")
_PAD = (b"", b"\x00\x00\x00", b"\x00\x00", b"\x00")  # to the next multiple of 4, by length % 4


class _Out:
    """A CDR body under construction; `n` is the offset alignment is counted from."""

    __slots__ = ("n", "parts")

    def __init__(self) -> None:
        self.parts: list[bytes] = []
        self.n = 0

    def raw(self, b: bytes) -> None:
        self.parts.append(b)
        self.n += len(b)

    def align4(self) -> None:
        pad = _PAD[self.n % 4]
        if pad:
            self.raw(pad)

    def u32(self, x: int) -> None:
        self.align4()
        self.raw(_U32.pack(x))

    def string(self, s: str) -> None:
        b = s.encode()
        self.u32(len(b) + 1)
        self.raw(b + b"\x00")

    def header(self, h: Any) -> None:
        self.raw(_STAMP.pack(int(h.stamp.sec), int(h.stamp.nanosec)))
        self.string(str(h.frame_id))

    def floats(self, a: Any) -> None:
        arr = np.asarray(a, dtype="<f4")
        self.u32(arr.size)
        self.raw(arr.tobytes())

    def bytes(self) -> bytes:
        return _ENCAPSULATION + b"".join(self.parts)


def _laser_scan(msg: Any) -> bytes:
    out = _Out()
    out.header(msg.header)
    out.align4()
    out.raw(_SCAN_FIELDS.pack(msg.angle_min, msg.angle_max, msg.angle_increment,
                              msg.time_increment, msg.scan_time, msg.range_min, msg.range_max))
    out.floats(msg.ranges)
    out.floats(msg.intensities)
    return out.bytes()


def _diagnostic_array(msg: Any) -> bytes:
    out = _Out()
    out.header(msg.header)
    out.u32(len(msg.status))
    for st in msg.status:
        out.raw(bytes((int(st.level) & 0xFF,)))
        out.string(str(st.name))
        out.string(str(st.message))
        out.string(str(st.hardware_id))
        out.u32(len(st.values))
        for kv in st.values:
            out.string(str(kv.key))
            out.string(str(kv.value))
    return out.bytes()


# CDR of a string (length, bytes, NUL) after the padding that aligns its length, for each
# offset modulo 4, by string: the keys and most values of a verdict's diagnostics repeat scan
# after scan; bounded by clearing
_STRINGS: dict[str, tuple[bytes, bytes, bytes, bytes]] = {}
_STRINGS_MAX = 4096


def _cdr_strings(parts: list[bytes], n: int, strings: Any) -> int:
    """Append the CDR strings `strings` (str) at body offset `n`; the new offset."""
    cache = _STRINGS
    for s in strings:
        enc = cache.get(s)
        if enc is None:
            b = s.encode()
            body = _U32.pack(len(b) + 1) + b + b"\x00"
            enc = (body, _PAD[1] + body, _PAD[2] + body, _PAD[3] + body)
            if len(cache) >= _STRINGS_MAX:
                cache.clear()
            cache[s] = enc
        e = enc[n & 3]
        parts.append(e)
        n += len(e)
    return n


def diagnostics_cdr(stamp_ns: int, frame: str, level: int, name: str, message: str,
                    hardware_id: str, values: list[tuple[str, str]]) -> bytes:
    """The bytes :func:`serialize_fast` makes of a DiagnosticArray with one status, from the
    fields themselves (:func:`.messages.diagnostic_fields`): the live node and the bag writer
    publish one per scan, and building ~40 KeyValue objects to walk them again costs several
    times the encoding."""
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    parts = [_ENCAPSULATION, _STAMP.pack(sec, nsec)]
    n = _cdr_strings(parts, 8, (str(frame),))
    pad = _PAD[n & 3]
    parts.append(pad + _U32.pack(1) + bytes((int(level) & 0xFF,)))
    n += len(pad) + 5
    n = _cdr_strings(parts, n, (str(name), str(message), str(hardware_id)))
    pad = _PAD[n & 3]
    parts.append(pad + _U32.pack(len(values)))
    n += len(pad) + 4
    _cdr_strings(parts, n, [str(x) for kv in values for x in kv])
    return b"".join(parts)


_ENCODERS = {
    "sensor_msgs/msg/LaserScan": _laser_scan,
    "diagnostic_msgs/msg/DiagnosticArray": _diagnostic_array,
}


def serialize_fast(msg: Any) -> bytes:
    """== ``messages.serialize(msg)``, several times faster for LaserScan and
    DiagnosticArray."""
    enc = _ENCODERS.get(msg.__msgtype__)
    return serialize(msg) if enc is None else enc(msg)
