"""Where the unreliable scans were: verdicts placed on a world's tiles and a grid, over all runs.

Each verdict (CSV row) is placed at the robot's position at its stamp, linearly interpolated
from a pose topic of the input bag (header stamps, the scans' clock). The pose must be in the
world file's frame: `/ground_truth/odom` in simulated bags, a localisation output
(`/amcl_pose`, `/pose`...) or a map-aligned odometry in real ones. A verdict more than
`MAX_POSE_GAP_S` from the nearest pose is left unlocated (counted, not guessed).

Per bag this runs on a worker, right after scoring or as a small task of its own when the map is
asked for later, and is cached in `DIR/bags/<name>/spatial.json` (keyed by the world file's
content, the pose topic and the bag's manifest); the fleet map sums the bags' caches.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ...errors import BagError, InputError, SentinelError, WorldError
from ...records import read_scan_csv
from .jobs import CSV, MANIFEST, BagJob, JobResult, read_json, write_json_atomic
from .stats import GATES

if TYPE_CHECKING:
    from ...site import Site

__all__ = [
    "MAX_POSE_GAP_S",
    "SPATIAL",
    "SpatialSpec",
    "locate_bag",
    "plot_spatial",
    "resolve_world",
    "run_spatial",
    "spatial_state",
    "spatial_summary",
]

SPATIAL = "spatial.json"
MAX_POSE_GAP_S = 0.5
GROUND_TRUTH_TOPIC = "/ground_truth/odom"
_GRID_CELLS = 40  # cells along the world's longer side
_POSE_TYPES = (
    "nav_msgs/msg/Odometry",
    "geometry_msgs/msg/PoseStamped",
    "geometry_msgs/msg/PoseWithCovarianceStamped",
)


@dataclass(frozen=True)
class SpatialSpec:
    """What the map needs on a worker: the world (file path or built-in name), its content
    digest, the pose topic (None: ground truth if the bag has it, else the odometry topic),
    and the grid."""

    world: str
    digest: str
    pose_topic: str | None
    origin: tuple[float, float]
    cell_m: float
    shape: tuple[int, int]  # (nx, ny)


def _load_world(world: str) -> Site:
    from ...site import BUILTIN_WORLDS, builtin_site, load_site

    if Path(world).is_file():
        return load_site(world)
    if world in BUILTIN_WORLDS:
        return builtin_site(world)
    raise WorldError(f"world file not found: {world}")


def _world_bounds(w: Site) -> tuple[float, float, float, float]:
    xs: list[float] = []
    ys: list[float] = []
    for wall in w.walls:
        xs += [wall.p0[0], wall.p1[0]]
        ys += [wall.p0[1], wall.p1[1]]
    for t in w.tiles:
        xs += t.polygon[:, 0].tolist()
        ys += t.polygon[:, 1].tolist()
    if not xs:
        raise WorldError("world has neither walls nor tiles: nothing to map")
    return min(xs), min(ys), max(xs), max(ys)


def resolve_world(world: str, pose_topic: str | None = None) -> SpatialSpec:
    """Check the world on the client (one-line WorldError if it is bad) and fix the grid."""
    w = _load_world(world)
    if Path(world).is_file():
        blob = Path(world).read_bytes()
        world_ref = str(Path(world).resolve())
    else:
        blob = world.encode()
        world_ref = world
    x0, y0, x1, y1 = _world_bounds(w)
    extent = max(x1 - x0, y1 - y0, 1e-3)
    cell = _nice(extent / _GRID_CELLS)
    nx = max(1, math.ceil((x1 - x0) / cell))
    ny = max(1, math.ceil((y1 - y0) / cell))
    from ... import __version__

    digest = hashlib.sha256(blob + __version__.encode()).hexdigest()[:16]
    return SpatialSpec(world_ref, digest, pose_topic, (x0, y0), cell, (nx, ny))


def _nice(x: float) -> float:
    """1, 2 or 5 times a power of ten, at least x."""
    e = 10.0 ** math.floor(math.log10(x))
    for m in (1.0, 2.0, 5.0, 10.0):
        if m * e >= x * (1 - 1e-9):
            return m * e
    return 10.0 * e


# --------------------------------------------------------------------------- per bag


def _pose_track(source: str, topic: str | None, default_odom: str) -> tuple[str, np.ndarray]:
    """(topic, array (n, 3) of stamp_s, x, y) sorted by stamp, from the bag's pose topic."""
    from ...ros.bag import BagReader
    from ...ros.messages import stamp_ns

    with BagReader(source) as bag:
        topics = bag.topics()
        if topic is None:
            topic = GROUND_TRUTH_TOPIC if GROUND_TRUTH_TOPIC in topics else default_odom
        if topic not in topics:
            raise BagError(f"{source}: no pose topic {topic} for the map (use --pose-topic)")
        if topics[topic] not in _POSE_TYPES:
            raise BagError(f"{source}: pose topic {topic} has type {topics[topic]}, expected "
                           f"one of {', '.join(_POSE_TYPES)}")
        rows = []
        for raw in bag.messages(bag.connections_for([topic])):
            try:
                msg = bag.deserialize(raw)
            except Exception:  # a malformed pose is skipped, like a gap in the track
                continue
            pose = msg.pose.pose if hasattr(msg.pose, "pose") else msg.pose
            rows.append((stamp_ns(msg.header.stamp) * 1e-9, float(pose.position.x),
                         float(pose.position.y)))
    track = np.asarray(rows, dtype=np.float64).reshape(-1, 3)
    return topic, track[np.argsort(track[:, 0], kind="stable")]


def _read_csv(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    by = read_scan_csv(path, need=("stamp", "r", "r_geo", "gate"))
    return (np.asarray(by["stamp"], float), np.asarray(by["r"], float),
            np.asarray(by["r_geo"], float), np.asarray(by["gate"], dtype=object))


def _interpolate(track: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """x, y at times t (linear), and a mask of the times within MAX_POSE_GAP_S of a pose."""
    if track.shape[0] == 0:
        nan = np.full(t.shape, np.nan)
        return nan, nan, np.zeros(t.shape, bool)
    ts = track[:, 0]
    x = np.interp(t, ts, track[:, 1])
    y = np.interp(t, ts, track[:, 2])
    last = len(ts) - 1
    i = np.searchsorted(ts, t)
    gap = np.minimum(np.abs(t - ts[np.clip(i - 1, 0, last)]), np.abs(ts[np.clip(i, 0, last)] - t))
    return x, y, gap <= MAX_POSE_GAP_S


def locate_bag(job: BagJob, spec: SpatialSpec) -> dict[str, Any]:
    """Per-tile and per-cell sums of one scored bag's verdicts (what spatial.json holds)."""
    out = Path(job.out_dir)
    world = _load_world(spec.world)
    topic, track = _pose_track(job.source, spec.pose_topic, job.params.topics.odometry)
    stamps, r, r_geo, gates = _read_csv(out / CSV)
    x, y, ok = _interpolate(track, stamps)
    tiles = world.tiles_at(x[ok], y[ok]) if ok.any() else np.zeros(0, dtype=object)
    per_tile: dict[str, Any] = {}
    rs, rgs, gs = r[ok], r_geo[ok], gates[ok]
    for name in world.tile_names:
        m = tiles == name
        if not m.any():
            continue
        per_tile[name] = {
            "scans": int(m.sum()),
            "r_sum": float(rs[m].sum()),
            "r_geo_sum": float(rgs[m].sum()),
            "counts": {g: int(np.count_nonzero(gs[m] == g)) for g in GATES},
        }
    ix = np.floor((x[ok] - spec.origin[0]) / spec.cell_m).astype(np.int64)
    iy = np.floor((y[ok] - spec.origin[1]) / spec.cell_m).astype(np.int64)
    inside = (ix >= 0) & (ix < spec.shape[0]) & (iy >= 0) & (iy < spec.shape[1])
    flat = ix[inside] * spec.shape[1] + iy[inside]
    size = spec.shape[0] * spec.shape[1]
    count = np.bincount(flat, minlength=size)
    r_sum = np.bincount(flat, weights=rs[inside], minlength=size)
    bad = np.bincount(flat, weights=(gs[inside] != "pass").astype(float), minlength=size)
    cells = np.flatnonzero(count)
    return {
        "pose_topic": topic,
        "verdicts": int(stamps.size),
        "located": int(ok.sum()),
        "tiles": per_tile,
        "cells": [[int(c), int(count[c]), float(r_sum[c]), float(bad[c])] for c in cells],
    }


def _key(job: BagJob, spec: SpatialSpec) -> dict[str, Any]:
    manifest = read_json(Path(job.out_dir) / MANIFEST) or {}
    return {
        "world": spec.digest,
        "pose_topic": spec.pose_topic,
        "grid": [list(spec.origin), spec.cell_m, list(spec.shape)],
        "bag": (manifest.get("input") or {}).get("digest"),
        "config_hash": manifest.get("config_hash"),
        "finished_at": manifest.get("finished_at"),
    }


def spatial_state(job: BagJob, spec: SpatialSpec) -> bool:
    """True when the bag's spatial.json matches its current outputs and this map."""
    doc = read_json(Path(job.out_dir) / SPATIAL)
    return doc is not None and doc.get("key") == _key(job, spec)


def run_spatial(job: BagJob, spec: SpatialSpec) -> JobResult:
    """Worker task: locate one scored bag and cache it (failures reported, never raised)."""
    import time

    from .jobs import one_line

    t0 = time.perf_counter()
    try:
        doc = locate_bag(job, spec)
    except SentinelError as exc:
        # The bag cannot be placed (no pose topic...): cached too, until the bag changes.
        message = f"map: {one_line(exc)}"
        write_json_atomic(Path(job.out_dir) / SPATIAL, {"key": _key(job, spec), "error": message})
        return JobResult(job.name, "failed", seconds=time.perf_counter() - t0, error=message,
                         kind="spatial")
    except Exception as exc:  # a crash: not cached, retried next time
        return JobResult(job.name, "failed", seconds=time.perf_counter() - t0,
                         error=f"map: {one_line(exc)}", kind="spatial")
    doc["key"] = _key(job, spec)
    write_json_atomic(Path(job.out_dir) / SPATIAL, doc)
    return JobResult(job.name, "ok", verdicts=doc["verdicts"],
                     seconds=time.perf_counter() - t0)


# --------------------------------------------------------------------------- fleet


def spatial_summary(jobs: list[BagJob], spec: SpatialSpec) -> dict[str, Any]:
    """Sum the bags' spatial.json files into the fleet map (fleet.json `spatial`)."""
    world = _load_world(spec.world)
    tiles: dict[str, dict[str, Any]] = {
        t: {"scans": 0, "bags": 0, "r_sum": 0.0, "r_geo_sum": 0.0,
            "counts": dict.fromkeys(GATES, 0)} for t in world.tile_names
    }
    size = spec.shape[0] * spec.shape[1]
    count = np.zeros(size)
    r_sum = np.zeros(size)
    bad = np.zeros(size)
    verdicts = located = bags = 0
    topics = set()
    failed = []
    for job in jobs:
        if not spatial_state(job, spec):
            continue
        doc = read_json(Path(job.out_dir) / SPATIAL) or {}
        if "error" in doc:
            failed.append({"bag": job.name, "error": str(doc["error"])})
            continue
        bags += 1
        topics.add(doc.get("pose_topic"))
        verdicts += int(doc.get("verdicts", 0))
        located += int(doc.get("located", 0))
        for name, t in (doc.get("tiles") or {}).items():
            agg = tiles.setdefault(name, {"scans": 0, "bags": 0, "r_sum": 0.0, "r_geo_sum": 0.0,
                                          "counts": dict.fromkeys(GATES, 0)})
            agg["scans"] += t["scans"]
            agg["bags"] += 1
            agg["r_sum"] += t["r_sum"]
            agg["r_geo_sum"] += t["r_geo_sum"]
            for g in GATES:
                agg["counts"][g] += t["counts"][g]
        for c, n, rs, b in doc.get("cells") or []:
            count[c] += n
            r_sum[c] += rs
            bad[c] += b
    tile_out = {}
    for name, t in tiles.items():
        n = t["scans"]
        tile_out[name] = {
            "scans": n,
            "bags": t["bags"],
            "r_mean": t["r_sum"] / n if n else None,
            "r_geo_mean": t["r_geo_sum"] / n if n else None,
            "counts": t["counts"],
            "states": {g: (t["counts"][g] / n if n else 0.0) for g in GATES},
        }
    nz = np.flatnonzero(count)
    nx, ny = spec.shape
    return {
        "world": spec.world,
        "pose_topic": ", ".join(sorted(str(t) for t in topics)) or spec.pose_topic or "auto",
        "bags": bags,
        "scans": verdicts,
        "located": located,
        "failed": failed,
        "tiles": tile_out,
        "grid": {
            "origin": list(spec.origin),
            "cell_m": spec.cell_m,
            "shape": [nx, ny],
            # Sparse: [ix, iy, verdicts, mean R, non-pass share] of the visited cells.
            "cells": [[int(c // ny), int(c % ny), int(count[c]), float(r_sum[c] / count[c]),
                       float(bad[c] / count[c])] for c in nz],
        },
    }


def plot_spatial(ax: Any, spatial: dict[str, Any]) -> None:
    """Mean R per visited cell over all runs, with the world's walls and tiles."""
    grid = spatial["grid"]
    nx, ny = grid["shape"]
    img = np.full((ny, nx), np.nan)
    for ix, iy, _n, r_mean, _bad in grid["cells"]:
        img[iy, ix] = r_mean
    x0, y0 = grid["origin"]
    cell = grid["cell_m"]
    im = ax.imshow(img, origin="lower", extent=(x0, x0 + nx * cell, y0, y0 + ny * cell),
                   vmin=0.0, vmax=1.0, cmap="RdYlGn", interpolation="nearest")
    try:
        world = _load_world(spatial["world"])
    except (WorldError, InputError):
        world = None
    if world is not None:
        for wall in world.walls:
            ax.plot([wall.p0[0], wall.p1[0]], [wall.p0[1], wall.p1[1]], color="k", lw=1.5)
        for t in world.tiles:
            poly = np.vstack([t.polygon, t.polygon[:1]])
            ax.plot(poly[:, 0], poly[:, 1], color="0.5", lw=0.6, ls="--")
            tile = spatial["tiles"].get(t.name) or {}
            label = t.name if tile.get("r_mean") is None else f"{t.name}\n{tile['r_mean']:.2f}"
            ax.text(*t.centroid, label, ha="center", va="center", fontsize=7)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"Mean R over {spatial['bags']} runs ({spatial['located']} verdicts located)")
    ax.figure.colorbar(im, ax=ax, label="mean R")
