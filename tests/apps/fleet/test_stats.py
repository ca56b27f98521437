"""Per-bag statistics from a per-scan CSV, against a plain-loop reference."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sentinel_slam.apps.fleet.stats import bag_stats_from_csv, stretches
from sentinel_slam.errors import InputError

from .conftest import csv_rows, write_csv


def naive_stretches(stamps, r, gates):
    out, cur = [], None
    for t, ri, g in zip(stamps, r, gates, strict=True):
        if g != "pass":
            if cur is None:
                cur = {"start": t, "end": t, "n": 0, "min_r": math.inf}
            cur["end"] = t
            cur["n"] += 1
            cur["min_r"] = min(cur["min_r"], ri)
        elif cur is not None:
            out.append(cur)
            cur = None
    if cur is not None:
        out.append(cur)
    return out


@pytest.mark.parametrize("seed", range(5))
def test_stretches_match_a_plain_loop(seed):
    rng = np.random.default_rng(seed)
    n = 300
    # Sticky random gate sequence so there are runs of several lengths.
    gates, g = [], "pass"
    for _ in range(n):
        if rng.random() < 0.15:
            g = str(rng.choice(["pass", "degraded", "reject"]))
        gates.append(g)
    stamps = 100.0 + 0.1 * np.arange(n)
    r = rng.random(n)
    got = stretches(stamps, r, np.asarray(gates) != "pass")
    ref = naive_stretches(stamps.tolist(), r.tolist(), gates)
    key = lambda s: s["start"]  # noqa: E731
    assert sorted(({k: s[k] for k in ("start", "end", "n", "min_r")} for s in got), key=key) \
        == sorted(ref, key=key)
    durations = [s["duration_s"] for s in got]
    assert durations == sorted(durations, reverse=True)


def test_stats_of_a_known_sequence(tmp_path):
    gates = ["pass"] * 4 + ["degraded", "reject", "reject"] + ["pass"] * 2 + ["degraded"]
    r = [0.9, 0.9, 0.8, 0.95, 0.5, 0.0, 0.0, 0.9, 0.9, 0.4]
    reasons = [""] * 5 + ["timeout", "timeout"] + [""] * 3
    s = bag_stats_from_csv(write_csv(tmp_path / "a.csv", csv_rows(gates, r, reasons)))
    assert s["verdicts"] == 10
    assert s["timeouts"] == 2
    assert s["scans"] == 8
    # Shares are of the 8 scans; the two watchdog ticks (both in REJECT) are counted apart.
    assert s["counts"] == {"pass": 6, "degraded": 2, "reject": 0}
    assert s["timeout_counts"] == {"pass": 0, "degraded": 0, "reject": 2}
    assert s["states"] == pytest.approx({"pass": 0.75, "degraded": 0.25, "reject": 0.0})
    assert s["unreliability"] == pytest.approx(0.25)
    scan_r = [x for x, why in zip(r, reasons, strict=True) if why != "timeout"]
    assert s["r_mean"] == pytest.approx(np.mean(scan_r))
    assert s["r_min"] == pytest.approx(0.4)
    assert s["n_stretches"] == 2
    worst = s["worst_stretches"][0]
    assert worst["start"] == pytest.approx(100.4)
    assert worst["end"] == pytest.approx(100.6)
    assert worst["n"] == 3
    assert worst["min_r"] == 0.0
    assert s["reasons"] == {"timeout": 2}


def test_empty_csv(tmp_path):
    s = bag_stats_from_csv(write_csv(tmp_path / "e.csv", []))
    assert s["verdicts"] == 0
    assert s["unreliability"] == 0.0
    assert math.isnan(s["r_mean"])
    assert s["worst_stretches"] == []


def test_bad_csv_is_an_input_error(tmp_path):
    p = tmp_path / "x.csv"
    p.write_text("a,b\n1,2\n")
    with pytest.raises(InputError, match="missing stamp"):
        bag_stats_from_csv(p)
    write_csv(p, csv_rows(["maybe"], [0.5]))
    with pytest.raises(InputError, match="unknown gate state"):
        bag_stats_from_csv(p)
