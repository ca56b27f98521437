"""Map-aware detection through the bag path: `sentinel simulate` -> `sentinel score --map /map`.

    .venv/bin/python benchmarks/bench_map_aware.py [--trials 1] [--duration-s 60]
        [--conditions clean,glass,mirror,shining] [--pose-error] [--real DIR ...]
        [--downstream glass,clean] [--downstream-s 60] [--downstream-trials 1]

1. Simulated bags (the paper arena): each run is written as a bag (with /map, map -> odom and
   odom -> base_link in /tf, as a localised robot records them) and scored by `score_bag` with
   ``map_spec="/map"`` (pose from the bag's TF, not ground truth). The masks (/sentinel/beams
   intensity 0 on a valid beam) are compared with the simulator's per-beam ground truth (the
   detection analysis' labels: a returned beam more than 5 cm off its true surface is wrong):
   per-beam precision and recall over all 360 deg per failure condition, share of valid beams
   masked on clean runs.
2. `--pose-error`: the same on glass and clean with an extra localisation error in
   map -> odom (Gauss-Markov, 1 s correlation time, standard deviation 0, 2, 5, 10 cm per axis
   and 0, 1, 2, 3 deg of yaw), to find how much pose error the pose refinement tolerates.
3. `--real DIR`: for each real recording (a bag with /scan and /tf map -> odom -> base_link ->
   laser), a map from the first half (`sentinel map --until`), the second half scored with it:
   the share of valid beams masked and of scans not passed, and what the masked beams are
   (see `_classify`).
4. `--downstream CONDS`: the downstream evaluation (`sentinel evaluate`'s localisation and
   mapping) of three streams per run: `raw` /scan, `mask` (the in-memory mask stream: the
   floor plan's exact walls and the localiser-like poses) and `mask_bag`, fed from the bag
   path: the run written as a bag, scored by `score_bag(..., map_spec="/map")` with
   ``gate.mode: mask``, its /scan_adapted ranges per scan. Phantom cells and APE per stream,
   then per trial, with each stream's paired difference to raw on the same simulated run
   (mean +- standard deviation over trials).

Prints one table per part and the machine's load.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from sentinel_slam.apps.scoring import score_bag
from sentinel_slam.paper.analysis.detection import beam_labels
from sentinel_slam.params import BEAM_SUITE, get_profile
from sentinel_slam.sim import bag as simbag
from sentinel_slam.sim.run import simulate_run
from sentinel_slam.sim.world import builtin_world
from sentinel_slam.types import VerdictKind


def _masks(bag: Path, params, **kw) -> tuple[list, object]:
    masks: list[np.ndarray | None] = []

    def on(v) -> None:
        if v.kind is VerdictKind.SCAN:
            masks.append(None if v.mask is None else np.array(v.mask))

    res = score_bag(bag, None, params, csv_path=bag.parent / (bag.name + ".csv"), force=True,
                    on_verdict=on, **kw)
    return masks, res


def _sim_counts(run, masks, first: int = 0) -> dict[str, int]:
    """Per-beam counts over the scans from index `first` on."""
    lab = beam_labels(run)
    m = np.vstack([np.zeros(lab.wrong.shape[1], bool) if x is None else x for x in masks])
    m[:first] = False
    returned = lab.returned.copy()
    returned[:first] = False
    lab = dataclasses.replace(lab, returned=returned)
    f = m & lab.returned
    return {"tp": int((f & lab.wrong).sum()), "fp": int((f & ~lab.wrong).sum()),
            "fn": int((~f & lab.wrong & lab.returned).sum()),
            "valid": int(lab.returned.sum()), "masked": int(f.sum())}


def _simulated(conditions, trials, duration, params, work: Path, offset=(0.0, 0.0),
               built: bool = False) -> dict:
    """Counts per condition; `built`: the plain map made by `build_map` from the run's first
    half (what `sentinel map --plain --until` makes from the robot's own scans) instead of the
    bag's /map, the second half's scans counted."""
    out: dict[str, dict[str, int]] = {}
    for cond in conditions:
        tot = {"tp": 0, "fp": 0, "fn": 0, "valid": 0, "masked": 0}
        for trial in range(trials):
            run = simulate_run(builtin_world("arena", cond).with_duration(duration), trial, 0)
            path = work / f"{cond}_{trial}"
            if offset != (0.0, 0.0):
                _write_with_offset(run, path, offset)
            else:
                simbag.write_bag(run, path, force=True)
            spec, first = "/map", 0
            if built:
                from sentinel_slam.apps.mapping import build_map

                half = (run.start_ns + run.end_ns) // 2
                spec, _ = build_map(path, work / f"map_{cond}_{trial}", until_ns=half,
                                    params=params, force=True, plain=True)
                first = sum(sc.stamp_ns < half for sc in run.scans)
            masks, _ = _masks(path, params, map_spec=spec)
            for k, v in _sim_counts(run, masks, first).items():
                tot[k] += v
            shutil.rmtree(path, ignore_errors=True)
        out[cond] = tot
    return out


def _write_with_offset(run, path: Path, offset: tuple[float, float]) -> None:
    """The bag with an extra localisation error in map -> odom: a Gauss-Markov error of the
    base's estimated pose (standard deviations `offset` = (xy m, yaw rad) per axis, 1 s
    correlation time, seeded by the trial) on top of the localiser-like one every bag has."""
    from sentinel_slam.sim import localisation as det

    orig = det.localised_poses
    sxy, syaw = offset

    def worse(r, error=det.POSE_ERROR, seed=0):
        st, x, y, yaw, v, w = orig(r, error, seed)
        rng = np.random.default_rng([int(seed), int(r.trial), 0xB0E5])
        dt = np.diff(st, prepend=st[:1]) * 1e-9
        a = np.exp(-dt / 1.0)
        z = rng.standard_normal((st.size, 3)) * np.array([sxy, sxy, syaw])
        e = np.empty_like(z)
        e[0] = z[0]
        for k in range(1, st.size):
            e[k] = a[k] * e[k - 1] + math.sqrt(1.0 - a[k] * a[k]) * z[k]
        return st, x + e[:, 0], y + e[:, 1], yaw + e[:, 2], v, w

    det.localised_poses = worse
    try:
        simbag.write_bag(run, path, force=True)
    finally:
        det.localised_poses = orig


def _pr(c: dict[str, int]) -> tuple[float, float, float]:
    p = c["tp"] / (c["tp"] + c["fp"]) if c["tp"] + c["fp"] else math.nan
    r = c["tp"] / (c["tp"] + c["fn"]) if c["tp"] + c["fn"] else math.nan
    share = c["masked"] / c["valid"] if c["valid"] else math.nan
    return p, r, share


def _real(dirs, params, work: Path, plain: bool = True) -> list[tuple]:
    """Per real recording: the first half's map (`plain`: ``sentinel map --plain``, else the
    reflection-aware one), the second half scored with it."""
    from sentinel_slam.apps.mapping import build_map
    from sentinel_slam.ros.bag import BagReader

    rows = []
    for d in dirs:
        d = Path(d)
        with BagReader(d) as b:
            start, end = b.start_ns, b.end_ns
        half = (start + end) // 2
        mdir = work / f"map_{d.name}_{'plain' if plain else 'refl'}"
        yaml_path, _ = build_map(d, mdir, until_ns=half, params=params, force=True, plain=plain)
        stats = {"scans": 0, "not_pass": 0, "valid": 0, "masked": 0, "no_pose": 0}

        def on(v, half=half, stats=stats) -> None:
            if v.kind is not VerdictKind.SCAN or v.stamp_ns < half:
                return
            stats["scans"] += 1
            stats["not_pass"] += v.gate.value != "pass"
            stats["valid"] += v.n_valid
            stats["masked"] += 0 if v.mask is None else int(v.mask.sum())
            stats["no_pose"] += "no map pose" in v.reason

        score_bag(d, None, params, csv_path=work / f"{d.name}.csv", force=True, on_verdict=on,
                  map_spec=yaml_path)
        stats["classes"] = _classify(d, yaml_path, params, half)
        rows.append((d.name, stats))
    return rows


_CLASSES = ("unmapped object", "occlusion edge", "object gone", "through a wall", "other")


def _classify(bag_dir: Path, yaml_path: Path, params, half_ns: int) -> dict[str, int]:
    """What the map detector's flagged beams of the second half are, from the map and the
    scan (the refined pose of the map test):

    - unmapped object: a return short of its expected wall (or with none expected) in space
      the map knows is free, more than 10 cm from any cell that is not, and not one of
      ``object_min_beams`` such returns on one surface (those are objects the map lacks and
      are never flagged; counted apart as "objects, not masked"): a person or a chair far
      enough to span fewer beams, a stray return;
    - occlusion edge: behind its expected wall within two beams of a jump of the expected
      range, beyond the walls on both sides (the edge's position and the pose's yaw are known
      to a beam or two);
    - object gone: behind its expected wall, where the first occupied cell the beam crosses
      belongs to a small blob (< 30 cells, 0.075 m^2: a person or a chair during mapping, not
      a wall);
    - through a wall: behind, the crossed cell belongs to a larger structure (an opened door,
      a wall end the grid extends, or a pose error);
    - other: the rest (short returns near cells that are not known free but fit no wall).
    Checked in this order; the map test is re-run here with the bag's TF pose.
    """
    from scipy.ndimage import distance_transform_edt, label

    from sentinel_slam.apps.mapping import scans_with_poses
    from sentinel_slam.core.map_consistency import LaserMotion, MapConsistency
    from sentinel_slam.ros.bag import BagReader
    from sentinel_slam.ros.maps import load_map_file

    g = load_map_file(yaml_path)
    occ = g.occupied()
    known_free = (g.data >= 0) & ~occ
    d_unfree = distance_transform_edt(np.pad(known_free, 1))[1:-1, 1:-1] * g.resolution_m
    blobs, _ = label(occ, structure=np.ones((3, 3)))
    size = np.bincount(blobs.ravel())
    mc = MapConsistency(params.detection, g.to_segment_map())
    every_short = MapConsistency(
        params.with_values({"detection.object_min_beams": 0}).detection, g.to_segment_map())
    out = dict.fromkeys((*_CLASSES, "objects, not masked"), 0)

    def cell(x, y):
        c, r = g.to_grid(np.atleast_1d(x), np.atleast_1d(y))
        c, r = np.floor(c).astype(int), np.floor(r).astype(int)
        ok = (c >= 0) & (c < g.width) & (r >= 0) & (r < g.height)
        return np.clip(c, 0, g.width - 1), np.clip(r, 0, g.height - 1), ok

    with BagReader(bag_dir) as bag:
        for scan, pose in scans_with_poses(bag, params):
            if pose is None or scan.stamp_ns < half_ns:
                continue
            r = np.asarray(scan.ranges, dtype=np.float64)
            valid = np.isfinite(r) & (r > scan.range_min) & (r < scan.range_max)
            res = mc.check(r, valid, scan.angle_min, scan.angle_increment, 0.0,
                           (scan.range_min, scan.range_max), LaserMotion(*pose), scan.stamp_ns)
            if res.reason:
                continue
            res0 = every_short.check(r, valid, scan.angle_min, scan.angle_increment, 0.0,
                                     (scan.range_min, scan.range_max), LaserMotion(*pose),
                                     scan.stamp_ns)
            out["objects, not masked"] += int((res0.inconsistent & ~res.inconsistent).sum())
            x, y, yaw = res.pose
            th = yaw + scan.angle_min + np.arange(r.size) * scan.angle_increment
            t = np.where(np.isfinite(res.expected), res.expected, 1e3)
            jump = np.flatnonzero(np.abs(np.diff(t)) > 0.1 * np.minimum(t[1:], t[:-1]) + 0.05)
            for i in np.flatnonzero(res.inconsistent):
                if not res.behind[i]:
                    c, rr, ok = cell(x + r[i] * np.cos(th[i]), y + r[i] * np.sin(th[i]))
                    far = bool(ok[0]) and d_unfree[rr[0], c[0]] > 0.10
                    out["unmapped object" if far else "other"] += 1
                elif jump.size and np.min(np.abs(jump + 0.5 - i)) <= 2.5:
                    out["occlusion edge"] += 1
                else:
                    s = np.arange(0.0, r[i], 0.25 * g.resolution_m)
                    c, rr, ok = cell(x + s * np.cos(th[i]), y + s * np.sin(th[i]))
                    hit = np.flatnonzero(ok & occ[rr, c])
                    big = hit.size and size[blobs[rr[hit[0]], c[hit[0]]]] >= 30
                    out["through a wall" if big else "object gone"] += 1
    return out


def _mask_bag_stream(work: Path):
    """The `mask_bag` stream: each run through the bag path (see the module docstring)."""
    from sentinel_slam.paper.evaluation.streams import Stream

    def build(ctx) -> list:
        p = ctx.params.with_detectors(*BEAM_SUITE).with_values({"gate.mode": "mask"})
        path = work / f"downstream_{ctx.run.condition}_{ctx.run.trial}_{os.getpid()}"
        simbag.write_bag(ctx.run, path, force=True)
        out: list = []

        def on(v) -> None:
            if v.kind is VerdictKind.SCAN:
                out.append(None if v.adapted is None else np.array(v.adapted))

        score_bag(path, None, p, force=True, on_verdict=on, map_spec="/map")
        shutil.rmtree(path, ignore_errors=True)
        if len(out) != len(ctx.run.scans):
            raise RuntimeError(f"{len(out)} scored scans for {len(ctx.run.scans)} simulated")
        return out

    return Stream("mask_bag", "SENTINEL beam mask through the bag path", "observed",
                  "simulate -> bag -> score --map /map with gate.mode mask: /scan_adapted",
                  build)


def _downstream(conditions: list[str], duration_s: float, trials: int, work: Path) -> None:
    from sentinel_slam.paper.evaluation.run import EvaluationConfig, run_evaluation
    from sentinel_slam.paper.evaluation.streams import STREAMS, register_stream
    from sentinel_slam.paper.evaluation.summary import summarise
    from sentinel_slam.paper.evaluation.trajectory import error_stats

    def mean_sd(d: np.ndarray, fmt: str) -> str:
        sd = f"{d.std(ddof=1):{fmt[1:]}}" if d.size > 1 else "n/a"
        return f"{d.mean():{fmt}} +- {sd}"

    if "mask_bag" not in STREAMS:
        register_stream(_mask_bag_stream(work))
    names = ("raw", "mask", "mask_bag")
    cfg = EvaluationConfig(conditions=tuple(conditions), trials=trials, duration_s=duration_s,
                           streams=names)
    res = run_evaluation(cfg, get_profile("paper"), jobs=1)
    doc = summarise(res)
    print(f"\ndownstream (evaluate, {trials} trials; mean per run)  stream  APE RMSE  "
          "phantom cells  lost cells")
    for c in conditions:
        st = doc["conditions"][c]["streams"]
        raw_ph = st["raw"]["map"]["phantom_cells"]
        for n in names:
            b = st[n]
            ph = b["map"]["phantom_cells"]
            red = f" ({100 * (ph - raw_ph) / raw_ph:+.0f} %)" if raw_ph and n != "raw" else ""
            print(f"{c:9s}  {n:9s}  {100 * b['ape_trans_m']['rmse']:6.2f} cm  {ph:8.0f}{red}  "
                  f"{b['map']['lost_cells']:6.0f}")
    # Every stream of a trial is fed the same simulated run, so stream minus raw per trial is
    # a paired difference: the run-to-run spread (path noise, sensor noise) cancels in it, and
    # its spread over trials says whether a mean difference is more than chance.
    print("\nper trial (same simulated run for every stream): APE RMSE cm / phantom cells;"
          " paired = stream - raw, mean +- std over trials (ddof 1), trials with stream > raw")
    for c in conditions:
        runs = sorted((r for r in res.runs if r.task.condition == c), key=lambda r: r.task.trial)
        ape = {n: np.array([100 * error_stats(r.streams[n].errors.ape_trans_m)["rmse"]
                            for r in runs]) for n in names}
        ph = {n: np.array([r.streams[n].quality.phantom_cells for r in runs], dtype=float)
              for n in names}
        for n in names:
            print(f"{c:9s}  {n:9s}  APE " + " ".join(f"{x:5.3f}" for x in ape[n])
                  + f"  (mean {ape[n].mean():5.3f})   phantom "
                  + " ".join(f"{x:4.0f}" for x in ph[n]) + f"  (mean {ph[n].mean():5.1f})")
        for n in names[1:]:
            da, dp = ape[n] - ape["raw"], ph[n] - ph["raw"]
            print(f"{c:9s}  {n} - raw  APE {mean_sd(da, '+6.3f')} cm "
                  f"({int((da > 0).sum())}/{da.size} > 0)   phantom {mean_sd(dp, '+6.1f')} "
                  f"({int((dp > 0).sum())}/{dp.size} > 0)")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--trials", type=int, default=1)
    ap.add_argument("--duration-s", type=float, default=60.0)
    ap.add_argument("--conditions", default="clean,glass,mirror,shining")
    ap.add_argument("--profile", default="deployment")
    ap.add_argument("--pose-error", action="store_true")
    ap.add_argument("--built-map", action="store_true",
                    help="also score each simulated run's second half with a map built from "
                         "its first half (sentinel map), not the bag's /map")
    ap.add_argument("--real", nargs="*", default=[])
    ap.add_argument("--downstream", default="",
                    help="conditions for the downstream evaluation (e.g. glass,clean)")
    ap.add_argument("--downstream-s", type=float, default=60.0)
    ap.add_argument("--downstream-trials", type=int, default=1)
    a = ap.parse_args(argv)
    params = get_profile(a.profile).with_detectors(*BEAM_SUITE)
    print(f"load before: {os.getloadavg()}")
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="bench_map_aware.") as tmp:
        work = Path(tmp)
        conds = [c for c in a.conditions.split(",") if c]
        res = _simulated(conds, a.trials, a.duration_s, params, work)
        print("\ncondition  precision  recall  masked/valid  (tp fp fn)")
        for c, v in res.items():
            p, r, s = _pr(v)
            print(f"{c:9s}  {p:9.3f}  {r:6.3f}  {100 * s:10.3f}%  ({v['tp']} {v['fp']} {v['fn']})")
        if a.built_map:
            res = _simulated(conds, a.trials, a.duration_s, params, work, built=True)
            print("\nmap built from the first half (sentinel map), second half scored\n"
                  "condition  precision  recall  masked/valid  (tp fp fn)")
            for c, v in res.items():
                p, r, s = _pr(v)
                print(f"{c:9s}  {p:9.3f}  {r:6.3f}  {100 * s:10.3f}%  "
                      f"({v['tp']} {v['fp']} {v['fn']})")
        if a.pose_error:
            print("\nextra pose error (sigma)  condition  precision  recall  masked/valid")
            for dx, ddeg in ((0.02, 0.0), (0.05, 0.0), (0.10, 0.0), (0.0, 1.0),
                             (0.0, 2.0), (0.0, 3.0), (0.05, 2.0)):
                r2 = _simulated(["glass", "clean"], a.trials, a.duration_s, params, work,
                                (dx, math.radians(ddeg)))
                for c, v in r2.items():
                    p, r, s = _pr(v)
                    print(f"{100 * dx:4.0f} cm {ddeg:3.0f} deg  {c:9s}  {p:9.3f}  {r:6.3f}  "
                          f"{100 * s:8.3f}%")
        if a.real:
            print("\nbuilding  scans(2nd half)  not passed  masked/valid  no pose")
            for name, s in _real(a.real, params, work):
                n = max(s["scans"], 1)
                print(f"{name:10s}  {s['scans']:5d}  {100 * s['not_pass'] / n:8.1f}%  "
                      f"{100 * s['masked'] / max(s['valid'], 1):8.2f}%  {s['no_pose']}")
                print("    flagged by the map test: " + ", ".join(
                    f"{k} {v}" for k, v in s["classes"].items()))
        if a.downstream:
            _downstream([c for c in a.downstream.split(",") if c], a.downstream_s,
                        a.downstream_trials, work)
    print(f"\nwall {time.perf_counter() - t0:.0f} s; load after: {os.getloadavg()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
