"""profiles.compare: the AUC against a pairwise loop, and a short side-by-side run on the arena."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sentinel_slam.errors import InputError
from sentinel_slam.paper.profiles import auc_lower, compare_profiles_on_arena


def test_auc_matches_pairwise_loop():
    rng = np.random.default_rng(0)
    f = np.round(rng.uniform(0, 1, 40), 1)  # ties on purpose
    c = np.round(rng.uniform(0.3, 1, 50), 1)
    ref = sum((a < b) + 0.5 * (a == b) for a in f for b in c) / (f.size * c.size)
    assert auc_lower(f, c) == pytest.approx(ref, abs=1e-12)
    assert auc_lower(np.zeros(3), np.ones(3)) == 1.0
    assert auc_lower(np.ones(3), np.zeros(3)) == 0.0
    assert math.isnan(auc_lower(np.array([]), c))


def test_side_by_side_on_a_short_arena_run():
    res = compare_profiles_on_arena(("paper", "deployment"), trials=1,
                                    conditions=("clean", "glass"), jobs=1)
    assert res.profiles == ["paper", "deployment"]
    for p in res.profiles:
        clean, glass = res.rows[p]["clean"], res.rows[p]["glass"]
        assert clean["separation"] == pytest.approx(1.0)
        assert 0.0 <= glass["auc"] <= 1.0
        assert clean["auc"] is None
        assert 0.0 <= clean["clean_not_passed"] <= 1.0
    # the two profiles score the same simulated scans differently (different variance terms)
    assert res.rows["paper"]["clean"]["tiles"] != res.rows["deployment"]["clean"]["tiles"]
    table = res.to_markdown()
    assert "| glass | deployment |" in table
    assert res.as_dict()["results"]["paper"]["glass"]["min"] == res.rows["paper"]["glass"]["min"]


def test_comparison_needs_clean():
    with pytest.raises(InputError, match="clean"):
        compare_profiles_on_arena(conditions=("glass",), trials=1)
