"""`sentinel live`: the online node on a ROS 2 graph (Cyclone DDS, no ROS install needed)."""

from __future__ import annotations

import argparse
import os
import sys

from ..errors import InputError
from .options import add_params_options, params_from_args


def participant_index(text: str) -> int | str:
    if text == "auto":
        return text
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError("must be 'auto' or an integer") from None
    if not 0 <= value <= 119:
        raise argparse.ArgumentTypeError("must be in 0..119")
    return value


def positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not value > 0:
        raise argparse.ArgumentTypeError("must be > 0")
    return value


def register(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "live",
        help="score and gate /scan live on a ROS 2 graph (Cyclone DDS)",
        description="Subscribe to /scan, the depth camera and /tf_static (and /tf and a map "
        "topic when a detector needs a pose); publish /scan_adapted, the scores and "
        "/diagnostics. Speaks ROS 2's DDS conventions without a ROS install.",
    )
    add_params_options(p, presets=True)
    p.add_argument("--loopback", action="store_true",
                   help="talk only to nodes on this machine (interface lo, no multicast)")
    p.add_argument("--duration", type=positive_float, metavar="S", help="stop after S seconds")
    p.add_argument("--domain-id", type=int, metavar="N",
                   help="DDS domain (default: ROS_DOMAIN_ID, else live.domain_id)")
    p.add_argument("--participant-index", type=participant_index, default="auto", metavar="auto|N",
                   help="Cyclone participant index with --loopback (default auto)")
    p.add_argument("--write-dds-config", metavar="FILE",
                   help="write the loopback Cyclone XML for your ROS nodes to FILE and exit")
    p.add_argument("--write-fastdds-profile", metavar="FILE",
                   help="write the Fast DDS XML profile for ROS 2 nodes on the default RMW "
                   "(rmw_fastrtps_cpp) on this machine to FILE and exit")
    p.add_argument("--force", action="store_true",
                   help="overwrite FILE of --write-dds-config / --write-fastdds-profile")
    p.add_argument("--map", metavar="MAP", default=None,
                   help="reference map for the map detector: a map_server YAML file, or an "
                   "OccupancyGrid topic such as /map (subscribed transient local, as "
                   "map_server and slam_toolbox publish it; a newer map replaces the old one). "
                   "The pose comes from /tf and /tf_static (map -> ... -> the scan's frame); "
                   "publishes /sentinel/beams")
    p.add_argument("--rclpy", action="store_true",
                   help="run on rclpy instead of Cyclone DDS (needs a sourced ROS 2 install)")
    return p


def run(args: argparse.Namespace) -> int:
    if args.write_dds_config:
        from ..transport.dds_config import write_dds_config

        try:
            path = write_dds_config(args.write_dds_config, force=args.force,
                                    participant_index=args.participant_index)
        except OSError as exc:
            raise InputError(f"cannot write {args.write_dds_config}: {exc}") from None
        print(f"wrote {path}\nfor every ROS 2 node on this machine:\n"
              f"  export RMW_IMPLEMENTATION=rmw_cyclonedds_cpp\n"
              f"  export CYCLONEDDS_URI=file://{path}", file=sys.stderr)
        return 0
    if args.write_fastdds_profile:
        from ..transport.dds_config import write_fastdds_profile

        try:
            path = write_fastdds_profile(args.write_fastdds_profile, force=args.force)
        except OSError as exc:
            raise InputError(f"cannot write {args.write_fastdds_profile}: {exc}") from None
        print(f"wrote {path}\nfor every ROS 2 node on this machine (run this node with "
              f"--loopback):\n"
              f"  export RMW_IMPLEMENTATION=rmw_fastrtps_cpp\n"
              f"  export FASTRTPS_DEFAULT_PROFILES_FILE={path}  # Fast DDS 2 (Humble, Jazzy)\n"
              f"  export FASTDDS_DEFAULT_PROFILES_FILE={path}  # Fast DDS 3 (Kilted)",
              file=sys.stderr)
        return 0
    params = params_from_args(args)
    from ..apps.live_map import resolve_map

    ref_map, map_topic = resolve_map(args.map)
    from ..core.warmup import warm_in_background

    # the compiled kernels load (or compile, on a machine's first run) beside the first scans,
    # which the numpy path scores meanwhile with the same results
    warm_in_background()
    rc = 1
    try:
        if args.rclpy:
            from ..apps.rclpy_node import run as run_rclpy

            rc = run_rclpy(params, ref_map=ref_map, map_topic=map_topic)
            return rc
        from ..apps.live_dds import LiveNode

        node = LiveNode(params, domain_id=args.domain_id, loopback=args.loopback,
                        participant_index=args.participant_index, ref_map=ref_map,
                        map_topic=map_topic)
        rc = node.run(duration_s=args.duration)
        _end_kernel_loading(rc)
        from ..cli import is_process

        if is_process():
            # The node has closed its DDS entities; what cyclonedds' finalizers would delete
            # again at interpreter teardown can block there (seen in CI: the main thread stuck
            # in an entity's __del__ after "stopping", killed). Nothing is left to write.
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(rc)
        return rc
    finally:
        _end_kernel_loading(rc)


def _end_kernel_loading(rc: int) -> None:
    """A node stopped in its first seconds (Ctrl-C, a launch file's shutdown) while the
    kernels still compile (on a machine's first run, for tens of seconds): the loader stops at
    its next step; if that does not come at once, the process leaves without the interpreter's
    teardown, which would abort inside LLVM under the compiling thread. The node's outputs are
    closed by now, and a stop must not wait for a compiler (launch escalates to SIGKILL)."""
    from ..core import kernels

    if not kernels.finish_background(timeout_s=0.5):
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(rc)
