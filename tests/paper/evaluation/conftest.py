"""Short simulated runs shared by the evaluation tests (built once per session)."""

from __future__ import annotations

import pytest

from sentinel_slam.paper.evaluation.reference import build_reference
from sentinel_slam.paper.evaluation.run import EvaluationConfig, plan
from sentinel_slam.params import get_profile

SHORT_S = 10.0  # 100 scans: the robot drives T1 -> T2 and turns towards T3


@pytest.fixture(scope="session")
def paper():
    return get_profile("paper")


@pytest.fixture(scope="session")
def reference():
    return build_reference("arena", seed=0, duration_s=SHORT_S)


@pytest.fixture(scope="session")
def clean_run():
    from sentinel_slam.sim import builtin_world, simulate_run

    return simulate_run(builtin_world("arena", "clean").with_duration(SHORT_S), trial=0, seed=0)


def short_task(paper, condition="clean", streams=("raw", "gated", "odometry"), **kw):
    cfg = EvaluationConfig(conditions=(condition,), trials=1, duration_s=SHORT_S,
                           streams=tuple(streams), **kw)
    return plan(cfg, paper)[0]


@pytest.fixture(scope="session")
def clean_eval(paper, reference, clean_run):
    from sentinel_slam.paper.evaluation.run import evaluate_simulated

    return evaluate_simulated(short_task(paper), clean_run, reference, keep_maps=True)
