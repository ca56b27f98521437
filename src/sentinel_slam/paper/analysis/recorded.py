"""The experiment's tables and figures from recorded bags (`sentinel report`).

Each bag is scored offline (`ros.scoring.score_bag`, no output bag), its verdicts are placed in
the world with a pose topic (nav_msgs/Odometry, interpolated at each verdict stamp) and
assigned to the world file's tiles; then the same aggregation, summary and report as the
simulated experiment. A bag's condition is given as ``COND=PATH`` or read from its file name
(the first of clean/glass/mirror/shining/mixed it contains as a word), else ``run``; trials are
numbered per condition in argument order.

Poses are taken in the world frame. A real robot's /odometry/filtered lives in `odom`: pass the
pose of the odom origin in the world frame (`origin`) when they differ.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ...errors import BagError, InputError
from ...params import Params, params_to_dict
from ...types import Verdict
from .aggregate import ConditionStats, condition_stats
from .claims import check_claims
from .summary import build_summary
from .table import TaggedTable, concat_tables
from .tiles import FAILURE_ZONE, TileMap, interpolate_xy

__all__ = ["POSE_TOPICS", "BagSpec", "parse_bag_args", "read_poses", "score_recorded"]

POSE_TOPICS: tuple[str, ...] = ("/ground_truth/odom", "/odometry/filtered")
KNOWN = ("clean", "glass", "mirror", "shining", "mixed")
ODOMETRY = "nav_msgs/msg/Odometry"


@dataclass(frozen=True, eq=False)
class RecordedResult:
    """`starts` is the first pose stamp of each (condition, trial): time zero of its plots."""

    table: TaggedTable
    stats: dict[str, ConditionStats]
    summary: dict[str, Any]
    starts: dict[tuple[str, int], int]


@dataclass(frozen=True)
class BagSpec:
    path: Path
    condition: str
    trial: int


def parse_bag_args(args: Sequence[str]) -> list[BagSpec]:
    """``[COND=]PATH`` arguments -> specs with per-condition trial numbers."""
    specs: list[BagSpec] = []
    counts: dict[str, int] = {}
    for a in args:
        cond, sep, path = a.partition("=")
        if not sep or not cond or "/" in cond:
            path = a
            words = re.split(r"[^a-z]+", Path(a.rstrip("/")).name.lower())
            cond = next((w for w in words if w in KNOWN), "run")
        p = Path(path)
        if not p.exists():
            raise BagError(f"bag not found: {p}")
        trial = counts.get(cond, 0)
        counts[cond] = trial + 1
        specs.append(BagSpec(p, cond, trial))
    if not specs:
        raise InputError("no bag given")
    return specs


def read_poses(bag_path: Path, topics: Sequence[str]) -> tuple[str, np.ndarray, np.ndarray,
                                                               np.ndarray]:
    """(topic, stamp_ns, x, y) of the first of `topics` the bag has (header stamps, sorted)."""
    from ...ros.bag import BagReader
    from ...ros.messages import odometry_to_pose

    with BagReader(bag_path) as bag:
        have = bag.topics()
        topic = next((t for t in topics if t in have), None)
        if topic is None:
            raise BagError(f"{bag_path}: no pose topic (looked for {', '.join(topics)})")
        if have[topic] != ODOMETRY:
            raise BagError(f"{bag_path}: {topic} is {have[topic]}, expected {ODOMETRY}")
        t, x, y = [], [], []
        for raw in bag.messages(bag.connections_for([topic])):
            try:
                pose = odometry_to_pose(bag.deserialize(raw))
            except Exception:
                continue
            t.append(pose.stamp_ns)
            x.append(pose.x)
            y.append(pose.y)
    if not t:
        raise BagError(f"{bag_path}: {topic} has no readable message")
    order = np.argsort(np.asarray(t, np.int64), kind="stable")
    return (topic, np.asarray(t, np.int64)[order], np.asarray(x)[order],
            np.asarray(y)[order])


def _to_world(x: np.ndarray, y: np.ndarray, origin: tuple[float, float, float]
              ) -> tuple[np.ndarray, np.ndarray]:
    ox, oy, oyaw = origin
    c, s = math.cos(oyaw), math.sin(oyaw)
    return ox + c * x - s * y, oy + s * x + c * y


def score_recorded(
    specs: Sequence[BagSpec],
    tilemap: TileMap,
    params: Params,
    *,
    failure_zone: Sequence[str] = FAILURE_ZONE,
    pose_topics: Sequence[str] = POSE_TOPICS,
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0),
    world_name: str | None = None,
    lidar_only: bool = False,
    on_bag: Callable[[BagSpec], None] | None = None,
) -> RecordedResult:
    """Score every bag into the table, per-condition statistics and the summary document."""
    from ...apps.scoring import score_bag

    tables, starts, notes = [], {}, []
    for spec in specs:
        topic, pt, px, py = read_poses(spec.path, pose_topics)
        wx, wy = _to_world(px, py, origin)
        verdicts: list[Verdict] = []
        res = score_bag(spec.path, None, params, progress=False, lidar_only=lidar_only,
                        on_verdict=verdicts.append)
        stamps = np.fromiter((v.stamp_ns for v in verdicts), np.int64, len(verdicts))
        x, y = interpolate_xy(stamps, pt, wx, wy)
        tiles = tilemap.assign(x, y)
        tables.append(TaggedTable.from_verdicts(verdicts, spec.condition, spec.trial, tiles))
        starts[(spec.condition, spec.trial)] = int(pt[0]) if pt.size else 0
        notes.append({"bag": str(spec.path), "condition": spec.condition, "trial": spec.trial,
                      "pose_topic": topic, "mode": res.mode, "scans": res.scans,
                      "watchdog": res.watchdog, "unplaced": int(np.count_nonzero(tiles == ""))})
        if on_bag:
            on_bag(spec)
    table = concat_tables(tables)
    conds = list(dict.fromkeys(s.condition for s in specs))
    stats = {c: condition_stats(table, c, tilemap.names, failure_zone) for c in conds}
    summary = build_summary(
        stats,
        config={"recorded_bags": notes, "trials": max(s.trial for s in specs) + 1,
                "duration_s": None, "seed": None, "origin": list(origin)},
        params=params_to_dict(params),
        profile=params.profile_label,
        depth_behaviour="recorded: whatever the real depth camera measured",
        world=world_name,
        n_verdicts=len(table),
    )
    summary["claims"] = check_claims(summary)
    return RecordedResult(table, stats, summary, starts)
