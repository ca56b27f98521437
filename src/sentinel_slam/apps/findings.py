"""What a run found, in words: the mask per detector and why scans were not passed.

The score summary, the fleet report and the live status line all say the same things from the
same accumulator:

- per detector that flagged beams: how many beams, in how many scans, and when (the middle 80 %
  of the flagged beams, in seconds from the first verdict); the evidence grid adds the
  probable-glass cells it saw. "probable glass: 21,577 beams in 756 scans, mostly between 12
  and 40 s".
- every REJECT and DEGRADED share split by cause: the scan's own score (R below the gate's
  threshold), the gate holding REJECT after a dropout (the REJECT episode began with watchdog
  ticks) or after a run of low scores, a scan that does not fix its pose (localizability
  degrade); the watchdog's own ticks are counted apart.
- with a map, the share of the valid beams tested against it that are off it.

Constant memory: per detector, counts and a histogram of flagged beams per second of the run.
The result is a JSON-ready dict (kept in batch manifests); :func:`merge` pools several.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from typing import Any

from ..params import Params
from ..types import GateState, Verdict, VerdictKind

__all__ = ["Findings", "cause_lines", "detector_lines", "map_verdict", "merge", "short_status"]

GLASS_CELLS = "n_glass_cells"
# The flagged beams' time span quoted: from this quantile to its mirror image.
SPAN_Q = 0.1

CAUSES = {
    "own": "own score",
    "dropout": "gate held after a dropout",
    "held": "gate held after low scores",
    "pose": "scan does not fix its pose",
}


def _declared(name: str, what: str) -> str:
    """What detector `name` declares its flags mean (`finding`, or `finding_short` in a status
    line), for a reader who does not know the detector names; the name when it declares
    nothing or is not registered here (a fleet manifest from elsewhere)."""
    from ..core.detectors import REGISTRY

    entry = REGISTRY.get(name)
    return str(getattr(entry.cls, what, name)) if entry is not None else name


def _blank_detector() -> dict[str, Any]:
    return {"beams": 0, "scans": 0, "scored": 0, "valid_scored": 0, "masks": False,
            "per_s": {}, "glass_scans": 0, "glass_cells_max": 0}


class Findings:
    """Accumulates verdicts (in time order) into what was found; see the module docstring."""

    def __init__(self, params: Params) -> None:
        self.reject_below = float(params.gate.reject_below)
        self.pass_above = float(params.gate.pass_above)
        self.scans = 0
        self.ticks = 0
        self.t0_ns: int | None = None
        self.gate = {"pass": 0, "degraded": 0, "reject": 0}
        self.causes: dict[str, dict[str, int]] = {"degraded": {}, "reject": {}}
        self.tick_gate = {"pass": 0, "degraded": 0, "reject": 0}
        self.detectors: dict[str, dict[str, Any]] = {}
        self._episode: str | None = None  # what began the current REJECT: dropout / held
        self._prev_gate: GateState | None = None

    def add(self, v: Verdict) -> None:
        if self.t0_ns is None:
            self.t0_ns = int(v.stamp_ns)
        entering = v.gate is GateState.REJECT and self._prev_gate is not GateState.REJECT
        self._prev_gate = v.gate
        if v.kind is VerdictKind.WATCHDOG:
            self.ticks += 1
            self.tick_gate[v.gate.value] += 1
            if entering:
                self._episode = "dropout"
            return
        if entering:
            self._episode = "held"
        self.scans += 1
        g = v.gate.value
        self.gate[g] += 1
        if v.gate is GateState.REJECT:
            cause = "own" if v.r < self.reject_below else (self._episode or "held")
        elif v.gate is GateState.DEGRADED:
            cause = "own" if v.r <= self.pass_above else "pose"
        else:
            cause = ""
        if cause:
            c = self.causes[g]
            c[cause] = c.get(cause, 0) + 1
        if v.detection:
            self._add_detection(v)

    def _add_detection(self, v: Verdict) -> None:
        sec = str((int(v.stamp_ns) - int(self.t0_ns or 0)) // 1_000_000_000)
        for name, res in v.detection.items():  # type: ignore[union-attr]
            d = self.detectors.setdefault(name, _blank_detector())
            if math.isnan(res.score):
                continue
            d["scored"] += 1
            d["valid_scored"] += int(v.n_valid)
            n = res.n_flagged
            if n:
                d["beams"] += n
                d["scans"] += 1
                d["per_s"][sec] = d["per_s"].get(sec, 0) + n
            cells = res.values.get(GLASS_CELLS)
            if cells is not None and math.isfinite(cells) and cells > 0:
                d["glass_scans"] += 1
                d["glass_cells_max"] = max(d["glass_cells_max"], int(cells))

    def result(self, masking: Iterable[str] = ()) -> dict[str, Any]:
        """JSON-ready: scans, ticks, gate counts, causes, and per detector its totals."""
        masks = set(masking)
        dets = {}
        for name, d in self.detectors.items():
            dets[name] = {**d, "masks": name in masks, "per_s": dict(d["per_s"])}
        return {"scans": self.scans, "ticks": self.ticks, "gate": dict(self.gate),
                "tick_gate": dict(self.tick_gate),
                "causes": {k: dict(v) for k, v in self.causes.items()}, "detectors": dets}


def merge(results: Iterable[Mapping[str, Any]]) -> dict[str, Any]:
    """Pool several runs' results (the fleet's): counts add; time spans are per run, so the
    pooled `per_s` is dropped."""
    out: dict[str, Any] = {"scans": 0, "ticks": 0, "gate": {}, "tick_gate": {},
                           "causes": {"degraded": {}, "reject": {}}, "detectors": {},
                           "runs": 0}
    for r in results:
        if not r:
            continue
        out["runs"] += 1
        out["scans"] += int(r.get("scans", 0))
        out["ticks"] += int(r.get("ticks", 0))
        for key in ("gate", "tick_gate"):
            for g, n in (r.get(key) or {}).items():
                out[key][g] = out[key].get(g, 0) + int(n)
        for g, causes in (r.get("causes") or {}).items():
            bucket = out["causes"].setdefault(g, {})
            for c, n in causes.items():
                bucket[c] = bucket.get(c, 0) + int(n)
        for name, d in (r.get("detectors") or {}).items():
            acc = out["detectors"].setdefault(name, {**_blank_detector(), "runs_flagged": 0})
            for k in ("beams", "scans", "scored", "valid_scored", "glass_scans"):
                acc[k] += int(d.get(k, 0))
            acc["glass_cells_max"] = max(acc["glass_cells_max"], int(d.get("glass_cells_max", 0)))
            acc["masks"] = acc["masks"] or bool(d.get("masks"))
            acc["runs_flagged"] += int(d.get("beams", 0) > 0)
            acc["per_s"] = {}
    return out


def _span(per_s: Mapping[str, int]) -> tuple[int, int] | None:
    """The seconds holding the middle (1 - 2 SPAN_Q) of the flagged beams."""
    if not per_s:
        return None
    items = sorted((int(k), int(n)) for k, n in per_s.items())
    total = sum(n for _, n in items)
    lo_at, hi_at = SPAN_Q * total, (1.0 - SPAN_Q) * total
    acc, lo, hi = 0, items[0][0], items[-1][0]
    found_lo = False
    for sec, n in items:
        acc += n
        if not found_lo and acc > lo_at:
            lo, found_lo = sec, True
        if acc >= hi_at:
            hi = sec + 1
            break
    return lo, hi


def detector_lines(result: Mapping[str, Any]) -> list[str]:
    """One line per detector that flagged beams, in words (registry order of the result)."""
    lines = []
    for name, d in (result.get("detectors") or {}).items():
        if not d.get("beams"):
            continue
        what = _declared(name, "finding")
        text = f"{what}: {d['beams']:,} beams in {d['scans']:,} scans"
        if "runs_flagged" in d:
            text += f" of {d['runs_flagged']} bags" if d["runs_flagged"] != 1 else " of 1 bag"
        span = _span(d.get("per_s") or {})
        if span is not None:
            text += (f", mostly between {span[0]} and {span[1]} s" if span[1] - span[0] > 1
                     else f", around {span[0]} s")
        if d.get("glass_scans"):
            text += (f"; probable-glass cells in view in {d['glass_scans']:,} scans "
                     f"(up to {d['glass_cells_max']} at once)")
        if not d.get("masks") and name != "sector":
            text += " (flags only, not in the mask)"
        lines.append(text)
    return lines


def cause_lines(result: Mapping[str, Any]) -> list[str]:
    """'reject 2.0%: 1.5% gate held after a dropout, 0.5% own score' for degraded and reject
    (shares of the scans), and the watchdog's ticks by gate state."""
    scans = int(result.get("scans", 0))
    lines = []
    for g in ("reject", "degraded"):
        n = int((result.get("gate") or {}).get(g, 0))
        if not n or not scans:
            continue
        causes = sorted((result.get("causes") or {}).get(g, {}).items(), key=lambda kv: -kv[1])
        parts = ", ".join(f"{100.0 * c / scans:.1f}% {CAUSES.get(k, k)}" for k, c in causes)
        lines.append(f"{g} {100.0 * n / scans:.1f}%: {parts}")
    ticks = int(result.get("ticks", 0))
    if ticks:
        tg = result.get("tick_gate") or {}
        states = ", ".join(f"{n} {g}" for g, n in tg.items() if n)
        lines.append(f"watchdog {ticks} ticks with no scan ({states})")
    return lines


def map_verdict(result: Mapping[str, Any]) -> str:
    """'0.82% of the 12,345 valid beams tested are off it' ("" without the map detector)."""
    d = (result.get("detectors") or {}).get("map")
    if not d or not d.get("valid_scored"):
        return ""
    share = 100.0 * d["beams"] / d["valid_scored"]
    return f"{share:.2f}% of the {d['valid_scored']:,} valid beams tested are off it"


def short_status(result: Mapping[str, Any]) -> str:
    """For the live status line: 'found glass 1,234 b/56 scans, flicker 12 b/3 scans'."""
    parts = [f"{_declared(n, 'finding_short')} {d['beams']:,} b/{d['scans']:,} scans"
             for n, d in (result.get("detectors") or {}).items() if d.get("beams")]
    return "found " + ", ".join(parts) if parts else ""
