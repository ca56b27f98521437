"""Infrastructure faults: USB dropouts of the LiDAR (explicit gaps and random Poisson stalls)."""

from __future__ import annotations

import math

import numpy as np

from ..errors import InputError
from .world import FaultSpec

__all__ = ["dropout_windows", "parse_dropout", "scans_kept"]


def dropout_windows(
    faults: FaultSpec, duration_s: float, rng: np.random.Generator
) -> list[tuple[float, float]]:
    """All dropout windows (start_s, length_s) of a run: the explicit ones, then random stalls.

    Stalls arrive as a Poisson process of `stall_rate_per_min`, lengths uniform in
    `stall_length_s` (USB bus contention [E]).
    """
    windows = [(float(a), float(b)) for a, b in faults.dropouts]
    if faults.stall_rate_per_min > 0:
        n = int(rng.poisson(faults.stall_rate_per_min * duration_s / 60.0))
        starts = np.sort(rng.uniform(0.0, duration_s, n))
        lengths = rng.uniform(*faults.stall_length_s, n)
        windows += [(float(a), float(b)) for a, b in zip(starts, lengths, strict=True)]
    return windows


def scans_kept(t_rel_s: np.ndarray, windows: list[tuple[float, float]]) -> np.ndarray:
    """Mask of scans (by stamp relative to the run start) that are published."""
    keep = np.ones(t_rel_s.shape, dtype=bool)
    for start, length in windows:
        keep &= ~((t_rel_s >= start) & (t_rel_s < start + length))
    return keep


def parse_dropout(text: str) -> tuple[float, float]:
    """'START:LEN' in seconds (CLI `--dropout`) -> (start_s, length_s)."""
    try:
        a, b = text.split(":")
        start, length = float(a), float(b)
    except ValueError:
        raise InputError(f"--dropout expects START:LEN in seconds, got {text!r}") from None
    if not (math.isfinite(start) and math.isfinite(length)) or start < 0 or length <= 0:
        raise InputError(f"--dropout needs START >= 0 and LEN > 0, got {text!r}")
    return start, length
