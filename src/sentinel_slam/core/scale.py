"""Scale-aware variance term and online dispersion baseline for real buildings.

The paper's variance score ``s = max(0, 1 - var(B_valid) / var_max)`` uses ``var_max = 2 m^2``,
set in a 1.85 m x 2.45 m arena whose clean scans have var ~0.2 m^2. A corridor or a hall has
var 5-60 m^2 by geometry alone, so s = 0 on nearly every clean scan. Two remedies, both off in
the ``paper`` profile (which stays the paper's formula bit for bit):

Dispersion models (``geometric.variance_model``), the statistic q compared with a limit:

- ``absolute``: q = var(b) [m^2], limit ``var_max`` (the paper).
- ``log``: q = var(ln b) [-] over the valid beams. Multiplying every range by a constant (a
  bigger room of the same shape) adds a constant to ln b and leaves q unchanged.
- ``relative``: q = var(b) / mean(b)^2 [-], the squared coefficient of variation.

For small dispersion both dimensionless forms equal var(b)/mean(b)^2 to first order (delta
method), so one limit ``rel_var_max`` serves both: the paper's var_max expressed in the scan's
own scale.

Validity floor (``geometric.validity_floor`` f): the validity term is ``min(1, v / f)``; f = 1
is the paper's plain v. Clean buildings lose a few beams to open space beyond the sensor's
reach; f is the validity a clean scan of the environment reaches.

Online baseline (``adaptation.*``, :class:`DispersionBaseline`): the limit becomes
``max(configured limit, margin x baseline)``, where the baseline is the median dispersion of the
scans accepted in the first ``warmup_s`` of the run, then optionally a slow robust running
estimate (time constant ``tau_s``). It only ever loosens the configured limit, so where the
configured limit already suits the environment (the paper's arena) nothing changes. Learning
is frozen while something looks wrong (:func:`may_learn`).

Pure numpy; no I/O.
"""

from __future__ import annotations

import math

import numpy as np

from ..params import AdaptationParams, GeometricParams
from ..types import GateState

__all__ = [
    "VARIANCE_MODELS",
    "DispersionBaseline",
    "dispersion_rows",
    "may_learn",
    "model_limit",
    "validity_term",
    "variance_score",
]

VARIANCE_MODELS = ("absolute", "log", "relative")

# One running update may move the baseline by at most this factor (before the time-constant
# weight): a Huber-type robust location estimate in the log domain, so a burst of odd scans
# cannot drag the baseline far, while a lasting change of environment still gets through.
_MAX_STEP = math.log(2.0)
# Warm-up keeps at most this many samples (the earliest ones): enough for a stable median.
_WARMUP_CAP = 4096
_TINY = 1e-12


def model_limit(params: GeometricParams) -> float:
    """The configured limit in the model's units: var_max [m^2] or rel_var_max [-]."""
    return float(params.var_max if params.variance_model == "absolute" else params.rel_var_max)


def dispersion_rows(
    x: np.ndarray, valid: np.ndarray, var: np.ndarray, model: str
) -> np.ndarray:
    """Dispersion statistic q per row of an (S, N) float64 block.

    `valid` is the (S, N) valid mask and `var` the rows' population variance of the valid
    beams [m^2] (what the absolute model uses as is). The dimensionless models use the valid
    beams with b > 0 (ln and a ratio of means need positive ranges; a message's range_min >= 0
    makes every valid beam positive); with fewer than two of them q = +inf, so s = 0.
    """
    if model == "absolute":
        return var
    if model not in VARIANCE_MODELS:
        raise ValueError(f"unknown variance model {model!r}")
    pos = valid & (x > 0.0)
    n = np.count_nonzero(pos, axis=1)
    n_safe = np.maximum(n, 1)
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        if model == "log":
            y = np.log(np.where(pos, x, 1.0))
            mean = np.where(pos, y, 0.0).sum(axis=1) / n_safe
            d = np.where(pos, y - mean[:, None], 0.0)
            q = (d * d).sum(axis=1) / n_safe
        else:
            mean = np.where(pos, x, 0.0).sum(axis=1) / n_safe
            d = np.where(pos, x - mean[:, None], 0.0)
            q = ((d * d).sum(axis=1) / n_safe) / (mean * mean)
    q = np.where(np.isnan(q), np.inf, q)
    return np.where(n >= 2, q, np.inf)


def variance_score(q: np.ndarray, limit: float | np.ndarray, n_valid: np.ndarray) -> np.ndarray:
    """s = max(0, 1 - q / limit), and 0 with fewer than two valid beams (the paper's form)."""
    with np.errstate(over="ignore", invalid="ignore"):
        return np.where(n_valid >= 2, np.maximum(0.0, 1.0 - q / limit), 0.0)


def validity_term(v: np.ndarray, floor: float) -> np.ndarray:
    """min(1, v / floor); exactly v for floor = 1 (the paper)."""
    if floor == 1.0:
        return v
    return np.minimum(1.0, v / floor)


def may_learn(
    *,
    params: AdaptationParams,
    warming: bool,
    usable: bool,
    validity: float,
    gate: GateState,
    r_cross: float | None,
) -> bool:
    """Whether a scan may teach the baseline.

    Never from a scan that could not be scored (`usable` False: malformed, no valid beams),
    one with validity below ``freeze_below_validity`` (glass lets beams through: a failure
    shows as lost beams), while the gate is in REJECT, or while a camera's R_cross (None in
    LiDAR-only mode; a stale value counts as 0) is below ``freeze_below_cross`` (the depth
    camera disagrees: reflective failures). After warm-up, with ``freeze_when_degraded``,
    only scans the gate passed.
    """
    if not usable or not math.isfinite(validity) or validity < params.freeze_below_validity:
        return False
    if gate is GateState.REJECT:
        return False
    if r_cross is not None and not r_cross >= params.freeze_below_cross:
        return False
    return not (not warming and params.freeze_when_degraded and gate is not GateState.PASS)


class DispersionBaseline:
    """Learns the environment's typical dispersion and loosens the variance limit to it.

    Call :meth:`limit` before scoring a scan and :meth:`observe` after its verdict. Stamps are
    integer nanoseconds of the clock that drives the engine; stamps that go backwards neither
    end the warm-up early nor give a running update negative weight.
    """

    def __init__(self, params: AdaptationParams, base_limit: float) -> None:
        self.params = params
        self.enabled = bool(params.enabled)
        self.base_limit = float(base_limit)
        self.margin = float(params.margin)
        self.warmup_ns = round(float(params.warmup_s) * 1e9)
        self.tau_ns = round(float(params.tau_s) * 1e9)
        self._t0: int | None = None
        self._t_max: int | None = None
        self._t_learn: int | None = None
        self._samples: list[float] = []
        self._baseline: float | None = None
        self._warming = True
        self.learned = 0

    @property
    def warming(self) -> bool:
        """True until warm-up has ended with at least one accepted sample."""
        return self._warming

    @property
    def baseline(self) -> float | None:
        """The learned typical dispersion (model units), None before any accepted sample."""
        return self._baseline

    def limit(self) -> float:
        """The limit to score the next scan with: max(configured, margin x baseline)."""
        if not self.enabled or self._baseline is None:
            return self.base_limit
        return max(self.base_limit, self.margin * self._baseline)

    def observe(self, stamp_ns: int, q: float, *, learn: bool) -> None:
        """Account for one scored scan with dispersion `q`; learn from it if `learn`."""
        if not self.enabled:
            return
        t = int(stamp_ns)
        if self._t0 is None:
            self._t0 = t
            self._t_max = t
        elif t > self._t_max:  # type: ignore[operator]
            self._t_max = t
        q = float(q)
        if self._warming:
            if learn and math.isfinite(q) and q >= 0.0:
                if len(self._samples) < _WARMUP_CAP:
                    self._samples.append(q)
                self._baseline = float(np.median(np.asarray(self._samples)))
                self._t_learn = t
                self.learned += 1
            if self._samples and self._t_max - self._t0 >= self.warmup_ns:  # type: ignore[operator]
                self._warming = False
                self._samples = []
            return
        if self.tau_ns <= 0 or not learn or not math.isfinite(q) or self._baseline is None:
            return
        dt = max(0, t - (self._t_learn if self._t_learn is not None else t))
        self._t_learn = max(t, self._t_learn if self._t_learn is not None else t)
        if dt == 0:
            return
        weight = -math.expm1(-dt / self.tau_ns)
        step = math.log(max(q, _TINY)) - math.log(max(self._baseline, _TINY))
        step = min(max(step, -_MAX_STEP), _MAX_STEP)
        self._baseline = self._baseline * math.exp(weight * step)
        self.learned += 1
