"""`sentinel params`: print or check a parameter file."""

from __future__ import annotations

import argparse
import sys

from ..params import DEFAULT_PROFILE, PROFILES, dump_params, get_profile, load_params


def register(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser("params", help="print the default parameter file, or check one")
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--dump", action="store_true", help="print a parameter file on stdout")
    g.add_argument("--check", metavar="FILE", help="validate FILE and print it resolved")
    p.add_argument(
        "--profile",
        default=None,
        help=f"profile to dump ({', '.join(sorted(PROFILES))}; default {DEFAULT_PROFILE})",
    )
    return p


def run(args: argparse.Namespace) -> int:
    if args.check:
        params = load_params(args.check)
    else:
        params = get_profile(args.profile or DEFAULT_PROFILE)
    sys.stdout.write(dump_params(params))
    return 0
