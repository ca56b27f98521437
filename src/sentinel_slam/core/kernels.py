"""Which implementation the per-scan hot paths use: compiled kernels or numpy.

The compiled kernels (:mod:`.kernels_numba`) replace the per-call interpreter and numpy overhead
of R_geo, R_cross's projection and window median and the sector score's local median; the
results are bit-identical to the numpy path (same operations, same order; tested). numba is
a dependency wherever it publishes wheels; where it cannot be installed, or with
``SENTINEL_KERNELS=numpy`` in the environment, the numpy path runs instead and gives the same
numbers.

numba is imported on the first scan, never at package import, so ``sentinel --help`` does not
pay for it; each kernel is compiled once per machine and cached on disk (numba's
``cache=True``: next to the package when writable, else in the user's cache directory). Loading
the cached kernels still costs ~0.6 CPU-s and ~120 MB once per process, so commands whose
per-scan work is small next to their I/O keep the numpy path (:func:`set_default`).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from types import ModuleType
from typing import TypeVar

__all__ = ["BACKENDS", "backend", "compiled", "on_both", "set_default", "use", "warm"]

T = TypeVar("T")

BACKENDS = ("auto", "numba", "numpy")
_ENV = "SENTINEL_KERNELS"

_UNSET = object()
_module: object = _UNSET  # the kernels module, None (numpy path) or _UNSET (not decided yet)
_forced: str | None = None  # set by use()
_default = "auto"  # what "auto" means in this process (set_default)


def _choice() -> str:
    if _forced is not None:
        return _forced
    choice = os.environ.get(_ENV, "auto").strip().lower() or "auto"
    choice = choice if choice in BACKENDS else "auto"
    return _default if choice == "auto" else choice


def set_default(choice: str) -> None:
    """What "auto" (no ``SENTINEL_KERNELS`` in the environment) means from now on; call it
    before the first scan. A command whose per-scan work is small next to its I/O (bag
    scoring: ~0.2 CPU-s per minute of bag saved against ~0.6 CPU-s and ~120 MB of numba
    start-up) sets "numpy"; the environment variable still overrides it."""
    global _default, _module  # noqa: PLW0603 (process-wide policy, like the cache above)
    if choice not in BACKENDS:
        raise ValueError(f"unknown kernel backend {choice!r}; expected one of {BACKENDS}")
    _default = choice
    _module = _UNSET


def compiled() -> ModuleType | None:
    """The compiled kernels module, or None when the numpy path is to be used (cheap: called
    on every scan)."""
    module = _module
    if module is _UNSET:
        module = _load()
    return module  # type: ignore[return-value]


def _load() -> ModuleType | None:
    global _module  # noqa: PLW0603 (a module-level cache read on every scan)
    module = None
    choice = _choice()
    if choice != "numpy":
        try:
            from . import kernels_numba as module  # lazy: numba takes ~0.3 s to import
        except ImportError:
            if choice == "numba":
                raise
            module = None
    _module = module
    return module


def backend() -> str:
    """"numba" or "numpy": what the hot paths run on in this process."""
    return "numba" if compiled() is not None else "numpy"


@contextmanager
def use(choice: str) -> Iterator[None]:
    """Run a block with the given backend ("numba", "numpy" or "auto"); for tests and
    benchmarks that compare the two paths in one process."""
    if choice not in BACKENDS:
        raise ValueError(f"unknown kernel backend {choice!r}; expected one of {BACKENDS}")
    global _forced, _module
    saved = (_forced, _module)
    _forced, _module = choice, _UNSET
    try:
        yield
    finally:
        _forced, _module = saved


def on_both(fn: Callable[[], T]) -> tuple[T, T]:
    """(fn() on the compiled kernels, fn() on the numpy path): to check on a machine that the
    two give the same results (tests, benchmarks). Needs numba."""
    with use("numba"):
        fast = fn()
    with use("numpy"):
        slow = fn()
    return fast, slow


def warm() -> str:
    """Load the compiled kernels the scoring path uses (from the on-disk cache, compiling them
    on a machine's first run), so that the first real scan does not wait for it. A long-lived
    process (the live node) calls this at start-up; returns the backend in use.

    Covers the signatures real inputs have: float32 ranges and 16UC1 / 32FC1 depth images,
    both writable and read-only (messages deserialised from a buffer are read-only).
    """
    k = compiled()
    if k is None:
        return "numpy"
    import numpy as np

    from ..params import GateParams
    from ..types import CameraModel, DepthFrame, GateState, Scan, Transform
    from .cross_modal import CrossModalScorer
    from .detectors.sector import local_inconsistency
    from .gate import adapt_ranges
    from .geometric import score_geometric

    cam = CameraModel(k=np.array([[4.0, 0, 3.5], [0, 4.0, 2.5], [0, 0, 1]]), width=8, height=6)
    opt = np.eye(4)
    opt[:3, :3] = [[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]]
    scorer = CrossModalScorer(None, cam, Transform(opt, "camera", "laser"))
    for readonly in (False, True):
        ranges = np.full(16, 2.0, dtype=np.float32)
        images = (np.full((6, 8), 2000, np.uint16), np.full((6, 8), 2.0, np.float32))
        if readonly:
            for a in (ranges, *images):
                a.flags.writeable = False
        scan = Scan(ranges=ranges, angle_min=-0.4, angle_increment=0.05, range_min=0.1,
                    range_max=10.0, stamp_ns=0)
        valid = score_geometric(scan)[1]
        local_inconsistency(ranges, valid, 0.05, 2, 3.0, 0.01, 0.01, 0.03)
        adapt_ranges(GateState.DEGRADED, ranges, valid, GateParams(), np.random.default_rng(0))
        k.beam_disagree(ranges, valid, np.full(16, 1.0), np.full(16, 0.5), 0.3, 0.1, 0.0, 0.0,
                        -0.4, 0.05)
        for image, encoding in zip(images, ("16UC1", "32FC1"), strict=True):
            frame = DepthFrame(image=image, encoding=encoding, stamp_ns=0)
            scorer.score(scan, valid, frame)
            scorer.compare(scan, valid, frame)
    from .detectors.localizability import warm as warm_localizability
    from .map_kernels import warm as warm_map

    warm_localizability()
    warm_map()
    from .odom_grid import warm as warm_odom_grid

    warm_odom_grid()
    return "numba"
