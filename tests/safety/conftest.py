"""Builders for the safety tests: small ROS 2 bags (directory, bare .mcap, bare .db3), scans
with optional unrelated topics interleaved, and a CLI runner."""

from __future__ import annotations

import hashlib
import math
import shutil
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer

from sentinel_slam.cli import main
from sentinel_slam.ros.messages import (
    TYPESTORE,
    odometry_msg,
    qos_reliable,
    qos_sensor_data,
    scan_to_msg,
    serialize,
    transforms_to_tfmsg,
)
from sentinel_slam.types import Pose2D, Scan, Transform

PERIOD_NS = 100_000_000  # 10 Hz
START_NS = 1_000_000_000_000
BAG_KINDS = ("dir", "mcap", "db3")
EXTRA_TOPICS = ("/tf", "/odom", "/unknown")


def scan_stamps(n: int = 30, gaps: Sequence[tuple[int, int]] = ()) -> list[int]:
    """Stamps of n scans at 10 Hz with the scans of each [start, stop) gap missing."""
    return [START_NS + i * PERIOD_NS for i in range(n)
            if not any(a <= i < b for a, b in gaps)]


def make_scans(stamps: Sequence[int], seed: int = 0, beams: int = 180) -> list[Scan]:
    rng = np.random.default_rng(seed)
    out = []
    for ns in stamps:
        r = (1.5 + 0.05 * rng.standard_normal(beams)).astype(np.float32)
        r[rng.random(beams) < 0.3 * rng.random()] = np.inf
        # Float fields as a LaserScan (float32) carries them, so the in-memory scans equal
        # those read back from a bag.
        out.append(Scan(r, float(np.float32(-math.pi / 2)), float(np.float32(math.pi / beams)),
                        float(np.float32(0.15)), 12.0, int(ns), frame="laser",
                        scan_time=float(np.float32(0.1))))
    return out


def write_scans_bag(path: Path, scans: Sequence[Scan], storage: str = "mcap",
                    extra_at: Sequence[tuple[str, int]] = (),
                    latency_ns: Sequence[int] | None = None) -> Path:
    """A bag of `scans` on /scan (bag time = header stamp + `latency_ns[i]`, default 0), plus
    one message per (topic, bag time) in `extra_at` on /tf (TFMessage), /odom (Odometry) or
    /unknown (a type the scorer does not use). On a tie the extra message is written first."""
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    with Writer(path, version=8, storage_plugin=plugin) as w:
        c_scan = w.add_connection("/scan", "sensor_msgs/msg/LaserScan", typestore=TYPESTORE,
                                  offered_qos_profiles=[qos_sensor_data()])
        conns = {
            "/tf": w.add_connection("/tf", "tf2_msgs/msg/TFMessage", typestore=TYPESTORE,
                                    offered_qos_profiles=[qos_reliable()]),
            "/odom": w.add_connection("/odom", "nav_msgs/msg/Odometry", typestore=TYPESTORE,
                                      offered_qos_profiles=[qos_reliable()]),
            "/unknown": w.add_connection("/unknown", "std_msgs/msg/String",
                                         typestore=TYPESTORE,
                                         offered_qos_profiles=[qos_reliable()]),
        } if extra_at else {}
        lat = list(latency_ns) if latency_ns is not None else [0] * len(scans)
        events = [(int(s.stamp_ns) + lat[i], 1, c_scan, serialize(scan_to_msg(s)))
                  for i, s in enumerate(scans)]
        for topic, ns in extra_at:
            if topic == "/tf":
                tr = Transform.from_rpy((0.1 * ns / 1e12, 0.0, 0.0), (0.0, 0.0, 0.0),
                                        target="odom", source="base_link")
                data = serialize(transforms_to_tfmsg([tr], ns))
            elif topic == "/odom":
                data = serialize(odometry_msg(Pose2D(0.0, 0.0, 0.0, ns)))
            else:
                data = serialize(TYPESTORE.types["std_msgs/msg/String"](data="unrelated"))
            events.append((int(ns), 0, conns[topic], data))
        for ns, _order, conn, data in sorted(events, key=lambda e: (e[0], e[1])):
            w.write(conn, ns, data)
    return path


def make_bag_kind(tmp: Path, kind: str, name: str = "run", n: int = 12) -> Path:
    """A scan bag as a bag directory (`dir`, MCAP inside) or a bare `.mcap` / `.db3` file."""
    scans = make_scans(scan_stamps(n))
    if kind == "dir":
        return write_scans_bag(tmp / name, scans, "mcap")
    storage = "mcap" if kind == "mcap" else "sqlite3"
    d = write_scans_bag(tmp / f".{name}.build", scans, storage)
    (data,) = (p for p in d.iterdir() if p.suffix in (".mcap", ".db3"))
    bare = tmp / f"{name}.{kind}"
    data.rename(bare)
    shutil.rmtree(d)
    return bare


def snapshot(root: Path) -> dict[str, tuple[str, int]]:
    """Every path below `root`: file contents' SHA-256 (bytes, not floats) and mtime."""
    out = {}
    for p in sorted(root.rglob("*")):
        rel = str(p.relative_to(root))
        if p.is_symlink():
            out[rel] = ("link:" + str(p.readlink()), 0)
        elif p.is_file():
            out[rel] = (hashlib.sha256(p.read_bytes()).hexdigest(), p.stat().st_mtime_ns)
        else:
            out[rel] = ("dir", 0)
    return out


@pytest.fixture
def cli(capsys):
    """Run `sentinel ARGV...` in process: (exit code, stdout, stderr)."""

    def run(*argv: str | Path) -> tuple[int, str, str]:
        code = main([str(a) for a in argv])
        cap = capsys.readouterr()
        return code, cap.out, cap.err

    return run
