"""Benchmark `sentinel score` against a plain rosbags copy of the same bag.

Builds synthetic bags like a real recording — LaserScan 1800 beams at 10 Hz, 848x480 16UC1
depth + CameraInfo at 5 Hz, /tf_static once — of a 1-minute and a 10-minute length, then for
each runs, in separate processes and alternating:

* ``copy``:  AnyReader reads every message raw and a rosbags Writer writes it back (the
  raw-copy recipe of notes/rosbags-and-dds.md; no deserialisation) — the I/O floor;
* ``score``: ``sentinel score IN --out OUT --csv FILE --no-progress``;
* ``score numpy`` (with ``--numpy``): the same with ``SENTINEL_KERNELS=numpy``, i.e. without
  numba's import and kernel loading (same results);
* ``score CSV only``: ``--csv`` without an output bag (reading and scoring alone);
* ``score before`` (with ``--before SRC``): ``score`` with another source tree of the package
  first on ``PYTHONPATH`` (e.g. a ``git archive`` of the commit before a change), so before and
  after alternate in one run.

Reported per variant: the median and the best wall time and CPU time (user + system, less
sensitive to a busy machine) of --repeat runs, the ratio score/copy (medians), the real-time
factor, the scorer's own in-process time (without interpreter start-up and CLI imports), the
peak RSS of each process (``os.wait4`` rusage, so each child is measured on its own) and the
load average (``os.getloadavg``) before the first and after the last run.

The children run with Python's bytecode cache on (``PYTHONPYCACHEPREFIX`` in the work
directory, ``PYTHONDONTWRITEBYTECODE`` removed) and after one untimed run of each command: an
installed package has its bytecode compiled at install time, and an editable checkout writes it
on its first run, so compiling the package's source on every run would measure the benchmark's
environment, not the scorer.

Usage::

    .venv/bin/python benchmarks/bench_score.py              # 1 and 10 minutes, mcap
    .venv/bin/python benchmarks/bench_score.py --minutes 1 --storage sqlite3 --numpy
    .venv/bin/python benchmarks/bench_score.py --minutes 1 --odom --before /tmp/old/src

Targets: score with an output bag <= 1.2x copy on the 1-minute bag and <= 0.6x on the
10-minute bag, >= 250x real time on the 10-minute bag, peak RSS <= 120 MB and independent of
length, whole processes. An MCAP input is copied chunk by chunk into the output
(ros/mcap_copy.py); ``--storage sqlite3`` measures the message-by-message path.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "src"))

from rosbags.rosbag2 import (  # noqa: E402
    CompressionFormat,
    CompressionMode,
    StoragePlugin,
    Writer,
)

from sentinel_slam.ros import messages as m  # noqa: E402
from sentinel_slam.types import CameraModel, DepthFrame, Scan, Transform  # noqa: E402

N_BEAMS = 1800
SCAN_HZ = 10
DEPTH_HZ = 5
W, H = 848, 480
T0 = 1_700_000_000_000_000_000

COPY_SCRIPT = r"""
import sys
from pathlib import Path
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore
ts = get_typestore(Stores.ROS2_HUMBLE)
src, dst, storage = Path(sys.argv[1]), Path(sys.argv[2]), sys.argv[3]
plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
with AnyReader([src], default_typestore=ts) as r, \
        Writer(dst, version=8, storage_plugin=plugin) as w:
    conns = {}
    for c in r.connections:
        kw = dict(serialization_format=c.ext.serialization_format,
                  offered_qos_profiles=c.ext.offered_qos_profiles)
        if c.msgdef.data and c.digest:
            conns[c.id] = w.add_connection(c.topic, c.msgtype, msgdef=c.msgdef.data,
                                           rihs01=c.digest, **kw)
        else:
            conns[c.id] = w.add_connection(c.topic, c.msgtype, typestore=ts, **kw)
    n = 0
    for c, t, d in r.messages():
        w.write(conns[c.id], t, d)
        n += 1
print(n)
"""


def _scene(rng: np.random.Generator):
    """Scan ranges and a matching depth image: a 6 m x 4 m room seen from off-centre, with a
    glass-like patch (invalid beams) so every score path does work."""
    a = -math.pi + np.arange(N_BEAMS) * (2 * math.pi / N_BEAMS)
    c, s = np.cos(a), np.sin(a)
    with np.errstate(divide="ignore"):
        tx = np.where(c > 0, 4.0 / c, np.where(c < 0, -2.0 / c, np.inf))
        ty = np.where(s > 0, 1.5 / s, np.where(s < 0, -2.5 / s, np.inf))
    base = np.minimum(tx, ty)
    cam = CameraModel.from_fov(W, H, math.radians(87), math.radians(58))
    # Depth: the front wall x = 4 m in the laser frame (z forward in the optical frame).
    depth_mm = np.full((H, W), 4000, np.uint16)
    scans = []
    for _ in range(16):
        r = (base + rng.normal(0, 0.01, N_BEAMS)).astype(np.float32)
        glass = rng.random(N_BEAMS) < 0.05
        r[glass] = np.inf
        scans.append(r)
    depths = []
    for _ in range(4):
        d = depth_mm.astype(np.int32) + rng.integers(-15, 16, size=(H, W))
        d[rng.random((H, W)) < 0.02] = 0
        depths.append(d.astype(np.uint16))
    return scans, depths, cam


def build_bag(path: Path, minutes: float, storage: str, zstd: bool = False,
              odom: bool = False) -> dict[str, int]:
    """The synthetic recording; with `odom`, also the robot's odometry on /tf (odom ->
    base_link with every scan, standing still), so the map-less detectors score every scan."""
    rng = np.random.default_rng(0)
    scans, depths, cam = _scene(rng)
    laser = Transform.from_rpy((0.0, 0.0, 0.2), (0, 0, 0), "base_link", "laser")
    camlink = Transform.from_rpy((0.0, 0.0, 0.2), (0, 0, 0), "base_link", "camera_link")
    opt = Transform.from_rpy((0, 0, 0), (-math.pi / 2, 0, -math.pi / 2), "camera_link",
                             "camera_depth_optical_frame")
    n_scans = round(minutes * 60 * SCAN_HZ)
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    counts = {"scans": 0, "depth": 0}
    w = Writer(path, version=8, storage_plugin=plugin)
    if zstd:  # MCAP chunks compressed, as a recorder's zstd storage preset writes them
        w.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    with w:
        c_tf = w.add_connection("/tf_static", m.MSGTYPES["tf"], typestore=m.TYPESTORE,
                                offered_qos_profiles=[m.qos_transient_local()])
        c_scan = w.add_connection("/scan", m.MSGTYPES["scan"], typestore=m.TYPESTORE,
                                  offered_qos_profiles=[m.qos_sensor_data()])
        c_img = w.add_connection("/camera/depth/image_rect_raw", m.MSGTYPES["image"],
                                 typestore=m.TYPESTORE, offered_qos_profiles=[m.qos_sensor_data()])
        c_info = w.add_connection("/camera/depth/camera_info", m.MSGTYPES["camera_info"],
                                  typestore=m.TYPESTORE,
                                  offered_qos_profiles=[m.qos_sensor_data()])
        c_odom = w.add_connection("/tf", m.MSGTYPES["tf"], typestore=m.TYPESTORE) if odom \
            else None
        w.write(c_tf, T0, m.serialize(m.transforms_to_tfmsg([laser, camlink, opt], T0)))
        period = 1_000_000_000 // SCAN_HZ
        every = SCAN_HZ // DEPTH_HZ
        depth_msgs = [None] * len(depths)
        for i in range(n_scans):
            t = T0 + 1_000_000 + i * period
            if c_odom is not None:
                base = Transform.from_rpy((1.0, 2.0, 0.0), (0, 0, 0), "odom", "base_link")
                w.write(c_odom, t + 1_000_000, m.serialize(m.transforms_to_tfmsg([base], t)))
            scan = Scan(scans[i % len(scans)], -math.pi, 2 * math.pi / N_BEAMS, 0.15, 12.0,
                        stamp_ns=t, scan_time=0.1)
            w.write(c_scan, t + 2_000_000, m.serialize(m.scan_to_msg(scan)))
            counts["scans"] += 1
            if i % every == 0:
                td = t + 20_000_000
                k = (i // every) % len(depths)
                img = m.depth_to_msg(DepthFrame(depths[k], "16UC1", td, cam.frame))
                w.write(c_img, td + 3_000_000, m.serialize(img))
                w.write(c_info, td + 3_000_000, m.serialize(m.camera_to_msg(cam, td)))
                counts["depth"] += 1
        del depth_msgs
    return counts


def run_measured(cmd: list[str], env: dict[str, str]) -> tuple[float, float, float, str]:
    """(wall s, CPU s = user + system, peak RSS MiB, output) of one child process."""
    t0 = time.perf_counter()
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env)
    _, status, ru = os.wait4(p.pid, 0)
    wall = time.perf_counter() - t0
    out, err = p.stdout.read().decode(), p.stderr.read().decode()
    p.stdout.close()
    p.stderr.close()
    p.returncode = os.waitstatus_to_exitcode(status)
    if p.returncode != 0:
        raise RuntimeError(f"{cmd[:3]} failed ({p.returncode}): {err[-2000:]}")
    return wall, ru.ru_utime + ru.ru_stime, ru.ru_maxrss / 1024.0, (out + err).strip()


def _inner_wall(summary: str) -> float:
    """The scoring time `sentinel score` reports itself (no interpreter start-up)."""
    for line in summary.splitlines():
        if line.startswith("time "):
            return float(line.split()[1])
    return math.nan


def child_env(work: Path) -> dict[str, str]:
    """The environment of every child: bytecode cached as an installed package has it."""
    env = dict(os.environ)
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    env["PYTHONPYCACHEPREFIX"] = str(work / "pycache")
    return env


def bench(path: Path, storage: str, repeat: int, work: Path, numpy_too: bool = False,
          before: Path | None = None) -> dict[str, object]:
    sentinel = [sys.executable, "-m", "sentinel_slam", "score", str(path), "--no-progress"]
    variants = ("copy", *(("before",) if before else ()), "score",
                *(("numpy",) if numpy_too else ()), "csvonly")
    env = child_env(work)
    env.pop("SENTINEL_KERNELS", None)
    envs = {"numpy": {**env, "SENTINEL_KERNELS": "numpy"}}
    if before is not None:
        envs["before"] = {**env, "PYTHONPATH": os.pathsep.join(
            [str(before), *filter(None, [env.get("PYTHONPATH")])])}
    wall: dict[str, list[float]] = {k: [] for k in variants}
    inner: dict[str, list[float]] = {k: [] for k in variants}
    rss: dict[str, list[float]] = {k: [] for k in variants}
    cpu: dict[str, list[float]] = {k: [] for k in variants}
    summary = ""
    load_start = os.getloadavg()[0]
    for k in range(repeat + 1):  # run 0 warms the bytecode and kernel caches, untimed
        for what in variants:
            out, csv = work / f"{what}_{k}", work / f"{what}_{k}.csv"
            if what == "copy":
                cmd = [sys.executable, "-c", COPY_SCRIPT, str(path), str(out), storage]
            elif what == "csvonly":
                cmd = [*sentinel, "--csv", str(csv)]
            else:
                cmd = [*sentinel, "--out", str(out), "--csv", str(csv)]
            os.sync()  # start each run with no dirty pages left by the previous one
            w, cpu_s, peak, text = run_measured(cmd, envs.get(what, env))
            shutil.rmtree(out, ignore_errors=True)
            csv.unlink(missing_ok=True)
            if k == 0:
                continue
            wall[what].append(w)
            rss[what].append(peak)
            cpu[what].append(cpu_s)
            if what != "copy":
                inner[what].append(_inner_wall(text))
            if what == "score":
                summary = text
    res: dict[str, object] = {"load_start": load_start, "load_end": os.getloadavg()[0]}
    for what in variants:
        res[f"{what}_s"] = statistics.median(wall[what])
        res[f"{what}_best_s"] = min(wall[what])
        res[f"{what}_cpu_s"] = statistics.median(cpu[what])
        res[f"{what}_rss_mib"] = max(rss[what])
        res[f"{what}_runs"] = wall[what]
        res[f"{what}_cpu_runs"] = cpu[what]
        if what != "copy":
            res[f"{what}_inner_s"] = statistics.median(inner[what])
    res["variants"] = variants
    res["summary"] = summary
    return res


_LABELS = {"copy": "copy", "before": "score before", "score": "score", "numpy": "score numpy",
           "csvonly": "CSV only"}


def _line(r: dict[str, object], what: str) -> str:
    minutes = float(r["minutes"])  # type: ignore[arg-type]
    text = (f"  {_LABELS[what]:12s} {r[f'{what}_s']:7.2f} s (best {r[f'{what}_best_s']:.2f})"
            f"  CPU {r[f'{what}_cpu_s']:.2f} s  peak RSS {r[f'{what}_rss_mib']:4.0f} MiB")
    if what != "copy":
        text += (f"  {r[f'{what}_s'] / r['copy_s']:.2f}x copy (CPU "
                 f"{r[f'{what}_cpu_s'] / r['copy_cpu_s']:.2f}x), "
                 f"{minutes * 60 / r[f'{what}_s']:.0f}x real time, in-process "
                 f"{r[f'{what}_inner_s']:.2f} s")
    return text


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--minutes", type=float, nargs="+", default=[1.0, 10.0])
    ap.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap")
    ap.add_argument("--repeat", type=int, default=3,
                    help="timed runs of each (after one untimed); the median is reported")
    ap.add_argument("--numpy", action="store_true",
                    help="also score with SENTINEL_KERNELS=numpy (no numba start-up)")
    ap.add_argument("--zstd", action="store_true",
                    help="MCAP input with zstd-compressed chunks (the copy writes them "
                         "uncompressed, as rosbags does by default)")
    ap.add_argument("--odom", action="store_true",
                    help="odometry on /tf with every scan: the map-less detectors score them")
    ap.add_argument("--before", type=Path, default=None, metavar="SRC",
                    help="also score with this source tree first on PYTHONPATH (before/after)")
    ap.add_argument("--workdir", type=Path, default=None)
    ap.add_argument("--json", type=Path, default=None, help="also write the results here")
    args = ap.parse_args()

    work = Path(tempfile.mkdtemp(prefix="bench_score_", dir=args.workdir))
    results = []
    try:
        for minutes in args.minutes:
            bag = work / f"bag_{minutes:g}min"
            t0 = time.perf_counter()
            counts = build_bag(bag, minutes, args.storage, args.zstd, args.odom)
            os.sync()
            size = sum(f.stat().st_size for f in bag.iterdir()) / 2**20
            print(f"built {bag.name}: {counts['scans']} scans, {counts['depth']} depth frames, "
                  f"{size:.0f} MiB in {time.perf_counter() - t0:.1f} s", flush=True)
            r = bench(bag, args.storage, args.repeat, work, args.numpy, args.before)
            r.update(minutes=minutes, storage=args.storage + (" zstd" if args.zstd else "")
                     + (" odom" if args.odom else ""),
                     bag_mib=size, **counts)
            r["ratio"] = r["score_s"] / r["copy_s"]
            r["realtime_x"] = minutes * 60 / r["score_s"]
            r["cpu_ratio"] = r["score_cpu_s"] / r["copy_cpu_s"]
            results.append(r)
            print(f"  load {r['load_start']:.1f} -> {r['load_end']:.1f}")
            for what in r["variants"]:
                print(_line(r, what), flush=True)
            shutil.rmtree(bag, ignore_errors=True)
        print()
        print("| bag | storage | load | variant | wall s, median (best) | CPU s | / copy, wall "
              "(CPU) | real time | in-process s | peak RSS MiB |")
        print("|---|---|---|---|---|---|---|---|---|---|")
        for r in results:
            for what in r["variants"]:
                ratio = "" if what == "copy" else (
                    f"{r[f'{what}_s'] / r['copy_s']:.2f}x "
                    f"({r[f'{what}_cpu_s'] / r['copy_cpu_s']:.2f}x)")
                rt = f"{r['minutes'] * 60 / r[f'{what}_s']:.0f}x"
                inproc = "" if what == "copy" else f"{r[f'{what}_inner_s']:.2f}"
                print(f"| {r['minutes']:g} min | {r['storage']} | {r['load_start']:.1f}-"
                      f"{r['load_end']:.1f} | {_LABELS[what]} | {r[f'{what}_s']:.2f} "
                      f"({r[f'{what}_best_s']:.2f}) | {r[f'{what}_cpu_s']:.2f} | {ratio} | {rt} | "
                      f"{inproc} | {r[f'{what}_rss_mib']:.0f} |")
        if results:
            print()
            print(results[-1]["summary"])
        if args.json:
            args.json.write_text(json.dumps(results, indent=2))
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
