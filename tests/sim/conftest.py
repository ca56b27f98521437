"""Shared helpers for the simulator tests: tiny material libraries with exact behaviour."""

from __future__ import annotations

import numpy as np
import pytest

from sentinel_slam.sim.materials import parse_materials


def exact_library():
    """Materials that always do one thing (in every band), for hand-computed geometry."""
    def band(**p):
        return {"angles_deg": [0, 90], "sigma_cos_power": 0,
                **{k: [v, v] for k, v in p.items()}}

    def mat(**p):
        return {"failure_surface": bool(p.pop("_fail", False)),
                "lidar785": band(**p), "ir850": band(**p), "visible": band(**p)}

    return parse_materials({"materials": {
        "white": mat(diffuse=1.0),
        "perfect_mirror": mat(specular=1.0, _fail=True),
        "clear": mat(transmit=1.0, _fail=True),
        "black_hole": mat(drop=1.0, _fail=True),
    }})


@pytest.fixture
def exact_lib():
    return exact_library()


@pytest.fixture
def rng():
    return np.random.default_rng(1234)
