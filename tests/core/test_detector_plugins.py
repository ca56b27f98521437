"""A detector is one registered class: a new one reaches the verdict, the mask, the CSV columns
and /diagnostics without touching any other file."""

from __future__ import annotations

import csv
import io
import math

import numpy as np
import pytest

from sentinel_slam.core import (
    DetectorResult,
    Engine,
    ScanContext,
    build_detectors,
    detector_columns,
    detector_names,
    register,
)
from sentinel_slam.core.detectors import REGISTRY
from sentinel_slam.params import BEAM_SUITE, Params
from sentinel_slam.records import CsvSink, scan_columns
from sentinel_slam.ros.messages import diagnostics_msg
from sentinel_slam.types import Scan, VerdictKind

NEAR_M = 1.0


def _near_loop(ranges: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Plain-loop reference of the test detector's flags."""
    out = np.zeros(ranges.shape[0], dtype=bool)
    for i in range(ranges.shape[0]):
        if valid[i] and ranges[i] < NEAR_M:
            out[i] = True
    return out


@pytest.fixture
def near_detector():
    """Registers a detector flagging valid returns nearer than 1 m, removed afterwards."""

    @register(lambda p: p.detection.sector.without_map)
    class Near:
        name = "test_near"
        columns = ("n_near",)

        def __init__(self, params: Params) -> None:
            self.masks = True
            self.calls = 0

        def reset(self) -> None:
            self.calls = 0

        def score(self, ctx: ScanContext) -> DetectorResult:
            self.calls += 1
            flags = ctx.valid & (ctx.scan.ranges < NEAR_M)
            n = int(flags.sum())
            return DetectorResult(score=1.0 - n / ctx.n_beams, flags=flags,
                                  values={"n_near": n})

    yield Near
    REGISTRY.pop("test_near")


def _scan(stamp_ns: int) -> Scan:
    n = 360
    r = np.full(n, 2.0, np.float32)
    r[10:20] = 0.5          # near returns
    r[30:35] = np.inf       # no return: never masked
    r[40] = 0.05            # below range_min: invalid, never masked
    return Scan(ranges=r, angle_min=-math.pi, angle_increment=2 * math.pi / n,
                range_min=0.1, range_max=12.0, stamp_ns=stamp_ns, scan_time=0.1)


def test_registered_detector_is_built_only_when_detection_is_on(near_detector):
    assert "test_near" in detector_names()
    assert not any(isinstance(d, near_detector) for d in build_detectors(Params()))
    on = Params().with_detectors(*BEAM_SUITE)
    assert any(isinstance(d, near_detector) for d in build_detectors(on))
    assert detector_columns(on)[-2:] == ["test_near", "n_near"]


def test_new_detector_reaches_verdict_mask_csv_and_diagnostics(near_detector):
    p = Params().with_detectors(*BEAM_SUITE).with_values({"detection.map.mask": False,
                              "detection.ghost.mask": False, "detection.beam_cross.mask": False})
    eng = Engine(p)
    verdicts = eng.feed_scan(_scan(0)) + eng.feed_scan(_scan(100_000_000))
    verdicts += eng.advance(2_000_000_000)   # watchdog ticks: no detector columns
    v = verdicts[1]
    res = v.detection["test_near"]
    want = _near_loop(v.scan.ranges, np.isfinite(v.scan.ranges)
                      & (v.scan.ranges > 0.1) & (v.scan.ranges < 12.0))
    assert np.array_equal(res.flags, want)
    assert res.values["n_near"] == 10
    assert res.score == pytest.approx(1.0 - 10 / 360)
    assert np.array_equal(v.mask, want)       # the only masking detector here
    assert v.n_masked == 10
    with pytest.raises(TypeError):
        v.detection["other"] = res            # type: ignore[index]  # read-only mapping

    # CSV: its columns after the counts, from the registry; values by name
    buf = io.StringIO()
    sink = CsvSink(buf, params=p)
    sink.write_all(verdicts)
    assert sink.columns == scan_columns(p)
    rows = list(csv.DictReader(io.StringIO(buf.getvalue())))
    header = list(rows[0])
    assert header[:13] == ["stamp", "r_geo", "r_cross", "r", "validity", "variance",
                           "n_compare", "n_agree", "gate", "reason", "n_beams", "n_valid",
                           "n_masked"]
    assert header[-2:] == ["test_near", "n_near"]
    assert rows[1]["n_near"] == "10"
    assert float(rows[1]["test_near"]) == res.score
    assert rows[1]["n_masked"] == "10"
    assert rows[1]["n_beams"] == "360"
    assert rows[1]["n_valid"] == str(360 - 6)
    tick = next(r for r, vv in zip(rows, verdicts, strict=True)
                if vv.kind is VerdictKind.WATCHDOG)
    assert tick["test_near"] == ""
    assert tick["n_masked"] == "0"

    # /diagnostics: n_masked and the detector's score and column as key-values
    kv = {k.key: k.value for k in diagnostics_msg(v).status[0].values}
    assert kv["n_masked"] == "10"
    assert kv["n_near"] == "10"
    assert float(kv["test_near"]) == res.score
    assert float(kv["sector"]) == v.detection["sector"].score


def test_detection_off_keeps_the_verdict_plain(near_detector):
    v = Engine(Params()).feed_scan(_scan(0))[-1]
    assert v.detection is None
    assert v.mask is None
    assert v.n_masked == 0
    kv = {k.key: k.value for k in diagnostics_msg(v).status[0].values}
    assert "test_near" not in kv
    # the CSV keeps every registered column, empty for a detector that did not run
    assert scan_columns(Params()) == scan_columns(Params().with_detectors(*BEAM_SUITE))
    assert scan_columns(Params())[-2:] == ("test_near", "n_near")
    buf = io.StringIO()
    CsvSink(buf, params=Params()).write(v)
    row = next(csv.DictReader(io.StringIO(buf.getvalue())))
    assert row["test_near"] == row["n_near"] == row["map"] == ""
    assert row["reason"] == v.reason


def test_per_detector_mask_switches():
    p = Params().with_detectors(*BEAM_SUITE).with_values({"detection.sector.mask": True,
                              "detection.beam_cross.mask": False})
    kinds = {d.name: d.masks for d in build_detectors(p)}
    assert kinds == {"beam_cross": False, "map": True, "ghost": True, "sector": True}
    off = p.with_values({"detection.sector.enabled": False})
    assert "sector" not in detector_names(off)
    assert "sector" not in detector_columns(off)
