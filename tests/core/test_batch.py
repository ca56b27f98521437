"""score_batch gives the streaming LiDAR-only Engine's verdicts value for value."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sentinel_slam.core import Engine, score_batch
from sentinel_slam.errors import ConfigError, InputError, SentinelError
from sentinel_slam.params import DEFAULT_PROFILE, Params, get_profile
from sentinel_slam.types import VerdictKind

from .conftest import make_scan

MS = 1_000_000
FIELDS = ("stamp_ns", "r_geo", "r_cross", "r", "validity", "variance", "n_beams", "n_valid",
          "n_compare", "n_agree", "gate", "reason", "kind")


def _stream(seed, n_scans=300):
    """Scans of mixed quality and lengths, with dropouts and a few malformed ones."""
    rng = np.random.default_rng(seed)
    scans = []
    t = 0
    for i in range(n_scans):
        n = 1800 if i % 7 else 360
        r = (2.0 + 0.4 * np.sin(np.arange(n) * 0.01) + rng.normal(0, 0.05, n)).astype(np.float32)
        bad_frac = [0.0, 0.5, 0.8, 0.95][(i // 20) % 4]
        r[rng.random(n) < bad_frac] = np.inf
        r[rng.random(n) < 0.01] = np.nan
        kw = {}
        if i % 53 == 5:
            kw["angle_increment"] = 0.0
        if i % 61 == 7:
            r = np.zeros(0, np.float32)
        scans.append(make_scan(r, stamp_ns=t, range_min=0.15, scan_time=0.1, **kw))
        t += 100 * MS if rng.random() > 0.02 else int(rng.uniform(1.0, 3.0) * 1e9)
    return scans, t


def _engine_verdicts(scans, params, end_ns=None):
    eng = Engine(params)
    out = [v for s in scans for v in eng.feed_scan(s)]
    return out + eng.finish(end_ns)


@pytest.mark.parametrize("seed", range(4))
def test_identical_to_streaming_engine(seed):
    params = Params().with_values({"gate.seed": seed})
    scans, end = _stream(seed)
    ref = _engine_verdicts(scans, params, end + 2 * 10**9)
    res = score_batch(scans, params, with_adapted=True, end_ns=end + 2 * 10**9)
    got = res.verdicts(scans)
    assert len(got) == len(ref)
    assert any(v.kind is VerdictKind.WATCHDOG for v in ref)
    assert {v.gate.value for v in ref} == {"pass", "degraded", "reject"}
    for a, b in zip(got, ref, strict=True):
        for f in FIELDS:
            assert getattr(a, f) == getattr(b, f), f
        assert a.scan is b.scan
        if b.adapted is None:
            assert a.adapted is None
        else:
            assert a.adapted.tobytes() == b.adapted.tobytes()


def test_array_input_matches_scans():
    rng = np.random.default_rng(5)
    ranges = rng.uniform(0.0, 8.0, (50, 720)).astype(np.float32)
    ranges[rng.random(ranges.shape) < 0.3] = np.inf
    stamps = np.arange(50) * 100 * MS
    stamps[30:] += 3 * 10**9  # a dropout
    res = score_batch(ranges, stamps_ns=stamps, range_min=0.15, range_max=12.0, scan_time=0.1)
    scans = [make_scan(ranges[i], stamp_ns=int(stamps[i]), range_min=0.15, range_max=12.0,
                       scan_time=0.1) for i in range(50)]
    ref = _engine_verdicts(scans, get_profile(DEFAULT_PROFILE))  # score_batch's default
    assert len(res) == len(ref)
    for f in FIELDS[:-1]:  # the columns; a verdict's kind is the watchdog column
        got = getattr(res, f)
        assert got.tolist() == [getattr(v, f) for v in ref], f
    assert res.watchdog.tolist() == [v.kind is VerdictKind.WATCHDOG for v in ref]
    assert res.watchdog.any()
    assert res.scan_index[res.is_scan].tolist() == list(range(50))


def test_array_input_without_stamps_has_no_watchdog():
    ranges = np.full((10, 100), 2.0, np.float32)
    res = score_batch(ranges, range_min=0.1, range_max=10.0)
    assert len(res) == 10
    assert (res.stamp_ns == 0).all()
    assert res.r.tolist() == [1.0] * 10
    assert res.adapted is None
    assert res.reason.tolist() == ["lidar-only"] * 10


def test_array_input_errors():
    with pytest.raises(InputError, match="range_min"):
        score_batch(np.ones((2, 3)))
    with pytest.raises(InputError, match="shape"):
        score_batch(np.ones(3), range_min=0.1, range_max=2.0)
    with pytest.raises(InputError, match="stamps"):
        score_batch(np.ones((2, 3)), range_min=0.1, range_max=2.0, stamps_ns=[0])


def test_input_not_modified():
    ranges = np.full((3, 10), 2.0, np.float32)
    ranges[0, 0] = np.nan
    before = ranges.tobytes()
    score_batch(ranges, range_min=0.1, range_max=10.0, with_adapted=True)
    assert ranges.tobytes() == before
    assert ranges.flags.writeable


def test_empty_batch():
    res = score_batch([])
    assert len(res) == 0
    assert res.verdicts() == []


def test_large_batch_chunks_consistently():
    # more rows than one chunk; every row identical -> identical scores
    ranges = np.tile(np.linspace(0.5, 5.0, 64, dtype=np.float32), (100, 1))
    res = score_batch(ranges, range_min=0.1, range_max=10.0, angle_min=-math.pi)
    assert np.unique(res.r_geo).size == 1


def _same_as_engine(res, scans, ref):
    got = res.verdicts(scans)
    assert len(got) == len(ref)
    for a, b in zip(got, ref, strict=True):
        for f in FIELDS:
            assert getattr(a, f) == getattr(b, f), f
        if b.adapted is None:
            assert a.adapted is None
        else:
            assert a.adapted.tobytes() == b.adapted.tobytes()


def test_mask_mode_without_a_detector_that_runs_is_the_engines():
    # the paper's detectors all need a map: in mask mode PASS and DEGRADED publish the scan
    # itself (nothing is masked, no noise), REJECT as in scan mode
    params = get_profile("paper").with_values({"gate.mode": "mask"})
    scans, end = _stream(8, 200)
    ref = _engine_verdicts(scans, params, end)
    res = score_batch(scans, params, with_adapted=True, end_ns=end)
    assert {v.gate.value for v in ref} == {"pass", "degraded", "reject"}
    _same_as_engine(res, scans, ref)
    degraded = [v for v in ref if v.gate.value == "degraded" and v.adapted is not None]
    assert degraded
    assert all(v.adapted.tobytes() == v.scan.ranges.tobytes() for v in degraded)


def test_settings_the_batch_does_not_implement_are_refused_in_one_line():
    scans, _ = _stream(1, 20)
    deploy = get_profile("deployment")
    # deployment runs masking detectors without a map: their masks shape the mask-mode output
    masked = deploy.with_values({"gate.mode": "mask"})
    with pytest.raises(ConfigError, match=r"gate\.mode: mask") as err:
        score_batch(scans, masked, with_adapted=True)
    assert "\n" not in str(err.value)
    assert isinstance(err.value, SentinelError)  # the CLI's one line and exit code 2
    # without the published ranges the masks change nothing the table holds
    res = score_batch(scans, masked)
    assert res.gate.tolist() == [v.gate.value for v in _engine_verdicts(scans, masked)]
    # localizability capping the gate is the detector's decision
    capped = Params().with_values({"detection.localizability.enabled": True,
                                   "detection.localizability.degrade": True})
    with pytest.raises(ConfigError, match=r"localizability\.degrade"):
        score_batch(scans, capped)
    # the detector without degrade changes no column
    p = Params().with_values({"detection.localizability.enabled": True})
    _same_as_engine(score_batch(scans, p, with_adapted=True), scans, _engine_verdicts(scans, p))
