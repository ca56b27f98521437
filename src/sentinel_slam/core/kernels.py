"""Which implementation the per-scan hot paths use: compiled kernels or numpy.

The compiled kernels (:mod:`.kernels_numba`) replace the per-call interpreter and numpy overhead
of R_geo, R_cross's projection and window median and the sector score's local median; the
results are bit-identical to the numpy path (same operations, same order; tested). numba is
a dependency wherever it publishes wheels; where it cannot be installed, or with
``SENTINEL_KERNELS=numpy`` in the environment, the numpy path runs instead and gives the same
numbers.

numba is imported on the first scan, never at package import, so ``sentinel --help`` does not
pay for it; each kernel is compiled once per machine and cached on disk (numba's
``cache=True``: next to the package when writable, else in the user's cache directory).
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from types import ModuleType

__all__ = ["BACKENDS", "backend", "compiled", "use"]

BACKENDS = ("auto", "numba", "numpy")
_ENV = "SENTINEL_KERNELS"

_state: dict[str, object] = {"choice": None, "module": None, "loaded": False}


def _choice() -> str:
    choice = _state["choice"]
    if choice is None:
        choice = os.environ.get(_ENV, "auto").strip().lower() or "auto"
        if choice not in BACKENDS:
            choice = "auto"
        _state["choice"] = choice
    return str(choice)


def compiled() -> ModuleType | None:
    """The compiled kernels module, or None when the numpy path is to be used."""
    if _state["loaded"]:
        return _state["module"]  # type: ignore[return-value]
    module = None
    if _choice() != "numpy":
        try:
            from . import kernels_numba as module
        except ImportError:
            if _choice() == "numba":
                raise
            module = None
    _state["module"] = module
    _state["loaded"] = True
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
    saved = dict(_state)
    _state.update(choice=choice, module=None, loaded=False)
    try:
        yield
    finally:
        _state.clear()
        _state.update(saved)
