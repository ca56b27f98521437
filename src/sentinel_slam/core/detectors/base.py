"""The detector protocol: one file per detector, one small interface, one registry line.

A detector looks at one scan in its context (the scan, its valid beams, the laser's pose in the
map and odom frames when known, the reference map when set) and returns per-beam flags and a
scan score. The engine builds the enabled detectors from the registry (:mod:`.registry`), calls
them in registry order, combines the flags of those configured to mask into the per-beam mask,
and carries every result in ``Verdict.detection`` (a mapping by detector name). The CSV
columns, /diagnostics key-values, the extra topics, the parameter file, analysis tables and the
report read the registry, so adding a detector is one file and one line in
:data:`.registry.DETECTORS` (the laser_filters model: configure once, update per scan)::

    @dataclass(frozen=True)
    class NearParams:                         # detection.near in the parameter file
        enabled: bool = param(False, doc="run the near-return detector")
        mask: bool = param(True, doc="its flags join the per-beam mask")
        near_m: float = param(0.3, "m", lo=0.0, lo_open=True)

    class Near:
        name = "near"                         # registry key, CSV column, block key
        parameters = NearParams               # its parameter block
        needs = ()                            # of "odom_pose", "map", "camera"
        columns = ("n_near",)                 # further per-scan values (CSV, /diagnostics)
        column_docs = {"n_near": "..."}       # their meaning (docs/csv.md)
        def __init__(self, params: Params) -> None: ...   # reads params.detection.near
        masks: bool                           # True = its flags join the mask
        def reset(self) -> None: ...
        def score(self, ctx: ScanContext) -> DetectorResult: ...

Optional declarations: ``outputs`` (a tuple of :class:`Output`: a std_msgs/Float32 topic per
scored scan, which ``score`` writes into its output bag and ``live`` publishes), ``caps_gate =
True`` with a ``caps(result) -> bool`` method (True: the published gate state of this scan is
at most DEGRADED; the hysteresis is not changed), ``warm_up()`` (a static method loading its
compiled kernels ahead of the first scan), ``status_text(result)`` (a static method: its part
of the live node's status line), ``label`` (its name in reports), ``finding`` and
``finding_short`` (what its flags mean in summaries, and its word in a status line). A detector that
declares ``map`` in ``needs``, or whose instance sets ``needs_map`` (True: it runs only with a
reference map; the engine does not detect before one is set unless another detector runs
without it), waits for the map. Optional hooks the engine calls when present:
``on_comparison(comparison, paired_scan, extrinsic)`` with the engine's per-beam depth
comparison (see :mod:`..cross_modal`), ``set_map(ref_map)`` when the reference map changes, and
``share(shared)``, called once by :func:`.registry.build_detectors` with a dict common to the
detectors of one stream, so that detectors reading the same evidence keep one copy of it (the
map-less detectors' odom grid).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar, Protocol, runtime_checkable

import numpy as np

if TYPE_CHECKING:
    from ...types import Pose2D, Scan

__all__ = [
    "REASON_NO_MAP",
    "Detector",
    "DetectorResult",
    "ScanContext",
]


# A detector that runs only with a reference map, for a scan scored without one.
REASON_NO_MAP = "no map"


@dataclass(frozen=True, eq=False)
class ScanContext:
    """What a detector may use for one scan. Poses are of the laser (not base_link), at the
    scan's first beam; None when unknown (no map pose / no odometry yet).

    `laser_in_map` is a :class:`..map_consistency.LaserMotion` (pose and sweep velocity) in the
    reference map's frame; `laser_in_odom` the same in the odom frame (drifts slowly, locally
    consistent: what map-less evidence accumulates in). `ref_map` is the reference map when set
    (any map type the map detectors accept). `limits` are the effective (r_min, r_max) of the
    validity rule. Detectors are not called for a scan that cannot be interpreted.

    `map_check()` is the reference map test of this scan at `laser_in_map` (a
    :class:`..map_consistency.MapResult`, with the pose refinement the stream carries), made
    once per scan however many detectors ask; None without a map or a map pose."""

    scan: Scan
    valid: np.ndarray
    limits: tuple[float, float]
    laser_in_map: Any = None
    laser_in_odom: Any = None
    ref_map: Any = None
    base_in_odom: Pose2D | None = None
    extras: Mapping[str, Any] = field(default_factory=dict)
    map_check: Callable[[], Any] | None = None

    @property
    def stamp_ns(self) -> int:
        return int(self.scan.stamp_ns)

    @property
    def n_beams(self) -> int:
        return int(self.scan.ranges.shape[0])


@dataclass(frozen=True, eq=False)
class DetectorResult:
    """One detector's result for one scan.

    `flags` (N,) bool, True = this detector distrusts the beam (None: it flags no beams);
    `beam_score` (N,) float in [0, 1], 1 = trusted (None: derived from flags);
    `score` in [0, 1], 1 = nothing found (NaN = could not run, say why in `reason`);
    `values` the detector's further per-scan outputs, keyed by its `columns`; `detail` any
    richer output for analysis (e.g. the per-sector scores), never written to a table."""

    score: float = math.nan
    flags: np.ndarray | None = None
    beam_score: np.ndarray | None = None
    values: Mapping[str, float] = field(default_factory=dict)
    reason: str = ""
    detail: Any = None

    @property
    def n_flagged(self) -> int:
        return 0 if self.flags is None else int(np.count_nonzero(self.flags))


@runtime_checkable
class Detector(Protocol):
    """What the engine needs of a detector (see the module docstring)."""

    name: ClassVar[str]
    columns: ClassVar[tuple[str, ...]]
    masks: bool

    def reset(self) -> None: ...

    def score(self, ctx: ScanContext) -> DetectorResult: ...

