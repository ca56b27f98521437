"""`sentinel replay BAG`: publish a bag onto the DDS graph as its drivers would."""

from __future__ import annotations

import argparse
import signal
import threading

from .live import participant_index, positive_float
from .options import add_params_options, params_from_args


def _nonneg(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError("must be >= 0")
    return value


def register(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "replay",
        help="publish a ROS 2 bag onto DDS (try the live node without a robot)",
        description="Publish every topic of BAG with its driver's QoS, paced by bag time. "
        "Header stamps are kept unless --restamp.",
    )
    p.add_argument("bag", metavar="BAG", help="ROS 2 bag directory (sqlite3 or mcap)")
    p.add_argument("--rate", type=positive_float, default=1.0, metavar="R",
                   help="playback speed factor (default 1)")
    p.add_argument("--qos", choices=("best_effort", "reliable"), default="best_effort",
                   help="/scan reliability: best_effort as ydlidar_ros2_driver (default), "
                   "reliable as sllidar_ros2")
    p.add_argument("--start-at", type=_nonneg, default=0.0, metavar="T",
                   help="skip the first T seconds of the bag (/tf_static is still sent)")
    p.add_argument("--stop-at", type=positive_float, metavar="T",
                   help="stop T seconds after the bag's start")
    p.add_argument("--restamp", action="store_true",
                   help="shift all header stamps so the first message is stamped now")
    p.add_argument("--loop", nargs="?", type=int, const=0, default=1, metavar="N",
                   help="play the bag N times (no N: until stopped), as ros2 bag play -l; the "
                   "stamps jump back at each new lap")
    p.add_argument("--clock", action="store_true",
                   help="publish /clock with the bag time, as ros2 bag play --clock (for nodes "
                   "with use_sim_time)")
    p.add_argument("--wait", type=_nonneg, default=0.0, metavar="S",
                   help="wait up to S seconds for a /scan subscriber before starting")
    # Only the topic names and the domain are read from the parameters.
    add_params_options(p, presets=True)
    p.add_argument("--loopback", action="store_true", help="talk only to nodes on this machine")
    p.add_argument("--domain-id", type=int, metavar="N",
                   help="DDS domain (default: ROS_DOMAIN_ID, else live.domain_id)")
    p.add_argument("--participant-index", type=participant_index, default="auto", metavar="auto|N")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def run(args: argparse.Namespace) -> int:
    from ..apps.live_endpoints import resolve_domain_id
    from ..apps.replay import replay_bag

    params = params_from_args(args)
    stop = threading.Event()
    old = {s: signal.signal(s, lambda *_: stop.set())
           for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)}
    try:
        replay_bag(
            args.bag, params,
            domain_id=resolve_domain_id(args.domain_id, params), loopback=args.loopback,
            rate=args.rate, scan_qos=args.qos, start_at=args.start_at, stop_at=args.stop_at,
            restamp=args.restamp, wait_subscribers_s=args.wait,
            participant_index=args.participant_index,
            progress=False if args.quiet else None, stop_event=stop,
            loops=args.loop, clock=args.clock,
        )
    finally:
        for s, h in old.items():
            signal.signal(s, h)
    return 0
