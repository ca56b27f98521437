"""The gate's compiled kernel: the DEGRADED output's noise added in one pass (:mod:`.gate`
calls it through :func:`.kernels.compiled`).

Every kernel performs the same IEEE-754 operations in the same order as the numpy path it
replaces (see :mod:`.kernels_numba` for the rules), so the results are bit-identical.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["degrade"]


@njit(cache=True, nogil=True, error_model="numpy")
def degrade(ranges, valid, noise):
    """The gate's DEGRADED output: a float32 copy of `ranges` with noise[j] added to the j-th
    valid beam, in float64 and rounded to float32 once (numpy's
    ``out[valid] = ranges[valid].astype(float64) + noise`` in one pass)."""
    n = ranges.shape[0]
    out = np.empty(n, dtype=np.float32)
    j = 0
    for i in range(n):
        if valid[i]:
            out[i] = np.float32(np.float64(ranges[i]) + noise[j])
            j += 1
        else:
            out[i] = np.float32(ranges[i])
    return out

