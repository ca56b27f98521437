"""`sentinel batch`: score a fleet's bags on Dask distributed and summarise them.

Exit codes: 0 every bag has good outputs; 1 the batch ran but some bags failed (each listed on
stderr and in fleet.json / fleet.md, the others are scored); 2 bad input (no bags found, a
malformed parameter file, an unusable option, an unreachable scheduler); 130 / 143 / 129
interrupted (SIGINT / SIGTERM / SIGHUP): the bags scored so far are kept, a re-run finishes the
rest.
"""

from __future__ import annotations

import argparse
import sys

from ..errors import InputError
from .options import add_params_options, params_from_args

EXIT_SOME_FAILED = 1


def register(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "batch",
        help="score many bags on Dask (local cluster or a running scheduler) and summarise them",
        description="Score every bag as `sentinel score` does, writing DIR/bags/<name>/adapted and "
        "DIR/bags/<name>/scans.csv, then DIR/fleet.json, DIR/fleet.md and DIR/figures/. "
        "Resumable: bags with complete outputs are skipped. Exit 0 all good, 1 some bags "
        "failed (listed), 2 bad input.",
    )
    p.add_argument("bags", nargs="+", metavar="BAGS_OR_GLOB",
                   help="bag directories, .mcap/.db3 files, globs (quote them: 'fleet/**/*.mcap') "
                   "or directories searched for bags")
    p.add_argument("--out", required=True, metavar="DIR", help="batch output directory")
    add_params_options(p, presets=True)
    p.add_argument("--storage", choices=("mcap", "sqlite3"), default=None,
                   help="storage of the adapted bags (default: that of each input)")
    p.add_argument("--lidar-only", action="store_true",
                   help="ignore the depth camera (R = R_geo), as sentinel score --lidar-only")
    p.add_argument("--csv-only", action="store_true",
                   help="write only the per-scan CSVs, no adapted bags")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--scheduler", metavar="ADDRESS",
                       help="a running Dask scheduler (tcp://host:8786); workers must see the bags "
                       "and DIR at the same paths")
    where.add_argument("--workers", type=int, metavar="N",
                       help="local worker processes, one thread each (default: one per CPU)")
    p.add_argument("--robot-pattern", metavar="REGEX",
                   help="robot name from the bag path: group 'robot', else group 1, else the "
                   "match (default: metadata.yaml custom_data robot, else 'unknown')")
    p.add_argument("--world", metavar="FILE",
                   help="world file (or a built-in world name such as 'arena'): add a spatial "
                   "map aggregated over all runs")
    p.add_argument("--pose-topic", metavar="TOPIC", default=None,
                   help="pose in world coordinates for the spatial map (nav_msgs/Odometry, "
                   "geometry_msgs/PoseStamped or PoseWithCovarianceStamped; default: "
                   "/ground_truth/odom when the bag has it, else the odometry topic)")
    p.add_argument("--map", metavar="MAP", default=None,
                   help="reference map for the map detector in every bag: a map_server YAML "
                   "file, or a topic each bag carries (nav_msgs/OccupancyGrid, e.g. /map); the "
                   "scan's pose comes from each bag's TF (map -> ... -> the scan's frame)")
    p.add_argument("--retry-failed", action="store_true",
                   help="score again bags whose earlier failure was recorded")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def run(args: argparse.Namespace) -> int:
    from ..apps.fleet.run import run_batch

    if args.workers is not None and args.workers < 1:
        raise InputError(f"--workers must be at least 1, got {args.workers}")
    params = params_from_args(args)
    if args.pose_topic and not args.world:
        raise InputError("--pose-topic needs --world")
    result = run_batch(
        args.bags,
        args.out,
        params,
        scheduler=args.scheduler,
        workers=args.workers,
        storage=args.storage,
        adapted=not args.csv_only,
        lidar_only=args.lidar_only,
        robot_pattern=args.robot_pattern,
        retry_failed=args.retry_failed,
        progress=not args.no_progress,
        world=args.world,
        pose_topic=args.pose_topic,
        map_spec=args.map,
    )
    f = result.summary["fleet"]
    rate = f" at {result.scans / result.seconds:,.0f} scans/s" if result.seconds else ""
    print(
        f"sentinel batch: {f['scored']} of {f['bags']} bags scored ({result.scored} this run"
        f"{rate}, {result.skipped} already complete); {f['failed']} failed; "
        f"pass {100 * f['states']['pass']:.1f}%, degraded {100 * f['states']['degraded']:.1f}%, "
        f"reject {100 * f['states']['reject']:.1f}% of {f['scans']} scans, {f['timeouts']} "
        f"watchdog ticks apart; "
        + (f"{f['beams_masked']} of {f['beams_valid']} valid beams masked "
           f"({100 * f['beams_masked'] / f['beams_valid']:.2f}%); " if f.get("beams_valid")
           else "")
        + f"profile {params.profile_label}; "
        f"summary in {args.out}/fleet.md",
        file=sys.stderr,
    )
    from ..apps.findings import cause_lines, detector_lines

    found = f.get("findings") or {}
    for line in (*cause_lines(found), *detector_lines(found)):
        print(f"sentinel batch: {line}", file=sys.stderr)
    for bag in result.summary.get("bags", {}).values():
        if bag.get("diagnosis"):
            print(f"sentinel batch: warning: {bag['name']}: " + "; ".join(bag["diagnosis"]),
                  file=sys.stderr)
    failed = result.all_failed
    if failed:
        for name, err in failed:
            print(f"sentinel batch: failed: {name}: {err}", file=sys.stderr)
        return EXIT_SOME_FAILED
    return 0
