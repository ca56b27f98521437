"""Real buildings: share of clean scans the gate does not pass, per profile and building.

    .venv/bin/python benchmarks/bench_real_buildings.py [--data DIR] [--false-alarm 0.05]

Reads the two clean real recordings (the folder ``$SENTINEL_REAL_DATA`` names, or
``--data``): Intel Research Lab (910 scans) and UT Austin ACES (440 scans), LiDAR-only. Every
number is measured by running the bag through the engine (``score_bag``), never by a replay.

Rows per building:

- ``paper``: the paper's method exactly.
- ``deployment``: the deployment profile, nothing learned from this building.
- ``deployment, hysteresis in frames``: the same with the gate's 5 / 10 frames instead of the
  paper's time constants 0.5 s / 1.0 s (the profile before the gate took seconds).
- ``deployment + online adaptation``: the same with ``adaptation.enabled`` (warm-up baseline).
- ``calibrated on <other>``: ``sentinel calibrate`` (base deployment, its default: pass_above
  never above the base's) on the other building: leave one building out.
- ``calibrated on <other> --tighten``: the same with pass_above learned freely.
- ``calibrated on 1st half --tighten``: calibrated (freely) on the first half of this
  recording (by time), measured on the second half only.
- ``paper, calibrated on <other> --tighten``: the same with the paper profile as the base.

``--worlds`` also scores the simulator's other clean worlds (buildings the profile was not
derived from: long corridors, a corridor with doorways, a round room, an office; one run each,
LiDAR-only) with the paper profile, the deployment profile and the deployment profile with
today's derived rel_var_max (3.05), to check the shipped 3.2 where nobody tuned it.

``--derive`` also prints the derivation of the deployment profile's rel_var_max from the clean
simulated arena (needs the simulator): var_max x median var(ln b) / median var(b).

Columns: not passed = share of clean scans whose gate state is not PASS; split into "score"
(the scan's own R <= pass_above) and "held" (R passed but the gate was still in REJECT after a
watchdog dropout: 10 frames to restore with the paper's counts, 1 s = 2 frames at 3 s per scan
with the deployment profile's). The scans' own score is what the profile and calibration
control; "held" is what the recording's gaps cause.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "src"))

from sentinel_slam.apps.calibrate import collect, learn  # noqa: E402
from sentinel_slam.apps.scoring import score_bag  # noqa: E402
from sentinel_slam.params import DEFAULT_PROFILE, Params, get_profile  # noqa: E402
from sentinel_slam.types import GateState, VerdictKind  # noqa: E402

BUILDINGS = {"intel-lab": "Intel Research Lab", "aces3": "UT Austin ACES"}


def data_dir(arg: str | None) -> Path:
    if arg:
        return Path(arg)
    env = os.environ.get("SENTINEL_REAL_DATA")
    return Path(env) if env else REPO.parent / "shared" / "data" / "real"


def measure(bag: Path, params: Params, after_ns: int | None = None) -> dict[str, float]:
    """Run `bag` through the engine; shares over the scans stamped at or after `after_ns`."""
    rows: list[tuple[bool, bool]] = []

    def on(v) -> None:
        if v.kind is VerdictKind.SCAN and (after_ns is None or v.stamp_ns >= after_ns):
            rows.append((v.gate is not GateState.PASS, v.r <= params.gate.pass_above))

    score_bag(bag, None, params, lidar_only=True, on_verdict=on, progress=False)
    a = np.array(rows, dtype=bool).reshape(-1, 2)
    n = a.shape[0]
    notp, own = a[:, 0], a[:, 1]
    return {"n": n, "total": notp.mean(), "score": (notp & own).mean(),
            "held": (notp & ~own).mean()}


def first_half_cut_ns(bag: Path) -> int:
    """Header stamp of the scan at the middle of the recording (by arrival order)."""
    stamps: list[int] = []
    score_bag(bag, None, get_profile("paper"), lidar_only=True, progress=False,
              on_verdict=lambda v: stamps.append(v.stamp_ns) if v.kind is VerdictKind.SCAN
              else None)
    return stamps[len(stamps) // 2]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", default=None)
    ap.add_argument("--false-alarm", type=float, default=0.05)
    ap.add_argument("--derive", action="store_true", help="also derive rel_var_max (simulator)")
    ap.add_argument("--trials", type=int, default=3, help="arena trials for --derive")
    ap.add_argument("--worlds", action="store_true",
                    help="also score the simulator's other clean worlds (unseen buildings)")
    args = ap.parse_args()
    root = data_dir(args.data)
    bags = {k: root / k for k in BUILDINGS if (root / k).exists()}
    if len(bags) < 2:
        print(f"real recordings not found under {root}", file=sys.stderr)
        return 1
    fa = args.false_alarm
    t0 = time.perf_counter()
    paper, deploy = get_profile("paper"), get_profile("deployment")
    stats = {b: {base: collect([p], get_profile(base), lidar_only=True, progress=False)[0]
                 for base in ("paper", "deployment")} for b, p in bags.items()}
    rows = []
    for b, path in bags.items():
        other = next(o for o in bags if o != b)
        cal_other = learn([stats[other]["deployment"]], deploy, fa, tighten=True)
        cal_other_paper = learn([stats[other]["paper"]], paper, fa, tighten=True)
        first, _rest = stats[b]["deployment"].split(0.5)
        cal_half = learn([first], deploy, fa, tighten=True)
        cal_other_default = learn([stats[other]["deployment"]], deploy, fa)
        cut = first_half_cut_ns(path)
        cases = [
            ("paper", paper, None),
            ("deployment" + (" (shipping default)" if DEFAULT_PROFILE == "deployment" else ""),
             deploy, None),
            ("deployment, hysteresis in frames (5 / 10)",
             deploy.with_values({"gate.reject_after_s": 0.0, "gate.restore_after_s": 0.0}),
             None),
            ("deployment + online adaptation (warm-up 30 s)",
             deploy.with_values({"adaptation.enabled": True}), None),
            (f"deployment, calibrated on {other} (default)", cal_other_default.params, None),
            (f"deployment, calibrated on {other} --tighten", cal_other.params, None),
            ("deployment, calibrated on 1st half -> 2nd half --tighten", cal_half.params, cut),
            (f"paper, calibrated on {other} --tighten", cal_other_paper.params, None),
        ]
        for name, params, after in cases:
            m = measure(path, params, after)
            rows.append((BUILDINGS[b], name, m, params))
    print("| building | profile | scans | not passed | by own score | held after dropout |"
          " pass_above | limit |")
    print("|---|---|---|---|---|---|---|---|")
    for bname, name, m, p in rows:
        g = p.geometric
        lim = (f"var_max {g.var_max:.3g}" if g.variance_model == "absolute"
               else f"rel_var_max {g.rel_var_max:.3g} ({g.variance_model})")
        print(f"| {bname} | {name} | {m['n']} | {100 * m['total']:.1f}% | "
              f"{100 * m['score']:.1f}% | {100 * m['held']:.1f}% | {p.gate.pass_above:.3f} | "
              f"{lim}, floor {g.validity_floor:.3f} |")
    print(f"\nfalse-alarm target {fa}; {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    if args.derive:
        derive(args.trials)
    if args.worlds:
        unseen_worlds()
    return 0


UNSEEN = (("corridor_long", "plain"), ("corridor_doors", "plain"), ("round_room", "plain"),
          ("office", "clean"))


def unseen_worlds() -> None:
    """Share of clean simulated scans not passed in worlds nobody tuned the profile on."""
    from sentinel_slam.core import score_batch
    from sentinel_slam.sim import builtin_world, simulate_run
    from sentinel_slam.types import GateState

    deploy = get_profile("deployment")
    cases = [("paper", get_profile("paper")), ("deployment (rel_var_max 3.2)", deploy),
             ("deployment, rel_var_max 3.05", deploy.with_values(
                 {"geometric.rel_var_max": 3.05}))]
    print("\n| world (clean) | profile | scans | not passed | by own score | median R_geo |")
    print("|---|---|---|---|---|---|")
    for name, cond in UNSEEN:
        world = builtin_world(name, condition=cond).with_sensors(depth_enabled=False)
        run = simulate_run(world, trial=0, seed=0)
        for label, params in cases:
            res = score_batch(run.scans, params)
            scan = res.is_scan
            notp = float(np.mean(res.gate[scan] != GateState.PASS.value))
            own = float(np.mean(res.r[scan] <= params.gate.pass_above))
            print(f"| {name} ({cond}) | {label} | {int(scan.sum())} | {100 * notp:.1f}% | "
                  f"{100 * own:.1f}% | {float(np.median(res.r_geo[scan])):.3f} |")


def derive(trials: int) -> None:
    """rel_var_max = the paper's var_max expressed in the scale-free statistic: the value that
    gives the clean paper arena the same median variance score s as the paper profile."""
    from sentinel_slam.core import score_geometric
    from sentinel_slam.sim import builtin_world, simulate_run

    g = get_profile("paper").with_values({"geometric.variance_model": "log"}).geometric
    var, logvar = [], []
    for trial in range(trials):
        run = simulate_run(builtin_world("arena", condition="clean"), trial=trial, seed=0)
        for sc in run.scans:
            res, _ = score_geometric(sc, g)
            var.append(res.variance)
            logvar.append(res.dispersion)
    mv, ml = float(np.median(var)), float(np.median(logvar))
    vm = get_profile("paper").geometric.var_max
    print(f"\nclean arena ({trials} trial(s), {len(var)} scans): median var {mv:.4f} m^2, "
          f"median var(ln b) {ml:.4f}; var_max / median var = {vm / mv:.2f}; "
          f"rel_var_max = {vm:g} x {ml:.4f} / {mv:.4f} = {vm * ml / mv:.3f}")


if __name__ == "__main__":
    sys.exit(main())
