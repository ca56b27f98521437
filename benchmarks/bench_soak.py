"""Soak benchmark of the live node: minutes of 10 Hz scans + 30 fps 848x480 depth on loopback.

Three processes, as `bench_live.py`: a driver stand-in in this process (/scan at 10 Hz, best
effort, host-clock stamps; 848x480 16UC1 depth + CameraInfo at 30 fps, reliable as
realsense-ros; /tf_static), `sentinel live --loopback` in a subprocess, and a subscriber process
reading /scan_adapted (slam_toolbox's QoS) and /diagnostics.

Recorded per minute: scans sent, received by the node, /scan_adapted received; the node's
resident memory (VmRSS of its process, sampled every 5 s); node processing per scan (``proc_us``
of /diagnostics: take of the scan to its /scan_adapted write) p50 / p99; end-to-end latency
(/scan_adapted arrival - the scan's header stamp) p99. Summary: RSS growth after the warm-up
(last sample - first sample after warm-up, and the largest excursion), dropped scans
(sent - /scan_adapted received; and sent - received by the node), p99 over the whole run.

    .venv/bin/python benchmarks/bench_soak.py --minutes 30 [--warmup-min 2] [--json out.json]
    .venv/bin/python benchmarks/bench_soak.py --minutes 30 --session-map

`--session-map`: the node keeps the session map (deployment profile, `session_map.enabled`),
and the stand-in also publishes /tf odom -> base_link of a robot driving straight on at 0.5 m/s
(900 m in 30 minutes): new tiles all the time, the old ones dropped (radius, memory cap), so
the node's memory shows whether the session map's bound holds.

Targets: RSS growth < 10 MB after warm-up, 0 dropped scans, node p99 stable over time.
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing as mp
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from bench_live import camera, depth_image, percentiles, static_tf, stop_all
from sentinel_slam.ros import messages as m
from sentinel_slam.transport import qos as Q
from sentinel_slam.transport.dds import DdsGraph
from sentinel_slam.types import DepthFrame, Scan, Transform

N_BEAMS = 720  # an RPLidar A2 at 10 Hz gives ~720-1600
ROOM_R = 3.0
RSS_PERIOD_S = 5.0


def _rss_kb(pid: int) -> int | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except OSError:
        return None
    return None


def subscriber(domain: int, t0_ns: int, ready, stop, results) -> None:
    """Per-minute (by the scan's stamp) latency and processing time; the node's counters."""
    g = DdsGraph(domain, loopback=True)
    adapted = g.reader("/scan_adapted", "sensor_msgs/msg/LaserScan", Q.SENSOR_DATA)
    diag = g.reader("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", Q.DEFAULT)
    ready.set()
    e2e: dict[int, list[float]] = {}
    proc: dict[int, list[float]] = {}
    received: dict[int, int] = {}  # node's scans_received at the end of each minute
    while not stop.is_set():
        g.wait(0.01)
        for s in adapted.take():
            now = time.time_ns()
            stamp = m.stamp_ns(m.deserialize(s.data, adapted.msgtype).header.stamp)
            e2e.setdefault((stamp - t0_ns) // 60_000_000_000, []).append((now - stamp) * 1e-6)
        for s in diag.take():
            msg = m.deserialize(s.data, diag.msgtype)
            st = msg.status[0]
            vals = {kv.key: kv.value for kv in st.values}
            if st.name == "sentinel" and vals.get("kind") == "scan":
                minute = (m.stamp_ns(msg.header.stamp) - t0_ns) // 60_000_000_000
                proc.setdefault(minute, []).append(float(vals.get("proc_us", "nan")) / 1000)
                received[minute] = int(vals["scans_received"])
    g.close()
    results.put({"e2e": e2e, "proc": proc, "received": received})


def run(args: argparse.Namespace) -> dict:
    domain = args.domain
    tmp = Path(tempfile.mkdtemp(prefix="bench_soak."))
    params = tmp / "params.yaml"
    if args.session_map:
        from sentinel_slam.params import dump_params, get_profile

        text = dump_params(get_profile("deployment").with_values(
            {"session_map.enabled": True, "live.status_period_s": 60.0}))
        params.write_text(text)
    else:
        params.write_text("sentinel:\n  ros__parameters:\n    profile: paper\n"
                          "    live:\n      status_period_s: 60.0\n")
    env = {k: v for k, v in os.environ.items() if k not in ("CYCLONEDDS_URI", "ROS_DOMAIN_ID")}
    node_log = open(tmp / "node.log", "w")  # noqa: SIM115 - closed in finally
    node = subprocess.Popen([sys.executable, "-m", "sentinel_slam", "live", "--loopback",
                             "--domain-id", str(domain), "--params", str(params)],
                            stdout=node_log, stderr=subprocess.STDOUT, env=env)
    ctx = mp.get_context("spawn")
    ready, stop, results = ctx.Event(), ctx.Event(), ctx.Queue()
    t_start_ns = time.time_ns() + 2_000_000_000
    sub = ctx.Process(target=subscriber, args=(domain, t_start_ns, ready, stop, results))
    sub.start()
    g = DdsGraph(domain, loopback=True)
    rss: list[tuple[float, int]] = []
    sent: dict[int, int] = {}
    late = 0
    try:
        cam = camera(848, 480)
        img = depth_image(cam)
        w_scan = g.writer("/scan", "sensor_msgs/msg/LaserScan", Q.SENSOR_DATA)
        w_depth = g.writer("/camera/depth/image_rect_raw", "sensor_msgs/msg/Image",
                           Q.SYSTEM_DEFAULT_IMAGE)
        w_info = g.writer("/camera/depth/camera_info", "sensor_msgs/msg/CameraInfo", Q.DEFAULT)
        w_tf = g.writer("/tf_static", "tf2_msgs/msg/TFMessage", Q.TF_STATIC_PUB)
        w_odom = g.writer("/tf", "tf2_msgs/msg/TFMessage", Q.TF) if args.session_map else None
        ready.wait(60)
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not (w_scan.matched and w_depth.matched):
            time.sleep(0.05)
        if not w_scan.matched:
            raise SystemExit("the node did not subscribe to /scan within 60 s")
        w_tf.publish(static_tf())
        rng = np.random.default_rng(0)
        inc = 2 * math.pi / N_BEAMS
        period_ns = round(1e9 / 30)
        n_ticks = round(args.minutes * 60 * 30)
        mono0 = time.monotonic_ns() + (t_start_ns - time.time_ns())
        next_rss = time.monotonic()
        for k in range(n_ticks):
            target = mono0 + k * period_ns
            while (d := target - time.monotonic_ns()) > 0:
                time.sleep(min(d * 1e-9, 0.005))
            if time.monotonic_ns() - target > period_ns:
                late += 1
            now = time.time_ns()
            if k % 3 == 0:
                ranges = (ROOM_R + 0.01 * rng.standard_normal(N_BEAMS)).astype(np.float32)
                scan = Scan(ranges, -math.pi, inc, 0.15, 12.0, now, "laser", scan_time=0.1)
                if w_odom is not None:
                    x = 0.5 * k / 30.0      # straight on at 0.5 m/s
                    odom = Transform.from_rpy((x, 0.0, 0.0), (0, 0, 0), "odom", "base_link")
                    w_odom.publish(m.transforms_to_tfmsg([odom], now))
                w_scan.publish(m.scan_to_msg(scan))
                minute = (now - t_start_ns) // 60_000_000_000
                sent[minute] = sent.get(minute, 0) + 1
            stamp = time.time_ns()
            w_depth.publish(m.depth_to_msg(DepthFrame(img, "16UC1", stamp, cam.frame)))
            w_info.publish(m.camera_to_msg(cam, stamp))
            if time.monotonic() >= next_rss:
                kb = _rss_kb(node.pid)
                if kb is not None:
                    rss.append(((time.time_ns() - t_start_ns) * 1e-9, kb))
                next_rss += RSS_PERIOD_S
        time.sleep(2.0)
        kb = _rss_kb(node.pid)
        if kb is not None:
            rss.append(((time.time_ns() - t_start_ns) * 1e-9, kb))
        stop.set()
        res = results.get(timeout=60)
        sub.join(10)
    finally:
        stop_all(stop, g, node, node_log, sub, node_wait_s=15)
    return _summarise(args, sent, rss, res, late, (tmp / "node.log").read_text())


def _summarise(args, sent, rss, res, late, node_log) -> dict:
    minutes = []
    prev_received = 0
    for minute in sorted(sent):
        e2e, proc = res["e2e"].get(minute, []), res["proc"].get(minute, [])
        in_minute = [kb for t, kb in rss if minute * 60 <= t < (minute + 1) * 60]
        received = res["received"].get(minute, prev_received)
        minutes.append({
            "minute": int(minute) + 1,
            "scans_sent": sent[minute],
            "node_received": received - prev_received,
            "adapted_received": len(e2e),
            "rss_mb": (max(in_minute) / 1024) if in_minute else None,
            "proc_p50_ms": percentiles(proc).get("p50"),
            "proc_p99_ms": percentiles(proc).get("p99"),
            "e2e_p99_ms": percentiles(e2e).get("p99"),
        })
        prev_received = received
    after = [kb for t, kb in rss if t >= args.warmup_min * 60]
    all_proc = [x for k, v in res["proc"].items() for x in v if k >= args.warmup_min]
    all_e2e = [x for k, v in res["e2e"].items() for x in v if k >= args.warmup_min]
    n_sent = sum(sent.values())
    n_adapted = sum(len(v) for v in res["e2e"].values())
    return {
        "minutes_run": args.minutes,
        "warmup_min": args.warmup_min,
        "scans_sent": n_sent,
        "node_received": max(res["received"].values(), default=0),
        "adapted_received": n_adapted,
        "dropped_scans": n_sent - n_adapted,
        "dropped_before_node": n_sent - max(res["received"].values(), default=0),
        "rss_after_warmup_mb": after[0] / 1024 if after else None,
        "rss_end_mb": after[-1] / 1024 if after else None,
        "rss_growth_mb": (after[-1] - after[0]) / 1024 if after else None,
        "rss_max_excursion_mb": (max(after) - after[0]) / 1024 if after else None,
        "proc_ms": percentiles(all_proc),
        "e2e_ms": percentiles(all_e2e),
        "publisher_late_ticks": late,
        "per_minute": minutes,
        "node_log_tail": node_log.splitlines()[-2:],
        "load_start": args.load_start,
        "load_end": os.getloadavg(),
    }


def _table(r: dict) -> str:
    rows = ["| minute | scans sent | node received | /scan_adapted | node RSS (MB) | "
            "proc p50 (ms) | proc p99 (ms) | e2e p99 (ms) |", "|---|---|---|---|---|---|---|---|"]

    def f(x, fmt=".2f"):
        return "-" if x is None else format(x, fmt)

    for mrow in r["per_minute"]:
        rows.append(f"| {mrow['minute']} | {mrow['scans_sent']} | {mrow['node_received']} | "
                    f"{mrow['adapted_received']} | {f(mrow['rss_mb'], '.1f')} | "
                    f"{f(mrow['proc_p50_ms'])} | {f(mrow['proc_p99_ms'])} | "
                    f"{f(mrow['e2e_p99_ms'])} |")
    return "\n".join(rows)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--minutes", type=float, default=30.0)
    ap.add_argument("--warmup-min", type=float, default=2.0)
    ap.add_argument("--domain", type=int, default=173)
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--session-map", action="store_true",
                    help="the node keeps the session map; the robot drives straight on")
    args = ap.parse_args()
    args.load_start = os.getloadavg()
    r = run(args)
    print(_table(r))
    keys = ("scans_sent", "node_received", "adapted_received", "dropped_scans",
            "dropped_before_node", "rss_after_warmup_mb", "rss_end_mb", "rss_growth_mb",
            "rss_max_excursion_mb", "proc_ms", "e2e_ms", "publisher_late_ticks", "load_start",
            "load_end")
    print(json.dumps({k: r[k] for k in keys}, indent=1))
    if args.json is not None:
        args.json.write_text(json.dumps(r, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
