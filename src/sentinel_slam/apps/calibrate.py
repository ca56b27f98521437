"""Learn the environment-dependent constants from recordings the user declares clean.

The paper set var_max = 2 m^2 and the gate thresholds in a 1.85 m x 2.45 m arena. In another
environment the same scans score differently by geometry alone, so ``sentinel calibrate`` reads
clean bags, scores every scan with the base profile, and learns, for a stated false-alarm
target FA (the share of clean scans the gate may fail to pass):

1. Validity floor f = the FA/2 quantile of the clean validity ratio v (1 if that is 1):
   clean scans lose beams to open space beyond the sensor's reach; at least 1 - FA/2 of them
   then get full validity credit.
2. Variance limit L (``var_max`` for the absolute model, ``rel_var_max`` for the dimensionless
   ones) = max(margin x median clean dispersion, the 1 - FA/2 quantile of it). The margin is
   ``adaptation.margin`` (8: the paper's var_max over the median variance of its clean arena
   scans, R_geo = 0.95 at v ~ 1 <=> var ~ 0.25 m^2), so the environment's clean scans sit where
   the paper's clean scans sat; the quantile keeps s > 0 for 1 - FA/2 of them.
3. ``gate.pass_above`` t = the highest threshold for which the one-sided 95% Clopper-Pearson
   upper bound of P(R <= t) on the clean scores stays <= FA (the midpoint between the two
   order statistics around the allowed count), capped at the base profile's pass_above. The
   cap is the default because a threshold fitted to one building's clean scores is too strict
   for the next building (measured on the two real recordings: tightened on one building, the
   other lost 3.6-12.4% of its clean scans; capped, 0-2%). The calibration may loosen the
   gate where the clean data need it, never tighten it. With ``tighten=True``
   (``--tighten``) t is not capped: the gate is as strict as the clean data allow, and the
   target holds with 95% confidence for scans like the training ones, in that building only.
4. ``gate.reject_below`` = min(t / 2, the same bound at FA / 10): the paper's ratio (0.3 / 0.6)
   unless clean scores reach that low.
5. ``watchdog.timeout_periods`` = at least 10, the paper's 1 s timeout at its 10 Hz scan rate
   (identical to the paper for a 10 Hz LiDAR, and no dropout between every pair of scans of a
   slower recording). Not learned from the gaps: a long silence in a clean recording is still
   a silence, and the report says how many the watchdog saw.

R is recomputed from each scan's (v, dispersion, R_cross), which the constants do not change
and every verdict carries, and the gate is replayed with the watchdog ticks where they fell
(:mod:`.calibration_data`, by the engine's formulas and gate rules). The reported
expected false-alarm rate is the share of clean scans the gate does not pass when the training
bags are run through the engine with the learned file; with several bags it is also estimated
leave-one-bag-out (learn on the others, measure on the one left out), which is what a new
recording should expect. With bags from different buildings that is the cross-building
rate; the report prints it next to the in-building (training) one. A calibrated file belongs to
the building it was learned in.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..atomic import atomic_file, check_output
from ..core.scale import model_limit
from ..errors import InputError
from ..params import Params, dump_params
from .calibration_data import (
    BagStats,
    Log,
    VerdictCollector,
    collect,
    engine_share,
    not_passed_share,
    pooled_share,
    replay,
    scores,
)

__all__ = [
    "BagStats",
    "Calibration",
    "VerdictCollector",
    "calibrate",
    "collect",
    "confident_threshold",
    "learn",
    "not_passed_share",
    "replay",
    "scores",
    "upper_bound",
    "write_calibration",
]

CONFIDENCE = 0.95
REJECT_RATIO = 0.5  # the paper's reject_below / pass_above = 0.3 / 0.6
TIMEOUT_PERIODS = 10.0  # the paper's timeout (1 s) in periods of its 10 Hz LiDAR


# --------------------------------------------------------------------------- learning


def upper_bound(m: int, n: int, confidence: float = CONFIDENCE) -> float:
    """One-sided Clopper-Pearson upper bound of a rate seen `m` times in `n` trials (the
    false-alarm bound a calibrated threshold is held to)."""
    from scipy.stats import beta

    if m >= n:
        return 1.0
    return float(beta.ppf(confidence, m + 1, n - m))


def confident_threshold(
    values: np.ndarray, target: float, confidence: float = CONFIDENCE
) -> tuple[float, int, float]:
    """Highest t with the `confidence` upper bound of P(value <= t) at most `target`.

    Returns (t, m, bound): m training values are <= t. t is the midpoint between the m-th
    and (m+1)-th smallest value (0 and the smallest value when m = 0).
    """
    x = np.sort(np.asarray(values, dtype=np.float64))
    n = x.size
    if n == 0:
        raise InputError("no clean scans to calibrate from")
    m = 0
    while m + 1 < n and upper_bound(m + 1, n, confidence) <= target:
        m += 1
    # ties: all values equal to x[m] would fall at or below a threshold placed on them
    lo = x[m - 1] if m > 0 else 0.0
    hi = x[m]
    t = 0.5 * (lo + hi)
    m_eff = int(np.count_nonzero(x <= t))
    return float(t), m_eff, upper_bound(m_eff, n, confidence)


@dataclass
class Calibration:
    """What `sentinel calibrate` learned, and how well it is expected to do."""

    params: Params
    base: Params
    false_alarm: float
    bags: list[str]
    scans: int
    validity_floor: float
    limit: float
    limit_key: str
    pass_above: float
    reject_below: float
    pass_bound: float
    dispersion_median: float
    dispersion_q: float
    validity_q: float
    training: dict[str, float] = field(default_factory=dict)
    held_out: dict[str, dict[str, float]] = field(default_factory=dict)
    base_share: dict[str, float] = field(default_factory=dict)
    tightened: bool = False
    median_spacing_s: float = math.nan
    watchdog_ticks: int = 0
    warnings: list[str] = field(default_factory=list)

    @property
    def held_out_mean(self) -> float:
        """Mean leave-one-bag-out share of clean scans not passed (NaN with one bag)."""
        if not self.held_out:
            return math.nan
        return float(np.mean([v["total"] for v in self.held_out.values()]))

    def report(self) -> str:
        """The human-readable summary printed by ``sentinel calibrate``."""
        g = self.base.geometric
        unit = "m^2" if g.variance_model == "absolute" else "(dimensionless)"
        fa = self.false_alarm
        lines = [
            f"calibrated from {self.scans} clean scans in {len(self.bags)} bag(s): "
            + ", ".join(self.bags),
            f"base profile    {self.base.profile_label} (variance model {g.variance_model})",
            f"target          at most {100 * fa:.1f}% of clean scans not passed",
            f"validity floor  {self.validity_floor:.4f}  (the {100 * fa / 2:.1f}% quantile of "
            f"clean validity; base {g.validity_floor:g})",
            f"{self.limit_key:<15s} {self.limit:.4g} {unit}  (margin "
            f"{self.base.adaptation.margin:g} x median {self.dispersion_median:.4g}, at least "
            f"the {100 * (1 - fa / 2):.1f}% quantile {self.dispersion_q:.4g}; base "
            f"{model_limit(g):g})",
            f"pass_above      {self.pass_above:.4f}  (95% upper bound of clean R <= it: "
            f"{100 * self.pass_bound:.2f}%; base {self.base.gate.pass_above:g}; "
            + ("learned freely, --tighten)" if self.tightened
               else "never above the base without --tighten)"),
            f"reject_below    {self.reject_below:.4f}  (base {self.base.gate.reject_below:g})",
        ]
        if self.base_share:
            lines.append(
                f"base profile    {100 * self.base_share['total']:.1f}% of these clean scans "
                f"not passed before calibration"
            )
        t = self.training
        if t:
            lines.append(
                f"expected        {100 * t['total']:.1f}% of clean scans not passed on the "
                f"training bags ({100 * t['score']:.1f}% by their own score, "
                f"{100 * t['hysteresis']:.1f}% held in REJECT after a dropout)"
            )
        if self.held_out:
            parts = [f"{k} {100 * v['total']:.1f}%" for k, v in self.held_out.items()]
            lines.append(
                f"other building  {100 * self.held_out_mean:.1f}% of clean scans not passed, "
                "mean leave-one-bag-out (learned on the other bags, measured on the one left "
                "out; bags from different buildings make this the cross-building rate): "
                + ", ".join(parts))
        else:
            lines.append("other building  not estimated from one bag: give bags from two or "
                         "more buildings to see how the file transfers")
        lines.append("note            this file belongs to the building it was learned in; "
                     "elsewhere use the base profile or calibrate there")
        if math.isfinite(self.median_spacing_s):
            lines.append(
                f"scan spacing    median {self.median_spacing_s:.3g} s; "
                f"{self.watchdog_ticks} watchdog timeout verdicts in the clean data"
            )
        lines.extend(f"warning         {w}" for w in self.warnings)
        return "\n".join(lines)

    def to_yaml(self) -> str:
        """The parameter file: the learned profile with the report as a comment header."""
        head = "".join(f"# {line}\n" for line in self.report().splitlines())
        return ("# Learned by `sentinel calibrate`. This file belongs to the building it was "
                "learned in:\n# use the base profile, or calibrate again, elsewhere.\n"
                + head + dump_params(self.params))


def _learn_params(
    stats: Sequence[BagStats], base: Params, false_alarm: float, tighten: bool = False
) -> tuple[Params, dict[str, float]]:
    g = base.geometric
    v = np.concatenate([s.validity[s.scan_rows() & s.usable] for s in stats])
    q = np.concatenate([s.dispersion[s.scan_rows() & s.usable] for s in stats])
    q = q[np.isfinite(q)]
    if v.size == 0 or q.size == 0:
        raise InputError("no scorable clean scans (every scan is malformed or empty)")
    v_q = float(np.quantile(v, false_alarm / 2))
    floor = 1.0 if v_q >= 1.0 else v_q
    if floor <= 0.0:
        raise InputError("clean validity quantile is 0: these scans cannot be calibrated")
    q_med = float(np.median(q))
    q_hi = float(np.quantile(q, 1.0 - false_alarm / 2))
    limit = max(base.adaptation.margin * q_med, q_hi)
    if not limit > 0.0:
        raise InputError("clean dispersion is 0 on every scan: nothing to calibrate the "
                         "variance limit from")
    key = "geometric.var_max" if g.variance_model == "absolute" else "geometric.rel_var_max"
    shaped = base.with_values({key: limit, "geometric.validity_floor": floor})
    r_all = np.concatenate([scores(s, shaped)[s.scan_rows()] for s in stats])
    t, _m, bound = confident_threshold(r_all, false_alarm)
    if not 0.0 < t < 1.0:
        raise InputError(f"clean scores give no usable pass threshold (t = {t:.3f})")
    t_rej, _mr, _br = confident_threshold(r_all, false_alarm / 10.0)
    if not tighten and t > base.gate.pass_above:
        t = base.gate.pass_above
        bound = upper_bound(int(np.count_nonzero(r_all <= t)), r_all.size)
    reject = min(REJECT_RATIO * t, t_rej)
    learned = shaped.with_values({
        "gate.pass_above": t, "gate.reject_below": reject,
        "watchdog.timeout_periods": max(base.watchdog.timeout_periods, TIMEOUT_PERIODS),
    })
    info = {"validity_floor": floor, "limit": limit, "pass_above": t, "reject_below": reject,
            "pass_bound": bound, "q_med": q_med, "q_hi": q_hi, "v_q": v_q,
            "scans": float(v.size)}
    return learned, info


def learn(
    stats: Sequence[BagStats],
    base: Params,
    false_alarm: float = 0.05,
    *,
    tighten: bool = False,
) -> Calibration:
    """Learn the constants from the clean `stats` (see the module docstring; `tighten` lets
    pass_above rise above the base profile's)."""
    if not 0.0 < false_alarm < 0.5:
        raise InputError(f"--false-alarm must be in (0, 0.5), got {false_alarm}")
    if not stats:
        raise InputError("no clean recordings given")
    learned, info = _learn_params(stats, base, false_alarm, tighten)
    names = [s.name for s in stats]
    scans = sum(s.scans for s in stats)
    label = (f"{len(stats)} clean bag(s) ({', '.join(names)}), {scans} scans, false-alarm "
             f"target {false_alarm:g}, base {base.profile_label}")
    learned = learned.replace(calibration=label)
    g = base.geometric
    cal = Calibration(
        params=learned, base=base, false_alarm=false_alarm, bags=names, scans=scans,
        validity_floor=info["validity_floor"], limit=info["limit"],
        limit_key="var_max" if g.variance_model == "absolute" else "rel_var_max",
        pass_above=info["pass_above"], reject_below=info["reject_below"],
        pass_bound=info["pass_bound"], dispersion_median=info["q_med"],
        dispersion_q=info["q_hi"], validity_q=info["v_q"], tightened=tighten,
    )
    cal.training = pooled_share(stats, learned)
    cal.base_share = pooled_share(stats, base)
    if len(stats) >= 2:
        for i, held in enumerate(stats):
            rest = [s for j, s in enumerate(stats) if j != i]
            p_i, _ = _learn_params(rest, base, false_alarm, tighten)
            cal.held_out[held.name] = not_passed_share(held, p_i)
    spacing = np.concatenate([s.spacing_s for s in stats])
    if spacing.size:
        cal.median_spacing_s = float(np.median(spacing))
    cal.watchdog_ticks = int(sum(int(np.count_nonzero(s.is_tick)) for s in stats))
    if info["v_q"] < 0.5:
        cal.warnings.append(
            f"clean scans return only {100 * info['v_q']:.0f}% of their beams at the "
            f"{100 * false_alarm / 2:.1f}% quantile: lost beams (glass) will be hard to tell "
            "from this environment's normal"
        )
    if info["pass_bound"] > false_alarm:
        cal.warnings.append(
            f"with {scans} scans the false-alarm target cannot be met with 95% confidence "
            f"(bound {100 * info['pass_bound']:.1f}%): record more clean data"
        )
    if scans < 200:
        cal.warnings.append(f"only {scans} clean scans: the quantiles are rough")
    if cal.training and cal.training["hysteresis"] > false_alarm / 2:
        cal.warnings.append(
            "many clean scans are held in REJECT after watchdog dropouts: if the recordings "
            "were decimated, raise watchdog.timeout_periods, and give the gate's hysteresis "
            "in seconds (gate.reject_after_s / restore_after_s, as the deployment profile)"
        )
    return cal


def calibrate(
    bags: Sequence[str | Path],
    base: Params,
    false_alarm: float = 0.05,
    *,
    tighten: bool = False,
    lidar_only: bool = False,
    progress: bool | None = None,
    log: Log | None = None,
) -> Calibration:
    """Read the clean `bags`, learn the constants, and check them with the real engine."""
    if not 0.0 < false_alarm < 0.5:
        raise InputError(f"--false-alarm must be in (0, 0.5), got {false_alarm}")
    stats = collect(bags, base, lidar_only=lidar_only, progress=progress, log=log)
    cal = learn(stats, base, false_alarm, tighten=tighten)
    cal.training = engine_share(bags, cal.params, lidar_only=lidar_only, progress=progress)
    return cal


def write_calibration(cal: Calibration, out: str | Path, force: bool = False) -> Path:
    """Write the learned parameter file atomically (refusing an existing `out` unless forced)."""
    path = check_output(out, force)
    with atomic_file(path, force) as fh:
        fh.write(cal.to_yaml())
    return path
