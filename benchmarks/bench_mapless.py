"""Map-less detection (evidence grid, mirror symmetry, flicker): detection power, false alarms,
time to first detection, per-scan cost, and the visible-light camera on glass.

Parts, each printed as markdown for benchmarks/README.md:

1. Simulated runs, LiDAR only (no depth camera: the detectors never read it), `--trials` per
   condition: the paper arena (clean, glass, mirror, shining, mixed; 60 s) and the office floor
   (office, clean; ~85 s, trials vary the path). Per-beam precision / recall of each detector
   and of their union against the simulator's labels, by failure material; scan-level AUROC on
   the office; time to first detection; the flagged share on clean runs; per-scan cost of the
   three detectors together (1800 beams).
2. The two real recordings (odom TF only): flagged share of valid beams per detector, and what
   is flagged (ranges, how many scans).
3. `--visible`: the arena's glass and clean runs with the depth camera swapped for the passive
   visible-light stereo preset vs the D435i: R_cross, per-beam cross precision / recall on
   glass inside the camera's view (the engine's in-scan detectors, no map).
4. Cost: each detector alone and the three together per scan (wall p50 / p95, mean CPU time
   over the run and the median scan's thread CPU time), on the first 20 s of an arena glass
   run and an office run, on each kernel backend.
5. `--score-path`: the false alarms through `sentinel score` (clean simulated bags, arena and
   office, and the real recordings), the path whose numbers decide the default.

    .venv/bin/python benchmarks/bench_mapless.py [--trials N] [--quick] [--visible] [--json F]
    .venv/bin/python benchmarks/bench_mapless.py --cost-only 20     # the cost table alone
    .venv/bin/python benchmarks/bench_mapless.py --score-path --trials 2
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

from sentinel_slam.paper.analysis.mapless import (
    MAPLESS,
    bag_contexts,
    mapless_params,
    run_detectors,
    score_run,
    summarise_mapless,
)
from sentinel_slam.params import get_profile
from sentinel_slam.sim import simulate_run
from sentinel_slam.sim.world import builtin_world

ARENA = ("clean", "glass", "mirror", "shining", "mixed")
OFFICE = ("office", "clean")
DETS = (*MAPLESS, "mapless")


def _real_dir() -> Path:
    env = os.environ.get("SENTINEL_REAL_DATA")
    return Path(env) if env else Path(__file__).resolve().parents[2] / "shared" / "data" / "real"


def _f(x, nd=3):
    return "–" if x is None else f"{x:.{nd}f}"


def simulated(trials: int, quick: bool) -> dict:
    p = mapless_params(get_profile("paper"))
    runs = []
    sets = [("arena", c) for c in (("clean", "glass") if quick else ARENA)]
    sets += [("office", c) for c in OFFICE]
    for world, cond in sets:
        w = builtin_world(world, cond).with_sensors(depth_enabled=False)
        for t in range(trials):
            t0 = time.perf_counter()
            run = simulate_run(w, t, 0)
            runs.append(score_run(run, p, world=world))
            print(f"  {world}/{cond}/{t}: {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    return summarise_mapless(runs)


def print_simulated(doc: dict) -> None:
    print("| run set | detector | precision | recall | flagged / beams |")
    print("|---|---|---|---|---|")
    for key, d in doc.items():
        for name in DETS:
            pr = d["beam_pr"][name]
            print(f"| {key} | {name} | {_f(pr['precision'])} | {_f(pr['recall'])} | "
                  f"{100 * d['flagged_share'][name]:.2f} % |")
    print()
    print("By failure material (beams whose first surface is of it), union of the detectors:")
    print()
    print("| run set | material | wrong beams | precision | recall |")
    print("|---|---|---|---|---|")
    for key, d in doc.items():
        for k, pr in d["material_pr"].items():
            if k.startswith("mapless/") and pr["tp"] + pr["fn"]:
                print(f"| {key} | {k.split('/', 1)[1]} | {pr['tp'] + pr['fn']} | "
                      f"{_f(pr['precision'])} | {_f(pr['recall'])} |")
    print()
    print("| run set | scans | positive scans | scan AUROC | onsets | detected <= 10 s | "
          "median first detection | cost p50 / p95 |")
    print("|---|---|---|---|---|---|---|---|")
    for key, d in doc.items():
        fd = d["first_detection_s"]
        med = fd["median"]
        print(f"| {key} | {d['scans']} | {d['corrupted_scans']} | {_f(d['scan_auroc'])} | "
              f"{fd['onsets']} | {fd['detected']} | "
              f"{'–' if med is None else ('inf' if math.isinf(med) else f'{med:.2f} s')} | "
              f"{d['cost_ms']['p50']:.1f} / {d['cost_ms']['p95']:.1f} ms |")
    print()


def real() -> dict:
    out = {}
    p = mapless_params(get_profile("paper"))
    for name in ("intel-lab", "aces3"):
        path = _real_dir() / name
        if not path.exists():
            print(f"  {name}: not present, skipped", file=sys.stderr)
            continue
        ctxs = list(bag_contexts(path, p))
        valid = np.vstack([c.valid for c in ctxs])
        r = np.vstack([np.asarray(c.scan.ranges, dtype=np.float64) for c in ctxs])
        flags, _, cost = run_detectors(ctxs, p)
        union = np.zeros_like(valid)
        for f in flags.values():
            union |= f
        flags["mapless"] = union
        nv = int(valid.sum())
        doc = {"scans": len(ctxs), "valid_beams": nv,
               "flagged_share_of_valid": {k: float((f & valid).sum() / nv)
                                          for k, f in flags.items()},
               "scans_with_flags": int(np.any(union, axis=1).sum()),
               "flagged_range_m_quartiles": [float(q) for q in np.percentile(
                   r[union & valid], [25, 50, 75])] if np.any(union & valid) else None,
               "valid_range_m_median": float(np.median(r[valid])),
               "cost_ms_p50": float(np.percentile(cost, 50) * 1e3)}
        out[name] = doc
    return out


def print_real(doc: dict) -> None:
    print("| recording | scans | valid beams | evidence | mirror | flicker | union | "
          "scans with a flag | flagged ranges (quartiles) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name, d in doc.items():
        s = d["flagged_share_of_valid"]
        q = d["flagged_range_m_quartiles"]
        print(f"| {name} | {d['scans']} | {d['valid_beams']} | "
              + " | ".join(f"{100 * s[k]:.2f} %" for k in DETS)
              + f" | {d['scans_with_flags']} | "
              + ("–" if q is None else " / ".join(f"{x:.1f}" for x in q) + " m") + " |")
    print()


def visible(trials: int) -> dict:
    from sentinel_slam.core.map_consistency import SegmentMap
    from sentinel_slam.paper.analysis.detection import detect_run, summarise

    out = {}
    empty = SegmentMap(np.zeros((0, 4)))
    for preset in ("d435i_424x240", "stereo_visible_640x360"):
        rds = []
        for cond in ("clean", "glass"):
            w = builtin_world("arena", cond).with_sensors(depth_preset=preset)
            for t in range(trials):
                run = simulate_run(w, t, 0)
                rds.append(detect_run(run, get_profile("paper"), ref_map=empty))
                print(f"  visible {preset} {cond}/{t}", file=sys.stderr)
        doc = summarise(rds)
        g = doc["conditions"]["glass"]
        rc = {c: float(np.nanmean(np.concatenate([r.scores["r_cross"] for r in rds
                                                  if r.condition == c])))
              for c in ("clean", "glass")}
        out[preset] = {"r_cross_mean": rc, "auroc_r_cross": g["auroc"]["r_cross"],
                       "cross_fov": g["beam_pr"]["cross/fov"],
                       "cross_all": g["beam_pr"]["cross/all"]}
    return out


def cost(seconds: float, backends: tuple[str, ...] = ("numba", "numpy")) -> dict:
    """Per-scan cost of each detector alone and of the three together (ms, wall p50 / p95 and
    mean CPU), on the first `seconds` of an arena glass run and an office run (1800 beams),
    on each kernel backend. Each timing follows an untimed pass over the first scans, so the
    compiled kernels' one-off loading is not in it."""
    from sentinel_slam.core import kernels
    from sentinel_slam.paper.analysis.mapless import run_contexts

    out = {}
    for world, cond in (("arena", "glass"), ("office", "office")):
        w = builtin_world(world, cond).with_sensors(depth_enabled=False).with_duration(seconds)
        run = simulate_run(w, 0, 0)
        doc = {}
        for backend in backends:
            with kernels.use(backend):
                for which in (*[(d,) for d in MAPLESS], MAPLESS):
                    p = mapless_params(get_profile("paper"), which)
                    ctxs = list(run_contexts(run, p))
                    run_detectors(ctxs[:5], p)
                    t0 = time.process_time()
                    _, _, c = run_detectors(ctxs, p)
                    cpu = (time.process_time() - t0) / max(len(ctxs), 1)
                    doc[f"{backend}/" + "+".join(which)] = {
                        "p50_ms": float(np.percentile(c, 50) * 1e3),
                        "p95_ms": float(np.percentile(c, 95) * 1e3),
                        "cpu_ms_mean": cpu * 1e3,
                        "cpu_ms_p50": _scan_cpu_p50(ctxs, p) * 1e3}
        out[f"{world}/{cond}"] = doc
    return out


def _scan_cpu_p50(contexts, params) -> float:
    """Median thread CPU time (s) of one scan through the enabled map-less detectors: the
    steady state, without the stream's one-off costs the mean carries (the detectors built,
    the grid's tens of MB allocated and first touched)."""
    from sentinel_slam.core.detectors import build_detectors

    dets = [d for d in build_detectors(params) if d.name in MAPLESS]
    cpu = []
    for ctx in contexts:
        t0 = time.thread_time()
        for d in dets:
            d.score(ctx)
        cpu.append(time.thread_time() - t0)
    return float(np.median(cpu))


def print_cost(doc: dict) -> None:
    print("| scene | backend / detectors | wall p50 | wall p95 | CPU mean | CPU p50 |")
    print("|---|---|---|---|---|---|")
    for scene, d in doc.items():
        for k, c in d.items():
            print(f"| {scene} | {k} | {c['p50_ms']:.2f} ms | {c['p95_ms']:.2f} ms | "
                  f"{c['cpu_ms_mean']:.2f} ms | {c['cpu_ms_p50']:.2f} ms |")
    print()


def score_path(trials: int) -> dict:
    """False alarms through the user's path: simulated clean runs written as bags (arena and
    office, with the depth camera as `sentinel simulate` writes them) and the real recordings,
    each scored as `sentinel score` does with the shipping profile plus the three detectors:
    masked share of valid beams, per detector and in all (n_masked)."""
    import tempfile

    from sentinel_slam.apps.scoring import score_bag
    from sentinel_slam.sim import write_bag

    p = mapless_params(get_profile("deployment"))
    out = {}
    jobs: list[tuple[str, object]] = []
    for world in ("arena", "office"):
        for t in range(trials):
            jobs.append((f"{world} clean/{t}", (world, t)))
    for name in ("intel-lab", "aces3"):
        if (_real_dir() / name).exists():
            jobs.append((name, _real_dir() / name))
    with tempfile.TemporaryDirectory() as tmp:
        for key, src in jobs:
            if isinstance(src, tuple):
                run = simulate_run(builtin_world(src[0], "clean"), src[1], 0)
                src = write_bag(run, Path(tmp) / key.replace(" ", "_").replace("/", "_"))
            got: list = []
            t0 = time.process_time()
            score_bag(src, None, p, on_verdict=got.append, progress=False)
            cpu = time.process_time() - t0
            scans = [v for v in got if v.scan is not None and v.detection]
            nv = sum(v.n_valid for v in scans)
            doc = {k: sum(v.detection[k].n_flagged for v in scans) / nv for k in MAPLESS}
            doc["masked"] = sum(v.n_masked for v in scans) / nv
            doc["scans"] = len(scans)
            doc["cpu_s"] = cpu
            out[key] = doc
            print(f"  score path {key}: {100 * doc['masked']:.2f} %", file=sys.stderr)
    return out


def print_score_path(doc: dict) -> None:
    print("| bag (sentinel score, deployment + the three) | scans | evidence | mirror | flicker "
          "| masked / valid beams | scoring CPU |")
    print("|---|---|---|---|---|---|---|")
    for key, d in doc.items():
        print(f"| {key} | {d['scans']} | "
              + " | ".join(f"{100 * d[k]:.2f} %" for k in (*MAPLESS, "masked"))
              + f" | {d['cpu_s']:.1f} s |")
    print()


def print_visible(doc: dict) -> None:
    print("| camera | R_cross clean | R_cross glass | AUROC R_cross | per-beam cross in FOV "
          "(P / R) | all beams (P / R) |")
    print("|---|---|---|---|---|---|")
    for preset, d in doc.items():
        f, a = d["cross_fov"], d["cross_all"]
        print(f"| {preset} | {d['r_cross_mean']['clean']:.3f} | "
              f"{d['r_cross_mean']['glass']:.3f} | {_f(d['auroc_r_cross'])} | "
              f"{_f(f['precision'])} / {_f(f['recall'])} | "
              f"{_f(a['precision'])} / {_f(a['recall'])} |")
    print()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=2)
    ap.add_argument("--quick", action="store_true", help="arena clean and glass only")
    ap.add_argument("--visible", action="store_true", help="also the visible-light camera")
    ap.add_argument("--json", help="write the numbers to this JSON file")
    ap.add_argument("--cost-only", type=float, metavar="S",
                    help="only the per-detector cost on the first S seconds of two runs")
    ap.add_argument("--score-path", action="store_true",
                    help="only the false alarms through sentinel score (clean bags, real ones)")
    a = ap.parse_args()
    print(f"load before: {os.getloadavg()[0]:.2f} (1 min), cores {os.cpu_count()}")
    if a.score_path:
        c = score_path(a.trials)
        print(f"load after: {os.getloadavg()[0]:.2f} (1 min)\n")
        print_score_path(c)
        return
    if a.cost_only:
        c = cost(a.cost_only)
        print(f"load after: {os.getloadavg()[0]:.2f} (1 min)\n")
        print_cost(c)
        return
    doc: dict = {"simulated": simulated(a.trials, a.quick), "real": real(),
                 "cost": cost(20.0)}
    if a.visible:
        doc["visible"] = visible(a.trials)
    print(f"load after: {os.getloadavg()[0]:.2f} (1 min)\n")
    print_simulated(doc["simulated"])
    print_real(doc["real"])
    print_cost(doc["cost"])
    if "visible" in doc:
        print_visible(doc["visible"])
    if a.json:
        Path(a.json).write_text(json.dumps(doc, indent=1))


if __name__ == "__main__":
    main()
