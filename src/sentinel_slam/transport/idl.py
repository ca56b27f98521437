"""ROS 2 message types as Cyclone DDS IDL structs, named and laid out as rosidl generates them.

A ROS 2 node using rmw_cyclonedds matches a DDS endpoint on three things: the topic name
(``rt/`` + the ROS name), the type name (``pkg::msg::dds_::Name_``) and XCDR1 (plain CDR)
encoding. So every struct here keeps the default *final* extensibility (``@appendable`` or
optional members would switch Cyclone to XCDR2, which ROS readers do not accept), nested
structs carry their own DDS names, and each field has the IDL type rosidl maps the ``.msg``
type to (``byte`` -> octet, ``uint8``/``char`` -> uint8: a Python peer that sends type
information rejects a mismatch with the type-consistency policy). The tests prove the CDR bytes
equal rosbags' ``serialize_cdr`` for every type.

These classes give the topics their DDS type (name, XTypes type information). Payloads travel
through :mod:`.dds_codec` (rosbags' CDR codec), because cyclonedds' pure-Python serializer
takes ~30 ms for one 848x480 depth image.
"""

# No `from __future__ import annotations`: cyclonedds resolves field annotations at runtime.
import dataclasses
import typing
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import (
    array,
    byte,
    float32,
    float64,
    int8,
    int32,
    sequence,
    uint8,
    uint32,
)

__all__ = [
    "IDL_TYPES",
    "CameraInfo",
    "Clock",
    "DiagnosticArray",
    "DiagnosticStatus",
    "Float32",
    "Header",
    "Image",
    "Imu",
    "KeyValue",
    "LaserScan",
    "MapMetaData",
    "OccupancyGrid",
    "Odometry",
    "RegionOfInterest",
    "TFMessage",
    "Time",
    "TransformStamped",
    "dds_topic_name",
    "dds_type_name",
    "idl_type",
    "to_idl",
]


def dds_type_name(msgtype: str) -> str:
    """rosidl's DDS type name, e.g. ``sensor_msgs::msg::dds_::LaserScan_``."""
    pkg, kind, name = msgtype.split("/")
    return f"{pkg}::{kind}::dds_::{name}_"


def dds_topic_name(topic: str) -> str:
    """ROS topic ``/scan`` -> DDS topic ``rt/scan`` (rmw's prefix for ROS topics).

    The node lives in the root namespace, so a relative name resolves like an absolute one.
    """
    name = topic.strip()
    if not name or name == "/":
        raise ValueError(f"invalid ROS topic name {topic!r}")
    return "rt/" + name.lstrip("/")


# --------------------------------------------------------------------------- builtin / std


@dataclass
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: int32 = 0
    nanosec: uint32 = 0


@dataclass
class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time = field(default_factory=Time)
    frame_id: str = ""


@dataclass
class Clock(IdlStruct, typename="rosgraph_msgs::msg::dds_::Clock_"):
    clock: Time = field(default_factory=Time)


@dataclass
class Float32(IdlStruct, typename="std_msgs::msg::dds_::Float32_"):
    data: float32 = 0.0


# --------------------------------------------------------------------------- sensor_msgs


@dataclass
class LaserScan(IdlStruct, typename="sensor_msgs::msg::dds_::LaserScan_"):
    header: Header = field(default_factory=Header)
    angle_min: float32 = 0.0
    angle_max: float32 = 0.0
    angle_increment: float32 = 0.0
    time_increment: float32 = 0.0
    scan_time: float32 = 0.0
    range_min: float32 = 0.0
    range_max: float32 = 0.0
    ranges: sequence[float32] = field(default_factory=list)
    intensities: sequence[float32] = field(default_factory=list)


@dataclass
class Image(IdlStruct, typename="sensor_msgs::msg::dds_::Image_"):
    header: Header = field(default_factory=Header)
    height: uint32 = 0
    width: uint32 = 0
    encoding: str = ""
    is_bigendian: uint8 = 0
    step: uint32 = 0
    data: sequence[uint8] = field(default_factory=list)


@dataclass
class RegionOfInterest(IdlStruct, typename="sensor_msgs::msg::dds_::RegionOfInterest_"):
    x_offset: uint32 = 0
    y_offset: uint32 = 0
    height: uint32 = 0
    width: uint32 = 0
    do_rectify: bool = False


@dataclass
class CameraInfo(IdlStruct, typename="sensor_msgs::msg::dds_::CameraInfo_"):
    header: Header = field(default_factory=Header)
    height: uint32 = 0
    width: uint32 = 0
    distortion_model: str = ""
    d: sequence[float64] = field(default_factory=list)
    k: array[float64, 9] = field(default_factory=lambda: [0.0] * 9)
    r: array[float64, 9] = field(default_factory=lambda: [0.0] * 9)
    p: array[float64, 12] = field(default_factory=lambda: [0.0] * 12)
    binning_x: uint32 = 0
    binning_y: uint32 = 0
    roi: RegionOfInterest = field(default_factory=RegionOfInterest)


# --------------------------------------------------------------------------- geometry / tf


@dataclass
class Vector3(IdlStruct, typename="geometry_msgs::msg::dds_::Vector3_"):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0


@dataclass
class Point(IdlStruct, typename="geometry_msgs::msg::dds_::Point_"):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0


@dataclass
class Quaternion(IdlStruct, typename="geometry_msgs::msg::dds_::Quaternion_"):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0
    w: float64 = 1.0


@dataclass
class Transform(IdlStruct, typename="geometry_msgs::msg::dds_::Transform_"):
    translation: Vector3 = field(default_factory=Vector3)
    rotation: Quaternion = field(default_factory=Quaternion)


@dataclass
class TransformStamped(IdlStruct, typename="geometry_msgs::msg::dds_::TransformStamped_"):
    header: Header = field(default_factory=Header)
    child_frame_id: str = ""
    transform: Transform = field(default_factory=Transform)


@dataclass
class TFMessage(IdlStruct, typename="tf2_msgs::msg::dds_::TFMessage_"):
    transforms: sequence[TransformStamped] = field(default_factory=list)


@dataclass
class Pose(IdlStruct, typename="geometry_msgs::msg::dds_::Pose_"):
    position: Point = field(default_factory=Point)
    orientation: Quaternion = field(default_factory=Quaternion)


@dataclass
class PoseWithCovariance(IdlStruct, typename="geometry_msgs::msg::dds_::PoseWithCovariance_"):
    pose: Pose = field(default_factory=Pose)
    covariance: array[float64, 36] = field(default_factory=lambda: [0.0] * 36)


@dataclass
class Twist(IdlStruct, typename="geometry_msgs::msg::dds_::Twist_"):
    linear: Vector3 = field(default_factory=Vector3)
    angular: Vector3 = field(default_factory=Vector3)


@dataclass
class TwistWithCovariance(IdlStruct, typename="geometry_msgs::msg::dds_::TwistWithCovariance_"):
    twist: Twist = field(default_factory=Twist)
    covariance: array[float64, 36] = field(default_factory=lambda: [0.0] * 36)


@dataclass
class Odometry(IdlStruct, typename="nav_msgs::msg::dds_::Odometry_"):
    header: Header = field(default_factory=Header)
    child_frame_id: str = ""
    pose: PoseWithCovariance = field(default_factory=PoseWithCovariance)
    twist: TwistWithCovariance = field(default_factory=TwistWithCovariance)


@dataclass
class Imu(IdlStruct, typename="sensor_msgs::msg::dds_::Imu_"):
    header: Header = field(default_factory=Header)
    orientation: Quaternion = field(default_factory=Quaternion)
    orientation_covariance: array[float64, 9] = field(default_factory=lambda: [0.0] * 9)
    angular_velocity: Vector3 = field(default_factory=Vector3)
    angular_velocity_covariance: array[float64, 9] = field(default_factory=lambda: [0.0] * 9)
    linear_acceleration: Vector3 = field(default_factory=Vector3)
    linear_acceleration_covariance: array[float64, 9] = field(default_factory=lambda: [0.0] * 9)


# --------------------------------------------------------------------------- nav_msgs maps


@dataclass
class MapMetaData(IdlStruct, typename="nav_msgs::msg::dds_::MapMetaData_"):
    map_load_time: Time = field(default_factory=Time)
    resolution: float32 = 0.0
    width: uint32 = 0
    height: uint32 = 0
    origin: Pose = field(default_factory=Pose)


@dataclass
class OccupancyGrid(IdlStruct, typename="nav_msgs::msg::dds_::OccupancyGrid_"):
    # map_server and slam_toolbox publish it reliable, transient local, keep last 1
    header: Header = field(default_factory=Header)
    info: MapMetaData = field(default_factory=MapMetaData)
    data: sequence[int8] = field(default_factory=list)  # rosidl: .msg int8 -> IDL int8


# --------------------------------------------------------------------------- diagnostics


@dataclass
class KeyValue(IdlStruct, typename="diagnostic_msgs::msg::dds_::KeyValue_"):
    key: str = ""
    value: str = ""


@dataclass
class DiagnosticStatus(IdlStruct, typename="diagnostic_msgs::msg::dds_::DiagnosticStatus_"):
    level: byte = 0  # rosidl: .msg `byte` -> IDL octet (not uint8)
    name: str = ""
    message: str = ""
    hardware_id: str = ""
    values: sequence[KeyValue] = field(default_factory=list)


@dataclass
class DiagnosticArray(IdlStruct, typename="diagnostic_msgs::msg::dds_::DiagnosticArray_"):
    header: Header = field(default_factory=Header)
    status: sequence[DiagnosticStatus] = field(default_factory=list)


# --------------------------------------------------------------------------- registry

_ALL: tuple[type[IdlStruct], ...] = (
    Time, Clock, Header, Float32, LaserScan, Image, RegionOfInterest, CameraInfo, Vector3, Point,
    Quaternion, Transform, TransformStamped, TFMessage, Pose, PoseWithCovariance, Twist,
    TwistWithCovariance, Odometry, Imu, KeyValue, DiagnosticStatus, DiagnosticArray,
    MapMetaData, OccupancyGrid,
)


def _ros_name(cls: type[IdlStruct]) -> str:
    # "sensor_msgs::msg::dds_::LaserScan_" -> "sensor_msgs/msg/LaserScan"
    pkg, kind, _dds, name = cls.__idl_typename__.split("::")
    return f"{pkg}/{kind}/{name.rstrip('_')}"


IDL_TYPES: dict[str, type[IdlStruct]] = {_ros_name(c): c for c in _ALL}
"""ROS message type name (``sensor_msgs/msg/LaserScan``) -> IDL struct."""


def idl_type(msgtype: str) -> type[IdlStruct] | None:
    """The IDL struct for a ROS message type, or None if this module does not define it."""
    return IDL_TYPES.get(msgtype)


def to_idl(msg: Any, cls: type[IdlStruct] | None = None) -> IdlStruct:
    """Convert a rosbags message object into the matching IDL struct (slow, for tests and
    benchmarks: the live path never builds these)."""
    if cls is None:
        cls = IDL_TYPES[msg.__msgtype__]
    hints = typing.get_type_hints(cls, include_extras=True)
    kwargs = {}
    for f in dataclasses.fields(cls):
        v = getattr(msg, f.name)
        hint = hints[f.name]
        if isinstance(hint, type) and issubclass(hint, IdlStruct):
            kwargs[f.name] = to_idl(v, hint)
        elif isinstance(v, np.ndarray):
            kwargs[f.name] = v.tolist()
        elif isinstance(v, list):
            sub = typing.get_args(typing.get_args(hint)[0])
            elem = sub[0] if sub else None
            if isinstance(elem, type) and issubclass(elem, IdlStruct):
                kwargs[f.name] = [to_idl(x, elem) for x in v]
            else:
                kwargs[f.name] = list(v)
        else:
            kwargs[f.name] = v
    return cls(**kwargs)
