"""Detection power and cost of the in-scan detectors.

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
from dataclasses import replace
from pathlib import Path

import numpy as np

from sentinel_slam.core import Engine, kernels, score_geometric
from sentinel_slam.core.detectors.sector import score_sectors
from sentinel_slam.core.map_consistency import (
    LaserMotion,
    MapConsistency,
    SegmentMap,
    cast_rays,
)
from sentinel_slam.params import BEAM_SUITE, Params
from sentinel_slam.types import Pose2D

CONDITIONS = ("clean", "glass", "mirror", "shining", "mixed")
TARGET_S = 100e-6  # every detector including the map, per 1800-beam scan (>= 1000x 10 Hz)


def _bench_engine():
    path = Path(__file__).resolve().parent / "bench_engine.py"
    spec = importlib.util.spec_from_file_location("bench_engine", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def scene_poses(n):
    """The laser poses bench_engine.make_scene renders (its formula, repeated here)."""
    return [(1.5 + 0.4 * k % 3, 1.2 + 0.3 * (k % 5), 0.3 * k) for k in range(n)]


# The machine is shared: thread CPU time does not count the time this thread waits for a core
# (equal to wall time on an idle machine for this single-threaded work). --clock wall for wall.
CLOCK = {"cpu": time.thread_time, "wall": time.perf_counter}
_clock = CLOCK["cpu"]


def timed(fn, calls, repeats):
    per = []
    for _ in range(repeats):
        t0 = _clock()
        fn(calls)
        per.append((_clock() - t0) / calls)
    return statistics.median(per), min(per)


def both(fn, calls, repeats):
    """(compiled, numpy path) per-call times, median and best; the two paths alternate inside
    every repeat, so their ratio is taken under the same machine load."""
    fast, slow = [], []
    for _ in range(repeats):
        for out, choice in ((fast, "numba"), (slow, "numpy")):
            with kernels.use(choice):
                t0 = _clock()
                fn(calls)
                out.append((_clock() - t0) / calls)
    return ((statistics.median(fast), min(fast)), (statistics.median(slow), min(slow)),
            statistics.median(b / a for a, b in zip(fast, slow, strict=True)))


def map_checker(det, ref_map, scans, motions):
    """fn(calls): MapConsistency.check on the scans in turn, a fresh matcher per backend (the
    held pose correction belongs to one stream), made once: its set-up (a grid map's
    free-space distances) is the map's, not the scans' (it used to be made, and thrown away,
    on every call: ~0.25 ms per scan of ACES's 200)."""
    matchers = {}
    valids = [score_geometric(s)[1] for s in scans]

    def run(calls):
        mc = matchers.get(kernels.backend())
        if mc is None:
            mc = matchers[kernels.backend()] = MapConsistency(det, ref_map)
        for i in range(calls):
            j = i % len(scans)
            s = scans[j]
            mc.check(s.ranges, valids[j], s.angle_min, s.angle_increment, s.time_increment,
                     (s.range_min, s.range_max), motions[j], s.stamp_ns)
    return run


def round_room_grid(n_poses, n_beams, rng):
    """The round room (120 panels on a 3 m circle) as the 5 cm occupancy grid a mapping run
    makes, and 1800-beam scans of the true walls (1 cm noise, 3 % dropouts) from poses inside,
    the pose estimates 1 cm / 0.5 deg off: a grid whose centre lines are hundreds of
    staircase walls, as real buildings' are."""
    from sentinel_slam.sim import builtin_world
    from sentinel_slam.sim.localisation import rasterised_map
    from sentinel_slam.types import Scan

    world = builtin_world("round_room")
    grid = rasterised_map(world).to_segment_map()
    true_walls = np.array([[*w.p0, *w.p1] for w in world.walls])
    inc = 2 * math.pi / n_beams
    th = -math.pi + np.arange(n_beams) * inc
    scans, motions = [], []
    for k in range(n_poses):
        x, y, yaw = rng.uniform(-1.5, 1.5), rng.uniform(-1.5, 1.5), rng.uniform(-3, 3)
        t, _ = cast_rays(np.cos(th + yaw), np.sin(th + yaw), true_walls - [x, y, x, y])
        r = t + rng.normal(0.0, 0.01, n_beams)
        r[rng.random(n_beams) < 0.03] = np.inf
        scans.append(Scan(ranges=r.astype(np.float32), angle_min=-math.pi,
                          angle_increment=inc, range_min=0.15, range_max=12.0,
                          stamp_ns=k * 100_000_000))
        e = rng.normal(0.0, [0.01, 0.01, math.radians(0.5)])
        motions.append(LaserMotion(x + e[0], y + e[1], yaw + e[2]))
    return grid, scans, motions


def real_building(bag_dir: Path, det):
    """A real recording's map from its first half (`sentinel map --until`), the second half's
    scans at their TF poses: (grid walls, scans, motions, label)."""
    import tempfile

    from sentinel_slam.apps.mapping import build_map, scans_with_poses
    from sentinel_slam.params import get_profile
    from sentinel_slam.ros.bag import BagReader
    from sentinel_slam.ros.maps import load_map_file

    params = get_profile("deployment")
    bag = next(bag_dir.glob("*.mcap"))
    with BagReader(bag) as b:
        items = [(s, p) for s, p in scans_with_poses(b, params) if p is not None]
    mid = sorted(s.stamp_ns for s, _ in items)[len(items) // 2]
    with tempfile.TemporaryDirectory() as tmp:
        path, _ = build_map(bag, tmp, until_ns=mid, params=params)
        grid = load_map_file(path).to_segment_map()
    later = [(s, p) for s, p in items if s.stamp_ns > mid][:200]
    return (grid, [s for s, _ in later], [LaserMotion(*p) for _, p in later],
            f"{bag_dir.name}: {later[0][0].ranges.size} beams")


def cost(reps: int, real: list[Path]) -> tuple[list, dict]:
    be = _bench_engine()
    rng = np.random.default_rng(0)
    scene = be.make_scene(12, rng)
    poses = scene_poses(12)
    cam, ext = be.sensors()
    (x0, x1), (y0, y1) = be.ROOM_X, be.ROOM_Y
    room = SegmentMap([[x0, y0, x1, y0], [x1, y0, x1, y1], [x1, y1, x0, y1], [x0, y1, x0, y0]])
    paper = Params()
    det = paper.with_detectors(*BEAM_SUITE)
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

    motions = [LaserMotion(x + 0.01, y - 0.01, yaw + 0.01) for x, y, yaw in poses]
    stamped = [replace(s, stamp_ns=k * 100_000_000) for k, s in enumerate(scans)]
    round_grid, round_scans, round_motions = round_room_grid(12, be.N_BEAMS, rng)
    stages = [
        ("engine, paper scores (bench_engine's run)", engine(paper, False), 1, n_scans),
        ("engine + sector, per-beam cross, mask (no reference map)", engine(det, False), 1,
         n_scans),
        ("engine + every detector (sector, per-beam cross, map, ghost, mask)",
         engine(det, True), 1, n_scans),
        ("the same + localizability (off in every shipped profile)",
         engine(det.with_values({"detection.localizability.enabled": True}), True), 1, n_scans),
        ("  sector score (score_sectors)", sector, 500, 1),
        ("  map consistency + ghosts (MapConsistency.check, refinement included), box room's "
         "4 walls", map_checker(d, room, stamped, motions), 200, 1),
        (f"  the same, round room's 5 cm occupancy grid ({round_grid.n_segments} centre-line "
         "walls)", map_checker(d, round_grid, round_scans, round_motions), 100, 1),
    ]
    for bag_dir in real:
        g, sc, mo, label = real_building(bag_dir, d)
        stages.append((f"  the same, {label}, map from the first half ({g.n_segments} walls)",
                       map_checker(d, g, sc, mo), len(sc), 1))
    for _, fn, _, _ in stages:       # compile / load kernels, fill caches, on both paths
        for choice in ("numba", "numpy"):
            with kernels.use(choice):
                fn(1)
    rows = []
    for name, fn, calls, per in stages:
        fast, slow, ratio = both(fn, calls, reps)
        rows.append((name, tuple(v / per for v in fast), tuple(v / per for v in slow), ratio))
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
    ap.add_argument("--clock", choices=tuple(CLOCK), default="cpu",
                    help="thread CPU time (default; robust on a shared machine) or wall time")
    ap.add_argument("--real", action="append", default=[], metavar="DIR",
                    help="also time the map test on a real recording (a folder with one MCAP "
                         "bag with /scan and map -> laser TF); repeatable")
    args = ap.parse_args(argv)
    reps = 3 if args.quick else 7
    global _clock  # noqa: PLW0603 (a benchmark script's one setting)
    _clock = CLOCK[args.clock]
    load0 = os.getloadavg()
    rows, info = cost(reps, [Path(p) for p in args.real])
    load1 = os.getloadavg()
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs "
          f"visible, Python {sys.version.split()[0]}, numpy {np.__version__}, {reps} repeats, "
          f"clock {args.clock}, load average (1/5/15 min) {load0[0]:.1f}/{load0[1]:.1f}/"
          f"{load0[2]:.1f} before, {load1[0]:.1f}/{load1[1]:.1f}/{load1[2]:.1f} after")
    print(f"engine run: {info['scans']} scans (10 Hz), {info['depth_used']} depth frames used; "
          f"last scan: map score {info['map_score_last']:.3f} (its 3 % dropped beams), sector "
          f"{info['sector_last']:.3f}. The scene's poses jump between scans (12 unrelated "
          "poses), so the pose refinement starts cold every scan and the held camera view "
          "never fits the next scan: costs are those of a moving robot or worse, the mask "
          "counts of this scene mean nothing")
    print()
    print("| stage | compiled, per scan / call, median (best) | numpy path, median (best) | "
          "numpy / compiled | compiled: x the 10 Hz rate, median (best) |")
    print("|---|---|---|---|---|")
    for name, (med, best), (nmed, nbest), ratio in rows:
        rate = "" if name.startswith("  ") else f"{0.1 / med:,.0f}x ({0.1 / best:,.0f}x)"
        print(f"| {name} | {med * 1e6:,.1f} ({best * 1e6:,.1f}) us | {nmed * 1e6:,.1f} "
              f"({nbest * 1e6:,.1f}) us | {ratio:.1f}x | {rate} |")
    target = rows[2][1][0]
    print(f"\ntarget: every detector including the map <= {TARGET_S * 1e6:.0f} us per scan: "
          + ("met" if target <= TARGET_S else f"NO ({target * 1e6:,.0f} us)"))
    grid = next(row[1][0] for row in rows if "5 cm occupancy grid" in row[0])
    print(f"target: every map-aware detector (map, ghost: one map test) <= "
          f"{TARGET_S * 1e6:.0f} us per scan on a 5 cm building grid (the round room's): "
          + ("met" if grid <= TARGET_S else f"NO ({grid * 1e6:,.0f} us)"))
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
