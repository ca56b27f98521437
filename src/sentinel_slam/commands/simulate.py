"""`sentinel simulate`: one simulated run written as a ROS 2 bag."""

from __future__ import annotations

import argparse
import math
import sys
import time

from ..errors import InputError


def register(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "simulate",
        help="simulate one run of a world and write it as a ROS 2 bag",
        description="Simulate one run (material-aware LiDAR, 2.5D depth camera, wheel odometry, "
                    "IMU, EKF) and write it as a ROS 2 bag with the LiDAR, depth, camera_info, "
                    "odometry and TF topics plus "
                    "/ground_truth/odom, /wheel/odometry and /imu/data.",
    )
    src = p.add_mutually_exclusive_group()
    src.add_argument("--world", metavar="FILE", help="world YAML file (default: built-in arena)")
    src.add_argument("--builtin", metavar="NAME", default=None,
                     help="built-in world: arena (default), corridor, the localizability "
                          "worlds corridor_long, corridor_doors, round_room, or office (map-less "
                          "detection: glass wall and door, wall mirror, foil cabinets)")
    p.add_argument("--condition", metavar="C", default=None,
                   help="condition of the world (arena: clean, glass, mirror, shining, mixed)")
    p.add_argument("--trial", type=int, default=0, help="trial number (default 0)")
    p.add_argument("--seed", type=int, default=0, help="base seed (default 0)")
    p.add_argument("--out", required=True, metavar="BAG", help="output bag directory")
    p.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap",
                   help="bag storage plugin (default mcap)")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="run length in seconds (default: the world's)")
    p.add_argument("--depth-rate", type=float, default=None, metavar="HZ",
                   help="recorded depth rate (default: the world's, 5 Hz for the arena)")
    p.add_argument("--depth-preset", default=None, metavar="NAME",
                   help="depth camera preset (d435i_848x480, d435i_424x240, "
                        "stereo_visible_640x360)")
    p.add_argument("--depth-model", choices=("paper", "literature"), default=None,
                   help="how the depth camera sees mirror/foil: paper = correctly (the paper's "
                        "claim), literature = ghosts and holes")
    p.add_argument("--no-depth", action="store_true", help="no depth camera topics")
    p.add_argument("--lidar-preset", default=None, metavar="NAME",
                   help="LiDAR preset (rplidar_a2m12, rplidar_a1, ydlidar_x4)")
    p.add_argument("--scan-qos", choices=("best_effort", "reliable"), default=None,
                   help="QoS the LiDAR driver offers (default: the world's)")
    p.add_argument("--dropout", action="append", default=[], metavar="START:LEN",
                   help="LiDAR USB dropout: no scans for LEN s from START s (repeatable)")
    p.add_argument("--stall-rate", type=float, default=None, metavar="PER_MIN",
                   help="random USB stalls per minute (Poisson)")
    p.add_argument("--force", action="store_true", help="replace an existing OUT")
    p.add_argument("--quiet", action="store_true", help="no progress or summary on stderr")
    return p


def run(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from ..atomic import check_output
    from ..sim import builtin_world, load_world, simulate_run, write_bag
    from ..sim.faults import parse_dropout

    if args.trial < 0 or args.seed < 0:
        raise InputError("--trial and --seed must be >= 0")
    check_output(args.out, args.force)
    if args.world:
        world = load_world(args.world, condition=args.condition)
    else:
        world = builtin_world(args.builtin or "arena", condition=args.condition)
    if args.duration is not None:
        if not (math.isfinite(args.duration) and args.duration > 0):
            raise InputError(f"--duration must be > 0, got {args.duration}")
        world = world.with_duration(args.duration)
    world = world.with_sensors(
        depth_preset=args.depth_preset, depth_rate_hz=args.depth_rate,
        depth_model=args.depth_model, lidar_preset=args.lidar_preset, scan_qos=args.scan_qos,
        depth_enabled=False if args.no_depth else None,
    )
    faults = world.faults
    if args.dropout:
        faults = replace(faults, dropouts=faults.dropouts + tuple(parse_dropout(d)
                                                                  for d in args.dropout))
    if args.stall_rate is not None:
        if not (math.isfinite(args.stall_rate) and args.stall_rate >= 0):
            raise InputError(f"--stall-rate must be >= 0, got {args.stall_rate}")
        faults = replace(faults, stall_rate_per_min=args.stall_rate)
    world = world.with_faults(faults)
    show = not args.quiet and sys.stderr.isatty()
    t0 = time.perf_counter()
    sim = simulate_run(world, trial=args.trial, seed=args.seed, progress=show)
    t1 = time.perf_counter()
    write_bag(sim, args.out, storage=args.storage, force=args.force, progress=show)
    if not args.quiet:
        print(f"sentinel simulate: {world.name}/{world.condition} trial {args.trial} seed "
              f"{args.seed}: {len(sim.scans)} scans, {len(sim.depth_frames)} depth frames "
              f"(model {sim.depth_model}), scan QoS {sim.scan_qos}; simulated in "
              f"{t1 - t0:.2f} s, bag {args.out} ({args.storage}) in "
              f"{time.perf_counter() - t1:.2f} s", file=sys.stderr)
    return 0
