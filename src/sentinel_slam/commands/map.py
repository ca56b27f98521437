"""`sentinel map BAG --out DIR [--until T] [--plain]`: a map_server map from a bag's scans and
TF, reflection-aware by default (glass and mirrors drawn in, a mirror's ghosts left out)."""

from __future__ import annotations

import argparse
import sys

from ..errors import InputError
from ..params import load_params
from .options import add_override_option, apply_overrides


def register(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "map",
        help="build a map_server map (YAML + PGM) from a bag's scans and TF, with its glass "
             "and mirrors",
        description=(
            "Project every scan with the laser's pose in the map (the TF chain map -> ... -> "
            "the scan's frame from /tf and /tf_static) and count, per 5 cm cell, the returns "
            "that end there and the beams that pass through it (as slam_toolbox does), and "
            "from which direction. A cell returned only from near its normal and seen through "
            "from elsewhere is a specular surface (glass, a mirror's face): drawn as a wall. "
            "Returns that came through one and fold back onto what the robot saw directly are "
            "a mirror's ghosts: left out. Writes DIR/map.yaml and DIR/map.pgm (loadable by "
            "nav2's map_server and by `sentinel score --map DIR/map.yaml`), DIR/reflections.yaml "
            "and DIR/reflections.pgm (the class of every cell: none, glass, mirror, ghost, "
            "other specular) and DIR/surfaces.yaml (the surfaces as segments). --plain writes "
            "the map alone, every return counted as it came."
        ),
    )
    p.add_argument("bag", metavar="BAG", help="input bag (directory, .mcap, .db3 or .bag)")
    p.add_argument("--out", metavar="DIR", required=True, help="output directory")
    p.add_argument("--until", metavar="T", type=float, default=None,
                   help="use the scans up to T seconds after the first scan (default: all)")
    p.add_argument("--resolution", metavar="M", type=float, default=0.05,
                   help="cell size in metres (default 0.05)")
    p.add_argument("--min-hit-scans", metavar="N", type=int, default=2,
                   help="scans that must return from a cell for it to be a wall (default 2: "
                        "what one scan of a whole run saw is as likely a passer-by or a "
                        "grazing edge as structure)")
    p.add_argument("--plain", action="store_true",
                   help="the plain map only (no reflection classes: every return a hit where "
                        "it ended), as before reflection-aware mapping")
    p.add_argument("--params", metavar="FILE",
                   help="parameter file (its topics: scan, tf, tf_static; "
                        "detection.reflections: the reflection-aware classification)")
    add_override_option(p)
    p.add_argument("--force", action="store_true", help="replace an existing map in DIR")
    p.add_argument("--quiet", action="store_true", help="no summary on stderr")
    return p


def run(args: argparse.Namespace) -> int:
    from ..apps.mapping import build_map
    from ..ros.bag import BagReader

    if args.until is not None and not args.until > 0.0:
        raise InputError(f"--until must be positive seconds, got {args.until:g}")
    if not args.resolution > 0.0:
        raise InputError(f"--resolution must be positive, got {args.resolution:g}")
    if args.min_hit_scans < 1:
        raise InputError(f"--min-hit-scans must be at least 1, got {args.min_hit_scans}")
    params = apply_overrides(load_params(args.params), args.overrides)
    until_ns = None
    if args.until is not None:
        with BagReader(args.bag) as bag:
            first = _first_scan_stamp(bag, params.topics.scan)
        until_ns = first + round(args.until * 1e9)
    path, info = build_map(args.bag, args.out, until_ns=until_ns, resolution_m=args.resolution,
                           min_hit_scans=args.min_hit_scans, params=params, force=args.force,
                           progress=False if args.quiet else None, plain=args.plain)
    if not args.quiet:
        print(f"map      {path} ({info.width}x{info.height} cells at {args.resolution:g} m, "
              f"{info.occupied} occupied, {info.free} free)\n"
              f"scans    {info.scans} used, {info.scans_without_pose} without a pose in the map",
              file=sys.stderr)
        if not args.plain:
            print(f"specular {info.surfaces} surfaces, {info.specular} cells; {info.ghost} ghost "
                  f"cells (classes in {path.parent / 'reflections.yaml'})", file=sys.stderr)
    return 0


def _first_scan_stamp(bag, topic: str) -> int:
    from ..errors import BagError
    from ..ros.messages import MSGTYPES, msg_to_scan

    for raw in bag.messages(bag.connections_for([topic])):
        if bag.cdr_msgtype(raw.connection) != MSGTYPES["scan"]:
            continue
        try:
            return msg_to_scan(bag.deserialize(raw)).stamp_ns
        except Exception:
            continue
    raise BagError(f"no decodable scan on {topic} in {bag.path}")
