"""Trial-to-trial variability of the drive: spread as configured, deterministic, paired across
conditions, clearance kept, tiles still visited, and `off` is the committed behaviour."""

from __future__ import annotations

import copy
import json
import math
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml

from sentinel_slam.errors import WorldError
from sentinel_slam.paper.experiment import tilemap_of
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

# Reference *values* of runs made by the simulator as committed before path variability existed
# (a84216f^; recorded on x86-64 with numpy 2.4, where the current simulator with `variability:
# off` gives byte-identical arrays). `variability: off` must reproduce them within float
# precision on any machine. If the simulator's output is changed on purpose, regenerate the file
# with `python tests/sim/test_variability.py --write-reference`.
REFERENCE = Path(__file__).with_name("data") / "variability_off_reference.json"
_BEAMS = (0, 150, 300, 450, 600, 750, 900, 1050, 1200, 1350, 1500, 1650, 1799)
_SCANS = (0, 20, 40, 60, 79)
_TRACK_ROWS = (0, 1, 50, 100, 150, 200, 250, 300, 350, 399)
_TIMES_S = (0.0, 0.5, 1.0, 2.5, 5.0, 7.5, 10.0, 15.0, 20.0, 25.0, 30.0, 35.0, 39.99)


def _finite_or_none(a) -> list:
    return [float(x) if math.isfinite(x) else None for x in np.asarray(a, np.float64)]


def _run_reference(run) -> dict:
    """Values that pin a simulated run: exact integers (stamps, counts = the simulator's
    decisions) and floats sampled from every output array."""
    ranges = [s.ranges.astype(np.float64) for s in run.scans]
    tracks = {}
    for name, tr in (("ground_truth", run.ground_truth), ("odometry_filtered",
                     run.odometry_filtered), ("wheel_odometry", run.wheel_odometry)):
        rows = [k for k in _TRACK_ROWS if k < len(tr.x)]
        tracks[name] = {"stamp_ns": [int(tr.stamp_ns[k]) for k in rows],
                        **{f: _finite_or_none(getattr(tr, f)[rows])
                           for f in ("x", "y", "yaw", "v", "w")}}
    valid = [f.image > 0 for f in run.depth_frames]
    return {
        "scan_stamp_ns": [int(s.stamp_ns) for s in run.scans],
        "scan_finite": [int(np.isfinite(r).sum()) for r in ranges],
        "scan_finite_sum_m": [float(r[np.isfinite(r)].sum()) for r in ranges],
        "scan_samples_m": [_finite_or_none(ranges[k][list(_BEAMS)]) for k in _SCANS],
        "depth_valid": [int(v.sum()) for v in valid],
        "depth_valid_mean_mm": [float(f.image[v].mean()) if v.any() else None
                                for f, v in zip(run.depth_frames, valid, strict=True)],
        "tracks": tracks,
        "imu_wz": _finite_or_none(run.imu.wz[[k for k in _TRACK_ROWS if k < len(run.imu.wz)]]),
        "imu_wz_sum": float(run.imu.wz.sum()),
    }


def _traj_reference(tr) -> list:
    return [_finite_or_none(a) for a in tr.sample(np.array(_TIMES_S))]


def _references(arena) -> dict:
    # recorded with the 424x240 depth preset (the arena's default then)
    off = builtin_world("arena", "glass").with_duration(8.0).with_variability(None) \
        .with_sensors(depth_preset="d435i_424x240")
    rounded = replace(arena.path, stop_at_waypoints=False, turn_radius_m=0.15, dwell_s=0.0)
    return {
        "run": _run_reference(simulate_run(off, 1, 2)),
        "stop_path": _traj_reference(build_trajectory(arena.path, 60.0)),
        "rounded_path": _traj_reference(build_trajectory(rounded, 40.0)),
    }


# float32 ranges: a last-ulp difference in a transcendental function moves a range by one
# float32 ulp (relative 6e-8); 1e-6 relative leaves margin for sums over 1800 beams. float64
# trajectories and IMU: 1e-9 relative / 1e-12 absolute. Depth is whole millimetres: a last-ulp
# difference may flip the rounding of an isolated pixel, hence 0.01 mm on a frame's mean.
_RTOL_F32, _RTOL_F64, _ATOL_F64, _ATOL_MM = 1e-6, 1e-9, 1e-12, 0.01


def _close(got, want, rtol: float, atol: float, where: str) -> None:
    if isinstance(want, dict):
        assert set(got) == set(want), where
        for k in want:
            _close(got[k], want[k], rtol, atol, f"{where}.{k}")
    elif isinstance(want, list):
        assert len(got) == len(want), where
        for i, (g, w) in enumerate(zip(got, want, strict=True)):
            _close(g, w, rtol, atol, f"{where}[{i}]")
    elif want is None or isinstance(want, int):
        assert got == want, (where, got, want)  # exact: stamps, counts, no-return beams
    else:
        assert got is not None, where
        assert math.isclose(got, want, rel_tol=rtol, abs_tol=atol), (where, got, want)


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

def test_variability_off_reproduces_the_committed_simulator(arena):
    want = json.loads(REFERENCE.read_text(encoding="utf-8"))
    got = _references(arena)
    run_got, run_want = got["run"], want["run"]
    for key in ("scan_stamp_ns", "scan_finite", "depth_valid"):
        _close(run_got[key], run_want[key], 0.0, 0.0, key)
    for key in ("scan_finite_sum_m", "scan_samples_m"):
        _close(run_got[key], run_want[key], _RTOL_F32, 0.0, key)
    _close(run_got["depth_valid_mean_mm"], run_want["depth_valid_mean_mm"], 0.0, _ATOL_MM,
           "depth_valid_mean_mm")
    for key in ("tracks", "imu_wz", "imu_wz_sum"):
        _close(run_got[key], run_want[key], _RTOL_F64, _ATOL_F64, key)
    for key in ("stop_path", "rounded_path"):
        _close(got[key], want[key], _RTOL_F64, _ATOL_F64, key)
    # ... and the default arena does not (the trials now differ in the path driven).
    on = _run_reference(simulate_run(builtin_world("arena", "glass").with_duration(8.0), 1, 2))
    gt_on, gt_off = on["tracks"]["ground_truth"], want["run"]["tracks"]["ground_truth"]
    assert max(abs(a - b) for a, b in zip(gt_on["y"][1:], gt_off["y"][1:], strict=True)) > 0.01


def test_reference_comparison_can_fail():
    # The tolerance check is not vacuous: a millimetre off, a count off, a None are all caught.
    with pytest.raises(AssertionError):
        _close([1.0], [1.001], _RTOL_F32, 0.0, "x")
    with pytest.raises(AssertionError):
        _close([1755], [1754], 0.0, 0.0, "n")
    with pytest.raises(AssertionError):
        _close([None], [1.0], _RTOL_F32, 0.0, "inf")
    _close([1.0 + 1e-8], [1.0], _RTOL_F32, 0.0, "ulp")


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


if __name__ == "__main__" and "--write-reference" in sys.argv:
    REFERENCE.parent.mkdir(exist_ok=True)
    REFERENCE.write_text(json.dumps(_references(builtin_world("arena")), indent=1) + "\n",
                         encoding="utf-8")
    print(f"wrote {REFERENCE}")
