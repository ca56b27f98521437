"""Synthetic per-verdict tables for the analysis tests (no simulator needed)."""

from __future__ import annotations

import numpy as np
import pytest

from sentinel_slam.paper.analysis.table import TaggedTable, concat_tables
from sentinel_slam.paper.analysis.tiles import PAPER_TILES


def synthetic_run(condition: str, trial: int, tile_values: dict[str, float], per_tile: int = 20,
                  rng_seed: int = 0, watchdog_in: str | None = None,
                  noise: float = 0.02) -> TaggedTable:
    """`per_tile` scans in each tile in T1..T10 order, R_geo drawn around `tile_values`."""
    rng = np.random.default_rng(rng_seed)
    tiles, r_geo = [], []
    for t in PAPER_TILES:
        if t not in tile_values:
            continue
        tiles += [t] * per_tile
        r_geo += list(np.clip(tile_values[t] + rng.normal(0, noise, per_tile), 0, 1))
    n = len(tiles)
    r_geo = np.asarray(r_geo)
    r_cross = np.clip(r_geo + rng.normal(0, 0.05, n), 0, 1)
    r = 0.69 * r_geo + 0.31 * r_cross
    gate = np.where(r > 0.6, "pass", np.where(r < 0.3, "reject", "degraded"))
    watchdog = np.zeros(n, bool)
    reason = np.full(n, "", dtype="<U16")
    if watchdog_in is not None:
        k = tiles.index(watchdog_in)
        watchdog[k:k + 3] = True
        r_geo[k:k + 3] = 0.0
        r_cross[k:k + 3] = 0.0
        r[k:k + 3] = 0.0
        reason[k:k + 3] = "timeout"
    return TaggedTable.from_columns(
        condition=np.full(n, condition), trial=np.full(n, trial), tile=tiles,
        stamp_ns=np.arange(n, dtype=np.int64) * 100_000_000 + 1_700_000_000_123_456_789,
        r_geo=r_geo, r_cross=r_cross, r=r, validity=np.clip(r_geo + 0.05, 0, 1),
        variance=rng.uniform(0, 2, n), n_compare=rng.integers(10, 300, n),
        n_agree=rng.integers(0, 10, n), gate=gate, reason=reason, watchdog=watchdog,
        fail_share=np.full(n, 0.25), r_geo_loss=r_geo - 0.1, r_geo_floor=np.full(n, 0.45),
        r_geo_sector=r_geo - 0.2,
    )


CLEAN = dict(zip(PAPER_TILES, [0.97, 0.97, 0.95, 0.96, 0.95, 0.96, 0.96, 0.93, 0.93, 0.95],
                 strict=True))
GLASS = dict(zip(PAPER_TILES, [0.95, 0.94, 0.94, 0.34, 0.24, 0.26, 0.28, 0.27, 0.89, 0.92],
                 strict=True))


@pytest.fixture
def two_conditions() -> TaggedTable:
    return concat_tables([
        synthetic_run("clean", 0, CLEAN, rng_seed=1),
        synthetic_run("clean", 1, CLEAN, rng_seed=2, watchdog_in="T3"),
        synthetic_run("glass", 0, GLASS, rng_seed=3),
    ])
