"""Single-scan glass and mirror cues (scan_glass, scan_mirror): a first pass without any map.

Parts, each printed as markdown for benchmarks/README.md:

1. Simulated runs written as bags and scored through the default path (`sentinel score`'s
   library call, the deployment profile, no map; the two single-scan detectors switched on
   if the profile leaves them off): the arena's glass, mirror and clean conditions and the
   office (office, clean), `--trials` each. Each run drives its world once: the whole run is a
   first pass. Per-beam precision (over every flagged returned beam) and recall (over the wrong
   returned beams of the failure: transmitted for glass, folded for mirrors; in the office by
   the material their first surface is) of each new detector, of the existing map-less union
   (evidence, mirror, flicker) and of all of them together; labels are the simulator's beam
   bookkeeping against its own opaque ray cast (as bench_mapless labels them).
2. Sensor variants (`--parts variants`): RPLidar A1 (360 beams, 1 deg, 5.5 Hz) and YDLidar X4
   (500 beams, 10 Hz) on the same worlds: the same numbers, direct detector calls.
3. The real recordings through the same path: the share of valid beams each detector flags.
4. Cost: each new detector alone per scan (wall p50 / p95, mean CPU), on the first 20 s of an
   arena mirror run and an office run (1800 beams) and on the real recordings.

    .venv/bin/python benchmarks/bench_single_scan.py [--trials N] [--parts sim,variants,real,cost]
        [--json F]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from sentinel_slam.core.detectors import build_detectors
from sentinel_slam.paper.analysis.detection import CAUSES, beam_labels
from sentinel_slam.paper.analysis.mapless import (
    MAPLESS,
    bag_contexts,
    run_contexts,
    surface_materials,
)
from sentinel_slam.params import Params, get_profile
from sentinel_slam.sim import simulate_run, write_bag
from sentinel_slam.sim.world import builtin_world

NEW = ("scan_glass", "scan_mirror")
SETS = (("arena", "glass"), ("arena", "mirror"), ("arena", "clean"), ("office", "office"),
        ("office", "clean"))
CAUSE_OF = {"glass": "transmitted", "mirror": "folded"}


def _real_dir() -> Path:
    env = os.environ.get("SENTINEL_REAL_DATA")
    return Path(env) if env else Path(__file__).resolve().parents[2] / "shared" / "data" / "real"


def default_path_params() -> Params:
    """The deployment profile with the two single-scan detectors on (whatever it says)."""
    return get_profile("deployment").with_values({f"detection.{k}.enabled": True for k in NEW})


def _f(x, nd=3):
    return "–" if x is None else f"{x:.{nd}f}"


def score_path_flags(bag: Path, params: Params) -> tuple[dict[int, dict[str, np.ndarray]],
                                                         dict[int, np.ndarray], float]:
    """Per scan stamp: each detector's flags through score_bag, the valid mask; CPU s."""
    from sentinel_slam.apps.scoring import score_bag

    got: list = []
    t0 = time.process_time()
    score_bag(bag, None, params, on_verdict=got.append, progress=False)
    cpu = time.process_time() - t0
    flags: dict[int, dict[str, np.ndarray]] = {}
    valid: dict[int, np.ndarray] = {}
    for v in got:
        if v.scan is None or not v.detection:
            continue
        n = v.scan.ranges.shape[0]
        st = int(v.scan.stamp_ns)
        flags[st] = {k: (r.flags if r.flags is not None else np.zeros(n, bool))
                     for k, r in v.detection.items()}
        valid[st] = v.valid if getattr(v, "valid", None) is not None else None
    return flags, valid, cpu


def _groups(flags: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    z = np.zeros_like(next(iter(flags.values())))
    old = z.copy()
    for k in MAPLESS:
        if k in flags:
            old |= flags[k]
    every = old.copy()
    for k in NEW:
        every |= flags[k]
    return {**{k: flags[k] for k in NEW}, "mapless (3)": old, "all five": every}


def run_counts(run, per_det: dict[str, np.ndarray]) -> dict:
    """tp / fp over every flagged returned beam, and caught / total wrong beams of each
    failure kind (by cause for the arena, by first-surface material everywhere)."""
    lab = beam_labels(run)
    mat, names = surface_materials(run)
    ret, wrong = lab.returned, lab.wrong
    out = {}
    for name, f in _groups(per_det).items():
        f = f & ret
        d = {"tp": int(np.count_nonzero(f & wrong)), "fp": int(np.count_nonzero(f & ~wrong)),
             "flagged": int(np.count_nonzero(f)), "returned": int(np.count_nonzero(ret))}
        for mi, m in enumerate(names):
            if m not in CAUSE_OF:
                continue
            w = wrong & (mat == mi) & (lab.cause == CAUSES.index(CAUSE_OF[m]))
            d[f"caught_{m}"] = int(np.count_nonzero(f & w))
            d[f"total_{m}"] = int(np.count_nonzero(w))
            d[f"flag_on_{m}"] = int(np.count_nonzero(f & (mat == mi)))
        out[name] = d
    return out


def _stack(run, flags_by_stamp: dict[int, dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    n = run.scans[0].ranges.shape[0]
    names = next(iter(flags_by_stamp.values())).keys()
    out = {}
    for k in names:
        rows = []
        for s in run.scans:
            fs = flags_by_stamp.get(int(s.stamp_ns))
            rows.append(fs[k] if fs is not None else np.zeros(n, bool))
        out[k] = np.vstack(rows)
    return out


def _merge(acc: dict, c: dict) -> None:
    for name, d in c.items():
        a = acc.setdefault(name, {})
        for k, v in d.items():
            a[k] = a.get(k, 0) + v


def simulated(trials: int) -> dict:
    p = default_path_params()
    out: dict = {}
    with tempfile.TemporaryDirectory() as tmp:
        for world, cond in SETS:
            acc: dict = {}
            for t in range(trials):
                t0 = time.perf_counter()
                w = builtin_world(world, cond).with_sensors(depth_enabled=False)
                run = simulate_run(w, t, 0)
                bag = write_bag(run, Path(tmp) / f"{world}_{cond}_{t}")
                flags, _, _ = score_path_flags(bag, p)
                _merge(acc, run_counts(run, _stack(run, flags)))
                print(f"  {world}/{cond}/{t}: {time.perf_counter() - t0:.1f} s", file=sys.stderr)
            out[f"{world}/{cond}"] = acc
    return out


def variants(trials: int) -> dict:
    """Other scanners on the same worlds: direct detector calls on the simulator's contexts."""
    out: dict = {}
    p = default_path_params()
    for preset in ("rplidar_a1", "ydlidar_x4"):
        for world, cond in SETS:
            acc: dict = {}
            for t in range(trials):
                w = builtin_world(world, cond).with_sensors(depth_enabled=False,
                                                            lidar_preset=preset)
                run = simulate_run(w, t, 0)
                dets = [d for d in build_detectors(p) if d.name in (*NEW, *MAPLESS)]
                rows: dict[str, list] = {d.name: [] for d in dets}
                for ctx in run_contexts(run, p):
                    for d in dets:
                        r = d.score(ctx)
                        rows[d.name].append(r.flags if r.flags is not None
                                            else np.zeros(ctx.n_beams, bool))
                _merge(acc, run_counts(run, {k: np.vstack(v) for k, v in rows.items()}))
                print(f"  {preset} {world}/{cond}/{t}", file=sys.stderr)
            out[f"{preset} {world}/{cond}"] = acc
    return out


def real() -> dict:
    p = default_path_params()
    out = {}
    for name in ("intel-lab", "aces3"):
        path = _real_dir() / name
        if not path.exists():
            print(f"  {name}: not present, skipped", file=sys.stderr)
            continue
        flags, _, cpu = score_path_flags(path, p)
        ctxs = {int(c.scan.stamp_ns): c for c in bag_contexts(path, p)}
        nv = 0
        cnt: dict[str, int] = {}
        scans_with: dict[str, int] = {}
        for st, fs in flags.items():
            c = ctxs.get(st)
            if c is None:
                continue
            nv += int(np.count_nonzero(c.valid))
            for k, f in _groups(fs).items():
                m = int(np.count_nonzero(f & c.valid))
                cnt[k] = cnt.get(k, 0) + m
                scans_with[k] = scans_with.get(k, 0) + int(m > 0)
        out[name] = {"scans": len(flags), "valid_beams": nv,
                     "share": {k: v / max(nv, 1) for k, v in cnt.items()},
                     "scans_with_flags": scans_with, "scoring_cpu_s": cpu}
        print(f"  real {name}", file=sys.stderr)
    return out


def _time(dets, ctxs) -> dict:
    out = {}
    for d in dets:
        for c in ctxs[:5]:
            d.score(c)
        wall = []
        t0 = time.process_time()
        for c in ctxs:
            s = time.perf_counter()
            d.score(c)
            wall.append(time.perf_counter() - s)
        cpu = (time.process_time() - t0) / max(len(ctxs), 1)
        out[d.name] = {"p50_ms": float(np.percentile(wall, 50) * 1e3),
                       "p95_ms": float(np.percentile(wall, 95) * 1e3),
                       "cpu_ms_mean": cpu * 1e3, "beams": int(ctxs[0].n_beams)}
    return out


def cost(seconds: float) -> dict:
    p = default_path_params()
    out = {}
    for world, cond in (("arena", "mirror"), ("office", "office")):
        w = builtin_world(world, cond).with_sensors(depth_enabled=False).with_duration(seconds)
        run = simulate_run(w, 0, 0)
        ctxs = list(run_contexts(run, p))
        out[f"{world}/{cond}"] = _time([d for d in build_detectors(p) if d.name in NEW], ctxs)
    for name in ("intel-lab", "aces3"):
        path = _real_dir() / name
        if path.exists():
            ctxs = list(bag_contexts(path, p))
            out[name] = _time([d for d in build_detectors(p) if d.name in NEW], ctxs)
    return out


def _pr(d: dict, kind: str | None) -> str:
    prec = d["tp"] / d["flagged"] if d["flagged"] else None
    rec = d[f"caught_{kind}"] / d[f"total_{kind}"] if kind and d.get(f"total_{kind}") else None
    return f"{_f(prec)} | {_f(rec)}"


def print_sim(doc: dict) -> None:
    print("| run set | detector | precision | recall glass | recall mirror | "
          "flagged / returned |")
    print("|---|---|---|---|---|---|")
    for key, acc in doc.items():
        for name, d in acc.items():
            prec = d["tp"] / d["flagged"] if d["flagged"] else None
            rg = (d["caught_glass"] / d["total_glass"]) if d.get("total_glass") else None
            rm = (d["caught_mirror"] / d["total_mirror"]) if d.get("total_mirror") else None
            print(f"| {key} | {name} | {_f(prec)} | {_f(rg)} | {_f(rm)} | "
                  f"{100 * d['flagged'] / max(d['returned'], 1):.2f} % |")
    print()


def print_real(doc: dict) -> None:
    names = (*NEW, "mapless (3)", "all five")
    print("| recording | scans | valid beams | " + " | ".join(names) + " |")
    print("|---|---|---|" + "---|" * len(names))
    for key, d in doc.items():
        print(f"| {key} | {d['scans']} | {d['valid_beams']} | "
              + " | ".join(f"{100 * d['share'].get(k, 0):.3f} % "
                           f"({d['scans_with_flags'].get(k, 0)} scans)" for k in names)
              + " |")
    print()


def print_cost(doc: dict) -> None:
    print("| scene | beams | detector | wall p50 | wall p95 | CPU mean |")
    print("|---|---|---|---|---|---|")
    for scene, d in doc.items():
        for k, c in d.items():
            print(f"| {scene} | {c['beams']} | {k} | {c['p50_ms']:.3f} ms | "
                  f"{c['p95_ms']:.3f} ms | {c['cpu_ms_mean']:.3f} ms |")
    print()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=2)
    ap.add_argument("--parts", default="sim,real,cost",
                    help="comma-separated parts: sim, variants, real, cost")
    ap.add_argument("--json", help="write the numbers to this JSON file")
    a = ap.parse_args()
    parts = set(a.parts.split(","))
    print(f"load before: {os.getloadavg()[0]:.2f} (1 min), cores {os.cpu_count()}")
    doc: dict = {}
    if "sim" in parts:
        doc["simulated"] = simulated(a.trials)
    if "variants" in parts:
        doc["variants"] = variants(a.trials)
    if "real" in parts:
        doc["real"] = real()
    if "cost" in parts:
        doc["cost"] = cost(20.0)
    print(f"load after: {os.getloadavg()[0]:.2f} (1 min)\n")
    if "simulated" in doc:
        print_sim(doc["simulated"])
    if "variants" in doc:
        print_sim(doc["variants"])
    if "real" in doc:
        print_real(doc["real"])
    if "cost" in doc:
        print_cost(doc["cost"])
    if a.json:
        Path(a.json).write_text(json.dumps(doc, indent=1))


if __name__ == "__main__":
    main()
