"""A site: the floor plan a world file describes, without the simulator.

The walls and obstacles (each obstacle face one wall, its material named after the world's
condition), the named floor tiles and the failure zone: what the fleet's spatial map and
``sentinel report`` place verdicts on. The simulator's world (:mod:`sentinel_slam.sim.world`)
is a site plus the robot, its path and sensors, the material physics and the faults; it reads
the site part of the file with the functions here, so both read it the same way.

A world file is YAML (see ``sim/worlds/arena.yaml`` for every key, documented). Distances in
metres, angles in degrees in the file (`_deg` keys) and radians once loaded. Every malformed
key raises `WorldError` naming the key. Reading a site checks the site's keys and ignores the
simulator's (a site needs no robot), so a file the simulator accepts is a site, and a floor
plan with tiles and no robot is one too.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from .errors import WorldError

__all__ = [
    "BUILTIN_WORLDS",
    "Reader",
    "Site",
    "Tile",
    "Wall",
    "active_window",
    "builtin_site",
    "builtin_world_text",
    "load_site",
    "parse_conditions",
    "parse_site",
    "parse_tiles",
    "parse_walls",
    "read_point",
    "read_world_file",
    "site_from_doc",
    "tile_at",
    "tiles_at",
]

BUILTIN_WORLDS = ("arena", "corridor", "corridor_long", "corridor_doors", "round_room", "office")
# the world file's top-level keys only the simulator reads (a site ignores them)
SIMULATOR_KEYS = frozenset({"materials", "path", "sensors", "robot", "faults", "phases",
                            "duration_s", "start_stamp_s"})


@dataclass(frozen=True)
class Wall:
    """A vertical slab from `base_m` to `height_m` above the floor along p0 -> p1.

    `group`/`face` name the obstacle and face it belongs to (conditions re-material by them).
    `active_s` = (on, off) in seconds from the run start: the wall exists only then (time-varying
    worlds, e.g. handheld sheets); None = always.
    """

    name: str
    p0: tuple[float, float]
    p1: tuple[float, float]
    height_m: float
    material: str
    base_m: float = 0.0
    group: str = ""
    face: str = ""
    active_s: tuple[float, float] | None = None

    def active_at(self, t_s: float) -> bool:
        return self.active_s is None or self.active_s[0] <= t_s < self.active_s[1]


@dataclass(frozen=True)
class Tile:
    """A named region of the floor (polygon, counter-clockwise or not)."""

    name: str
    polygon: np.ndarray  # (n, 2)

    def contains(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Even-odd point-in-polygon test (points on the lower/left edges are inside)."""
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        inside = np.zeros(np.broadcast(x, y).shape, dtype=bool)
        px, py = self.polygon[:, 0], self.polygon[:, 1]
        for i in range(len(px)):
            x0, y0, x1, y1 = px[i - 1], py[i - 1], px[i], py[i]
            if y0 == y1:
                continue
            cond = (y0 <= y) != (y1 <= y)
            xint = x0 + (y - y0) * (x1 - x0) / (y1 - y0)
            inside ^= cond & (x < xint)
        return inside

    @property
    def centroid(self) -> tuple[float, float]:
        return float(self.polygon[:, 0].mean()), float(self.polygon[:, 1].mean())


class Reader:
    """Typed access to a YAML mapping with errors that name the full key."""

    def __init__(self, d: Any, key: str, src: str) -> None:
        if not isinstance(d, dict):
            raise WorldError(f"{src}: {key or 'world'}: expected a mapping")
        self.d, self.key, self.src = d, key, src
        self.used: set[str] = set()

    def k(self, name: str) -> str:
        return f"{self.key}.{name}" if self.key else name

    def err(self, name: str, msg: str) -> WorldError:
        return WorldError(f"{self.src}: {self.k(name)}: {msg}")

    def has(self, name: str) -> bool:
        return name in self.d

    def raw(self, name: str, default: Any = ...) -> Any:
        self.used.add(name)
        if name not in self.d:
            if default is ...:
                raise self.err(name, "missing")
            return default
        return self.d[name]

    def num(self, name: str, default: Any = ..., lo: float | None = None,
            hi: float | None = None, lo_open: bool = False) -> float:
        v = self.raw(name, default)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
            raise self.err(name, f"expected a finite number, got {v!r}")
        v = float(v)
        if lo is not None and (v < lo or (lo_open and v == lo)):
            raise self.err(name, f"must be {'>' if lo_open else '>='} {lo:g}, got {v:g}")
        if hi is not None and v > hi:
            raise self.err(name, f"must be <= {hi:g}, got {v:g}")
        return v

    def text(self, name: str, default: Any = ..., choices: tuple[str, ...] | None = None) -> str:
        v = self.raw(name, default)
        if not isinstance(v, str):
            raise self.err(name, f"expected a string, got {v!r}")
        if choices is not None and v not in choices:
            raise self.err(name, f"must be one of {', '.join(choices)}, got {v!r}")
        return v

    def flag(self, name: str, default: Any = ...) -> bool:
        v = self.raw(name, default)
        if not isinstance(v, bool):
            raise self.err(name, f"expected true or false, got {v!r}")
        return v

    def point(self, name: str, n: int = 2, default: Any = ...) -> tuple[float, ...]:
        v = self.raw(name, default)
        return read_point(v, n, self.src, self.k(name))

    def sub(self, name: str, default: Any = ...) -> Reader:
        v = self.raw(name, default)
        return Reader(v if v is not None else {}, self.k(name), self.src)

    def items(self, name: str, default: Any = ...) -> list[Any]:
        v = self.raw(name, default)
        if not isinstance(v, list):
            raise self.err(name, "expected a list")
        return v

    def done(self) -> None:
        extra = sorted(set(self.d) - self.used)
        if extra:
            raise self.err(extra[0], "unknown key")


def read_point(v: Any, n: int, src: str, key: str) -> tuple[float, ...]:
    ok = isinstance(v, (list, tuple)) and len(v) == n and all(
        isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(float(x))
        for x in v
    )
    if not ok:
        raise WorldError(f"{src}: {key}: expected a list of {n} finite numbers, got {v!r}")
    return tuple(float(x) for x in v)


def active_window(r: Reader, name: str) -> tuple[float, float] | None:
    if not r.has(name):
        return None
    a = r.point(name, 2)
    if not a[0] < a[1]:
        raise r.err(name, "need on < off")
    return a  # type: ignore[return-value]


def parse_walls(r: Reader, overrides: dict[str, Any],
                check_material: Callable[[str], object] | None = None) -> list[Wall]:
    """`walls` and `obstacles` (each obstacle face one wall), materials after the condition's
    `overrides`; `check_material` raises WorldError for a material name it does not know."""
    walls: list[Wall] = []
    names: set[str] = set()
    wall_over = overrides.get("walls", {})
    for i, w in enumerate(r.items("walls")):
        wr = Reader(w, f"walls[{i}]", r.src)
        name = wr.text("name", default=f"wall{i}")
        if name in names:
            raise wr.err("name", f"duplicate wall name {name!r}")
        names.add(name)
        p0, p1 = wr.point("from"), wr.point("to")
        if p0 == p1:
            raise wr.err("to", "zero-length wall")
        h = wr.num("height", lo=0.0, lo_open=True)
        base = wr.num("base", default=0.0, lo=0.0)
        if base >= h:
            raise wr.err("base", f"must be below height {h:g}")
        mat = wall_over.get(name, wr.text("material"))
        if check_material is not None:
            check_material(mat)
        walls.append(Wall(name, p0, p1, h, mat, base, "", "", active_window(wr, "active_s")))  # type: ignore[arg-type]
        wr.done()
    obs_over = overrides.get("obstacles", {})
    for i, o in enumerate(r.items("obstacles", default=[])):
        orr = Reader(o, f"obstacles[{i}]", r.src)
        name = orr.text("name", default=f"obstacle{i}")
        h = orr.num("height", lo=0.0, lo_open=True)
        base = orr.num("base", default=0.0, lo=0.0)
        active = active_window(orr, "active_s")
        if orr.has("box"):
            br = orr.sub("box")
            cx, cy = br.point("center")
            sx, sy = br.point("size")
            if sx <= 0 or sy <= 0:
                raise br.err("size", "must be > 0")
            yaw = math.radians(br.num("yaw_deg", default=0.0))
            br.done()
            corners = np.array([[-sx / 2, -sy / 2], [sx / 2, -sy / 2], [sx / 2, sy / 2],
                                [-sx / 2, sy / 2]])
            c, s = math.cos(yaw), math.sin(yaw)
            corners = corners @ np.array([[c, s], [-s, c]]) + [cx, cy]
            face_names = ["south", "east", "north", "west"]
        else:
            pts = orr.items("polygon")
            corners = np.array([read_point(p, 2, r.src, f"obstacles[{i}].polygon") for p in pts])
            if len(corners) < 2:
                raise orr.err("polygon", "need at least 2 points")
            face_names = [f"edge{j}" for j in range(len(corners))]
            if not orr.flag("closed", default=True):
                face_names = face_names[:-1]
        fr = orr.sub("faces", default={})
        default_mat = fr.text("all", default=orr.text("material", default="cardboard"))
        face_mats = {f: fr.text(f, default=default_mat) for f in face_names}
        fr.done()
        ov = obs_over.get(name, {})
        if isinstance(ov, str):
            ov = {"all": ov}
        for j, f in enumerate(face_names):
            mat = ov.get(f, ov.get("all", face_mats[f]))
            if check_material is not None:
                check_material(mat)
            a, b = corners[j], corners[(j + 1) % len(corners)]
            walls.append(Wall(f"{name}.{f}", (float(a[0]), float(a[1])),
                              (float(b[0]), float(b[1])), h, mat, base, name, f, active))
        orr.done()
    return walls


def parse_conditions(r: Reader, walls_doc: list[Any], obstacles_doc: list[Any]
                      ) -> dict[str, dict[str, Any]]:
    """Conditions: `{name: {obstacles: {obs: material | {face: material}}, walls: {w: mat}}}`."""
    conds: dict[str, dict[str, Any]] = {}
    raw = r.raw("conditions", default={"default": {}})
    if not isinstance(raw, dict) or not raw:
        raise r.err("conditions", "expected a non-empty mapping of condition name -> changes")
    obs_names = {o.get("name", f"obstacle{i}") for i, o in enumerate(obstacles_doc)
                 if isinstance(o, dict)}
    wall_names = {w.get("name", f"wall{i}") for i, w in enumerate(walls_doc) if isinstance(w, dict)}
    for cname, spec in raw.items():
        cr = Reader(spec if spec is not None else {}, f"conditions.{cname}", r.src)
        out: dict[str, Any] = {"obstacles": {}, "walls": {}}
        for oname, m in (cr.raw("obstacles", default={}) or {}).items():
            if oname not in obs_names:
                raise cr.err(f"obstacles.{oname}", "no obstacle of that name")
            if not isinstance(m, (str, dict)):
                raise cr.err(f"obstacles.{oname}", "expected a material or {face: material}")
            out["obstacles"][oname] = m
        for wname, m in (cr.raw("walls", default={}) or {}).items():
            if wname not in wall_names:
                raise cr.err(f"walls.{wname}", "no wall of that name")
            if not isinstance(m, str):
                raise cr.err(f"walls.{wname}", "expected a material name")
            out["walls"][wname] = m
        cr.text("description", default="")
        cr.done()
        conds[str(cname)] = out
    return conds


def parse_tiles(r: Reader, src: str) -> tuple[list[Tile], list[str]]:
    """`tiles` (a rect or a polygon each, unique names) and `failure_zone` (tile names)."""
    tiles: list[Tile] = []
    for i, t in enumerate(r.items("tiles", default=[])):
        tr = Reader(t, f"tiles[{i}]", src)
        tname = tr.text("name")
        if tr.has("rect"):
            x0, y0, x1, y1 = tr.point("rect", 4)
            if not (x0 < x1 and y0 < y1):
                raise tr.err("rect", "expected [x_min, y_min, x_max, y_max] with min < max")
            poly = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
        else:
            pts = tr.items("polygon")
            if len(pts) < 3:
                raise tr.err("polygon", "need at least 3 points")
            poly = np.array([read_point(p, 2, src, f"tiles[{i}].polygon") for p in pts])
        tr.done()
        if tname in {x.name for x in tiles}:
            raise tr.err("name", f"duplicate tile {tname!r}")
        tiles.append(Tile(tname, poly))
    fz = r.raw("failure_zone", default=[])
    if not isinstance(fz, list) or any(z not in {t.name for t in tiles} for z in fz):
        raise r.err("failure_zone", "expected a list of tile names")
    return tiles, fz


def tile_at(tiles: tuple[Tile, ...], x: float, y: float) -> str | None:
    """Name of the first tile containing (x, y), or None."""
    for t in tiles:
        if bool(t.contains(np.array(x), np.array(y))):
            return t.name
    return None


def tiles_at(tiles: tuple[Tile, ...], x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Tile name per point (object array; '' outside every tile; the first tile wins)."""
    x = np.asarray(x, dtype=np.float64)
    out = np.full(x.shape, "", dtype=object)
    free = np.ones(x.shape, dtype=bool)
    for t in tiles:
        m = free & t.contains(x, y)
        out[m] = t.name
        free &= ~m
    return out


@dataclass(frozen=True, eq=False)
class Site:
    """A floor plan with one condition applied (wall materials named, not resolved)."""

    name: str
    walls: tuple[Wall, ...]
    tiles: tuple[Tile, ...]
    failure_zone: tuple[str, ...]
    conditions: dict[str, dict[str, Any]]
    condition: str
    source: str = ""

    @property
    def tile_names(self) -> list[str]:
        return [t.name for t in self.tiles]

    def tile_at(self, x: float, y: float) -> str | None:
        """Name of the first tile containing (x, y), or None."""
        return tile_at(self.tiles, x, y)

    def tiles_at(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Tile name per point (object array; '' outside every tile)."""
        return tiles_at(self.tiles, x, y)


def parse_site(r: Reader, name: str, source: str, condition: str | None = None,
               check_material: Callable[[str], object] | None = None) -> Site:
    """The site keys of the world document `r` reads (walls, obstacles, conditions,
    default_condition, tiles, failure_zone), `condition` applied (default: the file's);
    marks them used in `r`, so the caller's ``r.done()`` rejects only keys nobody reads."""
    walls_doc = r.raw("walls")
    obstacles_doc = r.raw("obstacles", default=[]) or []
    if not isinstance(walls_doc, list) or not walls_doc:
        raise r.err("walls", "expected a non-empty list")
    if not isinstance(obstacles_doc, list):
        raise r.err("obstacles", "expected a list")
    conditions = parse_conditions(r, walls_doc, obstacles_doc)
    default_cond = r.text("default_condition", default=next(iter(conditions)))
    if default_cond not in conditions:
        raise r.err("default_condition", f"no condition {default_cond!r}")
    cond = condition if condition is not None else default_cond
    if cond not in conditions:
        raise WorldError(f"unknown condition {cond!r} (known: {', '.join(conditions)})")
    walls = parse_walls(r, conditions[cond], check_material)
    tiles, fz = parse_tiles(r, r.src)
    return Site(name=name, walls=tuple(walls), tiles=tuple(tiles), failure_zone=tuple(fz),
                conditions=conditions, condition=cond, source=str(source))


def site_from_doc(doc: Any, source: str = "world", condition: str | None = None) -> Site:
    """A `Site` from a parsed world YAML document (the simulator's keys are not read)."""
    src = Path(source).name if source else "world"
    r = Reader(doc, "", src)
    name = r.text("name", default=Path(source).stem if source else "world")
    r.text("description", default="")
    site = parse_site(r, name, source, condition)
    r.used |= SIMULATOR_KEYS & set(r.d)
    r.done()
    return site


def read_world_file(path: str | Path) -> Any:
    """The parsed YAML document of a world file (WorldError on unreadable or malformed input)."""
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as exc:
        raise WorldError(f"cannot read world file {p}: {exc.strerror or exc}") from None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise WorldError(f"world file {p} is not valid YAML: {str(exc).splitlines()[0]}") from None


def builtin_world_text(name: str) -> tuple[str, str]:
    """(YAML text, source name) of a world shipped with the package (one of `BUILTIN_WORLDS`);
    read as package data, so reading a site imports nothing of the simulator."""
    if name not in BUILTIN_WORLDS:
        raise WorldError(f"unknown built-in world {name!r} (known: {', '.join(BUILTIN_WORLDS)})")
    text = resources.files("sentinel_slam").joinpath(f"sim/worlds/{name}.yaml").read_text()
    return text, f"worlds/{name}.yaml"


def load_site(path: str | Path, condition: str | None = None) -> Site:
    """The site of a world YAML file (WorldError on unreadable or malformed input)."""
    return site_from_doc(read_world_file(path), str(path), condition)


def builtin_site(name: str = "arena", condition: str | None = None) -> Site:
    """The site of a world shipped with the package (one of `BUILTIN_WORLDS`)."""
    text, source = builtin_world_text(name)
    return site_from_doc(yaml.safe_load(text), source, condition)
