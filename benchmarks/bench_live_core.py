"""The live node's per-scan path in process: NodeCore fed what `bench_live.py`'s node receives.

The same inputs as `bench_live.py` (an 1800-beam scan of a round room at 10 Hz with /tf,
848x480 16UC1 depth and CameraInfo at 30 fps, /tf_static once), handed to one
:class:`~sentinel_slam.apps.live.NodeCore` as CDR payloads, with no DDS and no other process:
what the node itself spends per scan, apart from the transport and the waiting for a core
that a loaded machine adds to `bench_live.py`'s figures.

Measured per scan, after `--warmup` scans, on the compiled kernels (loaded before the first):

- ``proc``: the node's own processing time (its ``proc_us`` diagnostic: from taking the scan's
  payload to writing its /scan_adapted), wall clock; for a scan that waits for the odometry
  after its sweep (``deskew.max_wait_s``), from taking the /tf that released it, the wait
  itself in ``wait`` (here until the next /tf, with the depth frames handled before it);
- ``cpu``: the thread CPU time of handling the scan's payload and the /tf before it (all its
  outputs included: a waiting scan is scored when the next /tf is handled), which waiting
  for a core on a loaded machine does not inflate;
- ``depth``, ``tf``: CPU time of handling one depth frame with its CameraInfo, one /tf;
- with ``--split``, where the scan's CPU time goes (medians per scan): each detector, R_geo,
  the engine's own remainder, the outputs (`_emit`: the payloads, the findings), and the
  node's remainder (decoding, bookkeeping). The split wraps those calls in timers (a few us
  of its own).

    .venv/bin/python benchmarks/bench_live_core.py [--profile deployment] [--scans 300]
    .venv/bin/python benchmarks/bench_live_core.py --map [--floor-m 30]   # the map detector
    .venv/bin/python benchmarks/bench_live_core.py --split --json out.json

With ``--map`` the node runs the paper profile with the map detector (`sentinel live --map
/map`): the map is handed over and prepared before the first scan, and /tf carries map ->
odom -> base_link as in `bench_live.py --map`.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

import bench_live as B  # the live benchmark's scene, messages and map
from sentinel_slam.apps import live as live_mod
from sentinel_slam.core import engine as engine_mod
from sentinel_slam.core import geometric, warmup
from sentinel_slam.params import get_profile
from sentinel_slam.ros import messages as m
from sentinel_slam.transport.dds_codec import encode
from sentinel_slam.types import DepthFrame, Scan

_cpu = time.thread_time_ns


class Split:
    """CPU time of named calls, per scan (timers wrapped around methods)."""

    def __init__(self) -> None:
        self.ns: dict[str, int] = defaultdict(int)
        self.per_scan: dict[str, list[int]] = defaultdict(list)

    def wrap(self, owner: object, attr: str, label: str) -> None:
        fn = getattr(owner, attr)
        ns = self.ns

        def timed(*a, **k):
            t = _cpu()
            try:
                return fn(*a, **k)
            finally:
                ns[label] += _cpu() - t

        setattr(owner, attr, timed)

    def close_scan(self) -> None:
        for k, v in self.ns.items():
            self.per_scan[k].append(v)
        self.ns.clear()


def install_split(split: Split) -> None:
    split.wrap(live_mod.NodeCore, "_emit", "outputs")
    split.wrap(engine_mod.Engine, "feed_scan", "engine")
    split.wrap(geometric.GeometricScorer, "score", "r_geo")
    build = engine_mod.build_detectors

    def build_timed(params):
        dets = build(params)
        for d in dets:
            split.wrap(d, "score", f"detector {d.name}")
        return dets

    engine_mod.build_detectors = build_timed


def run(args: argparse.Namespace, split: Split | None) -> dict:
    backend = warmup.warm()
    if args.map:
        from sentinel_slam.ros.maps import grid_to_msg

        params = get_profile("paper")
        core = live_mod.NodeCore(params, lambda k, p: None, log=lambda _: None,
                                 map_topic="/map", background_maps=False)
        core.handle("map", bytes(encode(grid_to_msg(B.floor_map(args.floor_m), 1))))
    else:
        params = get_profile(args.profile)
        if args.max_wait_s is not None:
            params = params.with_values({"deskew.max_wait_s": args.max_wait_s})
        core = live_mod.NodeCore(params, lambda k, p: None, log=lambda _: None)
    cam = B.camera(args.width, args.height)
    img = B.depth_image(cam)
    core.handle("tf_static", bytes(encode(B.static_tf())))
    ranges = np.full(B.N_BEAMS, B.ROOM_R, np.float32)
    inc = 2 * math.pi / B.N_BEAMS
    period_ns = round(1e9 / 30)
    t0 = time.time_ns()
    cpu, depth, tf = [], [], []
    for k in range(3 * (args.scans + args.warmup)):
        now = t0 + k * period_ns
        if k % 3 == 0:
            tf_payload = bytes(encode(B.map_tf(now)))
            scan_payload = bytes(encode(m.scan_to_msg(
                Scan(ranges, -math.pi, inc, 0.15, 12.0, now, "laser", scan_time=0.1))))
            c = _cpu()
            core.handle("tf", tf_payload)
            c1 = _cpu()
            if split is not None:
                split.ns.clear()
            core.handle("scan", scan_payload)
            c2 = _cpu()
            if split is not None:
                split.ns["scan"] = c2 - c1
                split.close_scan()
            tf.append(c1 - c)
            # a scan that waits for the odometry after its sweep is scored when the next /tf
            # is handled: the pair's CPU time counts the scoring wherever it happened
            cpu.append(c2 - c)
        d_payload = bytes(encode(m.depth_to_msg(DepthFrame(img, "16UC1", now, cam.frame))))
        i_payload = bytes(encode(m.camera_to_msg(cam, now)))
        c = _cpu()
        core.handle("depth", d_payload)
        core.handle("camera_info", i_payload)
        depth.append(_cpu() - c)
    w = args.warmup
    proc = list(core.stats.proc_ns)[-args.scans:]
    v = core.last_verdict
    out = {
        "profile": "paper + map" if args.map else args.profile, "backend": backend,
        "scans": args.scans,
        "proc_ms": B.percentiles([x / 1e6 for x in proc]),
        "wait_ms": B.percentiles([x / 1e6 for x in list(core.stats.wait_ns)[-args.scans:]]),
        "cpu_ms": B.percentiles([x / 1e6 for x in cpu[w:]]),
        "depth_cpu_ms": B.percentiles([x / 1e6 for x in depth[3 * w:]]),
        "tf_cpu_ms": B.percentiles([x / 1e6 for x in tf[w:]]),
        "last_verdict": {"gate": v.gate.value, "r": v.r, "r_cross": v.r_cross,
                         "n_masked": v.n_masked,
                         "detectors": sorted(v.detection) if v.detection else []},
    }
    if split is not None:
        # medians (robust to a loaded machine's outliers; they need not add up exactly)
        mean = {k: float(np.median(x[w:])) / 1e3 for k, x in split.per_scan.items()}
        dets = sum(x for k, x in mean.items() if k.startswith("detector "))
        mean["engine (own, beside the detectors and R_geo)"] = (
            mean.get("engine", 0.0) - dets - mean.get("r_geo", 0.0))
        mean["node (decoding, bookkeeping)"] = (
            mean["scan"] - mean.get("engine", 0.0) - mean.get("outputs", 0.0))
        out["split_cpu_us_median"] = {k: round(x, 1) for k, x in
                                    sorted(mean.items(), key=lambda kv: -kv[1])}
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--profile", default="deployment", help="the node's parameter profile")
    ap.add_argument("--map", action="store_true",
                    help="the paper profile with the map detector (a latched map topic)")
    ap.add_argument("--floor-m", type=float, default=30.0)
    ap.add_argument("--scans", type=int, default=300)
    ap.add_argument("--warmup", type=int, default=B.WARMUP_SCANS)
    ap.add_argument("--width", type=int, default=848)
    ap.add_argument("--height", type=int, default=480)
    ap.add_argument("--split", action="store_true", help="where the scan's CPU time goes")
    ap.add_argument("--max-wait-s", type=float, default=None,
                    help="deskew.max_wait_s for the node (0: score each scan as it comes)")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    split = None
    if args.split:
        split = Split()
        install_split(split)
    load0 = os.getloadavg()
    res = run(args, split)
    res |= {"loadavg_start": load0, "loadavg_end": os.getloadavg(),
            "python": sys.version.split()[0]}
    print(json.dumps(res, indent=2))
    if args.json:
        args.json.write_text(json.dumps(res, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
