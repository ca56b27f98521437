"""Which implementation the simulator's hot paths use: its compiled kernels
(:mod:`.kernels_numba`) or numpy, by the package's kernel switch
(:mod:`sentinel_slam.core.kernels`: ``SENTINEL_KERNELS``, :func:`~sentinel_slam.core.kernels.use`).

Both give the same numbers. numba is imported on the first call that finds it allowed, never
at package import.
"""

from __future__ import annotations

from types import ModuleType

from ..core import kernels

__all__ = ["compiled"]


def compiled() -> ModuleType | None:
    """The simulator's compiled kernels module, or None when the numpy path is to be used
    (cheap: called per ray cast and per depth frame)."""
    if kernels.compiled() is None:
        return None
    from . import kernels_numba  # lazy: numba takes ~0.3 s to import

    return kernels_numba
