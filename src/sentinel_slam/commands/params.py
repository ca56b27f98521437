"""`sentinel params`: print a profile or a robot preset as a parameter file, or check one."""

from __future__ import annotations

import argparse
import sys

from ..params import DEFAULT_PROFILE, PROFILES, dump_params, get_profile, load_params
from .options import add_override_option, apply_overrides


def register(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "params",
        help="print the default parameter file or a robot preset, list presets, or check a file",
        description="Print a complete parameter file (ROS 2 parameter-file form, every key with "
        "its unit and where its value comes from) for a profile or a robot preset, list the "
        "robot presets, or validate a file and print it resolved.",
    )
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--dump", action="store_true", help="print a parameter file on stdout")
    g.add_argument("--check", metavar="FILE", help="validate FILE and print it resolved")
    g.add_argument("--presets", action="store_true",
                   help="list the robot presets (name and what each is for)")
    which = p.add_mutually_exclusive_group()
    which.add_argument(
        "--profile",
        default=None,
        help=f"profile to dump ({', '.join(sorted(PROFILES))}; default {DEFAULT_PROFILE})",
    )
    which.add_argument("--preset", metavar="NAME", default=None,
                       help="robot preset to dump (see --presets)")
    add_override_option(p)
    return p


def run(args: argparse.Namespace) -> int:
    from ..presets import describe_presets, render_preset

    if args.presets:
        rows = describe_presets()
        width = max(len(name) for name, _ in rows)
        for name, what in rows:
            sys.stdout.write(f"{name:<{width}}  {what}\n")
        return 0
    if args.check:
        sys.stdout.write(dump_params(apply_overrides(load_params(args.check), args.overrides)))
        return 0
    if args.preset is not None:
        if args.overrides:
            from ..presets import load_preset

            sys.stdout.write(dump_params(apply_overrides(load_preset(args.preset),
                                                         args.overrides)))
        else:
            sys.stdout.write(render_preset(args.preset))
        return 0
    base = get_profile(args.profile or DEFAULT_PROFILE)
    sys.stdout.write(dump_params(apply_overrides(base, args.overrides)))
    return 0
