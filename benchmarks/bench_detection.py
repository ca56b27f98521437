"""Detection power and cost of the in-scan detectors (issue 9).

Two parts, each printed as a markdown table for benchmarks/README.md:

1. Cost, on bench_engine.py's scene (RPLidar A2M12 1800 beams at 10 Hz, D435i 848x480 depth at
   30 Hz, a 6 m x 4 m box room, 12 pre-rendered poses cycled): the engine with the paper's
   scores only, and with every detector on (sector score, per-beam cross, map consistency
   against the room's four walls with a pose estimate fed at 50 Hz 2 cm / 1 deg off, ghosts,
   mask), plus each detector's own per-call cost. Median and best of the repeats, as
   bench_engine prints them.
2. Detection power on the simulated paper arena: `--trials` runs of 60 s per condition through
   `analysis.detection.detect_run` (the engine with the detectors on, against the simulator's
   per-beam labels): AUROC per score for "scan has >= 5 % corrupted beams" (each failure
   condition against the clean runs), the mask's per-beam precision / recall (all beams and
   inside the camera's view) and its share of beams removed.

    .venv/bin/python benchmarks/bench_detection.py [--quick] [--trials N] [--jobs J]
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
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from sentinel_slam.core import Engine, score_geometric
from sentinel_slam.core.detectors.sector import score_sectors
from sentinel_slam.core.map_consistency import LaserMotion, MapConsistency, SegmentMap
from sentinel_slam.params import Params
from sentinel_slam.types import Pose2D

CONDITIONS = ("clean", "glass", "mirror", "shining", "mixed")


def _bench_engine():
    path = Path(__file__).resolve().parent / "bench_engine.py"
    spec = importlib.util.spec_from_file_location("bench_engine", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def scene_poses(n):
    """The laser poses bench_engine.make_scene renders (its formula, repeated here)."""
    return [(1.5 + 0.4 * k % 3, 1.2 + 0.3 * (k % 5), 0.3 * k) for k in range(n)]


def timed(fn, calls, repeats):
    per = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn(calls)
        per.append((time.perf_counter() - t0) / calls)
    return statistics.median(per), min(per)


def cost(reps: int) -> tuple[list[tuple[str, tuple[float, float]]], dict]:
    be = _bench_engine()
    rng = np.random.default_rng(0)
    scene = be.make_scene(12, rng)
    poses = scene_poses(12)
    cam, ext = be.sensors()
    (x0, x1), (y0, y1) = be.ROOM_X, be.ROOM_Y
    room = SegmentMap([[x0, y0, x1, y0], [x1, y0, x1, y1], [x1, y1, x0, y1], [x0, y1, x0, y0]])
    paper = Params()
    det = paper.with_values({"detection.enabled": True})
    events = be.engine_events(scene, 60.0)
    err = np.random.default_rng(1)
    # pose estimates at 50 Hz: the rendered pose of the scan in force, 2 cm / 1 deg off
    pose_events = []
    for i in range(60 * 50):
        t = i * 20_000_000
        x, y, yaw = poses[(t // 100_000_000) % len(poses)]
        e = err.normal(0.0, [0.02, 0.02, math.radians(1.0)])
        pose_events.append((t, Pose2D(x + e[0], y + e[1], yaw + e[2], t)))
    stream = []
    pi = 0
    for kind, value in events:
        stamp = value.stamp_ns
        while pi < len(pose_events) and pose_events[pi][0] <= stamp:
            stream.append(("pose", pose_events[pi][1]))
            pi += 1
        stream.append((kind, value))
    n_scans = sum(1 for k, _ in events if k == "scan")
    counters: dict = {}
    last = {}

    def engine(params, with_map):
        def run(calls):
            for _ in range(calls):
                eng = Engine(params, cam, ext)
                if with_map:
                    eng.set_map(room)
                for kind, value in stream:
                    if kind == "scan":
                        last["v"] = eng.feed_scan(value)[-1]
                    elif kind == "depth":
                        eng.feed_depth(value)
                    elif with_map:
                        eng.feed_pose(value)
                counters.update(eng.counters.as_dict())
        return run

    scans = [s for s, _ in scene]
    valids = [score_geometric(s, paper.geometric)[1] for s in scans]
    d = det.detection

    def sector(calls):
        for i in range(calls):
            s = scans[i % len(scans)]
            score_sectors(s.ranges, valids[i % len(scans)], s.angle_increment,
                          (s.range_min, s.range_max), d, det.geometric)

    mc = MapConsistency(d, room)

    def map_check(calls):
        for i in range(calls):
            j = i % len(scans)
            s = scans[j]
            x, y, yaw = poses[j]
            mc.check(s.ranges, valids[j], s.angle_min, s.angle_increment, s.time_increment,
                     (s.range_min, s.range_max), LaserMotion(x + 0.01, y - 0.01, yaw + 0.01),
                     i * 100_000_000)

    t_paper = tuple(t / n_scans for t in timed(engine(paper, False), 1, reps))
    t_nomap = tuple(t / n_scans for t in timed(engine(det, False), 1, reps))
    t_det = tuple(t / n_scans for t in timed(engine(det, True), 1, reps))
    rows = [
        ("engine, paper scores (bench_engine's run)", t_paper),
        ("engine + sector, per-beam cross, mask (no reference map)", t_nomap),
        ("engine + every detector (sector, per-beam cross, map, ghost, mask)", t_det),
        ("  sector score (score_sectors)", timed(sector, 500, reps)),
        ("  map consistency + ghosts (MapConsistency.check, refinement included)",
         timed(map_check, 200, reps)),
    ]
    v = last["v"].detection
    info = {"scans": n_scans, "depth_used": counters.get("depth_used"),
            "map_score_last": v["map"].score, "sector_last": v["sector"].score}
    return rows, info


def _one(args):
    cond, trial, seed = args
    from sentinel_slam.paper.analysis.detection import beam_labels, detect_run
    from sentinel_slam.sim import builtin_world, simulate_run

    t0 = time.perf_counter()
    run = simulate_run(builtin_world("arena", condition=cond), trial=trial, seed=seed)
    t1 = time.perf_counter()
    rd = detect_run(run, Params(), seed=seed)
    t2 = time.perf_counter()
    # the same run without a reference map: only the camera (and the sector) can judge beams
    nomap = detect_run(run, Params(), seed=seed, ref_map=SegmentMap(np.zeros((0, 4))),
                       labels=beam_labels(run))
    return rd, t1 - t0, t2 - t1, len(run.scans), nomap


def power(trials: int, jobs: int, seed: int):
    from sentinel_slam.paper.analysis.detection import summarise

    tasks = [(c, t, seed) for c in CONDITIONS for t in range(trials)]
    if jobs > 1:
        with ProcessPoolExecutor(jobs) as pool:
            out = list(pool.map(_one, tasks))
    else:
        out = [_one(t) for t in tasks]
    doc = summarise([o[0] for o in out])
    nomap = summarise([o[4] for o in out])
    det_s = sum(o[2] for o in out)
    n = sum(o[3] for o in out)
    return doc, nomap, det_s / n


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats, 1 trial")
    ap.add_argument("--trials", type=int, default=3, help="60 s runs per condition (default 3)")
    ap.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-power", action="store_true", help="cost only")
    args = ap.parse_args(argv)
    reps = 3 if args.quick else 7
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs "
          f"visible, Python {sys.version.split()[0]}, numpy {np.__version__}, "
          f"load average {os.getloadavg()[0]:.1f}")
    rows, info = cost(reps)
    print(f"engine run: {info['scans']} scans (10 Hz), {info['depth_used']} depth frames used; "
          f"last scan: map score {info['map_score_last']:.3f} (its 3 % dropped beams), sector "
          f"{info['sector_last']:.3f}. The scene's poses jump between scans (12 unrelated "
          "poses), so the pose refinement starts cold every scan and the held camera view "
          "never fits the next scan: costs are those of a moving robot or worse, the mask "
          "counts of this scene mean nothing")
    print()
    print("| stage | per scan / call, median (best) | scans / calls per s, median (best) | "
          "x the 10 Hz rate, median (best) |")
    print("|---|---|---|---|")
    for name, (med, best) in rows:
        rate = "" if name.startswith("  ") else f"{0.1 / med:,.0f}x ({0.1 / best:,.0f}x)"
        print(f"| {name} | {med * 1e6:,.1f} ({best * 1e6:,.1f}) us | {1 / med:,.0f} "
              f"({1 / best:,.0f}) | {rate} |")
    if args.no_power:
        return 0
    trials = 1 if args.quick else args.trials
    t0 = time.perf_counter()
    doc, nomap, det_per_scan = power(trials, args.jobs, args.seed)
    print()
    print(f"detection power: {trials} x 60 s run(s) per condition, seed {args.seed}, "
          f"{time.perf_counter() - t0:.0f} s wall, detect_run {det_per_scan * 1e3:.2f} ms per "
          "scan (engine + labels)")
    conds = doc["conditions"]
    fail = [c for c in conds if c != "clean"]
    print()
    print("| score | " + " | ".join(fail) + " |")
    print("|---|" + "---|" * len(fail))
    for k in doc["scores"]:
        vals = [conds[c].get("auroc", {}).get(k) for c in fail]
        print(f"| {k} | " + " | ".join("–" if v is None else f"{v:.3f}" for v in vals) + " |")
    print()
    print("tracking (Spearman of -score with the corrupted share, within each condition):")
    print("| score | " + " | ".join(fail) + " |")
    print("|---|" + "---|" * len(fail))
    for k in doc["scores"]:
        vals = [conds[c].get("tracking", {}).get(k) for c in fail]
        print(f"| {k} | " + " | ".join("–" if v is None else f"{v:.2f}" for v in vals) + " |")

    def fm(x):
        return "–" if x is None else f"{x:.3f}"

    for title, d in (("with the reference map", doc), ("without a map (camera only)", nomap)):
        print()
        print(f"mask, {title}:")
        print("| condition | wrong returned beams (all / FOV) | mask precision all / FOV | "
              "mask recall all / FOV | beams removed all / FOV |")
        print("|---|---|---|---|---|")
        for c, cd in d["conditions"].items():
            a, f = cd["beam_pr"]["mask/all"], cd["beam_pr"]["mask/fov"]
            print(f"| {c} | {a['tp'] + a['fn']} / {f['tp'] + f['fn']} | {fm(a['precision'])} "
                  f"/ {fm(f['precision'])} | {fm(a['recall'])} / {fm(f['recall'])} | "
                  f"{100 * cd['mask_removed_share']:.2f} % / "
                  f"{100 * cd['mask_removed_share_fov']:.2f} % |")
    print()
    for name, t in doc["targets"].items():
        print(f"target {name}: {t['target']} -> "
              + (f"P {t['precision']:.3f} R {t['recall']:.3f}" if "recall" in t
                 else f"{t['value']:.4f}") + (" met" if t["met"] else " MISSED"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
