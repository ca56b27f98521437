"""The paper's qualitative claims, each checked against measured numbers.

Every check works on the `summary.json` document (so a summary read back from disk gives the
same verdicts) and returns a row: the claim as the paper states it, the criterion we apply, the
measured evidence, and a verdict `reproduced`, `not reproduced` or `not evaluated` (a condition
it needs was not run or has no scans there). Criteria follow the paper's own wording and
thresholds (SPEC 2.6 states), are written out in the report next to each verdict, and are the
same for every run and seed: never adjusted to make a result pass.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from .aggregate import PASS_ABOVE, REJECT_BELOW, state_of
from .tiles import FAILURE_ZONE, PAPER_TILES

__all__ = ["REFLECTIVE", "check_claims"]

REFLECTIVE: tuple[str, ...] = ("mirror", "shining", "mixed")
AWAY: tuple[str, ...] = tuple(t for t in PAPER_TILES if t not in FAILURE_ZONE)

NEAR_CLEAN = 0.05       # "stay near clean": within this of the clean tile value
AWAY_FLOOR = 0.89       # "Tiles 1-3 and 9-10 remain above 0.89"
CROSS_DROP = 0.10       # "R_cross drops": failure-zone mean at least this below clean's
OSCILLATION = 0.20      # "oscillates (0.25-0.67)": 10-90 % spread of per-scan R_cross
SEPARATION_OK = 0.8 * 3.8
CORRIDOR_RECOVERY = 0.05

REPRODUCED = "reproduced"
NOT_REPRODUCED = "not reproduced"
NOT_EVALUATED = "not evaluated"


def _row(claim: str, criterion: str, evidence: str, ok: bool | None) -> dict[str, str]:
    verdict = NOT_EVALUATED if ok is None else (REPRODUCED if ok else NOT_REPRODUCED)
    return {"claim": claim, "criterion": criterion, "evidence": evidence, "verdict": verdict}


def _f(v: float | None) -> str:
    return "n/a" if v is None else f"{v:.3f}"


def _tiles(cond: Mapping[str, Any], names: Sequence[str]) -> dict[str, float]:
    return {n: v for n, v in cond["tiles"].items() if n in names and v is not None}


def _cells(vals: Mapping[str, float]) -> str:
    return ", ".join(f"{n} {v:.2f}" for n, v in vals.items()) or "no scans"


def check_claims(summary: Mapping[str, Any]) -> list[dict[str, str]]:
    """All claim rows, in the order the paper makes them."""
    conds: Mapping[str, Any] = summary.get("conditions", {})
    rows: list[dict[str, str]] = []

    # 1. Clean: all ten tiles pass.
    clean = conds.get("clean")
    if clean is None or not _tiles(clean, PAPER_TILES):
        rows.append(_row("Clean: all ten tiles pass", f"every tile R_geo > {PASS_ABOVE}",
                         "clean not run", None))
    else:
        vals = _tiles(clean, PAPER_TILES)
        bad = {n: v for n, v in vals.items() if state_of(v) != "pass"}
        ev = (f"{len(vals) - len(bad)} of {len(vals)} covered tiles pass; min "
              f"{min(vals.values()):.3f} ({min(vals, key=vals.__getitem__)})")
        if bad:
            ev += f"; not passing: {_cells(bad)}"
        if len(vals) < len(PAPER_TILES):
            ev += f"; only {len(vals)} of {len(PAPER_TILES)} tiles have scans"
        rows.append(_row("Clean: all ten tiles pass", f"every tile R_geo > {PASS_ABOVE}",
                         ev, not bad))

    # 2. Glass drives the failure zone to reject ...
    glass = conds.get("glass")
    claim = "Glass drives the failure zone (T4–T8) to reject"
    crit = f"every failure-zone tile R_geo < {REJECT_BELOW}"
    fz = _tiles(glass, FAILURE_ZONE) if glass else {}
    if not fz:
        rows.append(_row(claim, crit, "glass not run or no failure-zone scans", None))
    else:
        n_rej = sum(state_of(v) == "reject" for v in fz.values())
        ev = f"{n_rej} of {len(fz)} reject: {_cells(fz)}"
        rows.append(_row(claim, crit, ev, n_rej == len(fz)))

    # ... while away-from-obstacle tiles stay near clean.
    claim = "Glass: away-from-obstacle tiles (T1–T3, T9–T10) stay near clean"
    crit = f"|glass − clean| <= {NEAR_CLEAN} on every away tile"
    if not glass or not clean:
        rows.append(_row(claim, crit, "glass or clean not run", None))
    else:
        g, c = _tiles(glass, AWAY), _tiles(clean, AWAY)
        both = [n for n in AWAY if n in g and n in c]
        if not both:
            rows.append(_row(claim, crit, "no away tile covered in both", None))
        else:
            diffs = {n: g[n] - c[n] for n in both}
            worst = max(both, key=lambda n: abs(diffs[n]))
            ev = (f"largest difference {diffs[worst]:+.4f} at {worst} "
                  f"(glass {g[worst]:.4f}, clean {c[worst]:.4f})")
            rows.append(_row(claim, crit, ev, abs(diffs[worst]) <= NEAR_CLEAN))

    # 3. Reflective conditions in the noise band in the failure zone.
    for cond in REFLECTIVE:
        claim = f"{cond.capitalize()}: failure zone in the noise band, no reject"
        crit = (f"no failure-zone tile < {REJECT_BELOW} and >= 4 of 5 in "
                f"[{REJECT_BELOW}, {PASS_ABOVE}]")
        cs = conds.get(cond)
        fz = _tiles(cs, FAILURE_ZONE) if cs else {}
        if not fz:
            rows.append(_row(claim, crit, f"{cond} not run or no failure-zone scans", None))
            continue
        states = [state_of(v) for v in fz.values()]
        n_noise, n_rej = states.count("noise"), states.count("reject")
        ev = (f"{n_noise} noise, {n_rej} reject, {states.count('pass')} pass; "
              f"failure-zone mean {_f(cs['failure_zone_mean'])}: {_cells(fz)}")
        rows.append(_row(claim, crit, ev, n_rej == 0 and n_noise >= min(4, len(fz))))

    # 4. R_cross drops for reflective materials but oscillates for glass.
    clean_fz = _zone(clean, "failure_zone", "r_cross")
    for cond in REFLECTIVE:
        claim = f"{cond.capitalize()}: R_cross drops in the failure zone (primary detector)"
        crit = f"failure-zone mean R_cross <= clean's − {CROSS_DROP}"
        z = _zone(conds.get(cond), "failure_zone", "r_cross")
        if z is None or clean_fz is None:
            rows.append(_row(claim, crit, f"{cond} or clean not run", None))
            continue
        ev = (f"mean R_cross {z['mean']:.3f} vs clean {clean_fz['mean']:.3f} "
              f"(10–90 %: {z['p10']:.2f}–{z['p90']:.2f})")
        rows.append(_row(claim, crit, ev, z["mean"] <= clean_fz["mean"] - CROSS_DROP))
    claim = "Glass: R_cross oscillates (0.25–0.67) instead of dropping cleanly"
    crit = f"10–90 % spread of per-scan failure-zone R_cross >= {OSCILLATION}"
    z = _zone(glass, "failure_zone", "r_cross")
    if z is None:
        rows.append(_row(claim, crit, "glass not run or no failure-zone scans", None))
    else:
        spread = z["p90"] - z["p10"]
        ev = (f"10–90 %: {z['p10']:.2f}–{z['p90']:.2f} (spread {spread:.2f}), "
              f"mean {z['mean']:.3f}, std {z['std']:.3f}")
        rows.append(_row(claim, crit, ev, spread >= OSCILLATION))

    # 5. Non-failure tiles stay >= 0.89 in every condition.
    claim = "Tiles T1–T3 and T9–T10 stay >= 0.89 in every condition"
    crit = f"every away tile R_geo >= {AWAY_FLOOR} in every condition run"
    lows = {}
    for cond, cs in conds.items():
        for n, v in _tiles(cs, AWAY).items():
            lows[f"{cond} {n}"] = v
    if not lows:
        rows.append(_row(claim, crit, "no away tile covered", None))
    else:
        worst = min(lows, key=lows.__getitem__)
        below = [k for k, v in lows.items() if v < AWAY_FLOOR]
        ev = f"lowest {lows[worst]:.3f} ({worst}); {len(below)} of {len(lows)} below {AWAY_FLOOR}"
        rows.append(_row(claim, crit, ev, not below))

    # 6. Detection-state distribution (paper 6.C).
    claim = "Glass: T4–T8 reject (and T9 noise)"
    crit = "reject tiles are exactly T4–T8"
    if not glass or not _tiles(glass, PAPER_TILES):
        rows.append(_row(claim, crit, "glass not run", None))
    else:
        rej = glass["states"]["reject"]
        ev = (f"reject: {', '.join(rej) or 'none'}; noise: "
              f"{', '.join(glass['states']['noise']) or 'none'}")
        rows.append(_row(claim, crit, ev, sorted(rej) == sorted(FAILURE_ZONE)))
    claim = "Mirror, shining, mixed: 40–50 % of tiles in noise, none in reject"
    crit = "for each: 4 or 5 of 10 tiles noise and 0 reject"
    run = [c for c in REFLECTIVE if c in conds and _tiles(conds[c], PAPER_TILES)]
    if not run:
        rows.append(_row(claim, crit, "no reflective condition run", None))
    else:
        parts, ok = [], True
        for c in run:
            st = conds[c]["states"]
            parts.append(f"{c}: {len(st['noise'])} noise, {len(st['reject'])} reject")
            ok &= len(st["noise"]) in (4, 5) and not st["reject"]
        rows.append(_row(claim, crit, "; ".join(parts), ok))

    # 7. Separation.
    detail = summary.get("separation_detail") or {}
    claim = "3.8× separation between clean Min and glass Min"
    crit = f"clean Min / glass Min >= {SEPARATION_OK:.2f} (within 20 % of 3.8, or larger)"
    value = summary.get("separation")
    if value is None:
        rows.append(_row(claim, crit, f"not computable: {detail.get('reason')}", None))
    else:
        ev = (f"{value:.2f}× = {detail['clean_min']:.3f} ({detail['clean_min_tile']}) / "
              f"{detail['glass_min']:.3f} ({detail['glass_min_tile']})")
        rows.append(_row(claim, crit, ev, value >= SEPARATION_OK))

    rows.extend(_corridor_claims(summary.get("corridor")))
    return rows


def _zone(cs: Mapping[str, Any] | None, zone: str, key: str) -> dict[str, float] | None:
    if not cs:
        return None
    z = cs.get("zones", {}).get(zone, {}).get(key)
    if not z or z.get("mean") is None:
        return None
    return z


def _corridor_claims(corr: Mapping[str, Any] | None) -> list[dict[str, str]]:
    rows = []
    claim = "Corridor: acrylic around the robot drops R_geo into reject (0.82 -> 0.28–0.35)"
    crit = (f"acrylic-phase mean R_geo < {REJECT_BELOW} while the normal phase's is "
            f">= {REJECT_BELOW}")
    phases = (corr or {}).get("phases", {})
    acr, nor, rec = phases.get("acrylic"), phases.get("normal"), phases.get("recovery")
    if not acr or not nor or acr["r_geo"]["mean"] is None or nor["r_geo"]["mean"] is None:
        rows.append(_row(claim, crit, "corridor not run", None))
    else:
        g, n0 = acr["r_geo"], nor["r_geo"]["mean"]
        ev = (f"normal {n0:.3f} -> acrylic {g['mean']:.3f} (drop {n0 - g['mean']:.3f}; paper "
              f"0.47–0.54), acrylic 10–90 %: {g['p10']:.2f}–{g['p90']:.2f}")
        rows.append(_row(claim, crit, ev, g["mean"] < REJECT_BELOW <= n0))
    claim = "Corridor: scores recover to normal once the acrylic is removed"
    crit = f"|recovery − normal| <= {CORRIDOR_RECOVERY} for R_geo and R"
    if not (nor and rec) or nor["r_geo"]["mean"] is None or rec["r_geo"]["mean"] is None:
        rows.append(_row(claim, crit, "corridor not run", None))
    else:
        dg = rec["r_geo"]["mean"] - nor["r_geo"]["mean"]
        dr = rec["r"]["mean"] - nor["r"]["mean"]
        ev = (f"R_geo {nor['r_geo']['mean']:.3f} -> {rec['r_geo']['mean']:.3f} ({dg:+.3f}); "
              f"R {nor['r']['mean']:.3f} -> {rec['r']['mean']:.3f} ({dr:+.3f})")
        rows.append(_row(claim, crit, ev,
                         abs(dg) <= CORRIDOR_RECOVERY and abs(dr) <= CORRIDOR_RECOVERY))
    return rows
