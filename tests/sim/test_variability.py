"""Trial-to-trial variability of the drive: spread as configured, deterministic, paired across
conditions, clearance kept, tiles still visited, and `off` is the committed behaviour."""

from __future__ import annotations

import copy
import hashlib
import math
import platform
from dataclasses import replace

import numpy as np
import pytest
import yaml

from sentinel_slam.errors import WorldError
from sentinel_slam.experiment import tilemap_of
from sentinel_slam.sim import (
    PathVariability,
    builtin_world,
    simulate_run,
    trial_trajectory,
)
from sentinel_slam.sim.robot import build_trajectory, lateral_modes
from sentinel_slam.sim.variability import (
    TRUNCATE_SIGMA,
    clearance,
    lateral_sigmas,
    path_clearance,
    wall_segments,
)
from sentinel_slam.sim.world import parse_world

TILES = [f"T{i}" for i in range(1, 11)]

# sha256 of runs made by the simulator as committed before path variability existed
# (a84216f^, numpy 2.4, x86-64). `variability: off` must reproduce them bit for bit; if the
# simulator's output is changed on purpose, recompute them with `_run_digest` / `_traj_digest`.
GOLDEN_RUN = "b1d691d9f5363b591381cb504fd744d54c94d5f5decac04fa3eefa9ddc40a6ec"
GOLDEN_STOP = "139019d497a14da1febf8802cb4d8a597edbc17e26ac2524857d9f581451d52d"
GOLDEN_ROUND = "cd791ec3b4996462282c6c8a4853ccb3046410c3a6385f7387ba1708b705e17d"


def _run_digest(run) -> str:
    h = hashlib.sha256()
    for s in run.scans:
        h.update(np.int64(s.stamp_ns).tobytes())
        h.update(s.ranges.tobytes())
    for f in run.depth_frames:
        h.update(f.image.tobytes())
    for tr in (run.ground_truth, run.odometry_filtered, run.wheel_odometry):
        for a in (tr.stamp_ns, tr.x, tr.y, tr.yaw, tr.v, tr.w):
            h.update(np.ascontiguousarray(a).tobytes())
    h.update(run.imu.wz.tobytes())
    return h.hexdigest()


def _traj_digest(tr, t) -> str:
    h = hashlib.sha256()
    for a in tr.sample(t):
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


@pytest.fixture(scope="module")
def arena():
    return builtin_world("arena")


@pytest.fixture(scope="module")
def draws(arena):
    """100 trials of the default arena: (trajectory, trial path) each."""
    return [trial_trajectory(arena, k, 0) for k in range(100)]


def _doc():
    from importlib import resources

    return yaml.safe_load(resources.files("sentinel_slam.sim").joinpath(
        "worlds/arena.yaml").read_text())


# --- off = the committed behaviour ------------------------------------------------------------

# Transcendental functions may differ in the last ulp across numpy builds and CPUs, so the
# digests are only comparable where they were recorded.
_GOLDEN_PLATFORM = (np.__version__.startswith("2.4."), platform.machine() == "x86_64")


@pytest.mark.skipif(not all(_GOLDEN_PLATFORM),
                    reason="golden digests were recorded with numpy 2.4 on x86-64")
def test_variability_off_reproduces_the_committed_simulator_bit_for_bit(arena):
    off = builtin_world("arena", "glass").with_duration(8.0).with_variability(None)
    assert _run_digest(simulate_run(off, 1, 2)) == GOLDEN_RUN
    t = np.arange(0, 60, 0.01)
    assert _traj_digest(build_trajectory(arena.path, 60.0), t) == GOLDEN_STOP
    rounded = replace(arena.path, stop_at_waypoints=False, turn_radius_m=0.15, dwell_s=0.0)
    assert _traj_digest(build_trajectory(rounded, 40.0), t) == GOLDEN_ROUND
    # ... and the default arena does not (the trials now differ in the path driven).
    on = builtin_world("arena", "glass").with_duration(8.0)
    assert _run_digest(simulate_run(on, 1, 2)) != GOLDEN_RUN


def test_off_in_the_world_file_and_all_zero_values_are_the_nominal_path(arena):
    d = copy.deepcopy(_doc())
    d["path"]["variability"] = False          # YAML `off`
    w_off = parse_world(d, "arena.yaml")
    assert w_off.path.variability.is_zero
    zeros = dict.fromkeys(("goal_sigma_m", "lateral_sigma_m", "speed_sigma_frac",
                           "accel_sigma_frac", "start_sigma_m", "start_yaw_sigma_deg",
                           "start_delay_max_s", "corner_radius_sigma_frac"), 0.0)
    d["path"]["variability"] = zeros
    w_zero = parse_world(d, "arena.yaml")
    t = np.arange(0, 60, 0.05)
    nominal = build_trajectory(arena.path, 60.0).sample(t)
    for w in (w_off, w_zero):
        for trial in (0, 7):
            traj, tp = trial_trajectory(w, trial, 3)
            assert tp.waypoints is w.path.waypoints
            for a, b in zip(traj.sample(t), nominal, strict=True):
                assert np.array_equal(a, b)


# --- spread, determinism, pairing --------------------------------------------------------------

def test_same_trial_and_seed_drive_the_same_path_others_differ(arena):
    t = np.arange(0, 60, 0.1)
    a = trial_trajectory(arena, 4, 9)[0].sample(t)
    b = trial_trajectory(arena, 4, 9)[0].sample(t)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    for other in (trial_trajectory(arena, 5, 9), trial_trajectory(arena, 4, 10)):
        c = other[0].sample(t)
        assert np.max(np.hypot(a[0] - c[0], a[1] - c[1])) > 0.02   # cm, not rounding


def test_every_condition_drives_the_same_path_for_a_trial():
    runs = [simulate_run(builtin_world("arena", c).with_duration(3.0)
                         .with_sensors(depth_enabled=False), 2, 0) for c in ("clean", "glass")]
    a, b = (r.ground_truth for r in runs)
    assert np.array_equal(a.x, b.x)
    assert np.array_equal(a.yaw, b.yaw)
    assert np.array_equal(runs[0].odometry_filtered.x, runs[1].odometry_filtered.x)
    assert runs[0].metadata()["sentinel_sim.path_variability"].startswith("goal=0.03m")


def test_stop_points_spread_as_configured(arena, draws):
    var = arena.path.variability
    wps = np.asarray(arena.path.waypoints)
    off = np.array([tp.waypoints - wps for _, tp in draws])          # (trials, 10, 2)
    assert np.all(np.abs(off[:, 1:]) <= TRUNCATE_SIGMA * var.goal_sigma_m + 1e-12)
    assert np.all(np.hypot(off[..., 0], off[..., 1])[:, 1:] <= var.goal_tolerance_m)
    assert np.all(np.abs(off[:, 0]) <= TRUNCATE_SIGMA * var.start_sigma_m + 1e-12)
    # Truncation at 3 sigma keeps 98.7 % of the sigma; 1800 samples: standard error ~1.7 %.
    assert np.std(off[:, 1:]) == pytest.approx(0.9866 * var.goal_sigma_m, rel=0.06)
    assert np.std(off[:, 0]) == pytest.approx(0.9866 * var.start_sigma_m, rel=0.12)
    assert np.all(np.abs(off.mean(axis=0)) < 0.02)                  # no bias per goal
    # Where the robot actually stands still is the drawn stop point.
    for traj, tp in draws[:5]:
        dwell = [p for p in traj.pieces if p.kind == "dwell"]
        got = np.array([[p.x, p.y] for p in dwell])
        assert np.allclose(got, tp.waypoints, atol=1e-9)


def test_start_heading_delay_and_speeds_spread_as_configured(arena, draws):
    var = arena.path.variability
    yaw0 = np.array([traj.sample(np.array([0.0]))[2][0] for traj, _ in draws])
    assert np.std(yaw0) == pytest.approx(0.9866 * var.start_yaw_sigma, rel=0.2)
    assert np.max(np.abs(yaw0)) <= TRUNCATE_SIGMA * var.start_yaw_sigma + 1e-12
    delay = np.array([tp.start_delay_s for _, tp in draws])
    assert delay.min() >= 0
    assert delay.max() <= var.start_delay_max_s
    assert delay.mean() == pytest.approx(var.start_delay_max_s / 2, abs=0.1)
    start = np.array([next(p.t0 for p in traj.pieces if p.kind != "dwell")
                      for traj, _ in draws])
    assert np.ptp(start) > 0.5                                      # the robot sets off later
    speed = np.array([tp.leg_speed for _, tp in draws]) / arena.path.speed_mps - 1.0
    assert np.std(speed) == pytest.approx(0.9866 * var.speed_sigma_frac, rel=0.08)
    # The trajectory drives each leg at its drawn cruise speed (the peak of its profile).
    traj, tp = draws[0]
    lines = [p for p in traj.pieces if p.kind == "line"]
    assert [p.peak for p in lines] == pytest.approx(list(tp.leg_speed))


def _chord_offsets(traj, tp, n=41):
    """Signed lateral distance of the driven line from each leg's chord (legs, n)."""
    out = []
    for p in (q for q in traj.pieces if q.kind == "line"):
        tau = p.t0 + np.linspace(0, p.dur, n)
        x, y, _, _, _ = traj.sample(tau)
        nx, ny = -math.sin(p.yaw), math.cos(p.yaw)
        out.append((x - p.x) * nx + (y - p.y) * ny)
    return np.array(out)


def test_lateral_tracking_error_has_the_configured_rms(arena, draws):
    var = arena.path.variability
    dev = np.array([_chord_offsets(traj, tp) for traj, tp in draws])   # (trials, legs, n)
    assert np.all(dev[..., 0] == pytest.approx(0.0, abs=1e-12))         # zero at the stops
    assert np.all(np.abs(dev[..., -1]) < 1e-9)
    # The samples are uniform in time, not in distance: weight by the leg fraction instead.
    u_rms = []
    for traj, tp in draws:
        for p, (a1, a2) in zip([q for q in traj.pieces if q.kind == "line"], tp.wobble,
                               strict=True):
            d, _, _ = lateral_modes(np.linspace(0, 1, 201), p.length, a1, a2)
            u_rms.append(np.mean(d * d))
    assert math.sqrt(np.mean(u_rms)) == pytest.approx(var.lateral_sigma_m, rel=0.12)
    s1, s2 = lateral_sigmas(var.lateral_sigma_m)
    bound = TRUNCATE_SIGMA * (s1 + 0.77 * s2)
    assert np.abs(dev).max() <= bound
    assert np.abs(dev).max() > 0.01


def test_driven_paths_are_continuous_and_within_the_speed_spread(draws):
    t = np.arange(0, 60, 0.01)
    for traj, _tp in draws[:20]:
        x, y, yaw, v, w = traj.sample(t)
        # +3 sigma of speed (15 %), and up to 10 % more along a tracking-error curve.
        vmax = 0.2 * 1.15 * 1.1
        step = np.hypot(np.diff(x), np.diff(y))
        assert step.max() <= vmax * 0.01
        dyaw = np.abs(np.angle(np.exp(1j * np.diff(yaw))))
        assert dyaw.max() <= math.radians(45) * 1.15 * 0.01 + 1e-9
        assert np.abs(w).max() <= math.radians(45) * 1.15 + 1e-9
        assert v.min() >= 0
        assert v.max() <= vmax


# --- drivable: clearance and tiles -------------------------------------------------------------

def _inside_arena(x, y):
    return (x > 0) & (x < 1.85) & (y > 0) & (y < 2.45)


def _in_obstacle(x, y):
    return (np.abs(x - 0.925) < 0.305) & (np.abs(y - 1.225) < 0.305)


def test_default_paths_keep_clearance_from_walls_and_obstacle(arena, draws):
    segs = wall_segments(arena.walls)
    t = np.arange(0, 60, 0.02)
    for traj, tp in draws:
        x, y, _, _, _ = traj.sample(t)
        assert np.all(_inside_arena(x, y))
        assert not np.any(_in_obstacle(x, y))
        assert clearance(np.column_stack([x, y]), segs).min() >= 0.18
        assert tp.shrink == 1.0        # the default spread never needs the last resort


@pytest.mark.parametrize("rounded", [False, True])
def test_a_wide_spread_is_clipped_to_keep_clearance(arena, rounded):
    wide = PathVariability(goal_sigma_m=0.1, goal_tolerance_m=0.25, lateral_sigma_m=0.1,
                           speed_sigma_frac=0.1, start_sigma_m=0.1,
                           corner_radius_sigma_frac=0.3, clearance_m=0.2)
    w = arena.with_variability(wide)
    if rounded:
        w = replace(w, path=replace(w.path, stop_at_waypoints=False, turn_radius_m=0.15,
                                    dwell_s=0.0))
    segs = wall_segments(w.walls)
    moved = 0.0
    wps = np.asarray(w.path.waypoints)
    for k in range(25):
        traj, tp = trial_trajectory(w, k, 1)
        assert path_clearance(traj, segs, w.duration_s) >= 0.2 - 1e-6
        x, y, _, _, _ = traj.sample(np.arange(0, w.duration_s, 0.02))
        assert np.all(_inside_arena(x, y))
        assert not np.any(_in_obstacle(x, y))
        moved = max(moved, float(np.abs(tp.waypoints - wps).max()))
        # A clipped stop point sits nearer its goal than 3 sigma of 0.1 m would allow.
        assert np.all(clearance(tp.waypoints, segs) >= 0.2 - 1e-9)
    assert moved > 0.05                   # still a real spread, not the nominal path


def test_all_ten_tiles_are_visited_in_order_every_trial(arena, draws):
    t = np.arange(0, 60, 0.1)     # scan times at 10 Hz
    for traj, _ in draws:
        x, y, _, _, _ = traj.sample(t)
        tiles = arena.tiles_at(x, y)
        order = [s for i, s in enumerate(tiles) if i == 0 or s != tiles[i - 1]]
        assert order == TILES
        counts = [int((tiles == name).sum()) for name in TILES]
        assert min(counts) >= 25                 # at least 2.5 s of scans in every tile


def test_experiment_tile_assignment_of_a_60s_run_sees_every_tile():
    w = builtin_world("arena", "glass").with_sensors(depth_enabled=False)
    run = simulate_run(w, 3, 0)
    x = np.array([p.x for p in run.scan_poses])
    y = np.array([p.y for p in run.scan_poses])
    tiles = np.asarray(tilemap_of(w).assign(x, y))
    assert set(tiles.tolist()) == set(TILES)
    assert len(run.scans) == 600
    nominal = simulate_run(w.with_variability(None), 3, 0)
    assert not np.array_equal(x, [p.x for p in nominal.scan_poses])


def test_the_corridor_robot_stands_where_it_was_placed():
    w = builtin_world("corridor")
    a, tpa = trial_trajectory(w, 0, 0)
    b, _tpb = trial_trajectory(w, 1, 0)
    pa, pb = (np.array(tr.sample(np.array([0.0, 15.0, 29.9]))[:3]) for tr in (a, b))
    assert np.ptp(pa, axis=1) == pytest.approx([0, 0, 0], abs=1e-12)   # it does not move
    assert not np.allclose(pa, pb)
    assert np.all(np.abs(tpa.waypoints) <= 3 * 0.03)
    assert clearance(tpa.waypoints, wall_segments(w.walls))[0] >= 0.18


# --- world file ---------------------------------------------------------------------------------

def test_variability_keys_are_validated_by_name():
    d = copy.deepcopy(_doc())
    d["path"]["variability"]["lateral_sigma_m"] = -0.01
    with pytest.raises(WorldError, match=r"path\.variability\.lateral_sigma_m: must be >= 0"):
        parse_world(d, "arena.yaml")
    d = copy.deepcopy(_doc())
    d["path"]["variability"]["jitter"] = 1
    with pytest.raises(WorldError, match=r"path\.variability\.jitter: unknown key"):
        parse_world(d, "arena.yaml")
    d = copy.deepcopy(_doc())
    d["path"]["variability"] = "sometimes"
    with pytest.raises(WorldError, match=r"path\.variability: expected a mapping"):
        parse_world(d, "arena.yaml")


def test_absent_keys_take_the_documented_defaults():
    d = copy.deepcopy(_doc())
    del d["path"]["variability"]
    assert parse_world(d, "arena.yaml").path.variability == builtin_world("arena").path.variability
    d["path"]["variability"] = {"goal_sigma_m": 0.05}
    v = parse_world(d, "arena.yaml").path.variability
    assert v.goal_sigma_m == 0.05
    assert v.lateral_sigma_m == builtin_world("arena").path.variability.lateral_sigma_m
