"""Throughput of `sentinel batch` (Dask) for 1 and 2 workers next to sequential `sentinel score`.

    .venv/bin/python benchmarks/bench_batch.py [--bags 8] [--duration-s 60] [--depth]
                                               [--cli] [--repeat N] [--workdir DIR] [--keep]

Builds a set of bags (each `--duration-s` of LaserScan at 10 Hz with `--beams` beams; with
`--depth`, plus 848x480 16UC1 depth at 5 Hz, CameraInfo and /tf_static so the cross-modal path
runs), then scores the whole set:

1. sequentially in this process: a loop of `score_bag` (what `sentinel score` calls), adapted
   bag + CSV per bag, no Dask;
2. `run_batch` on a LocalCluster of 1 worker and on one of 2 workers (a fresh output directory
   each time; the cluster start-up is reported apart from the scoring phase);
3. optionally (`--cli`), once, sequentially as subprocesses of the `sentinel score` CLI (adds a
   Python start-up and imports per bag).

The configurations 1 and 2 take turns in each of `--repeat` rounds.

`os.sync()` before each timed run, so one run's dirty pages do not slow the next. The best
(shortest) run of each configuration is reported: on a machine shared with other work, the best
run is the one least disturbed.

Reported: scans/s of each, the 2-worker speed-up over 1 worker, and the engine's overhead per
bag for 1 worker: the scoring phase's wall time not spent inside `score_bag` (measured in the
same run, so the machine's load mostly cancels), split into the worker-side bookkeeping
(fingerprints, CSV statistics, manifest) and the rest (scheduling, serialisation, idle). The
machine's load average is printed before and after: on a shared machine the 2-worker number is
only meaningful when the load is well under 1.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer

from sentinel_slam.apps.fleet.cluster import open_client
from sentinel_slam.apps.fleet.run import run_batch
from sentinel_slam.apps.scoring import score_bag
from sentinel_slam.params import Params
from sentinel_slam.ros.messages import (
    TYPESTORE,
    camera_to_msg,
    depth_to_msg,
    qos_reliable,
    qos_sensor_data,
    qos_transient_local,
    scan_to_msg,
    serialize,
    transforms_to_tfmsg,
)
from sentinel_slam.types import CameraModel, DepthFrame, Scan, Transform


def build_bag(path: Path, duration_s: float, beams: int, depth: bool, seed: int) -> int:
    """One bag: a robot in a 4 m x 3 m room, scans at 10 Hz (a glass-like stretch in the
    middle third of every other bag), optionally depth at 5 Hz. Returns the number of scans."""
    rng = np.random.default_rng(seed)
    n = round(duration_s * 10)
    start = 1_700_000_000 * 10**9 + seed * 10**12
    angles = -math.pi + np.arange(beams) * (2 * math.pi / beams)
    # Ranges to a 4 x 3 m rectangle from its centre.
    with np.errstate(divide="ignore"):
        rx = np.abs(2.0 / np.cos(angles))
        ry = np.abs(1.5 / np.sin(angles))
    room = np.minimum(rx, ry).astype(np.float32)
    cam = CameraModel.from_fov(848, 480, math.radians(87), math.radians(58))
    # Optical frame (z forward, x right, y down) looking along the laser's x axis.
    t_laser_cam = Transform.from_rpy((0.05, 0.0, 0.1), (-math.pi / 2, 0.0, -math.pi / 2),
                                     target="laser", source="camera_depth_optical_frame")
    plugin = StoragePlugin.MCAP
    with Writer(path, version=8, storage_plugin=plugin) as w:
        c_scan = w.add_connection("/scan", "sensor_msgs/msg/LaserScan", typestore=TYPESTORE,
                                  offered_qos_profiles=[qos_sensor_data()])
        if depth:
            c_tf = w.add_connection("/tf_static", "tf2_msgs/msg/TFMessage", typestore=TYPESTORE,
                                    offered_qos_profiles=[qos_transient_local()])
            c_info = w.add_connection("/camera/depth/camera_info", "sensor_msgs/msg/CameraInfo",
                                      typestore=TYPESTORE, offered_qos_profiles=[qos_reliable()])
            c_depth = w.add_connection("/camera/depth/image_rect_raw", "sensor_msgs/msg/Image",
                                       typestore=TYPESTORE,
                                       offered_qos_profiles=[qos_sensor_data()])
            w.write(c_tf, start, serialize(transforms_to_tfmsg([t_laser_cam], start)))
            # A wall 2 m ahead (x = 2 in the laser frame = optical z 1.95 m), in millimetres.
            image = np.full((480, 848), 1950, np.uint16)
        for i in range(n):
            ns = start + i * 100_000_000
            r = room + (0.02 * rng.standard_normal(beams)).astype(np.float32)
            if seed % 2 and n // 3 <= i < 2 * n // 3:
                r[rng.random(beams) < 0.7] = np.inf
            scan = Scan(r, -math.pi, 2 * math.pi / beams, 0.15, 12.0, ns, frame="laser",
                        scan_time=0.1)
            w.write(c_scan, ns, serialize(scan_to_msg(scan)))
            if depth and i % 2 == 0:
                w.write(c_info, ns + 1, serialize(camera_to_msg(cam, ns + 1)))
                frame = DepthFrame(image, "16UC1", ns + 1)
                w.write(c_depth, ns + 1, serialize(depth_to_msg(frame)))
    return n


def load() -> str:
    one, five, fifteen = os.getloadavg()
    return f"{one:.2f} / {five:.2f} / {fifteen:.2f}"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--bags", type=int, default=8)
    ap.add_argument("--duration-s", type=float, default=60.0)
    ap.add_argument("--beams", type=int, default=1800)
    ap.add_argument("--depth", action="store_true", help="add 848x480 depth at 5 Hz")
    ap.add_argument("--cli", action="store_true", help="also time a subprocess CLI loop")
    ap.add_argument("--workdir", type=Path, default=None)
    ap.add_argument("--keep", action="store_true", help="keep the work directory")
    ap.add_argument("--repeat", type=int, default=3,
                    help="repeats; the best (shortest) run of each configuration is reported")
    args = ap.parse_args()

    work = args.workdir or Path(tempfile.mkdtemp(prefix="bench_batch."))
    work.mkdir(parents=True, exist_ok=True)
    bags_dir = work / "bags"
    print(f"load average before (1/5/15 min): {load()}; cpus {os.cpu_count()}")
    try:
        if not bags_dir.exists():
            t = time.perf_counter()
            for i in range(args.bags):
                build_bag(bags_dir / f"run{i:02d}", args.duration_s, args.beams, args.depth, i)
            print(f"built {args.bags} bags in {time.perf_counter() - t:.1f} s")
        bags = sorted(p for p in bags_dir.iterdir() if p.is_dir())
        size_mb = sum(f.stat().st_size for b in bags for f in b.iterdir()) / 1e6
        print(f"{len(bags)} bags of {args.duration_s:.0f} s, {args.beams} beams, "
              f"depth {'848x480 @ 5 Hz' if args.depth else 'none'}; {size_mb:.0f} MB")
        params = Params()
        rows = []

        def loop() -> tuple[float, int]:
            seq = work / "seq"
            shutil.rmtree(seq, ignore_errors=True)
            seq.mkdir()
            os.sync()  # the previous run's dirty pages must not slow this one
            t = time.perf_counter()
            n_scans = 0
            for b in bags:
                res = score_bag(b, seq / b.name, params, csv_path=seq / f"{b.name}.csv")
                n_scans += res.scans
            return time.perf_counter() - t, n_scans

        # The configurations take turns in every repeat, so a slow moment of the shared machine
        # does not fall on one of them only. Both clusters stay up (idle) throughout.
        with contextlib.ExitStack() as stack:
            clients, t_up = {}, {}
            for n in (1, 2):
                t = time.perf_counter()
                clients[n] = stack.enter_context(open_client(workers=n))
                t_up[n] = time.perf_counter() - t
            seq_times: list[float] = []
            runs: dict[int, list] = {1: [], 2: []}
            for rep in range(args.repeat):
                t_loop, scans = loop()
                seq_times.append(t_loop)
                line = [f"  repeat {rep + 1}: loop of score_bag {t_loop:.2f} s"]
                for n in (1, 2):
                    out = work / f"batch{n}"
                    shutil.rmtree(out, ignore_errors=True)
                    os.sync()
                    res = run_batch([str(bags_dir)], out, params, client=clients[n],
                                    progress=False, figures=False)
                    assert res.scored == len(bags), res.failed
                    runs[n].append(res)
                    line.append(f"{n} worker(s) {res.seconds:.2f} s (inside score_bag "
                                f"{res.score_seconds:.2f} s)")
                print("; ".join(line), flush=True)
        for n in (1, 2):
            print(f"  {n} worker(s): cluster start-up + worker warm-up {t_up[n]:.2f} s")
        t_seq = min(seq_times)
        rows.append(("loop of score_bag (in process)", t_seq, scans))
        batch = {n: min(runs[n], key=lambda r: r.seconds) for n in (1, 2)}
        for n in (1, 2):
            rows.append((f"sentinel batch, {n} worker{'s' if n > 1 else ''} (scoring phase)",
                         batch[n].seconds, batch[n].scans))

        # A subprocess loop of the CLI, once (it adds a start-up per bag).
        if args.cli:
            cli = work / "cli"
            shutil.rmtree(cli, ignore_errors=True)
            cli.mkdir()
            exe = Path(sys.executable).with_name("sentinel")
            os.sync()
            t = time.perf_counter()
            for b in bags:
                subprocess.run([str(exe), "score", str(b), "--out", str(cli / b.name), "--csv",
                                str(cli / f"{b.name}.csv"), "--quiet", "--no-progress"],
                               check=True)
            rows.insert(1, ("loop of `sentinel score` (subprocesses, once)",
                            time.perf_counter() - t, scans))

        print()
        med = f", best of {args.repeat}" if args.repeat > 1 else ""
        print(f"| configuration | wall (s{med}) | scans/s |")
        print("|---|---|---|")
        for name, secs, n_scans in rows:
            print(f"| {name} | {secs:.2f} | {n_scans / secs:,.0f} |")
        one, two = batch[1], batch[2]
        print()
        ratios = sorted(a.seconds / b.seconds for a, b in zip(runs[1], runs[2], strict=True))
        print(f"2 workers / 1 worker speed-up: {one.seconds / two.seconds:.2f}x best runs; per "
              f"round median {ratios[(len(ratios) - 1) // 2]:.2f}x (range {ratios[0]:.2f}-"
              f"{ratios[-1]:.2f}x) (target >= 1.7x)")
        # The engine's own cost, measured inside each run (robust to the machine's load): the
        # scoring phase's wall time not spent inside score_bag, per bag; median over the repeats.
        def median(xs: list[float]) -> float:
            return sorted(xs)[(len(xs) - 1) // 2]

        per_bag = median([(r.seconds - r.score_seconds) / len(bags) for r in runs[1]])
        scoring = median([r.score_seconds / len(bags) for r in runs[1]])
        bookkeeping = median([(r.worker_seconds - r.score_seconds) / len(bags) for r in runs[1]])
        print(f"engine overhead per bag, 1 worker (median of {len(runs[1])}): "
              f"{1000 * per_bag:.0f} ms over {1000 * scoring:.0f} ms of scoring = "
              f"{100 * per_bag / scoring:.1f}% (target < 5%); of which worker bookkeeping "
              f"{1000 * bookkeeping:.0f} ms, scheduling / serialisation / idle "
              f"{1000 * (per_bag - bookkeeping):.0f} ms")
        print(f"1 worker vs the in-process loop (best runs): "
              f"{100 * (one.seconds - t_seq) / t_seq:+.1f}%")
        print(f"load average after (1/5/15 min): {load()}")
    finally:
        if not args.keep and args.workdir is None:
            shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
