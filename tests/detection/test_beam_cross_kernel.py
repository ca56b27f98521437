"""The per-beam cross-modal detector's compiled pass against its numpy path and a plain loop."""

from __future__ import annotations

import importlib.util
import math

import numpy as np
import pytest

from sentinel_slam.core import kernels
from sentinel_slam.core.cross_modal import Comparison
from sentinel_slam.core.detectors.base import ScanContext
from sentinel_slam.core.detectors.beam_cross import BeamCross, BeamCrossDetector
from sentinel_slam.core.map_consistency import LaserMotion
from sentinel_slam.params import BEAM_SUITE, Params
from sentinel_slam.types import Scan, Transform

needs_numba = pytest.mark.skipif(importlib.util.find_spec("numba") is None,
                                 reason="numba is not installed")


def disagree_loop(ranges, valid, r_cam, dz, thr, baseline, moved, a0, inc):
    """Plain loop: beams the camera contradicts, minus those within w beams of an edge."""
    n = len(ranges)
    out = [bool(valid[i]) and abs(float(ranges[i]) - r_cam[i]) * abs(dz[i]) >= thr
           for i in range(n)]
    zone = [False] * n
    for j in range(n - 1):
        a, b = float(ranges[j]), float(ranges[j + 1])
        if valid[j] and valid[j + 1] and abs(b - a) > thr:
            th = a0 + (j + 0.5) * inc
            base = abs(baseline[0] * math.sin(th) - baseline[1] * math.cos(th)) + moved
            w = math.ceil(base * (1 / min(a, b) - 1 / max(a, b)) / abs(inc)) + 1
            for i in range(max(j + 1 - w, 0), min(j + 1 + w, n)):
                zone[i] = True
    return np.array([o and not z for o, z in zip(out, zone, strict=True)])


def held_view(rng, n):
    th = np.arange(n) * (2 * math.pi / n)
    ranges = 3.0 + np.sin(3 * th) + rng.normal(0.0, 0.01, n)   # a smooth room
    ranges[rng.random(n) < 0.05] = np.inf
    ranges[200:260] = 0.6                                  # a near object: two edges
    valid = np.isfinite(ranges) & (ranges > 0.15)
    r_cam = np.where(rng.random(n) < 0.4, ranges + rng.normal(0, 0.4, n), np.nan)
    dz = rng.uniform(0.2, 1.0, n)
    return ranges, valid, r_cam, dz


@needs_numba
@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_compiled_pass_equals_numpy_and_the_loop(seed, dtype):
    rng = np.random.default_rng(seed)
    n = int(rng.choice([360, 720, 1800]))
    ranges, valid, r_cam, dz = held_view(rng, n)
    ranges = ranges.astype(dtype)
    inc = 2 * math.pi / n * (1 if seed % 2 else -1)
    baseline, moved = (rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1)), rng.uniform(0, 0.05)
    held = BeamCross(r_cam, dz, baseline, moved)
    slow = held.disagree(ranges, valid, 0.3, -math.pi, inc)
    with kernels.use("numba"):
        fast, n_dis, n_cmp = kernels.compiled().beam_disagree(
            ranges, valid, r_cam, dz, 0.3, baseline[0], baseline[1], moved, -math.pi, inc)
    np.testing.assert_array_equal(fast, slow)
    assert n_dis == np.count_nonzero(slow)
    assert n_cmp == np.count_nonzero(held.covered & valid)
    np.testing.assert_array_equal(
        fast, disagree_loop(ranges, valid, r_cam, dz, 0.3, baseline, moved, -math.pi, inc))
    assert 0 < n_dis < np.count_nonzero(valid)


@needs_numba
def test_detector_on_both_paths():
    """The detector's flags, score and counts through a held comparison and a turned laser."""
    params = Params().with_detectors(*BEAM_SUITE)
    n, inc = 720, 2 * math.pi / 720
    rng = np.random.default_rng(9)
    ranges = rng.uniform(0.5, 4.0, n).astype(np.float32)
    beams = np.arange(100, 400)
    comp = Comparison(beam=beams, row=beams * 0, col=beams * 0, z=ranges[beams] * 0.9,
                      d_cam=ranges[beams] * 0.9 + rng.normal(0, 0.3, beams.size),
                      agree=np.zeros(beams.size, bool))
    paired = Scan(ranges=ranges, angle_min=-math.pi, angle_increment=inc, range_min=0.15,
                  range_max=12.0, stamp_ns=0)
    later = Scan(ranges=np.roll(ranges, -3), angle_min=-math.pi, angle_increment=inc,
                 range_min=0.15, range_max=12.0, stamp_ns=100_000_000)

    def run():
        det = BeamCrossDetector(params)
        out = []
        for scan, yaw in ((paired, 0.0), (later, 3 * inc)):
            pose = LaserMotion(1.0, 1.0, yaw)
            ctx = ScanContext(scan=scan, valid=np.isfinite(scan.ranges), limits=(0.15, 12.0),
                              laser_in_map=pose, laser_in_odom=None, ref_map=None,
                              map_check=None)
            out.append(det.score(ctx))
            if scan is paired:
                det.on_comparison(comp, paired, Transform.identity())
        return out

    fast, slow = kernels.on_both(run)
    for f, s in zip(fast, slow, strict=True):
        assert f.reason == s.reason
        assert f.values == s.values
        assert f.score == s.score or (math.isnan(f.score) and math.isnan(s.score))
        if s.flags is None:
            assert f.flags is None
        else:
            np.testing.assert_array_equal(f.flags, s.flags)
    assert fast[1].values["n_cross_disagree"] > 0
