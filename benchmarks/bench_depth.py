"""Depth rendering at the paper's 848x480 and one arena run, compiled kernels vs numpy path.

Measured in one process, the two paths alternating in every repeat (so both see the same
machine load), with thread CPU time (the machine is shared; CPU time does not count waiting
for a core). Per condition: one 60 s arena run (600 scans, 300 depth frames at 848x480) on
each path, and whether every depth image and scan is bit-identical between the two.

    .venv/bin/python benchmarks/bench_depth.py [--repeats 3] [--conditions clean,glass]
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time

import numpy as np

from sentinel_slam.core import kernels, warmup
from sentinel_slam.sim import builtin_world, simulate_run

PRESET = "d435i_848x480"
CONDITIONS = ("clean", "glass", "mirror", "shining", "mixed")


def _timed(fn):
    t0 = time.thread_time()
    out = fn()
    return out, time.thread_time() - t0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--conditions", default=",".join(CONDITIONS))
    args = ap.parse_args(argv)
    conds = [c for c in args.conditions.split(",") if c]
    with kernels.use("numba"):
        warmup.warm()
        simulate_run(builtin_world("arena", "clean").with_duration(1.0)
                     .with_sensors(depth_preset=PRESET), 0, 0)  # load every kernel once
    print(f"machine: {platform.machine()}, {os.cpu_count()} CPUs, Python "
          f"{sys.version.split()[0]}, numpy {np.__version__}, load average "
          f"{os.getloadavg()[0]:.1f}, {args.repeats} repeats, thread CPU time")
    print()
    print("| condition | run CPU s, compiled (median / best) | run CPU s, numpy path | "
          "numpy / compiled | depth images and scans identical |")
    print("|---|---|---|---|---|")
    for c in conds:
        world = builtin_world("arena", c).with_sensors(depth_preset=PRESET)
        t = {"numba": [], "numpy": []}
        runs = {}
        for _ in range(args.repeats):
            for b in ("numba", "numpy"):
                with kernels.use(b):
                    runs[b], dt = _timed(lambda w=world: simulate_run(w, 0, 0))
                t[b].append(dt)
        a, b = runs["numba"], runs["numpy"]
        same = (len(a.depth_frames) == len(b.depth_frames)
                and all(np.array_equal(x.image, y.image)
                        for x, y in zip(a.depth_frames, b.depth_frames, strict=True))
                and all(np.array_equal(x.ranges, y.ranges, equal_nan=True)
                        for x, y in zip(a.scans, b.scans, strict=True)))
        ratio = statistics.median(y / x for x, y in zip(t["numba"], t["numpy"], strict=True))
        print(f"| {c} | {statistics.median(t['numba']):.2f} / {min(t['numba']):.2f} | "
              f"{statistics.median(t['numpy']):.2f} / {min(t['numpy']):.2f} | {ratio:.2f}x | "
              f"{'yes' if same else 'NO'} |", flush=True)
    print(f"\nload average after: {os.getloadavg()[0]:.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
