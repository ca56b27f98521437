"""Helpers for the DDS / live-node tests: a synthetic glass run as a bag, process handling,
in-test subscribers, and the offline reference.

The scene: the laser at the centre of a round room (radius 3 m), a depth camera at the laser
looking along +x. Clean scans see the wall everywhere (R_geo = 1) and agree with the depth image
(R_cross = 1). During the "glass" interval most beams pass through (inf) and the rest are
scattered (R_geo ~ 0.1) while the depth camera sees through to 2 m beyond the wall.
"""

from __future__ import annotations

import contextlib
import math
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer

from sentinel_slam.ros import messages as m
from sentinel_slam.types import CameraModel, DepthFrame, Scan, Transform

F32 = np.float32
T0_NS = 1_700_000_000_000_000_000  # header stamps from 2023: far from the wall clock on purpose
ROOM_R = 3.0
N_BEAMS = 720
ANGLE_MIN = float(F32(-math.pi))
ANGLE_INC = float(F32(2 * math.pi / N_BEAMS))
TOPICS = {
    "scan": "/scan",
    "depth": "/camera/depth/image_rect_raw",
    "camera_info": "/camera/depth/camera_info",
    "tf_static": "/tf_static",
}
TF_BASE_LASER = Transform.from_rpy((0.1, 0.0, 0.2), (0.0, 0.0, 0.0), "base_link", "laser")
TF_BASE_CAMLINK = Transform.from_rpy((0.1, 0.0, 0.2), (0.0, 0.0, 0.0), "base_link", "camera_link")
TF_CAMLINK_OPT = Transform.from_rpy(
    (0.0, 0.0, 0.0), (-math.pi / 2, 0.0, -math.pi / 2), "camera_link", "camera_depth_optical_frame"
)


def camera_model(width: int = 424, height: int = 240) -> CameraModel:
    return CameraModel.from_fov(width, height, math.radians(87.0), math.radians(58.0),
                                frame="camera_depth_optical_frame")


def clean_ranges() -> np.ndarray:
    return np.full(N_BEAMS, ROOM_R, F32)


def glass_ranges(rng: np.random.Generator) -> np.ndarray:
    r = np.full(N_BEAMS, np.inf, F32)
    keep = rng.random(N_BEAMS) < 0.1
    r[keep] = rng.uniform(0.5, 8.0, int(keep.sum())).astype(F32)
    return r


def depth_image(cam: CameraModel, glass: bool) -> np.ndarray:
    """16UC1 depth of a vertical cylinder of radius ROOM_R (+2 m seen through glass)."""
    radius = ROOM_R + (2.0 if glass else 0.0)
    x = (np.arange(cam.width) - cam.cx) / cam.fx
    z = radius / np.sqrt(1.0 + x * x)
    return np.broadcast_to(np.round(z * 1000).astype(np.uint16), (cam.height, cam.width)).copy()


@dataclass
class SyntheticRun:
    path: Path
    duration_s: float
    glass: tuple[float, float]
    scan_stamps: list[int] = field(default_factory=list)
    depth_count: int = 0


def write_glass_run(
    path: Path,
    duration_s: float = 12.0,
    glass: tuple[float, float] = (4.0, 7.0),
    scan_hz: float = 10.0,
    depth_hz: float = 30.0,
    size: tuple[int, int] = (424, 240),
    seed: int = 0,
) -> SyntheticRun:
    """A bag with /scan, depth + CameraInfo, /tf_static (bag time = header stamp)."""
    rng = np.random.default_rng(seed)
    cam = camera_model(*size)
    run = SyntheticRun(path, duration_s, glass)
    events: list[tuple[int, int, str, Any]] = []  # (bag ns, order, topic, msg)
    tf = m.transforms_to_tfmsg([TF_BASE_LASER, TF_BASE_CAMLINK, TF_CAMLINK_OPT], T0_NS)
    events.append((T0_NS - 1_000_000, 0, TOPICS["tf_static"], tf))
    g0, g1 = (round(g * 1e9) for g in glass)
    for i in range(round(duration_s * scan_hz)):
        t = T0_NS + round(i * 1e9 / scan_hz)
        in_glass = g0 <= t - T0_NS < g1
        ranges = glass_ranges(rng) if in_glass else clean_ranges()
        scan = Scan(ranges, ANGLE_MIN, ANGLE_INC, 0.15, 12.0, t, "laser",
                    angle_max=float(F32(ANGLE_MIN + (N_BEAMS - 1) * ANGLE_INC)),
                    scan_time=float(F32(1.0 / scan_hz)))
        events.append((t, 1, TOPICS["scan"], m.scan_to_msg(scan)))
        run.scan_stamps.append(t)
    images = {g: depth_image(cam, g) for g in (False, True)}
    for j in range(round(duration_s * depth_hz)):
        t = T0_NS + round(j * 1e9 / depth_hz) + 3_000_000
        in_glass = g0 <= t - T0_NS < g1
        frame = DepthFrame(images[in_glass], "16UC1", t, cam.frame)
        events.append((t, 2, TOPICS["depth"], m.depth_to_msg(frame)))
        events.append((t, 3, TOPICS["camera_info"], m.camera_to_msg(cam, t)))
        run.depth_count += 1
    events.sort(key=lambda e: (e[0], e[1]))
    qos = {TOPICS["scan"]: m.qos_sensor_data(), TOPICS["tf_static"]: m.qos_transient_local()}
    with Writer(path, version=8, storage_plugin=StoragePlugin.MCAP) as w:
        conns = {}
        for t, _o, topic, msg in events:
            if topic not in conns:
                conns[topic] = w.add_connection(topic, msg.__msgtype__, typestore=m.TYPESTORE,
                                                offered_qos_profiles=[qos.get(topic,
                                                                              m.qos_reliable())])
            w.write(conns[topic], t, m.serialize(msg))
    return run


# --------------------------------------------------------------------------- processes


def sentinel_cmd(*args: str) -> list[str]:
    return [sys.executable, "-m", "sentinel_slam", *args]


class Proc:
    """A `sentinel ...` subprocess with its stderr captured to a file; always killed at exit."""

    def __init__(self, args: list[str], log: Path, env: dict[str, str] | None = None) -> None:
        self.log_path = log
        self._fh = open(log, "w")  # noqa: SIM115 - closed in stop()
        full_env = dict(os.environ)
        full_env.pop("CYCLONEDDS_URI", None)
        full_env.pop("ROS_DOMAIN_ID", None)
        full_env["PYTHONUNBUFFERED"] = "1"
        full_env["PYTHONFAULTHANDLER"] = "1"  # a hung process's threads, on SIGABRT (terminate)
        if env:
            full_env.update(env)
        self.p = subprocess.Popen(sentinel_cmd(*args), stdout=self._fh, stderr=subprocess.STDOUT,
                                  env=full_env)

    def wait_for(self, text: str, timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if text in self.output():
                return True
            if self.p.poll() is not None:
                return text in self.output()
            time.sleep(0.05)
        return False

    def output(self) -> str:
        return self.log_path.read_text() if self.log_path.exists() else ""

    def wait(self, timeout_s: float) -> int | None:
        try:
            return self.p.wait(timeout_s)
        except subprocess.TimeoutExpired:
            return None

    def terminate(self, timeout_s: float = 5.0) -> int | None:
        if self.p.poll() is None:
            self.p.send_signal(signal.SIGTERM)
        rc = self.wait(timeout_s)
        if rc is None:  # hung: every thread's stack into the log (faulthandler), then kill
            self.p.send_signal(signal.SIGABRT)
            rc = self.wait(3.0)
            if rc is None:
                self.p.kill()
                rc = self.wait(5.0)
        return rc

    def stop(self) -> None:
        with contextlib.suppress(Exception):
            if self.p.poll() is None:
                self.p.kill()
                self.p.wait(5.0)
        self._fh.close()


@contextlib.contextmanager
def processes() -> Iterator[list[Proc]]:
    procs: list[Proc] = []
    try:
        yield procs
    finally:
        for p in procs:
            p.stop()


# --------------------------------------------------------------------------- subscribers


class Collector:
    """In-test subscribers on a DdsGraph, drained by a background thread."""

    def __init__(self, graph: Any) -> None:
        self.graph = graph
        self.readers: dict[str, Any] = {}
        self.samples: dict[str, list[tuple[int, bytes]]] = {}
        self.events: list[Any] = []
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()

    def add(self, name: str, topic: str, msgtype: str, qos: Any) -> None:
        self.readers[name] = self.graph.reader(topic, msgtype, qos)
        self.samples[name] = []

    def start(self) -> Collector:
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()
        return self

    def _run(self) -> None:
        while not self._stop.is_set():
            self.graph.wait(0.05)
            now = time.monotonic_ns()
            with self._lock:
                for name, r in self.readers.items():
                    for s in r.take():
                        self.samples[name].append((now, s.data))
                self.events.extend(self.graph.events())

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(5.0)

    def decoded(self, name: str) -> list[Any]:
        with self._lock:
            items = list(self.samples[name])
        r = self.readers[name]
        return [m.deserialize(d, r.msgtype) for _t, d in items]

    def timed(self, name: str) -> list[tuple[int, Any]]:
        with self._lock:
            items = list(self.samples[name])
        r = self.readers[name]
        return [(t, m.deserialize(d, r.msgtype)) for t, d in items]


def diag_values(msg: Any) -> dict[str, str]:
    (status,) = msg.status
    return {kv.key: kv.value for kv in status.values}


def until(pred, timeout_s: float) -> bool:
    """Poll `pred` every 50 ms until it holds or `timeout_s` passed; its last value."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(0.05)
    return pred()


def domain_for(test_index: int) -> int:
    """A DDS domain per test and per pytest process, away from 0 and from other runs. Test
    processes running side by side (pytest-xdist workers) each get their own share of the
    range, so two tests running at once never meet on one domain."""
    worker = os.environ.get("PYTEST_XDIST_WORKER", "gw0")[2:]
    workers = max(1, int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1")))
    span = 120 // workers
    k = int(worker) % workers if worker.isdigit() else 0
    return 100 + k * span + (os.getpid() * 7 + test_index * 13) % span
