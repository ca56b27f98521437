"""`sentinel evaluate`: downstream localisation and map quality, raw vs gated vs odometry."""

from __future__ import annotations

import argparse
import sys
import time

from ..errors import InputError
from .options import add_params_options, params_from_args

# The evaluation runs the paper's simulated arena, so it scores with the paper's parameters
# unless told otherwise, like `sentinel experiment`.
EVALUATE_PROFILE = "paper"


# the line `sentinel --help` lists (without registering the command: see cli)
HELP = "localise and map the simulated runs from raw, gated and odometry-only input"


def register(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    from ..paper.evaluation.run import CONDITIONS
    from ..paper.evaluation.streams import DEFAULT_STREAMS, STREAMS

    p = sub.add_parser(
        "evaluate",
        help=HELP,
        description="Runs each simulated arena run through scan-to-map localisation "
        "(small_gicp, on a clean reference map, /odometry/filtered as prior) and occupancy "
        "mapping, once per input stream, and measures pose error (evo APE/RPE) and map damage "
        "(phantom and lost wall cells, IoU) against ground truth. Writes summary.json, "
        "runs.csv, pertile.csv, trajectories.csv, report.md, figures/ and params.yaml.",
    )
    p.add_argument("--out", required=True, metavar="DIR", help="output directory (must not exist)")
    p.add_argument("--conditions", default=",".join(CONDITIONS), metavar="LIST",
                   help=f"comma-separated subset of {','.join(CONDITIONS)}")
    p.add_argument("--trials", type=int, default=3, metavar="N", help="trials per condition")
    p.add_argument("--world", default="arena", metavar="NAME",
                   help="built-in world (default arena; office, with --conditions office,clean, "
                        "is the building-scale floor of the map-less detection evaluation)")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="simulation seed")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="seconds per run (default: the world's, 60 s)")
    p.add_argument("--streams", default=",".join(DEFAULT_STREAMS), metavar="LIST",
                   help=f"input streams to compare (registered: {', '.join(STREAMS)})")
    add_params_options(p, default_profile=EVALUATE_PROFILE,
                       why_default="the paper's arena runs, whatever the shipping default")
    p.add_argument("--jobs", type=int, default=None, metavar="J",
                   help="worker processes (default: all cores); results do not depend on it")
    p.add_argument("--force", action="store_true", help="replace an existing DIR")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from ..atomic import atomic_dir, check_output
    from ..paper.evaluation.outputs import write_outputs
    from ..paper.evaluation.reference import build_reference
    from ..paper.evaluation.run import EvaluationConfig, EvaluationResult, plan, run_tasks
    from ..paper.evaluation.streams import resolve_streams
    from ..paper.evaluation.summary import summarise

    if args.jobs is not None and args.jobs < 1:
        raise InputError(f"--jobs must be at least 1, got {args.jobs}")
    conditions = tuple(c.strip() for c in args.conditions.split(",") if c.strip())
    config = EvaluationConfig(conditions=conditions, trials=args.trials, seed=args.seed,
                              duration_s=args.duration, streams=resolve_streams(args.streams),
                              world=args.world)
    params = params_from_args(args)
    tasks = plan(config, params)  # validates before touching the output
    check_output(args.out, args.force)
    t0 = time.perf_counter()
    with atomic_dir(args.out, force=args.force) as tmp:
        reference = build_reference(config.world, config.seed, config.duration_s)
        with tqdm(total=len(tasks), desc="runs", unit="run", file=sys.stderr,
                  disable=args.quiet or None, dynamic_ncols=True) as bar:
            runs = run_tasks(tasks, reference, args.jobs, progress=lambda r: bar.update(1))
        result = EvaluationResult(config, params, reference, runs)
        summary = summarise(result)
        write_outputs(result, tmp, summary=summary)
    met = [t for t in summary["targets"] if t["met"] is not None]
    print(f"sentinel evaluate: {len(tasks)} runs in {time.perf_counter() - t0:.1f} s; "
          f"targets met {sum(bool(t['met']) for t in met)}/{len(met)}; "
          f"report: {args.out}/report.md", file=sys.stderr)
    return 0
