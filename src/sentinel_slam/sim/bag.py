"""Write a simulated run as a ROS 2 bag (rosbags Writer, version 8 so Humble can read it)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from rosbags.rosbag2 import StoragePlugin, Writer

from ..atomic import atomic_path
from ..errors import InputError
from ..ros import messages as m
from ..ros.maps import OCCUPANCY_GRID, grid_to_msg
from .localisation import map_to_odom, rasterised_map
from .run import TOPICS, ImuSample, OdomSample, SimRun

__all__ = ["MAP_TOPIC", "STORAGES", "topic_qos", "write_bag"]

STORAGES = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}

_MSGTYPES = {
    "/tf_static": m.MSGTYPES["tf"],
    "/tf": m.MSGTYPES["tf"],
    "/odometry/filtered": m.MSGTYPES["odometry"],
    "/wheel/odometry": m.MSGTYPES["odometry"],
    "/imu/data": m.MSGTYPES["imu"],
    "/ground_truth/odom": m.MSGTYPES["odometry"],
    "/camera/depth/camera_info": m.MSGTYPES["camera_info"],
    "/camera/depth/image_rect_raw": m.MSGTYPES["image"],
    "/scan": m.MSGTYPES["scan"],
    "/map": OCCUPANCY_GRID,
}
MAP_TOPIC = "/map"
# Receive-time offset per topic (ns) so that the bag's log-time order equals SimRun.events()
# even at equal header stamps (all simulated stamps are whole microseconds).
_LOG_OFFSET = {t: i for i, t in enumerate(TOPICS.values())}


def topic_qos(run: SimRun) -> dict[str, Any]:
    """The QoS each simulated publisher offers (recorded as offered_qos_profiles)."""
    scan = m.qos_sensor_data(5) if run.scan_qos == "best_effort" else m.qos_reliable(10)
    q = {t: m.qos_reliable(10) for t in _MSGTYPES}
    q["/scan"] = scan
    q["/tf"] = m.qos_reliable(100)
    q["/tf_static"] = m.qos_transient_local(1)
    q[MAP_TOPIC] = m.qos_transient_local(1)  # map_server / slam_toolbox latch the map
    return q


def _to_msg(topic: str, stamp: int, value: Any, localiser: dict[int, Any]) -> Any:
    if topic == "/scan":
        return m.scan_to_msg(value)
    if topic == "/camera/depth/image_rect_raw":
        return m.depth_to_msg(value)
    if topic == "/camera/depth/camera_info":
        return m.camera_to_msg(value, stamp)
    if topic == "/tf":
        # the localiser's map -> odom rides in the same message as the EKF's odom -> base_link
        extra = [localiser[stamp]] if stamp in localiser else []
        return m.transforms_to_tfmsg([*extra, *value], stamp)
    if topic == "/tf_static":
        return m.transforms_to_tfmsg(value, stamp)
    if isinstance(value, OdomSample):
        px, py, pyaw = value.pose_var
        tv, tw = value.twist_var
        return m.odometry_msg(value.pose, value.frame, value.child_frame, value.vx, value.wz,
                              (px, py, 1e6, 1e6, 1e6, pyaw), (tv, 1e-3, 1e6, 1e6, 1e6, tw))
    if isinstance(value, ImuSample):
        return m.imu_msg(stamp, value.wz, value.frame, value.wz_var, value.accel)
    raise TypeError(f"no message mapping for {topic}")  # pragma: no cover


def write_bag(
    run: SimRun, path: str | Path, storage: str = "mcap", *, force: bool = False,
    progress: bool = False,
) -> Path:
    """Write `run` as a ROS 2 bag directory at `path` (atomically: temp sibling, then rename).

    Topics: the ROS inputs (/scan, depth image + camera_info, /odometry/filtered, /tf,
    /tf_static) plus /ground_truth/odom (frame map), /wheel/odometry and /imu/data, and what a
    localised robot records: /map (the clean world's walls at 5 cm, transient local, written
    once at the start) and map -> odom in /tf (see :mod:`.localisation`). Offered QoS
    per topic as the drivers offer it; the run's provenance (world, condition, trial, seed,
    depth model, scan QoS, dropouts) goes into the bag's custom_data.
    """
    if storage not in STORAGES:
        raise InputError(f"unknown storage {storage!r} (known: {', '.join(STORAGES)})")
    qos = topic_qos(run)
    topics = [MAP_TOPIC] + [t for t in TOPICS.values() if t in _MSGTYPES]
    if run.camera is None:
        topics = [t for t in topics if not t.startswith("/camera/")]
    with atomic_path(path, force=force) as tmp, \
            Writer(tmp, version=8, storage_plugin=STORAGES[storage]) as writer:
        for k, v in run.metadata().items():
            writer.set_custom_data(k, v)
        conns = {
            t: writer.add_connection(t, _MSGTYPES[t], typestore=m.TYPESTORE,
                                     offered_qos_profiles=[qos[t]])
            for t in topics
        }
        grid = rasterised_map(run.world, stamp_ns=run.start_ns)
        writer.write(conns[MAP_TOPIC], run.start_ns,
                     m.serialize(grid_to_msg(grid)))
        localiser = map_to_odom(run)
        it = run.events()
        if progress:
            from tqdm import tqdm

            it = tqdm(it, desc="bag", unit="msg", leave=False)
        for topic, stamp, value in it:
            data = m.serialize(_to_msg(topic, stamp, value, localiser))
            writer.write(conns[topic], stamp + _LOG_OFFSET[topic], data)
    return Path(path)
