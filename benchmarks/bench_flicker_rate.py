"""The map-less detectors' false alarms on clean simulated runs at the shipping sensor's rate and
resolution (RPLidar A2M12: 10 Hz, 1800 beams, 0.2 deg) and at a slower, coarser one (4 Hz, 720
beams, 0.5 deg, otherwise the A2M12's optics and noise), with the shipping profile.

The flicker detector's window (1 s) and its pooling of one neighbouring beam either side assume
the first sensor; this measures what they do on the second, where a second of scans is 4 views
and a beam covers 2.5x the bearing. The slower sensor is the A2M12 preset with its rate and beam
count changed, registered for this process only (the simulator's presets are the drivers' real
configurations; no shipped driver publishes this one).

    .venv/bin/python benchmarks/bench_flicker_rate.py [--duration-s 30] [--trials 1]
"""

from __future__ import annotations

import argparse
import math
import os
from dataclasses import replace

import numpy as np

from sentinel_slam.paper.analysis.mapless import (
    MAPLESS,
    mapless_params,
    run_contexts,
    run_detectors,
)
from sentinel_slam.params import get_profile
from sentinel_slam.sim import lidar, simulate_run
from sentinel_slam.sim.world import builtin_world

SLOW = "a2m12_at_4hz_720"


def _register_slow(n: int = 720, rate_hz: float = 4.0) -> None:
    base = lidar.LIDAR_PRESETS["rplidar_a2m12"]
    inc = 2 * math.pi / n
    lidar.LIDAR_PRESETS[SLOW] = replace(
        base, name=SLOW, n_beams=n, angle_min=-math.pi, angle_max=-math.pi + (n - 1) * inc,
        angle_increment=inc, rate_hz=rate_hz,
        source="the A2M12 preset at 4 Hz with 720 beams (0.5 deg): a benchmark's variant")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration-s", type=float, default=30.0)
    ap.add_argument("--trials", type=int, default=1)
    a = ap.parse_args()
    _register_slow()
    p = mapless_params(get_profile("deployment"))
    print(f"load before: {os.getloadavg()[0]:.2f} (1 min), cores {os.cpu_count()}\n")
    print("| sensor | world | scans | " + " | ".join(MAPLESS) + " | union |")
    print("|---|---|---|" + "---|" * (len(MAPLESS) + 1))
    for preset in ("rplidar_a2m12", SLOW):
        for world in ("arena", "office"):
            shares = []
            n_scans = 0
            for t in range(a.trials):
                w = (builtin_world(world, "clean").with_duration(a.duration_s)
                     .with_sensors(depth_enabled=False, lidar_preset=preset))
                ctxs = list(run_contexts(simulate_run(w, t, 0), p))
                flags, _, _ = run_detectors(ctxs, p)
                valid = np.vstack([c.valid for c in ctxs])
                union = np.zeros_like(valid)
                for f in flags.values():
                    union |= f
                nv = int(valid.sum())
                shares.append([(flags[k] & valid).sum() / nv for k in MAPLESS]
                              + [(union & valid).sum() / nv])
                n_scans += len(ctxs)
            mean = np.mean(shares, axis=0)
            print(f"| {preset} | {world} clean | {n_scans} | "
                  + " | ".join(f"{100 * s:.2f} %" for s in mean) + " |")
    print(f"\nload after: {os.getloadavg()[0]:.2f} (1 min)")


if __name__ == "__main__":
    main()
