"""Wall time and peak memory of the full default experiment (`sentinel experiment`).

Runs the CLI in a subprocess and samples the resident memory of its whole process tree (the
main process plus the pool workers) every 0.1 s; reports the peak of the tree's summed RSS and
the largest single process. Usage:

    .venv/bin/python benchmarks/bench_experiment.py [--jobs J] [--trials N] [--duration S]
        [--conditions LIST] [--corridor-trials N] [--depth-preset NAME] [--mapless] [--keep DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import psutil


def _tree_rss(proc: psutil.Process) -> tuple[int, int]:
    try:
        procs = [proc, *proc.children(recursive=True)]
    except psutil.NoSuchProcess:
        return 0, 0
    rss = []
    for p in procs:
        try:
            rss.append(p.memory_info().rss)
        except psutil.NoSuchProcess:
            continue
    return sum(rss), max(rss, default=0)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=None)
    ap.add_argument("--trials", type=int, default=None)
    ap.add_argument("--duration", type=float, default=None)
    ap.add_argument("--conditions", default=None)
    ap.add_argument("--corridor-trials", type=int, default=None)
    ap.add_argument("--depth-preset", default=None)
    ap.add_argument("--mapless", action="store_true",
                    help="with the experiment's map-less section (sentinel experiment --mapless)")
    ap.add_argument("--keep", default=None, help="write the outputs here instead of a temp dir")
    a = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="bench_experiment_"))
    out = Path(a.keep) if a.keep else tmp / "out"
    exe = Path(sys.executable).with_name("sentinel")
    cmd = [str(exe), "experiment", "--out", str(out), "--quiet", "--force"]
    for flag, val in (("--jobs", a.jobs), ("--trials", a.trials), ("--duration", a.duration),
                      ("--conditions", a.conditions), ("--corridor-trials", a.corridor_trials),
                      ("--depth-preset", a.depth_preset)):
        if val is not None:
            cmd += [flag, str(val)]
    if a.mapless:
        cmd.append("--mapless")
    load0 = os.getloadavg()[0]
    ru0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd)
    ps = psutil.Process(proc.pid)
    peak_sum = peak_one = 0
    while proc.poll() is None:
        s, m = _tree_rss(ps)
        peak_sum, peak_one = max(peak_sum, s), max(peak_one, m)
        time.sleep(0.1)
    wall = time.perf_counter() - t0
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu_user, cpu_sys = ru.ru_utime - ru0.ru_utime, ru.ru_stime - ru0.ru_stime
    if proc.returncode != 0:
        print(f"experiment failed with exit code {proc.returncode}", file=sys.stderr)
        return 1
    summary = json.loads((out / "summary.json").read_text())
    runs = len(summary["config"]["conditions"]) * summary["config"]["trials"]
    result = {
        "command": " ".join(cmd[1:]),
        "cpus": len(os.sched_getaffinity(0)),
        "wall_s": round(wall, 2),
        "cpu_user_s": round(cpu_user, 1),
        "cpu_sys_s": round(cpu_sys, 1),
        "load_avg_1min_before_after": [round(load0, 2), round(os.getloadavg()[0], 2)],
        "arena_runs": runs,
        "corridor_runs": summary["config"]["corridor_trials"],
        "scans": summary["scans"],
        "peak_rss_tree_mb": round(peak_sum / 2**20, 1),
        "peak_rss_one_process_mb": round(peak_one / 2**20, 1),
        "simulated_s": runs * (summary["config"].get("duration_s_effective") or 0),
    }
    if result["simulated_s"]:
        result["speed_vs_robot"] = round(result["simulated_s"] / wall, 1)
    print(json.dumps(result, indent=2))
    if not a.keep:
        shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
