"""Localizability detector: a plain-loop reference of the whole method, geometric behaviour
(corridor, round room, box, end wall, rotation), the plugin interface and its parameters."""

from __future__ import annotations

import math
from statistics import NormalDist

import numpy as np
import pytest

from sentinel_slam.core.detectors import REGISTRY, ScanContext, build_detectors, detector_columns
from sentinel_slam.core.detectors.localizability import (
    REASON_FEW,
    Localizability,
    block_beams,
    localizability,
)
from sentinel_slam.core.map_consistency import cast_rays
from sentinel_slam.errors import ParameterError
from sentinel_slam.params import Params
from sentinel_slam.types import Scan

from .conftest import room_scan, valid_of


@pytest.fixture(params=["numba", "numpy"])
def backend(request):
    """The compiled loops and the numpy path, each against the same reference."""
    import importlib.util

    from sentinel_slam.core import kernels

    if request.param == "numba" and importlib.util.find_spec("numba") is None:
        pytest.skip("numba is not installed: only the numpy path exists here")
    with kernels.use(request.param):
        yield request.param

KW = {"range_sigma_m": 0.01, "range_sigma_rel": 0.01, "tolerance_m": 0.05,
      "normal_span_m": 0.2, "min_normal_points": 4, "n_sigma": 3.0, "false_alarm": 0.01}
N = 1800
CORRIDOR = np.array([[-40.0, 1.0, 40.0, 1.0], [40.0, -1.0, -40.0, -1.0]])
BOX = np.array([[0.0, 0.0, 4.0, 0.0], [4.0, 0.0, 4.0, 3.0], [4.0, 3.0, 0.0, 3.0],
                [0.0, 3.0, 0.0, 0.0]])


def circle(radius_m=3.0, n=120):
    a = 2 * math.pi * np.arange(n + 1) / n
    x, y = radius_m * np.cos(a), radius_m * np.sin(a)
    return np.stack((x[:-1], y[:-1], x[1:], y[1:]), axis=1)


def noisy_scan(segments, x, y, yaw=0.0, seed=0, n=N):
    """A scan from (x, y, yaw) with the A2's range noise, max(1 cm, 0.5 % r)."""
    scan, t = room_scan(x, y, yaw, n=n, segments=segments)
    rng = np.random.default_rng(seed)
    r = t + rng.standard_normal(n) * np.maximum(0.01, 0.005 * np.where(np.isfinite(t), t, 0))
    r = np.where(np.isfinite(r) & (t <= 12.0), r, np.inf).astype(np.float32)
    return Scan(ranges=r, angle_min=scan.angle_min, angle_increment=scan.angle_increment,
                range_min=0.05, range_max=12.0, stamp_ns=0)


def run(scan, **over):
    kw = {**KW, **over}
    return localizability(scan.ranges, valid_of(scan), scan.angle_min, scan.angle_increment,
                          **kw)


# ----------------------------------------------------------------------------- reference


def reference(ranges, valid, angle_min, inc, *, range_sigma_m, range_sigma_rel, tolerance_m,
              normal_span_m, min_normal_points, n_sigma, false_alarm):
    """The method written as plain loops: returns (score, loc_x, loc_y, loc_yaw, dir_deg)."""
    n = len(ranges)
    pts = [(float(ranges[i]) * math.cos(angle_min + i * inc),
            float(ranges[i]) * math.sin(angle_min + i * inc)) if valid[i] else None
           for i in range(n)]
    rs = [float(ranges[i]) for i in range(n) if valid[i]]
    mean_r = sum(rs) / len(rs)
    sigma = max(range_sigma_m, range_sigma_rel * mean_r)
    b = max(min_normal_points,
            min(math.ceil(max(normal_span_m, 8 * sigma) / (mean_r * abs(inc))), max(n // 3, 1)))
    patches = []  # (m, cx, cy, nx, ny, sig_r, sig_n)
    for start in range(0, n, b):
        block = [p for p in pts[start:start + b] if p is not None]
        m = len(block)
        if m < min_normal_points:
            continue
        cx = sum(p[0] for p in block) / m
        cy = sum(p[1] for p in block) / m
        sxx = sum((p[0] - cx) ** 2 for p in block) / m
        syy = sum((p[1] - cy) ** 2 for p in block) / m
        sxy = sum((p[0] - cx) * (p[1] - cy) for p in block) / m
        w, v = np.linalg.eigh(np.array([[sxx, sxy], [sxy, syy]]))
        sig_r = max(range_sigma_m, range_sigma_rel * math.hypot(cx, cy))
        if w[0] > (n_sigma * sig_r) ** 2 or w[1] < 4 * sig_r ** 2:
            continue
        nx, ny = float(v[0, 0]), float(v[1, 0])
        sig_n = sig_r / (math.sqrt(m * w[1]) * (1 - sig_r ** 2 / w[1]))
        patches.append((m, cx, cy, nx, ny, sig_r, sig_n))
    if len(patches) < 3:
        return 0.0, 0.0, 0.0, 0.0, math.nan
    lever = math.sqrt(sum(p[0] * (p[1] ** 2 + p[2] ** 2) for p in patches)
                      / sum(p[0] for p in patches))
    h = np.zeros((3, 3))
    rows = []
    for m, cx, cy, nx, ny, sig_r, sig_n in patches:
        j = np.array([nx, ny, (cx * ny - cy * nx) / lever])
        jp = np.array([-ny, nx, (cx * nx + cy * ny) / lever])
        wgt = m / (2 * sig_r ** 2)
        h += wgt * np.outer(j, j)
        rows.append((j, jp, wgt, sig_n))
    _, vecs = np.linalg.eigh(h)
    t = 0.5 * math.atan2(2 * h[0, 1], h[0, 0] - h[1, 1])
    dirs = [vecs[:, 0], vecs[:, 1], vecs[:, 2],
            np.array([math.cos(t), math.sin(t), 0.0]), np.array([-math.sin(t), math.cos(t), 0.0]),
            np.array([1.0, 0, 0]), np.array([0, 1.0, 0]), np.array([0, 0, 1.0])]
    z = NormalDist().inv_cdf(1 - false_alarm / (2 * len(patches)))
    strengths = []
    for d in dirs:
        lam = 0.0
        for j, jp, wgt, sig_n in rows:
            a, ap = float(j @ d), float(jp @ d)
            if z * sig_n < math.pi / 2 and abs(a) > math.tan(z * sig_n) * abs(ap):
                lam += wgt * a * a
        strengths.append(min(1.0, tolerance_m * math.sqrt(lam)))
    k = min(range(len(dirs)), key=lambda i: strengths[i])
    deg = math.nan
    if strengths[k] < 1 and dirs[k][2] ** 2 <= 0.5:
        deg = (math.degrees(math.atan2(dirs[k][1], dirs[k][0])) + 90) % 180 - 90
    return strengths[k], strengths[5], strengths[6], strengths[7], deg


@pytest.mark.parametrize(("segments", "pose"), [
    (CORRIDOR, (0.0, 0.2, 0.0)), (CORRIDOR, (3.0, -0.4, 0.6)), (BOX, (1.0, 1.2, 0.3)),
    (circle(), (0.5, -0.3, 0.0)), (circle(2.0, 60), (0.0, 0.0, 1.0)),
])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_matches_plain_loop_reference(segments, pose, seed, backend):
    scan = noisy_scan(segments, *pose, seed=seed)
    fast = run(scan)
    ref = reference(scan.ranges, valid_of(scan), scan.angle_min, scan.angle_increment, **KW)
    got = (fast.score, fast.loc_x, fast.loc_y, fast.loc_yaw)
    np.testing.assert_allclose(got, ref[:4], rtol=1e-6, atol=1e-9)
    if math.isnan(ref[4]):
        assert math.isnan(fast.degenerate_dir_deg)
    else:
        # the weak eigenvector of a nearly singular matrix: prefix sums vs centred sums
        # differ in the last digits, the direction to ~1e-5 deg
        assert abs(((fast.degenerate_dir_deg - ref[4]) + 90) % 180 - 90) < 1e-3


def test_reference_on_a_sparse_half_plane_scan(backend):
    # 180 beams over the front half-plane at 1 deg, as the SICK recordings
    n = 181
    inc = math.radians(1.0)
    angle_min = -math.pi / 2
    th = angle_min + np.arange(n) * inc
    local = BOX - np.array([1.0, 1.2, 1.0, 1.2])
    t, _ = cast_rays(np.cos(th), np.sin(th), local)
    r = (t + np.random.default_rng(3).normal(0, 0.01, n)).astype(np.float32)
    valid = np.isfinite(r)
    fast = localizability(r, valid, angle_min, inc, **KW)
    ref = reference(r, valid, angle_min, inc, **KW)
    np.testing.assert_allclose((fast.score, fast.loc_x, fast.loc_y, fast.loc_yaw), ref[:4],
                               rtol=1e-6, atol=1e-9)


# ----------------------------------------------------------------------------- behaviour


@pytest.mark.parametrize("yaw", [0.0, 0.5, -1.2, 2.0])
def test_corridor_is_degenerate_along_its_axis(yaw, backend):
    flags, errs = [], []
    for seed in range(20):
        res = run(noisy_scan(CORRIDOR, 0.0, 0.3, yaw, seed=seed))
        flags.append(res.degenerate)
        # the corridor's axis is at -yaw in the scan frame
        errs.append(abs(((res.degenerate_dir_deg + math.degrees(yaw)) + 90) % 180 - 90))
    assert all(flags)
    assert max(errs) < 10.0


def test_corridor_constrains_across_and_in_heading():
    res = run(noisy_scan(CORRIDOR, 0.0, 0.3, 0.0))
    assert res.loc_x < 0.2           # along the axis: nothing
    assert res.loc_y == 1.0
    assert res.loc_yaw == 1.0
    assert not res.yaw_weak


def test_end_wall_in_range_fixes_the_axis():
    segs = np.vstack((CORRIDOR, [[5.0, -1.0, 5.0, 1.0]]))
    for seed in range(10):
        res = run(noisy_scan(segs, 0.0, 0.3, 0.0, seed=seed))
        assert res.score == 1.0
        assert math.isnan(res.degenerate_dir_deg)


def test_round_room_is_degenerate_in_heading(backend):
    for pose in [(0.0, 0.0), (0.8, -0.5), (-1.0, 1.0)]:
        res = run(noisy_scan(circle(), *pose, seed=4))
        assert res.degenerate
        assert res.yaw_weak
        assert math.isnan(res.degenerate_dir_deg)
    # At the centre even the heading alone is free; off centre the free motion is the turn
    # about the room's centre (heading and position together), while the heading with the
    # position held is fixed.
    assert run(noisy_scan(circle(), 0.0, 0.0, seed=4)).loc_yaw < 0.5
    assert run(noisy_scan(circle(), 1.0, 1.0, seed=4)).loc_yaw == 1.0


def test_box_room_constrains_everything(backend):
    for seed in range(20):
        res = run(noisy_scan(BOX, 1.3, 1.7, 0.4 * seed, seed=seed))
        assert res.score == 1.0
        assert (res.loc_x, res.loc_y, res.loc_yaw) == (1.0, 1.0, 1.0)


def test_tolerance_is_what_decides():
    # the same scan is degenerate at a tolerance far below what its information gives
    scan = noisy_scan(BOX, 1.3, 1.7, 0.2)
    assert run(scan).score == 1.0
    tight = run(scan, tolerance_m=1e-5)
    assert tight.score < 1.0


def test_noisier_sensor_needs_more_evidence():
    # Zero-noise box scan scored with a ten times noisier datasheet: strengths drop.
    scan = noisy_scan(BOX, 1.3, 1.7, 0.2)
    a = run(scan, tolerance_m=0.002)
    b = run(scan, tolerance_m=0.002, range_sigma_m=0.1, range_sigma_rel=0.1)
    assert b.loc_x < a.loc_x or b.loc_x < 1.0


def test_empty_and_invalid_scans_score_zero(backend):
    r = np.full(N, np.inf, np.float32)
    res = localizability(r, np.zeros(N, bool), -math.pi, 2 * math.pi / N, **KW)
    assert res.score == 0.0
    assert res.n_normals == 0
    res = localizability(np.zeros(0, np.float32), np.zeros(0, bool), 0.0, 0.01, **KW)
    assert res.score == 0.0
    res = localizability(np.ones(10, np.float32), np.ones(10, bool), 0.0, 0.0, **KW)
    assert res.score == 0.0


def test_block_size_follows_range_and_noise():
    inc = 2 * math.pi / 1800
    assert block_beams(1.0, inc, 1800, 0.2, 4, 0.01, 0.01) == math.ceil(0.2 / inc)
    # far: eight sigmas of 1 % range noise are longer than the span
    assert block_beams(10.0, inc, 1800, 0.2, 4, 0.01, 0.01) == math.ceil(0.8 / (10 * inc))
    assert block_beams(5.0, math.radians(1), 180, 0.2, 4, 0.01, 0.01) == 5
    assert block_beams(100.0, math.radians(1), 180, 0.2, 4, 0.01, 0.0) == 4


# ----------------------------------------------------------------------------- plugin


def lp_params(**over):
    values = {"detection.localizability.enabled": True}
    values.update({f"detection.localizability.{k}": v for k, v in over.items()})
    return Params().with_values(values)


def test_registered_and_off_by_default():
    assert "localizability" in REGISTRY
    assert not any(isinstance(d, Localizability) for d in build_detectors(Params()))
    assert any(isinstance(d, Localizability) for d in build_detectors(lp_params()))
    cols = detector_columns(lp_params())
    i = cols.index("localizability")
    assert cols[i + 1:i + 5] == ["loc_x", "loc_y", "loc_yaw", "degenerate_dir_deg"]
    assert "localizability" not in detector_columns(Params())


def test_plugin_result_carries_values():
    det = Localizability(lp_params())
    assert det.masks is False
    scan = noisy_scan(CORRIDOR, 0.0, 0.3, 0.0)
    res = det.score(ScanContext(scan, valid_of(scan), (0.05, 12.0)))
    assert res.flags is None
    assert res.n_flagged == 0
    assert 0.0 <= res.score < 1.0
    assert set(res.values) == {"loc_x", "loc_y", "loc_yaw", "degenerate_dir_deg"}
    assert abs(res.values["degenerate_dir_deg"]) < 10
    assert res.reason == ""
    empty = Scan(np.full(N, np.inf, np.float32), -math.pi, 2 * math.pi / N, 0.05, 12.0, 0)
    res = det.score(ScanContext(empty, valid_of(empty), (0.05, 12.0)))
    assert res.score == 0.0
    assert res.reason == REASON_FEW


def test_plugin_uses_the_detection_noise_parameters():
    scan = noisy_scan(BOX, 1.3, 1.7, 0.2)
    ctx = ScanContext(scan, valid_of(scan), (0.05, 12.0))
    base = Localizability(lp_params(tolerance_m=0.001)).evaluate(ctx)
    noisy = Localizability(lp_params(tolerance_m=0.001).with_values(
        {"detection.range_sigma_m": 0.05})).evaluate(ctx)
    assert noisy.loc_x < base.loc_x


def test_degrade_needs_enabled():
    with pytest.raises(ParameterError, match=r"localizability\.degrade"):
        Params().with_values({"detection.localizability.degrade": True})
    assert lp_params(degrade=True).detection.localizability.degrade


@pytest.mark.parametrize(("key", "value"), [("tolerance_m", 0.0), ("false_alarm", 1.0),
                                            ("min_normal_points", 2), ("normal_span_m", -1.0)])
def test_out_of_range_parameters_are_rejected(key, value):
    with pytest.raises(ParameterError, match=key):
        lp_params(**{key: value})


def test_backends_agree_on_float64_ranges():
    import importlib.util

    from sentinel_slam.core import kernels

    if importlib.util.find_spec("numba") is None:
        pytest.skip("numba is not installed: only the numpy path exists here")
    scan = noisy_scan(BOX, 1.1, 0.9, 0.7, seed=5)
    r64 = scan.ranges.astype(np.float64)

    def evaluate():
        res = localizability(r64, valid_of(scan), scan.angle_min, scan.angle_increment, **KW)
        return res.score, res.loc_x, res.loc_y, res.loc_yaw, res.n_normals

    fast, slow = kernels.on_both(evaluate)
    np.testing.assert_allclose(fast, slow, rtol=1e-9)
