"""Reachability columns against a per-scan loop, and the floor as a true lower bound."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sentinel_slam.paper.analysis.reachability import reachability_columns
from sentinel_slam.params import GeometricParams
from sentinel_slam.types import Scan


def _scan(ranges, stamp_ns=0):
    r = np.asarray(ranges, dtype=np.float32)
    return Scan(ranges=r, angle_min=-math.pi, angle_increment=2 * math.pi / r.size,
                range_min=0.15, range_max=12.0, stamp_ns=stamp_ns)


def _r_geo(x, p):
    v = [b for b in x if math.isfinite(b) and 0.15 < b < 12.0]
    vv = len(v) / len(x)
    s = max(0.0, 1.0 - float(np.var(v)) / p.var_max) if len(v) >= 2 else 0.0
    return p.alpha * vv + (1 - p.alpha) * s, vv


def test_against_loop():
    rng = np.random.default_rng(0)
    p = GeometricParams()
    scans, fails = [], []
    for k in range(12):
        n = (360, 180, 362)[k % 3]  # three blocks; 362 does not split into equal sectors
        x = rng.uniform(0.3, 2.5, n)
        x[rng.random(n) < 0.05] = np.inf
        fail = np.zeros(n, bool)
        a = rng.integers(0, n // 2)
        fail[a:a + n // 4] = True
        scans.append(_scan(x, k))
        fails.append(fail)
    out = reachability_columns(scans, fails, p, sectors=4)
    for i, (sc, fail) in enumerate(zip(scans, fails, strict=True)):
        x = sc.ranges.astype(np.float64)
        lost = np.where(fail, np.inf, x)
        r_loss, v_o = _r_geo(lost, p)
        assert out["fail_share"][i] == pytest.approx(fail.mean())
        assert out["r_geo_loss"][i] == pytest.approx(r_loss, abs=1e-12)
        assert out["r_geo_floor"][i] == pytest.approx(p.alpha * v_o, abs=1e-12)
        b = np.linspace(0, x.size, 5).astype(int)
        sectors = [x[b[j]:b[j + 1]] for j in range(4)]
        assert out["r_geo_sector"][i] == pytest.approx(min(_r_geo(s, p)[0] for s in sectors))


def test_floor_bounds_every_corruption():
    """Whatever the failure beams return, R_geo stays at or above the floor."""
    rng = np.random.default_rng(1)
    p = GeometricParams()
    n = 400
    x = rng.uniform(0.3, 2.0, n)
    fail = np.zeros(n, bool)
    fail[100:200] = True
    floor = reachability_columns([_scan(x)], [fail], p)["r_geo_floor"][0]
    worst = 1.0
    for trial in range(300):
        y = x.copy()
        k = int(fail.sum())
        mode = trial % 3
        if mode == 0:
            y[fail] = np.inf
        elif mode == 1:
            y[fail] = rng.uniform(0.16, 11.9, k)
        else:
            lose = rng.random(k) < rng.random()
            vals = np.where(rng.random(k) < 0.5, 11.9, 0.16)
            y[fail] = np.where(lose, np.inf, vals)
        r, _ = _r_geo(y, p)
        assert r >= floor - 1e-12
        worst = min(worst, r)
    # ... and the floor is nearly attained by far wrong ranges (s driven to 0).
    assert worst - floor < 0.08


def test_empty_and_mismatched_rows_are_nan():
    p = GeometricParams()
    assert reachability_columns([], [], p)["fail_share"].size == 0
    out = reachability_columns([_scan([1.0, 2.0, 3.0])], [np.zeros(2, bool)], p)
    assert np.isnan(out["fail_share"][0])
