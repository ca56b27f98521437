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
    .venv/bin/python benchmarks/bench_session_map.py --drift --cost --memory 30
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


OVERRIDES: dict = {}   # --set KEY=VALUE: parameter overrides for the session-map runs


def deployment(session: bool):
    values = {"session_map.enabled": bool(session), **(OVERRIDES if session else {})}
    return get_profile("deployment").with_values(values)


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


def part_twice(trial: int, seed: int, work: Path, condition: str = "office",
               only_on: bool = False) -> None:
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
    for session in ((True,) if only_on else (False, True)):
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
    """The default path without a map on the real recordings, the session map on and off;
    with it on, also how far the map test's refinement moved the odometry over the recording
    (the recordings carry odom TF only: this is their drift as the session map sees it)."""
    from sentinel_slam.apps import session_layer as sl

    print("\n### real buildings, default path, no map\n")
    print("| building | session map | masked / valid | share | travel m | correction m, deg |")
    print("|---|---|---|---|---|---|")
    made: list = []
    orig = sl.SessionLayer.create

    def create(engine, params, map_given):
        layer = orig(engine, params, map_given)
        made.append(layer)
        return layer

    for d in sorted(p for p in _real_dir().iterdir() if p.is_dir()):
        for session in (False, True):
            made.clear()
            sl.SessionLayer.create = create
            try:
                res = score_bag(d, None, deployment(session))
            finally:
                sl.SessionLayer.create = orig
            share = res.beams_masked / max(res.beams_valid, 1)
            extra = " | |"
            if made and made[0] is not None:
                layer = made[0]
                c = layer.correction
                extra = (f" | {layer.session.odometer_m:.0f} | {math.hypot(c[0, 2], c[1, 2]):.2f}"
                         f", {math.degrees(math.atan2(c[1, 0], c[0, 0])):.1f} |")
            print(f"| {d.name} | {'on' if session else 'off'} | {res.beams_masked} / "
                  f"{res.beams_valid} | {100 * share:.2f} %{extra}")


def part_drift(trial: int, seed: int) -> None:
    """Odometry drift per metre: the EKF's odom pose against the ground truth (simulator), and
    the localiser's map -> odom correction against the odom path (real recordings)."""
    print("\n### odometry drift per metre travelled\n")
    print("| source | travel m | position error m | per metre | yaw error deg | per metre |")
    print("|---|---|---|---|---|---|")
    run = simulate_run(twice_world(), trial, seed)
    o, g = run.odometry_filtered, run.ground_truth
    t = o.stamp_ns
    gx, gy = np.interp(t, g.stamp_ns, g.x), np.interp(t, g.stamp_ns, g.y)
    gyaw = np.interp(t, g.stamp_ns, np.unwrap(g.yaw))
    d = gyaw[0] - o.yaw[0]
    c, s_ = math.cos(d), math.sin(d)
    ox = gx[0] + c * (o.x - o.x[0]) - s_ * (o.y - o.y[0])
    oy = gy[0] + s_ * (o.x - o.x[0]) + c * (o.y - o.y[0])
    err = np.hypot(ox - gx, oy - gy)
    yerr = np.abs(np.degrees(np.unwrap(o.yaw) + d - gyaw))
    travel = np.r_[0.0, np.cumsum(np.hypot(np.diff(gx), np.diff(gy)))]
    for f in (0.5, 1.0):
        k = int(f * (len(t) - 1))
        print(f"| simulator EKF (office loop twice) | {travel[k]:.1f} | {err[k]:.2f} | "
              f"{err[k] / travel[k]:.3f} | {yerr[k]:.1f} | {yerr[k] / travel[k]:.3f} |")
    from sentinel_slam.ros.bag import BagReader
    from sentinel_slam.ros.messages import tfmsg_to_transforms

    for bag_dir in sorted(p for p in _real_dir().iterdir() if p.is_dir()):
        mo, od = [], []
        with BagReader(bag_dir) as bag:
            conns = bag.connections_for({"/tf"})
            for raw in bag.messages(conns):
                for stamp, tr in tfmsg_to_transforms(bag.deserialize(raw)):
                    mx = tr.matrix
                    row = (stamp, float(mx[0, 3]), float(mx[1, 3]),
                           math.atan2(float(mx[1, 0]), float(mx[0, 0])))
                    if tr.target.lstrip("/") == "map" and tr.source.lstrip("/") == "odom":
                        mo.append(row)
                    elif tr.target.lstrip("/") == "odom":
                        od.append(row)
        if len(mo) < 2 or len(od) < 2:
            print(f"| {bag_dir.name} | no map -> odom correction in /tf | | | | |")
            continue
        mo, od = np.array(mo), np.array(od)
        travel = float(np.hypot(*np.diff(od[:, 1:3], axis=0).T).sum())
        # the correction's change over the recording: what the odometry got wrong
        dxy = np.hypot(*np.diff(mo[:, 1:3], axis=0).T).sum()
        dyaw = np.degrees(np.abs(np.angle(np.exp(1j * np.diff(mo[:, 3]))))).sum()
        print(f"| {bag_dir.name} (sum of map -> odom changes) | {travel:.1f} | {dxy:.2f} | "
              f"{dxy / travel:.3f} | {dyaw:.1f} | {dyaw / travel:.3f} |")


def _phase_timers(acc: dict) -> list:
    """Wrap the session map's phases so each adds its CPU time to `acc` (name -> s); the
    (owner, name, original) triples to restore."""
    from sentinel_slam.core import reflection_grid, reflections, session_map
    from sentinel_slam.ros import session_layer as rsl

    spots = [(reflection_grid.ReflectionGrid, "add_returns", "keyframe returns"),
             (reflection_grid.ReflectionGrid, "add_passes", "keyframe crossings (at refresh)"),
             (session_map, "refit_lines", "surface lines (at refresh)"),
             (reflection_grid.ReflectionGrid, "update_lines", "surface lines (at refresh)"),
             (reflections, "classify", "classify (at refresh)"),
             (rsl, "_segment_map", "segment map for the map test (at refresh)"),
             (rsl, "reflections_in_odom", "reflections grid in odom (at refresh)")]
    saved = []
    for owner, name, label in spots:
        if not hasattr(owner, name):
            continue
        f = getattr(owner, name)

        def timed(*a, _f=f, _label=label, **k):
            t0 = time.process_time()
            try:
                return _f(*a, **k)
            finally:
                acc[_label] = acc.get(_label, 0.0) + time.process_time() - t0

        saved.append((owner, name, f))
        setattr(owner, name, timed)
    return saved


def part_cost(trial: int, seed: int, work: Path) -> None:
    """The session layer's own time per scan (keyframes, refresh, the map handed to the
    engine), its phases, and the whole score with and without it. The session-map run is
    made twice and the second timed: the first loads (on a machine's first run, compiles)
    the compiled kernels."""
    from sentinel_slam.apps import session_layer as sl

    run = simulate_run(twice_world(), trial, seed)
    bag = work / "cost_twice"
    simbag.write_bag(run, bag, force=True)
    times: list[float] = []
    phases: dict[str, float] = {}
    orig = sl.SessionLayer.after_scan

    def timed(self, v):
        t0 = time.process_time()
        out = orig(self, v)
        times.append(time.process_time() - t0)
        return out

    walls = {}
    for session in (False, True, True):
        times.clear()
        phases.clear()
        sl.SessionLayer.after_scan = timed
        saved = _phase_timers(phases)
        t0 = time.process_time()
        try:
            score_bag(bag, None, deployment(session))
        finally:
            sl.SessionLayer.after_scan = orig
            for owner, name, f in saved:
                setattr(owner, name, f)
        walls[session] = time.process_time() - t0
    t = np.array(times) * 1e3
    n = len(run.scans)
    print(f"\n### cost (CPU time, office loop twice, {n} scans of 1800 beams; load "
          f"{os.getloadavg()[0]:.1f})\n")
    print("| what | mean ms / scan | p50 | p99 | max |")
    print("|---|---|---|---|---|")
    print(f"| session layer (keyframes, refresh, map to the engine) | {t.mean():.2f} | "
          f"{np.percentile(t, 50):.2f} | {np.percentile(t, 99):.1f} | {t.max():.1f} |")
    for label, sec in sorted(phases.items(), key=lambda kv: -kv[1]):
        print(f"| - {label} | {1e3 * sec / n:.3f} | | | |")
    print(f"| whole score, session map off | {1e3 * walls[False] / n:.2f} | | | |")
    print(f"| whole score, session map on (adds the map test) | {1e3 * walls[True] / n:.2f} |"
          f" | | |")


def part_memory(minutes: float, trial: int, seed: int) -> None:
    """The session map's memory over `minutes` of a robot that never comes back: the twice
    loop's scans replayed, each replay shifted 100 m east (new territory every loop)."""
    from types import SimpleNamespace

    from sentinel_slam.core.beam_rays import beam_rays
    from sentinel_slam.core.geometric import effective_limits
    from sentinel_slam.core.map_consistency import LaserMotion
    from sentinel_slam.core.session_map import SessionMap

    p = deployment(True)
    run = simulate_run(twice_world(), trial, seed)
    o = run.odometry_filtered
    sm = SessionMap(p.session_map, p.detection.reflections)
    period = 0.1
    n_total = int(minutes * 60 / period)
    peak, samples, t0 = 0, [], time.process_time()
    k = 0
    while k < n_total:
        for sc in run.scans:
            if k >= n_total:
                break
            shift = 100.0 * (k // len(run.scans))
            i = min(int(np.searchsorted(o.stamp_ns, sc.stamp_ns)), len(o.x) - 1)
            lm = LaserMotion(float(o.x[i]) + shift, float(o.y[i]), float(o.yaw[i]))
            lo, hi = effective_limits(sc, p.geometric)
            valid = np.isfinite(sc.ranges) & (sc.ranges > lo) & (sc.ranges < hi)
            rays = beam_rays(SimpleNamespace(scan=sc, valid=valid, laser_in_odom=lm))
            sm.observe(rays, lm.x, lm.y)
            sm.refresh(int(k * period * 1e9))
            peak = max(peak, sm.nbytes)
            if k % int(60 / period) == 0:
                samples.append((k * period / 60, sm.nbytes / 1e6, len(sm.grid.tiles)))
            k += 1
    print(f"\n### memory over {minutes:.0f} minutes of new territory (0.5 m/s, "
          f"{sm.keyframes} keyframes, {sm.dropped_tiles} tiles dropped; "
          f"{time.process_time() - t0:.0f} s CPU)\n")
    print("| minute | evidence MB | tiles |")
    print("|---|---|---|")
    for minute, mb, tiles in samples[:: max(1, len(samples) // 10)]:
        print(f"| {minute:.0f} | {mb:.1f} | {tiles} |")
    print(f"\npeak {peak / 1e6:.1f} MB (cap `session_map.max_mb` {p.session_map.max_mb:g} MB)")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--twice", action="store_true")
    ap.add_argument("--real", action="store_true")
    ap.add_argument("--trial", type=int, default=0)
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--condition", default="office")
    ap.add_argument("--drift", action="store_true")
    ap.add_argument("--only-on", action="store_true", help="--twice: the session map on only")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override a parameter of the session-map runs (YAML value)")
    ap.add_argument("--cost", action="store_true")
    ap.add_argument("--memory", type=float, default=0.0, metavar="MINUTES")
    a = ap.parse_args(argv)
    import yaml

    for kv in a.set:
        key, _, value = kv.partition("=")
        OVERRIDES[key] = yaml.safe_load(value)
    if OVERRIDES:
        print(f"overrides: {OVERRIDES}")
    print(f"load: {os.getloadavg()}")
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        if a.twice:
            part_twice(a.trial, a.seed, work, a.condition, a.only_on)
        if a.real:
            part_real(work)
        if a.drift:
            part_drift(a.trial, a.seed)
        if a.cost:
            part_cost(a.trial, a.seed, work)
        if a.memory:
            part_memory(a.memory, a.trial, a.seed)
    return 0


if __name__ == "__main__":
    sys.exit(main())
