"""Small hand-built bags for the bag / scoring tests, written with rosbags' message classes.

The scene: the laser at the centre of a 4 m x 4 m square room (walls 2 m away), a depth camera
at the laser's position looking along the laser's +x axis, so every depth pixel sees the front
wall at z = 2 m and the beams in the camera's field of view agree with it.
"""

from __future__ import annotations

import hashlib
import math
import sqlite3
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer

from sentinel_slam.ros import messages as m
from sentinel_slam.types import CameraModel, DepthFrame, Pose2D, Scan, Transform

F32 = np.float32
N_BEAMS = 360
ANGLE_MIN = float(F32(-math.pi))
ANGLE_INC = float(F32(2 * math.pi / N_BEAMS))
SCAN_TIME = float(F32(0.1))
RANGE_MIN = float(F32(0.15))
RANGE_MAX = float(F32(12.0))
T0_NS = 1_700_000_000_000_000_000
CAMERA = CameraModel.from_fov(64, 48, math.radians(87.0), math.radians(58.0),
                              frame="camera_depth_optical_frame")

# base_link <- laser, base_link <- camera_link, camera_link <- optical (z forward, x right, y down)
TF_BASE_LASER = Transform.from_rpy((0.1, 0.0, 0.2), (0.0, 0.0, 0.0), "base_link", "laser")
TF_BASE_CAMLINK = Transform.from_rpy((0.1, 0.0, 0.2), (0.0, 0.0, 0.0), "base_link", "camera_link")
TF_CAMLINK_OPT = Transform.from_rpy(
    (0.0, 0.0, 0.0), (-math.pi / 2, 0.0, -math.pi / 2), "camera_link", "camera_depth_optical_frame"
)
EXTRINSIC = (TF_CAMLINK_OPT.inverse() @ TF_BASE_CAMLINK.inverse() @ TF_BASE_LASER)


def room_ranges(n: int = N_BEAMS, half: float = 2.0) -> np.ndarray:
    """Ranges from the centre of a square room with walls `half` metres away (float32)."""
    a = ANGLE_MIN + np.arange(n) * ANGLE_INC
    return (half / np.maximum(np.abs(np.cos(a)), np.abs(np.sin(a)))).astype(F32)


def make_scan(stamp_ns: int, ranges: np.ndarray | None = None, **kw: Any) -> Scan:
    args: dict[str, Any] = {
        "ranges": room_ranges() if ranges is None else np.asarray(ranges, F32),
        "angle_min": ANGLE_MIN,
        "angle_increment": ANGLE_INC,
        "range_min": RANGE_MIN,
        "range_max": RANGE_MAX,
        "stamp_ns": stamp_ns,
        "frame": "laser",
        "scan_time": SCAN_TIME,
    }
    args.update(kw)
    if "angle_max" not in args:
        n = np.asarray(args["ranges"]).size
        args["angle_max"] = float(F32(args["angle_min"] + (n - 1) * args["angle_increment"]))
    return Scan(**args)


def make_depth(stamp_ns: int, z_m: float = 2.0, encoding: str = "16UC1") -> DepthFrame:
    if encoding == "32FC1":
        img = np.full((CAMERA.height, CAMERA.width), z_m, F32)
    else:
        img = np.full((CAMERA.height, CAMERA.width), round(z_m * 1000), np.uint16)
    return DepthFrame(img, encoding, stamp_ns, CAMERA.frame)


@dataclass
class Entry:
    """One message of a hand-built bag: topic, type, bag time, payload (object or raw bytes),
    and the boundary value it stands for (a Scan / DepthFrame / CameraModel, or None)."""

    topic: str
    msgtype: str
    bag_ns: int
    msg: Any
    value: Any = None


@dataclass
class BagContents:
    path: Path
    entries: list[Entry] = field(default_factory=list)

    @property
    def scans(self) -> list[Scan]:
        return [e.value for e in self.entries if isinstance(e.value, Scan)]

    @property
    def end_ns(self) -> int:
        return max(e.bag_ns for e in self.entries)


QOS = {
    "/scan": m.qos_sensor_data(),
    "/tf_static": m.qos_transient_local(),
}


def write_entries(
    path: Path,
    entries: Sequence[Entry],
    storage: str = "mcap",
    typestore: Any = None,
    plugins: Any = None,
    zstd: bool = False,
) -> Path:
    """Write `entries` (any order) as a ROS 2 bag, version 8 (`plugins` replaces the Writer's
    storage plugin table; `zstd`: MCAP chunks compressed)."""
    store = typestore if typestore is not None else m.TYPESTORE
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    conns: dict[tuple[str, str], Any] = {}
    w = Writer(path, version=8, storage_plugin=plugin)
    if plugins is not None:
        w.STORAGE_PLUGINS = plugins
    if zstd:
        w.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    with w:
        for e in entries:
            key = (e.topic, e.msgtype)
            if key not in conns:
                conns[key] = w.add_connection(
                    e.topic, e.msgtype, typestore=store,
                    offered_qos_profiles=[QOS.get(e.topic, m.qos_reliable())],
                )
            data = e.msg if isinstance(e.msg, (bytes, bytearray, memoryview)) else \
                bytes(store.serialize_cdr(e.msg, e.msgtype))
            w.write(conns[key], e.bag_ns, data)
    return path


def standard_entries(
    n_scans: int = 40,
    *,
    period_ns: int = 100_000_000,
    depth: bool = True,
    depth_every: int = 2,
    depth_z: Callable[[int], float] = lambda i: 2.0,
    encoding: str = "16UC1",
    camera_info: bool = True,
    tf_static: bool = True,
    odometry_hz: float = 0.0,
    gap: tuple[int, float] | None = None,
    header_offset_ns: int = 0,
    scan_ranges: Callable[[int], np.ndarray] | None = None,
) -> list[Entry]:
    """Scans at 10 Hz (bag time = header stamp + `header_offset_ns`), depth + CameraInfo at
    every `depth_every`-th scan (1 ms later), /tf_static at the start, optional odometry.

    `gap=(i, seconds)`: scans from index i on are shifted `seconds` later (a dropout)."""
    out: list[Entry] = []
    if tf_static:
        msg = m.transforms_to_tfmsg([TF_BASE_LASER, TF_BASE_CAMLINK, TF_CAMLINK_OPT], T0_NS)
        out.append(Entry("/tf_static", m.MSGTYPES["tf"], T0_NS - 1 + header_offset_ns, msg))
    shift = 0
    last = T0_NS
    for i in range(n_scans):
        if gap is not None and i == gap[0]:
            shift = round(gap[1] * 1e9) - period_ns
        stamp = T0_NS + i * period_ns + shift
        last = stamp
        ranges = scan_ranges(i) if scan_ranges is not None else None
        scan = make_scan(stamp, ranges)
        out.append(Entry("/scan", m.MSGTYPES["scan"], stamp + header_offset_ns,
                         m.scan_to_msg(scan), scan))
        if depth and i % depth_every == 0:
            ds = stamp + 1_000_000
            frame = make_depth(ds, depth_z(i), encoding)
            out.append(Entry("/camera/depth/image_rect_raw", m.MSGTYPES["image"],
                             ds + header_offset_ns, m.depth_to_msg(frame), frame))
            if camera_info:
                out.append(Entry("/camera/depth/camera_info", m.MSGTYPES["camera_info"],
                                 ds + header_offset_ns, m.camera_to_msg(CAMERA, ds), CAMERA))
    if odometry_hz > 0:
        step = round(1e9 / odometry_hz)
        for t in range(T0_NS, last + 1, step):
            out.append(Entry("/odometry/filtered", m.MSGTYPES["odometry"], t + header_offset_ns,
                             m.odometry_msg(Pose2D(0.0, 0.0, 0.0, t))))
    out.sort(key=lambda e: e.bag_ns)
    return out


def make_bag(path: Path, storage: str = "mcap", **kw: Any) -> BagContents:
    entries = standard_entries(**kw)
    write_entries(path, entries, storage)
    return BagContents(path, entries)


def strip_definitions(bag: Path) -> None:
    """Make a rosbags sqlite3 bag look like Humble's: no message definitions, no type hashes."""
    (db,) = bag.glob("*.db3")
    con = sqlite3.connect(db)
    with con:
        con.execute("DELETE FROM message_definitions")
        con.execute("UPDATE topics SET type_description_hash = ''")
    con.close()
    meta = bag / "metadata.yaml"
    doc = yaml.safe_load(meta.read_text())
    for t in doc["rosbag2_bagfile_information"]["topics_with_message_count"]:
        t["topic_metadata"].pop("type_description_hash", None)
    meta.write_text(yaml.safe_dump(doc))


def tree_digest(path: Path) -> str:
    """SHA-256 over every file below `path` (names and contents) plus their mtimes."""
    h = hashlib.sha256()
    files = [path] if path.is_file() else sorted(p for p in path.rglob("*") if p.is_file())
    for p in files:
        h.update(str(p.relative_to(path.parent)).encode())
        h.update(p.read_bytes())
        h.update(str(p.stat().st_mtime_ns).encode())
    return h.hexdigest()


def leftovers(parent: Path, name: str) -> list[Path]:
    """Temporary siblings the atomic writers may have left next to `name`."""
    return [p for p in parent.iterdir() if p.name.startswith(f".{name}.")]


@pytest.fixture
def cli(capsys):
    """Run `sentinel ...` in-process: returns (exit code, stdout, stderr)."""
    from sentinel_slam.cli import main

    def run(*argv: str) -> tuple[int, str, str]:
        code = main([str(a) for a in argv])
        cap = capsys.readouterr()
        return code, cap.out, cap.err

    return run
