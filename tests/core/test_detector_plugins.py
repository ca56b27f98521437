"""A detector is one registered class: a new one reaches the verdict, the mask, the CSV columns
and /diagnostics without touching any other file."""

from __future__ import annotations

import csv
import io
import math
import pickle
from dataclasses import dataclass

import numpy as np
import pytest

from sentinel_slam.core import (
    DetectorResult,
    Engine,
    ScanContext,
    build_detectors,
    detector_columns,
    detector_names,
)
from sentinel_slam.core.detectors import REGISTRY, registered
from sentinel_slam.paramfields import param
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


@dataclass(frozen=True)
class NearParams:
    """The test detector's block: detection.test_near."""

    enabled: bool = param(False, doc="run the test detector")
    mask: bool = param(True, doc="its flags join the mask")


class Near:
    """Flags valid returns nearer than 1 m."""

    name = "test_near"
    parameters = NearParams
    columns = ("n_near",)

    def __init__(self, params: Params) -> None:
        self.masks = params.detection.test_near.mask
        self.calls = 0

    def reset(self) -> None:
        self.calls = 0

    def score(self, ctx: ScanContext) -> DetectorResult:
        self.calls += 1
        flags = ctx.valid & (ctx.scan.ranges < NEAR_M)
        n = int(flags.sum())
        return DetectorResult(score=1.0 - n / ctx.n_beams, flags=flags,
                              values={"n_near": n})


@pytest.fixture
def near_detector():
    """The test detector registered (after the built-in ones), removed afterwards."""
    with registered(Near):
        yield Near
    assert "test_near" not in REGISTRY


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
    on = Params().with_detectors(*BEAM_SUITE, "test_near")
    assert any(isinstance(d, near_detector) for d in build_detectors(on))
    assert detector_columns(on)[-2:] == ["test_near", "n_near"]


def test_new_detector_reaches_verdict_mask_csv_and_diagnostics(near_detector):
    p = Params().with_detectors(*BEAM_SUITE, "test_near").with_values({"detection.map.mask": False,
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
    assert scan_columns(Params()) == scan_columns(Params().with_detectors(*BEAM_SUITE,
                                                                          "test_near"))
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


def test_parameter_sets_pickle_with_the_registered_blocks(near_detector):
    # batch and the experiment send parameter sets to worker processes
    p = Params().with_detectors("test_near")
    back = pickle.loads(pickle.dumps(p))
    assert back == p
    assert back.detection.test_near.enabled
    assert type(back.detection) is type(p.detection)


def test_a_bad_declaration_is_refused_in_one_line():
    class Nameless:
        columns = ()

    with pytest.raises(ValueError, match="`name` must be an identifier"), registered(Nameless):
        pass

    class NoBlock:
        name = "no_block"
        columns = ()

    with pytest.raises(ValueError, match="`parameters` must be a dataclass"), \
            registered(NoBlock):
        pass
    assert "no_block" not in REGISTRY


def test_what_the_running_detectors_need():
    from sentinel_slam.core.detectors.registry import needed, needs_odometry
    from sentinel_slam.params import get_profile

    dep, paper = get_profile("deployment"), get_profile("paper")
    # deployment: the map-less detectors need the odom pose, and stand down with a map
    assert needed(dep, with_map=False) == {"odom_pose"}
    assert needs_odometry(dep)
    assert not needs_odometry(dep, with_map=True)
    assert needed(dep, with_map=True) == {"map", "camera"}
    # with when_map one of them runs beside the map, and needs the odom pose there
    assert needs_odometry(dep.with_values({"detection.flicker.when_map": True}), with_map=True)
    # paper: nothing runs without a map
    assert needed(paper) == frozenset()
    assert not needs_odometry(paper.with_values({"detection.flicker.enabled": True,
                                                 "detection.flicker.mask": False}),
                              with_map=True)
