"""The session's own map without any reference map: the second pass past glass and a mirror,
false alarms on real buildings, odometry drift, cost and memory.

Parts, each printed as markdown for benchmarks/README.md:

1. `--twice`: the office floor's loop driven twice (the world's waypoints repeated, one run),
   written as a bag and scored through `sentinel score`'s library call with the deployment
   profile, no `--map`, the session map on (and off, for comparison). Per-beam precision /
   recall against the simulator's labels (an independent ray cast of the world,
   `paper.analysis.detection.beam_labels`), on glass and mirror beams (the beam's first surface
   is glass / a mirror), for the first pass and the second (the scans after the robot is back
   at the loop's start).
2. `--real`: the real recordings (odom TF only), the default path with the session map on and
   off: masked share of valid beams.
3. `--drift`: odometry drift per metre travelled: in simulation, the odom pose against the
   ground truth over the twice-driven loop; on the real buildings, the change of the
   localiser's map -> odom correction against the distance travelled in odom.
4. `--cost`: the session map's own time per scan (keyframe add, refresh, the map handed to
   the engine) over the twice-driven loop, and its memory over a simulated 30-minute session.

    .venv/bin/python benchmarks/bench_session_map.py --twice [--trial N]
    .venv/bin/python benchmarks/bench_session_map.py --real
    .venv/bin/python benchmarks/bench_session_map.py --drift --cost
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from sentinel_slam.apps.scoring import score_bag
from sentinel_slam.paper.analysis.detection import beam_labels
from sentinel_slam.params import get_profile
from sentinel_slam.sim import bag as simbag
from sentinel_slam.sim.run import simulate_run
from sentinel_slam.sim.world import builtin_world
from sentinel_slam.types import VerdictKind


def _real_dir() -> Path:
    env = os.environ.get("SENTINEL_REAL_DATA")
    return Path(env) if env else Path(__file__).resolve().parents[2] / "shared" / "data" / "real"


def twice_world(condition: str = "office"):
    """The office floor with its loop driven twice (start, the loop, the loop again)."""
    w = builtin_world("office", condition)
    wp = w.path.waypoints
    loop = np.vstack([wp, wp[1:]])
    w2 = dataclasses.replace(w, path=dataclasses.replace(w.path, waypoints=loop))
    return w2.with_duration(2 * w.duration_s - 5.0)


def deployment(session: bool):
    return get_profile("deployment").with_values({"session_map.enabled": bool(session)})


def _masks(bag: Path, params, **kw):
    masks = []

    def on(v) -> None:
        if v.kind is VerdictKind.SCAN:
            masks.append(None if v.mask is None else np.array(v.mask))

    res = score_bag(bag, None, params, on_verdict=on, **kw)
    return masks, res


def _second_pass_start(run) -> int:
    """Index of the first scan of the second loop: the robot (ground truth) back within 0.5 m
    of the loop's closing point after having driven most of a loop."""
    end = run.world.path.waypoints[-1]
    xy = np.array([[q.x, q.y] for q in run.scan_poses])
    travel = np.r_[0.0, np.cumsum(np.hypot(*np.diff(xy, axis=0).T))]
    d = np.hypot(xy[:, 0] - end[0], xy[:, 1] - end[1])
    k = np.flatnonzero((d < 0.5) & (travel > 20.0))
    return int(k[0]) if k.size else len(xy) // 2


def _counts(run, masks, lo: int, hi: int) -> dict:
    lab = beam_labels(run)
    walls = run.world.walls
    mats = np.array([w.material for w in walls] + ["none"])
    surf = run.beam_surfaces.astype(np.int64)
    mat = mats[np.where(surf >= 0, surf, len(walls))]
    m = np.vstack([np.zeros(lab.wrong.shape[1], bool) if x is None else x for x in masks])
    out = {}
    sel = np.zeros(m.shape[0], bool)
    sel[lo:hi] = True
    ret = lab.returned & sel[:, None]
    f = m & ret
    out["all"] = _pr(f, lab.wrong, ret)
    for name in ("glass", "mirror", "foil"):
        on = ret & (mat == name)
        out[name] = _pr(f & on, lab.wrong & on, on)
    out["masked_share"] = float(f.sum() / max(ret.sum(), 1))
    clean = ret & ~np.isin(mat, ("glass", "mirror", "foil")) & ~lab.wrong
    out["masked_clean_share"] = float((f & clean).sum() / max(clean.sum(), 1))
    return out


def _pr(flag: np.ndarray, wrong: np.ndarray, ret: np.ndarray) -> dict:
    tp = int((flag & wrong).sum())
    fp = int((flag & ~wrong).sum())
    fn = int((~flag & wrong & ret).sum())
    return {"tp": tp, "fp": fp, "fn": fn,
            "precision": tp / (tp + fp) if tp + fp else math.nan,
            "recall": tp / (tp + fn) if tp + fn else math.nan}


def part_twice(trial: int, seed: int, work: Path, condition: str = "office") -> None:
    run = simulate_run(twice_world(condition), trial, seed)
    bag = work / f"twice_{condition}_{trial}"
    simbag.write_bag(run, bag, force=True)
    k = _second_pass_start(run)
    n = len(run.scans)
    print(f"\n### office loop driven twice ({condition}, trial {trial}, seed {seed}): {n} scans,"
          f" second pass from scan {k}\n")
    print("| session map | pass | glass P / R | mirror P / R | foil P / R | all P / R |"
          " masked | clean beams masked |")
    print("|---|---|---|---|---|---|---|---|")
    for session in (False, True):
        t0 = time.perf_counter()
        masks, _ = _masks(bag, deployment(session))
        wall = time.perf_counter() - t0
        for name, (lo, hi) in (("first", (0, k)), ("second", (k, n))):
            c = _counts(run, masks, lo, hi)

            def pr(d):
                return f"{d['precision']:.2f} / {d['recall']:.2f}"

            print(f"| {'on' if session else 'off'} | {name} | {pr(c['glass'])} | "
                  f"{pr(c['mirror'])} | {pr(c['foil'])} | {pr(c['all'])} | "
                  f"{100 * c['masked_share']:.2f} % | {100 * c['masked_clean_share']:.2f} % |")
        print(f"<!-- score wall {wall:.1f} s, session {'on' if session else 'off'} -->")


def part_real(work: Path) -> None:
    print("\n### real buildings, default path, no map\n")
    print("| building | session map | masked / valid | share |")
    print("|---|---|---|---|")
    for d in sorted(p for p in _real_dir().iterdir() if p.is_dir()):
        for session in (False, True):
            res = score_bag(d, None, deployment(session))
            share = res.beams_masked / max(res.beams_valid, 1)
            print(f"| {d.name} | {'on' if session else 'off'} | {res.beams_masked} / "
                  f"{res.beams_valid} | {100 * share:.2f} % |")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--twice", action="store_true")
    ap.add_argument("--real", action="store_true")
    ap.add_argument("--trial", type=int, default=0)
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--condition", default="office")
    a = ap.parse_args(argv)
    print(f"load: {os.getloadavg()}")
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        if a.twice:
            part_twice(a.trial, a.seed, work, a.condition)
        if a.real:
            part_real(work)
    return 0


if __name__ == "__main__":
    sys.exit(main())
