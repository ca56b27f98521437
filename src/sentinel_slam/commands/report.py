"""`sentinel report`: the experiment's tables, figures and report from recorded bags."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from ..errors import InputError
from .options import add_params_options, params_from_args


def register(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "report",
        help="per-tile tables, figures and report.md from recorded bags",
        description="Score each bag offline, place every verdict in the world's tiles with a "
        "pose topic, and write summary.json, pertile.csv, scans.csv, report.md, figures/ and "
        "params.yaml like `sentinel experiment`. A bag given as COND=PATH belongs to "
        "condition COND; otherwise the condition is read from the file name "
        "(clean/glass/mirror/shining/mixed) or is 'run'.",
    )
    p.add_argument("bags", nargs="+", metavar="BAG", help="[COND=]PATH of a ROS 2 (or 1) bag")
    p.add_argument("--world", required=True, metavar="FILE",
                   help="world YAML with the tiles (or the name of a built-in world)")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    add_params_options(p, presets=True)
    p.add_argument("--pose-topic", action="append", metavar="TOPIC",
                   help="nav_msgs/Odometry topic giving the robot's position (repeatable, first "
                   "present wins; default /ground_truth/odom then /odometry/filtered)")
    p.add_argument("--origin", default="0,0,0", metavar="X,Y,YAW_DEG",
                   help="pose of the pose topic's frame origin in the world frame")
    p.add_argument("--lidar-only", action="store_true", help="ignore the depth camera")
    p.add_argument("--force", action="store_true", help="replace an existing DIR")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def _origin(text: str) -> tuple[float, float, float]:
    try:
        x, y, yaw = (float(v) for v in text.split(","))
    except ValueError:
        raise InputError(f"--origin must be X,Y,YAW_DEG, got '{text}'") from None
    if not all(math.isfinite(v) for v in (x, y, yaw)):
        raise InputError(f"--origin must be finite, got '{text}'")
    return x, y, math.radians(yaw)


def _world(spec: str):
    from ..site import BUILTIN_WORLDS, builtin_site, load_site

    if not Path(spec).exists() and spec in BUILTIN_WORLDS:
        return builtin_site(spec)
    if not Path(spec).is_file():
        raise InputError(f"world file not found: {spec}")
    return load_site(spec)


def run(args: argparse.Namespace) -> int:
    from ..atomic import atomic_dir, check_output
    from ..paper.analysis.outputs import arena_walls, write_figures
    from ..paper.analysis.recorded import POSE_TOPICS, parse_bag_args, score_recorded
    from ..paper.analysis.report import render_report
    from ..paper.analysis.summary import write_json, write_pertile_csv
    from ..paper.analysis.tiles import TileMap
    from ..params import dump_params

    params = params_from_args(args)
    origin = _origin(args.origin)
    specs = parse_bag_args(args.bags)
    world = _world(args.world)
    if not world.tiles:
        raise InputError(f"world {args.world} has no tiles")
    check_output(args.out, args.force)
    tm = TileMap(tuple(t.name for t in world.tiles), tuple(t.polygon for t in world.tiles))
    fz = tuple(world.failure_zone) or ()
    from ..progress import progress

    with progress(len(specs), "bags", "bag", False if args.quiet else None,
                  prefix="sentinel report") as bar:
        res = score_recorded(
            specs, tm, params, failure_zone=fz, pose_topics=tuple(args.pose_topic or POSE_TOPICS),
            origin=origin, world_name=world.name, lidar_only=args.lidar_only,
            on_bag=lambda _s: bar.update(1),
        )
    with atomic_dir(args.out, force=args.force) as tmp:
        (tmp / "params.yaml").write_text(dump_params(params), encoding="utf-8")
        res.table.write_csv(tmp / "scans.csv")
        write_pertile_csv(res.stats, tmp / "pertile.csv")
        figures = write_figures(tmp, res.stats, res.table, tm, arena_walls(world, tm), {},
                                res.starts, (params.gate.pass_above, params.gate.reject_below))
        write_json(res.summary, tmp / "summary.json")
        (tmp / "report.md").write_text(render_report(res.summary, figures), encoding="utf-8")
    print(f"sentinel report: {len(specs)} bag(s), {res.summary['scans']} scans; "
          f"report: {args.out}/report.md", file=sys.stderr)
    return 0
