"""The compiled kernels of the scoring path, one module per concept, gathered into the one
namespace :func:`.kernels.compiled` returns (numba, compiled on first use and cached on disk).

Import this module only through :mod:`.kernels`, which decides whether numba is used at all.
Every kernel performs the same IEEE-754 operations in the same order as the numpy path it
replaces, so the results are bit-identical (the tests run both paths against the loop
references and against each other):

- sums follow numpy's pairwise summation (blocks of at most 128 values summed with 8
  accumulators, halves split at a multiple of 8), so mean and variance are numpy's to the bit
  (:mod:`.kernels_numpy_ops`);
- no fast-math: LLVM neither reassociates nor contracts a * b + c into one fused multiply-add;
- float32 ranges are widened to float64 exactly before any arithmetic;
- numpy's error model: a division by zero gives inf or NaN as in numpy, it does not raise.

Where each kernel lives: R_geo in :mod:`.kernels_geometric`, R_cross in
:mod:`.kernels_cross_modal`, the gate's output in :mod:`.kernels_gate`, the map-less evidence
grid in :mod:`.kernels_odom_grid`, the map consistency in :mod:`.kernels_map`, the reflection
grid's returns, crossings and line sums in :mod:`.kernels_reflection_grid`, the detectors'
in :mod:`.kernels_sector`, :mod:`.kernels_beam_cross` and :mod:`.kernels_single_scan` (the
flicker detector loads its own,
:mod:`.kernels_flicker`). The simulator's kernels are the simulator's
(``sentinel_slam.sim.kernels_numba``). Importing a kernel module compiles nothing: each kernel
is loaded from the disk cache, or compiled, on its first call.
"""

from __future__ import annotations

from .kernels_beam_cross import beam_disagree
from .kernels_cross_modal import cross_counts, cross_detail
from .kernels_gate import degrade
from .kernels_geometric import geo_log_prepare, geo_log_score, geo_row
from .kernels_map import (
    map_cast,
    map_edge_fit,
    map_lateral,
    map_noise,
    map_rays,
    map_refine,
    map_tests,
    segment_cells,
)
from .kernels_numpy_ops import pairwise_plan
from .kernels_odom_grid import (
    odom_any_near,
    odom_apply,
    odom_crossings,
    odom_glass_count,
    odom_mirror,
    odom_scan,
    odom_sweep,
)
from .kernels_reflection_grid import (
    refl_apply,
    refl_bucket,
    refl_crossings,
    refl_line_sums,
    refl_returns,
)
from .kernels_sector import median5_inconsistent
from .kernels_single_scan import (
    mirror_fold,
    mirror_judge,
    scan_jumps,
    scan_returns,
    scan_surfaces,
    scan_walk,
)

__all__ = [
    "beam_disagree",
    "cross_counts",
    "cross_detail",
    "degrade",
    "geo_log_prepare",
    "geo_log_score",
    "geo_row",
    "map_cast",
    "map_edge_fit",
    "map_lateral",
    "map_noise",
    "map_rays",
    "map_refine",
    "map_tests",
    "median5_inconsistent",
    "mirror_fold",
    "mirror_judge",
    "odom_any_near",
    "odom_apply",
    "odom_crossings",
    "odom_glass_count",
    "odom_mirror",
    "odom_scan",
    "odom_sweep",
    "pairwise_plan",
    "refl_apply",
    "refl_bucket",
    "refl_crossings",
    "refl_line_sums",
    "refl_returns",
    "scan_jumps",
    "scan_returns",
    "scan_surfaces",
    "scan_walk",
    "segment_cells",
]
