"""Builders for the fleet tests: small LiDAR-only bags and per-scan CSVs."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer

from sentinel_slam.records import COUNT_COLUMNS, CSV_COLUMNS
from sentinel_slam.ros.messages import (
    TYPESTORE,
    odometry_msg,
    qos_reliable,
    qos_sensor_data,
    scan_to_msg,
    serialize,
)
from sentinel_slam.types import Pose2D, Scan

PERIOD_NS = 100_000_000  # 10 Hz


def write_scan_bag(
    path: Path,
    n: int = 30,
    storage: str = "mcap",
    seed: int = 0,
    start_ns: int = 1_000_000_000_000,
    bad: tuple[int, int] | None = None,
    gap: tuple[int, int] | None = None,
    robot: str | None = None,
    beams: int = 360,
    path_xy: tuple[tuple[float, float], tuple[float, float]] | None = None,
    pose_topic: str = "/ground_truth/odom",
) -> Path:
    """A ROS 2 bag with /scan: a room-like scan with small noise; scans [bad) have most
    beams invalid (glass-like); scans [gap) are missing (a USB dropout). With `path_xy`
    ((x0, y0), (x1, y1)), also an Odometry on `pose_topic` at 20 Hz moving along that segment
    at constant speed over the run."""
    rng = np.random.default_rng(seed)
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    with Writer(path, version=8, storage_plugin=plugin) as w:
        if robot is not None:
            w.set_custom_data("robot", robot)
        c = w.add_connection("/scan", "sensor_msgs/msg/LaserScan", typestore=TYPESTORE,
                             offered_qos_profiles=[qos_sensor_data()])
        events = []  # (bag time, connection, bytes), written in time order
        if path_xy is not None:
            c_pose = w.add_connection(pose_topic, "nav_msgs/msg/Odometry", typestore=TYPESTORE,
                                      offered_qos_profiles=[qos_reliable()])
            (x0, y0), (x1, y1) = path_xy
            for k in range(2 * n):
                f = k / max(2 * n - 1, 1)
                ns = start_ns + k * PERIOD_NS // 2
                pose = Pose2D(x0 + f * (x1 - x0), y0 + f * (y1 - y0), 0.0, ns)
                events.append((ns, c_pose, serialize(odometry_msg(pose, frame="map"))))
        for i in range(n):
            if gap is not None and gap[0] <= i < gap[1]:
                continue
            r = (1.5 + 0.05 * rng.standard_normal(beams)).astype(np.float32)
            if bad is not None and bad[0] <= i < bad[1]:
                r[rng.random(beams) < 0.8] = np.inf
            ns = start_ns + i * PERIOD_NS
            s = Scan(r, -math.pi, 2 * math.pi / beams, 0.15, 12.0, ns, frame="laser",
                     scan_time=0.1)
            events.append((ns, c, serialize(scan_to_msg(s))))
        for ns, conn, data in sorted(events, key=lambda e: (e[0], e[1].id)):
            w.write(conn, ns, data)
    return path


def write_csv(path: Path, rows: list[dict], counts: bool = False) -> Path:
    """A per-scan CSV with the paper's ten columns, and the beam counts with `counts`
    (missing fields filled with zeros)."""
    columns = (*CSV_COLUMNS, *COUNT_COLUMNS) if counts else CSV_COLUMNS
    lines = [",".join(columns)]
    for row in rows:
        full = {"r_geo": 0.0, "r_cross": 0.0, "validity": 0.0, "variance": 0.0,
                "n_compare": 0, "n_agree": 0, "reason": "", "n_beams": 0, "n_valid": 0,
                "n_masked": 0, **row}
        lines.append(",".join(str(full[c]) for c in columns))
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def csv_rows(gates: list[str], r: list[float], reasons: list[str] | None = None,
             t0: float = 100.0) -> list[dict]:
    reasons = reasons or [""] * len(gates)
    return [{"stamp": f"{t0 + 0.1 * i:.9f}", "r": repr(float(ri)), "gate": g, "reason": why}
            for i, (g, ri, why) in enumerate(zip(gates, r, reasons, strict=True))]
