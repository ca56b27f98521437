"""Cost of the downstream evaluation of one 60 s arena run, stage by stage.

Stages: reference map (one clean run at ground truth, once per evaluation), simulate, engine
(gate verdicts), localise one stream (600 small_gicp registrations), map one stream (Karto
counting grid, ~1M rays), evo metrics. Wall and process CPU time, best of `--repeats`.

    .venv/bin/python benchmarks/bench_evaluate.py [--conditions clean,mirror] [--repeats N]
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

from sentinel_slam.paper.evaluation.localise import ScanToMapLocaliser
from sentinel_slam.paper.evaluation.occupancy import build_counts
from sentinel_slam.paper.evaluation.poses import planar_mount, relative, sample_track
from sentinel_slam.paper.evaluation.reference import build_reference
from sentinel_slam.paper.evaluation.run import EvaluationConfig, load_world, truth_map
from sentinel_slam.paper.evaluation.streams import scan_verdicts
from sentinel_slam.paper.evaluation.trajectory import trajectory_errors
from sentinel_slam.params import get_profile
from sentinel_slam.sim import simulate_run


def timed(fn, repeats):
    best_wall = best_cpu = float("inf")
    out = None
    for _ in range(repeats):
        w0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        best_wall = min(best_wall, time.perf_counter() - w0)
        best_cpu = min(best_cpu, time.process_time() - c0)
    return out, best_wall, best_cpu


def bench_condition(cond, ref, params, cfg, repeats) -> None:
    world = load_world(cfg, cond)
    run, w, c = timed(lambda: simulate_run(world, 0, 0), repeats)
    print(f"{cond:9s}  simulate     {w:6.2f}  {c:5.2f}  {len(run.scans)} scans")
    _, w, c = timed(lambda: scan_verdicts(run, params), repeats)
    print(f"{cond:9s}  engine       {w:6.2f}  {c:5.2f}")
    st = np.array([s.stamp_ns for s in run.scans], dtype=np.int64)
    e = run.odometry_filtered
    o0 = sample_track(e.stamp_ns, e.x, e.y, e.yaw, st)
    o1 = sample_track(e.stamp_ns, e.x, e.y, e.yaw, st + 100_000_000)
    mount = planar_mount(run.tf_static[0])
    truth = np.array([(p.x, p.y, p.yaw) for p in run.scan_poses])
    ranges = [s.ranges for s in run.scans]
    loc = ScanToMapLocaliser(ref)
    res, w, c = timed(lambda: loc.run(run.scans, ranges, o0, o1, mount, truth[0]),
                      repeats)
    print(f"{cond:9s}  localise     {w:6.2f}  {c:5.2f}  "
          f"{1e3 * c / len(run.scans):.2f} ms CPU a scan")
    grid, _ = truth_map(world, ref, None, cfg.grid_resolution_m)
    n_rays = sum(int(np.isfinite(r).sum()) for r in ranges)
    _, w, c = timed(lambda: build_counts(grid, run.scans, ranges, res.poses,
                                         relative(o0, o1), mount), repeats)
    print(f"{cond:9s}  map          {w:6.2f}  {c:5.2f}  {n_rays} rays, "
          f"{1e9 * c / n_rays:.0f} ns CPU a ray")
    _, w, c = timed(lambda: trajectory_errors(st, res.poses, truth), repeats)
    print(f"{cond:9s}  evo metrics  {w:6.2f}  {c:5.2f}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--conditions", default="clean,mirror")
    ap.add_argument("--repeats", type=int, default=2)
    args = ap.parse_args()
    params = get_profile("paper")
    cfg = EvaluationConfig()
    print(f"# bench_evaluate  python {platform.python_version()}  numpy {np.__version__}  "
          f"cpus {os.cpu_count()}  load {os.getloadavg()[0]:.2f}")
    ref, w, c = timed(lambda: build_reference("arena", 0), 1)
    print(f"reference map: {len(ref.points_xy)} points, wall {w:.2f} s, cpu {c:.2f} s")
    print("condition  stage        wall_s  cpu_s  note")
    for cond in args.conditions.split(","):
        bench_condition(cond, ref, params, cfg, args.repeats)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
