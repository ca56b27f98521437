"""The paper's qualitative claims, each checked against measured numbers.

Every check works on the `summary.json` document (so a summary read back from disk gives the
same verdicts) and returns a row: the claim as the paper states it, the criterion we apply, the
measured evidence, and a verdict `reproduced`, `not reproduced` or `not evaluated` (a condition
it needs was not run or has no scans there). Criteria are the same for every run and seed and are
written out in the report next to each verdict; they are never adjusted to make a result pass.

A criterion tests what its claim says, not only the side of a threshold a number lands on:

- a claim that a material *drops* a score must show a drop of at least ``DROP_SHARE`` of the
  paper's own drop (a tile mean 0.04 below clean is not "dropping into reject" even when it sits
  just under a state boundary);
- a claim that a score goes *into reject* must also show the gate responding: at least
  ``GATE_SHARE`` of the scans concerned not passed (degraded or rejected). The analysis states
  (pass > 0.90, reject < 0.55 on per-tile R_geo) are the paper's evaluation bands and differ on
  purpose from the gate's thresholds (0.6 / 0.3 on each scan's fused R);
- a claim about where the noise-band tiles are requires them to be the failure-zone tiles.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from .aggregate import PAPER_CORRIDOR, PAPER_TABLE, PASS_ABOVE, REJECT_BELOW, state_of
from .tiles import FAILURE_ZONE, PAPER_TILES

__all__ = ["DROP_SHARE", "GATE_SHARE", "REFLECTIVE", "check_claims", "claim_counts"]

REFLECTIVE: tuple[str, ...] = ("mirror", "shining", "mixed")
AWAY: tuple[str, ...] = tuple(t for t in PAPER_TILES if t not in FAILURE_ZONE)

NEAR_CLEAN = 0.05       # "stay near clean": within this of the clean tile value
AWAY_FLOOR = 0.89       # "Tiles 1-3 and 9-10 remain above 0.89"
CROSS_DROP = 0.10       # "R_cross drops": the paper gives no number; failure-zone mean this below
OSCILLATION = 0.20      # "oscillates (0.25-0.67)": 10-90 % spread of per-scan R_cross
SEPARATION_OK = 0.8 * 3.8
CORRIDOR_RECOVERY = 0.05
# "drops": at least half of the paper's own drop (clean -> condition, failure-zone mean)
DROP_SHARE = 0.5
# "into reject" as a gate would act on it: at least half of the scans concerned not passed
GATE_SHARE = 0.5

REPRODUCED = "reproduced"
NOT_REPRODUCED = "not reproduced"
NOT_EVALUATED = "not evaluated"


def _row(claim: str, criterion: str, evidence: str, ok: bool | None,
         short: str = "") -> dict[str, str]:
    verdict = NOT_EVALUATED if ok is None else (REPRODUCED if ok else NOT_REPRODUCED)
    return {"claim": claim, "criterion": criterion, "evidence": evidence, "verdict": verdict,
            "short": short or claim}


def claim_counts(rows: Sequence[Mapping[str, str]]) -> dict[str, int]:
    """How many rows have each verdict."""
    out = {REPRODUCED: 0, NOT_REPRODUCED: 0, NOT_EVALUATED: 0}
    for r in rows:
        out[r["verdict"]] = out.get(r["verdict"], 0) + 1
    return out


def _f(v: float | None) -> str:
    return "n/a" if v is None else f"{v:.3f}"


def _tiles(cond: Mapping[str, Any], names: Sequence[str]) -> dict[str, float]:
    return {n: v for n, v in cond["tiles"].items() if n in names and v is not None}


def _cells(vals: Mapping[str, float]) -> str:
    return ", ".join(f"{n} {v:.2f}" for n, v in vals.items()) or "no scans"


def _zone_mean(vals: Mapping[str, float | None], names: Sequence[str]) -> float | None:
    v = [vals[n] for n in names if vals.get(n) is not None]
    return sum(v) / len(v) if v else None


def paper_drop(condition: str) -> float | None:
    """The paper's clean -> `condition` drop of the failure-zone mean R_geo (Table IV)."""
    if condition not in PAPER_TABLE:
        return None
    c = _zone_mean(PAPER_TABLE["clean"]["tiles"], FAILURE_ZONE)
    x = _zone_mean(PAPER_TABLE[condition]["tiles"], FAILURE_ZONE)
    return None if c is None or x is None else c - x


def _drop(clean: Mapping[str, Any] | None, cs: Mapping[str, Any] | None
          ) -> float | None:
    if not clean or not cs:
        return None
    c, x = _zone_mean(clean["tiles"], FAILURE_ZONE), _zone_mean(cs["tiles"], FAILURE_ZONE)
    return None if c is None or x is None else c - x


def not_passed_share(cs: Mapping[str, Any] | None, names: Sequence[str]) -> float | None:
    """Share of the scans in tiles `names` that the gate did not pass (degraded or rejected),
    from the per-tile gate shares; None without scans or gate shares."""
    if not cs:
        return None
    n_all = n_pass = 0.0
    for name in names:
        pt = (cs.get("pertile") or {}).get(name) or {}
        n, share = pt.get("n_scans") or 0, (pt.get("gate") or {}).get("pass")
        if n and share is not None:
            n_all += n
            n_pass += share * n
    return None if n_all == 0 else 1.0 - n_pass / n_all


def _drop_text(drop: float | None, paper: float | None) -> str:
    if drop is None or paper is None:
        return "drop n/a"
    return (f"drop {drop:.3f} = {100 * drop / paper:.0f} % of the paper's {paper:.3f}"
            if paper > 0 else f"drop {drop:.3f}")


def check_claims(summary: Mapping[str, Any]) -> list[dict[str, str]]:
    """All claim rows, in the order the paper makes them."""
    conds: Mapping[str, Any] = summary.get("conditions", {})
    rows: list[dict[str, str]] = []
    fz_txt = f"{FAILURE_ZONE[0]}–{FAILURE_ZONE[-1]}"

    # 1. Clean: all ten tiles pass.
    clean = conds.get("clean")
    claim, short = "Clean: all ten tiles pass", "clean tiles pass"
    crit = f"every tile R_geo > {PASS_ABOVE:.2f} (analysis state pass)"
    if clean is None or not _tiles(clean, PAPER_TILES):
        rows.append(_row(claim, crit, "clean not run", None, short))
    else:
        vals = _tiles(clean, PAPER_TILES)
        bad = {n: v for n, v in vals.items() if state_of(v) != "pass"}
        ev = (f"{len(vals) - len(bad)} of {len(vals)} covered tiles pass; min "
              f"{min(vals.values()):.3f} ({min(vals, key=vals.__getitem__)})")
        if bad:
            ev += f"; not passing: {_cells(bad)}"
        if len(vals) < len(PAPER_TILES):
            ev += f"; only {len(vals)} of {len(PAPER_TILES)} tiles have scans"
        rows.append(_row(claim, crit, ev, not bad, short))

    # 2. Glass drives the failure zone to reject: the states, the size of the drop, the gate.
    glass = conds.get("glass")
    claim, short = f"Glass drives the failure zone ({fz_txt}) to reject", "glass rejects"
    pd = paper_drop("glass")
    crit = (f"every failure-zone tile R_geo < {REJECT_BELOW:.2f}; failure-zone mean at least "
            f"{DROP_SHARE:.0%} of the paper's drop below clean's (paper {_f(pd)}); and the gate "
            f"passes at most {1 - GATE_SHARE:.0%} of the failure-zone scans")
    fz = _tiles(glass, FAILURE_ZONE) if glass else {}
    if not fz or not clean:
        rows.append(_row(claim, crit, "glass or clean not run, or no failure-zone scans",
                         None, short))
    else:
        n_rej = sum(state_of(v) == "reject" for v in fz.values())
        drop, held = _drop(clean, glass), not_passed_share(glass, FAILURE_ZONE)
        ev = (f"{n_rej} of {len(fz)} reject: {_cells(fz)}; {_drop_text(drop, pd)}; the gate "
              f"passed {'n/a' if held is None else f'{1 - held:.0%}'} of the failure-zone scans")
        ok = (n_rej == len(fz) and drop is not None and pd is not None
              and drop >= DROP_SHARE * pd and held is not None and held >= GATE_SHARE)
        rows.append(_row(claim, crit, ev, ok, short))

    # ... while away-from-obstacle tiles stay near clean.
    claim = "Glass: away-from-obstacle tiles (T1–T3, T9–T10) stay near clean"
    short = "glass away tiles near clean"
    crit = f"|glass − clean| <= {NEAR_CLEAN} on every away tile"
    if not glass or not clean:
        rows.append(_row(claim, crit, "glass or clean not run", None, short))
    else:
        g, c = _tiles(glass, AWAY), _tiles(clean, AWAY)
        both = [n for n in AWAY if n in g and n in c]
        if not both:
            rows.append(_row(claim, crit, "no away tile covered in both", None, short))
        else:
            diffs = {n: g[n] - c[n] for n in both}
            worst = max(both, key=lambda n: abs(diffs[n]))
            ev = (f"largest difference {diffs[worst]:+.4f} at {worst} "
                  f"(glass {g[worst]:.4f}, clean {c[worst]:.4f})")
            rows.append(_row(claim, crit, ev, abs(diffs[worst]) <= NEAR_CLEAN, short))

    # 3. Reflective conditions in the noise band in the failure zone, having dropped there.
    for cond in REFLECTIVE:
        claim = f"{cond.capitalize()}: failure zone in the noise band, no reject"
        short = f"{cond} noise band"
        pd = paper_drop(cond)
        crit = (f"no failure-zone tile < {REJECT_BELOW:.2f}, >= 4 of 5 in "
                f"[{REJECT_BELOW:.2f}, {PASS_ABOVE:.2f}], and the failure-zone mean at least "
                f"{DROP_SHARE:.0%} of the paper's drop below clean's (paper {_f(pd)})")
        cs = conds.get(cond)
        fz = _tiles(cs, FAILURE_ZONE) if cs else {}
        if not fz or not clean:
            rows.append(_row(claim, crit, f"{cond} or clean not run, or no failure-zone scans",
                             None, short))
            continue
        states = [state_of(v) for v in fz.values()]
        n_noise, n_rej = states.count("noise"), states.count("reject")
        drop = _drop(clean, cs)
        ev = (f"{n_noise} noise, {n_rej} reject, {states.count('pass')} pass; "
              f"failure-zone mean {_f(cs['failure_zone_mean'])}, {_drop_text(drop, pd)}: "
              f"{_cells(fz)}")
        ok = (n_rej == 0 and n_noise >= min(4, len(fz)) and drop is not None
              and pd is not None and drop >= DROP_SHARE * pd)
        rows.append(_row(claim, crit, ev, ok, short))

    # 4. R_cross drops for reflective materials but oscillates for glass.
    clean_fz = _zone(clean, "failure_zone", "r_cross")
    for cond in REFLECTIVE:
        claim = f"{cond.capitalize()}: R_cross drops in the failure zone (primary detector)"
        short = f"{cond} R_cross drops"
        crit = (f"failure-zone mean R_cross <= clean's − {CROSS_DROP:.2f} (the paper gives no "
                "number for this drop)")
        z = _zone(conds.get(cond), "failure_zone", "r_cross")
        if z is None or clean_fz is None:
            rows.append(_row(claim, crit, f"{cond} or clean not run", None, short))
            continue
        ev = (f"mean R_cross {z['mean']:.3f} vs clean {clean_fz['mean']:.3f} "
              f"(10–90 %: {z['p10']:.2f}–{z['p90']:.2f})")
        rows.append(_row(claim, crit, ev, z["mean"] <= clean_fz["mean"] - CROSS_DROP, short))
    lo, hi = PAPER_CORRIDOR["acrylic"]["r_cross"]
    claim = f"Glass: R_cross oscillates ({lo:.2f}–{hi:.2f}) instead of dropping cleanly"
    short = "glass R_cross oscillates"
    crit = (f"10–90 % spread of per-scan failure-zone R_cross >= {OSCILLATION}, and that "
            f"10–90 % range covers at least half of the paper's {lo:.2f}–{hi:.2f}")
    z = _zone(glass, "failure_zone", "r_cross")
    if z is None:
        rows.append(_row(claim, crit, "glass not run or no failure-zone scans", None, short))
    else:
        spread = z["p90"] - z["p10"]
        overlap = max(0.0, min(hi, z["p90"]) - max(lo, z["p10"]))
        ev = (f"10–90 %: {z['p10']:.2f}–{z['p90']:.2f} (spread {spread:.2f}, covers "
              f"{overlap / (hi - lo):.0%} of the paper's range), mean {z['mean']:.3f}, "
              f"std {z['std']:.3f}")
        rows.append(_row(claim, crit, ev,
                         spread >= OSCILLATION and overlap >= 0.5 * (hi - lo), short))

    # 5. Non-failure tiles stay >= 0.89 in every condition.
    claim = "Tiles T1–T3 and T9–T10 stay >= 0.89 in every condition"
    short = "away tiles >= 0.89"
    crit = f"every away tile R_geo >= {AWAY_FLOOR} in every condition run"
    lows = {}
    for cond, cs in conds.items():
        for n, v in _tiles(cs, AWAY).items():
            lows[f"{cond} {n}"] = v
    if not lows:
        rows.append(_row(claim, crit, "no away tile covered", None, short))
    else:
        worst = min(lows, key=lows.__getitem__)
        below = [k for k, v in lows.items() if v < AWAY_FLOOR]
        ev = f"lowest {lows[worst]:.3f} ({worst}); {len(below)} of {len(lows)} below {AWAY_FLOOR}"
        rows.append(_row(claim, crit, ev, not below, short))

    # 6. Detection-state distribution (paper 6.C).
    claim, short = "Glass: T4–T8 reject (and T9 noise)", "glass reject tiles = T4–T8"
    crit = "reject tiles are exactly T4–T8"
    if not glass or not _tiles(glass, PAPER_TILES):
        rows.append(_row(claim, crit, "glass not run", None, short))
    else:
        rej = glass["states"]["reject"]
        ev = (f"reject: {', '.join(rej) or 'none'}; noise: "
              f"{', '.join(glass['states']['noise']) or 'none'}")
        rows.append(_row(claim, crit, ev, sorted(rej) == sorted(FAILURE_ZONE), short))
    claim = "Mirror, shining, mixed: 40–50 % of tiles in noise, none in reject"
    short = "reflective 40–50 % noise tiles"
    crit = ("for each: 4 or 5 of 10 tiles noise, all of them failure-zone tiles (where the "
            "paper's are), and 0 reject")
    run = [c for c in REFLECTIVE if c in conds and _tiles(conds[c], PAPER_TILES)]
    if not run:
        rows.append(_row(claim, crit, "no reflective condition run", None, short))
    else:
        parts, ok = [], True
        for c in run:
            st = conds[c]["states"]
            outside = [t for t in st["noise"] if t not in FAILURE_ZONE]
            parts.append(f"{c}: {len(st['noise'])} noise"
                         + (f" ({', '.join(outside)} outside the failure zone)" if outside
                            else "")
                         + f", {len(st['reject'])} reject")
            ok &= len(st["noise"]) in (4, 5) and not outside and not st["reject"]
        rows.append(_row(claim, crit, "; ".join(parts), ok, short))

    # 7. Separation.
    detail = summary.get("separation_detail") or {}
    claim, short = "3.8× separation between clean Min and glass Min", "3.8× separation"
    crit = f"clean Min / glass Min >= {SEPARATION_OK:.2f} (within 20 % of 3.8, or larger)"
    value = summary.get("separation")
    if value is None:
        rows.append(_row(claim, crit, f"not computable: {detail.get('reason')}", None, short))
    else:
        ev = (f"{value:.2f}× = {detail['clean_min']:.3f} ({detail['clean_min_tile']}) / "
              f"{detail['glass_min']:.3f} ({detail['glass_min_tile']})")
        rows.append(_row(claim, crit, ev, value >= SEPARATION_OK, short))

    rows.extend(_corridor_claims(summary.get("corridor")))
    return rows


def _zone(cs: Mapping[str, Any] | None, zone: str, key: str) -> dict[str, float] | None:
    if not cs:
        return None
    z = cs.get("zones", {}).get(zone, {}).get(key)
    if not z or z.get("mean") is None:
        return None
    return z


def _not_passed(phase: Mapping[str, Any]) -> float | None:
    p = (phase.get("gate") or {}).get("pass")
    return None if p is None else 1.0 - p


def _corridor_claims(corr: Mapping[str, Any] | None) -> list[dict[str, str]]:
    rows = []
    (n_lo, _), (a_lo, a_hi) = PAPER_CORRIDOR["normal"]["r_geo"], PAPER_CORRIDOR["acrylic"]["r_geo"]
    pd = n_lo - (a_lo + a_hi) / 2
    claim = (f"Corridor: acrylic around the robot drops R_geo into reject ({n_lo:.2f} -> "
             f"{a_lo:.2f}–{a_hi:.2f})")
    short = "corridor acrylic rejects"
    crit = (f"acrylic-phase mean R_geo < {REJECT_BELOW:.2f} and at least {DROP_SHARE:.0%} of the "
            f"paper's drop ({pd:.3f}) below the normal phase's, and the gate passes at most "
            f"{1 - GATE_SHARE:.0%} of the acrylic-phase scans")
    phases = (corr or {}).get("phases", {})
    acr, nor, rec = phases.get("acrylic"), phases.get("normal"), phases.get("recovery")
    if not acr or not nor or acr["r_geo"]["mean"] is None or nor["r_geo"]["mean"] is None:
        rows.append(_row(claim, crit, "corridor not run", None, short))
    else:
        g, n0 = acr["r_geo"], nor["r_geo"]["mean"]
        drop, held = n0 - g["mean"], _not_passed(acr)
        ev = (f"normal {n0:.3f} -> acrylic {g['mean']:.3f} ({_drop_text(drop, pd)}), acrylic "
              f"10–90 %: {g['p10']:.2f}–{g['p90']:.2f}; the gate passed "
              f"{'n/a' if held is None else f'{1 - held:.0%}'} of the acrylic-phase scans")
        ok = (g["mean"] < REJECT_BELOW and drop >= DROP_SHARE * pd and held is not None
              and held >= GATE_SHARE)
        rows.append(_row(claim, crit, ev, ok, short))
    claim = "Corridor: scores recover to normal once the acrylic is removed"
    short = "corridor recovers"
    crit = (f"|recovery − normal| <= {CORRIDOR_RECOVERY} for R_geo and R, and the gate's pass "
            f"share in recovery within {CORRIDOR_RECOVERY:.0%} of the normal phase's")
    if not (nor and rec) or nor["r_geo"]["mean"] is None or rec["r_geo"]["mean"] is None:
        rows.append(_row(claim, crit, "corridor not run", None, short))
    else:
        dg = rec["r_geo"]["mean"] - nor["r_geo"]["mean"]
        dr = rec["r"]["mean"] - nor["r"]["mean"]
        pn, pr = (nor.get("gate") or {}).get("pass"), (rec.get("gate") or {}).get("pass")
        ev = (f"R_geo {nor['r_geo']['mean']:.3f} -> {rec['r_geo']['mean']:.3f} ({dg:+.3f}); "
              f"R {nor['r']['mean']:.3f} -> {rec['r']['mean']:.3f} ({dr:+.3f}); gate pass "
              + ("n/a" if pn is None or pr is None else f"{pn:.0%} -> {pr:.0%}"))
        ok = (abs(dg) <= CORRIDOR_RECOVERY and abs(dr) <= CORRIDOR_RECOVERY
              and pn is not None and pr is not None and pr >= pn - CORRIDOR_RECOVERY)
        rows.append(_row(claim, crit, ev, ok, short))
    return rows
