"""How a bag will be scored, resolved before its first message is scored (the pre-pass).

:func:`prepare` reads what the run needs before the first scan: the first CameraInfo
(intrinsics), every ``/tf_static`` message (extrinsic T_cam<-laser through the TF chain), the
first depth image (its encoding) and the first scan (its frame), and chooses the mode
(cross-modal or LiDAR-only). :func:`kernels_for_bag` is `sentinel score`'s kernel policy
(numpy from the first scan; numba loading beside it only where the bag is long enough for it
to pay back), :func:`choose_kernels` the batch workers'.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from ..core.cross_modal import camera_problem
from ..core.extrinsic import SOURCE_TF, resolve_extrinsic
from ..errors import BagError, ConfigError
from ..params import Params
from ..ros.bag import BagReader, RawMessage
from ..ros.messages import DEPTH_ENCODINGS, MSGTYPES, msg_to_camera, tfmsg_to_transforms
from ..ros.tf import TfTree
from ..types import CameraModel, Transform
from .score_result import MODE_CROSS, MODE_LIDAR

__all__ = ["COMPILED_SAVES_PER_POSED_SCAN_S", "NUMBA_LOAD_CPU_S", "ScoreSetup", "choose_kernels",
           "compiled_gain_s", "kernels_for_bag", "prepare"]


@dataclass
class ScoreSetup:
    """How a bag will be scored: resolved from the bag's topics, the parameters and the
    pre-pass (see :func:`prepare`)."""

    scan_topic: str
    mode: str
    mode_reason: str
    depth_topic: str | None = None
    camera_info_topic: str | None = None
    camera: CameraModel | None = None
    extrinsic: Transform | None = None
    extrinsic_source: str | None = None
    notes: list[str] = field(default_factory=list)
    # reference map: (GridMap or None, map topic or None, pose topic or None)
    map: tuple[Any, str | None, str | None] = (None, None, None)


# What `sentinel score`'s kernel policy weighs (warm kernel cache, one core; measured in
# benchmarks/README.md, "Near the hardware"): loading numba and its first kernel costs about a
# CPU-second and ~120 MiB once per process; the compiled kernels save ~3 ms on each scan the
# map-less detectors score (all three ~4.5-5.7 ms on the numpy path, ~1.1-1.6 ms compiled) and
# little elsewhere (the whole-scan scores and single-scan cues: within noise over 10 minutes).
NUMBA_LOAD_CPU_S = 1.2
COMPILED_SAVES_PER_POSED_SCAN_S = 3e-3


def choose_kernels(params: Params, map_given: bool) -> str:
    """The kernel policy of a scorer that does not look at the bag first (`sentinel batch`'s
    workers), applied before the first scan and returned ("numba" or "numpy" for "auto").

    Reading and writing the bag dominate the whole-scan scores, so numba's start-up would
    not pay back there, and the numpy path gives the same numbers. The map-less detectors'
    grid work is 3-5x faster compiled and the map test against a building's map ~30x, so
    with either of them the compiled kernels are kept. ``SENTINEL_KERNELS`` in the
    environment overrides the choice. `sentinel score` weighs the bag itself instead
    (:func:`kernels_for_bag`).
    """
    from ..core import kernels
    from ..core.detectors import needs_odometry

    choice = "auto" if needs_odometry(params) or map_given else "numpy"
    kernels.set_default(choice)
    return choice


def compiled_gain_s(params: Params, bag: BagReader, map_given: bool) -> float:
    """CPU seconds the compiled kernels would save over the whole of `bag` (inf with a
    reference map: a recording scored against a building's map takes ~8x less CPU compiled).

    From the bag's metadata alone: the map-less detectors score a scan only once the odom
    pose reaches it through the dynamic TF topic, so without messages there they never run
    and the compiled kernels save next to nothing; with them, every scan on the scan topic
    counts."""
    from ..core.detectors import needs_odometry

    if map_given:
        return math.inf
    counts = bag.message_counts()
    if not needs_odometry(params) or not counts.get(params.topics.tf, 0):
        return 0.0
    return counts.get(params.topics.scan, 0) * COMPILED_SAVES_PER_POSED_SCAN_S


def kernels_for_bag(params: Params, bag: BagReader, map_given: bool) -> str:
    """`sentinel score`'s kernel policy, applied once the bag is open and before its first
    scan; returns "numpy", "numba" (asked for by the environment), or "background" (the
    compiled kernels are loading beside the numpy path, where numba is installed).

    The numpy path scores from the first scan in every case (the same results, tested), so
    the first verdict never waits for numba. numba is loaded, in a background thread that
    hands over to the compiled kernels once they are ready, only when the bag is long enough
    for them to pay back their loading (:func:`compiled_gain_s` against
    ``NUMBA_LOAD_CPU_S``); a shorter run, or one whose detectors would not use them, never
    imports numba (~120 MiB less). ``SENTINEL_KERNELS=numba|numpy`` in the environment
    decides instead (numba then loads on its first use, as everywhere)."""
    from ..core import kernels

    asked = kernels.requested()
    if asked != "auto":
        return asked
    if compiled_gain_s(params, bag, map_given) <= NUMBA_LOAD_CPU_S:
        kernels.set_default("numpy")
        return "numpy"
    from ..core.warmup import start_compiler

    kernels.set_default("auto")
    # numba's import and code generator in the background; the kernels this run uses then
    # load on their first call (10-40 ms each from the disk cache): loading every signature
    # beforehand took ~0.4 CPU-s more on a 1-minute bag, and compiling them all on an empty
    # cache starved the scoring thread of the interpreter lock. Where numba is not
    # installed, the numpy path simply stays.
    kernels.load_in_background(start_compiler)
    return "background"


def _first(bag: BagReader, topic: str, msgtype: str) -> tuple[RawMessage, Any] | None:
    """First decodable message on `topic` with type `msgtype`."""
    conns = [c for c in bag.connections_for([topic]) if bag.cdr_msgtype(c) == msgtype]
    for raw in bag.messages(conns):
        try:
            return raw, bag.deserialize(raw)
        except Exception:
            continue
    return None


def _tf_static_tree(bag: BagReader, topic: str) -> TfTree:
    tree = TfTree()
    conns = [c for c in bag.connections_for([topic]) if bag.cdr_msgtype(c) == MSGTYPES["tf"]]
    for raw in bag.messages(conns):
        try:
            msg = bag.deserialize(raw)
        except Exception:
            continue
        for _, tr in tfmsg_to_transforms(msg):
            tree.add(tr, static=True)
    return tree


def _check_topic_type(bag: BagReader, topic: str, msgtype: str, what: str) -> None:
    have = bag.topics().get(topic)
    if have is not None and have != msgtype:
        raise BagError(f"{what} topic {topic} in {bag.path} has type {have}, expected {msgtype}")


def prepare(bag: BagReader, params: Params, lidar_only: bool = False) -> ScoreSetup:
    """Resolve topics, mode, intrinsics and extrinsic for `bag` (the pre-pass).

    Raises BagError / ConfigError for a bag that cannot be scored as configured.
    """
    t = params.topics
    topics = bag.topics()
    counts = bag.message_counts()
    if t.scan not in topics:
        scans = sorted(k for k, v in topics.items() if v == MSGTYPES["scan"])
        hint = f" (LaserScan topics in the bag: {', '.join(scans)}; set topics.scan)" if scans \
            else " (the bag has no LaserScan topic)"
        raise BagError(f"scan topic {t.scan} not found in {bag.path}{hint}")
    _check_topic_type(bag, t.scan, MSGTYPES["scan"], "scan")
    if counts.get(t.scan, 0) == 0:
        raise BagError(f"scan topic {t.scan} in {bag.path} has no messages")
    first_scan = _first(bag, t.scan, MSGTYPES["scan"])
    if first_scan is None:
        raise BagError(f"no decodable scan on {t.scan} in {bag.path}")
    laser_frame = params.extrinsic.laser_frame or str(first_scan[1].header.frame_id).lstrip("/")

    # Mode.
    reason = ""
    if lidar_only:
        reason = "requested"
    elif not params.cross_modal.enabled:
        reason = "cross_modal.enabled is false"
    elif not t.depth:
        reason = "topics.depth is empty"
    elif counts.get(t.depth, 0) == 0:
        reason = f"no depth topic {t.depth} in the bag"
    if reason:
        setup = ScoreSetup(t.scan, MODE_LIDAR, reason)
        if reason != "requested":
            setup.notes.append(f"LiDAR-only mode: {reason}; R = R_geo")
        return setup

    # Cross-modal: depth encoding, intrinsics, extrinsic.
    _check_topic_type(bag, t.depth, MSGTYPES["image"], "depth")
    first_depth = _first(bag, t.depth, MSGTYPES["image"])
    if first_depth is None:
        raise BagError(f"no decodable image on depth topic {t.depth} in {bag.path}")
    encoding = str(first_depth[1].encoding)
    if encoding not in DEPTH_ENCODINGS:
        raise ConfigError(
            f"depth topic {t.depth} in {bag.path} has encoding '{encoding}' (supported: 16UC1, "
            f"32FC1); point topics.depth at a depth image or use --lidar-only"
        )
    if counts.get(t.camera_info, 0) == 0:
        raise BagError(
            f"depth topic {t.depth} is in {bag.path} but camera_info topic {t.camera_info} is "
            f"not (set topics.camera_info, or use --lidar-only)"
        )
    _check_topic_type(bag, t.camera_info, MSGTYPES["camera_info"], "camera_info")
    first_info = _first(bag, t.camera_info, MSGTYPES["camera_info"])
    if first_info is None:
        raise BagError(f"no decodable CameraInfo on {t.camera_info} in {bag.path}")
    camera = msg_to_camera(first_info[1])
    camera_frame = (
        params.extrinsic.camera_frame
        or camera.frame.lstrip("/")
        or str(first_depth[1].header.frame_id).lstrip("/")
    )

    e = params.extrinsic
    tree = _tf_static_tree(bag, t.tf_static) if e.source == SOURCE_TF else None
    extrinsic, source = resolve_extrinsic(params, tree.lookup if tree else None, laser_frame,
                                          camera_frame)
    if extrinsic is None:
        raise ConfigError(
            f"no transform from laser frame '{laser_frame}' to camera frame "
            f"'{camera_frame}' in {t.tf_static} of {bag.path}: set "
            f"extrinsic.source: parameters (or extrinsic.fallback_to_parameters: true) "
            f"with extrinsic.camera_in_laser_xyz/rpy, or use --lidar-only"
        )
    problem = camera_problem(camera, extrinsic)
    if problem:
        where = f"CameraInfo on {t.camera_info}" if "camera" in problem else f"extrinsic ({source})"
        raise ConfigError(f"{problem}: the {where} in {bag.path} cannot be used for projection "
                          f"(use --lidar-only)")
    setup = ScoreSetup(
        t.scan, MODE_CROSS, "", depth_topic=t.depth, camera_info_topic=t.camera_info,
        camera=camera, extrinsic=extrinsic, extrinsic_source=source,
    )
    if source == "parameters" and e.source == "tf_static":
        setup.notes.append(
            f"no '{laser_frame}' -> '{camera_frame}' chain in {t.tf_static}: extrinsic from "
            f"parameters"
        )
    return setup

