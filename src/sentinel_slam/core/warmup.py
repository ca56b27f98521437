"""Loading the compiled kernels ahead of the first scan: every hot path run once on tiny inputs
with the argument types real scans have.

Kept out of :mod:`.kernels`, which every scoring module imports: this module imports those
modules (to run them), so the dependency points one way.
"""

from __future__ import annotations

import itertools
import math
import threading

import numpy as np

from ..params import GateParams, GeometricParams, Params
from ..types import CameraModel, DepthFrame, GateState, Scan, Transform
from . import kernels
from .cross_modal import CrossModalScorer
from .detectors.registry import entries, warm_ups
from .detectors.sector import local_inconsistency
from .gate import adapt_ranges
from .geometric import score_geometric
from .map_consistency import LaserMotion, MapConsistency, SegmentMap
from .map_kernels import INDEX_MIN_SEGMENTS, cast_rays_compiled

__all__ = ["start_compiler", "warm", "warm_in_background"]

_LOG_MODEL = GeometricParams(variance_model="log")


def warm(params: Params | None = None, with_map: bool = True) -> str:
    """Load the compiled kernels the scoring path uses (from the on-disk cache, compiling them
    on a machine's first run), so that the first real scan does not wait for it; returns the
    backend in use. :func:`warm_in_background` does it without blocking.

    With `params`, only the kernels of the detectors that run with them (and the map test's
    only with a map, given or the session's own): a run that knows its configuration loads no
    more than it uses. Without, every kernel (a live node can be given a map later).

    Covers the signatures real inputs have: float32 ranges and 16UC1 / 32FC1 depth images,
    both writable and read-only (messages deserialised from a buffer are read-only).
    """
    k = kernels.compiled()
    if k is None:
        return "numpy"
    cam = CameraModel(k=np.array([[4.0, 0, 3.5], [0, 4.0, 2.5], [0, 0, 1]]), width=8, height=6)
    opt = np.eye(4)
    opt[:3, :3] = [[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]]
    scorer = CrossModalScorer(None, cam, Transform(opt, "camera", "laser"))
    for readonly in (False, True):
        if kernels.stopping():  # the process is ending: no new compilation
            return "numba"
        ranges = np.full(16, 2.0, dtype=np.float32)
        images = (np.full((6, 8), 2000, np.uint16), np.full((6, 8), 2.0, np.float32))
        if readonly:
            for a in (ranges, *images):
                a.flags.writeable = False
        scan = Scan(ranges=ranges, angle_min=-0.4, angle_increment=0.05, range_min=0.1,
                    range_max=10.0, stamp_ns=0)
        valid = score_geometric(scan)[1]
        score_geometric(scan, _LOG_MODEL)  # the deployment profile's variance model
        local_inconsistency(ranges, valid, 0.05, 2, 3.0, 0.01, 0.01, 0.03)
        adapt_ranges(GateState.DEGRADED, ranges, valid, GateParams(), np.random.default_rng(0))
        k.beam_disagree(ranges, valid, np.full(16, 1.0), np.full(16, 0.5), 0.3, 0.1, 0.0, 0.0,
                        -0.4, 0.05)
        for image, encoding in zip(images, ("16UC1", "32FC1"), strict=True):
            frame = DepthFrame(image=image, encoding=encoding, stamp_ns=0)
            scorer.score(scan, valid, frame)
            scorer.compare(scan, valid, frame)
    steps = []
    if params is None or with_map or params.session_map.enabled:  # the session's map too
        steps.append(_warm_map)
    if params is None or params.session_map.enabled:
        steps.append(_warm_reflection_grid)
    steps += warm_ups() if params is None else [  # each detector's own compiled kernels
        w for e in entries() if e.runs(params, with_map)
        and (w := getattr(e.cls, "warm_up", None)) is not None]
    for step in steps:
        if kernels.stopping():
            break
        step()
    return "numba"


def _warm_map() -> None:
    """Load the map kernels (compiling them on a machine's first run): one check of a small
    room and of a room with enough walls for the cell index, with the argument types a real
    scan gives (float32 ranges widened to float64, a writable or read-only validity mask)."""
    n = 64
    inc = 2.0 * math.pi / n
    walls = [[0.0, 0.0, 4.0, 0.0], [4.0, 0.0, 4.0, 3.0], [4.0, 3.0, 0.0, 3.0], [0.0, 3.0, 0.0, 0.0]]
    # the same room with each wall cut into pieces: over INDEX_MIN_SEGMENTS walls
    u = np.linspace(0.0, 1.0, INDEX_MIN_SEGMENTS // 4 + 2)
    pieces = [[x0 + (x1 - x0) * a, y0 + (y1 - y0) * a, x0 + (x1 - x0) * b, y0 + (y1 - y0) * b]
              for x0, y0, x1, y1 in walls for a, b in itertools.pairwise(u)]
    params = Params().detection
    ranges = np.full(n, 1.5, dtype=np.float32)
    for segments in (walls, pieces):
        mc = MapConsistency(params, SegmentMap(np.array(segments)))
        for readonly in (False, True):
            valid = np.ones(n, dtype=bool)
            valid.flags.writeable = not readonly
            for motion in (LaserMotion(2.0, 1.5, 0.1), LaserMotion(2.0, 1.5, 0.1, 0.2, 0.0, 0.3)):
                mc.check(ranges, valid, -math.pi, inc, 1e-4, (0.1, 10.0), motion, 0)
        # the rays beside a flagged beam (the lateral test; a clean room flags none)
        seg = np.array(segments, dtype=np.float64) - [2.0, 1.5, 2.0, 1.5]
        a = np.linspace(-3.0, 3.0, 4)
        cast_rays_compiled(mc.map, (2.0, 1.5, 0.0), seg, np.cos(a), np.sin(a), np.zeros(4),
                           np.zeros(4), 1e-6)


def _warm_reflection_grid() -> None:
    """Load the session map's evidence kernels (returns, crossings, line sums): a few beams
    into a small reflection grid."""
    from .reflection_grid import ReflectionGrid, map_rays
    from .tile_lines import refit_lines

    g = ReflectionGrid(0.05, 0.0, 0.0, tile_cells=8)
    phi = np.linspace(-math.pi, math.pi, 16, endpoint=False)
    rays = map_rays(np.full(16, 0.2), np.full(16, 0.3), phi, np.full(16, 1.0))
    g.add_returns(rays)
    refit_lines(g, sorted(g.tiles))
    g.add_passes(rays)


def start_compiler() -> str:
    """numba's first kernel call, whatever the kernel, starts its code generator (~1 CPU-s on
    a warm cache): done here with R_geo's kernel, which every scan calls. The other kernels
    then load on their first call, 10-40 ms each from the disk cache (compiled there on a
    machine's first run), and only those a run uses; returns the backend in use."""
    if kernels.compiled() is None:
        return "numpy"
    ranges = np.full(16, 2.0, dtype=np.float32)
    score_geometric(Scan(ranges=ranges, angle_min=-0.4, angle_increment=0.05, range_min=0.1,
                         range_max=10.0, stamp_ns=0))
    return "numba"


def warm_in_background(params: Params | None = None, with_map: bool = True
                       ) -> threading.Thread | None:
    """:func:`warm` in a background thread (:func:`.kernels.load_in_background`): the numpy
    path scores the scans that arrive meanwhile. Returns the thread (None: nothing to load)."""
    return kernels.load_in_background(lambda: warm(params, with_map))
