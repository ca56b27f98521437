"""`sentinel experiment`: the paper's evaluation on the built-in arena, end to end."""

from __future__ import annotations

import argparse
import os
import sys
import time

from ..errors import InputError
from .options import add_params_options, params_from_args

# The paper's experiment runs the paper's parameters unless told otherwise, whatever the
# shipping default: it reproduces the paper.
EXPERIMENT_PROFILE = "paper"


# the line `sentinel --help` lists (without registering the command: see cli)
HELP = "run the paper's experiment on the simulated arena and write the report"


def register(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    from ..paper.experiment import CONDITIONS

    p = sub.add_parser(
        "experiment",
        help=HELP,
        description="Five conditions x N trials on the built-in arena (the paper's setup), scored "
        "with SENTINEL; writes summary.json, pertile.csv, scans.csv, report.md, figures/ and "
        "params.yaml into --out.",
    )
    p.add_argument("--out", required=True, metavar="DIR", help="output directory (must not exist)")
    p.add_argument("--trials", type=int, default=10, metavar="N", help="trials per condition")
    p.add_argument("--conditions", default=",".join(CONDITIONS), metavar="LIST",
                   help=f"comma-separated subset of {','.join(CONDITIONS)}")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="experiment seed")
    p.add_argument("--jobs", type=int, default=None, metavar="J",
                   help="worker processes (default: all cores); results do not depend on it")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="seconds per run (default: the world's, 60 s)")
    p.add_argument("--corridor-trials", type=int, default=1, metavar="N",
                   help="runs of the corridor scenario (acrylic sheets); 0 to skip")
    p.add_argument("--bags", action="store_true", help="also keep each run as a bag in DIR/bags/")
    p.add_argument("--depth-preset", default=None, metavar="NAME",
                   help="depth camera preset (default: the world's; d435i_848x480 is the "
                   "paper's resolution)")
    p.add_argument("--depth-model", default=None, metavar="MODEL",
                   help="how the depth camera sees mirror and foil: 'paper' (correctly, the "
                   "paper's claim) or 'literature' (ghosts and holes); default: the world's")
    add_params_options(p, default_profile=EXPERIMENT_PROFILE,
                       why_default="the paper's experiment, whatever the shipping default")
    p.add_argument("--compare-profiles", default="paper,deployment", metavar="LIST",
                   help="profiles also scored on the same simulated scans and shown side by "
                   "side in the report (those equal to the run's parameters are skipped; "
                   "'none' for no comparison)")
    p.add_argument("--evaluate", action="store_true",
                   help="also run the downstream evaluation (sentinel evaluate) on the same "
                   "runs into DIR/evaluation/ and append its section to the report")
    p.add_argument("--detection-trials", type=int, default=3, metavar="N",
                   help="evaluate the in-scan detectors on the first N trials of each condition "
                        "(default 3; 0 = all trials)")
    p.add_argument("--no-mapless", dest="mapless", action="store_false",
                   help="skip the map-less detectors (evidence grid, mirror symmetry, flicker), "
                        "which are otherwise evaluated on the detection trials beside the "
                        "map-aware mask (about 8 s of the experiment on two cores)")
    p.add_argument("--mapless", dest="mapless", action="store_true", default=True,
                   help=argparse.SUPPRESS)  # the earlier switch, now the default
    p.add_argument("--no-detection", action="store_true",
                   help="skip the in-scan detection scores (they add a second engine "
                   "per arena run)")
    p.add_argument("--no-sensitivity", action="store_true",
                   help="skip the sensitivity sweep of alpha, the variance limit, beta and the "
                   "gate thresholds (one vectorised pass over the verdicts)")
    p.add_argument("--real-data", default=None, metavar="DIR",
                   help="folder of real, clean building recordings (one bag per building) for "
                   "the sweep's false-alarm share, scored LiDAR-only (default: "
                   "$SENTINEL_REAL_DATA when set, else none)")
    p.add_argument("--force", action="store_true", help="replace an existing DIR")
    p.add_argument("--quiet", action="store_true",
                   help="no progress (default: a bar on a terminal, a line every few seconds "
                        "with the ETA in a log)")
    return p


def run(args: argparse.Namespace) -> int:
    from ..atomic import atomic_dir, check_output
    from ..paper.experiment import (
        ExperimentConfig,
        analyse,
        cpu_count,
        plan,
        run_tasks,
        write_outputs,
    )
    from ..progress import progress

    conditions = tuple(c.strip() for c in args.conditions.split(",") if c.strip())
    compare = tuple(c.strip() for c in args.compare_profiles.split(",") if c.strip())
    config = ExperimentConfig(
        conditions=conditions, trials=args.trials, seed=args.seed, duration_s=args.duration,
        corridor_trials=args.corridor_trials, bags=args.bags, depth_preset=args.depth_preset,
        depth_model=args.depth_model,
        compare_profiles=() if compare == ("none",) else compare,
        detection=not args.no_detection,
        mapless=args.mapless,
        detection_trials=args.detection_trials or None,
        sensitivity=not args.no_sensitivity,
        real_data=args.real_data or os.environ.get("SENTINEL_REAL_DATA") or None,
    )
    if args.jobs is not None and args.jobs < 1:
        raise InputError(f"--jobs must be at least 1, got {args.jobs}")
    params = params_from_args(args)
    plan(config, params)  # validate before touching the output
    check_output(args.out, args.force)
    t0 = time.perf_counter()
    with atomic_dir(args.out, force=args.force) as tmp:
        bag_dir = None
        if config.bags:
            bag_dir = tmp / "bags"
            bag_dir.mkdir()
        tasks = plan(config, params, bag_dir)
        with progress(len(tasks), "runs", "run", False if args.quiet else None,
                      prefix="sentinel experiment") as bar:
            outputs = run_tasks(tasks, args.jobs, progress=lambda o: bar.update(1))
        t_runs = time.perf_counter() - t0
        if not args.quiet:  # the analysis and figures take a while more: not silent
            print(f"sentinel experiment: {len(tasks)} runs done in {t_runs:.0f} s; analysing "
                  "(tables, detection, sensitivity, figures)", file=sys.stderr, flush=True)
        result = analyse(outputs, config, params)
        write_outputs(result, tmp, jobs=args.jobs or cpu_count())
        if args.evaluate:
            from ..paper.evaluation.outputs import append_to_experiment

            append_to_experiment(tmp, config.conditions, config.trials, config.seed,
                                 config.duration_s, params, args.jobs)
    s = result.summary
    sep = s["separation"]
    agree = s["comparison"]["state_agreement"]
    print(
        f"sentinel experiment: {len(tasks)} runs, {s['scans']} scans in "
        f"{time.perf_counter() - t0:.1f} s (runs {t_runs:.1f} s); state agreement with the paper "
        f"{agree['agree']}/{agree['of']}; separation "
        f"{'n/a' if sep is None else f'{sep:.2f}x'} (paper 3.8x); report: {args.out}/report.md",
        file=sys.stderr,
    )
    return 0
