"""Start-up: how long `sentinel --help` and `sentinel score --help` take, and how long after a
process starts it has its first verdict, with numba's on-disk kernel cache warm and empty.

Every number is a whole fresh process, timed from just before the parent starts it:

1. `sentinel --help`, `sentinel score --help` (the installed entry point), and which heavy
   modules they import (none should: numpy, numba, llvmlite, rosbags, matplotlib, scipy).
2. The first verdicts of an engine with the shipping profile (`deployment`: the three map-less
   detectors on) fed 1800-beam scans of a box room with an odom pose, in two start-ups:
   - `live`: as the live node starts, the kernels load in a background thread
     (``warmup.warm_in_background``) and the numpy path scores the first scans meanwhile;
   - `lazy`: as a process with ``SENTINEL_KERNELS=numba`` starts (and `sentinel score` did
     with the map-less detectors on before it chose its kernels by the bag): each compiled
     kernel loads (or compiles) on its first call, so the first scans wait for them.
   Each with the kernel cache warm (the package's own) and empty (``NUMBA_CACHE_DIR`` set to a
   new directory: what a fresh install's first run does). Reported: the first verdict, the
   tenth, and (live) when the kernels had loaded, in seconds since the process started.
3. `sentinel score IN --out OUT --csv FILE` itself (the CLI in a fresh process, its verdicts
   seen through `score_bag`'s ``on_verdict``), on two 1-minute bags of `bench_score.py`
   (1800 beams at 10 Hz, 848x480 depth at 5 Hz): without odometry (the map-less detectors
   never score a scan, so the scorer stays on the numpy path and never imports numba) and
   with odometry on /tf (they score every scan: numba loads beside the numpy path). Reported:
   the first and tenth verdict (and the process's CPU time at the first: what an idle core
   would take), the whole process, and the kernels the summary names.

    .venv/bin/python benchmarks/bench_startup.py [--repeats N] [--no-cold] [--no-score]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HEAVY = ("numpy", "numba", "llvmlite", "rosbags", "matplotlib", "scipy")

CHILD = r"""
import math, sys, time
mode = sys.argv[1]
import numpy as np
from sentinel_slam.core import Engine, kernels
from sentinel_slam.params import get_profile
from sentinel_slam.types import Pose2D, Scan

thread = None
if mode == "live":
    from sentinel_slam.core.warmup import warm_in_background
    thread = warm_in_background()
engine = Engine(get_profile("deployment"))
n = 1800
th = -math.pi + np.arange(n) * (2 * math.pi / n)
c, s = np.cos(th), np.sin(th)
rng = np.random.default_rng(0)
print("ready", flush=True)
for k in range(40):
    x, y = 2.0 + 0.02 * k, 1.5
    # a 6 m x 4 m box room around (x, y)
    with np.errstate(divide="ignore"):
        tx = np.where(c > 0, (6.0 - x) / c, np.where(c < 0, -x / c, np.inf))
        ty = np.where(s > 0, (4.0 - y) / s, np.where(s < 0, -y / s, np.inf))
    r = (np.minimum(tx, ty) + rng.normal(0.0, 0.01, n)).astype(np.float32)
    stamp = 1_000_000_000 + k * 100_000_000
    engine.feed_pose(Pose2D(x, y, 0.0, stamp), 0.2, 0.0, frame="odom")
    scan = Scan(ranges=r, angle_min=-math.pi, angle_increment=2 * math.pi / n,
                range_min=0.15, range_max=12.0, stamp_ns=stamp, scan_time=0.1)
    v = engine.feed_scan(scan)[-1]
    loaded = thread is not None and not thread.is_alive()
    print("verdict", k, v.detection["flicker"].reason or "ok", kernels.backend(), loaded,
          flush=True)
if thread is not None:
    thread.join()
    print("loaded", flush=True)
"""


SCORE_CHILD = r"""
import sys
import time
from sentinel_slam.apps import scoring

score_bag = scoring.score_bag
seen = [0]


def verdict(v):
    seen[0] += 1
    if seen[0] in (1, 10):  # with the process's CPU time so far (interpreter start included)
        print("verdict", seen[0], time.process_time(), flush=True)


def with_verdicts(*args, **kwargs):
    return score_bag(*args, **kwargs, on_verdict=verdict)


scoring.score_bag = with_verdicts  # the CLI imports it from here when it runs
from sentinel_slam.cli import main

sys.exit(main(sys.argv[1:]))
"""


def _timed(argv: list[str], env: dict[str, str] | None = None, stderr: list[str] | None = None
           ) -> tuple[list[tuple[float, str]], float]:
    """Run a process; each stdout line with its arrival time since the start, and the total
    (stderr's lines into `stderr` when given)."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE if stderr is not None else subprocess.DEVNULL,
                            text=True, env=env)
    lines = []
    assert proc.stdout is not None
    for line in proc.stdout:
        lines.append((time.perf_counter() - t0, line.rstrip("\n")))
    if stderr is not None:
        assert proc.stderr is not None
        stderr.extend(proc.stderr.read().splitlines())
    proc.wait()
    if proc.returncode:
        raise RuntimeError(f"{argv[:4]} failed ({proc.returncode}): {stderr}")
    return lines, time.perf_counter() - t0


def help_times(repeats: int) -> dict:
    exe = str(Path(sys.executable).with_name("sentinel"))
    out = {}
    for words in (["--help"], ["score", "--help"]):
        times = [_timed([exe, *words])[1] for _ in range(repeats)]
        probe = ("import sys\nfrom sentinel_slam.cli import main\ntry:\n main(sys.argv[1:])\n"
                 "except SystemExit:\n pass\n"
                 f"print(sorted({{m.split('.')[0] for m in sys.modules}} & set({HEAVY!r})))")
        mods = subprocess.run([sys.executable, "-c", probe, *words], capture_output=True,
                              text=True, check=True).stdout.strip().splitlines()[-1]
        out["sentinel " + " ".join(words)] = {"min_s": min(times),
                                              "median_s": statistics.median(times),
                                              "heavy_imports": mods}
    return out


def first_scans(mode: str, cold: bool) -> dict:
    env = dict(os.environ)
    with tempfile.TemporaryDirectory() as cache:
        if cold:
            env["NUMBA_CACHE_DIR"] = cache
        lines, total = _timed([sys.executable, "-c", CHILD, mode], env)
    verdicts = [(t, text.split()) for t, text in lines if text.startswith("verdict")]
    loaded = next((t for t, text in lines if text.startswith("verdict") and text.endswith("True")),
                  next((t for t, text in lines if text == "loaded"), None))
    return {"first_s": verdicts[0][0], "tenth_s": verdicts[9][0],
            "backend_first": verdicts[0][1][3], "backend_last": verdicts[-1][1][3],
            "kernels_loaded_s": loaded if mode == "live" else None, "total_s": total}


def score_env(work: Path) -> dict[str, str]:
    """bench_score's child environment: bytecode cached, as an installed package has it."""
    env = dict(os.environ)
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    env.pop("SENTINEL_KERNELS", None)
    env["PYTHONPYCACHEPREFIX"] = str(work / "pycache")
    return env


def score_first(bag: Path, work: Path, cold: bool) -> dict:
    env = score_env(work)
    out, csv = work / "out", work / "out.csv"
    err: list[str] = []
    with tempfile.TemporaryDirectory() as cache:
        if cold:
            env["NUMBA_CACHE_DIR"] = cache
        lines, total = _timed([sys.executable, "-c", SCORE_CHILD, "score", str(bag), "--out",
                               str(out), "--csv", str(csv), "--no-progress", "--force"], env, err)
    verdicts = [(t, float(text.split()[2])) for t, text in lines if text.startswith("verdict")]
    kernels = next((line.split("kernels: ", 1)[1] for line in err if "kernels: " in line), "?")
    return {"first_s": verdicts[0][0], "first_cpu_s": verdicts[0][1], "tenth_s": verdicts[1][0],
            "total_s": total, "kernels": kernels}


def score_rows(repeats: int, no_cold: bool) -> list[tuple[str, bool, list[dict]]]:
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import shutil

    from bench_score import build_bag

    rows = []
    with tempfile.TemporaryDirectory(prefix="bench_startup_") as tmp:
        work = Path(tmp)
        for odom in (False, True):
            bag = work / ("odom" if odom else "plain")
            build_bag(bag, 1.0, "mcap", odom=odom)
            score_first(bag, work, False)  # untimed: bytecode and kernel caches filled
            for cold in ((False,) if no_cold else (False, True)):
                runs = [score_first(bag, work, cold) for _ in range(1 if cold else repeats)]
                rows.append(("odometry on /tf" if odom else "no odometry", cold, runs))
                print(f"  score, {rows[-1][0]}, {'cold' if cold else 'warm'}: first verdict "
                      f"{min(r['first_s'] for r in runs):.2f} s", file=sys.stderr)
            shutil.rmtree(bag)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--no-cold", action="store_true", help="skip the empty-cache runs")
    ap.add_argument("--no-score", action="store_true",
                    help="skip `sentinel score` on the 1-minute bags")
    ap.add_argument("--only-score", action="store_true",
                    help="only `sentinel score` on the 1-minute bags")
    a = ap.parse_args()
    print(f"load before: {os.getloadavg()[0]:.2f} (1 min), cores {os.cpu_count()}")
    helps = {} if a.only_score else help_times(a.repeats)
    rows = []
    for cold in () if a.only_score else ((False,) if a.no_cold else (False, True)):
        for mode in ("live", "lazy"):
            runs = [first_scans(mode, cold) for _ in range(1 if cold else a.repeats)]
            rows.append((mode, cold, runs))
            print(f"  {mode} {'cold' if cold else 'warm'}: first verdict "
                  f"{min(r['first_s'] for r in runs):.2f} s", file=sys.stderr)
    print(f"load after: {os.getloadavg()[0]:.2f} (1 min)\n")
    print("| command | min | median | heavy modules imported |")
    print("|---|---|---|---|")
    for k, d in helps.items():
        print(f"| `{k}` | {d['min_s']:.2f} s | {d['median_s']:.2f} s | {d['heavy_imports']} |")
    print()
    print("| start-up | kernel cache | runs | first verdict (min / median) | tenth verdict | "
          "kernels loaded | backend: first / 40th scan |")
    print("|---|---|---|---|---|---|---|")
    for mode, cold, runs in rows:
        first = [r["first_s"] for r in runs]
        tenth = [r["tenth_s"] for r in runs]
        loaded = [r["kernels_loaded_s"] for r in runs if r["kernels_loaded_s"] is not None]
        print(f"| {mode} | {'empty' if cold else 'warm'} | {len(runs)} | "
              f"{min(first):.2f} / {statistics.median(first):.2f} s | "
              f"{statistics.median(tenth):.2f} s | "
              + (f"{statistics.median(loaded):.2f} s" if loaded else "–")
              + f" | {runs[0]['backend_first']} / {runs[0]['backend_last']} |")
    print()
    if a.no_score:
        return
    score = score_rows(a.repeats, a.no_cold)
    print(f"load after `sentinel score`: {os.getloadavg()[0]:.2f} (1 min)\n")
    print("| `sentinel score`, 1-minute bag | kernel cache | runs | first verdict (min / median) "
          "| its CPU time (median) | tenth verdict | whole process (median) | kernels |")
    print("|---|---|---|---|---|---|---|---|")
    for what, cold, runs in score:
        first = [r["first_s"] for r in runs]
        print(f"| {what} | {'empty' if cold else 'warm'} | {len(runs)} | {min(first):.2f} / "
              f"{statistics.median(first):.2f} s | "
              f"{statistics.median(r['first_cpu_s'] for r in runs):.2f} s | "
              f"{statistics.median(r['tenth_s'] for r in runs):.2f} s | "
              f"{statistics.median(r['total_s'] for r in runs):.2f} s | {runs[0]['kernels']} |")
    print()


if __name__ == "__main__":
    main()
