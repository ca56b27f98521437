"""Gate state machine over explicit R sequences (SPEC 2.4) and its three outputs."""

from __future__ import annotations

import numpy as np
import pytest

from sentinel_slam.core.gate import Gate, adapt_ranges
from sentinel_slam.params import GateParams
from sentinel_slam.types import GateState

P, D, X = GateState.PASS, GateState.DEGRADED, GateState.REJECT
HIGH, MID, LOW = 0.9, 0.45, 0.1


def run(seq, params=None):
    g = Gate(params or GateParams())
    return [g.step(r) for r in seq]


def test_thresholds_outside_reject():
    assert run([0.61, 0.6, 0.3, 0.45, 1.0]) == [P, D, D, D, P]


def test_four_low_frames_do_not_reject_the_fifth_does():
    assert run([LOW] * 4) == [D] * 4
    assert run([LOW] * 5) == [D] * 4 + [X]


def test_mid_frame_resets_low_count():
    assert run([LOW] * 4 + [MID] + [LOW] * 4) == [D] * 9
    assert run([LOW] * 4 + [MID] + [LOW] * 5)[-1] == X


def test_high_frame_resets_low_count():
    assert run([LOW] * 4 + [HIGH] + [LOW] * 4) == [D] * 4 + [P] + [D] * 4


def test_exactly_reject_below_resets_low_count():
    # R = 0.3 is not "< 0.3": it resets the count.
    assert run([LOW] * 4 + [0.3] + [LOW] * 4) == [D] * 9


def test_nine_high_frames_do_not_restore_the_tenth_does():
    seq = [LOW] * 5 + [HIGH] * 9
    assert run(seq)[-1] == X
    out = run([LOW] * 5 + [HIGH] * 10)
    assert out[5:14] == [X] * 9
    assert out[14] == P


def test_mid_frame_in_reject_resets_high_count():
    out = run([LOW] * 5 + [HIGH] * 9 + [MID] + [HIGH] * 9)
    assert out[5:] == [X] * 19
    out = run([LOW] * 5 + [HIGH] * 9 + [0.6] + [HIGH] * 10)
    assert out[-1] == P
    assert out[-2] == X


def test_low_frames_in_reject_stay_in_reject():
    assert run([LOW] * 20) == [D] * 4 + [X] * 16


def test_low_count_restarts_after_restore():
    out = run([LOW] * 5 + [HIGH] * 10 + [LOW] * 4)
    assert out[-5:] == [P, D, D, D, D]
    out = run([LOW] * 5 + [HIGH] * 10 + [LOW] * 5)
    assert out[-1] == X


def test_custom_counts():
    gp = GateParams(reject_after=1, restore_after=1)
    assert run([LOW, HIGH, LOW, MID, HIGH], gp) == [X, P, X, X, P]


def test_nan_r_counts_as_zero():
    assert run([float("nan")] * 5) == [D] * 4 + [X]


# ---------------------------------------------------------------- outputs


def _ranges():
    r = np.array([1.0, np.nan, 2.0, np.inf, 0.1, 3.0], np.float32)
    # a NaN with a non-default payload, to check bit-identity
    r.view(np.uint32)[1] = 0x7FC0ABCD
    valid = np.array([True, False, True, False, False, True])
    return r, valid


def test_pass_is_the_input_itself():
    r, valid = _ranges()
    out = adapt_ranges(P, r, valid, GateParams(), np.random.default_rng(0))
    assert out is r


def test_degraded_adds_noise_to_valid_beams_only():
    r, valid = _ranges()
    before = r.tobytes()
    out = adapt_ranges(D, r, valid, GateParams(noise_sigma=0.05), np.random.default_rng(0))
    assert out is not r
    assert out.dtype == np.float32
    assert r.tobytes() == before
    assert out.view(np.uint32)[~valid].tolist() == r.view(np.uint32)[~valid].tolist()
    assert np.all(out[valid] != r[valid])
    assert np.all(np.abs(out[valid] - r[valid]) < 0.5)


def test_degraded_noise_is_reproducible_and_seeded():
    r, valid = _ranges()
    gp = GateParams()
    a = adapt_ranges(D, r, valid, gp, np.random.Generator(np.random.PCG64(7)))
    b = adapt_ranges(D, r, valid, gp, np.random.Generator(np.random.PCG64(7)))
    c = adapt_ranges(D, r, valid, gp, np.random.Generator(np.random.PCG64(8)))
    assert a.tobytes() == b.tobytes()
    assert a.tobytes() != c.tobytes()


def test_degraded_noise_has_sigma():
    n = 20000
    r = np.full(n, 5.0, np.float32)
    out = adapt_ranges(D, r, np.ones(n, bool), GateParams(noise_sigma=0.05),
                       np.random.default_rng(1))
    d = out.astype(np.float64) - 5.0
    assert abs(d.mean()) < 0.002
    assert d.std() == pytest.approx(0.05, rel=0.03)


def test_zero_sigma_degraded_is_an_equal_copy():
    r, valid = _ranges()
    out = adapt_ranges(D, r, valid, GateParams(noise_sigma=0.0), np.random.default_rng(0))
    assert out is not r
    assert out.tobytes() == r.tobytes()


@pytest.mark.parametrize(("mode", "check"), [("inf", np.isposinf), ("nan", np.isnan)])
def test_reject_fills_every_beam(mode, check):
    r, valid = _ranges()
    out = adapt_ranges(X, r, valid, GateParams(reject_output=mode), np.random.default_rng(0))
    assert out.shape == r.shape
    assert out.dtype == np.float32
    assert check(out).all()


def test_reject_drop_publishes_nothing():
    r, valid = _ranges()
    assert adapt_ranges(X, r, valid, GateParams(reject_output="drop"),
                        np.random.default_rng(0)) is None
