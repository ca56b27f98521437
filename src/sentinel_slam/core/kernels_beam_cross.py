"""The per-beam cross-modal detector's compiled kernel: the held camera view against a later
scan (:mod:`.detectors.beam_cross` calls it; the numpy path is ``BeamCross.disagree`` and its
counts).

Every kernel performs the same IEEE-754 operations in the same order as the numpy path it
replaces (see :mod:`.kernels_numba` for the rules), so the results are bit-identical.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["beam_disagree"]


@njit(cache=True, nogil=True, error_model="numpy")
def beam_disagree(ranges, valid, r_cam, dz, threshold_m, bx, by, moved_m, angle_min,
                  angle_increment):
    """BeamCross.disagree with its parallax zones, and the two counts the detector reports,
    in one pass: (flags (N,) bool, flagged beams, valid beams the camera covers). The same
    float64 operations in the same order (ranges widened first), so the same flags."""
    n = ranges.shape[0]
    out = np.zeros(n, dtype=np.bool_)
    n_dis = 0
    n_cmp = 0
    for i in range(n):
        rc = r_cam[i]
        if valid[i]:
            if math.isfinite(rc):
                n_cmp += 1
            if abs(np.float64(ranges[i]) - rc) * abs(dz[i]) >= threshold_m:
                out[i] = True
                n_dis += 1
    if n_dis == 0 or n < 2 or angle_increment == 0.0:
        return out, n_dis, n_cmp
    # parallax_zone: beams within w of an occlusion edge (a jump of more than threshold_m)
    mark = np.zeros(n + 1, dtype=np.int64)
    inc_abs = abs(angle_increment)
    for j in range(n - 1):
        if not (valid[j] and valid[j + 1]):
            continue
        a, b = np.float64(ranges[j]), np.float64(ranges[j + 1])
        if not abs(b - a) > threshold_m:
            continue
        near, far = (a, b) if a <= b else (b, a)
        theta = angle_min + (j + 0.5) * angle_increment
        base = abs(bx * math.sin(theta) - by * math.cos(theta)) + moved_m
        w = np.int64(math.ceil(base * (1.0 / near - 1.0 / far) / inc_abs)) + 1
        mark[min(max(j + 1 - w, 0), n)] += 1
        mark[min(max(j + 1 + w, 0), n)] -= 1
    run = 0
    for i in range(n):
        run += mark[i]
        if run > 0 and out[i]:
            out[i] = False
            n_dis -= 1
    return out, n_dis, n_cmp
