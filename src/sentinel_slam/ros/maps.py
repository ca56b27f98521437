"""Reference maps at the boundary: map_server / nav2 map files and nav_msgs/OccupancyGrid.

A map file is the YAML nav2's map_server loads (``image``, ``resolution``, ``origin``
[x, y, yaw], ``negate``, ``occupied_thresh``, ``free_thresh``, optional ``mode``) with a PGM or
PNG image beside it. The pixels become cells exactly as map_server makes them:

- shade = the mean of the pixel's colour channels in [0, 1] (a grey image: its value / maxval);
  in trinary mode an alpha channel is averaged in as a fourth channel;
- occ = shade if ``negate`` else 1 - shade (dark = occupied by default);
- trinary: occ > occupied_thresh -> 100, occ < free_thresh -> 0, else -1 (unknown);
- scale: a pixel that is not fully opaque -> -1; else as trinary, except that values between
  the thresholds map linearly onto 0..100 (rounded);
- raw: round(shade x 255) if it is within 0..100, else -1;
- the image's top row is the map's highest row (OccupancyGrid row 0 is at the origin).

Everything wrong with a map (missing or unreadable file or image, missing key, unknown mode,
non-positive resolution, an origin that is not three numbers, an OccupancyGrid whose data does
not match width x height) raises :class:`~sentinel_slam.errors.MapError` naming the problem.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ..atomic import atomic_file
from ..core.grid_map import GridMap
from ..errors import MapError
from .messages import TYPESTORE, ns_to_time, stamp_ns

__all__ = [
    "MAP_MODES",
    "OCCUPANCY_GRID",
    "decode_pixels",
    "grid_from_msg",
    "grid_to_msg",
    "is_map_topic",
    "load_map_file",
    "read_pgm",
    "write_map_file",
    "write_pgm",
]

OCCUPANCY_GRID = "nav_msgs/msg/OccupancyGrid"
MAP_MODES = ("trinary", "scale", "raw")
_T = TYPESTORE.types


# An absolute ROS graph name: no '.', '-' or other file-name characters, so a missing
# /path/to/map.yaml reads as a missing file, not as a topic that is not there.
_ROS_NAME = re.compile(r"^/[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*$")


def is_map_topic(spec: str) -> bool:
    """True when a `--map` value names a topic: an absolute ROS name that is no existing
    file (the rule of every command that takes `--map`)."""
    return bool(_ROS_NAME.match(spec)) and not Path(spec).exists()


# --------------------------------------------------------------------------- images


def _pgm_tokens(data: bytes, n: int, start: int = 0) -> tuple[list[bytes], int]:
    """The first `n` whitespace-separated header tokens (comments skipped) and the offset after
    the single whitespace byte that ends the last one."""
    out: list[bytes] = []
    i = start
    while len(out) < n:
        while i < len(data) and data[i:i + 1].isspace():
            i += 1
        if i < len(data) and data[i:i + 1] == b"#":
            while i < len(data) and data[i:i + 1] not in (b"\n", b"\r"):
                i += 1
            continue
        j = i
        while j < len(data) and not data[j:j + 1].isspace() and data[j:j + 1] != b"#":
            j += 1
        if j == i:
            raise MapError("truncated PGM header")
        out.append(data[i:j])
        i = j
    return out, i + 1


def read_pgm(path: str | Path) -> np.ndarray:
    """A PGM image (binary P5 or ASCII P2, 8 or 16 bit) as float shades in [0, 1], (rows, cols)
    with row 0 the image's top row."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as e:
        raise MapError(f"cannot read map image {p}: {e.strerror or e}") from None
    if data[:2] not in (b"P5", b"P2"):
        raise MapError(f"map image {p} is not a PGM (P5 / P2) file")
    try:
        (magic, w, h, mx), off = _pgm_tokens(data, 4)
        width, height, maxval = int(w), int(h), int(mx)
    except (ValueError, MapError):
        raise MapError(f"map image {p}: malformed PGM header") from None
    if width <= 0 or height <= 0 or not 0 < maxval < 65536:
        raise MapError(f"map image {p}: bad PGM size {width}x{height} or maxval {maxval}")
    n = width * height
    if magic == b"P5":
        dtype = np.dtype(">u2") if maxval > 255 else np.dtype("u1")
        raw = data[off:off + n * dtype.itemsize]
        if len(raw) < n * dtype.itemsize:
            raise MapError(f"map image {p}: {width}x{height} PGM holds fewer pixels than that")
        px = np.frombuffer(raw, dtype=dtype).astype(np.float64)
    else:
        try:
            px = np.array(data[off - 1:].split(), dtype=np.float64)
        except ValueError:
            raise MapError(f"map image {p}: malformed ASCII PGM pixels") from None
        if px.size < n:
            raise MapError(f"map image {p}: {width}x{height} PGM holds fewer pixels than that")
        px = px[:n]
    return px.reshape(height, width) / maxval


def write_pgm(path: str | Path, pixels: np.ndarray, force: bool = False) -> None:
    """An 8-bit binary PGM (P5) of `pixels` (rows, cols) uint8, row 0 the top row; atomic."""
    px = np.ascontiguousarray(pixels, dtype=np.uint8)
    header = f"P5\n{px.shape[1]} {px.shape[0]}\n255\n".encode()
    with atomic_file(Path(path), force, mode="wb") as f:
        f.write(header + px.tobytes())


def _read_png(path: Path) -> tuple[np.ndarray, np.ndarray | None]:
    """(colour channels (rows, cols, k) in [0, 1], alpha (rows, cols) in [0, 1] or None)."""
    try:
        from PIL import Image
    except ImportError:  # pragma: no cover - matplotlib depends on Pillow
        raise MapError("reading a PNG map needs Pillow (pip install pillow)") from None
    try:
        with Image.open(path) as im:
            im.load()
            mode = im.mode
            if mode in ("1", "L", "P", "RGB", "I;16", "I"):
                if mode == "P":
                    im = im.convert("RGBA" if "transparency" in im.info else "RGB")
                    mode = im.mode
                arr = np.asarray(im)
            else:
                im = im.convert("RGBA" if "A" in mode else "RGB")
                mode = im.mode
                arr = np.asarray(im)
    except OSError as e:
        raise MapError(f"cannot read map image {path}: {e}") from None
    if mode == "1":
        return arr.astype(np.float64)[..., None], None
    scale = 65535.0 if arr.dtype == np.uint16 or mode.startswith("I") else 255.0
    a = arr.astype(np.float64) / scale
    if a.ndim == 2:
        return a[..., None], None
    if mode in ("RGBA", "LA"):
        return a[..., :-1], a[..., -1]
    return a, None


def decode_pixels(colour: np.ndarray, alpha: np.ndarray | None, mode: str, negate: bool,
                  occupied_thresh: float, free_thresh: float) -> np.ndarray:
    """Cells (rows, cols) int8 from pixels as map_server makes them (module docstring); row 0
    is still the image's top row."""
    channels = colour if colour.ndim == 3 else colour[..., None]
    if mode == "trinary" and alpha is not None:
        channels = np.concatenate([channels, alpha[..., None]], axis=-1)
    shade = channels.mean(axis=-1)
    occ = shade if negate else 1.0 - shade
    cells = np.full(shade.shape, -1, np.int8)
    if mode == "raw":
        pct = np.round(shade * 255.0)
        ok = (pct >= 0) & (pct <= 100)
        cells[ok] = pct[ok].astype(np.int8)
        return cells
    occupied = occ > occupied_thresh
    free = occ < free_thresh
    if mode == "trinary":
        cells[occupied] = 100
        cells[free & ~occupied] = 0
        return cells
    # scale
    opaque = np.ones(shade.shape, bool) if alpha is None else alpha >= 1.0
    mid = opaque & ~occupied & ~free
    span = occupied_thresh - free_thresh
    cells[mid] = np.rint((occ[mid] - free_thresh) / span * 100.0).astype(np.int8)
    cells[opaque & occupied] = 100
    cells[opaque & free & ~occupied] = 0
    return cells


# --------------------------------------------------------------------------- map files


def _number(doc: dict, key: str, path: Path) -> float:
    if key not in doc:
        raise MapError(f"map file {path} has no '{key}'")
    v = doc[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise MapError(f"map file {path}: '{key}' must be a number, got {v!r}")
    return float(v)


def load_map_file(path: str | Path, frame: str = "map") -> GridMap:
    """A map_server / nav2 YAML map file and its image as a :class:`GridMap` in `frame`."""
    p = Path(path)
    try:
        doc = yaml.safe_load(p.read_text())
    except OSError as e:
        raise MapError(f"cannot read map file {p}: {e.strerror or e}") from None
    except yaml.YAMLError as e:
        raise MapError(f"map file {p} is not valid YAML: {str(e).splitlines()[0]}") from None
    if not isinstance(doc, dict):
        raise MapError(f"map file {p} is not a map_server map (a mapping with 'image', "
                       f"'resolution', 'origin', ...)")
    image = doc.get("image")
    if not isinstance(image, str) or not image:
        raise MapError(f"map file {p} has no 'image'")
    resolution = _number(doc, "resolution", p)
    if resolution <= 0.0:
        raise MapError(f"map file {p}: resolution must be positive, got {resolution:g}")
    origin = doc.get("origin")
    if (not isinstance(origin, (list, tuple)) or len(origin) != 3
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                       and math.isfinite(v) for v in origin)):
        raise MapError(f"map file {p}: origin must be three numbers [x, y, yaw], got {origin!r}")
    occupied_thresh = _number(doc, "occupied_thresh", p)
    free_thresh = _number(doc, "free_thresh", p)
    if not 0.0 <= free_thresh < occupied_thresh <= 1.0:
        raise MapError(f"map file {p}: need 0 <= free_thresh < occupied_thresh <= 1, got "
                       f"{free_thresh:g} and {occupied_thresh:g}")
    if "negate" not in doc:
        raise MapError(f"map file {p} has no 'negate'")
    negate = doc["negate"]
    if isinstance(negate, bool):
        neg = negate
    elif isinstance(negate, int) and negate in (0, 1):
        neg = bool(negate)
    else:
        raise MapError(f"map file {p}: negate must be 0 or 1, got {negate!r}")
    mode = str(doc.get("mode", "trinary")).lower()
    if mode not in MAP_MODES:
        raise MapError(f"map file {p}: unknown mode {doc.get('mode')!r} (known: "
                       f"{', '.join(MAP_MODES)})")
    img = Path(image) if Path(image).is_absolute() else p.parent / image
    if not img.is_file():
        raise MapError(f"map image {img} (named by {p}) not found")
    head = img.read_bytes()[:8]
    if head[:2] in (b"P5", b"P2"):
        colour, alpha = read_pgm(img)[..., None], None
    elif head.startswith(b"\x89PNG"):
        colour, alpha = _read_png(img)
    else:
        raise MapError(f"map image {img} is neither PGM nor PNG")
    cells = decode_pixels(colour, alpha, mode, neg, occupied_thresh, free_thresh)
    return GridMap(cells[::-1], resolution, tuple(float(v) for v in origin), frame)


def write_map_file(grid: GridMap, directory: str | Path, name: str = "map",
                   force: bool = False) -> Path:
    """Write `grid` as map_server writes a trinary map: ``name.pgm`` (occupied 0, free 254,
    unknown 205) and ``name.yaml`` in `directory`; returns the YAML. The thresholds are
    map_saver's 0.65 / 0.196, with which the unknown grey (occ = 1 - 205/255 = 0.196, not
    below 0.196) loads back as unknown; with nav2's 0.25 it would load as free."""
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    px = np.full(grid.data.shape, 205, np.uint8)
    px[(grid.data >= 0) & (grid.data <= 25)] = 254
    px[grid.data >= 65] = 0
    write_pgm(d / f"{name}.pgm", px[::-1], force=force)
    doc = {
        "image": f"{name}.pgm",
        "mode": "trinary",
        "resolution": float(grid.resolution_m),
        "origin": [float(v) for v in grid.origin],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
    }
    out = d / f"{name}.yaml"
    with atomic_file(out, force) as f:
        f.write(yaml.safe_dump(doc, sort_keys=False))
    return out


# --------------------------------------------------------------------------- messages


def _yaw(q: Any) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def grid_from_msg(msg: Any) -> GridMap:
    """nav_msgs/OccupancyGrid -> GridMap (raises MapError for an inconsistent message)."""
    info = msg.info
    w, h, res = int(info.width), int(info.height), float(info.resolution)
    data = np.asarray(msg.data, dtype=np.int8).reshape(-1)
    if not (math.isfinite(res) and res > 0.0):
        raise MapError(f"OccupancyGrid resolution must be positive, got {res:g}")
    if w <= 0 or h <= 0 or data.size != w * h:
        raise MapError(f"OccupancyGrid of {w}x{h} cells carries {data.size} values")
    o = info.origin
    origin = (float(o.position.x), float(o.position.y), _yaw(o.orientation))
    if not all(math.isfinite(v) for v in origin):
        raise MapError("OccupancyGrid origin is not finite")
    return GridMap(data.reshape(h, w), res, origin, str(msg.header.frame_id).lstrip("/") or "map",
                   stamp_ns(msg.header.stamp))


def grid_to_msg(grid: GridMap, ns: int | None = None) -> Any:
    """GridMap -> nav_msgs/OccupancyGrid (stamp `ns`, default the grid's)."""
    t = ns_to_time(grid.stamp_ns if ns is None else ns)
    x, y, yaw = grid.origin
    pose = _T["geometry_msgs/msg/Pose"](
        position=_T["geometry_msgs/msg/Point"](x=x, y=y, z=0.0),
        orientation=_T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(yaw / 2),
                                                       w=math.cos(yaw / 2)),
    )
    info = _T["nav_msgs/msg/MapMetaData"](
        map_load_time=t, resolution=float(grid.resolution_m), width=grid.width,
        height=grid.height, origin=pose,
    )
    return _T[OCCUPANCY_GRID](
        header=_T["std_msgs/msg/Header"](stamp=t, frame_id=grid.frame), info=info,
        data=np.ascontiguousarray(grid.data.reshape(-1), dtype=np.int8),
    )
