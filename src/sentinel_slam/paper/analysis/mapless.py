"""Map-less detection: how well the robot's own evidence over time finds glass, mirrors, foil.

The detectors (`evidence`, `mirror`, `flicker` in :mod:`..core.detectors`) see only the scans
and the laser's pose in the odom frame (the EKF's odometry composed with the laser mount, the
twist for deskewing), never a map or the ground truth. Labels come from the simulator's beam
bookkeeping exactly as :mod:`.detection` makes them (a returned beam more than one 5 cm map cell
off the surface it should have come from is wrong; its cause is what the ray did first).

Measured here, per run and pooled by world and condition:

- per-beam precision / recall of each detector's flags and of their union (the map-less mask)
  against the wrong returned beams, and recall by cause (transmitted = glass, folded = mirror,
  scattered / noisy = foil);
- scan-level AUROC of the union's flagged share for "scan has >= 5 % corrupted beams", on runs
  where failure surfaces are in view for part of the path only (the office world);
- time to first detection: from the first scan whose wrong beams reach the scan share rule
  after a stretch without, to the first flagged wrong beam;
- the false-alarm share: flagged beams / beams (and / valid beams) on clean runs.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ...core.detectors import build_detectors
from ...core.detectors.base import ScanContext
from ...core.map_consistency import LaserMotion
from ...params import Params
from .detection import CAUSES, SCAN_SHARE, BeamLabels, auroc, beam_labels

__all__ = [
    "MAPLESS",
    "MaplessRun",
    "laser_motion",
    "mapless_params",
    "pr_table",
    "report_lines",
    "run_contexts",
    "run_detectors",
    "score_run",
    "summarise_mapless",
    "surface_materials",
]

MAPLESS = ("evidence", "mirror", "flicker")


def mapless_params(params: Params, which: Sequence[str] = MAPLESS) -> Params:
    """`params` with the named map-less detectors switched on."""
    return params.with_values({f"detection.{k}.enabled": True for k in which})


def laser_motion(x: float, y: float, yaw: float, v: float, w: float,
                 mount: tuple[float, float, float]) -> LaserMotion:
    """The laser's pose and sweep twist (laser frame) from base_link's pose and body twist
    (forward speed `v`, yaw rate `w`) and the laser mount (x, y, yaw on base_link)."""
    mx, my, myaw = mount
    c, s = math.cos(yaw), math.sin(yaw)
    bvx, bvy = v - w * my, w * mx           # velocity of the mount point, base frame
    cm, sm = math.cos(myaw), math.sin(myaw)
    return LaserMotion(x + c * mx - s * my, y + s * mx + c * my, yaw + myaw,
                       cm * bvx + sm * bvy, -sm * bvx + cm * bvy, w)


def _mount(run) -> tuple[float, float, float]:
    tf = run.tf_static[0] if run.tf_static else None
    if tf is None:
        return (0.0, 0.0, 0.0)
    m = tf.matrix
    return (float(m[0, 3]), float(m[1, 3]), math.atan2(float(m[1, 0]), float(m[0, 0])))


def run_contexts(run, params: Params) -> Iterator[ScanContext]:
    """One ScanContext per scan of a simulated run with the laser's pose in the odom frame
    from the EKF (interpolated at the scan's stamp: the first beam)."""
    from ...core.geometric import effective_limits

    ekf = run.odometry_filtered
    st = ekf.stamp_ns.astype(np.float64)
    yaw_u = np.unwrap(ekf.yaw)
    mount = _mount(run)
    for sc in run.scans:
        t = float(sc.stamp_ns)
        x, y = float(np.interp(t, st, ekf.x)), float(np.interp(t, st, ekf.y))
        yaw = float(np.interp(t, st, yaw_u))
        v, w = float(np.interp(t, st, ekf.v)), float(np.interp(t, st, ekf.w))
        limits = effective_limits(sc, params.geometric)
        r = sc.ranges
        with np.errstate(invalid="ignore"):
            valid = np.isfinite(r) & (r > limits[0]) & (r < limits[1])
        yield ScanContext(scan=sc, valid=valid, limits=limits,
                          laser_in_odom=laser_motion(x, y, yaw, v, w, mount))


def run_detectors(contexts, params: Params, n_beams: int | None = None
                  ) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray], np.ndarray]:
    """Feed `contexts` to the enabled map-less detectors of `params` in order.

    Returns per detector the (n_scans, n_beams) flags and the (n_scans,) scores, and the
    per-scan wall-clock cost of all detectors together (s)."""
    dets = [d for d in build_detectors(params) if d.name in MAPLESS]
    flags: dict[str, list[np.ndarray]] = {d.name: [] for d in dets}
    scores: dict[str, list[float]] = {d.name: [] for d in dets}
    cost: list[float] = []
    for ctx in contexts:
        t0 = time.perf_counter()
        res = [(d.name, d.score(ctx)) for d in dets]
        cost.append(time.perf_counter() - t0)
        for name, r in res:
            f = r.flags if r.flags is not None else np.zeros(ctx.n_beams, dtype=bool)
            flags[name].append(f)
            scores[name].append(r.score)
    out_f = {k: (np.vstack(v) if v else np.zeros((0, n_beams or 0), bool))
             for k, v in flags.items()}
    return out_f, {k: np.asarray(v) for k, v in scores.items()}, np.asarray(cost)


@dataclass(frozen=True, eq=False)
class MaplessRun:
    """One run's map-less detection outcome (see the module docstring).

    `counts[det]` = (tp, fp, fn) over returned beams; `materials[(det, material)]` = (tp, fp,
    fn) over the returned beams whose first surface is of that failure material;
    `causes[(det, cause)]` = (caught, total); `positive` marks scans whose failure-surface
    share (wrong beams first met on a failure material / beams) reaches SCAN_SHARE."""

    world: str
    condition: str
    trial: int
    counts: dict[str, tuple[int, int, int]]
    materials: dict[tuple[str, str], tuple[int, int, int]]
    causes: dict[tuple[str, str], tuple[int, int]]
    flagged_share: np.ndarray                         # (n_scans,) union flags / beams
    positive: np.ndarray                              # (n_scans,)
    first_detection_s: list[float]                    # per onset of a failure stretch
    beams: dict[str, int]
    cost_s: np.ndarray
    flags: dict[str, np.ndarray] = field(default_factory=dict, repr=False)
    info: dict[str, Any] = field(default_factory=dict)


def _onsets(positive: np.ndarray, quiet: int) -> list[int]:
    """Scan indices where a positive stretch starts after at least `quiet` negative scans
    (the run's first scan counts as an onset when it is already positive)."""
    out, calm = [], quiet
    for i, p in enumerate(positive.tolist()):
        if p and calm >= quiet:
            out.append(i)
        calm = 0 if p else calm + 1
    return out


def surface_materials(run) -> tuple[np.ndarray, list[str]]:
    """(n_scans, n_beams) index into the returned list of failure materials of each beam's
    first surface (-1: none or not a failure material)."""
    walls = run.world.walls
    fail = run.world.failure_wall_mask()
    names = sorted({w.material for w, f in zip(walls, fail, strict=True) if f})
    lut = np.array([names.index(w.material) if f else -1
                    for w, f in zip(walls, fail, strict=True)] + [-1], dtype=np.int64)
    surf = run.beam_surfaces.astype(np.int64)
    return lut[np.where(surf >= 0, surf, len(walls))], names


def score_run(run, params: Params, *, world: str = "", labels: BeamLabels | None = None,
              quiet_s: float = 2.0, horizon_s: float = 10.0, keep_flags: bool = False
              ) -> MaplessRun:
    """Run the map-less detectors over `run` and compare with its labels.

    The scan-level positive is the failure-surface share, not detection.py's all-causes
    share: at building scale a painted wall 10 m away returns with ~5 cm noise, so by the
    all-causes rule almost every scan of the office is "corrupted" whether a failure surface
    is in view or not. Time to first detection runs from each onset of a positive stretch
    (after `quiet_s` without) to the first flagged wrong beam on a failure surface, capped at
    `horizon_s` (inf = not within it)."""
    p = params if any(getattr(params.detection, k).enabled for k in MAPLESS) \
        else mapless_params(params)
    lab = labels if labels is not None else beam_labels(run)
    flags, _, cost = run_detectors(run_contexts(run, p), p, lab.wrong.shape[1])
    union = np.zeros_like(lab.wrong)
    for f in flags.values():
        union |= f
    flags = {**flags, "mapless": union}
    mat, mat_names = surface_materials(run)
    wrong, ret = lab.wrong, lab.returned
    counts, materials, causes = {}, {}, {}
    for name, f in flags.items():
        f = f & ret
        counts[name] = (int(np.count_nonzero(f & wrong)), int(np.count_nonzero(f & ~wrong)),
                        int(np.count_nonzero(~f & wrong & ret)))
        for mi, mname in enumerate(mat_names):
            on = ret & (mat == mi)
            materials[(name, mname)] = (int(np.count_nonzero(f & wrong & on)),
                                        int(np.count_nonzero(f & ~wrong & on)),
                                        int(np.count_nonzero(~f & wrong & on)))
        for ci, cname in enumerate(CAUSES):
            m = wrong & (lab.cause == ci)
            causes[(name, cname)] = (int(np.count_nonzero(f & m)), int(np.count_nonzero(m)))
    n_b = max(wrong.shape[1], 1)
    fail_wrong = wrong & (mat >= 0)
    positive = np.count_nonzero(fail_wrong, axis=1) / n_b >= SCAN_SHARE
    stamps = np.array([s.stamp_ns for s in run.scans], dtype=np.float64) * 1e-9
    period = float(np.median(np.diff(stamps))) if stamps.size > 1 else 0.1
    caught = np.any(union & fail_wrong, axis=1)
    firsts = []
    for i in _onsets(positive, max(1, round(quiet_s / period))):
        later = np.flatnonzero(caught[i:])
        dt = stamps[i + later[0]] - stamps[i] if later.size else math.inf
        firsts.append(float(dt) if dt <= horizon_s else math.inf)
    beams = {"beams": int(wrong.size), "returned": int(np.count_nonzero(ret)),
             "wrong": int(np.count_nonzero(wrong)),
             "wrong_on_failure_surfaces": int(np.count_nonzero(fail_wrong)),
             **{f"flagged_{k}": int(np.count_nonzero(f & ret)) for k, f in flags.items()}}
    return MaplessRun(world or run.world.name, run.condition, int(run.trial), counts,
                      materials, causes, np.count_nonzero(union, axis=1) / n_b, positive,
                      firsts, beams, cost, flags if keep_flags else {})


def _ratio(a: float, b: float) -> float | None:
    return None if b == 0 else a / b


def summarise_mapless(runs: Sequence[MaplessRun], with_cost: bool = True) -> dict[str, Any]:
    """Pooled numbers per (world, condition): JSON types. `with_cost`: the measured wall-clock
    cost per scan too (``cost_ms``); the experiment leaves it out, as its outputs are the same
    on every run and machine (the cost is `benchmarks/bench_mapless.py`'s)."""
    groups: dict[str, list[MaplessRun]] = {}
    for r in runs:
        groups.setdefault(f"{r.world}/{r.condition}", []).append(r)
    out: dict[str, Any] = {}
    for key, rs in groups.items():
        doc: dict[str, Any] = {"runs": len(rs)}
        beams = {k: sum(r.beams[k] for r in rs) for k in rs[0].beams}
        doc["beams"] = beams
        doc["flagged_share"] = {k[len("flagged_"):]: _ratio(v, beams["beams"])
                                for k, v in beams.items() if k.startswith("flagged_")}
        doc["flagged_share_of_valid"] = {k[len("flagged_"):]: _ratio(v, beams["returned"])
                                         for k, v in beams.items() if k.startswith("flagged_")}
        pr = {}
        for name in rs[0].counts:
            tp, fp, fn = (sum(r.counts[name][j] for r in rs) for j in range(3))
            pr[name] = {"tp": tp, "fp": fp, "fn": fn, "precision": _ratio(tp, tp + fp),
                        "recall": _ratio(tp, tp + fn)}
        doc["beam_pr"] = pr
        mats = sorted({m for r in rs for (_, m) in r.materials})
        doc["material_pr"] = {}
        for name in rs[0].counts:
            for m in mats:
                tp, fp, fn = (sum(r.materials.get((name, m), (0, 0, 0))[j] for r in rs)
                              for j in range(3))
                doc["material_pr"][f"{name}/{m}"] = {
                    "tp": tp, "fp": fp, "fn": fn, "precision": _ratio(tp, tp + fp),
                    "recall": _ratio(tp, tp + fn)}
        doc["cause_recall"] = {
            f"{name}/{c}": {"caught": sum(r.causes[(name, c)][0] for r in rs),
                            "total": sum(r.causes[(name, c)][1] for r in rs),
                            "recall": _ratio(sum(r.causes[(name, c)][0] for r in rs),
                                             sum(r.causes[(name, c)][1] for r in rs))}
            for name in rs[0].counts for c in CAUSES}
        share = np.concatenate([r.flagged_share for r in rs])
        pos = np.concatenate([r.positive for r in rs])
        a = auroc(-share, pos)
        doc["scan_auroc"] = None if not math.isfinite(a) else float(a)
        doc["corrupted_scans"] = int(pos.sum())
        doc["scans"] = int(pos.size)
        fd = [f for r in rs for f in r.first_detection_s]
        doc["first_detection_s"] = {
            "onsets": len(fd),
            "detected": int(sum(math.isfinite(f) for f in fd)),
            "median": float(np.median(fd)) if fd else None,
            "max_finite": max((f for f in fd if math.isfinite(f)), default=None)}
        if with_cost:
            cost = np.concatenate([r.cost_s for r in rs])
            doc["cost_ms"] = {"p50": float(np.percentile(cost, 50) * 1e3),
                              "p95": float(np.percentile(cost, 95) * 1e3)}
        out[key] = doc
    return out


def pr_table(doc: Mapping[str, Any]) -> list[str]:
    """Markdown rows: world/condition, detector, precision, recall, flagged share."""
    rows = ["| run set | detector | precision | recall | flagged / beams |",
            "|---|---|---|---|---|"]

    def f(x):
        return "–" if x is None else f"{x:.3f}"

    for key, d in doc.items():
        for name, pr in d["beam_pr"].items():
            rows.append(f"| {key} | {name} | {f(pr['precision'])} | {f(pr['recall'])} | "
                        f"{f(d['flagged_share'][name])} |")
    return rows


def report_lines(doc: Mapping[str, Any] | None) -> list[str]:
    """The experiment report's section on the map-less detectors (markdown lines) from
    :func:`summarise_mapless`'s document; nothing when they were not run."""
    if not doc:
        return []

    def f(x, nd=3):
        return "–" if x is None else f"{x:.{nd}f}"

    costs = all("cost_ms" in d for d in doc.values())
    lines = [
        "## Detection without a map: the robot's own evidence", "",
        "The evidence-grid, mirror-symmetry and flicker detectors on the same runs and labels "
        "as the section above, fed only the scans and the EKF's odometry (no map, no ground "
        "truth). `mapless` is their union, the mask they would publish; compare it with the "
        "map-aware `mask` rows above. Per-beam precision / recall against the wrong returned "
        "beams:", "",
        *pr_table(doc), "",
        "| run set | scans | scan AUROC | onsets detected | first detection median (s) |"
        + (" cost p50 (ms / scan) |" if costs else ""),
        "|---|---|---|---|---|" + ("---|" if costs else ""),
    ]
    for key, d in doc.items():
        fd = d["first_detection_s"]
        lines.append(f"| {key} | {d['scans']} | {f(d['scan_auroc'])} | "
                     f"{fd['detected']} of {fd['onsets']} | {f(fd['median'], 2)} |"
                     + (f" {f(d['cost_ms']['p50'], 2)} |" if costs else ""))
    lines += ["", "A scan AUROC needs scans with and without a failure surface in view; in the "
              "arena the obstacle is always in view, so it is not meaningful there (it is in a "
              "world where failure surfaces come into view for part of the path only, such "
              "as the built-in office).", ""]
    return lines


def _planar(m: np.ndarray) -> tuple[float, float, float]:
    return float(m[0, 3]), float(m[1, 3]), math.atan2(float(m[1, 0]), float(m[0, 0]))


def bag_contexts(path, params: Params, scan_topic: str = "/scan", odom_frame: str = "odom"
                 ) -> Iterator[ScanContext]:
    """ScanContexts of a recorded bag with the laser's pose in `odom_frame` from its TF
    (odom -> base_link, dynamic, interpolated at each scan's stamp; base_link -> laser from
    /tf_static). The twist for deskewing comes from consecutive odom poses. Scans before the
    first or after the last odom transform get no pose (the detectors then say so)."""
    from ...core.geometric import effective_limits
    from ...ros.bag import BagReader
    from ...ros.messages import msg_to_scan, tfmsg_to_transforms
    from ...ros.tf import TfTree

    static = TfTree()
    odom_t: list[int] = []
    odom_p: list[tuple[float, float, float]] = []
    base = None
    with BagReader(path) as bag:
        for raw in bag.messages(bag.connections_for(["/tf", "/tf_static"])):
            for st, tr in tfmsg_to_transforms(bag.deserialize(raw)):
                if raw.connection.topic == "/tf_static":
                    static.add(tr, static=True)
                elif tr.target == odom_frame:
                    base = tr.source
                    odom_t.append(st)
                    odom_p.append(_planar(tr.matrix))
        order = np.argsort(np.asarray(odom_t, np.int64), kind="stable")
        ot = np.asarray(odom_t, np.float64)[order]
        op = np.asarray(odom_p, np.float64).reshape(-1, 3)[order]
        if op.size:
            op[:, 2] = np.unwrap(op[:, 2])
        for raw in bag.messages(bag.connections_for([scan_topic])):
            sc = msg_to_scan(bag.deserialize(raw))
            limits = effective_limits(sc, params.geometric)
            r = sc.ranges
            with np.errstate(invalid="ignore"):
                valid = np.isfinite(r) & (r > limits[0]) & (r < limits[1])
            lm = None
            t = float(sc.stamp_ns)
            mount_tf = static.lookup(base, sc.frame) if base else None
            if ot.size >= 2 and ot[0] <= t <= ot[-1] and mount_tf is not None:
                x, y, yaw = (float(np.interp(t, ot, op[:, k])) for k in range(3))
                j = int(np.clip(np.searchsorted(ot, t), 1, ot.size - 1))
                dt = (ot[j] - ot[j - 1]) * 1e-9
                if dt > 0:
                    dx, dy = op[j, 0] - op[j - 1, 0], op[j, 1] - op[j - 1, 1]
                    v = (math.cos(yaw) * dx + math.sin(yaw) * dy) / dt
                    w = (op[j, 2] - op[j - 1, 2]) / dt
                else:
                    v = w = 0.0
                lm = laser_motion(x, y, yaw, v, w, _planar(mount_tf.matrix))
            yield ScanContext(scan=sc, valid=valid, limits=limits, laser_in_odom=lm)


def mask_mapless_stream(run, params: Params) -> list[np.ndarray]:
    """The scans with the map-less detectors' flagged beams set to +inf (no return) and
    nothing else changed: what SLAM receives from a map-less per-beam mask."""
    p = params if any(getattr(params.detection, k).enabled for k in MAPLESS) \
        else mapless_params(params)
    flags, _, _ = run_detectors(run_contexts(run, p), p, run.scans[0].n_beams if run.scans else 0)
    out = []
    for i, s in enumerate(run.scans):
        r = np.array(s.ranges, dtype=np.float32)  # a copy: scans stay read-only
        for f in flags.values():
            r[f[i]] = np.inf
        out.append(r)
    return out
