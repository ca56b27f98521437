"""A real rclpy node standing in for a robot around the SENTINEL node (run as a subprocess).

    python rclpy_peer.py CONFIG.json

It publishes what a robot's drivers publish: /tf_static and a map (both latched, sent before
the node under test starts), then, once /scan has a subscriber, `scans` LaserScans (best effort
as ydlidar_ros2_driver, or reliable as sllidar_ros2) at 20 Hz, each with an 848x480 16UC1 depth
image and its CameraInfo (as realsense-ros), and /tf (map -> odom -> base_link). It subscribes
the node's outputs as slam_toolbox, rviz and a diagnostics aggregator would, plus (with
`incompatible`) a /scan_adapted reader asking for transient local, which no volatile writer
can serve. It records what came back and the QoS of the node's subscriptions as the graph
reports them, and writes it all as JSON to `out`.

The scene: the laser at the centre of a round room of radius 3 m, the camera at the laser
looking along +x (so the depth agrees with the scan), the map that room.
"""

from __future__ import annotations

import array
import json
import math
import sys
import time

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TransformStamped
from nav_msgs.msg import OccupancyGrid
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)
from sensor_msgs.msg import CameraInfo, Image, LaserScan
from std_msgs.msg import Float32
from tf2_msgs.msg import TFMessage

ROOM_R = 3.0
N_BEAMS = 720
W, H = 848, 480
RATE_HZ = 10.0  # an RPLidar's rate


def qos(reliable: bool, latched: bool = False, depth: int = 10) -> QoSProfile:
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


def stamp(node) -> object:
    return node.get_clock().now().to_msg()


def transform(parent: str, child: str, t, xyz=(0.0, 0.0, 0.0), q=(0.0, 0.0, 0.0, 1.0)):
    tr = TransformStamped()
    tr.header.stamp = t
    tr.header.frame_id = parent
    tr.child_frame_id = child
    tr.transform.translation.x, tr.transform.translation.y, tr.transform.translation.z = xyz
    (tr.transform.rotation.x, tr.transform.rotation.y, tr.transform.rotation.z,
     tr.transform.rotation.w) = q
    return tr


def room_map(t) -> OccupancyGrid:
    res = 0.05
    n = int(2 * (ROOM_R + 0.5) / res)
    c = (np.arange(n) + 0.5) * res - n * res / 2
    x, y = np.meshgrid(c, c)
    r = np.hypot(x, y)
    grid = np.where(r < ROOM_R - 0.05, 0, np.where(r < ROOM_R + 0.1, 100, -1)).astype(np.int8)
    m = OccupancyGrid()
    m.header.stamp = t
    m.header.frame_id = "map"
    m.info.resolution = res
    m.info.width = m.info.height = n
    m.info.origin.position.x = m.info.origin.position.y = -n * res / 2
    m.info.origin.orientation.w = 1.0
    m.data = array.array("b", grid.ravel().tobytes())
    return m


def camera_info(t) -> CameraInfo:
    fx = (W / 2) / math.tan(math.radians(87.0) / 2)
    fy = (H / 2) / math.tan(math.radians(58.0) / 2)
    ci = CameraInfo()
    ci.header.stamp = t
    ci.header.frame_id = "camera_depth_optical_frame"
    ci.width, ci.height = W, H
    ci.distortion_model = "plumb_bob"
    ci.d = [0.0] * 5
    ci.k = [fx, 0.0, W / 2, 0.0, fy, H / 2, 0.0, 0.0, 1.0]
    ci.r = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    ci.p = [fx, 0.0, W / 2, 0.0, 0.0, fy, H / 2, 0.0, 0.0, 0.0, 1.0, 0.0]
    return ci


def depth_bytes() -> bytes:
    fx = (W / 2) / math.tan(math.radians(87.0) / 2)
    x = (np.arange(W) - W / 2) / fx
    z = ROOM_R / np.sqrt(1.0 + x * x)
    img = np.broadcast_to(np.round(z * 1000).astype("<u2"), (H, W))
    return np.ascontiguousarray(img).tobytes()


def main(cfg: dict) -> dict:
    rclpy.init()
    node = rclpy.create_node("robot_peer")
    got: dict[str, list] = {k: [] for k in ("adapted", "r", "r_geo", "r_cross", "diag", "beams",
                                            "latched_adapted")}

    def keep(name, fn=lambda m: m):
        return lambda m: got[name].append(fn(m))

    def ns(s) -> int:
        return s.sec * 10**9 + s.nanosec

    node.create_subscription(LaserScan, "/scan_adapted", keep("adapted", lambda m: ns(
        m.header.stamp)), qos_profile_sensor_data)  # as slam_toolbox subscribes it
    for name, topic in (("r", "/sentinel/reliability"), ("r_geo", "/sentinel/r_geo"),
                        ("r_cross", "/sentinel/r_cross")):
        node.create_subscription(Float32, topic, keep(name, lambda m: float(m.data)), qos(True))
    node.create_subscription(DiagnosticArray, "/diagnostics", keep("diag", lambda m: [
        {"name": s.name, "level": int.from_bytes(bytes(s.level), "little")
         if isinstance(s.level, bytes) else int(s.level), "message": s.message,
         "values": {kv.key: kv.value for kv in s.values}} for s in m.status]), qos(True))
    node.create_subscription(LaserScan, "/sentinel/beams", keep("beams", lambda m: ns(
        m.header.stamp)), qos(True))
    if cfg.get("incompatible"):
        node.create_subscription(LaserScan, "/scan_adapted", keep("latched_adapted"),
                                 qos(True, latched=True))

    pub_static = node.create_publisher(TFMessage, "/tf_static", qos(True, True, 1))
    pub_tf = node.create_publisher(TFMessage, "/tf", qos(True, depth=100))
    pub_map = node.create_publisher(OccupancyGrid, "/map", qos(True, True, 1))
    pub_scan = node.create_publisher(
        LaserScan, "/scan", qos(True) if cfg["scan_qos"] == "reliable"
        else qos_profile_sensor_data)
    pub_depth = node.create_publisher(Image, "/camera/depth/image_rect_raw", qos(True, depth=1))
    pub_info = node.create_publisher(CameraInfo, "/camera/depth/camera_info", qos(True))

    t0 = stamp(node)
    pub_static.publish(TFMessage(transforms=[
        transform("base_link", "laser", t0, (0.1, 0.0, 0.2)),
        transform("base_link", "camera_link", t0, (0.1, 0.0, 0.2)),
        # camera_link <- optical: z forward, x right, y down
        transform("camera_link", "camera_depth_optical_frame", t0, q=(-0.5, 0.5, -0.5, 0.5)),
    ]))
    if cfg.get("map"):
        pub_map.publish(room_map(t0))
    print("peer: latched topics published", file=sys.stderr, flush=True)

    deadline = time.monotonic() + cfg.get("wait_s", 60.0)
    while node.count_subscribers("/scan") == 0 or node.count_publishers("/scan_adapted") == 0:
        rclpy.spin_once(node, timeout_sec=0.05)
        if time.monotonic() > deadline:
            raise SystemExit("peer: the node under test never subscribed /scan")
    settle = time.monotonic() + 1.5  # its other endpoints are discovered right after
    while time.monotonic() < settle:
        rclpy.spin_once(node, timeout_sec=0.05)

    def qos_of(topic: str) -> list[dict[str, str]]:
        return [{"node": i.node_name, "reliability": i.qos_profile.reliability.name.lower(),
                 "durability": i.qos_profile.durability.name.lower()}
                for i in node.get_subscriptions_info_by_topic(topic)
                if i.node_name != "robot_peer"]

    subscriptions = {t: qos_of(t) for t in ("/scan", "/tf_static", "/tf", "/map",
                                            "/camera/depth/image_rect_raw", "/clock")}
    ranges = array.array("f", [ROOM_R] * N_BEAMS)
    depth = array.array("B", depth_bytes())
    period = 1.0 / RATE_HZ

    def publish_all() -> int:
        t = stamp(node)
        pub_tf.publish(TFMessage(transforms=[transform("map", "odom", t),
                                             transform("odom", "base_link", t)]))
        if cfg.get("depth", True):
            img = Image()
            img.header.stamp = t
            img.header.frame_id = "camera_depth_optical_frame"
            img.height, img.width, img.encoding, img.step = H, W, "16UC1", 2 * W
            img.data = depth
            pub_depth.publish(img)
            pub_info.publish(camera_info(t))
        scan = LaserScan()
        scan.header.stamp = t
        scan.header.frame_id = "laser"
        scan.angle_min = -math.pi
        scan.angle_increment = 2 * math.pi / N_BEAMS
        scan.angle_max = scan.angle_min + (N_BEAMS - 1) * scan.angle_increment
        scan.scan_time = period
        scan.range_min, scan.range_max = 0.15, 12.0
        scan.ranges = ranges
        pub_scan.publish(scan)
        return ns(t)

    # Warm-up, not counted: the node's first scans load its compiled kernels (a stall a
    # best-effort depth-5 reader drops scans through), and on a loaded machine its depth and
    # TF subscriptions may be matched, and the first 800 kB frame delivered, seconds after
    # /scan; go on once a scan came back scored and, where the run is to be cross-modal, with
    # the camera configured (an R_cross above zero: the node has had a depth frame).
    def warmed() -> bool:
        if not got["adapted"]:
            return False
        if not cfg.get("await_cross"):
            return True
        return any(x > 0.0 for x in got["r_cross"]) or any(  # the topic, or /diagnostics
            float(st["values"].get("r_cross", "0") or 0) > 0.0
            for d in got["diag"] for st in d if st["name"] == "sentinel")

    deadline = time.monotonic() + cfg.get("wait_s", 60.0)
    while not warmed() and time.monotonic() < deadline:
        publish_all()
        end = time.monotonic() + 0.2
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.05)
    settle = time.monotonic() + 0.3  # within the watchdog's timeout
    while time.monotonic() < settle:
        rclpy.spin_once(node, timeout_sec=0.05)
    got["warm_diag"] = got["diag"][:]  # the transport's statuses may come before the scans
    for k in ("adapted", "r", "r_geo", "r_cross", "beams", "diag"):
        got[k].clear()
    sent = []
    next_t = time.monotonic()
    for _i in range(cfg["scans"]):
        sent.append(publish_all())
        next_t += period
        while time.monotonic() < next_t:
            rclpy.spin_once(node, timeout_sec=max(0.0, next_t - time.monotonic()))
    deadline = time.monotonic() + cfg.get("drain_s", 10.0)
    while time.monotonic() < deadline and len(set(got["adapted"]) & set(sent)) < len(sent):
        rclpy.spin_once(node, timeout_sec=0.05)
    end = time.monotonic() + 0.5  # the diagnostics of the last scans
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    from rclpy.utilities import get_rmw_implementation_identifier

    result = {"sent": sent, "subscriptions": subscriptions, **got,
              "rmw": get_rmw_implementation_identifier()}
    node.destroy_node()
    rclpy.shutdown()
    return result


if __name__ == "__main__":
    with open(sys.argv[1]) as fh:
        config = json.load(fh)
    out = main(config)
    with open(config["out"], "w") as fh:
        json.dump(out, fh)
