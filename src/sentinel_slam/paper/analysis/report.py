"""`report.md`: the experiment written up beside the paper, from `summary.json` alone.

Because the report is a pure function of the summary document, `sentinel report` on recorded
bags and `sentinel experiment` produce the same layout, and a summary read back from disk
re-renders the same report.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from ..profiles.compare import render_side_by_side
from .aggregate import PAPER_CORRIDOR, PAPER_SEPARATION, PASS_ABOVE, REJECT_BELOW, state_of
from .claims import DROP_SHARE, GATE_SHARE, check_claims, claim_counts
from .detection_report import report_lines as detection_report_lines
from .localizability import report_lines as localizability_report_lines
from .mapless import report_lines as mapless_report_lines
from .reachability import DEFAULT_SECTORS
from .sensitivity import report_lines as sensitivity_report_lines
from .tiles import FAILURE_ZONE

__all__ = ["render_report", "robot_lines", "summary_lines"]

_STATE_MARK = {"pass": "P", "noise": "N", "reject": "R", None: "–"}


def _v(x: float | None, nd: int = 2) -> str:
    return "–" if x is None else f"{x:.{nd}f}"


def _tv(x: float | None) -> str:
    """A tile value: two decimals, three when two would sit on a state threshold."""
    text = _v(x)
    if text in (f"{PASS_ABOVE:.2f}", f"{REJECT_BELOW:.2f}"):
        text = _v(x, 3)
    return text


def _pct(x: float | None) -> str:
    return "–" if x is None else f"{100 * x:.0f} %"


def _cell(text: str) -> str:
    return str(text).replace("|", "\\|")  # a literal | would end the cell


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    out = ["| " + " | ".join(map(_cell, header)) + " |",
           "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(map(_cell, r)) + " |" for r in rows]
    return out


def _tiles_of(summary: Mapping[str, Any]) -> list[str]:
    for cs in summary["conditions"].values():
        return list(cs["tiles"])
    return []


def _pooled_pr(prs: Sequence[Mapping[str, Any]]) -> tuple[float, float, int] | None:
    """(precision, recall, wrong beams) of summed tp / fp / fn; None without wrong beams."""
    tp = sum(int(p.get("tp", 0)) for p in prs)
    fp = sum(int(p.get("fp", 0)) for p in prs)
    fn = sum(int(p.get("fn", 0)) for p in prs)
    if tp + fn == 0:
        return None
    return (tp / (tp + fp) if tp + fp else 0.0), tp / (tp + fn), tp + fn


def _pr_text(pr: tuple[float, float, int] | None, conds: Sequence[str], absent: str) -> str:
    if pr is None:
        return absent
    return (f"precision {pr[0]:.2f} / recall {pr[1]:.2f} over {pr[2]:,} wrong returned beams "
            f"({', '.join(conds)})")


def robot_lines(summary: Mapping[str, Any]) -> list[str]:
    """The report's first screen, for a robot owner: what each way of running gives, per
    beam (with a map, without, with the robot's own map), what the paper's whole-scan gate
    does with the failure zone, then where the paper's claims stand. Five bullets."""
    det = (summary.get("detection") or {}).get("conditions") or {}
    failing = [c for c in det if c != "clean"]
    with_map = _pooled_pr([det[c]["beam_pr"]["mask/all"] for c in failing
                           if "mask/all" in det[c].get("beam_pr", {})])
    clean_share = (det.get("clean") or {}).get("mask_removed_share")
    clean_txt = (f"; on clean runs it flags {100 * clean_share:.2f}% of the beams"
                 if clean_share is not None else "")
    ml = summary.get("mapless") or {}
    ml_conds = [k for k in ml if not k.endswith("/clean")]
    without = _pooled_pr([ml[k]["beam_pr"]["mapless"] for k in ml_conds
                          if "mapless" in ml[k].get("beam_pr", {})])
    own = summary.get("own_map") or {}
    own_pr = _pooled_pr(list((own.get("beam_pr") or {}).values())) if own else None
    # the whole-scan gate over the failure conditions' failure-zone scans
    conds = summary.get("conditions") or {}
    n_all = n_pass = 0.0
    for c, cs in conds.items():
        if c == "clean":
            continue
        for name in FAILURE_ZONE:
            pt = (cs.get("pertile") or {}).get(name) or {}
            n, share = pt.get("n_scans") or 0, (pt.get("gate") or {}).get("pass")
            if n and share is not None:
                n_all, n_pass = n_all + n, n_pass + share * n
    fz = f"{FAILURE_ZONE[0]}–{FAILURE_ZONE[-1]}"
    bad = [c for c in conds if c != "clean"]
    if n_all:
        gate_txt = (f"it passes {100 * n_pass / n_all:.0f}% of the failure-zone ({fz}) scans "
                    f"of the failure conditions run ({', '.join(bad)}): a scan is kept or "
                    "dropped whole, so the wrong beams of a kept scan reach SLAM")
    elif bad:
        gate_txt = (f"not measured: the runs of {', '.join(bad)} have no scan in the failure "
                    f"zone ({fz}; too short to reach it)")
    else:
        gate_txt = "not measured: no failure condition was run"
    claims = summary.get("claims") or check_claims(summary)
    n = claim_counts(claims)
    return [
        "## What a robot gets", "",
        "- **Per-beam detection with a map** (the map test and ghost test against the building's "
        "map, the camera's per-beam agreement): "
        + _pr_text(with_map, failing, "not run (no failure condition, or --no-detection)")
        + clean_txt + ".",
        "- **Without a map** (the map-less detectors, from the robot's odometry alone): "
        + _pr_text(without, [k.split("/")[-1] for k in ml_conds],
                   "not run in this experiment (--no-mapless or --no-detection)") + ".",
        "- **With the robot's own map** (made by `sentinel map` from its own scans, which "
        "cannot see the glass): "
        + _pr_text(own_pr, list(own.get("conditions") or []), "not run in this experiment")
        + ".",
        f"- **The paper's whole-scan gate**: {gate_txt}.",
        f"- **The paper's claims**: {n['reproduced']} of {len(claims)} reproduced, "
        f"{n['not reproduced']} not, {n['not evaluated']} not evaluated here (below).",
        "",
    ]


def summary_lines(summary: Mapping[str, Any]) -> list[str]:
    """The report's opening summary: five lines of what reproduced and what did not, built from
    the claim verdicts and the headline numbers, then a blank line."""
    claims = summary.get("claims") or check_claims(summary)
    n = claim_counts(claims)

    def names(verdict: str) -> str:
        return ", ".join(c.get("short", c["claim"]) for c in claims
                         if c["verdict"] == verdict) or "none"

    agree = (summary.get("comparison") or {}).get("state_agreement") or {"agree": 0, "of": 0}
    sep = summary.get("separation")
    gate = (summary.get("params") or {}).get("gate") or {}
    sens = summary.get("sensitivity") or {}
    sens_txt = ""
    if sens.get("headline"):
        sens_txt = f" Sensitivity: {sens['headline']}"
    not_eval = (f"; not evaluated ({n['not evaluated']}): {names('not evaluated')}"
                if n["not evaluated"] else "")
    return [
        "## Summary", "",
        f"- **{n['reproduced']} of {len(claims)} claims reproduced**, "
        f"{n['not reproduced']} not reproduced, {n['not evaluated']} not evaluated (each "
        "criterion is written next to its claim below).",
        f"- Reproduced: {names('reproduced')}.",
        f"- Not reproduced: {names('not reproduced')}{not_eval}.",
        f"- Per-tile states agree with the paper's in {agree['agree']} of {agree['of']} tiles; "
        "separation (clean Min / glass Min) "
        + ("not computable" if sep is None else f"{sep:.2f}×")
        + f" against the paper's {PAPER_SEPARATION}×.{sens_txt}",
        f"- The analysis states (pass > {PASS_ABOVE:.2f}, reject < {REJECT_BELOW:.2f}, on "
        "per-tile mean R_geo) and the gate thresholds (pass > "
        f"{gate.get('pass_above', '?')}, reject < {gate.get('reject_below', '?')}, on each "
        "scan's fused R) differ on purpose, as in the paper: the first grade where a "
        "condition's tiles land, the second decide what the scan stream passes on to SLAM.",
        "",
    ]


def render_report(summary: Mapping[str, Any], figures: Sequence[str] = ()) -> str:
    """Markdown text of the report. `figures` are paths relative to the report's directory."""
    conds: Mapping[str, Any] = summary["conditions"]
    cfg = summary.get("config", {})
    tiles = _tiles_of(summary)
    paper = summary.get("paper", {})
    lines: list[str] = ["# SENTINEL experiment report", "", *robot_lines(summary)]

    if cfg.get("recorded_bags") is not None:
        bags = cfg["recorded_bags"]
        what = (f"{len(bags)} recorded bag(s) "
                f"({', '.join(sorted({b['pose_topic'] for b in bags}))} for the poses)")
    else:
        dur = cfg.get("duration_s_effective", cfg.get("duration_s"))
        what = (f"{cfg.get('trials', '?')} simulated trial(s) per condition of {dur} s, "
                f"seed {cfg.get('seed', '?')}")
    lines += [
        f"World `{summary.get('world')}`; conditions {', '.join(conds) or 'none'}; {what}; "
        f"parameter profile `{summary.get('profile')}` (resolved values in `params.yaml`). "
        f"{summary.get('scans', 0)} scans scored ({summary.get('verdicts', 0)} verdicts "
        "including watchdog ticks).",
        "",
        "Nothing in this report was tuned to match the paper: the simulation's material models "
        "and the paper's formulas and parameters produce these numbers, and a claim they do not "
        "reproduce is reported as such.",
        "",
    ]
    lines += summary_lines(summary)

    # -- per-tile table beside the paper -------------------------------------------------------
    comp = summary.get("comparison", {})
    lines += ["## Per-tile R_geo: ours beside the paper", "",
              f"Cells: value and state (P pass > {PASS_ABOVE:.2f}, N noise "
              f"{REJECT_BELOW:.2f}–{PASS_ABOVE:.2f}, R reject < {REJECT_BELOW:.2f}); "
              "Δ = ours − paper, ✗ where the states differ. Tile value = mean R_geo over the "
              "scans whose ground-truth pose lies in the tile, all trials.", ""]
    header = ["condition", "", *tiles, "mean", "min"]
    rows = []
    for cond, cs in conds.items():
        ours = [f"{_tv(cs['tiles'][t])} {_STATE_MARK[state_of(cs['tiles'][t])]}" for t in tiles]
        rows.append([cond, "ours", *ours, _v(cs["mean"], 3), _v(cs["min"])])
        pc = paper.get(cond)
        if pc is None:
            continue
        pv = [f"{_v(pc['tiles'].get(t))} {_STATE_MARK[state_of(pc['tiles'].get(t))]}"
              for t in tiles]
        rows.append(["", "paper", *pv, _v(pc["mean"], 3), _v(pc["min"])])
        cells = comp.get("conditions", {}).get(cond, {}).get("tiles", {})
        deltas = []
        for t in tiles:
            c = cells.get(t)
            if not c or c["diff"] is None:
                deltas.append("–")
            else:
                deltas.append(f"{c['diff']:+.2f}{'' if c['agree'] else ' ✗'}")
        dm = None if cs["mean"] is None else cs["mean"] - pc["mean"]
        dn = None if cs["min"] is None else cs["min"] - pc["min"]
        rows.append(["", "Δ", *deltas, "–" if dm is None else f"{dm:+.3f}",
                     "–" if dn is None else f"{dn:+.2f}"])
    lines += [*_table(header, rows), ""]

    odd = []
    for cond, pc in paper.items():
        if cond not in conds:
            continue
        vals = [v for v in pc["tiles"].values() if v is not None]
        if vals and abs(sum(vals) / len(vals) - pc["mean"]) >= 0.0015:
            odd.append(f"{cond} prints R̄ = {pc['mean']:.3f} but its tiles average "
                       f"{sum(vals) / len(vals):.3f}")
    if odd:
        lines += ["Note on the paper's table: " + "; ".join(odd) + ". The paper's R̄ column is "
                  "shown as printed; our R̄ is the mean of our ten tile values.", ""]

    agree = comp.get("state_agreement", {"agree": 0, "of": 0})
    per = "; ".join(f"{c} {v['agree']}/{v['of']}" for c, v in comp.get("conditions", {}).items())
    lines += [f"**State agreement with the paper: {agree['agree']} of {agree['of']} tiles** "
              f"(the paper's table has 50; {per}).", ""]
    sep = summary.get("separation")
    det = summary.get("separation_detail", {})
    if sep is None:
        lines += [f"**Separation** (clean Min / glass Min): not computable — {det.get('reason')}; "
                  f"paper {PAPER_SEPARATION}×.", ""]
    else:
        lines += [f"**Separation** (clean Min / glass Min): **{sep:.2f}×** = "
                  f"{det['clean_min']:.3f} ({det['clean_min_tile']}) / {det['glass_min']:.3f} "
                  f"({det['glass_min_tile']}); paper {PAPER_SEPARATION}× = 0.91 (T8) / 0.24 (T5).",
                  ""]

    # -- claims --------------------------------------------------------------------------------
    lines += ["## The paper's claims, checked", "",
              "Each criterion tests what its claim says: a claimed drop must reach at least "
              f"{DROP_SHARE:.0%} of the paper's own drop, and a claimed reject must also show "
              f"the gate not passing at least {GATE_SHARE:.0%} of the scans concerned. Criteria "
              "are fixed in `sentinel_slam/paper/analysis/claims.py` and the same for every run "
              "and seed.", ""]
    rows = [[c["claim"], c["criterion"], c["evidence"], f"**{c['verdict']}**"]
            for c in summary.get("claims") or check_claims(summary)]
    lines += [*_table(["claim", "criterion", "measured", "verdict"], rows), ""]

    # -- per-tile detail -----------------------------------------------------------------------
    lines += ["## Per-tile R_cross, R and gate shares", "",
              "Mean R_cross and fused R over the tile's scans, and the share of those scans the "
              "gate passed / degraded / rejected (gate thresholds are the gate's own, not the "
              "analysis states). `wd` = watchdog ticks assigned to the tile (not averaged).", ""]
    for cond, cs in conds.items():
        lines += [f"### {cond}", ""]
        rows = []
        for t in tiles:
            pt = cs["pertile"][t]
            g = pt["gate"]
            rows.append([t, str(pt["n_scans"]), _v(pt["r_geo"], 3), _v(pt["r_cross"], 3),
                         _v(pt["r"], 3), _pct(g["pass"]), _pct(g["degraded"]),
                         _pct(g["reject"]), str(pt["n_watchdog"])])
        lines += [*_table(["tile", "scans", "R_geo", "R_cross", "R", "pass", "degraded",
                           "reject", "wd"], rows), ""]
        zones = cs.get("zones", {})
        zparts = []
        for zone, label in (("failure_zone", "failure zone T4–T8"), ("away", "other tiles")):
            z = zones.get(zone, {})
            if z and z.get("r_cross", {}).get("mean") is not None:
                zc = z["r_cross"]
                zparts.append(f"{label}: per-scan R_cross mean {zc['mean']:.3f}, "
                              f"10–90 % {zc['p10']:.2f}–{zc['p90']:.2f}")
        if zparts:
            lines += ["; ".join(zparts) + ".", ""]

    lines += _reachability_section(summary, tiles)
    lines += _corridor_section(summary.get("corridor"))
    lines += render_side_by_side(summary.get("profiles"))
    lines += detection_report_lines(summary.get("detection"), figures)
    lines += mapless_report_lines(summary.get("mapless"))
    lines += localizability_report_lines(summary.get("localizability"))
    if summary.get("sensitivity"):
        lines += sensitivity_report_lines(
            summary["sensitivity"], next((f for f in figures if "sensitivity" in f), None))

    # -- depth camera and parameters -----------------------------------------------------------
    lines += ["## Depth camera material behaviour", ""]
    db = summary.get("depth_behaviour")
    if isinstance(db, Mapping):
        lines += [f"Depth model used: **{db.get('model')}** — {db.get('meaning', '')}.", ""]
        if db.get("presets"):
            lines += ["Depth camera: " + "; ".join(db["presets"]) + ".", ""]
        mats = db.get("materials") or {}
        if mats:
            inc = " / ".join(f"{a:g}°" for a in db.get("incidence_deg", []))
            outcomes = ("diffuse", "transmit", "specular", "scatter", "drop")
            rows = []
            for name, m in mats.items():
                for sensor in ("lidar", "depth"):
                    o = m.get(sensor, {})
                    rows.append([name, f"{sensor} ({o.get('band', '?')})",
                                 *[" / ".join(f"{x:.2f}" for x in o.get(k, [])) for k in outcomes]])
            lines += [f"Outcome probabilities of one interaction at {inc} incidence "
                      "(from the simulator's material library):", ""]
            lines += [*_table(["material", "sensor (band)", *outcomes], rows), ""]
    else:
        lines += [str(db), ""]
    lines += ["## Parameter profile", ""]
    p = summary.get("params") or {}
    if p:
        geo, fus, gate = p.get("geometric", {}), p.get("fusion", {}), p.get("gate", {})
        cm = p.get("cross_modal", {})
        lines += [
            f"Profile `{summary.get('profile')}`: alpha = {geo.get('alpha')}, var_max = "
            f"{geo.get('var_max')} m², beta = {fus.get('beta')}, agree threshold = "
            f"{cm.get('agree_threshold')} m, n_min = {cm.get('n_min')}, R_cross rate "
            f"{cm.get('rate_hz')} Hz, gate pass > {gate.get('pass_above')} / reject < "
            f"{gate.get('reject_below')} after {_hysteresis(gate, 'reject_after')}, restore "
            f"after {_hysteresis(gate, 'restore_after')}. Analysis states: pass > "
            f"{PASS_ABOVE}, reject < {REJECT_BELOW} on per-tile R_geo (the paper's evaluation "
            "bands, not the gate's thresholds). The full resolved file is "
            "`params.yaml`.",
            "",
        ]
    if figures:
        lines += ["## Figures", ""]
        lines += [f"![{f}]({f})" for f in figures]
        lines += [""]
    return "\n".join(lines)


def _hysteresis(gate: Mapping[str, Any], key: str) -> str:
    """'5 frames', or '0.5 s (in scan periods, at least 2 frames)' when given in seconds."""
    seconds = gate.get(key + "_s") or 0.0
    if seconds > 0:
        return f"{seconds:g} s (in scan periods, at least {gate.get('min_frames')} frames)"
    return f"{gate.get(key)} frames"


def _reachability_section(summary: Mapping[str, Any], tiles: Sequence[str]) -> list[str]:
    conds = summary["conditions"]
    has = any(
        cs["pertile"][t]["reachability"]["fail_share"] is not None
        for cs in conds.values() for t in tiles
    )
    lines = ["## Reachability: how low can R_geo go here?", ""]
    if not has:
        return [*lines, "Not available: the input does not say which beams met a failure "
                "surface (recorded bags).", ""]
    alpha = (summary.get("params") or {}).get("geometric", {}).get("alpha", 0.6)
    lines += [
        "For every scan the simulator records which beams met a failure surface; f is their "
        "share. Let N be the beam count, V_O the number of valid beams among the *other* beams "
        "and s_O the variance score of those V_O ranges. Whatever the failure surface does, it "
        "only changes its own beams:",
        "",
        "1. If every failure beam is lost (pure transmission): v = V_O/N and s = s_O, so "
        "R_loss = α·V_O/N + (1 − α)·s_O; with no other invalid beam V_O/N = 1 − f, i.e. "
        "R_loss = α(1 − f) + (1 − α)·s_O.",
        "2. Whatever it returns (nothing, or any wrong range in (r_min, r_max)): v ≥ V_O/N and "
        "s ≥ 0, so **R_geo ≥ R_floor = α·V_O/N ≈ α(1 − f)**. The floor is nearly attainable "
        "(a few per cent of valid beams at a far wrong range drive the variance past var_max "
        "and s to 0).",
        "",
        f"A tile value is a mean over scans, so it is at least the mean of its scans' floors. "
        f"With α = {alpha}, R_geo < {REJECT_BELOW} needs v < ({REJECT_BELOW} − (1 − α)·s)/α: "
        f"v < {(REJECT_BELOW - (1 - alpha)) / alpha:.2f} when the remaining ranges are tidy "
        f"(s = 1), v < {REJECT_BELOW / alpha:.2f} only if s collapses to 0. "
        f"\"Worst sector\" is R_geo computed separately on each of {DEFAULT_SECTORS} equal "
        "angular sectors, lowest kept: not SENTINEL's score, but what a per-sector score would "
        "see when the failure surface fills only part of the scan.",
        "",
    ]
    paper = summary.get("paper", {})
    out_of_reach: list[dict[str, Any]] = []
    for cond, cs in conds.items():
        lines += [f"### {cond}", ""]
        rows = []
        for t in tiles:
            pt = cs["pertile"][t]
            rc = pt["reachability"]
            pv = paper.get(cond, {}).get("tiles", {}).get(t)
            floor = rc["r_geo_floor"]
            reach = "–"
            if pv is not None and floor is not None:
                reach = "yes" if pv >= floor else "**no**"
                if pv < floor:
                    out_of_reach.append({"cond": cond, "tile": t, "paper": pv, **rc})
            rows.append([t, _pct(rc["fail_share"]), _pct(rc.get("fail_lost")), _v(pt["r_geo"]),
                         _v(rc["r_geo_if_failure_beams_lost"]), _v(floor), _v(pv), reach,
                         _v(rc["r_geo_worst_sector"])])
        lines += [*_table(["tile", "f: beams meeting a failure surface",
                           "of those, came back invalid", "R_geo measured",
                           "R_loss (all failure beams lost)", "R_floor (any behaviour)",
                           "paper", "paper reachable", "worst-sector R_geo"], rows), ""]
    if not out_of_reach:
        lines += ["Every paper value is at or above the floor for its tile: the formula can in "
                  "principle produce all of them in this geometry.", ""]
        return lines
    lines += ["**Paper values out of reach of the formula in this geometry** (no material "
              "behaviour can produce them while only a share f of the beams meets the failure "
              "surface):", ""]
    lines += [f"- {o['cond']} {o['tile']}: paper {o['paper']:.2f} < floor "
              f"{o['r_geo_floor']:.2f} (f = {100 * o['fail_share']:.0f} %; even with every "
              f"failure beam lost R_geo would be {o['r_geo_if_failure_beams_lost']:.2f})"
              for o in out_of_reach]
    sectors = [o["r_geo_worst_sector"] for o in out_of_reach
               if o["r_geo_worst_sector"] is not None]
    lost = [o["fail_lost"] for o in out_of_reach if o.get("fail_lost") is not None]
    n_sector_reject = sum(v < REJECT_BELOW for v in sectors)
    lines += ["", "What would have to change. R_geo averages over the whole 360° scan, so a "
              "surface meeting a share f of the beams moves v by at most f: the paper's values "
              "need a different aggregation, one that looks where the failure is."
              + (f" A per-sector R_geo (worst of {DEFAULT_SECTORS} sectors), which sees only "
                 f"the beams of one direction, puts {n_sector_reject} of these {len(sectors)} "
                 f"tiles in reject here (worst-sector means {min(sectors):.2f}–"
                 f"{max(sectors):.2f})." if sectors else ""), ""]
    if lost:
        lines += [f"Of the beams meeting the failure surface in these tiles, "
                  f"{100 * min(lost):.0f}–{100 * max(lost):.0f} % came back invalid; the rest "
                  "returned a range (a wall behind a transmitting pane, a folded ghost, a "
                  "spurious return), which no validity- or spread-based score can tell from a "
                  "true one without a second opinion (R_cross, or a map).", ""]
    return lines


def _corridor_section(corr: Mapping[str, Any] | None) -> list[str]:
    lines = ["## Corridor scenario (acrylic sheets around the robot, then removed)", ""]
    if not corr or not corr.get("phases"):
        return [*lines, "Not run.", ""]
    lines += [f"World `{corr.get('world')}`, {len(corr.get('trials', []))} trial(s). Per phase: "
              "mean of the per-scan values and their 10–90 % range; the paper's values beside.",
              ""]
    rows = []
    for phase, ph in corr["phases"].items():
        pp = PAPER_CORRIDOR.get(phase, {})
        cells = [phase, str(ph["n_scans"])]
        for key in ("r_geo", "r_cross", "r"):
            d = ph[key]
            ours = "–" if d["mean"] is None else f"{d['mean']:.2f} ({d['p10']:.2f}–{d['p90']:.2f})"
            lo_hi = pp.get(key)
            ref = "–" if lo_hi is None else (
                f"{lo_hi[0]:.2f}" if lo_hi[0] == lo_hi[1] else f"{lo_hi[0]:.2f}–{lo_hi[1]:.2f}")
            cells += [ours, ref]
        g = ph.get("gate", {})
        cells.append(f"{_pct(g.get('pass'))} / {_pct(g.get('degraded'))} / "
                     f"{_pct(g.get('reject'))}")
        rows.append(cells)
    lines += [*_table(["phase", "scans", "R_geo ours", "R_geo paper", "R_cross ours",
                       "R_cross paper", "R ours", "R paper", "gate pass/degraded/reject"], rows),
              ""]
    if corr.get("note"):
        lines += [str(corr["note"]), ""]
    return lines
