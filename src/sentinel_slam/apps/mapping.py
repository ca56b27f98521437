"""A map_server map from a bag's scans and TF (`sentinel map`): hit / pass occupancy at 5 cm,
reflection-aware by default (glass panes and mirror faces drawn in, a mirror's ghosts left out:
:mod:`sentinel_slam.core.reflections`), plain on request.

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

Two passes over the bag (extent, then counts) keep memory to the grid; the reflection-aware
map reads it four to seven times (extent, returns, crossings, then a round or more of which
returns came through a specular surface once the surfaces are known). Its cells outside the
glass, mirrors, ghosts and what lies behind a mirror follow the same rule on the same counts,
so they are the plain map's.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..core.beam_rays import Rays
from ..core.grid_map import GridMap
from ..core.reflection_grid import ReflectionGrid, map_rays
from ..core.reflections import ReflectionMap, classify
from ..errors import BagError, InputError
from ..params import Params, get_profile
from ..progress import progress as progress_report
from ..ros.bag import BagReader
from ..ros.map_aware import MapAware
from ..ros.maps import write_map_file
from ..ros.messages import MSGTYPES, msg_to_scan, tfmsg_to_transforms
from ..types import Scan

__all__ = ["MapBuild", "build_map", "reflection_map", "scans_with_poses"]


@dataclass
class MapBuild:
    """What `build_map` did."""

    scans: int = 0
    scans_without_pose: int = 0
    width: int = 0
    height: int = 0
    occupied: int = 0
    free: int = 0
    surfaces: int = 0      # reflection-aware only: specular surfaces drawn
    specular: int = 0      # cells classed glass, mirror or other specular
    ghost: int = 0         # cells classed ghost
    tiles: int = 0         # evidence tiles allocated and the memory they held
    tile_bytes: int = 0


class _PoseOnly:
    """The engine face MapAware feeds: keeps the last map-frame pose of the base, its twist
    and the laser's mount."""

    def __init__(self) -> None:
        self.mount = np.eye(4)
        self.base: tuple[float, float, float, float, float] | None = None  # x, y, yaw, v, w

    def set_map(self, ref_map, laser_in_base) -> None:
        self.mount = laser_in_base.matrix

    def feed_pose(self, pose, v_mps: float = 0.0, w_rps: float = 0.0) -> None:
        if not math.isfinite(pose.x):
            self.base = None
            return
        v = float(v_mps) if math.isfinite(v_mps) else 0.0
        w = float(w_rps) if math.isfinite(w_rps) else 0.0
        self.base = (pose.x, pose.y, pose.yaw, v, w)


@dataclass(frozen=True)
class _Motion:
    """The base's map pose and twist at a scan's stamp and the laser's mount."""

    x: float
    y: float
    yaw: float
    v: float
    w: float
    mount: np.ndarray

    def laser_at(self, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The laser's map position (x, y) and yaw `t_s` seconds after the scan's stamp, the
        base moving with its twist (first order, as the map test deskews a sweep)."""
        mx, my = float(self.mount[0, 3]), float(self.mount[1, 3])
        myaw = math.atan2(self.mount[1, 0], self.mount[0, 0])
        yb = self.yaw + self.w * t_s
        mid = self.yaw + 0.5 * self.w * t_s
        bx = self.x + self.v * t_s * np.cos(mid)
        by = self.y + self.v * t_s * np.sin(mid)
        c, s = np.cos(yb), np.sin(yb)
        return bx + c * mx - s * my, by + s * mx + c * my, yb + myaw


def _scans_with_motion(bag: BagReader, params: Params, until_ns: int | None = None,
                       bar: Any = None) -> Iterator[tuple[Scan, _Motion | None]]:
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
            if bar is not None:
                bar.update(1)
            scan = msg_to_scan(msg)
            if until_ns is not None and scan.stamp_ns > until_ns:
                continue
            note = aware.before_scan(scan)
            if note or sink.base is None:
                yield scan, None
            else:
                yield scan, _Motion(*sink.base, sink.mount.copy())


def scans_with_poses(bag: BagReader, params: Params, until_ns: int | None = None
                     ) -> Iterator[tuple[Scan, tuple[float, float, float] | None]]:
    """Every decodable scan (header stamp <= `until_ns`) with the laser's map pose at its
    stamp (x, y, yaw) or None."""
    for scan, motion in _scans_with_motion(bag, params, until_ns):
        if motion is None:
            yield scan, None
        else:
            x, y, yaw = motion.laser_at(np.zeros(1))
            yield scan, (float(x[0]), float(y[0]), float(yaw[0]))


def _beam_points(scan: Scan, motion: _Motion, params: Params
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Map-frame origins (x, y), directions and ranges of the valid returns: beam i leaves
    from where the laser is i x time_increment after the stamp (a sweep of a turning robot
    would otherwise draw its walls turned by the sweep's rotation)."""
    r = scan.ranges.astype(np.float64)
    lo, hi = ((params.geometric.r_min, params.geometric.r_max)
              if params.geometric.override_range_limits else (scan.range_min, scan.range_max))
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(r) & (r > lo) & (r < hi)
    dt = float(scan.time_increment) if math.isfinite(scan.time_increment) else 0.0
    i = np.flatnonzero(ok)
    ox, oy, yaw = motion.laser_at(i * max(dt, 0.0))
    return ox, oy, yaw + scan.angle_min + i * scan.angle_increment, r[ok]


def _extent(bag: BagReader, params: Params, until_ns: int | None, max_range_m: float,
            res: float, info: MapBuild, bar: Any = None) -> tuple[np.ndarray, int, int]:
    """Pass 1: the grid's origin and size from the extent of the returns (and the laser)."""
    lo = np.array([np.inf, np.inf])
    hi = -lo
    for scan, motion in _scans_with_motion(bag, params, until_ns, bar):
        info.scans += 1
        if motion is None:
            info.scans_without_pose += 1
            continue
        ox, oy, a, r = _beam_points(scan, motion, params)
        keep = r <= max_range_m
        ox, oy, a, r = ox[keep], oy[keep], a[keep], r[keep]
        lx, ly, _ = motion.laser_at(np.zeros(1))
        px = np.concatenate([ox + r * np.cos(a), lx])
        py = np.concatenate([oy + r * np.sin(a), ly])
        lo = np.minimum(lo, [px.min(), py.min()])
        hi = np.maximum(hi, [px.max(), py.max()])
    if not np.all(np.isfinite(lo)):
        raise BagError(f"no scan of {bag.path} has a pose in the map frame (needs /tf "
                       f"map -> ... -> the scan's frame)")
    origin = np.floor(lo / res) * res - 5 * res
    nx, ny = (int(v) for v in np.ceil((hi - origin) / res) + 5)
    return origin, nx, ny


def _map_rays(bag: BagReader, params: Params, until_ns: int | None, max_range_m: float,
              bar: Any = None) -> Iterator[Rays]:
    """Every posed scan's valid returns within `max_range_m` as map-frame rays."""
    for scan, motion in _scans_with_motion(bag, params, until_ns, bar):
        if motion is None:
            continue
        ox, oy, a, r = _beam_points(scan, motion, params)
        keep = r <= max_range_m
        yield map_rays(ox[keep], oy[keep], a[keep], r[keep])


def _check(resolution_m: float, min_hit_scans: int) -> None:
    if resolution_m <= 0.0:
        raise InputError(f"resolution must be positive, got {resolution_m:g}")
    if min_hit_scans < 1:
        raise InputError(f"min hit scans must be at least 1, got {min_hit_scans}")


def reflection_map(
    bag_path: str | Path, *, until_ns: int | None = None, resolution_m: float = 0.05,
    occupied_ratio: float = 0.1, min_seen: int = 2, min_hit_scans: int = 2,
    max_range_m: float = 30.0, params: Params | None = None, progress: bool | None = False,
) -> tuple[ReflectionMap, tuple[float, float], MapBuild]:
    """The reflection-aware classification of a bag's scans up to `until_ns` (nothing
    written): the :class:`~sentinel_slam.core.reflections.ReflectionMap` over the plain map's
    grid, that grid's origin (x, y) and counts.

    Four passes over the bag: the extent (the plain map's origin, so the two maps share
    their cells), the returns (:meth:`ReflectionGrid.add_returns`: where each cell's surface
    lies), the crossings (:meth:`ReflectionGrid.add_passes`, judged against those surfaces),
    and, once the specular surfaces are known, which returns came through one
    (:meth:`ReflectionGrid.attribute`). `progress`: see :func:`sentinel_slam.progress.progress`
    (the three first passes, then each round of attribution)."""
    params = params if params is not None else get_profile("paper")
    _check(resolution_m, min_hit_scans)
    res = float(resolution_m)
    info = MapBuild()
    p = params.detection.reflections
    with BagReader(bag_path) as bag:
        if params.topics.scan not in bag.topics():
            raise BagError(f"scan topic {params.topics.scan} not found in {bag.path}")
        n_scans = sum(c.msgcount for c in bag.connections_for([params.topics.scan]))
        bar = progress_report(3 * n_scans, "scans (3 passes)", "scan", progress,
                              prefix="sentinel map")
        origin, nx, ny = _extent(bag, params, until_ns, max_range_m, res, info, bar)
        grid = ReflectionGrid.from_params(res, float(origin[0]), float(origin[1]), p)
        for rays in _map_rays(bag, params, until_ns, max_range_m, bar):
            grid.add_returns(rays)
        grid.update_lines(p.line_radius_cells, p.min_normal_hits, p.narrow_resultant,
                          p.normal_agree_rad)
        for rays in _map_rays(bag, params, until_ns, max_range_m, bar):
            grid.add_passes(rays)
        bar.close()
        # every crossing was judged against the lines of all the returns: a run's two sides
        # can be judged (specular_surfaces.two_sided)
        rule = {"occupied_ratio": occupied_ratio, "min_seen": min_seen,
                "min_hit_scans": min_hit_scans, "both_sides": True}
        window = (0, 0, nx, ny)
        result = classify(grid, p, window=window, **rule)
        # rounds: attribute every scan to the surfaces found, classify again on the returns
        # that reached each cell directly, until the surfaces stay the same
        for k in range(p.max_rounds):
            if not result.surfaces:
                break
            grid.clear_via(result.surfaces, min_hits=p.min_normal_hits)
            bar = progress_report(n_scans, f"scans (attribution round {k + 1})", "scan",
                                  progress, prefix="sentinel map")
            for rays in _map_rays(bag, params, until_ns, max_range_m, bar):
                grid.attribute(rays, result.first_crossing)
            bar.close()
            before = result.surface_id >= 0
            result = classify(grid, p, window=window, **rule)
            if np.array_equal(before, result.surface_id >= 0):
                break
    occ = result.occupancy
    info.width, info.height = nx, ny
    info.occupied = int((occ == 100).sum())
    info.free = int((occ == 0).sum())
    info.tiles, info.tile_bytes = len(grid.tiles), grid.nbytes
    return result, (float(origin[0]), float(origin[1])), info


def build_map(
    bag_path: str | Path, out_dir: str | Path, *, until_ns: int | None = None,
    resolution_m: float = 0.05, occupied_ratio: float = 0.1, min_seen: int = 2,
    min_hit_scans: int = 2,
    max_range_m: float = 30.0, params: Params | None = None, force: bool = False,
    plain: bool = False, progress: bool | None = False,
) -> tuple[Path, MapBuild]:
    """Write the map in `out_dir` from the bag's scans up to `until_ns` (header stamps);
    returns the map YAML's path and counts. Returns beyond `max_range_m` add neither hits nor
    passes (a far return's direction error spans many cells).

    Reflection-aware (the default): ``map.yaml`` + ``map.pgm`` with the specular surfaces
    occupied and the ghosts not, ``reflections.yaml`` + ``reflections.pgm`` (the class per
    cell) and ``surfaces.yaml`` (see :mod:`sentinel_slam.ros.reflection_files`). `plain`:
    ``map.yaml`` + ``map.pgm`` only, every return counted as it came. `progress`: see
    :func:`sentinel_slam.progress.progress`."""
    params = params if params is not None else get_profile("paper")
    _check(resolution_m, min_hit_scans)
    if plain:
        return _build_plain(bag_path, out_dir, until_ns=until_ns, resolution_m=resolution_m,
                            occupied_ratio=occupied_ratio, min_seen=min_seen,
                            min_hit_scans=min_hit_scans, max_range_m=max_range_m,
                            params=params, force=force, progress=progress)
    from ..ros.reflection_files import check_outputs, write_reflection_map

    check_outputs(out_dir, force)
    result, origin, info = reflection_map(
        bag_path, until_ns=until_ns, resolution_m=resolution_m,
        occupied_ratio=occupied_ratio, min_seen=min_seen, min_hit_scans=min_hit_scans,
        max_range_m=max_range_m, params=params, progress=progress)
    info.surfaces = len(result.surfaces)
    info.specular = sum(result.count(k) for k in ("glass", "mirror", "other_specular"))
    info.ghost = result.count("ghost")
    path = write_reflection_map(result, origin, out_dir, force=force)
    return path, info


def _build_plain(
    bag_path: str | Path, out_dir: str | Path, *, until_ns: int | None,
    resolution_m: float, occupied_ratio: float, min_seen: int, min_hit_scans: int,
    max_range_m: float, params: Params, force: bool, progress: bool | None,
) -> tuple[Path, MapBuild]:
    """The plain map (``--plain``): every return a hit where it ended."""
    res = float(resolution_m)
    info = MapBuild()
    with BagReader(bag_path) as bag:
        if params.topics.scan not in bag.topics():
            raise BagError(f"scan topic {params.topics.scan} not found in {bag.path}")
        n_scans = sum(c.msgcount for c in bag.connections_for([params.topics.scan]))
        bar = progress_report(2 * n_scans, "scans (2 passes)", "scan", progress,
                              prefix="sentinel map")
        origin, nx, ny = _extent(bag, params, until_ns, max_range_m, res, info, bar)
        hits = np.zeros(nx * ny, np.int64)
        hit_scans = np.zeros(nx * ny, np.int64)
        seen = np.zeros(nx * ny, np.int64)
        # pass 2: hits and passes
        for scan, motion in _scans_with_motion(bag, params, until_ns, bar):
            if motion is None:
                continue
            ox, oy, a, r = _beam_points(scan, motion, params)
            keep = r <= max_range_m
            ox, oy, a, r = ox[keep], oy[keep], a[keep], r[keep]
            if r.size == 0:
                continue
            c, s = np.cos(a), np.sin(a)
            hx = np.floor((ox + r * c - origin[0]) / res).astype(np.intp)
            hy = np.floor((oy + r * s - origin[1]) / res).astype(np.intp)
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
            px = np.floor((ox[beam] + d * c[beam] - origin[0]) / res).astype(np.intp)
            py = np.floor((oy[beam] + d * s[beam] - origin[1]) / res).astype(np.intp)
            cell = py * nx + px
            uniq = np.unique(beam.astype(np.int64) * (nx * ny) + cell)
            cell = uniq % (nx * ny)
            cell = cell[~np.isin(cell, hit_cell)]   # a cell this scan hits is not also passed
            np.add.at(seen, cell, 1)
    bar.close()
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
