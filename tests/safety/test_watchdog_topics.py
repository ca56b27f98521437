"""Watchdog ticks are decided by the scan stamps and the tick schedule only: the same scans with
and without /tf, /odom and unknown topics interleaved (at the scans' stamps, just before, just
after, and inside the gaps at and between tick times) give the same verdicts bit for bit, on the
bag path, the batch path and the in-memory path."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from real_recordings import real_data_dir
from sentinel_slam.apps.scoring import score_bag
from sentinel_slam.core import Engine
from sentinel_slam.params import get_profile
from sentinel_slam.types import VerdictKind

from .conftest import EXTRA_TOPICS, PERIOD_NS, START_NS, make_scans, write_scans_bag

MS = 1_000_000
TIMEOUT_NS = 1_000_000_000  # paper profile's timeout_s
REAL = real_data_dir()

# Gaps (in scan indices) chosen to hit every tie: a scan exactly at last + timeout (prevents the
# tick), a scan exactly at a later tick's time, an ordinary dropout and a long one.
GAPS = ((10, 19), (30, 42), (55, 58), (70, 110))
N = 130


def _stamps() -> list[int]:
    stamps, i = [], 0
    while i < N:
        stamps.append(START_NS + i * PERIOD_NS)
        for a, b in GAPS:
            if i + 1 == a:
                i = b - 1
        i += 1
    return stamps


def _extras(bag_times: list[int]) -> list[tuple[str, int]]:
    """Unrelated messages at equal, earlier and later stamps around every scan, plus inside
    every gap at each tick's time and between ticks."""
    out = []
    for k, t in enumerate(bag_times):
        topic = EXTRA_TOPICS[k % len(EXTRA_TOPICS)]
        for dt in (0, -1, -MS, -40 * MS, 1, MS, 30 * MS):
            out.append((topic, t + dt))
        if k + 1 < len(bag_times) and bag_times[k + 1] - t > TIMEOUT_NS:
            t_tick = t + TIMEOUT_NS
            while t_tick <= bag_times[k + 1]:
                for dt in (0, -1, 1, PERIOD_NS // 2):
                    out.append(("/tf", t_tick + dt))
                t_tick += PERIOD_NS
    first = bag_times[0]
    return [(topic, t) for topic, t in out if t >= first]


def _key(v) -> tuple:
    return (v.stamp_ns, v.kind, v.gate, v.reason, v.r_geo, v.r_cross, v.r, v.validity,
            v.variance, None if v.adapted is None else np.asarray(v.adapted).tobytes())


def _score(bag: Path) -> list[tuple]:
    got: list = []
    score_bag(bag, None, get_profile("paper"), csv_path=bag.with_suffix(".csv"),
              on_verdict=got.append)
    return [_key(v) for v in got]


def _in_memory(scans, extras_stamps=(), end_ns=None) -> list[tuple]:
    """A second code path: the engine fed directly, other messages pacing it in time order."""
    eng = Engine(get_profile("paper"))
    events = [(int(s.stamp_ns), 1, s) for s in scans] + [(t, 0, None) for t in extras_stamps]
    out: list = []
    for t, _order, scan in sorted(events, key=lambda e: (e[0], e[1])):
        out.extend(eng.feed_scan(scan) if scan is not None else eng.pace(t))
    out.extend(eng.finish(end_ns))
    return [_key(v) for v in out]


@pytest.mark.parametrize("jitter", [False, True], ids=["bag_time_is_stamp", "latency_jitter"])
@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_unrelated_topics_do_not_change_the_verdicts(tmp_path, storage, jitter):
    scans = make_scans(_stamps())
    rng = np.random.default_rng(3)
    # A driver clock offset from the recorder's, with a latency that varies scan to scan.
    latency = (5 * MS + rng.integers(0, 40 * MS, len(scans))).tolist() if jitter else None
    bag_times = [int(s.stamp_ns) + (latency[i] if latency else 0) for i, s in enumerate(scans)]
    extras = _extras(bag_times)
    plain = _score(write_scans_bag(tmp_path / "plain", scans, storage, latency_ns=latency))
    mixed = _score(write_scans_bag(tmp_path / "mixed", scans, storage, extras, latency))
    n_ticks = sum(k[1] is VerdictKind.WATCHDOG for k in plain)
    assert n_ticks > 20  # the gaps do tick
    assert len(mixed) == len(plain)
    assert mixed == plain
    if not jitter:
        # The in-memory path agrees, with the extras pacing it or not.
        end = max(t for _, t in extras)
        assert _in_memory(scans, end_ns=end) == plain
        assert _in_memory(scans, [t for _, t in extras], end_ns=end) == plain


def test_a_scan_exactly_at_a_tick_prevents_it_whatever_came_first(tmp_path):
    # last scan at L, next exactly at L + timeout: no tick; a /tf at that same time, written
    # first, must not produce one either.
    stamps = [START_NS + i * PERIOD_NS for i in range(5)]
    stamps.append(stamps[-1] + TIMEOUT_NS)
    stamps.append(stamps[-1] + PERIOD_NS)
    scans = make_scans(stamps)
    got = _score(write_scans_bag(tmp_path / "b", scans, "mcap", [("/tf", stamps[5])]))
    assert [k[1] for k in got].count(VerdictKind.WATCHDOG) == 0
    assert got == _score(write_scans_bag(tmp_path / "p", scans, "mcap"))


def test_batch_path_agrees(tmp_path):
    pytest.importorskip("distributed")
    from sentinel_slam.apps.fleet.run import run_batch

    scans = make_scans(_stamps())
    bag_times = [int(s.stamp_ns) for s in scans]
    fleet = tmp_path / "fleet"
    fleet.mkdir()
    write_scans_bag(fleet / "plain", scans, "mcap")
    write_scans_bag(fleet / "mixed", scans, "mcap", _extras(bag_times))
    run_batch([str(fleet)], tmp_path / "out", get_profile("paper"), workers=1, progress=False,
              adapted=False, figures=False)

    def rows(name: str) -> list[dict]:
        with open(tmp_path / "out" / "bags" / name / "scans.csv", newline="") as fh:
            return list(csv.DictReader(fh))

    plain, mixed = rows("plain"), rows("mixed")
    assert sum(r["reason"] == "timeout" for r in plain) > 20
    assert mixed == plain


@pytest.mark.skipif(not (REAL / "aces3" / "aces3.mcap").is_file(),
                    reason="real recordings not present beside the repository")
def test_real_recording_with_tf_scores_as_its_scans_alone():
    # The ACES bag carries /tf at every scan's stamp: scored from the bag it must give what
    # the scans alone give through the engine directly.
    from sentinel_slam.ros.bag import BagReader
    from sentinel_slam.ros.messages import msg_to_scan

    bag = REAL / "aces3" / "aces3.mcap"
    scans, end = [], None
    with BagReader(bag) as r:
        conns = r.connections_for(["/scan"])
        for raw in r.messages(conns):
            scans.append(msg_to_scan(r.deserialize(raw)))
        end = r.end_ns
        offset = raw.timestamp_ns - scans[-1].stamp_ns
    got: list = []
    score_bag(bag, None, get_profile("paper"), on_verdict=got.append)
    ref = _in_memory(scans, end_ns=end - offset)
    assert [_key(v) for v in got] == ref
