"""One simulated run in memory (`SimRun`) and the function that makes it (`simulate_run`).

Everything a robot would record is produced as the boundary types the engine consumes (Scan,
DepthFrame, CameraModel, Transform), plus the simulator's ground truth: per-beam events, first
surfaces and true ranges. `SimRun.events()` is the single time order of all messages; the bag
writer uses it too, so feeding the engine from memory or from a written bag is identical.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..core.driver import (
    ClockEvent,
    DepthEvent,
    Event,
    MapEvent,
    MountEvent,
    PoseEvent,
    ScanEvent,
)
from ..core.engine import Engine
from ..params import Params
from ..ros.stream import Stream
from ..types import CameraModel, DepthFrame, Pose2D, Scan, Transform, Verdict
from .depth import DEPTH_PRESETS, DepthRenderer, DepthSpec
from .faults import dropout_windows, scans_kept
from .geometry import segment_arrays
from .lidar import LIDAR_PRESETS, LidarSpec, simulate_scans
from .materials import BeamEvent
from .robot import (
    ImuTrack,
    OdomTrack,
    Trajectory,
    TrialPath,
    build_trajectory,
    run_ekf,
    simulate_imu,
    simulate_wheel_odometry,
    stamps_us,
)
from .variability import draw_trial_path
from .world import Mount, World

__all__ = ["TOPICS", "ImuSample", "OdomSample", "SimRun", "simulate_run", "trial_trajectory"]

# Topic names (the ROS inputs plus the simulator's extras) and their order at equal stamps:
# static TF first, camera_info before its image, the scan last.
TOPICS = {
    "tf_static": "/tf_static",
    "tf": "/tf",
    "odometry": "/odometry/filtered",
    "wheel": "/wheel/odometry",
    "imu": "/imu/data",
    "ground_truth": "/ground_truth/odom",
    "camera_info": "/camera/depth/camera_info",
    "depth": "/camera/depth/image_rect_raw",
    "scan": "/scan",
}
_PRIORITY = {k: i for i, k in enumerate(TOPICS)}

_SCAN_JITTER_S = 0.0005  # host-time stamping jitter of the LiDAR driver (sigma) [E]
_LIDAR_CHUNK = 64        # scans traced per vectorised batch (memory: chunk x beams x walls)


@dataclass(frozen=True)
class OdomSample:
    """One nav_msgs/Odometry: pose (in `frame`) with body twist and diagonal covariances."""

    pose: Pose2D
    vx: float
    wz: float
    frame: str
    child_frame: str
    pose_var: tuple[float, float, float]
    twist_var: tuple[float, float]

    @property
    def stamp_ns(self) -> int:
        return self.pose.stamp_ns


@dataclass(frozen=True)
class ImuSample:
    """One sensor_msgs/Imu (orientation not provided): yaw rate and body acceleration."""

    stamp_ns: int
    wz: float
    accel: tuple[float, float, float]
    frame: str
    wz_var: float


@dataclass(eq=False)
class SimRun:
    """A simulated run held in memory. Arrays indexed by scan align with `scans`."""

    world: World
    condition: str
    trial: int
    seed: int
    lidar: LidarSpec
    depth_spec: DepthSpec | None
    scans: list[Scan]
    depth_frames: list[DepthFrame]
    camera: CameraModel | None
    extrinsic: Transform | None          # T_cam<-laser (target = optical frame, source = laser)
    tf_static: list[Transform]           # TF parent (target) <- child (source)
    scan_poses: list[Pose2D]             # ground-truth base_link pose at each scan stamp (map)
    ground_truth: OdomTrack              # 50 Hz, frame map
    wheel_odometry: OdomTrack            # 20 Hz, frame odom
    imu: ImuTrack                        # 68 Hz
    odometry_filtered: OdomTrack         # EKF at 50 Hz, frame odom (also TF odom -> base_link)
    beam_events: np.ndarray              # (n_scans, n_beams) int8 BeamEvent at the first surface
    beam_surfaces: np.ndarray            # (n_scans, n_beams) int16 index into world.walls, -1
    true_ranges: np.ndarray              # (n_scans, n_beams) float32, opaque-world range
    scan_qos: str                        # what the LiDAR driver offered: best_effort | reliable
    depth_model: str                     # paper | literature (how the camera sees mirror/foil)
    dropouts: list[tuple[float, float]]  # (start_s, length_s) windows with no scans
    start_ns: int
    end_ns: int
    trajectory: Trajectory = field(repr=False, default=None)  # type: ignore[assignment]
    trial_path: TrialPath | None = field(repr=False, default=None)  # this trial's drive

    # -- bookkeeping for reports ------------------------------------------------------------
    @property
    def wall_names(self) -> list[str]:
        return [w.name for w in self.world.walls]

    def failure_beams(self) -> np.ndarray:
        """(n_scans, n_beams) bool: the beam's first surface is a failure material."""
        fail = self.world.failure_wall_mask()
        out = np.zeros(self.beam_surfaces.shape, dtype=bool)
        hit = self.beam_surfaces >= 0
        out[hit] = fail[self.beam_surfaces[hit]]
        return out

    def corrupted_beams(self, tol_m: float = 0.05) -> np.ndarray:
        """(n_scans, n_beams) bool: the published range is wrong beyond `tol_m`.

        Wrong = a return more than `tol_m` from the opaque-world range, a return where nothing
        lies within range, or no return where a surface lies within the measurable range.
        """
        r = np.vstack([s.ranges for s in self.scans]) if self.scans else np.zeros((0, 0))
        ok = np.isfinite(r) & (r > 0) & (r <= self.lidar.range_max)
        t = self.true_ranges
        measurable = (t >= self.lidar.physical_min_m) & (t <= self.lidar.range_max)
        wrong_return = ok & (~measurable | (np.abs(r - t) > tol_m))
        missing = ~ok & measurable
        return wrong_return | missing

    def event_counts(self) -> dict[str, int]:
        return {e.name: int((self.beam_events == e).sum()) for e in BeamEvent}

    def metadata(self) -> dict[str, str]:
        """Provenance of the run, as strings (written to the bag's custom_data)."""
        return {
            "sentinel_sim.world": self.world.name,
            "sentinel_sim.world_source": self.world.source,
            "sentinel_sim.condition": self.condition,
            "sentinel_sim.trial": str(self.trial),
            "sentinel_sim.seed": str(self.seed),
            "sentinel_sim.lidar": self.lidar.name,
            "sentinel_sim.depth": self.depth_spec.name if self.depth_spec else "none",
            "sentinel_sim.depth_model": self.depth_model,
            "sentinel_sim.depth_rate_hz": f"{self.world.depth.rate_hz:g}",
            "sentinel_sim.scan_qos": self.scan_qos,
            "sentinel_sim.dropouts": ";".join(f"{a:g}:{b:g}" for a, b in self.dropouts),
            "sentinel_sim.duration_s": f"{self.world.duration_s:g}",
            "sentinel_sim.path_variability": self.world.path.variability.describe(),
        }

    # -- the message stream ------------------------------------------------------------------
    def engine_events(self, poses: tuple[np.ndarray, ...] | None = None,
                      end: bool = True, odom: bool = False) -> Iterator[Event]:
        """What the engine is fed, as driver events in time order: the base_link pose
        estimates `poses` ((stamp_ns, x, y, yaw, v, w) arrays, map frame; none when None),
        with `odom` the EKF's odom-frame poses too (what map-less detectors accumulate in),
        the depth frames and the scans (that order on a tie, as :meth:`events` orders them),
        then (`end`) the clock at the run's end. The other topics would not change a
        verdict: only scans and the clock move the watchdog."""
        if odom:
            yield from self._with_odom(self.engine_events(poses, end))
            return
        st_p = np.zeros(0, np.int64) if poses is None else np.asarray(poses[0], np.int64)
        scans, frames = self.scans, self.depth_frames
        stamps = np.concatenate([st_p, np.array([f.stamp_ns for f in frames], np.int64),
                                 np.array([s.stamp_ns for s in scans], np.int64)])
        kind = np.concatenate([np.zeros(len(st_p), np.int8), np.ones(len(frames), np.int8),
                               np.full(len(scans), 2, np.int8)])
        idx = np.concatenate([np.arange(len(st_p)), np.arange(len(frames)),
                              np.arange(len(scans))])
        for o in np.lexsort((idx, kind, stamps)).tolist():
            k, i = int(kind[o]), int(idx[o])
            if k == 2:
                yield ScanEvent(scans[i])
            elif k == 1:
                yield DepthEvent(frames[i])
            else:
                assert poses is not None
                _, px, py, pyaw, pv, pw = poses
                yield PoseEvent(Pose2D(float(px[i]), float(py[i]), float(pyaw[i]), int(st_p[i])),
                                float(pv[i]), float(pw[i]))
        if end:
            yield ClockEvent(self.end_ns)

    def _with_odom(self, events: Iterator[Event]) -> Iterator[Event]:
        """`events` with the EKF's odom-frame poses merged in, each before the first event
        stamped at or after it."""
        ekf = self.odometry_filtered
        st = np.asarray(ekf.stamp_ns, np.int64)
        k = 0
        for ev in events:
            t = _event_stamp(ev)
            while k < st.size and (t is None or st[k] <= t):
                yield PoseEvent(Pose2D(float(ekf.x[k]), float(ekf.y[k]), float(ekf.yaw[k]),
                                       int(st[k])), float(ekf.v[k]), float(ekf.w[k]), "odom")
                k += 1
            yield ev

    def drive(self, engine: Stream | Engine | Params, poses: tuple[np.ndarray, ...] | None = None,
              end: bool = True, odom: bool = False, *, ref_map: Any = None,
              mount: Transform | None = None) -> list[Verdict]:
        """Every verdict over this run (:meth:`engine_events` through one
        :class:`~..ros.stream.Stream`, as every path), watchdog ticks included, in time order.

        `engine`: the parameters (a fresh stream with the run's camera and extrinsic), a
        stream, or an engine to drive. `ref_map`: a reference map (a SegmentMap) for the map
        detectors from the start, the LiDAR on the base at `mount`."""
        if isinstance(engine, Stream):
            stream = engine
        elif isinstance(engine, Engine):
            stream = Stream(engine.params, engine=engine)
        else:
            stream = Stream(engine, camera=self.camera, extrinsic=self.extrinsic)
        if mount is not None:
            stream.feed(MountEvent(mount))
        if ref_map is not None:
            stream.feed(MapEvent(ref_map))
        out: list[Verdict] = []
        flushed = False
        for ev in self.engine_events(poses, end, odom):
            if isinstance(ev, ClockEvent):  # the run's end: what still waits is scored first
                out.extend(stream.flush())
                flushed = True
            out.extend(stream.feed(ev))
        if not flushed:
            out.extend(stream.flush())  # the scans still waiting for the odometry after them
        return out

    def events(self) -> Iterator[tuple[str, int, Any]]:
        """Every message as (topic, stamp_ns, value) in one deterministic time order.

        Values: Scan (/scan), DepthFrame (image), CameraModel (camera_info), list[Transform]
        (/tf, /tf_static), OdomSample (odometry topics), ImuSample (/imu/data). Ties in stamp
        are broken by topic (static TF, TF, odometry, ..., camera_info, image, scan).
        """
        stamps: list[np.ndarray] = []
        keys: list[np.ndarray] = []
        index: list[np.ndarray] = []

        def add(kind: str, st: np.ndarray) -> None:
            stamps.append(np.asarray(st, dtype=np.int64))
            keys.append(np.full(len(st), _PRIORITY[kind], dtype=np.int64))
            index.append(np.arange(len(st), dtype=np.int64))

        add("tf_static", np.array([self.start_ns]))
        add("tf", self.odometry_filtered.stamp_ns)
        add("odometry", self.odometry_filtered.stamp_ns)
        add("wheel", self.wheel_odometry.stamp_ns)
        add("imu", self.imu.stamp_ns)
        add("ground_truth", self.ground_truth.stamp_ns)
        fst = np.array([f.stamp_ns for f in self.depth_frames], dtype=np.int64)
        if self.camera is not None:
            add("camera_info", fst)
            add("depth", fst)
        add("scan", np.array([s.stamp_ns for s in self.scans], dtype=np.int64))
        st, ky, ix = np.concatenate(stamps), np.concatenate(keys), np.concatenate(index)
        order = np.lexsort((ix, ky, st))
        kinds = list(TOPICS)
        for o in order.tolist():
            kind = kinds[int(ky[o])]
            yield TOPICS[kind], int(st[o]), self._value(kind, int(ix[o]))

    def _value(self, kind: str, i: int) -> Any:
        if kind == "scan":
            return self.scans[i]
        if kind == "depth":
            return self.depth_frames[i]
        if kind == "camera_info":
            return self.camera
        if kind == "tf_static":
            return list(self.tf_static)
        if kind == "imu":
            m = self.imu
            return ImuSample(int(m.stamp_ns[i]), float(m.wz[i]),
                             (float(m.ax[i]), float(m.ay[i]), 9.81), m.frame, m.wz_var)
        track = {"tf": self.odometry_filtered, "odometry": self.odometry_filtered,
                 "wheel": self.wheel_odometry, "ground_truth": self.ground_truth}[kind]
        pose = Pose2D(float(track.x[i]), float(track.y[i]), float(track.yaw[i]),
                      int(track.stamp_ns[i]))
        if kind == "tf":
            return [_planar_tf(pose, track.frame, track.child_frame)]
        return OdomSample(pose, float(track.v[i]), float(track.w[i]), track.frame,
                          track.child_frame, track.pose_var, track.twist_var)


def _f32(x: float) -> float:
    return float(np.float32(x))


def _planar_tf(p: Pose2D, target: str, source: str) -> Transform:
    return Transform.from_rpy((p.x, p.y, 0.0), (0.0, 0.0, p.yaw), target=target, source=source)


def _mount_tf(m: Mount, target: str, source: str) -> Transform:
    return Transform.from_rpy(m.xyz, m.rpy, target=target, source=source)


# REP 103 optical frame (z forward, x right, y down) under camera_link (x forward, z up).
_OPTICAL_RPY = (-math.pi / 2, 0.0, -math.pi / 2)


def _offset(x: np.ndarray, y: np.ndarray, yaw: np.ndarray, m: Mount
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World pose of a sensor mounted at `m` on base poses (x, y, yaw)."""
    mx, my, _ = m.xyz
    c, s = np.cos(yaw), np.sin(yaw)
    return x + c * mx - s * my, y + s * mx + c * my, yaw + m.rpy[2]


def simulate_run(
    world: World, trial: int = 0, seed: int = 0, *, progress: bool = False,
) -> SimRun:
    """Simulate one run of `world` (its condition, sensors, path and faults as loaded).

    Deterministic for (world, trial, seed); trials differ by their random streams, including
    the path actually driven (`world.path.variability`, drawn once per trial). The same
    (trial, seed) gives the same motion, odometry and timing in every condition of a world.
    """
    if trial < 0 or seed < 0:
        from ..errors import InputError

        raise InputError(f"trial and seed must be >= 0, got trial={trial}, seed={seed}")
    r_lidar, r_depth, r_wheel, r_imu, r_fault, r_jitter, r_path = _trial_streams(seed, trial)
    lidar = LIDAR_PRESETS[world.lidar.preset]
    if world.lidar.frame or world.lidar.rate_hz:
        from dataclasses import replace

        lidar = replace(lidar, frame=world.lidar.frame or lidar.frame,
                        rate_hz=world.lidar.rate_hz or lidar.rate_hz)
    duration = world.duration_s
    start_ns = world.start_stamp_ns
    trial_path = draw_trial_path(world.path, None, world.walls, duration, r_path)
    traj = build_trajectory(world.path, duration, trial_path)

    # -- proprioception ---------------------------------------------------------------------
    rb = world.robot
    gt_period = 1.0 / rb.ground_truth_rate_hz
    t_gt = np.arange(math.floor(duration / gt_period + 1e-9)) * gt_period
    gx, gy, gyaw, gv, gw = traj.sample(t_gt)
    ground_truth = OdomTrack(stamps_us(start_ns, t_gt), gx, gy, gyaw,
                             gv, gw, "map", "base_link", (1e-9, 1e-9, 1e-9), (1e-9, 1e-9))
    wheel = simulate_wheel_odometry(traj, rb, duration, start_ns, r_wheel)
    imu = simulate_imu(traj, rb, duration, start_ns, r_imu)
    ekf = run_ekf(wheel, imu, rb.ekf_rate_hz, duration, start_ns)

    # -- LiDAR --------------------------------------------------------------------------------
    period = 1.0 / lidar.rate_hz
    n_scans = math.floor(duration / period + 1e-9)
    jitter = np.clip(r_jitter.normal(0.0, _SCAN_JITTER_S, n_scans), -0.002, 0.002)
    t_scan = np.rint((np.arange(n_scans) * period + np.abs(jitter)) * 1e6) / 1e6
    windows = dropout_windows(world.faults, duration, r_fault)
    keep = scans_kept(t_scan, windows)
    t_scan = t_scan[keep]
    scan_time = period
    x0, y0, yaw0, _, _ = traj.sample(t_scan)
    x1, y1, yaw1, _, _ = traj.sample(t_scan + scan_time)
    lx0, ly0, lyaw0 = _offset(x0, y0, yaw0, world.lidar.mount)
    lx1, ly1, lyaw1 = _offset(x1, y1, yaw1, world.lidar.mount)
    h_laser = world.lidar.mount.xyz[2]
    segs, normals = segment_arrays(world.walls)
    in_plane = np.array([w.base_m <= h_laser <= w.height_m for w in world.walls], bool)
    lidar_optics = [world.materials[w.material].band(lidar.band) for w in world.walls]
    n = lidar.n_beams
    ranges = np.empty((t_scan.size, n), np.float32)
    events = np.empty((t_scan.size, n), np.int8)
    surfaces = np.empty((t_scan.size, n), np.int16)
    true_r = np.empty((t_scan.size, n), np.float32)
    active_sig = _active_signatures(world, t_scan)
    for sig in _unique_rows(active_sig):
        rows = np.flatnonzero((active_sig == sig).all(axis=1))
        mask = in_plane & sig
        sub = np.flatnonzero(mask)
        for c0 in range(0, rows.size, _LIDAR_CHUNK):
            rr = rows[c0:c0 + _LIDAR_CHUNK]
            b = simulate_scans(lidar, segs[sub], normals[sub], [lidar_optics[i] for i in sub],
                               lx0[rr], ly0[rr], lyaw0[rr], lx1[rr], ly1[rr], lyaw1[rr], r_lidar)
            ranges[rr], events[rr], true_r[rr] = b.ranges, b.events, b.true_ranges
            # Map surface indices of the subset back to world wall indices.
            surfaces[rr] = np.where(b.surfaces >= 0, sub[np.maximum(b.surfaces, 0)], -1)
    stamps = stamps_us(start_ns, t_scan)
    # The metadata as a LaserScan carries it (float32), so a scan read back from a bag is
    # identical to the one in memory (the watchdog's period comes from scan_time).
    meta = {k: _f32(v) for k, v in {
        "angle_min": lidar.angle_min, "angle_increment": lidar.angle_increment,
        "range_min": lidar.range_min, "range_max": lidar.range_max,
        "angle_max": lidar.angle_min + (n - 1) * lidar.angle_increment,
        "time_increment": scan_time / max(n - 1, 1), "scan_time": scan_time}.items()}
    scans = [Scan(ranges=ranges[i], stamp_ns=int(stamps[i]), frame=lidar.frame, **meta)
             for i in range(t_scan.size)]
    scan_poses = [Pose2D(float(x0[i]), float(y0[i]), float(yaw0[i]), int(stamps[i]))
                  for i in range(t_scan.size)]

    # -- static TF and the depth camera ---------------------------------------------------------
    t_laser = _mount_tf(world.lidar.mount, "base_link", lidar.frame)
    t_link = _mount_tf(world.depth.mount, "base_link", "camera_link")
    depth_spec = DEPTH_PRESETS[world.depth.preset] if world.depth.enabled else None
    tf_static = [t_laser]
    camera = extrinsic = None
    frames: list[DepthFrame] = []
    if depth_spec is not None:
        t_opt = Transform.from_rpy((0.0, 0.0, 0.0), _OPTICAL_RPY, target="camera_link",
                                   source=depth_spec.frame)
        tf_static += [t_link, t_opt]
        camera = depth_spec.camera()
        extrinsic = (t_link @ t_opt).inverse() @ t_laser
        frames = _render_depth(world, depth_spec, traj, duration, start_ns, segs, normals,
                               r_depth, progress)

    return SimRun(
        world=world, condition=world.condition, trial=int(trial), seed=int(seed), lidar=lidar,
        depth_spec=depth_spec, scans=scans, depth_frames=frames, camera=camera,
        extrinsic=extrinsic, tf_static=tf_static, scan_poses=scan_poses,
        ground_truth=ground_truth, wheel_odometry=wheel, imu=imu, odometry_filtered=ekf,
        beam_events=events, beam_surfaces=surfaces, true_ranges=true_r,
        scan_qos=world.lidar.qos, depth_model=world.depth.model, dropouts=windows,
        start_ns=start_ns, end_ns=start_ns + round(duration * 1e9), trajectory=traj,
        trial_path=trial_path,
    )


def _trial_streams(seed: int, trial: int) -> list[np.random.Generator]:
    """The run's independent random streams: lidar, depth, wheel, imu, fault, jitter, path.

    The path stream is spawned last, so the other six are those of runs made before path
    variability existed.
    """
    ss = np.random.SeedSequence([int(seed), int(trial), 0x5E47])
    return [np.random.default_rng(s) for s in ss.spawn(7)]


def trial_trajectory(world: World, trial: int = 0, seed: int = 0
                     ) -> tuple[Trajectory, TrialPath]:
    """The ground-truth motion `simulate_run(world, trial, seed)` drives, without the sensors."""
    r_path = _trial_streams(seed, trial)[6]
    tp = draw_trial_path(world.path, None, world.walls, world.duration_s, r_path)
    return build_trajectory(world.path, world.duration_s, tp), tp


def _active_signatures(world: World, t_rel_s: np.ndarray) -> np.ndarray:
    """(n_times, n_walls) bool: which walls exist at each time."""
    sig = np.ones((t_rel_s.size, len(world.walls)), dtype=bool)
    for j, w in enumerate(world.walls):
        if w.active_s is not None:
            sig[:, j] = (t_rel_s >= w.active_s[0]) & (t_rel_s < w.active_s[1])
    return sig


def _unique_rows(a: np.ndarray) -> list[np.ndarray]:
    if a.shape[0] == 0:
        return []
    return list(np.unique(a, axis=0))


def _render_depth(
    world: World, spec: DepthSpec, traj: Trajectory, duration: float, start_ns: int,
    segs: np.ndarray, normals: np.ndarray, rng: np.random.Generator, progress: bool,
) -> list[DepthFrame]:
    rate = world.depth.rate_hz
    # Recorded frames are every (fps / rate)-th of the camera's stream, one camera frame after
    # the LiDAR's phase, so depth and scan stamps never coincide but pair within 1/fps.
    t = np.arange(math.floor((duration - 1.0 / spec.fps) * rate + 1e-9) + 1) / rate
    t = t + 1.0 / spec.fps
    t = np.rint(t[t < duration] * 1e6) / 1e6
    x, y, yaw, _, _ = traj.sample(t)
    cx, cy, cyaw = _offset(x, y, yaw, world.depth.mount)
    variant = "paper" if world.depth.model == "paper" else ""
    optics = [world.materials[w.material].band(spec.band, variant) for w in world.walls]
    z_lo = np.array([w.base_m for w in world.walls])
    z_hi = np.array([w.height_m for w in world.walls])
    renderer = DepthRenderer(spec, segs, normals, z_lo, z_hi, optics, world.depth.mount.xyz[2],
                             rng)
    sig = _active_signatures(world, t)
    always = bool(sig.all())
    it = range(t.size)
    if progress:
        from tqdm import tqdm

        it = tqdm(it, desc="depth", unit="frame", leave=False)
    frames = []
    fstamps = stamps_us(start_ns, t)
    for i in it:
        img = renderer.render(float(cx[i]), float(cy[i]), float(cyaw[i]), rng,
                              None if always else sig[i])
        frames.append(DepthFrame(img, "16UC1", int(fstamps[i]), spec.frame))
    return frames


def _event_stamp(ev: Event) -> int | None:
    """The stamp an engine event is ordered by (None: the end-of-run clock, after all)."""
    if isinstance(ev, ScanEvent):
        return int(ev.scan.stamp_ns)
    if isinstance(ev, DepthEvent):
        return int(ev.frame.stamp_ns)
    if isinstance(ev, PoseEvent):
        return int(ev.pose.stamp_ns)
    return None
