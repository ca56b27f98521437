"""Conversions between the boundary types and ROS 2 messages (rosbags' Humble typestore).

Everything that knows a ROS message layout lives here, so the bag path, the DDS path and the
simulator share one mapping. Messages are rosbags dataclasses; `serialize` / `deserialize` give
CDR bytes identical to what a ROS 2 node puts on the wire.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
from rosbags.rosbag2.metadata import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.typesys import Stores, get_typestore

from ..records import detection_items
from ..types import CameraModel, DepthFrame, GateState, Pose2D, Scan, Transform, Verdict

__all__ = [
    "DEPTH_ENCODINGS",
    "MSGTYPES",
    "TYPESTORE",
    "adapted_scan_msg",
    "camera_to_msg",
    "depth_to_msg",
    "deserialize",
    "diagnostic_fields",
    "diagnostic_level",
    "diagnostics_msg",
    "float32_cdr",
    "float32_msg",
    "header_msg",
    "imu_msg",
    "msg_to_camera",
    "msg_to_depth",
    "msg_to_scan",
    "ns_to_time",
    "odometry_msg",
    "odometry_to_pose",
    "qos_reliable",
    "qos_sensor_data",
    "qos_transient_local",
    "scan_to_msg",
    "serialize",
    "stamp_ns",
    "tfmsg_to_transforms",
    "transforms_to_tfmsg",
]

TYPESTORE = get_typestore(Stores.ROS2_HUMBLE)
_T = TYPESTORE.types

MSGTYPES = {
    "scan": "sensor_msgs/msg/LaserScan",
    "image": "sensor_msgs/msg/Image",
    "camera_info": "sensor_msgs/msg/CameraInfo",
    "odometry": "nav_msgs/msg/Odometry",
    "imu": "sensor_msgs/msg/Imu",
    "tf": "tf2_msgs/msg/TFMessage",
    "float32": "std_msgs/msg/Float32",
    "diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
    "clock": "rosgraph_msgs/msg/Clock",
}

# Encodings the cross-modal score understands (16UC1 mm, 32FC1 m).
DEPTH_ENCODINGS = ("16UC1", "32FC1", "mono16")

_Time = _T["builtin_interfaces/msg/Time"]
_Header = _T["std_msgs/msg/Header"]


def serialize(msg: Any) -> bytes:
    """CDR bytes (little endian) of a rosbags message object."""
    return bytes(TYPESTORE.serialize_cdr(msg, msg.__msgtype__))


def deserialize(data: bytes | memoryview, msgtype: str) -> Any:
    return TYPESTORE.deserialize_cdr(data, msgtype)


# --------------------------------------------------------------------------- time


def ns_to_time(ns: int) -> Any:
    """builtin_interfaces/Time with 0 <= nanosec < 1e9 (negative times floor correctly)."""
    sec, nsec = divmod(int(ns), 1_000_000_000)
    return _Time(sec=sec, nanosec=nsec)


def stamp_ns(stamp: Any) -> int:
    """Header stamp -> integer nanoseconds. Tolerates nanosec >= 1e9 (rosbags accepts it)."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def header_msg(ns: int, frame: str) -> Any:
    """A std_msgs/Header stamped `ns` (integer nanoseconds) in `frame`."""
    return _Header(stamp=ns_to_time(ns), frame_id=frame)


# --------------------------------------------------------------------------- QoS (bag metadata)

_ZERO = QosTime(sec=0, nsec=0)


def _qos(reliability: QosReliability, durability: QosDurability, depth: int) -> Qos:
    return Qos(
        history=QosHistory.KEEP_LAST,
        depth=depth,
        reliability=reliability,
        durability=durability,
        deadline=_ZERO,
        lifespan=_ZERO,
        liveliness=QosLiveliness.AUTOMATIC,
        liveliness_lease_duration=_ZERO,
        avoid_ros_namespace_conventions=False,
    )


def qos_sensor_data(depth: int = 5) -> Qos:
    """rclcpp SensorDataQoS: best effort, keep last 5, volatile (ydlidar_ros2_driver)."""
    return _qos(QosReliability.BEST_EFFORT, QosDurability.VOLATILE, depth)


def qos_reliable(depth: int = 10) -> Qos:
    """The ROS 2 default: reliable, keep last 10, volatile (sllidar_ros2, most publishers)."""
    return _qos(QosReliability.RELIABLE, QosDurability.VOLATILE, depth)


def qos_transient_local(depth: int = 1) -> Qos:
    """Latched topics such as /tf_static."""
    return _qos(QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL, depth)


# --------------------------------------------------------------------------- LaserScan


def _f32(a: Any) -> np.ndarray:
    return np.ascontiguousarray(np.asarray(a, dtype=np.float32).reshape(-1))


def scan_to_msg(scan: Scan, ranges: np.ndarray | None = None) -> Any:
    """LaserScan for `scan`; `ranges` replaces the ranges (for /scan_adapted)."""
    r = scan.ranges if ranges is None else ranges
    n = int(np.asarray(r).size)
    angle_max = scan.angle_max
    if not math.isfinite(angle_max):
        angle_max = scan.angle_min + (n - 1) * scan.angle_increment if n else scan.angle_min
    return _T[MSGTYPES["scan"]](
        header=header_msg(scan.stamp_ns, scan.frame),
        angle_min=float(scan.angle_min),
        angle_max=float(angle_max),
        angle_increment=float(scan.angle_increment),
        time_increment=float(scan.time_increment),
        scan_time=float(scan.scan_time),
        range_min=float(scan.range_min),
        range_max=float(scan.range_max),
        ranges=_f32(r),
        intensities=_f32(scan.intensities),
    )


def msg_to_scan(msg: Any) -> Scan:
    """LaserScan -> Scan. Float fields keep the float32 values the message carried."""
    return Scan(
        ranges=np.asarray(msg.ranges, dtype=np.float32),
        angle_min=float(msg.angle_min),
        angle_increment=float(msg.angle_increment),
        range_min=float(msg.range_min),
        range_max=float(msg.range_max),
        stamp_ns=stamp_ns(msg.header.stamp),
        frame=str(msg.header.frame_id),
        angle_max=float(msg.angle_max),
        time_increment=float(msg.time_increment),
        scan_time=float(msg.scan_time),
        intensities=np.asarray(msg.intensities, dtype=np.float32),
    )


def adapted_scan_msg(verdict: Verdict) -> Any | None:
    """The /scan_adapted message for a verdict: the scan's header and metadata with the
    adapted ranges; None when nothing is to be published (watchdog tick, reject_output drop)."""
    if verdict.scan is None or verdict.adapted is None:
        return None
    scan = verdict.scan
    # Intensities no longer describe rejected/degraded ranges; keep them only on pass-through.
    msg = scan_to_msg(scan, verdict.adapted)
    if verdict.gate is not GateState.PASS:
        msg.intensities = np.zeros(0, np.float32)
    return msg


# --------------------------------------------------------------------------- depth image


def depth_to_msg(frame: DepthFrame) -> Any:
    img = np.asarray(frame.image)
    if img.ndim != 2:
        raise ValueError("depth image must be 2-D")
    h, w = img.shape
    if frame.encoding in ("16UC1", "mono16"):
        img = np.ascontiguousarray(img, dtype="<u2")
    elif frame.encoding == "32FC1":
        img = np.ascontiguousarray(img, dtype="<f4")
    else:
        img = np.ascontiguousarray(img)
    return _T[MSGTYPES["image"]](
        header=header_msg(frame.stamp_ns, frame.frame),
        height=h,
        width=w,
        encoding=frame.encoding,
        is_bigendian=0,
        step=w * img.dtype.itemsize,
        data=img.view(np.uint8).reshape(-1),
    )


def msg_to_depth(msg: Any) -> DepthFrame:
    """Image -> DepthFrame. Unknown encodings or inconsistent sizes are carried as a 0x0 image
    with the encoding kept, so the core can flag the frame with a reason instead of raising."""
    enc = str(msg.encoding)
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    data = np.asarray(msg.data, dtype=np.uint8)
    dtype = {
        "16UC1": ">u2" if msg.is_bigendian else "<u2",
        "mono16": ">u2" if msg.is_bigendian else "<u2",
        "32FC1": ">f4" if msg.is_bigendian else "<f4",
    }.get(enc)
    if dtype is None or h * step > data.size or step < w * np.dtype(dtype).itemsize:
        return DepthFrame(
            np.zeros((0, 0), np.uint16), enc, stamp_ns(msg.header.stamp), str(msg.header.frame_id)
        )
    itemsize = np.dtype(dtype).itemsize
    rows = data[: h * step].reshape(h, step)[:, : w * itemsize]
    img = np.ascontiguousarray(rows).view(dtype).reshape(h, w)
    if img.dtype.byteorder == ">":
        img = img.astype(img.dtype.newbyteorder("="))
    return DepthFrame(
        img,
        "16UC1" if enc == "mono16" else enc,
        stamp_ns(msg.header.stamp),
        str(msg.header.frame_id),
    )


# --------------------------------------------------------------------------- CameraInfo


def camera_to_msg(cam: CameraModel, ns: int) -> Any:
    k = np.ascontiguousarray(cam.k, dtype=np.float64).reshape(-1)
    p = np.zeros((3, 4))
    p[:3, :3] = cam.k
    return _T[MSGTYPES["camera_info"]](
        header=header_msg(ns, cam.frame),
        height=int(cam.height),
        width=int(cam.width),
        distortion_model="plumb_bob",
        d=np.zeros(5, np.float64),
        k=k,
        r=np.eye(3).reshape(-1),
        p=p.reshape(-1),
        binning_x=0,
        binning_y=0,
        roi=_T["sensor_msgs/msg/RegionOfInterest"](
            x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
        ),
    )


def msg_to_camera(msg: Any) -> CameraModel:
    return CameraModel(
        k=np.asarray(msg.k, dtype=np.float64).reshape(3, 3),
        width=int(msg.width),
        height=int(msg.height),
        frame=str(msg.header.frame_id),
    )


# --------------------------------------------------------------------------- TF


def transforms_to_tfmsg(transforms: Iterable[Transform], ns: int) -> Any:
    """TFMessage: each Transform's target is the parent (header.frame_id), source the child."""
    out = []
    geo = _T["geometry_msgs/msg/Transform"]
    vec = _T["geometry_msgs/msg/Vector3"]
    quat = _T["geometry_msgs/msg/Quaternion"]
    for tr in transforms:
        qx, qy, qz, qw = tr.quaternion()
        tx, ty, tz = (float(v) for v in tr.translation)
        out.append(
            _T["geometry_msgs/msg/TransformStamped"](
                header=header_msg(ns, tr.target),
                child_frame_id=tr.source,
                transform=geo(
                    translation=vec(x=tx, y=ty, z=tz), rotation=quat(x=qx, y=qy, z=qz, w=qw)
                ),
            )
        )
    return _T[MSGTYPES["tf"]](transforms=out)


def tfmsg_to_transforms(msg: Any) -> list[tuple[int, Transform]]:
    """TFMessage -> [(stamp_ns, Transform(target=parent, source=child))]; invalid quaternions
    are skipped (a broken TF entry must not take the pipeline down)."""
    out = []
    for ts in msg.transforms:
        t, q = ts.transform.translation, ts.transform.rotation
        try:
            tr = Transform.from_quat(
                (t.x, t.y, t.z),
                (q.x, q.y, q.z, q.w),
                target=str(ts.header.frame_id).lstrip("/"),
                source=str(ts.child_frame_id).lstrip("/"),
            )
        except ValueError:
            continue
        out.append((stamp_ns(ts.header.stamp), tr))
    return out


# --------------------------------------------------------------------------- odometry / IMU


def _quat_yaw(yaw: float) -> Any:
    return _T["geometry_msgs/msg/Quaternion"](
        x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2)
    )


def odometry_msg(
    pose: Pose2D,
    frame: str = "odom",
    child_frame: str = "base_link",
    vx: float = 0.0,
    wz: float = 0.0,
    pose_cov_diag: Sequence[float] = (1e-3, 1e-3, 1e6, 1e6, 1e6, 1e-2),
    twist_cov_diag: Sequence[float] = (1e-3, 1e-3, 1e6, 1e6, 1e6, 3e-2),
) -> Any:
    g = _T
    pose_msg = g["geometry_msgs/msg/Pose"](
        position=g["geometry_msgs/msg/Point"](x=float(pose.x), y=float(pose.y), z=0.0),
        orientation=_quat_yaw(float(pose.yaw)),
    )
    twist = g["geometry_msgs/msg/Twist"](
        linear=g["geometry_msgs/msg/Vector3"](x=float(vx), y=0.0, z=0.0),
        angular=g["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=float(wz)),
    )
    return g[MSGTYPES["odometry"]](
        header=header_msg(pose.stamp_ns, frame),
        child_frame_id=child_frame,
        pose=g["geometry_msgs/msg/PoseWithCovariance"](
            pose=pose_msg, covariance=np.diag(np.asarray(pose_cov_diag, float)).reshape(-1)
        ),
        twist=g["geometry_msgs/msg/TwistWithCovariance"](
            twist=twist, covariance=np.diag(np.asarray(twist_cov_diag, float)).reshape(-1)
        ),
    )


def odometry_to_pose(msg: Any) -> Pose2D:
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    yaw = math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))
    return Pose2D(float(p.x), float(p.y), yaw, stamp_ns(msg.header.stamp))


def imu_msg(
    ns: int,
    yaw_rate: float,
    frame: str = "imu_link",
    gyro_var: float = 1e-4,
    accel: tuple[float, float, float] = (0.0, 0.0, 9.81),
) -> Any:
    g = _T
    cov_unknown = np.zeros(9)
    cov_unknown[0] = -1.0  # REP 145: orientation not provided
    return g["sensor_msgs/msg/Imu"](
        header=header_msg(ns, frame),
        orientation=g["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
        orientation_covariance=cov_unknown,
        angular_velocity=g["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=float(yaw_rate)),
        angular_velocity_covariance=np.diag([gyro_var] * 3).reshape(-1),
        linear_acceleration=g["geometry_msgs/msg/Vector3"](x=accel[0], y=accel[1], z=accel[2]),
        linear_acceleration_covariance=np.diag([1e-2] * 3).reshape(-1),
    )


# --------------------------------------------------------------------------- outputs


def float32_msg(x: float) -> Any:
    return _T[MSGTYPES["float32"]](data=float(x))


_CDR_LE = b"\x00\x01\x00\x00"  # CDR encapsulation header, little endian
_F32 = struct.Struct("<f")


def float32_cdr(x: float) -> bytes:
    """CDR bytes of std_msgs/Float32, equal to ``serialize(float32_msg(x))`` but ~15x faster
    (the bag writer publishes three of them per scan)."""
    return _CDR_LE + _F32.pack(x)


_LEVEL = {GateState.PASS: 0, GateState.DEGRADED: 1, GateState.REJECT: 2}
_STALE = 3


def diagnostic_level(verdict: Verdict) -> int:
    """OK / WARN / ERROR / STALE for PASS / DEGRADED / REJECT / timeout."""
    return _STALE if verdict.is_timeout else _LEVEL[verdict.gate]


def _g(x: float) -> str:
    return repr(float(x))


def diagnostic_fields(
    verdict: Verdict,
    name: str = "sentinel",
    hardware_id: str = "",
    extra: Sequence[tuple[str, str]] = (),
    message: str | None = None,
) -> tuple[int, str, str, str, list[tuple[str, str]]]:
    """(level, name, message, hardware id, key-values) of the status of
    :func:`diagnostics_msg`: what both its message object and the live node's direct CDR
    encoder (:func:`.cdr_out.diagnostics_cdr`) are made of."""
    values = [
        ("r_geo", _g(verdict.r_geo)),
        ("r_cross", _g(verdict.r_cross)),
        ("r", _g(verdict.r)),
        ("validity", _g(verdict.validity)),
        ("variance", _g(verdict.variance)),
        ("n_compare", str(verdict.n_compare)),
        ("n_agree", str(verdict.n_agree)),
        ("gate", verdict.gate.value),
        ("reason", verdict.reason),
        ("n_masked", str(verdict.n_masked)),
        *detection_items(verdict),  # every enabled detector's score and columns, by name
        *extra,
    ]
    if message is None:
        message = "timeout: no scan" if verdict.is_timeout else verdict.gate.value
        if verdict.reason and not verdict.is_timeout:
            message += f" ({verdict.reason})"
    hardware_id = hardware_id or (verdict.scan.frame if verdict.scan is not None else "")
    return diagnostic_level(verdict), name, message, hardware_id, values


def diagnostics_msg(
    verdict: Verdict,
    name: str = "sentinel",
    hardware_id: str = "",
    extra: Sequence[tuple[str, str]] = (),
    message: str | None = None,
) -> Any:
    """DiagnosticArray with one status `sentinel` for a verdict, stamped with the scan's stamp.

    Key-values: the scores and counts, `gate`, `reason`, `n_masked`, each detector's score
    (its name) and columns when the verdict carries them, then `extra`."""
    kv = _T["diagnostic_msgs/msg/KeyValue"]
    level, name, message, hardware_id, values = diagnostic_fields(
        verdict, name, hardware_id, extra, message)
    status = _T["diagnostic_msgs/msg/DiagnosticStatus"](
        level=level,
        name=name,
        message=message,
        hardware_id=hardware_id,
        values=[kv(key=k, value=v) for k, v in values],
    )
    frame = verdict.scan.frame if verdict.scan is not None else ""
    return _T[MSGTYPES["diagnostics"]](header=header_msg(verdict.stamp_ns, frame), status=[status])
