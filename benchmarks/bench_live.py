"""Benchmark of the live node on loopback: latency, processing time, drops; and the codec.

Three processes, as on a robot: a driver stand-in publishing /scan at 10 Hz (1800 beams,
best effort, stamped with the host clock like sllidar/ydlidar) plus an 848x480 16UC1 depth image
and CameraInfo at 30 fps (reliable, like realsense-ros) and /tf_static; `sentinel live
--loopback`; and a subscriber reading /scan_adapted with slam_toolbox's QoS and /diagnostics.

Measured:
- end-to-end latency: arrival of a scan's /scan_adapted minus the scan's header stamp (the
  driver stamps just before publishing), p50 / p99 / max;
- node-internal processing per scan: from the scan payload's take to its /scan_adapted write,
  as the node reports it in /diagnostics (``proc_us``); and the way in: DDS source timestamp
  of the scan to the node starting on it (``transport_us``: loopback, wake-up, and waiting
  behind depth frames taken in the same wake-up);
- drops: scans published vs scans the node received vs /scan_adapted received;
- the serialisation paths for one 848x480 depth image and one 1800-beam scan: cyclonedds'
  Python serializer vs rosbags' CDR codec (the raw path the node uses).

    .venv/bin/python benchmarks/bench_live.py [--scans 1000] [--json out.json]
    .venv/bin/python benchmarks/bench_live.py --map [--floor-m 30] [--scans 300]
    .venv/bin/python benchmarks/bench_live.py --mapless [--scans 300]
    .venv/bin/python benchmarks/bench_live.py --profile deployment --scans 900 --warmup-scans 600

With ``--map`` the node runs the map detector (``sentinel live --map /map``): this process
publishes an OccupancyGrid of the room (inside a floor of ``--floor-m`` with walls every 5 m)
latched on /map before the node starts, as map_server does, and /tf (map -> odom -> base_link)
with every scan; the result adds the masked beams and the time the node took to prepare the
map off the scan path, and (in this process) what handing the node a 100 m floor's map while
it scores costs the scans.

Targets: node-internal p99 < 2 ms, end-to-end p99 < 10 ms, no scan dropped by the node.
With the map detector on: node p50 < 2 ms per 1800-beam scan, no scan dropped. With the
map-less detectors on (``--mapless``: the node reads their odom pose from /tf): node p50 < 3 ms.
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing as mp
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from sentinel_slam.ros import messages as m
from sentinel_slam.transport import idl
from sentinel_slam.transport import qos as Q
from sentinel_slam.transport.dds import DdsGraph
from sentinel_slam.types import CameraModel, DepthFrame, Scan, Transform

N_BEAMS = 1800
ROOM_R = 3.0
WARMUP_SCANS = 20


def camera(w: int, h: int) -> CameraModel:
    return CameraModel.from_fov(w, h, math.radians(87.0), math.radians(58.0),
                                frame="camera_depth_optical_frame")


def depth_image(cam: CameraModel) -> np.ndarray:
    x = (np.arange(cam.width) - cam.cx) / cam.fx
    z = np.round(ROOM_R / np.sqrt(1 + x * x) * 1000).astype(np.uint16)
    return np.ascontiguousarray(np.broadcast_to(z, (cam.height, cam.width)))


def static_tf() -> object:
    base_laser = Transform.from_rpy((0.1, 0.0, 0.2), (0, 0, 0), "base_link", "laser")
    base_cam = Transform.from_rpy((0.1, 0.0, 0.2), (0, 0, 0), "base_link", "camera_link")
    cam_opt = Transform.from_rpy((0, 0, 0), (-math.pi / 2, 0, -math.pi / 2), "camera_link",
                                 "camera_depth_optical_frame")
    return m.transforms_to_tfmsg([base_laser, base_cam, cam_opt], time.time_ns())


def room_segments(radius_m: float = ROOM_R, n: int = 180) -> np.ndarray:
    """The round room as a polygon of `n` walls around the laser (at the map's origin)."""
    a = np.linspace(0.0, 2 * math.pi, n + 1)
    x, y = radius_m * np.cos(a), radius_m * np.sin(a)
    return np.stack([x[:-1], y[:-1], x[1:], y[1:]], axis=1)


def floor_map(floor_m: float):
    """GridMap (5 cm) of the room inside a square floor of `floor_m` with walls every 5 m."""
    from sentinel_slam.core.grid_map import GridMap

    segs = [room_segments()]
    if floor_m > 0:
        half = floor_m / 2
        for v in np.arange(-half, half + 1e-9, 5.0):
            if abs(v) > ROOM_R + 1.0:  # outside the room: occluded by its wall
                segs.append(np.array([[v, -half, v, half], [-half, v, half, v]]))
    return GridMap.from_segments(np.vstack(segs), 0.05)


def map_tf(stamp_ns: int) -> object:
    """map -> odom (identity) and odom -> base_link, with the laser at the map's origin."""
    return m.transforms_to_tfmsg([
        Transform.from_rpy((0, 0, 0), (0, 0, 0), "map", "odom"),
        Transform.from_rpy((-0.1, 0, 0), (0, 0, 0), "odom", "base_link"),
    ], stamp_ns)


# the map-less detectors (evidence grid, mirror symmetry, flicker) switched on
MAPLESS_SCORES = ("evidence", "mirror", "flicker")
MAPLESS = ("    detection:\n" + "".join(
    f"      {d}:\n        enabled: true\n" for d in MAPLESS_SCORES))


def wait_for_log(path: Path, text: str, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if text in path.read_text():
            return True
        time.sleep(0.1)
    return False


def percentiles(a: list[float]) -> dict[str, float]:
    x = np.asarray(a, dtype=float)
    if x.size == 0:
        return {"n": 0}
    return {"n": int(x.size), "p50": float(np.percentile(x, 50)),
            "p99": float(np.percentile(x, 99)), "max": float(x.max()), "mean": float(x.mean())}


def stop_all(stop, graph, node, node_log, sub, node_wait_s: float) -> None:
    """End a run's three processes in order: the subscriber's stop event, this process's DDS
    graph, then the node (SIGTERM, killed after `node_wait_s`), and the subscriber."""
    stop.set()
    graph.close()
    node.send_signal(signal.SIGTERM)
    try:
        node.wait(node_wait_s)
    except subprocess.TimeoutExpired:
        node.kill()
    node_log.close()
    if sub.is_alive():
        sub.kill()


# --------------------------------------------------------------------------- codec


def bench_codec(width: int, height: int, reps: int = 30) -> dict[str, dict[str, float]]:
    cam = camera(width, height)
    img = depth_image(cam)
    img_msg = m.depth_to_msg(DepthFrame(img, "16UC1", 1, cam.frame))
    a = -math.pi + np.arange(N_BEAMS) * 2 * math.pi / N_BEAMS
    scan_msg = m.scan_to_msg(Scan(np.full(N_BEAMS, ROOM_R, np.float32), float(a[0]),
                                  2 * math.pi / N_BEAMS, 0.15, 12.0, 1, "laser", scan_time=0.1))
    out: dict[str, dict[str, float]] = {}
    for name, msg, n in (("image", img_msg, reps), ("scan", scan_msg, 20 * reps)):
        cls = idl.IDL_TYPES[msg.__msgtype__]
        native = idl.to_idl(msg)
        raw = bytes(native.serialize())
        times: dict[str, list[float]] = {k: [] for k in
                                         ("cyclone_ser", "cyclone_de", "raw_ser", "raw_de")}
        for _ in range(n if name == "scan" else max(3, reps // 5)):
            t0 = time.perf_counter()
            native.serialize()
            t1 = time.perf_counter()
            cls.deserialize(raw)
            t2 = time.perf_counter()
            times["cyclone_ser"].append((t1 - t0) * 1e3)
            times["cyclone_de"].append((t2 - t1) * 1e3)
        for _ in range(n):
            t0 = time.perf_counter()
            b = m.TYPESTORE.serialize_cdr(msg, msg.__msgtype__)
            t1 = time.perf_counter()
            m.TYPESTORE.deserialize_cdr(b, msg.__msgtype__)
            t2 = time.perf_counter()
            times["raw_ser"].append((t1 - t0) * 1e3)
            times["raw_de"].append((t2 - t1) * 1e3)
        assert bytes(b) == raw
        out[name] = {k: float(np.median(v)) for k, v in times.items()}
    return out


# --------------------------------------------------------------------------- map swap


def bench_map_swap(floor_m: float, big_floor_m: float = 100.0, scans: int = 30) -> dict:
    """In this process: a NodeCore scoring 1800-beam scans with the `floor_m` map is handed a
    `big_floor_m` map; the cost of handing it over in the node loop, how long the worker takes,
    and the scans' processing time before and while it prepares it."""
    from sentinel_slam.apps.live import NodeCore
    from sentinel_slam.core import kernels, warmup
    from sentinel_slam.params import get_profile
    from sentinel_slam.ros.maps import grid_to_msg
    from sentinel_slam.transport.dds_codec import encode

    warmup.warm()
    core = NodeCore(get_profile("paper").with_values({"topics.depth": ""}), lambda k, p: None,
                    log=lambda _: None, map_topic="/map")
    core.handle("tf_static", bytes(encode(static_tf())))
    core.handle("map", bytes(encode(grid_to_msg(floor_map(floor_m), 1))))
    core.maps.wait_idle(120)
    core.tick()
    ranges = np.full(N_BEAMS, ROOM_R, np.float32)

    def scan_ms() -> float:
        st = time.time_ns()
        core.handle("tf", bytes(encode(map_tf(st))))
        payload = bytes(encode(m.scan_to_msg(Scan(ranges, -math.pi, 2 * math.pi / N_BEAMS, 0.15,
                                                  12.0, st, "laser", scan_time=0.1))))
        t = time.perf_counter()
        core.handle("scan", payload)
        return (time.perf_counter() - t) * 1e3

    for _ in range(WARMUP_SCANS):
        scan_ms()
    before = [scan_ms() for _ in range(scans)]
    big = floor_map(big_floor_m)
    payload = bytes(encode(grid_to_msg(big, 2)))
    t0 = time.perf_counter()
    core.handle("map", payload)
    handover_ms = (time.perf_counter() - t0) * 1e3
    during = []
    while not core.maps.wait_idle(0.0):
        during.append(scan_ms())
        time.sleep(0.05)
    prepared_s = time.perf_counter() - t0
    first_after_ms = scan_ms()  # installs the new map: the engine's map test is rebuilt
    return {"big_map_cells": [big.width, big.height], "handover_ms": handover_ms,
            "prepared_s": prepared_s, "first_scan_with_new_map_ms": first_after_ms,
            "scan_ms_after": percentiles([scan_ms() for _ in range(scans)]),
            "scan_ms_before": percentiles(before),
            "scan_ms_while_preparing": percentiles(during), "backend": kernels.backend()}


# --------------------------------------------------------------------------- subscriber process


def subscriber(domain: int, ready, stop, results) -> None:
    g = DdsGraph(domain, loopback=True)
    adapted = g.reader("/scan_adapted", "sensor_msgs/msg/LaserScan", Q.SENSOR_DATA)
    diag = g.reader("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", Q.DEFAULT)
    ready.set()
    latency_ms: dict[int, float] = {}
    proc_us: dict[int, float] = {}
    transport_us: dict[int, float] = {}
    last_received = {"scans": 0, "depth": 0}
    masked: dict[int, int] = {}
    posed: dict[int, bool] = {}
    reasons: dict[str, int] = {}
    while not stop.is_set():
        g.wait(0.01)
        for s in adapted.take():
            now = time.time_ns()
            msg = m.deserialize(s.data, adapted.msgtype)
            stamp = m.stamp_ns(msg.header.stamp)
            latency_ms[stamp] = (now - stamp) * 1e-6
        for s in diag.take():
            msg = m.deserialize(s.data, diag.msgtype)
            st = msg.status[0]
            vals = {kv.key: kv.value for kv in st.values}
            if st.name == "sentinel" and vals.get("kind") == "scan":
                stamp = m.stamp_ns(msg.header.stamp)
                proc_us[stamp] = float(vals.get("proc_us", "nan"))
                transport_us[stamp] = float(vals.get("transport_us", "nan"))
                masked[stamp] = int(vals.get("n_masked", "0"))
                # the map-less detectors ran with a pose: their scores are numbers
                if all(k in vals for k in MAPLESS_SCORES):
                    posed[stamp] = all(vals[k] != "nan" for k in MAPLESS_SCORES)
                reasons[vals.get("reason", "")] = reasons.get(vals.get("reason", ""), 0) + 1
                last_received = {"scans": int(vals["scans_received"]),
                                 "depth": int(vals["depth_received"])}
    g.close()
    results.put({"latency_ms": latency_ms, "proc_us": proc_us, "transport_us": transport_us,
                 "received": last_received, "masked": masked, "reasons": reasons,
                 "posed": posed})


# --------------------------------------------------------------------------- driver


def run(args: argparse.Namespace) -> dict:
    domain = args.domain
    tmp = Path(tempfile.mkdtemp(prefix="bench_live."))
    params = tmp / "params.yaml"
    params.write_text(f"sentinel:\n  ros__parameters:\n    profile: {args.profile}\n"
                      "    live:\n      status_period_s: 10.0\n"
                      + (MAPLESS if args.mapless else ""))
    env = {k: v for k, v in os.environ.items() if k not in ("CYCLONEDDS_URI", "ROS_DOMAIN_ID")}
    node_log = open(tmp / "node.log", "w")  # noqa: SIM115
    prefix = ["nice", "-n", str(args.node_nice)] if args.node_nice else []
    if args.pin_node is not None:
        # taskset keeps the node on one core; a core of its own also needs the other
        # processes kept off it (isolcpus / a cpuset), which this script cannot do
        prefix = ["taskset", "-c", str(args.pin_node), *prefix]
    g = DdsGraph(domain, loopback=True)
    map_args: list[str] = []
    grid = None
    if args.map:
        # latched before the node exists, as map_server publishes it at activation
        from sentinel_slam.ros.maps import OCCUPANCY_GRID, grid_to_msg

        grid = floor_map(args.floor_m)
        w_map = g.writer("/map", OCCUPANCY_GRID, Q.MAP)
        w_map.publish(grid_to_msg(grid, time.time_ns()))
        map_args = ["--map", "/map"]
    node = subprocess.Popen([*prefix, sys.executable, "-m", "sentinel_slam", "live", "--loopback",
                             "--domain-id", str(domain), "--params", str(params), *map_args],
                            stdout=node_log, stderr=subprocess.STDOUT, env=env)
    ctx = mp.get_context("spawn")
    ready, stop, results = ctx.Event(), ctx.Event(), ctx.Queue()
    sub = ctx.Process(target=subscriber, args=(domain, ready, stop, results))
    sub.start()
    map_ready_s = math.nan
    try:
        cam = camera(args.width, args.height)
        img = depth_image(cam)
        w_scan = g.writer("/scan", "sensor_msgs/msg/LaserScan", Q.SENSOR_DATA)
        w_depth = g.writer("/camera/depth/image_rect_raw", "sensor_msgs/msg/Image",
                           Q.SYSTEM_DEFAULT_IMAGE)
        w_info = g.writer("/camera/depth/camera_info", "sensor_msgs/msg/CameraInfo", Q.DEFAULT)
        w_tf = g.writer("/tf_static", "tf2_msgs/msg/TFMessage", Q.TF_STATIC_PUB)
        w_dyn = g.writer("/tf", "tf2_msgs/msg/TFMessage", Q.TF) \
            if args.map or args.mapless else None
        ready.wait(30)
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and not (
                w_scan.matched and (args.no_depth or (w_depth.matched and w_info.matched))):
            time.sleep(0.05)
        if not w_scan.matched:
            raise SystemExit("the node did not subscribe to /scan within 30 s")
        w_tf.publish(static_tf())
        if grid is not None:
            # the node prepares the map on a worker thread: time it, then stream
            t_map = time.monotonic()
            if not wait_for_log(tmp / "node.log", f"map {grid.width}x{grid.height} in use", 120):
                raise SystemExit("the node did not install the map within 120 s")
            map_ready_s = time.monotonic() - t_map
        ranges = np.full(N_BEAMS, ROOM_R, np.float32)
        inc = 2 * math.pi / N_BEAMS
        n_ticks = max(args.scans, args.warmup_scans + 1) * 3
        period_ns = round(1e9 / 30)
        t0 = time.monotonic_ns() + 200_000_000
        sent_scans = 0
        late = 0
        for k in range(n_ticks):
            target = t0 + k * period_ns
            while (d := target - time.monotonic_ns()) > 0:
                time.sleep(min(d * 1e-9, 0.005))
            if time.monotonic_ns() - target > period_ns:
                late += 1
            now = time.time_ns()
            if k % 3 == 0:
                scan = Scan(ranges, -math.pi, inc, 0.15, 12.0, now, "laser", scan_time=0.1)
                if w_dyn is not None:
                    w_dyn.publish(map_tf(now))
                w_scan.publish(m.scan_to_msg(scan))
                sent_scans += 1
            if not args.no_depth:
                stamp = time.time_ns()
                w_depth.publish(m.depth_to_msg(DepthFrame(img, "16UC1", stamp, cam.frame)))
                w_info.publish(m.camera_to_msg(cam, stamp))
        time.sleep(1.5)
        stop.set()
        res = results.get(timeout=30)
        sub.join(10)
    finally:
        stop_all(stop, g, node, node_log, sub, node_wait_s=10)
    lat = res["latency_ms"]
    proc = res["proc_us"]
    stamps = sorted(lat)[args.warmup_scans:]
    return {
        "scans_sent": sent_scans,
        "depth_sent": 0 if args.no_depth else n_ticks,
        "scans_received_by_node": res["received"]["scans"],
        "depth_received_by_node": res["received"]["depth"],
        "scan_adapted_received": len(lat),
        "publisher_late_ticks": late,
        "e2e_latency_ms": percentiles([lat[s] for s in stamps]),
        "node_proc_ms": percentiles([proc[s] / 1000 for s in stamps if s in proc]),
        "to_node_ms": percentiles([res["transport_us"][s] / 1000 for s in stamps
                            if s in res["transport_us"]]),
        "node_log_tail": (tmp / "node.log").read_text().splitlines()[-3:],
        **({"map": {"cells": [grid.width, grid.height], "floor_m": args.floor_m,
                    "map_ready_s": map_ready_s,
                    "masked_beams_per_scan": percentiles([res["masked"][s] for s in stamps
                                                          if s in res["masked"]]),
                    "reasons": res["reasons"]}} if grid is not None else {}),
        **({"mapless": {"scans_with_pose": sum(res["posed"][s] for s in stamps
                                               if s in res["posed"]),
                        "scans_judged": sum(s in res["posed"] for s in stamps),
                        "masked_beams_per_scan": percentiles([res["masked"][s] for s in stamps
                                                              if s in res["masked"]])}}
           if args.mapless else {}),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--scans", type=int, default=1000)
    ap.add_argument("--width", type=int, default=848)
    ap.add_argument("--height", type=int, default=480)
    ap.add_argument("--domain", type=int, default=200 + os.getpid() % 30)
    ap.add_argument("--json", type=Path)
    ap.add_argument("--no-depth", action="store_true", help="scans only (LiDAR-only load)")
    ap.add_argument("--node-nice", type=int, default=0,
                    help="run the node at this nice value (negative needs root), as a robot "
                    "would prioritise it; 0 = same priority as everything else")
    ap.add_argument("--pin-node", type=int, default=None, metavar="CPU",
                    help="run the node pinned to this CPU with taskset (default: unpinned)")
    ap.add_argument("--map", action="store_true",
                    help="run the map detector: `sentinel live --map /map` with a latched map")
    ap.add_argument("--mapless", action="store_true",
                    help="switch the map-less detectors on (their odom pose from /tf, published "
                    "with every scan)")
    ap.add_argument("--profile", default="paper",
                    help="the node's parameter profile (deployment: the shipping default, its "
                    "map-less detectors and single-scan cues on; they read /tf, published with "
                    "every scan as with --mapless)")
    ap.add_argument("--warmup-scans", type=int, default=WARMUP_SCANS,
                    help="scans sent first and not counted (of --scans): on a loaded machine the "
                    "node's background loading of the compiled kernels takes longer than the "
                    "default's 2 s, and the numpy path scores the scans meanwhile")
    ap.add_argument("--floor-m", type=float, default=30.0,
                    help="with --map: side of the square floor around the room (m)")
    args = ap.parse_args()
    if args.profile == "deployment":
        args.mapless = True  # its map-less detectors need the odom pose from /tf
    load0 = os.getloadavg()
    codec = bench_codec(args.width, args.height)
    live = run(args)
    swap = bench_map_swap(args.floor_m) if args.map else None
    result = {"codec_ms": codec, "live": live, "map_swap": swap, "node_nice": args.node_nice,
              "pin_node": args.pin_node,
              "depth": not args.no_depth,
              "loadavg_start": load0,
              "loadavg_end": os.getloadavg(), "cpus": os.cpu_count(),
              "python": sys.version.split()[0]}
    print(json.dumps(result, indent=2))
    if args.json:
        args.json.write_text(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
