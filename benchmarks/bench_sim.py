"""Cost of one simulated run of the paper's arena: in memory, and written as a bag.

One 60 s run = 600 RPLidar A2M12 scans (1800 beams each, traced through the materials with up to
4 bounces and motion distortion) + depth frames at 5 Hz (2.5D rendering, D435i preset) +
odometry/IMU/EKF, as `simulate_run(builtin_world("arena", condition), trial, seed)` makes it.
Reported per condition: wall time and process CPU time (the CPU time is what the run costs; on a
shared machine wall time also counts other processes), best of `--repeats`, plus the phases
(LiDAR, depth, proprioception) and the bag write (mcap) separately.

    .venv/bin/python benchmarks/bench_sim.py [--quick] [--repeats N] [--paper-resolution]
"""

from __future__ import annotations

import argparse
import os
import platform
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from sentinel_slam.sim import builtin_world, simulate_run, write_bag


def timed(fn, repeats):
    best_wall = best_cpu = float("inf")
    out = None
    for _ in range(repeats):
        w0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        best_wall = min(best_wall, time.perf_counter() - w0)
        best_cpu = min(best_cpu, time.process_time() - c0)
    return out, best_wall, best_cpu


def phases(world, repeats):
    """Split one run's cost: LiDAR only (no depth) vs the full run."""
    no_depth = world.with_sensors(depth_enabled=False)
    _, w_nd, c_nd = timed(lambda: simulate_run(no_depth, 0, 0), repeats)
    return w_nd, c_nd


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="one condition, one repeat")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--paper-resolution", action="store_true",
                    help="also time the D435i at 848x480 (the paper's resolution)")
    args = ap.parse_args()
    repeats = 1 if args.quick else args.repeats
    conds = ["clean"] if args.quick else ["clean", "glass", "mirror", "shining", "mixed"]
    print(f"# bench_sim  python {platform.python_version()}  numpy {np.__version__}  "
          f"cpus {os.cpu_count()}  load {os.getloadavg()[0]:.2f}")
    print("condition  depth            wall_s  cpu_s  (no-depth wall/cpu)  scans frames")
    presets = ["d435i_424x240"] + (["d435i_848x480"] if args.paper_resolution else [])
    last_run = None
    for preset in presets:
        for c in conds:
            w = builtin_world("arena", c).with_sensors(depth_preset=preset)
            run, wall, cpu = timed(lambda w=w: simulate_run(w, 0, 0), repeats)
            w_nd, c_nd = phases(w, repeats)
            print(f"{c:9s}  {preset:15s}  {wall:6.2f}  {cpu:5.2f}  ({w_nd:5.2f} / {c_nd:5.2f})"
                  f"        {len(run.scans)}   {len(run.depth_frames)}")
            last_run = run
    tmp = Path(tempfile.mkdtemp(prefix="bench_sim."))
    try:
        def write():
            out = tmp / f"bag{time.perf_counter_ns()}"
            write_bag(last_run, out, storage="mcap")
            return out
        out, wall, cpu = timed(write, repeats)
        size = sum(p.stat().st_size for p in out.rglob("*")) / 1e6
        print(f"bag write (mcap, {presets[-1]}, {len(list(last_run.events()))} messages, "
              f"{size:.0f} MB): wall {wall:.2f} s, cpu {cpu:.2f} s")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
