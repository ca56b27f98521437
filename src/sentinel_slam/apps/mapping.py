"""A map_server map from a bag's scans and TF (`sentinel map`): hit / pass occupancy at 5 cm.

Every scan up to `until` is projected with the laser's pose in the map at its stamp (the TF
chain map -> ... -> the scan's frame, as :class:`~.map_aware.MapAware` finds it). Per cell, as
Karto / slam_toolbox count it: a *hit* where a valid return ends, a *pass* for every cell a
beam crosses before its return (beams without a return mark nothing). A cell is occupied when
it was seen at least ``min_seen`` times (Karto's ``min_pass_through`` 2), hits / (hits +
passes) exceeds ``occupied_ratio`` (slam_toolbox's ``occupancy_threshold`` 0.1) and at least
``min_hit_scans`` scans returned from it; free when seen that often otherwise, unknown when
never or rarely seen.

``min_hit_scans`` is 2, where Karto has no such rule: a cell only one scan of a whole mapping
run returned from is not evidence of structure. It is as likely a person walking past (one
scan every few seconds sees them once), a mixed pixel at a wall's end or a grazing hit
bloating a corner, and each such cell becomes a wall the map detector then expects and flags
every later beam through (on two real buildings, a map of the first half and the second half
scored with it, it more than halves the valid beams masked). A wall returns in every scan
that sees it. It counts scans, not returns: one dense scan returns many beams from a person
close by. On a robot mapping at 10 Hz a person walking past is in many scans; the passes of
the beams through the cells they left make those cells free.

Two passes over the bag (extent, then counts) keep memory to the grid.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..core.grid_map import GridMap
from ..errors import BagError, InputError
from ..params import Params, get_profile
from ..ros.bag import BagReader
from ..ros.map_aware import MapAware
from ..ros.maps import write_map_file
from ..ros.messages import MSGTYPES, msg_to_scan, tfmsg_to_transforms
from ..types import Scan

__all__ = ["MapBuild", "build_map", "scans_with_poses"]


@dataclass
class MapBuild:
    """What `build_map` did."""

    scans: int = 0
    scans_without_pose: int = 0
    width: int = 0
    height: int = 0
    occupied: int = 0
    free: int = 0


class _PoseOnly:
    """The engine face MapAware feeds: keeps the last map-frame pose of the laser."""

    def __init__(self) -> None:
        self.mount = np.eye(4)
        self.pose: tuple[float, float, float] | None = None

    def set_map(self, ref_map, laser_in_base) -> None:
        self.mount = laser_in_base.matrix

    def feed_pose(self, pose, v_mps: float = 0.0, w_rps: float = 0.0) -> None:
        if not math.isfinite(pose.x):
            self.pose = None
            return
        mx, my = float(self.mount[0, 3]), float(self.mount[1, 3])
        myaw = math.atan2(self.mount[1, 0], self.mount[0, 0])
        c, s = math.cos(pose.yaw), math.sin(pose.yaw)
        self.pose = (pose.x + c * mx - s * my, pose.y + s * mx + c * my, pose.yaw + myaw)


def scans_with_poses(bag: BagReader, params: Params, until_ns: int | None = None
                     ) -> Iterator[tuple[Scan, tuple[float, float, float] | None]]:
    """Every decodable scan (header stamp <= `until_ns`) with the laser's map pose or None."""
    t = params.topics
    sink = _PoseOnly()
    # an empty placeholder grid: MapAware only needs its frame for the lookups
    aware = MapAware(sink, grid=GridMap(np.zeros((1, 1), np.int8), 1.0))
    conns = bag.connections_for([t.scan, t.tf, t.tf_static])
    for raw in bag.messages(conns):
        topic = raw.connection.topic
        kind = bag.cdr_msgtype(raw.connection)
        try:
            msg = bag.deserialize(raw)
        except Exception:
            continue
        if kind == MSGTYPES["tf"]:
            aware.on_tf(tfmsg_to_transforms(msg), static=topic == t.tf_static)
        elif topic == t.scan and kind == MSGTYPES["scan"]:
            scan = msg_to_scan(msg)
            if until_ns is not None and scan.stamp_ns > until_ns:
                continue
            note = aware.before_scan(scan)
            yield scan, (None if note else sink.pose)


def _beam_points(scan: Scan, pose: tuple[float, float, float], params: Params
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Map-frame laser origin (x, y), valid returns' angles and ranges."""
    r = scan.ranges.astype(np.float64)
    ang = scan.angle_min + np.arange(r.size) * scan.angle_increment
    lo, hi = ((params.geometric.r_min, params.geometric.r_max)
              if params.geometric.override_range_limits else (scan.range_min, scan.range_max))
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(r) & (r > lo) & (r < hi)
    return np.array(pose[:2]), pose[2] + ang[ok], r[ok], ok


def build_map(
    bag_path: str | Path, out_dir: str | Path, *, until_ns: int | None = None,
    resolution_m: float = 0.05, occupied_ratio: float = 0.1, min_seen: int = 2,
    min_hit_scans: int = 2,
    max_range_m: float = 30.0, params: Params | None = None, force: bool = False,
) -> tuple[Path, MapBuild]:
    """Write ``map.yaml`` + ``map.pgm`` in `out_dir` from the bag's scans up to `until_ns`
    (header stamps); returns the YAML's path and counts. Returns beyond `max_range_m` add
    neither hits nor passes (a far return's direction error spans many cells)."""
    params = params if params is not None else get_profile("paper")
    if resolution_m <= 0.0:
        raise InputError(f"resolution must be positive, got {resolution_m:g}")
    if min_hit_scans < 1:
        raise InputError(f"min hit scans must be at least 1, got {min_hit_scans}")
    res = float(resolution_m)
    info = MapBuild()
    with BagReader(bag_path) as bag:
        if params.topics.scan not in bag.topics():
            raise BagError(f"scan topic {params.topics.scan} not found in {bag.path}")
        # pass 1: the extent of the returns
        lo = np.array([np.inf, np.inf])
        hi = -lo
        for scan, pose in scans_with_poses(bag, params, until_ns):
            info.scans += 1
            if pose is None:
                info.scans_without_pose += 1
                continue
            o, a, r, _ = _beam_points(scan, pose, params)
            keep = r <= max_range_m
            px, py = o[0] + r[keep] * np.cos(a[keep]), o[1] + r[keep] * np.sin(a[keep])
            lo = np.minimum(lo, [min(px.min(initial=o[0]), o[0]), min(py.min(initial=o[1]), o[1])])
            hi = np.maximum(hi, [max(px.max(initial=o[0]), o[0]), max(py.max(initial=o[1]), o[1])])
        if not np.all(np.isfinite(lo)):
            raise BagError(f"no scan of {bag.path} has a pose in the map frame (needs /tf "
                           f"map -> ... -> the scan's frame)")
        origin = np.floor(lo / res) * res - 5 * res
        nx, ny = (int(v) for v in np.ceil((hi - origin) / res) + 5)
        hits = np.zeros(nx * ny, np.int64)
        hit_scans = np.zeros(nx * ny, np.int64)
        seen = np.zeros(nx * ny, np.int64)
        # pass 2: hits and passes
        for scan, pose in scans_with_poses(bag, params, until_ns):
            if pose is None:
                continue
            o, a, r, _ = _beam_points(scan, pose, params)
            keep = r <= max_range_m
            a, r = a[keep], r[keep]
            if r.size == 0:
                continue
            c, s = np.cos(a), np.sin(a)
            hx = np.floor((o[0] + r * c - origin[0]) / res).astype(np.intp)
            hy = np.floor((o[1] + r * s - origin[1]) / res).astype(np.intp)
            hit_cell = hy * nx + hx
            np.add.at(hits, hit_cell, 1)
            np.add.at(seen, hit_cell, 1)
            hit_scans[np.unique(hit_cell)] += 1
            # passes: samples every half cell up to half a cell short of the return, each cell
            # counted once per beam
            k = np.floor((r - 0.5 * res) / (0.5 * res)).astype(np.int64)
            k = np.maximum(k, 0)
            beam = np.repeat(np.arange(r.size), k)
            step = np.concatenate([np.arange(n) for n in k.tolist()]) if k.sum() else \
                np.zeros(0, np.int64)
            d = (step + 0.5) * 0.5 * res
            px = np.floor((o[0] + d * c[beam] - origin[0]) / res).astype(np.intp)
            py = np.floor((o[1] + d * s[beam] - origin[1]) / res).astype(np.intp)
            cell = py * nx + px
            uniq = np.unique(beam.astype(np.int64) * (nx * ny) + cell)
            cell = uniq % (nx * ny)
            cell = cell[~np.isin(cell, hit_cell)]   # a cell this scan hits is not also passed
            np.add.at(seen, cell, 1)
    ratio = np.divide(hits, seen, out=np.zeros(seen.shape), where=seen > 0)
    data = np.full(nx * ny, -1, np.int8)
    known = seen >= min_seen
    occ = known & (ratio > occupied_ratio) & (hit_scans >= min_hit_scans)
    data[known] = 0
    data[occ] = 100
    grid = GridMap(data.reshape(ny, nx), res, (float(origin[0]), float(origin[1]), 0.0))
    info.width, info.height = nx, ny
    info.occupied = int(occ.sum())
    info.free = int((known & ~occ).sum())
    path = write_map_file(grid, out_dir, force=force)
    return path, info
