"""The map-less detectors' false alarms on clean simulated runs across scan rate, angular
resolution and odometry quality, with the shipping profile.

Sensors: the shipping one (RPLidar A2M12: 10 Hz, 1800 beams, 0.2 deg) and slower, coarser
variants of it (4 Hz / 0.5 deg, 2 Hz / 1 deg, 1 Hz / 1 deg: the rates and resolutions of the
SICK LMS class of scanners in older building recordings), otherwise the A2M12's optics and
noise. Each variant is the A2M12 preset with its rate and beam count changed, registered for
this process only (the simulator's presets are the drivers' real configurations; no shipped
driver publishes these).

Odometry (the laser's pose the detectors get):

- `ekf`: the simulator's EKF (wheels + IMU), as the shipping robot publishes it;
- `ekf-noisy`: the same filter over a rougher floor and a worse gyro (wheel-speed noise 5 %
  instead of 1 %, gyro bias 1 deg/s instead of 0.1, 3x the noise density);
- `wheels`: the raw wheel odometry (no IMU: the skid-steer's 10-30 % yaw slip on turns left
  in), as the older recordings publish it.

Path: `--path contexts` (the default, as before) scores scan contexts built from the
odometry interpolated at each scan's first beam with the EKF's own twist; `--path stream` plays
the run's messages (/tf, /tf_static, /scan in time order) through the stream every scoring path
uses (the odom pose from TF, the wait for the odometry after each sweep, each beam's pose
interpolated over the sweep), once with `deskew.max_wait_s` 0 (no wait: the first beam's pose
and twist for the whole sweep, the behaviour before the wait existed) and once with the
profile's value, side by side; it also counts how many sweeps were interpolated.

`--sweep-error` (stream path) measures the deskew itself on the clean arena: for every scan,
the largest error over its beams of the turn since the first beam (the sweep's yaw from the
pose the stream gave the detectors, against the simulator's ground truth), no wait vs wait,
over the scans whose sweep the wait interpolated (all but a run's last).

`--detection glass,mirror,shining` (stream path) scores those arena conditions instead of the
clean worlds: per-beam precision / recall of the union of the three against the simulator's
labels (wrong returned beams whose first surface is the condition's material), no wait vs wait.

    .venv/bin/python benchmarks/bench_flicker_rate.py [--duration-s 30] [--trials 1]
        [--sensors 10,4,2,1] [--odometry ekf,ekf-noisy,wheels] [--worlds arena,office]
        [--path contexts|stream] [--detection glass,mirror,shining] [--sweep-error]
"""

from __future__ import annotations

import argparse
import math
import os
import time
from dataclasses import replace

import numpy as np

from sentinel_slam.core.beam_rays import beam_period_s, sweep
from sentinel_slam.core.detectors import ScanContext
from sentinel_slam.core.geometric import effective_limits
from sentinel_slam.core.map_consistency import DESKEW_INTERPOLATED
from sentinel_slam.paper.analysis.detection import beam_labels
from sentinel_slam.paper.analysis.mapless import (
    MAPLESS,
    mapless_params,
    run_contexts,
    run_detectors,
    surface_materials,
)
from sentinel_slam.params import get_profile
from sentinel_slam.ros.stream import Stream
from sentinel_slam.sim import lidar, simulate_run
from sentinel_slam.sim.world import builtin_world
from sentinel_slam.types import Scan, VerdictKind

# rate (Hz) -> (preset name, beams over the full turn)
SENSORS = {10: ("rplidar_a2m12", 1800), 4: ("a2m12_4hz_720", 720),
           2: ("a2m12_2hz_360", 360), 1: ("a2m12_1hz_360", 360)}
ODOMETRY = ("ekf", "ekf-noisy", "wheels")


def _register(name: str, n: int, rate_hz: float) -> None:
    if name in lidar.LIDAR_PRESETS:
        return
    base = lidar.LIDAR_PRESETS["rplidar_a2m12"]
    inc = 2 * math.pi / n
    lidar.LIDAR_PRESETS[name] = replace(
        base, name=name, n_beams=n, angle_min=-math.pi, angle_max=-math.pi + (n - 1) * inc,
        angle_increment=inc, rate_hz=rate_hz,
        source=f"the A2M12 preset at {rate_hz:g} Hz with {n} beams: a benchmark's variant")


def _world(name: str, preset: str, odometry: str, duration_s: float, condition: str = "clean"):
    w = (builtin_world(name, condition).with_duration(duration_s)
         .with_sensors(depth_enabled=False, lidar_preset=preset))
    if odometry == "ekf-noisy":
        r = w.robot
        w = replace(w, robot=replace(r, wheel_noise=0.05, imu_bias_sigma_dps=1.0,
                                     imu_noise_density_dps_rthz=3 * r.imu_noise_density_dps_rthz))
    return w


def _run(world, trial: int, odometry: str):
    run = simulate_run(world, trial, 0)
    if odometry == "wheels":
        run = replace(run, odometry_filtered=run.wheel_odometry)
    elif odometry == "truth":
        run = replace(run, odometry_filtered=run.ground_truth)
    return run


def _valid(scan, params) -> np.ndarray:
    lo, hi = effective_limits(scan, params.geometric)
    with np.errstate(invalid="ignore"):
        return np.isfinite(scan.ranges) & (scan.ranges > lo) & (scan.ranges < hi)


def _context_shares(run, params) -> tuple[list[float], int]:
    ctxs = list(run_contexts(run, params))
    flags, _, _ = run_detectors(ctxs, params)
    valid = np.vstack([c.valid for c in ctxs])
    return _shares(flags, valid), len(ctxs)


def _shares(flags: dict[str, np.ndarray], valid: np.ndarray) -> list[float]:
    union = np.zeros_like(valid)
    for f in flags.values():
        union |= f
    nv = int(valid.sum())
    return [(flags[k] & valid).sum() / nv for k in MAPLESS] + [(union & valid).sum() / nv]


def _stream_shares(run, params) -> tuple[list[float], int, int]:
    """The run's /tf_static, /tf and /scan messages through one Stream, in time order (as a
    bag scorer hands them); the shares flagged, the scans, and how many of their sweeps
    waited for the odometry after them and got it."""
    flags, valid, n_scans, got = _stream_flags(run, params)
    return _shares(flags, valid), n_scans, got


def _stream_flags(run, params):
    stream = Stream(params)
    verdicts = []
    for topic, stamp, value in run.events():
        if topic in ("/tf", "/tf_static"):
            stream.on_tf([(stamp, t) for t in value], static=topic == "/tf_static")
            verdicts += stream.take_released()
        elif isinstance(value, Scan):
            verdicts += stream.on_scan(value)
    verdicts += stream.flush()
    scans = [v for v in verdicts if v.kind is VerdictKind.SCAN]
    assert len(scans) == len(run.scans), (len(scans), len(run.scans))
    n = run.scans[0].n_beams
    flags = {k: np.vstack([v.detection[k].flags if v.detection[k].flags is not None
                           else np.zeros(n, bool) for v in scans]) for k in MAPLESS}
    valid = np.vstack([_valid(v.scan, params) for v in scans])
    return flags, valid, len(scans), stream.held - stream.waited_out


def _sweep_turn_errors(run, params) -> tuple[np.ndarray, np.ndarray]:
    """Per scan, the largest error (rad) over its beams of the laser's turn since the first
    beam as the detectors got it (the stream's odom pose, its sweep) against the ground
    truth's (NaN for a scan without an odom pose), and whether its sweep was interpolated."""
    stream = Stream(params)
    asked: dict[int, object] = {}
    ask = stream.engine.poses.laser_in

    def laser_in(frame, stamp_ns, end_ns=None):
        got = ask(frame, stamp_ns, end_ns)
        if frame == "odom" and end_ns is not None:
            asked[int(stamp_ns)] = got
        return got

    stream.engine.poses.laser_in = laser_in
    for topic, stamp, value in run.events():
        if topic in ("/tf", "/tf_static"):
            stream.on_tf([(stamp, t) for t in value], static=topic == "/tf_static")
            stream.take_released()
        elif isinstance(value, Scan):
            stream.on_scan(value)
    stream.flush()
    gt = run.ground_truth
    gts, gyaw = gt.stamp_ns.astype(np.float64), np.unwrap(gt.yaw)
    out = np.full(len(run.scans), np.nan)
    interpolated = np.zeros(len(run.scans), bool)
    for i, sc in enumerate(run.scans):
        lm = asked.get(int(sc.stamp_ns))
        if lm is None:
            continue
        interpolated[i] = lm.deskew == DESKEW_INTERPOLATED
        ctx = ScanContext(scan=sc, valid=_valid(sc, params), limits=(0.0, np.inf),
                          laser_in_odom=lm)
        yaw = sweep(ctx).yaw
        t = sc.stamp_ns + np.arange(sc.n_beams) * beam_period_s(sc) * 1e9
        true_turn = np.interp(t, gts, gyaw) - np.interp(t[0], gts, gyaw)
        out[i] = float(np.max(np.abs((yaw - yaw[0]) - true_turn)))
    return out, interpolated


def _sweep_table(a, p, no_wait) -> None:
    print("| sensor | odometry | scans (interpolated) | turn error p50 no wait | p50 wait "
          "| p99 no wait | p99 wait | max no wait | max wait |")
    print("|---|---|---|---|---|---|---|---|---|")
    for hz in (int(s) for s in a.sensors.split(",")):
        preset, n = SENSORS[hz]
        _register(preset, n, float(hz))
        for odo in a.odometry.split(","):
            run = _run(_world("arena", preset, odo, a.duration_s), 0, odo)
            (b, _), (w, inter) = _sweep_turn_errors(run, no_wait), _sweep_turn_errors(run, p)
            # over the scans the wait got the later pose for (the run's last scan has none)
            cells = " | ".join(f"{np.degrees(np.nanpercentile(x[inter], q)):.3f} deg"
                               for q in (50, 99, 100) for x in (b, w))
            print(f"| {hz} Hz, {360 / n:g} deg | {odo} | {len(run.scans)} ({inter.sum()}) | "
                  f"{cells} |", flush=True)


def _detection(run, params, condition: str) -> tuple[float, float, float, int]:
    """Precision and recall of the union over the wrong returned beams on the condition's
    material, the share of valid beams flagged, and the flagged beams."""
    flags, valid, _, _ = _stream_flags(run, params)
    union = np.zeros_like(valid)
    for f in flags.values():
        union |= f
    lab = beam_labels(run)
    mat, names = surface_materials(run)
    material = {"glass": "glass", "mirror": "mirror", "shining": "foil"}[condition]
    mats = [i for i, m in enumerate(names) if material in m]
    on = lab.returned & np.isin(mat, mats)
    f = union & lab.returned
    tp = int(np.count_nonzero(f & lab.wrong & on))
    fp = int(np.count_nonzero(f & ~lab.wrong))
    fn = int(np.count_nonzero(~f & lab.wrong & on))
    return (tp / max(tp + fp, 1), tp / max(tp + fn, 1),
            float((union & valid).sum() / max(valid.sum(), 1)), int(f.sum()))


def _detection_table(a, p, no_wait) -> None:
    print("| sensor | odometry | condition | precision no wait | precision wait | recall no wait "
          "| recall wait | flagged no wait | flagged wait |")
    print("|---|---|---|---|---|---|---|---|---|")
    for hz in (int(s) for s in a.sensors.split(",")):
        preset, n = SENSORS[hz]
        _register(preset, n, float(hz))
        for odo in a.odometry.split(","):
            for cond in a.detection.split(","):
                run = _run(_world("arena", preset, odo, a.duration_s, cond), 0, odo)
                b = _detection(run, no_wait, cond)
                w = _detection(run, p, cond)
                print(f"| {hz} Hz, {360 / n:g} deg | {odo} | arena {cond} | {b[0]:.3f} | "
                      f"{w[0]:.3f} | {b[1]:.3f} | {w[1]:.3f} | {100 * b[2]:.2f} % | "
                      f"{100 * w[2]:.2f} % |", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration-s", type=float, default=30.0)
    ap.add_argument("--trials", type=int, default=1)
    ap.add_argument("--sensors", default="10,4,2,1", help="scan rates (Hz) of SENSORS")
    ap.add_argument("--odometry", default=",".join(ODOMETRY))
    ap.add_argument("--worlds", default="arena,office")
    ap.add_argument("--path", choices=("contexts", "stream"), default="contexts")
    ap.add_argument("--detection", default="", help="arena failure conditions (stream path)")
    ap.add_argument("--sweep-error", action="store_true", help="the deskew's turn error")
    a = ap.parse_args()
    p = mapless_params(get_profile("deployment"))
    print(f"load before: {os.getloadavg()[0]:.2f} (1 min), cores {os.cpu_count()}\n")
    if a.sweep_error:
        t0 = time.perf_counter()
        _sweep_table(a, p, p.with_values({"deskew.max_wait_s": 0.0}))
        print(f"\nload after: {os.getloadavg()[0]:.2f} (1 min), {time.perf_counter() - t0:.0f} s")
        return
    if a.detection:
        t0 = time.perf_counter()
        _detection_table(a, p, p.with_values({"deskew.max_wait_s": 0.0}))
        print(f"\nload after: {os.getloadavg()[0]:.2f} (1 min), {time.perf_counter() - t0:.0f} s")
        return
    if a.path == "stream":
        cols = " | ".join(f"{k} no wait | {k} interpolated" for k in (*MAPLESS, "union"))
        print(f"| sensor | odometry | world | scans | sweeps that waited and got it | {cols} |")
        print("|---|---|---|---|---|" + "---|---|" * (len(MAPLESS) + 1))
    else:
        print("| sensor | odometry | world | scans | " + " | ".join(MAPLESS) + " | union |")
        print("|---|---|---|---|" + "---|" * (len(MAPLESS) + 1))
    no_wait = p.with_values({"deskew.max_wait_s": 0.0})
    t0 = time.perf_counter()
    for hz in (int(s) for s in a.sensors.split(",")):
        preset, n = SENSORS[hz]
        _register(preset, n, float(hz))
        label = f"{hz} Hz, {360 / n:g} deg"
        for odo in a.odometry.split(","):
            for world in a.worlds.split(","):
                shares, before = [], []
                n_scans = n_interp = 0
                for t in range(a.trials):
                    run = _run(_world(world, preset, odo, a.duration_s), t, odo)
                    if a.path == "stream":
                        got, k, m = _stream_shares(run, p)
                        before.append(_stream_shares(run, no_wait)[0])
                        n_interp += m
                    else:
                        got, k = _context_shares(run, p)
                    shares.append(got)
                    n_scans += k
                mean = np.mean(shares, axis=0)
                if a.path == "stream":
                    old = np.mean(before, axis=0)
                    cells = " | ".join(f"{100 * b:.2f} % | {100 * s:.2f} %"
                                       for b, s in zip(old, mean, strict=True))
                    print(f"| {label} | {odo} | {world} clean | {n_scans} | {n_interp} | "
                          f"{cells} |", flush=True)
                else:
                    print(f"| {label} | {odo} | {world} clean | {n_scans} | "
                          + " | ".join(f"{100 * s:.2f} %" for s in mean) + " |", flush=True)
    print(f"\nload after: {os.getloadavg()[0]:.2f} (1 min), {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
