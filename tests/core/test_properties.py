"""Property tests: arbitrary float arrays never break the scores, the engine or PASS identity."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from sentinel_slam.core import Engine, score_geometric
from sentinel_slam.core.cross_modal import CrossModalScorer
from sentinel_slam.params import CrossModalParams, Params
from sentinel_slam.types import GateState, Scan

from .conftest import depth_frame, forward_extrinsic, small_camera

SETTINGS = settings(max_examples=120, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

weird_f32 = st.floats(width=32, allow_nan=True, allow_infinity=True)
weird_f64 = st.floats(allow_nan=True, allow_infinity=True)
ranges_strategy = st.one_of(
    arrays(np.float32, st.integers(0, 5000), elements=weird_f32,
           fill=st.sampled_from([np.float32(2.0), np.float32(np.nan), np.float32(np.inf)])),
    arrays(np.float32, st.integers(0, 5000),
           elements=st.floats(-1e6, 1e6, width=32), fill=st.floats(0.25, 11.0, width=32)),
    arrays(np.float64, st.integers(0, 300), elements=weird_f64),
)
limits = st.tuples(weird_f64, weird_f64)


def _scan(ranges, lo, hi, inc, stamp):
    return Scan(ranges=ranges, angle_min=-math.pi, angle_increment=inc, range_min=lo,
                range_max=hi, stamp_ns=stamp)


def _in_unit(x):
    return 0.0 <= x <= 1.0


@SETTINGS
@given(ranges=ranges_strategy, lims=limits, inc=weird_f64)
def test_geometric_scores_in_unit_interval(ranges, lims, inc):
    res, valid = score_geometric(_scan(ranges, lims[0], lims[1], inc, 0))
    assert _in_unit(res.r_geo)
    assert _in_unit(res.validity)
    assert res.variance >= 0.0
    assert valid.shape == (ranges.shape[0],)
    assert res.n_valid == int(valid.sum()) <= res.n_beams


@SETTINGS
@given(
    seq=st.lists(st.tuples(ranges_strategy, st.sampled_from([(0.15, 12.0), (0.0, 1e30),
                                                             (5.0, 1.0), (math.nan, 3.0)]),
                           st.integers(-2 * 10**9, 3 * 10**9)), min_size=1, max_size=6),
    depth=arrays(np.float32, (48, 64), elements=weird_f32, fill=st.just(np.float32(1.9))),
)
def test_engine_never_raises_and_pass_is_bit_identical(seq, depth):
    # A permissive gate so PASS happens on most scans, with a camera so R_cross runs too.
    params = Params().with_values({"gate.reject_below": 0.0, "gate.pass_above": 1e-9})
    eng = Engine(params, small_camera(), forward_extrinsic())
    t = 0
    for ranges, (lo, hi), dt in seq:
        t += dt
        eng.feed_depth(depth_frame(depth, stamp_ns=t - 10**7))
        for v in eng.feed_scan(_scan(ranges, lo, hi, 2 * math.pi / max(ranges.size, 1), t)):
            for x in (v.r_geo, v.r_cross, v.r, v.validity):
                assert _in_unit(x)
            if v.gate is GateState.PASS:
                assert v.adapted.dtype == ranges.dtype
                assert v.adapted.tobytes() == ranges.tobytes()
            elif v.adapted is not None:
                assert v.adapted.shape == ranges.shape
        eng.advance(t + 10**9)


@SETTINGS
@given(ranges=ranges_strategy)
def test_default_engine_never_raises(ranges):
    eng = Engine(Params())
    for i in range(6):
        for v in eng.feed_scan(_scan(ranges, 0.15, 12.0, 0.01, i * 10**8)):
            assert _in_unit(v.r)
            if v.gate is GateState.PASS:
                assert v.adapted is v.scan.ranges


@SETTINGS
@given(
    ranges=arrays(np.float32, st.integers(1, 2000), elements=weird_f32,
                  fill=st.floats(0.25, 6.0, width=32)),
    img16=arrays(np.uint16, (48, 64), elements=st.integers(0, 65535), fill=st.just(1900)),
    img32=arrays(np.float32, (48, 64), elements=weird_f32, fill=st.just(np.float32(1.9))),
    n_min=st.integers(0, 30),
)
def test_cross_modal_in_unit_interval(ranges, img16, img32, n_min):
    scan = _scan(ranges, 0.15, 12.0, 2 * math.pi / ranges.size, 0)
    valid = score_geometric(scan)[1]
    scorer = CrossModalScorer(CrossModalParams(n_min=n_min), small_camera(), forward_extrinsic())
    for img in (img16, img32):
        res = scorer.score(scan, valid, depth_frame(img))
        assert _in_unit(res.r_cross)
        assert 0 <= res.n_agree <= res.n_compare <= int(valid.sum())
