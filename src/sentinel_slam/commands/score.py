"""`sentinel score IN --out OUT`: offline gating of a recorded bag."""

from __future__ import annotations

import argparse
import sys

from ..errors import InputError
from .options import add_params_options, params_from_args


def register(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "score",
        help="score a recorded bag: OUT = IN + /scan_adapted, /sentinel/*, /diagnostics",
        description=(
            "Score every scan of a recorded bag (ROS 2 sqlite3 / MCAP, or ROS 1 .bag) and write "
            "OUT with every message of IN unchanged plus the output topics, and/or a per-scan "
            "CSV. The summary goes to stderr."
        ),
    )
    p.add_argument("bag", metavar="IN", help="input bag (directory, .mcap, .db3 or .bag)")
    p.add_argument("--out", metavar="OUT", help="output bag directory")
    add_params_options(p, presets=True)
    p.add_argument("--csv", metavar="FILE",
                   help="per-scan CSV (one row per verdict: stamp, scores, gate, reason)")
    p.add_argument(
        "--storage", choices=("mcap", "sqlite3"), default=None,
        help="storage of OUT (default: that of IN; mcap for ROS 1 input)",
    )
    p.add_argument("--lidar-only", action="store_true", help="ignore the depth camera (R = R_geo)")
    p.add_argument("--map", metavar="MAP", default=None,
                   help="reference map for the map detector: a map_server YAML file, or a topic "
                        "in the bag carrying nav_msgs/OccupancyGrid (e.g. /map); turns the "
                        "in-scan detectors on")
    p.add_argument("--pose-topic", metavar="TOPIC", default=None,
                   help="the scan's pose from this topic (PoseWithCovarianceStamped as AMCL "
                        "publishes it, or Odometry in the map frame) instead of the TF chain "
                        "map -> scan frame")
    p.add_argument("--force", action="store_true", help="replace existing OUT / CSV")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--progress", dest="progress", action="store_true", default=None,
                   help="always show the progress bar (default: on a terminal, after 2 s)")
    g.add_argument("--no-progress", dest="progress", action="store_false",
                   help="never show the progress bar")
    p.add_argument("--quiet", action="store_true", help="no summary on stderr")
    return p


def run(args: argparse.Namespace) -> int:
    from ..apps.scoring import score_bag

    if args.out is None and args.csv is None:
        raise InputError("nothing to write: give --out OUT and/or --csv FILE")
    params = params_from_args(args)
    if args.pose_topic is not None and args.map is None:
        raise InputError("--pose-topic needs --map MAP (the map the pose is in)")

    def log(msg: str) -> None:
        print(f"sentinel: {msg}", file=sys.stderr)

    result = score_bag(
        args.bag,
        args.out,
        params,
        csv_path=args.csv,
        storage=args.storage,
        force=args.force,
        progress=args.progress,
        lidar_only=args.lidar_only,
        log=log,
        map_spec=args.map,
        pose_topic=args.pose_topic,
        kernel_policy=True,
    )
    if not args.quiet:
        print(result.summary(), file=sys.stderr)
    return 0
