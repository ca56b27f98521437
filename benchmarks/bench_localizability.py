"""Localizability: flagged shares in simulated corridors / rooms and in two real buildings, a
scan-matching second opinion on the real flags, and the detector's cost per scan.

    .venv/bin/python benchmarks/bench_localizability.py [--sim] [--real] [--cost]
        [--trials 2] [--data DIR] [--figures docs/figures]

With no part named, all three run. Every number is measured here, nothing is replayed.

- ``--sim``: the built-in worlds corridor_long (30 m x 2 m, ends out of range), corridor_doors
  (the same with a doorway every 3 m on each side), round_room (radius 3 m), the paper's arena
  (clean) and the office world when one ships; the detector on every scan of ``--trials`` runs
  each (shipping profile, localizability enabled). Reports the flagged share, the share whose
  degenerate direction lies within 10 deg of the corridor's axis (ground-truth heading), the
  share flagged in heading, and for corridor_doors the flagged share by how many beams hit a
  door jamb (the simulator's per-beam first surface). Figure: the score along the corridors.
- ``--real``: the two real recordings (``$SENTINEL_REAL_DATA``,
  ``--data``): flagged share, a figure of where in the building the flags fall, and the second
  opinion: point-to-line ICP of each scan against the previous one, started from the wheel
  odometry's motion, compared with the motion of the corrected poses in the bag's TF; for the
  scans flagged in translation, the ICP error along the flagged direction vs across it.
- ``--cost``: microseconds per scan of the detector (median of repeated calls) on an 1800-beam
  corridor scan and a 181-beam real scan; `uptime` load printed beside it.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "src"))

from sentinel_slam.core.detectors import ScanContext  # noqa: E402
from sentinel_slam.core.detectors.localizability import Localizability  # noqa: E402
from sentinel_slam.core.geometric import effective_limits, score_geometric  # noqa: E402
from sentinel_slam.params import DEFAULT_PROFILE, Params, get_profile  # noqa: E402

BUILDINGS = {"intel-lab": "Intel Research Lab", "aces3": "UT Austin ACES"}
SIM_WORLDS = ("corridor_long", "corridor_doors", "round_room", "arena", "office")


def load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def detector_params() -> Params:
    return get_profile(DEFAULT_PROFILE).with_values({"detection.localizability.enabled": True})


def context(scan, params: Params) -> ScanContext:
    _, valid = score_geometric(scan, params.geometric)
    return ScanContext(scan, valid, effective_limits(scan, params.geometric))


def evaluate(det: Localizability, scan, params: Params):
    return det.evaluate(context(scan, params))


def wrap180(deg):
    return (np.asarray(deg) + 90.0) % 180.0 - 90.0


# --------------------------------------------------------------------------- simulation


def run_sim(trials: int, fig_dir: Path | None) -> None:
    from sentinel_slam.sim import BUILTIN_WORLDS, builtin_world, simulate_run

    params = detector_params()
    det = Localizability(params)
    print("\n### Simulated worlds\n")
    print("| world | scans | flagged | direction within 10 deg of the corridor axis "
          "| flagged in heading | median score |")
    print("|---|---|---|---|---|---|")
    along: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    jamb_rows: list[tuple[int, bool]] = []
    for name in SIM_WORLDS:
        if name not in BUILTIN_WORLDS:
            continue
        world = builtin_world(name)
        scores, dir_ok, yaw_weak, xs = [], [], [], []
        jamb_ids = np.array([i for i, w in enumerate(world.walls) if "jamb" in w.name])
        jamb_mid = np.array([0.5 * (np.asarray(world.walls[i].p0) + np.asarray(world.walls[i].p1))
                             for i in jamb_ids]).reshape(-1, 2)
        for trial in range(trials):
            run = simulate_run(world, trial=trial, seed=0)
            for k, scan in enumerate(run.scans):
                res = evaluate(det, scan, params)
                pose = run.scan_poses[k]
                axis_deg = -math.degrees(pose.yaw)  # the map's x axis in the laser frame
                scores.append(res.score)
                yaw_weak.append(res.yaw_weak)
                if res.degenerate and not res.yaw_weak:
                    dir_ok.append(abs(wrap180(res.degenerate_dir_deg - axis_deg)) <= 10.0)
                else:
                    dir_ok.append(False)
                xs.append(pose.x)
                if jamb_ids.size:
                    n_jamb = int(np.count_nonzero(np.isin(run.beam_surfaces[k], jamb_ids)
                                                  & np.isfinite(scan.ranges)))
                    d = float(np.min(np.hypot(jamb_mid[:, 0] - pose.x, jamb_mid[:, 1] - pose.y)))
                    jamb_rows.append((n_jamb, d, res.degenerate))
        s = np.array(scores)
        flagged = s < 1.0
        corridor = name.startswith("corridor")
        dir_txt = f"{100 * np.mean(dir_ok):.1f}%" if corridor else "-"
        print(f"| {name} | {s.size} | {100 * flagged.mean():.1f}% | {dir_txt} | "
              f"{100 * np.mean(yaw_weak):.1f}% | {np.median(s):.2f} |")
        if corridor:
            along[name] = (np.array(xs), s)
    if jamb_rows:
        a = np.array(jamb_rows)
        print("\ncorridor_doors, flagged share by door-jamb returns in the scan:\n")
        print("| jamb returns | scans | flagged |")
        print("|---|---|---|")
        for lo, hi in ((0, 0), (1, 4), (5, 19), (20, 10**6)):
            sel = (a[:, 0] >= lo) & (a[:, 0] <= hi)
            label = f"{lo}" if lo == hi else (f">= {lo}" if hi > 10**5 else f"{lo}-{hi}")
            share = f"{100 * a[sel, 2].mean():.1f}%" if sel.any() else "-"
            print(f"| {label} | {int(sel.sum())} | {share} |")
        print("\ncorridor_doors, flagged share by distance from the robot to the nearest jamb:\n")
        print("| nearest jamb | scans | flagged |")
        print("|---|---|---|")
        for lo, hi in ((0, 2), (2, 4), (4, 6), (6, 8), (8, 10), (10, 100)):
            sel = (a[:, 1] >= lo) & (a[:, 1] < hi)
            share = f"{100 * a[sel, 2].mean():.1f}%" if sel.any() else "-"
            print(f"| {lo}-{hi} m | {int(sel.sum())} | {share} |")
    if fig_dir is not None and along:
        plot_corridors(along, fig_dir / "localizability_corridor.png")


def plot_corridors(along, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 3.2))
    for name, (x, s) in along.items():
        ax.plot(x, s, ".", ms=3, label=name)
    ax.axhline(1.0, color="0.6", lw=0.8)
    ax.axvline(15.0, color="tab:orange", lw=0.8, ls="--")
    ax.text(15.2, 0.5, "corridor_doors: a doorway\nevery 3 m from here", fontsize=8,
            color="tab:orange")
    ax.set_xlabel("robot position along the corridor (m)")
    ax.set_ylabel("localizability")
    ax.set_ylim(-0.05, 1.05)
    ax.set_title("Localizability along a 30 m x 2 m corridor (1 = the scan fixes the pose)")
    ax.legend(loc="center right")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    print(f"\nfigure: {path.relative_to(REPO) if path.is_relative_to(REPO) else path}")


# --------------------------------------------------------------------------- real recordings


def read_recording(bag: Path):
    """Scans in bag order with the laser pose in map and odom frames at each stamp."""
    from sentinel_slam.ros.bag import BagReader
    from sentinel_slam.ros.messages import msg_to_scan, tfmsg_to_transforms

    scans, tf = [], {}
    with BagReader(bag) as rd:
        conns = rd.connections_for(["/scan", "/tf"])
        for raw in rd.messages(conns):
            msg = rd.deserialize(raw)
            if raw.topic == "/scan":
                scans.append(msg_to_scan(msg))
            else:
                for stamp, tr in tfmsg_to_transforms(msg):
                    tf.setdefault(stamp, {})[(tr.target, tr.source)] = planar(tr)
    out = []
    for s in scans:
        e = tf.get(int(s.stamp_ns), {})
        if ("map", "odom") in e and ("odom", "base_link") in e:
            out.append((s, compose(e[("map", "odom")], e[("odom", "base_link")]),
                        e[("odom", "base_link")]))
    return out


def planar(tr) -> np.ndarray:
    m = tr.matrix
    return np.array([m[0, 3], m[1, 3], math.atan2(m[1, 0], m[0, 0])])


def compose(a, b):
    c, s = math.cos(a[2]), math.sin(a[2])
    return np.array([a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1],
                     math.remainder(a[2] + b[2], 2 * math.pi)])


def relative(a, b):
    c, s = math.cos(a[2]), math.sin(a[2])
    dx, dy = b[0] - a[0], b[1] - a[1]
    return np.array([c * dx + s * dy, -s * dx + c * dy, math.remainder(b[2] - a[2], 2 * math.pi)])


def scan_points(scan) -> np.ndarray:
    r = np.asarray(scan.ranges, dtype=np.float64)
    ok = np.isfinite(r) & (r > scan.range_min) & (r < scan.range_max)
    a = scan.angles()[ok]
    return np.column_stack((r[ok] * np.cos(a), r[ok] * np.sin(a)))


def icp_point_to_line(src: np.ndarray, dst: np.ndarray, init: np.ndarray,
                      iterations: int = 40, max_dist_m: float = 0.5) -> np.ndarray | None:
    """Pose of `src`'s frame in `dst`'s frame minimising point-to-line distances (Gauss-Newton,
    normals of `dst` from its 2 nearest neighbours); None when too little overlaps."""
    from scipy.spatial import cKDTree

    tree = cKDTree(dst)
    _, nn = tree.query(dst, k=3)
    d = dst[nn[:, 2]] - dst[nn[:, 1]]
    nrm = np.column_stack((-d[:, 1], d[:, 0]))
    nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-12)
    pose = np.array(init, dtype=np.float64)
    for _ in range(iterations):
        c, s = math.cos(pose[2]), math.sin(pose[2])
        p = src @ np.array([[c, s], [-s, c]]) + pose[:2]
        dist, j = tree.query(p, distance_upper_bound=max_dist_m)
        ok = np.isfinite(dist)
        if np.count_nonzero(ok) < 20:
            return None
        q, n, pp, ps = dst[j[ok]], nrm[j[ok]], p[ok], src[ok]
        res = np.einsum("ij,ij->i", pp - q, n)
        dp = np.column_stack((-s * ps[:, 0] - c * ps[:, 1], c * ps[:, 0] - s * ps[:, 1]))
        jac = np.column_stack((n, np.einsum("ij,ij->i", dp, n)))
        step = np.linalg.lstsq(jac, -res, rcond=None)[0]
        pose += step
        if np.hypot(step[0], step[1]) < 1e-5 and abs(step[2]) < 1e-6:
            break
    return pose


def run_real(root: Path, fig_dir: Path | None) -> None:
    params = detector_params()
    det = Localizability(params)
    print("\n### Real recordings (SICK LMS, 181 beams over the front half-plane)\n")
    print("| building | scans | flagged | of them in heading | flagged, translation: median ICP "
          "error along / across the flagged direction (pairs) | unflagged: median ICP error "
          "(pairs) |")
    print("|---|---|---|---|---|---|")
    for key, label in BUILDINGS.items():
        bag = root / key
        if not bag.exists():
            print(f"| {label} | not found | | | | |")
            continue
        rec = read_recording(bag)
        results = [evaluate(det, s, params) for s, _, _ in rec]
        flagged = np.array([r.degenerate for r in results])
        yaw = np.array([r.yaw_weak for r in results])
        along, across, clean_err = [], [], []
        for k in range(1, len(rec)):
            (s0, m0, o0), (s1, m1, o1) = rec[k - 1], rec[k]
            truth = relative(m0, m1)          # scan k's laser frame in scan k-1's
            init = relative(o0, o1)           # what the wheels say
            est = icp_point_to_line(scan_points(s1), scan_points(s0), init)
            if est is None:
                continue
            # the error expressed in scan k's frame, where its flagged direction lives
            err = relative(truth, est)
            r = results[k]
            if r.degenerate and not r.yaw_weak:
                a = math.radians(r.degenerate_dir_deg)
                u = np.array([math.cos(a), math.sin(a)])
                along.append(abs(err[:2] @ u))
                across.append(abs(err[0] * -u[1] + err[1] * u[0]))
            elif not r.degenerate:
                clean_err.append(math.hypot(err[0], err[1]))
        ratio = (f"{100 * np.median(along):.1f} / {100 * np.median(across):.1f} cm "
                 f"({len(along)})" if along else "-")
        clean = f"{100 * np.median(clean_err):.1f} cm ({len(clean_err)})" if clean_err else "-"
        print(f"| {label} | {len(rec)} | {100 * flagged.mean():.1f}% | "
              f"{100 * (yaw & flagged).sum() / max(flagged.sum(), 1):.0f}% | {ratio} | {clean} |")
        if fig_dir is not None:
            plot_building(label, rec, results, fig_dir / f"localizability_{key}.png")


def plot_building(label, rec, results, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 7))
    pts = []
    for s, m, _ in rec[::2]:
        p = scan_points(s)
        p = p[np.hypot(p[:, 0], p[:, 1]) < 20.0]
        c, sn = math.cos(m[2]), math.sin(m[2])
        pts.append(p @ np.array([[c, sn], [-sn, c]]) + m[:2])
    allp = np.vstack(pts)
    ax.plot(allp[:, 0], allp[:, 1], ",", color="0.6")
    pose = np.array([m for _, m, _ in rec])
    ok = np.array([not r.degenerate for r in results])
    ax.plot(pose[ok, 0], pose[ok, 1], ".", ms=3, color="tab:blue", label="constrained")
    yaw = np.array([r.yaw_weak for r in results])
    trans = ~ok & ~yaw
    ax.plot(pose[trans, 0], pose[trans, 1], "o", ms=4, color="tab:red",
            label="degenerate (line: free direction)")
    ax.plot(pose[yaw, 0], pose[yaw, 1], "s", ms=4, color="tab:orange",
            label="degenerate in heading")
    for k in np.flatnonzero(trans):
        a = pose[k, 2] + math.radians(results[k].degenerate_dir_deg)
        dx, dy = 1.0 * math.cos(a), 1.0 * math.sin(a)
        ax.plot([pose[k, 0] - dx, pose[k, 0] + dx], [pose[k, 1] - dy, pose[k, 1] + dy],
                color="tab:red", lw=0.8)
    share = 100 * np.mean([r.degenerate for r in results])
    ax.set_title(f"{label}: {share:.1f}% of scans do not fix the pose")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    print(f"figure: {path.relative_to(REPO) if path.is_relative_to(REPO) else path}")


# --------------------------------------------------------------------------- cost


def time_calls(det, ctx, repeat: int) -> float:
    for _ in range(50):
        det.evaluate(ctx)
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        det.evaluate(ctx)
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts)) * 1e6


def run_cost(root: Path, repeat: int) -> None:
    from sentinel_slam.core import kernels
    from sentinel_slam.sim import builtin_world, simulate_run

    params = detector_params()
    det = Localizability(params)
    print("\n### Cost per scan\n")
    print("| scan | beams | median us per scan, compiled | numpy path | load (1/5/15 min) |")
    print("|---|---|---|---|---|")
    run = simulate_run(builtin_world("corridor_long"), trial=0, seed=0)
    cases = [("corridor_long (simulated A2M12)", run.scans[len(run.scans) // 2]),
             ("arena (simulated A2M12)", simulate_run(builtin_world("arena")).scans[100])]
    bag = root / "intel-lab"
    if bag.exists():
        cases.append(("Intel Research Lab (SICK)", read_recording(bag)[100][0]))
    for label, scan in cases:
        ctx = context(scan, params)
        us = {}
        for be in ("numba", "numpy"):
            with kernels.use(be):
                us[be] = time_calls(det, ctx, repeat)
        print(f"| {label} | {scan.n_beams} | {us['numba']:.0f} ({kernels.backend()}) | "
              f"{us['numpy']:.0f} | {load()} |")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sim", action="store_true")
    ap.add_argument("--real", action="store_true")
    ap.add_argument("--cost", action="store_true")
    ap.add_argument("--trials", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=2000)
    ap.add_argument("--data", default=None)
    ap.add_argument("--figures", default=str(REPO / "docs" / "figures"),
                    help="where the figures go ('' = none)")
    args = ap.parse_args()
    everything = not (args.sim or args.real or args.cost)
    root = Path(args.data or os.environ.get("SENTINEL_REAL_DATA")
                or REPO.parent / "shared" / "data" / "real")
    fig_dir = Path(args.figures) if args.figures else None
    print(f"load before: {load()}")
    t0 = time.perf_counter()
    if args.sim or everything:
        run_sim(args.trials, fig_dir)
    if args.real or everything:
        run_real(root, fig_dir)
    if args.cost or everything:
        run_cost(root, args.repeat)
    print(f"\n{time.perf_counter() - t0:.0f} s, load after: {load()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
