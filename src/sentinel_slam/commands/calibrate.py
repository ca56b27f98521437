"""`sentinel calibrate BAG... --out params.yaml`: learn the environment's constants from clean
recordings of one building."""

from __future__ import annotations

import argparse
import sys

from ..errors import InputError
from .options import add_params_options, params_from_args

# The base whose scale-free variance term transfers between rooms of different size.
CALIBRATION_BASE = "deployment"


def register(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "calibrate",
        help="learn validity floor, variance limit and gate thresholds from clean bags",
        description=(
            "Score recordings you declare clean (no glass, mirrors or shiny surfaces in view, no "
            "dropouts you care about) and learn the environment-dependent constants: the "
            "validity floor, the variance limit and the gate's pass / reject thresholds as "
            "quantiles of the clean score distribution for a stated false-alarm target. "
            "Prints what was learned and the expected false-alarm rate, in the recordings' "
            "building and (with bags from two or more buildings, leave-one-bag-out) in another; "
            "writes a parameter file. A calibrated file belongs to the building it was learned "
            "in: elsewhere use the base profile or calibrate there. By default the gate is "
            "never made stricter than the base profile's (a threshold fitted to one building "
            "fails clean scans of the next); --tighten lifts that cap."
        ),
    )
    p.add_argument("bags", metavar="BAG", nargs="+", help="clean bag(s) (directory, .mcap, .db3)")
    p.add_argument("--out", metavar="FILE", required=True, help="parameter file to write")
    p.add_argument(
        "--false-alarm", type=float, default=0.05, metavar="FA",
        help="target share of clean scans the gate may fail to pass (default 0.05)",
    )
    add_params_options(p, default_profile=CALIBRATION_BASE, presets=True,
                       why_default="its scale-free variance term transfers between rooms of "
                       "different size")
    p.add_argument(
        "--tighten", action="store_true",
        help="let pass_above rise above the base profile's to meet the target exactly on these "
             "recordings (only when they cover everywhere the robot drives in this building)",
    )
    # The old opt-out, now the default; accepted so existing scripts keep working.
    p.add_argument("--no-tighten", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--lidar-only", action="store_true", help="ignore the depth camera (R = R_geo)")
    p.add_argument("--force", action="store_true", help="replace an existing FILE")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--progress", dest="progress", action="store_true", default=None,
                   help="always show the progress bars (default: on a terminal, after 2 s)")
    g.add_argument("--no-progress", dest="progress", action="store_false",
                   help="never show the progress bars")
    return p


def run(args: argparse.Namespace) -> int:
    from ..apps.calibrate import calibrate, write_calibration
    from ..atomic import check_output

    fa = args.false_alarm
    if not 0.0 < fa < 0.5:
        raise InputError(f"--false-alarm must be in (0, 0.5), got {fa}")
    check_output(args.out, args.force)  # refuse before the (slow) scoring, not after
    if args.tighten and args.no_tighten:
        raise InputError("--tighten and --no-tighten contradict each other")
    base = params_from_args(args)

    def log(msg: str) -> None:
        print(f"sentinel: {msg}", file=sys.stderr)

    cal = calibrate(args.bags, base, fa, tighten=args.tighten,
                    lidar_only=args.lidar_only, progress=args.progress, log=log)
    path = write_calibration(cal, args.out, force=args.force)
    print(cal.report(), file=sys.stderr)
    print(f"wrote           {path} (profile {cal.params.profile_label})", file=sys.stderr)
    return 0
