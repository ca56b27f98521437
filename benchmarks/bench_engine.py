"""Throughput of the SENTINEL core on an RPLidar A2M12 + RealSense D435i configuration.

Sensors (values from the drivers' sources and the datasheets):
- RPLidar A2M12 through sllidar_ros2 with angle compensation: 1800 beams, angle_min -pi,
  angle_increment 2 pi / 1800, range 0.15-12 m (rplidar_ros's range_min; sllidar_ros2 publishes
  0.05, which changes nothing in the cost), 10 Hz, no return = +inf.
- D435i depth 848x480 16UC1 millimetres at 30 Hz, fx = fy = 425 px, principal point at the
  centre; mounted 0.10 m ahead of and 0.05 m above the laser, looking along laser +x.

Scene: a 6 m x 4 m box room (floor 0.25 m below the laser, ceiling 2.4 m above), robot off
centre, 1 cm range noise, 3 % LiDAR dropouts, 2 % invalid depth pixels. Several poses are
pre-rendered and cycled so caches of the *data* cannot help (the per-geometry cache of beam
directions is meant to help: the geometry is fixed per sensor).

Measured in one run: per-call cost and calls/s of R_geo, R_cross and the full engine (scans at
10 Hz and depth at 30 Hz fed in time order, R_cross rate-limited to 5 Hz), on the compiled
kernels and on the numpy path (``kernels.use``), next to the plain per-beam loop references from
tests/core/reference.py. Every repeat times all of them back to back, so the ratios are taken
under the same machine load. Timings are the median (and best) over repeats.

    .venv/bin/python benchmarks/bench_engine.py [--quick]
"""

from __future__ import annotations

import argparse
import importlib.util
import math
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from sentinel_slam.core import Engine, kernels, score_batch, score_geometric
from sentinel_slam.core.cross_modal import CrossModalScorer
from sentinel_slam.params import Params
from sentinel_slam.types import CameraModel, DepthFrame, Scan, Transform

N_BEAMS = 1800
RANGE_MIN, RANGE_MAX = 0.15, 12.0
W, H, F = 848, 480, 425.0
ROOM_X, ROOM_Y = (0.0, 6.0), (0.0, 4.0)
FLOOR_Z, CEIL_Z = -0.25, 2.4  # relative to the laser plane
CAM_IN_LASER = np.array([0.10, 0.0, 0.05])
R_OPT_FROM_LASER = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])

# per call, seconds: R_geo <= 3 us per 1800-beam scan, the engine <= 20 us per scan and at
# least 200x its loop reference
TARGETS = {"r_geo": 3e-6, "engine": 20e-6}
ENGINE_SPEEDUP = 200


def _load_reference():
    path = Path(__file__).resolve().parents[1] / "tests" / "core" / "reference.py"
    spec = importlib.util.spec_from_file_location("core_reference", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _box_hit(ox, oy, oz, dx, dy, dz):
    """Distance along unit rays (arrays) from origin (ox, oy, oz) to the room's inner faces."""
    with np.errstate(divide="ignore", invalid="ignore"):
        tx = np.where(dx > 0, (ROOM_X[1] - ox) / dx, (ROOM_X[0] - ox) / dx)
        ty = np.where(dy > 0, (ROOM_Y[1] - oy) / dy, (ROOM_Y[0] - oy) / dy)
        tz = np.where(dz > 0, (CEIL_Z - oz) / dz, (FLOOR_Z - oz) / dz)
    t = np.stack([tx, ty, tz])
    t[~np.isfinite(t) | (t <= 0)] = np.inf
    return t.min(axis=0)


def make_scene(n_poses, rng):
    """Pre-rendered (scan, depth frame) pairs for `n_poses` robot poses in the room."""
    amin, inc = -math.pi, 2 * math.pi / N_BEAMS
    theta = amin + np.arange(N_BEAMS) * inc
    u, v = np.meshgrid(np.arange(W), np.arange(H))
    ray_opt = np.stack([(u - (W - 1) / 2) / F, (v - (H - 1) / 2) / F, np.ones_like(u, float)])
    out = []
    for k in range(n_poses):
        x0, y0, yaw = 1.5 + 0.4 * k % 3, 1.2 + 0.3 * (k % 5), 0.3 * k
        c, s = math.cos(yaw), math.sin(yaw)
        # LiDAR (plane z = 0)
        d = _box_hit(x0, y0, 0.0, np.cos(theta + yaw), np.sin(theta + yaw), np.zeros(N_BEAMS))
        r = (d + rng.normal(0, 0.01, N_BEAMS)).astype(np.float32)
        r[rng.random(N_BEAMS) < 0.03] = np.inf
        scan = Scan(ranges=r, angle_min=amin, angle_increment=inc, range_min=RANGE_MIN,
                    range_max=RANGE_MAX, stamp_ns=0, scan_time=0.1)
        # depth: optical-frame pixel rays -> laser frame -> room frame
        ray_l = R_OPT_FROM_LASER.T @ ray_opt.reshape(3, -1)
        norm = np.linalg.norm(ray_l, axis=0)
        dxr, dyr = c * ray_l[0] - s * ray_l[1], s * ray_l[0] + c * ray_l[1]
        cx_w = x0 + c * CAM_IN_LASER[0] - s * CAM_IN_LASER[1]
        cy_w = y0 + s * CAM_IN_LASER[0] + c * CAM_IN_LASER[1]
        t = _box_hit(cx_w, cy_w, CAM_IN_LASER[2], dxr / norm, dyr / norm, ray_l[2] / norm)
        z = (t / norm).reshape(H, W)  # optical-axis depth
        mm = np.clip(np.round(z * 1000 + rng.normal(0, 3, z.shape)), 0, 65535).astype(np.uint16)
        mm[rng.random(mm.shape) < 0.02] = 0
        out.append((scan, DepthFrame(image=mm, encoding="16UC1", stamp_ns=0)))
    return out


def sensors():
    k = np.array([[F, 0, (W - 1) / 2], [0, F, (H - 1) / 2], [0, 0, 1]])
    cam = CameraModel(k=k, width=W, height=H)
    m = np.eye(4)
    m[:3, :3] = R_OPT_FROM_LASER
    m[:3, 3] = -R_OPT_FROM_LASER @ CAM_IN_LASER
    return cam, Transform(m, "camera_depth_optical_frame", "laser")


# The machine is shared: thread CPU time does not count the time this thread waits for a core
# (equal to wall time on an idle machine for this single-threaded work). --clock wall for wall.
CLOCK = {"cpu": time.thread_time, "wall": time.perf_counter}
_clock = CLOCK["cpu"]


def per_call(fn, calls):
    t0 = _clock()
    fn(calls)
    return (_clock() - t0) / calls


def summary(times):
    return statistics.median(times), min(times)

def engine_events(scene, seconds):
    """Time-ordered (kind, value) events: scans at 10 Hz, depth frames at 30 Hz."""
    events = []
    for i in range(round(seconds * 10)):
        scan, _ = scene[i % len(scene)]
        events.append((i * 100_000_000, 1, scan, i))
    for j in range(round(seconds * 30)):
        _, depth = scene[(j // 3) % len(scene)]
        events.append((round(j * 1e9 / 30) + 5_000_000, 0, depth, j))
    events.sort(key=lambda e: (e[0], e[1]))
    out = []
    for t, kind, value, _ in events:
        if kind == 1:
            out.append(("scan", Scan(ranges=value.ranges, angle_min=value.angle_min,
                                     angle_increment=value.angle_increment,
                                     range_min=value.range_min, range_max=value.range_max,
                                     stamp_ns=t, scan_time=0.1)))
        else:
            out.append(("depth", DepthFrame(image=value.image, encoding="16UC1", stamp_ns=t)))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats (smoke run)")
    ap.add_argument("--clock", choices=tuple(CLOCK), default="cpu",
                    help="thread CPU time (default; robust on a shared machine) or wall time")
    args = ap.parse_args(argv)
    global _clock  # noqa: PLW0603 (a benchmark script's one setting)
    _clock = CLOCK[args.clock]
    reps = 3 if args.quick else 7
    load_before = os.getloadavg()
    ref = _load_reference()
    rng = np.random.default_rng(0)
    scene = make_scene(12, rng)
    cam, ext = sensors()
    params = Params()
    g = params.geometric

    scans = [s for s, _ in scene]
    valids = [score_geometric(s, g)[1] for s in scans]
    scorer = CrossModalScorer(params.cross_modal, cam, ext)
    sample = scorer.score(scans[0], valids[0], scene[0][1])
    print(f"scene check: R_geo {score_geometric(scans[0], g)[0].r_geo:.3f}, R_cross "
          f"{sample.r_cross:.3f} ({sample.n_agree}/{sample.n_compare} beams agree)")

    def geo(calls):
        for i in range(calls):
            score_geometric(scans[i % len(scans)], g)

    def cross(calls):
        for i in range(calls):
            j = i % len(scene)
            scorer.score(scans[j], valids[j], scene[j][1])

    def geo_loop(calls):
        for i in range(calls):
            s = scans[i % len(scans)]
            ref.geometric_loop(s.ranges, s.range_min, s.range_max, g.alpha, g.var_max)

    kl, ml = cam.k.tolist(), ext.matrix.tolist()

    def cross_loop(calls):
        for i in range(calls):
            j = i % len(scene)
            s = scans[j]
            ref.cross_loop(s.ranges, s.angle_min, s.angle_increment, valids[j], kl, W, H, ml,
                           scene[j][1].image, "16UC1")

    events = engine_events(scene, 60.0)
    n_scans = sum(1 for k, _ in events if k == "scan")
    counters = {}

    def engine(calls):
        for _ in range(calls):
            eng = Engine(params, cam, ext)
            for kind, value in events:
                if kind == "scan":
                    eng.feed_scan(value)
                else:
                    eng.feed_depth(value)
            counters.update(eng.counters.as_dict())

    batch_ranges = np.stack([s.ranges for s in scans] * 50)

    def batch(calls):
        for _ in range(calls):
            score_batch(batch_ranges, params, range_min=RANGE_MIN, range_max=RANGE_MAX)

    # Each repeat times every stage and its loop reference back to back, so a speed-up is a
    # ratio of two timings taken under the same machine load.
    stages = (("geo", geo, 2000), ("cross", cross, 300), ("engine", engine, 1),
              ("batch", batch, 1))
    per = {"geo": 1, "cross": 1, "engine": n_scans, "batch": batch_ranges.shape[0]}
    t = {f"{k}{sfx}": [] for k, _, _ in stages for sfx in ("", "_np")}
    t.update(geo_loop=[], cross_loop=[])
    with kernels.use("numpy"):
        engine(1)  # warm the numpy path's caches as the compiled one's
    for _ in range(reps):
        for key, fn, calls in stages:
            t[key].append(per_call(fn, calls) / per[key])
            with kernels.use("numpy"):
                t[key + "_np"].append(per_call(fn, calls) / per[key])
        t["geo_loop"].append(per_call(geo_loop, 10))
        t["cross_loop"].append(per_call(cross_loop, 3))
    used_per_scan = counters["depth_used"] / counters["scans"]
    # naive engine: loop R_geo per scan + loop R_cross per used frame (the gate is the same code)
    t["engine_loop"] = [g + used_per_scan * c for g, c in zip(t["geo_loop"], t["cross_loop"],
                                                              strict=True)]
    t["batch_loop"] = t["geo_loop"]

    def ratio(slow, fast):
        return statistics.median(a / b for a, b in zip(t[slow], t[fast], strict=True))

    rows = [
        ("R_geo (score_geometric)", "geo"),
        ("R_cross (CrossModalScorer.score)", "cross"),
        ("full engine (10 Hz scan + 30 Hz depth, R_cross at 5 Hz)", "engine"),
        ("score_batch, LiDAR-only (per scan)", "batch"),
    ]
    load_after = os.getloadavg()
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs "
          f"visible, Python {sys.version.split()[0]}, numpy {np.__version__}, kernels "
          f"{kernels.backend()}, {reps} repeats, clock {args.clock}")
    print("load average (1, 5, 15 min) before: {:.2f} {:.2f} {:.2f}, after: {:.2f} {:.2f} "
          "{:.2f}".format(*load_before, *load_after))
    print(f"engine run: {n_scans} scans, {counters['depth_frames']} depth frames, "
          f"{counters['depth_used']} used for R_cross ({used_per_scan:.2f} per scan)")
    print(f"targets: R_geo <= {TARGETS['r_geo'] * 1e6:.0f} us, engine <= "
          f"{TARGETS['engine'] * 1e6:.0f} us per scan and >= {ENGINE_SPEEDUP}x its loop "
          "reference")
    print()
    print("| stage | compiled, median (best) | numpy path, median (best) | loop reference, "
          "median | compiled vs numpy | compiled vs loop | target met |")
    print("|---|---|---|---|---|---|---|")
    ok = True
    for name, key in rows:
        t_med, t_best = summary(t[key])
        n_med, n_best = summary(t[key + "_np"])
        speedup = ratio(key + "_loop", key)
        met = "-"
        target = TARGETS.get("r_geo" if key == "geo" else key)
        if target is not None:
            good = t_best <= target
            if key == "engine":
                good = good and speedup >= ENGINE_SPEEDUP
            ok &= good
            met = "yes" if good else "NO"
        print(f"| {name} | {t_med * 1e6:,.1f} ({t_best * 1e6:,.1f}) us | {n_med * 1e6:,.1f} "
              f"({n_best * 1e6:,.1f}) us | {statistics.median(t[key + '_loop']) * 1e3:,.2f} ms "
              f"| {ratio(key + '_np', key):,.1f}x | {speedup:,.0f}x | {met} |")
    return 0 if ok else 1

if __name__ == "__main__":
    sys.exit(main())
