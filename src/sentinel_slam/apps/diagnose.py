"""Why a recording's scans were not passed: a diagnosis from the verdicts alone.

When more than half of a bag's scans leave the gate in DEGRADED or REJECT, the scores usually
say why: R = beta * R_geo + (1 - beta) * R_cross and R_geo = alpha * v' + (1 - alpha) * s, so
each not-passed scan's shortfall from 1 splits into a validity part, a variance part and a
camera part, and a scan whose own R passes while the gate does not is held by the gate's
hysteresis. The largest part over the not-passed scans names the likely cause, with the advice
that goes with it (e.g. the paper profile's var_max in a building larger than its arena).

Pure: verdicts and parameters in, text out; the summary printers call it with one line.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np

from ..params import Params
from ..types import GateState, Verdict, VerdictKind

__all__ = ["Diagnoser", "Diagnosis", "diagnose"]

# More than this share of a bag's scans not passed earns a warning.
WARN_SHARE = 0.5
# A part of the shortfall is named when it is the largest for at least this share of the
# not-passed scans (the largest one is always named).
ALSO_SHARE = 0.25
# The variance term counts as "at 0" below this value.
S_ZERO = 0.05

# Statistics are kept in a uniform reservoir of this many values: constant memory on any bag.
RESERVOIR = 4096

_LIDAR_ONLY = "lidar-only"
_STALE = "stale cross"
_NO_DEPTH = "no depth yet"
# Reasons that do not mean the scan itself could not be read.
_SOFT = frozenset({_LIDAR_ONLY, _STALE, _NO_DEPTH, "few comparable", "timeout"})


@dataclass(frozen=True)
class Diagnosis:
    """The outcome: counts, and the lines to print (empty when most scans passed)."""

    scans: int
    not_passed: int
    ticks: int
    causes: tuple[str, ...] = ()
    lines: tuple[str, ...] = field(default=())

    @property
    def share_not_passed(self) -> float:
        return self.not_passed / self.scans if self.scans else 0.0


class _Reservoir:
    """A uniform sample of at most RESERVOIR values (seeded: the same bag, the same sample)."""

    def __init__(self, seed: int) -> None:
        self.values: list[float] = []
        self.seen = 0
        self.rng = np.random.default_rng(seed)

    def add(self, x: float) -> None:
        self.seen += 1
        if len(self.values) < RESERVOIR:
            self.values.append(x)
            return
        j = int(self.rng.integers(self.seen))
        if j < RESERVOIR:
            self.values[j] = x

    def median(self) -> float:
        return float(np.median(self.values)) if self.values else math.nan

    def share_at_most(self, limit: float) -> float:
        return float(np.mean(np.asarray(self.values) <= limit)) if self.values else 0.0


class Diagnoser:
    """Accumulates verdicts in constant memory and diagnoses them.

    Args:
        params: the parameters the verdicts were scored with.
    """

    def __init__(self, params: Params) -> None:
        self.params = params
        self.scans = 0
        self.ticks = 0
        self.blame: Counter[str] = Counter()
        self.validity, self.s, self.variance, self.n_compare, self.r_cross = (
            _Reservoir(seed) for seed in range(5))
        self.reasons: Counter[str] = Counter()
        self.not_passed = 0
        self.cross_scans = 0

    def add(self, v: Verdict) -> None:
        """Take one verdict (watchdog ticks are counted, not diagnosed)."""
        if v.kind is VerdictKind.WATCHDOG:
            self.ticks += 1
            return
        self.scans += 1
        reasons = [r for r in v.reason.split("; ") if r]
        cross = _LIDAR_ONLY not in reasons
        self.cross_scans += cross
        if v.gate is GateState.PASS:
            return
        self.not_passed += 1
        hard = [r for r in reasons if r not in _SOFT]
        if hard:
            self.reasons[hard[0]] += 1
            self.blame["malformed"] += 1
            return
        if v.r > self.params.gate.pass_above:
            self.blame["hysteresis"] += 1
            return
        g, beta = self.params.geometric, self.params.fusion.beta
        alpha = g.alpha
        vt = min(1.0, v.validity / g.validity_floor)
        # s from R_geo = alpha v' + (1 - alpha) s (exact: the verdict carries both)
        s = (v.r_geo - alpha * vt) / (1.0 - alpha) if alpha < 1.0 else math.nan
        w_geo = beta if cross else 1.0
        parts = {
            "validity": w_geo * alpha * (1.0 - vt),
            "variance": w_geo * (1.0 - alpha) * (1.0 - s) if math.isfinite(s) else 0.0,
            "camera": (1.0 - beta) * (1.0 - v.r_cross) if cross else 0.0,
        }
        self.blame[max(parts, key=parts.__getitem__)] += 1
        self.validity.add(v.validity)
        self.s.add(s)
        self.variance.add(v.variance)
        if cross:
            self.n_compare.add(float(v.n_compare))
            self.r_cross.add(v.r_cross)
            if _STALE in reasons or _NO_DEPTH in reasons:
                self.reasons[_STALE] += 1

    def result(self) -> Diagnosis:
        """The diagnosis of everything added so far."""
        if self.scans == 0 or self.not_passed <= WARN_SHARE * self.scans:
            return Diagnosis(self.scans, self.not_passed, self.ticks)
        ranked = [k for k, n in self.blame.most_common() if n > 0]
        named = [k for k in ranked if self.blame[k] >= ALSO_SHARE * self.not_passed] or ranked[:1]
        causes = tuple(self._explain(k) for k in named)
        head = (f"{100.0 * self.not_passed / self.scans:.1f}% of the {self.scans} scans were not "
                f"passed (gate degraded or reject) with profile {self.params.profile_label}")
        lines = [head, *causes]
        if self.ticks and self.ticks >= 0.1 * (self.scans + self.ticks) and \
                "hysteresis" not in named:
            lines.append(self._explain("timeouts"))
        return Diagnosis(self.scans, self.not_passed, self.ticks, causes, tuple(lines))

    # ------------------------------------------------------------------ the explanations

    def _share(self, key: str) -> str:
        return f"{100.0 * self.blame[key] / self.not_passed:.0f}%"

    def _explain(self, key: str) -> str:
        p = self.params
        g = p.geometric
        if key == "variance":
            s_zero = self.s.share_at_most(S_ZERO)
            if g.variance_model == "absolute":
                med = self.variance.median()
                return (f"the variance term is at 0 on {100 * s_zero:.0f}% of them (median range "
                        f"variance {med:.3g} m^2 against var_max = {g.var_max:g} m^2): this looks "
                        f"like a building larger than the paper's arena; the {p.profile_label} "
                        f"profile's var_max = {g.var_max:g} m^2 is the cause; use --profile "
                        "deployment or sentinel calibrate")
            med_s = self.s.median()
            return (f"the variance term is low ({self._share(key)} of them lose most to it; "
                    f"median s {med_s:.2f}, 0 on {100 * s_zero:.0f}%): these ranges vary more "
                    f"than rel_var_max = {g.rel_var_max:g} allows; if the recording is clean, "
                    "sentinel calibrate learns this building's limit")
        if key == "validity":
            med = self.validity.median()
            return (f"few valid beams ({self._share(key)} of them; median validity {med:.2f}): "
                    "beams lost to open space beyond range_max, a no-return code inside the range "
                    "limits, glass, or wrong limits; a robot preset (--preset) sets the sensor's "
                    "limits, and sentinel calibrate learns a validity floor for open buildings")
        if key == "camera":
            nc = self.n_compare.median() if self.n_compare.values else 0.0
            rc = self.r_cross.median()
            n_min = p.cross_modal.n_min
            if self.reasons.get(_STALE, 0) >= 0.5 * self.blame[key]:
                return (f"R_cross is stale or missing on most of them ({self._share(key)}): the "
                        "depth frames stopped, are stamped far from the scans, or arrive late; "
                        "check the depth topic's rate and clock, or use --lidar-only")
            if nc < n_min:
                return (f"R_cross is low with few comparable beams ({self._share(key)} of them; "
                        f"median {nc:.0f} compared, {n_min} needed): the camera does not see the "
                        "laser's beams: the laser -> camera extrinsic (/tf_static or "
                        "extrinsic.*) or the depth / camera_info topic is wrong; --lidar-only "
                        "scores without the camera")
            return (f"the depth camera disagrees with the laser ({self._share(key)} of them; "
                    f"median R_cross {rc:.2f} over {nc:.0f} compared beams): a wrong extrinsic "
                    "(rotation or offset), depth in the wrong unit, or clocks out of step; glass "
                    "and mirrors do this only where they are")
        if key == "hysteresis":
            after = (f"after {self.ticks} timeout verdicts" if self.ticks
                     else "in REJECT after a run of low scores")
            return (f"{self._share(key)} of them passed on their own score but the gate was "
                    f"still held {after}: the gate needs gate.restore_after good frames to leave "
                    "REJECT; give its hysteresis in seconds (as the deployment profile does), or "
                    "raise watchdog.timeout_periods for a slow or decimated recording")
        if key == "malformed":
            reason, _n = self.reasons.most_common(1)[0] if self.reasons else ("", 0)
            return (f"{self._share(key)} of them could not be interpreted"
                    + (f" ('{reason}')" if reason else "")
                    + ": check the driver's LaserScan fields (ranges, angles, range limits)")
        # timeouts
        return (f"{self.ticks} timeout verdicts (no scan for the watchdog's timeout): the LiDAR "
                "stalled (USB) or the recording dropped scans; raise watchdog.timeout_periods "
                "if the recording is decimated")


def diagnose(verdicts: Iterable[Verdict], params: Params) -> Diagnosis:
    """Diagnose a sequence of verdicts scored with `params` (see the module docstring)."""
    d = Diagnoser(params)
    for v in verdicts:
        d.add(v)
    return d.result()
