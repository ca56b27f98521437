"""Wire compatibility of the Cyclone IDL structs with ROS 2 (rosbags' Humble typestore).

For every message type the live node and the replayer put on DDS: the field layout equals the
rosidl definition (names, order, `byte` vs `uint8`, array lengths), the DDS type names follow
rosidl, and the CDR bytes cyclonedds produces for a message equal rosbags' `serialize_cdr` (and
decode back to the same values).
"""

from __future__ import annotations

import re
import typing

import numpy as np
import pytest

pytest.importorskip("cyclonedds")

from cyclonedds.idl import IdlStruct

from sentinel_slam.ros.messages import TYPESTORE
from sentinel_slam.transport import idl

ALL_TYPES = sorted(idl.IDL_TYPES)
# What the node and the replayer actually publish or subscribe to.
TOP_LEVEL = [
    "sensor_msgs/msg/LaserScan",
    "sensor_msgs/msg/Image",
    "sensor_msgs/msg/CameraInfo",
    "sensor_msgs/msg/Imu",
    "tf2_msgs/msg/TFMessage",
    "std_msgs/msg/Float32",
    "diagnostic_msgs/msg/DiagnosticArray",
    "nav_msgs/msg/Odometry",
    "nav_msgs/msg/OccupancyGrid",
]

_NUMPY = {
    "bool": np.bool_, "byte": np.uint8, "char": np.uint8, "int8": np.int8, "uint8": np.uint8,
    "int16": np.int16, "uint16": np.uint16, "int32": np.int32, "uint32": np.uint32,
    "int64": np.int64, "uint64": np.uint64, "float32": np.float32, "float64": np.float64,
}


def _base_value(name: str, rng: np.random.Generator):
    if name == "string":
        n = int(rng.integers(0, 12))
        # Include non-ASCII so UTF-8 lengths differ from character counts.
        return "".join(rng.choice(list("abcxyz_/019 µé"), n))
    if name == "bool":
        return bool(rng.integers(0, 2))
    if name in ("float32", "float64"):
        x = float(rng.normal(0, 100))
        return float(np.float32(x)) if name == "float32" else x
    if name == "byte":
        # rosbags packs `byte` as a signed char, rosidl as an octet: 0..127 means the same to both
        # (DiagnosticStatus.level uses 0..3).
        return int(rng.integers(0, 128))
    info = np.iinfo(_NUMPY[name])
    return int(rng.integers(info.min, info.max, endpoint=True, dtype=np.int64)
               if info.max <= np.iinfo(np.int64).max else rng.integers(0, 2**63))


def _array(sub, n: int, rng: np.random.Generator):
    kind, arg = sub
    if kind.name == "BASE" and arg[0] != "string":
        vals = [_base_value(arg[0], rng) for _ in range(n)]
        return np.array(vals, dtype=_NUMPY[arg[0]])
    if kind.name == "BASE":
        return [_base_value("string", rng) for _ in range(n)]
    return [random_message(arg, rng) for _ in range(n)]


def random_message(msgtype: str, rng: np.random.Generator):
    """A rosbags message of `msgtype` with random values in every field, nested ones too."""
    _consts, fields = TYPESTORE.fielddefs[msgtype]
    kwargs = {}
    for fname, (kind, arg) in fields:
        if kind.name == "BASE":
            kwargs[fname] = _base_value(arg[0], rng)
        elif kind.name == "NAME":
            kwargs[fname] = random_message(arg, rng)
        elif kind.name == "ARRAY":
            kwargs[fname] = _array(arg[0], arg[1], rng)
        else:  # SEQUENCE
            kwargs[fname] = _array(arg[0], int(rng.integers(0, 6)), rng)
    return TYPESTORE.types[msgtype](**kwargs)


def _describe_rosbags(node) -> tuple:
    kind, arg = node
    if kind.name == "BASE":
        return ("base", arg[0])
    if kind.name == "NAME":
        return ("struct", arg)
    sub = _describe_rosbags(arg[0])
    return ("array", sub, arg[1]) if kind.name == "ARRAY" else ("sequence", sub)


def _describe_idl(hint) -> tuple:
    from cyclonedds.idl.types import array, sequence

    if hint is str:
        return ("base", "string")
    if hint is bool:
        return ("base", "bool")
    if isinstance(hint, type) and issubclass(hint, IdlStruct):
        pkg, kind, _dds, name = hint.__idl_typename__.split("::")
        return ("struct", f"{pkg}/{kind}/{name.rstrip('_')}")
    args = typing.get_args(hint)
    meta = args[1]
    if isinstance(meta, str):
        return ("base", meta)
    if isinstance(meta, array):
        return ("array", _describe_idl(meta.subtype), meta.length)
    if isinstance(meta, sequence):
        assert meta.max_length is None  # ROS sequences here are unbounded
        return ("sequence", _describe_idl(meta.subtype))
    raise AssertionError(f"unexpected annotation {hint!r}")


def test_every_nested_type_is_defined():
    """A struct referenced by a published type must itself be an IDL struct with its DDS name."""
    needed: set[str] = set()

    def walk(t: str) -> None:
        if t in needed:
            return
        needed.add(t)
        for _f, node in TYPESTORE.fielddefs[t][1]:
            kind, arg = node
            if kind.name == "NAME":
                walk(arg)
            elif kind.name in ("ARRAY", "SEQUENCE") and arg[0][0].name == "NAME":
                walk(arg[0][1])

    for t in TOP_LEVEL:
        walk(t)
    assert needed <= set(idl.IDL_TYPES), needed - set(idl.IDL_TYPES)


@pytest.mark.parametrize("msgtype", ALL_TYPES)
def test_layout_matches_rosidl(msgtype):
    cls = idl.IDL_TYPES[msgtype]
    hints = typing.get_type_hints(cls, include_extras=True)
    ours = [(name, _describe_idl(h)) for name, h in hints.items() if not name.startswith("_")]
    theirs = [(f, _describe_rosbags(node)) for f, node in TYPESTORE.fielddefs[msgtype][1]]
    assert ours == theirs


def test_byte_and_uint8_are_distinct():
    """DiagnosticStatus.level is a .msg `byte` (IDL octet); Image.is_bigendian is uint8."""
    level = typing.get_type_hints(idl.DiagnosticStatus, include_extras=True)["level"]
    big = typing.get_type_hints(idl.Image, include_extras=True)["is_bigendian"]
    assert typing.get_args(level)[1] == "byte"
    assert typing.get_args(big)[1] == "uint8"


@pytest.mark.parametrize("msgtype", ALL_TYPES)
def test_dds_type_names(msgtype):
    cls = idl.IDL_TYPES[msgtype]
    pkg, _msg, name = msgtype.split("/")
    assert cls.__idl_typename__ == f"{pkg}::msg::dds_::{name}_"
    assert idl.dds_type_name(msgtype) == cls.__idl_typename__


def test_plain_final_extensibility():
    """No @appendable / @mutable / optional: those switch Cyclone to XCDR2."""
    for cls in idl.IDL_TYPES.values():
        ann = getattr(cls, "__idl_annotations__", {})
        assert ann.get("extensibility", "final") == "final", cls
        field_ann = getattr(cls, "__idl_field_annotations__", {})
        assert not any("optional" in a for a in field_ann.values()), cls


@pytest.mark.parametrize("msgtype", ALL_TYPES)
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_cdr_bytes_equal_rosbags(msgtype, seed):
    rng = np.random.default_rng(seed)
    msg = random_message(msgtype, rng)
    ros = bytes(TYPESTORE.serialize_cdr(msg, msgtype))
    ours = idl.to_idl(msg).serialize()
    assert ours[:4] == b"\x00\x01\x00\x00"  # plain CDR, little endian (XCDR1)
    assert ours == ros
    # ... and each side decodes the other's bytes to the same values.
    back = idl.IDL_TYPES[msgtype].deserialize(ros)
    assert back == idl.to_idl(msg)
    again = TYPESTORE.deserialize_cdr(ours, msgtype)
    assert bytes(TYPESTORE.serialize_cdr(again, msgtype)) == ros


def test_realistic_messages_equal_rosbags():
    """The messages the node really sends, built by sentinel_slam.ros.messages."""
    from sentinel_slam.ros import messages as m
    from sentinel_slam.types import (
        CameraModel,
        DepthFrame,
        GateState,
        Scan,
        Transform,
        Verdict,
    )

    scan = Scan(np.array([1.0, np.inf, np.nan, 2.5], np.float32), -1.0, 0.5, 0.15, 12.0,
                1_700_000_000_123_456_789, "laser", angle_max=0.5, scan_time=0.1)
    v = Verdict(scan.stamp_ns, 0.7, 0.5, 0.64, 0.75, 0.3, 4, 2, 20, 10, GateState.DEGRADED,
                adapted=scan.ranges, scan=scan)
    depth = DepthFrame(np.arange(48 * 64, dtype=np.uint16).reshape(48, 64), "16UC1", 5, "cam")
    msgs = [
        m.scan_to_msg(scan), m.depth_to_msg(depth), m.float32_msg(0.123),
        m.camera_to_msg(CameraModel.from_fov(64, 48, 1.5), 7), m.diagnostics_msg(v),
        m.transforms_to_tfmsg([Transform.from_rpy((1, 2, 3), (0.1, 0.2, 0.3), "a", "b")], 9),
    ]
    for msg in msgs:
        assert idl.to_idl(msg).serialize() == m.serialize(msg), msg.__msgtype__


def test_topic_name_mangling():
    assert idl.dds_topic_name("/scan") == "rt/scan"
    assert idl.dds_topic_name("scan") == "rt/scan"
    assert idl.dds_topic_name("/camera/depth/image_rect_raw") == "rt/camera/depth/image_rect_raw"
    with pytest.raises(ValueError, match="invalid"):
        idl.dds_topic_name("/")


@pytest.mark.parametrize("msgtype", TOP_LEVEL)
def test_rihs01_userdata(msgtype):
    from sentinel_slam.transport.dds import typehash_userdata

    ud = typehash_userdata(msgtype).decode()
    assert re.fullmatch(r"typehash=RIHS01_[0-9a-f]{64};", ud)


def test_rihs01_known_value():
    """LaserScan's RIHS01 as Iron/Jazzy report it (`ros2 topic info -v`)."""
    from sentinel_slam.transport.dds import typehash_userdata

    assert typehash_userdata("sensor_msgs/msg/LaserScan") == (
        b"typehash=RIHS01_64c191398013af96509d518dac71d5164f9382553fce5c1f8cca5be7924bd828;"
    )
