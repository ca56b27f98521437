"""The experiment report's localizability section: per-scan columns, summary, lines."""

from __future__ import annotations

import math

import numpy as np

from sentinel_slam.paper.analysis.localizability import report_lines, run_columns, summarise
from sentinel_slam.params import Params
from sentinel_slam.types import Scan


def _corridor_scan(n=1800):
    inc = 2 * math.pi / (n - 1)
    a = -math.pi + np.arange(n) * inc
    with np.errstate(divide="ignore"):
        r = np.where(np.sin(a) > 0, 1.0 / np.sin(a), -1.0 / np.sin(a))
    r = r + np.random.default_rng(0).normal(0, 0.01, n)
    r = np.where(np.abs(r) < 12.0, r, np.inf).astype(np.float32)
    return Scan(r, -math.pi, inc, 0.05, 12.0, 0)


def _box_scan(n=1800):
    inc = 2 * math.pi / (n - 1)
    a = -math.pi + np.arange(n) * inc
    c, s = np.cos(a), np.sin(a)
    with np.errstate(divide="ignore"):
        tx = np.where(c > 0, 2.0 / c, 1.5 / -c)
        ty = np.where(s > 0, 1.0 / s, 1.2 / -s)
    r = np.minimum(tx, ty) + np.random.default_rng(1).normal(0, 0.01, n)
    return Scan(r.astype(np.float32), -math.pi, inc, 0.05, 12.0, 0)


def test_columns_summary_and_lines():
    params = Params()  # the paper profile: localizability off, still computed for the report
    cols = run_columns([_corridor_scan(), _box_scan()], params)
    assert cols["score"][0] < 1.0
    assert cols["score"][1] == 1.0
    assert not cols["yaw_weak"].any()
    doc = summarise([("clean", cols, np.array([0.9, 0.8])),
                     ("glass", {"score": np.array([1.0]), "yaw_weak": np.array([False])},
                      np.array([0.3]))], params.detection.localizability.tolerance_m)
    c = doc["conditions"]["clean"]
    assert c["scans"] == 2
    assert c["flagged"] == 0.5
    assert c["flagged_heading"] == 0.0
    assert abs(c["mean_r_geo"] - 0.85) < 1e-12
    assert doc["conditions"]["glass"]["flagged"] == 0.0
    lines = report_lines(doc)
    assert "## Localizability" in lines
    assert any(line.startswith("| clean | 2 | 0.850 |") and "50.0%" in line for line in lines)
    assert "5 cm" in " ".join(lines)


def test_nothing_without_runs():
    assert summarise([], 0.05) is None
    assert report_lines(None) == []
