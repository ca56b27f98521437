"""Detection power: how well each score finds the failure inside the scan.

Ground truth comes from the simulator's ray bookkeeping (`SimRun.true_ranges`, the range a
perfectly opaque world would give, and `beam_surfaces` / `beam_events`, what each ray met):

- A returned beam is **wrong** when its return lies more than ``LABEL_TOL_M`` (5 cm, one cell
  of slam_toolbox's default 0.05 m map) off the surface it should have come from: |r - t| x
  max(cos(incidence), 1/3) > 5 cm, t the true range (the along-beam error projected on the
  wall's normal, the projection capped at 1/3 beyond ~70 deg where the sensor's noise growth
  stops too), or a return where no surface lies within the measurable range. Its cause is what
  the ray did at its first surface: transmitted (glass), folded (mirror), scattered (foil
  multipath), noisy (a true return, but beyond the tolerance), phantom (nothing there).
- A beam is **dropped** when it has no valid return although a surface lies within the
  measurable range.
- A scan's corrupted share = (wrong + dropped) / beams; the scan is **corrupted** when the share
  is at least ``SCAN_SHARE`` (5 %: a twentieth of the beams wrong already bends a scan match).

Evaluation (all numbers from runs through the real `Engine` with the per-beam suite on):

- Scan level: ROC and AUROC of every score for "scan is corrupted", per failure condition, on
  the scans of that condition's runs together with the clean runs' scans (every score is
  reliability-like, low = corrupted; a score a scan does not have counts as 1, nothing found).
  The paper's R_geo, R_cross and R are the baselines.
- Beam level: precision and recall of the mask and of each detector's flags against the wrong
  returned beams, pooled per condition, over all beams and inside the depth camera's field of
  view (the beams whose true surface point projects into the image). Dropped beams are left out
  (the mask acts on returns; a beam without one has nothing to remove) and reported apart.

The map scores need a reference map and a pose estimate. The map is the clean world's walls the
LiDAR sees from the path (what a clean mapping run records; the room walls above the arena never
reach the LiDAR plane's view); the pose estimate is the ground truth plus a localiser-like error
(``POSE_ERROR``: Gauss-Markov, 2 cm and 1 deg standard deviation, 1 s correlation time [E],
typical of AMCL / slam_toolbox localisation in a mapped room), seeded per trial, with the EKF's
twist for deskewing. The detector is told the same 2 cm / 1 deg (its prior). Both come from
the simulator (:mod:`...sim.localisation`), which writes the same map and map -> odom into a
run's bag.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ...core import detector_names
from ...core.map_consistency import SegmentMap
from ...params import BEAM_SUITE, Params
from ...sim.localisation import POSE_ERROR, PoseError, localised_poses, reference_map
from ...types import VerdictKind

__all__ = [
    "CAUSES",
    "DETECTORS",
    "LABEL_TOL_M",
    "POSE_ERROR",
    "SCAN_SHARE",
    "SCORES",
    "BeamLabels",
    "PoseError",
    "RunDetection",
    "auroc",
    "beam_labels",
    "camera_fov_beams",
    "detect_run",
    "detection_params",
    "localised_poses",
    "mask_stream",
    "reference_map",
    "roc_curve",
    "summarise",
    "tracking",
]

LABEL_TOL_M = 0.05   # slam_toolbox's default map resolution: one cell
SCAN_SHARE = 0.05    # a scan with >= 5 % corrupted beams counts as corrupted
_COS_CAP = 1.0 / 3.0

# Scan-level scores (reliability-like, low = bad): the paper's three, then every registered
# detector's score and the mask's (1 - masked share). Per-beam flag sets evaluated against the
# wrong returned beams: the mask's and every detector's. A run carries those of the detectors
# its parameters enable; these constants name those of the defaults with detection on.
BASELINES = ("r_geo", "r_cross", "r")
MASK = "mask"
_DEFAULT_DETECTORS = tuple(detector_names(Params().with_detectors(*BEAM_SUITE)))
NEW_SCORES = (*_DEFAULT_DETECTORS, MASK)
SCORES = BASELINES + NEW_SCORES
DETECTORS = (MASK, *_DEFAULT_DETECTORS)
CAUSES = ("transmitted", "folded", "scattered", "noisy", "phantom")
REGIONS = ("all", "fov")

_CAUSE_OF_EVENT = {2: 0, 3: 1, 4: 2, 1: 3, 0: 4, 6: 4, 5: 4}  # BeamEvent -> CAUSES index


# ------------------------------------------------------------------------------ ground truth


@dataclass(frozen=True, eq=False)
class BeamLabels:
    """Per-beam ground truth of one run, (n_scans, n_beams) arrays (see the module docstring).

    `cause` is an index into CAUSES for wrong beams, -1 otherwise."""

    returned: np.ndarray
    wrong: np.ndarray
    dropped: np.ndarray
    cause: np.ndarray
    fov: np.ndarray

    @property
    def corrupted_share(self) -> np.ndarray:
        n = self.wrong.shape[1] if self.wrong.ndim == 2 else 1
        return (np.count_nonzero(self.wrong, axis=1)
                + np.count_nonzero(self.dropped, axis=1)) / max(n, 1)


def _beam_world_angles(run) -> np.ndarray:
    """(n_scans, n_beams) world direction of every beam, interpolated over the sweep as the
    simulator measures it."""
    scans = run.scans
    n = scans[0].ranges.shape[0]
    t0 = np.array([(s.stamp_ns - run.start_ns) * 1e-9 for s in scans])
    period = scans[0].scan_time
    _, _, yaw0, _, _ = run.trajectory.sample(t0)
    _, _, yaw1, _, _ = run.trajectory.sample(t0 + period)
    myaw = run.world.lidar.mount.rpy[2]
    dyaw = np.angle(np.exp(1j * (yaw1 - yaw0)))
    frac = np.arange(n) / max(n - 1, 1)
    return (yaw0 + myaw)[:, None] + dyaw[:, None] * frac + scans[0].angles()[None, :]


def camera_fov_beams(run) -> np.ndarray:
    """(n_scans, n_beams) bool: the beam's true surface point (its range_max point when nothing
    is hit) projects into the depth image in front of the camera (z > cross_modal.min_z)."""
    n_s = len(run.scans)
    if run.camera is None or run.extrinsic is None or n_s == 0:
        return np.zeros(run.true_ranges.shape, dtype=bool)
    th = run.scans[0].angles()
    t = np.where(np.isfinite(run.true_ranges), run.true_ranges, run.lidar.range_max)
    t = t.astype(np.float64)
    rot, tr = run.extrinsic.rotation, run.extrinsic.translation
    x, y = t * np.cos(th), t * np.sin(th)
    cx = rot[0, 0] * x + rot[0, 1] * y + tr[0]
    cy = rot[1, 0] * x + rot[1, 1] * y + tr[1]
    cz = rot[2, 0] * x + rot[2, 1] * y + tr[2]
    cam = run.camera
    with np.errstate(divide="ignore", invalid="ignore"):
        u = cam.fx * cx / cz + cam.cx
        v = cam.fy * cy / cz + cam.cy
    return (cz > 0.1) & (u >= -0.5) & (u < cam.width - 0.5) & (v >= -0.5) & (v < cam.height - 0.5)


def beam_labels(run, tol_m: float = LABEL_TOL_M) -> BeamLabels:
    """Ground-truth labels of every beam of `run` (see the module docstring)."""
    from ...sim.geometry import segment_arrays

    r = np.vstack([s.ranges for s in run.scans]).astype(np.float64)
    sc = run.scans[0]
    returned = np.isfinite(r) & (r > sc.range_min) & (r < sc.range_max)
    t = run.true_ranges.astype(np.float64)
    measurable = (t >= run.lidar.physical_min_m) & (t <= run.lidar.range_max)
    _, normals = segment_arrays(run.world.walls)
    surf = run.beam_surfaces
    hit = surf >= 0
    nrm = normals[np.where(hit, surf, 0)]
    ang = _beam_world_angles(run)
    cos_i = np.abs(np.cos(ang) * nrm[..., 0] + np.sin(ang) * nrm[..., 1])
    with np.errstate(invalid="ignore"):
        off = np.abs(r - t) * np.maximum(cos_i, _COS_CAP) > tol_m
    wrong = returned & (~measurable | ~hit | off)
    dropped = ~returned & measurable
    cause = np.full(r.shape, -1, dtype=np.int8)
    ev = run.beam_events
    for e, c in _CAUSE_OF_EVENT.items():
        cause[wrong & (ev == e)] = c
    cause[wrong & ~measurable] = CAUSES.index("phantom")
    return BeamLabels(returned, wrong, dropped, cause, camera_fov_beams(run))


def detection_params(params: Params) -> Params:
    """`params` with the in-scan detectors on (the paper's scores and gate unchanged)."""
    return params.with_detectors(*BEAM_SUITE)


# ------------------------------------------------------------------------------ one run


@dataclass(frozen=True, eq=False)
class RunDetection:
    """What one run contributes: per-scan scores and labels, pooled per-beam counts.

    `scores[name]` (n_scans,) for SCORES (NaN: the score was not available on that scan);
    `share` the corrupted share and `positive` = share >= SCAN_SHARE; `counts[(det, region)]`
    = (tp, fp, fn) over wrong returned beams; `causes[(det, cause, region)]` = (caught,
    total); `beams` totals (n_beams, returned, wrong, dropped, masked, fov...)."""

    condition: str
    trial: int
    scores: dict[str, np.ndarray]
    share: np.ndarray
    positive: np.ndarray
    counts: dict[tuple[str, str], tuple[int, int, int]]
    causes: dict[tuple[str, str, str], tuple[int, int]]
    beams: dict[str, int]
    info: dict[str, Any] = field(default_factory=dict)


def _scan_verdicts(params: Params, run, poses, ref_map: Any = None) -> list:
    """The scans' verdicts of `run` with the pose estimates `poses` (driven as every path),
    against `ref_map` (None: without a map) with the LiDAR's mount from the run's TF."""
    mount = run.tf_static[0] if run.tf_static and ref_map is not None else None
    # the EKF's odom poses too: map-less detectors, when enabled, accumulate in that frame
    return [v for v in run.drive(params, poses, end=False, odom=True, ref_map=ref_map,
                                 mount=mount)
            if v.kind is VerdictKind.SCAN]


def detect_run(run, params: Params, *, ref_map: SegmentMap | None = None,
               pose_error: PoseError = POSE_ERROR, seed: int = 0,
               labels: BeamLabels | None = None) -> RunDetection:
    """Run `run` through a fresh Engine with the detectors on and score every scan and beam.

    `ref_map` None builds :func:`reference_map` of the run's world; pass an empty SegmentMap to
    evaluate without a map."""
    p = detection_params(params)
    if ref_map is None:
        ref_map = reference_map(run.world)
    poses = localised_poses(run, pose_error, seed)
    fed = _scan_verdicts(p, run, poses, ref_map if ref_map.n_segments else None)
    lab = labels if labels is not None else beam_labels(run)
    n_s, n_b = lab.wrong.shape
    names = detector_names(p)
    scores = {k: np.full(n_s, np.nan) for k in (*BASELINES, *names, MASK)}
    flags = {d: np.zeros((n_s, n_b), dtype=bool) for d in (MASK, *names)}
    for i, v in enumerate(fed):
        scores["r_geo"][i], scores["r_cross"][i], scores["r"][i] = v.r_geo, v.r_cross, v.r
        if v.mask is not None:
            flags[MASK][i] = v.mask
            scores[MASK][i] = 1.0 - v.n_masked / v.n_beams
        for name, res in (v.detection or {}).items():
            scores[name][i] = res.score
            if res.flags is not None:
                flags[name][i] = res.flags
    wrong = lab.wrong
    counts: dict[tuple[str, str], tuple[int, int, int]] = {}
    causes: dict[tuple[str, str, str], tuple[int, int]] = {}
    regions = {"all": np.ones_like(wrong), "fov": lab.fov}
    for d, fl in flags.items():
        f = fl & lab.returned
        for reg, sel in regions.items():
            tp = int(np.count_nonzero(f & wrong & sel))
            fp = int(np.count_nonzero(f & ~wrong & sel))
            fn = int(np.count_nonzero(~f & wrong & sel))
            counts[(d, reg)] = (tp, fp, fn)
            for ci, cname in enumerate(CAUSES):
                m = wrong & sel & (lab.cause == ci)
                causes[(d, cname, reg)] = (int(np.count_nonzero(f & m)), int(np.count_nonzero(m)))
    share = lab.corrupted_share
    beams = {
        "beams": int(wrong.size),
        "returned": int(np.count_nonzero(lab.returned)),
        "wrong": int(np.count_nonzero(wrong)),
        "dropped": int(np.count_nonzero(lab.dropped)),
        "masked": int(np.count_nonzero(flags["mask"])),
        "fov_beams": int(np.count_nonzero(lab.fov)),
        "fov_masked": int(np.count_nonzero(flags["mask"] & lab.fov)),
    }
    info = {"map_segments": ref_map.n_segments}
    return RunDetection(run.condition, int(run.trial), scores, share, share >= SCAN_SHARE,
                        counts, causes, beams, info)


def mask_stream(run, params: Params, *, with_map: bool = True, pose_error: PoseError = POSE_ERROR,
                seed: int | None = None, ref_map=None) -> list[np.ndarray | None]:
    """`/scan_adapted` of `run` with ``gate.mode: mask`` (the downstream evaluation's `mask`
    stream): per scan the published ranges (None: nothing published). With `with_map` the
    engine has the reference map (`ref_map`, e.g. a GridMap the robot built itself, or by
    default the world's walls) and the localiser-like poses of :func:`detect_run`; without,
    only the camera (and the sector statistic, if the mask uses it) can mask beams."""
    p = params.with_detectors(*BEAM_SUITE).with_values({"gate.mode": "mask"})
    poses = localised_poses(run, pose_error, run.seed if seed is None else seed)
    given = (reference_map(run.world) if ref_map is None else ref_map) if with_map else None
    return [v.adapted for v in _scan_verdicts(p, run, poses, given)]


# ------------------------------------------------------------------------------ ROC


def roc_curve(scores: np.ndarray, positive: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(false-positive rate, true-positive rate, threshold) with a scan called positive when its
    score is <= the threshold (low score = corrupted); NaN scores count as 1.0."""
    s = np.where(np.isfinite(scores), scores, 1.0)
    pos = np.asarray(positive, dtype=bool)
    order = np.argsort(s, kind="stable")
    s, pos = s[order], pos[order]
    thr = np.unique(s)
    tp = np.searchsorted(s, thr, side="right")
    cum_pos = np.concatenate([[0], np.cumsum(pos)])
    n_pos, n_neg = int(pos.sum()), int((~pos).sum())
    tpos = cum_pos[tp]
    fpos = tp - tpos
    tpr = np.concatenate([[0.0], tpos / max(n_pos, 1)])
    fpr = np.concatenate([[0.0], fpos / max(n_neg, 1)])
    return fpr, tpr, np.concatenate([[-np.inf], thr])


def auroc(scores: np.ndarray, positive: np.ndarray) -> float:
    """P(a corrupted scan scores lower than a clean one) + 0.5 P(tie); NaN without both kinds.
    NaN scores count as 1.0."""
    s = np.where(np.isfinite(scores), scores, 1.0)
    pos = np.asarray(positive, dtype=bool)
    n_pos, n_neg = int(pos.sum()), int((~pos).sum())
    if n_pos == 0 or n_neg == 0:
        return math.nan
    # Mann-Whitney with average ranks of the negated scores (low score = high rank)
    order = np.argsort(-s, kind="stable")
    ranks = np.empty(s.size)
    sorted_s = -s[order]
    _, first, cnt = np.unique(sorted_s, return_index=True, return_counts=True)
    avg = first + (cnt + 1) / 2.0
    ranks[order] = np.repeat(avg, cnt)
    return float((ranks[pos].sum() - n_pos * (n_pos + 1) / 2.0) / (n_pos * n_neg))


# ------------------------------------------------------------------------------ summary


def _ranks(x: np.ndarray) -> np.ndarray:
    order = np.argsort(x, kind="stable")
    _, first, cnt = np.unique(x[order], return_index=True, return_counts=True)
    r = np.empty(x.size)
    r[order] = np.repeat(first + (cnt - 1) / 2.0, cnt)
    return r


def tracking(scores: np.ndarray, share: np.ndarray) -> float | None:
    """Spearman rank correlation between -score and the corrupted share over scans (1: the
    score orders scans exactly by how much of them is corrupted); None if either is constant.
    NaN scores count as 1."""
    s = np.where(np.isfinite(scores), scores, 1.0)
    if s.size < 3 or np.ptp(s) == 0 or np.ptp(share) == 0:
        return None
    a, b = _ranks(-s), _ranks(np.asarray(share, dtype=np.float64))
    a, b = a - a.mean(), b - b.mean()
    return float((a * b).sum() / math.sqrt((a * a).sum() * (b * b).sum()))


def _ratio(a: int, b: int) -> float | None:
    return None if b == 0 else a / b


def summarise(runs: Sequence[RunDetection]) -> dict[str, Any]:
    """The detection document for summary.json (plain JSON types)."""
    by_cond: dict[str, list[RunDetection]] = {}
    for rd in runs:
        by_cond.setdefault(rd.condition, []).append(rd)
    # the scores and flag sets the runs carry (those of the detectors their parameters enable)
    scores = list(runs[0].scores) if runs else list(SCORES)
    dets = list(dict.fromkeys(d for d, _ in runs[0].counts)) if runs else list(DETECTORS)
    new_scores = [k for k in scores if k not in BASELINES]
    out: dict[str, Any] = {
        "label": {"tolerance_m": LABEL_TOL_M, "scan_share": SCAN_SHARE,
                  "rule": "a returned beam is wrong when |r - t| max(cos(incidence), 1/3) "
                          "exceeds the tolerance (or nothing is there); a scan is corrupted "
                          "when (wrong + dropped) / beams >= scan_share"},
        "pose_error": {"sigma_xy_m": POSE_ERROR.sigma_xy_m,
                       "sigma_yaw_deg": math.degrees(POSE_ERROR.sigma_yaw_rad),
                       "tau_s": POSE_ERROR.tau_s},
        "scores": scores, "baselines": list(BASELINES), "detectors": dets,
        "conditions": {},
    }
    clean = by_cond.get("clean", [])
    for cond, rds in by_cond.items():
        share = np.concatenate([r.share for r in rds])
        pos = np.concatenate([r.positive for r in rds])
        beams = {k: int(sum(r.beams[k] for r in rds)) for k in rds[0].beams}
        doc: dict[str, Any] = {
            "runs": len(rds), "scans": int(share.size),
            "corrupted_scans": int(pos.sum()),
            "corrupted_share_mean": float(share.mean()) if share.size else None,
            "beams": beams,
            "mask_removed_share": _ratio(beams["masked"], beams["beams"]),
            "mask_removed_share_fov": _ratio(beams["fov_masked"], beams["fov_beams"]),
            "map_segments": rds[0].info.get("map_segments"),
        }
        pr: dict[str, Any] = {}
        for d in dets:
            for reg in REGIONS:
                tp = sum(r.counts[(d, reg)][0] for r in rds)
                fp = sum(r.counts[(d, reg)][1] for r in rds)
                fn = sum(r.counts[(d, reg)][2] for r in rds)
                pr[f"{d}/{reg}"] = {"tp": tp, "fp": fp, "fn": fn,
                                    "precision": _ratio(tp, tp + fp),
                                    "recall": _ratio(tp, tp + fn)}
        doc["beam_pr"] = pr
        cz: dict[str, Any] = {}
        for d in ("mask",):
            for reg in REGIONS:
                for cname in CAUSES:
                    caught = sum(r.causes[(d, cname, reg)][0] for r in rds)
                    total = sum(r.causes[(d, cname, reg)][1] for r in rds)
                    cz[f"{d}/{cname}/{reg}"] = {"caught": caught, "total": total,
                                                "recall": _ratio(caught, total)}
        doc["cause_recall"] = cz
        doc["tracking"] = {k: tracking(np.concatenate([r.scores[k] for r in rds]), share)
                           for k in scores}
        if cond != "clean" and clean:
            au: dict[str, Any] = {}
            for k in scores:
                s = np.concatenate([r.scores[k] for r in clean + rds])
                p = np.concatenate([r.positive for r in clean + rds])
                au[k] = auroc(s, p)
                au[k] = None if math.isnan(au[k]) else au[k]
            doc["auroc"] = au
            new = {k: v for k, v in au.items() if k in new_scores and v is not None}
            if new:
                best = max(new, key=lambda k: new[k])
                doc["best_new_score"] = {"score": best, "auroc": new[best]}
        out["conditions"][cond] = doc
    out["targets"] = _targets(out["conditions"])
    return out


def _targets(conds: Mapping[str, Any]) -> dict[str, Any]:
    """The issue's targets, each with the measured value and met / missed."""
    t: dict[str, Any] = {}
    for c in ("glass", "mirror", "shining"):
        b = conds.get(c, {}).get("best_new_score")
        if b is not None:
            t[f"auroc_best_new/{c}"] = {"target": ">= 0.95", "value": b["auroc"],
                                        "score": b["score"], "met": b["auroc"] >= 0.95}
    for c in ("mirror", "shining"):
        pr = conds.get(c, {}).get("beam_pr", {}).get("mask/fov")
        if pr is not None and pr["precision"] is not None and pr["recall"] is not None:
            t[f"mask_fov/{c}"] = {"target": "recall >= 0.9 at precision >= 0.9",
                                  "precision": pr["precision"], "recall": pr["recall"],
                                  "met": pr["recall"] >= 0.9 and pr["precision"] >= 0.9}
    cl = conds.get("clean")
    if cl is not None and cl.get("mask_removed_share") is not None:
        v = cl["mask_removed_share"]
        t["clean_mask_removed"] = {"target": "< 1 % of beams", "value": v, "met": v < 0.01}
    return t
