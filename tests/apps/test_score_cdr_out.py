"""The hand-written CDR encoders give rosbags' bytes: random messages (every alignment of the
strings, empty and long arrays, non-finite floats, multi-byte UTF-8) and every message a
scoring run writes."""

from __future__ import annotations

import numpy as np
import pytest

from sentinel_slam.apps.scoring import score_bag
from sentinel_slam.params import DEFAULT_PROFILE, get_profile
from sentinel_slam.ros.beams import beams_msg
from sentinel_slam.ros.cdr_out import serialize_fast
from sentinel_slam.ros.messages import (
    TYPESTORE,
    adapted_scan_msg,
    diagnostics_msg,
    float32_msg,
    header_msg,
    serialize,
)

from .conftest import make_bag

T = TYPESTORE.types
WORDS = ["", "a", "ab", "abc", "abcd", "laser", "café", "∂x/∂t", "x" * 37]


def _scan(rng: np.random.Generator):
    n = int(rng.choice([0, 1, 2, 3, 5, 360, 1800]))
    ranges = rng.normal(3, 1, n).astype(np.float32)
    if n:
        ranges[rng.random(n) < 0.1] = np.inf
        ranges[rng.random(n) < 0.1] = np.nan
    k = int(rng.choice([0, n]))
    return T["sensor_msgs/msg/LaserScan"](
        header=header_msg(int(rng.integers(0, 2**31 * 10**9)), str(rng.choice(WORDS))),
        angle_min=float(rng.normal()), angle_max=float(rng.normal()),
        angle_increment=float(rng.normal() * 1e-3), time_increment=float(rng.random() * 1e-5),
        scan_time=0.1, range_min=0.15, range_max=float(rng.choice([12.0, np.inf])),
        ranges=ranges, intensities=rng.random(k).astype(np.float32))


def _diagnostics(rng: np.random.Generator):
    kv, st = T["diagnostic_msgs/msg/KeyValue"], T["diagnostic_msgs/msg/DiagnosticStatus"]
    status = [st(level=int(rng.integers(0, 4)), name=str(rng.choice(WORDS)),
                 message=str(rng.choice(WORDS)), hardware_id=str(rng.choice(WORDS)),
                 values=[kv(key=str(rng.choice(WORDS)), value=str(rng.choice(WORDS)))
                         for _ in range(int(rng.integers(0, 5)))])
              for _ in range(int(rng.integers(0, 4)))]
    return T["diagnostic_msgs/msg/DiagnosticArray"](
        header=header_msg(int(rng.integers(0, 2**31 * 10**9)), str(rng.choice(WORDS))),
        status=status)


@pytest.mark.parametrize("seed", range(40))
def test_random_messages_encode_as_rosbags_does(seed):
    rng = np.random.default_rng(seed)
    for msg in (_scan(rng), _diagnostics(rng)):
        assert serialize_fast(msg) == serialize(msg)


def test_other_types_go_through_rosbags():
    msg = float32_msg(0.25)
    assert serialize_fast(msg) == serialize(msg)


def test_every_message_of_a_scoring_run(tmp_path):
    bag = make_bag(tmp_path / "in", "mcap", n_scans=30, gap=(12, 1.5))
    verdicts = []
    score_bag(bag.path, None, csv_path=tmp_path / "s.csv", on_verdict=verdicts.append)
    params = get_profile(DEFAULT_PROFILE)
    msgs = [m for v in verdicts for m in (adapted_scan_msg(v), beams_msg(v, params),
                                          diagnostics_msg(v, extra=(("profile", "p"),)))
            if m is not None]
    assert len(msgs) > 60
    for msg in msgs:
        assert serialize_fast(msg) == serialize(msg)
