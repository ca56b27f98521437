"""SENTINEL parameters: nested frozen dataclasses with the paper's defaults.

Every number of the method lives here, with its unit and where it comes from; a detector's
own block lives in the detector's file and joins ``detection`` through the detector registry
(:func:`detection_class`), so files, overrides, dumps and the reference include it. One YAML
file in ROS 2 parameter-file form (``sentinel: {ros__parameters: {...}}``) serves the library,
the CLI and a ROS 2 launch. Loading never clamps or "fixes" a value: an unknown key, a wrong
type or an out-of-range value raises :class:`~sentinel_slam.errors.ParameterError` naming the key.

A file may be partial: missing keys take the defaults of the profile the file names
(the shipping default, ``deployment``, if it names none).
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import types
import typing
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from .errors import ParameterError
from .paramfields import param

__all__ = [
    "BEAM_SUITE",
    "DEFAULT_PROFILE",
    "PROFILES",
    "AdaptationParams",
    "CrossModalParams",
    "DetectionParams",
    "ExtrinsicParams",
    "FusionParams",
    "GateParams",
    "GeometricParams",
    "LiveParams",
    "Params",
    "ReflectionParams",
    "SessionMapParams",
    "TopicParams",
    "WatchdogParams",
    "describe_detectors",
    "detection_class",
    "detector_switches",
    "dump_params",
    "get_profile",
    "load_params",
    "mask_sources",
    "masking_detectors",
    "params_from_dict",
    "params_from_yaml",
    "params_to_dict",
    "running_maskers",
]

NODE_NAME = "sentinel"


# The field helper every block uses (detectors' own blocks too).
_p = param


@dataclass(frozen=True)
class TopicParams:
    scan: str = _p("/scan", source="LiDAR drivers' default topic",
                   doc="sensor_msgs/LaserScan input (best-effort)")
    depth: str = _p("/camera/depth/image_rect_raw", source="realsense-ros 4.54 and earlier",
                    doc="sensor_msgs/Image depth input; empty string = LiDAR-only")
    camera_info: str = _p("/camera/depth/camera_info", source="realsense-ros 4.54 and earlier",
                        doc="sensor_msgs/CameraInfo of the depth image (intrinsics)")
    odometry: str = _p("/odometry/filtered", source="robot_localization EKF output")
    tf: str = _p("/tf", source="tf2 convention")
    tf_static: str = _p("/tf_static", source="tf2 convention",
                         doc="laser -> camera extrinsic")
    scan_adapted: str = _p("/scan_adapted", source="the gated scan for SLAM",
                            doc="remap slam_toolbox's scan topic here")
    r_geo: str = _p("/sentinel/r_geo", doc="std_msgs/Float32 per scan")
    r_cross: str = _p("/sentinel/r_cross", doc="std_msgs/Float32 per scan")
    reliability: str = _p("/sentinel/reliability", doc="std_msgs/Float32 R per scan")
    diagnostics: str = _p("/diagnostics", source="diagnostic_msgs convention")
    localizability: str = _p("/sentinel/localizability", source="fixed output name",
                             doc="std_msgs/Float32 per scored scan, in [0, 1] (1 = the scan "
                                 "fixes every direction of the pose); only with "
                                 "detection.localizability.enabled")


@dataclass(frozen=True)
class GeometricParams:
    alpha: float = _p(0.6, "-", "paper eq. 3", lo=0.0, hi=1.0,
                      doc="weight of the validity ratio v in R_geo")
    var_max: float = _p(2.0, "m^2", "paper eq. 2", lo=0.0, lo_open=True,
                        doc="range variance at which the variance score s reaches 0")
    override_range_limits: bool = _p(False, source="paper: validity from the message's limits",
                                     doc="use r_min/r_max below instead of the message's")
    r_min: float = _p(0.0, "m", "sensor datasheet", lo=0.0,
                      doc="valid iff r_min < b (when overridden)")
    r_max: float = _p(100.0, "m", "sensor datasheet", lo=0.0, lo_open=True,
                      doc="valid iff b < r_max (when overridden)")
    # For real buildings; the paper's values below leave the paper's R_geo unchanged.
    variance_model: str = _p("absolute",
                             source="paper eq. 2 (absolute); log and relative are scale-free "
                                    "for rooms larger than the paper's arena",
                             choices=("absolute", "log", "relative"),
                             doc="dispersion in s: absolute = var(b) [m^2] vs var_max; log = "
                                 "var(ln b), relative = var(b)/mean(b)^2, both vs rel_var_max")
    rel_var_max: float = _p(3.2, "-", "the paper's var_max in the scan's own scale: var_max x "
                            "median var(ln b) / median var(b) of the clean simulated arena",
                            lo=0.0, lo_open=True,
                            doc="dimensionless dispersion at which s reaches 0 (log, relative); "
                                "today's simulator gives 2 x 0.397 / 0.261 = 3.05, 3.2 keeps 5 % "
                                "of margin for buildings not seen")
    validity_floor: float = _p(1.0, "-", "1 = paper; lower credits beams lost to open space",
                               lo=0.0, lo_open=True, hi=1.0,
                               doc="validity term = min(1, v / validity_floor)")


@dataclass(frozen=True)
class CrossModalParams:
    enabled: bool = _p(True, source="paper 4.B", doc="false = LiDAR-only mode (R = R_geo)")
    rate_hz: float = _p(5.0, "Hz", "paper 4.B", lo=0.0, lo_open=True,
                        doc="maximum rate of R_cross updates")
    depth_window: int = _p(3, "px", "median against depth speckle and holes", lo=1,
                           doc="odd side of the median window")
    agree_threshold: float = _p(0.3, "m", "paper eq. 4", lo=0.0, lo_open=True)
    n_min: int = _p(10, "beams", "paper eq. 4", lo=0, doc="below this R_cross = 0")
    min_z: float = _p(0.1, "m", "depth camera minimum range", lo=0.0,
                       doc="points with z <= min_z not comparable")
    sync_tolerance_s: float = _p(0.1, "s", "one scan period at 10 Hz", lo=0.0,
                                 doc="max |t_scan - t_depth| for pairing")
    stale_s: float = _p(1.0, "s", "the paper's 1 s timeout", lo=0.0, lo_open=True,
                        doc="a held R_cross older than this counts as 0")


@dataclass(frozen=True)
class ExtrinsicParams:
    source: str = _p("tf_static", source="tf2: drivers publish the mount",
                     choices=("tf_static", "parameters"),
                     doc="where T_cam<-laser comes from")
    fallback_to_parameters: bool = _p(False, source="bags recorded without /tf_static",
                                      doc="use the values below when /tf_static lacks the chain")
    laser_frame: str = _p("", doc="empty = the scans' frame_id")
    camera_frame: str = _p("", doc="empty = the CameraInfo's frame_id")
    camera_in_laser_xyz: tuple[float, ...] = _p(
        (0.0, 0.0, 0.0), "m", doc="camera optical frame origin in the laser frame")
    # Default: the optical frame of a camera at the laser looking along the laser's +x
    # (REP 103 body -> optical rotation), so a fallback with only xyz set still looks forward.
    camera_in_laser_rpy: tuple[float, ...] = _p(
        (-math.pi / 2, 0.0, -math.pi / 2), "rad",
        doc="camera optical frame orientation in the laser frame (roll, pitch, yaw)")


@dataclass(frozen=True)
class WatchdogParams:
    enabled: bool = _p(True, source="paper 4.B")
    timeout_s: float = _p(1.0, "s", "paper 4.B", lo=0.0, lo_open=True,
                          doc="no scan for this long -> R_geo = 0, reason timeout")
    period_s: float = _p(0.0, "s", "the scans' own period", lo=0.0,
                         doc="watchdog emission period; 0 = scan_time, else median spacing")
    timeout_periods: float = _p(0.0, "periods",
                                "0 = paper; slow scanners and decimated logs need more", lo=0.0,
                                doc="timeout = max(timeout_s, timeout_periods x nominal period)")
    max_gap_s: float = _p(3600.0, "s", "engineering: a longer silence is a clock jump", lo=0.0,
                          lo_open=True,
                          doc="ticks stop this long after the last scan (bounds a stamp jump)")


@dataclass(frozen=True)
class AdaptationParams:
    """Online baseline of the scan dispersion (off in the paper profile)."""

    enabled: bool = _p(False, source="learns the building's normal dispersion on line",
                       doc="limit of s = max(configured limit, margin x learned baseline)")
    warmup_s: float = _p(30.0, "s", "a few hundred scans at 10 Hz", lo=0.0,
                         doc="baseline = median dispersion of the accepted scans of warm-up")
    tau_s: float = _p(0.0, "s", "0 = frozen after warm-up", lo=0.0,
                      doc="after warm-up: time constant of a slow robust baseline; 0 = frozen")
    margin: float = _p(8.0, "-", "paper var_max / median variance of the clean arena",
                       lo=0.0, lo_open=True, doc="learned limit = margin x baseline")
    freeze_below_cross: float = _p(0.6, "-", "the gate's pass threshold", lo=0.0, hi=1.0,
                                   doc="no learning while a camera's R_cross is below this")
    freeze_below_validity: float = _p(0.5, "-", "half the beams lost is not normal", lo=0.0,
                                      hi=1.0, doc="no learning from scans with validity below this")
    freeze_when_degraded: bool = _p(True, source="never learn a failure as normal",
                                    doc="after warm-up, learn only from scans the gate passed")


@dataclass(frozen=True)
class FusionParams:
    beta: float = _p(0.69, "-", "paper eq. 5 (its corridor table implies 0.5)", lo=0.0, hi=1.0,
                     doc="weight of R_geo in R")


@dataclass(frozen=True)
class GateParams:
    pass_above: float = _p(0.6, "-", "paper eq. 6", lo=0.0, hi=1.0)
    reject_below: float = _p(0.3, "-", "paper eq. 6", lo=0.0, hi=1.0)
    reject_after: int = _p(5, "frames", "paper 4.B", lo=1,
                           doc="consecutive R < reject_below frames that enter REJECT")
    restore_after: int = _p(10, "frames", "paper 4.B", lo=1,
                            doc="consecutive R > pass_above frames that leave REJECT")
    # Slow scanners: the same hysteresis as time constants. 0 = the counts above.
    reject_after_s: float = _p(0.0, "s", "0 = paper; its 5 frames at 10 Hz = 0.5 s", lo=0.0,
                               doc="if > 0: reject_after = max(min_frames, frames of the nominal "
                                   "scan period spanning this time)")
    restore_after_s: float = _p(0.0, "s", "0 = paper; its 10 frames at 10 Hz = 1.0 s",
                                lo=0.0, doc="if > 0: restore_after likewise")
    min_frames: int = _p(2, "frames", "one frame alone never moves the gate", lo=1,
                         doc="floor of the counts derived from seconds")
    noise_sigma: float = _p(0.05, "m", "paper 4.B", lo=0.0,
                            doc="std of the Gaussian noise added in DEGRADED")
    seed: int = _p(0, "-", doc="seed of the degradation noise generator")
    reject_output: str = _p("inf", source="REP 117: +inf = no return",
                            choices=("inf", "nan", "drop"),
                            doc="what REJECT publishes")
    mode: str = _p("scan", source="paper (scan); mask keeps the good beams",
                   choices=("scan", "mask"),
                   doc="scan = the paper's whole-scan outputs; mask = PASS and DEGRADED publish "
                       "the scan with only the beams of the detection mask set to +inf "
                       "(needs a detector with enabled and mask on; the summary names them); "
                       "REJECT as in scan")










@dataclass(frozen=True)
class ReflectionParams:
    """Reflection-aware mapping (`sentinel map`): per cell and viewing direction, the returns and
    pass-throughs of a whole recording; specular surfaces (glass panes, mirror faces) drawn into
    the map, a mirror's ghosts left out of it."""

    direction_bins: int = _p(36, "bins", "[E] 10 deg: a triangulation scanner's glass returns "
                             "(within ~4 deg of normal) fill one or two bins", lo=3, hi=360,
                             doc="viewing-direction bins per cell")
    tile_cells: int = _p(64, "cells", "[E] 3.2 m tiles at 5 cm: a session keeps the few around "
                         "the robot", lo=4, doc="side of the square tiles the grid is kept in")
    pass_margin_m: float = _p(0.30, "m", "[E] pose error and range noise draw a wall a few "
                              "cells thick, and beams cross its cells ending within ~0.3 m "
                              "behind its line at 70 deg; a see-through return or a mirror's "
                              "ghost lands a room's depth behind", lo=0.0,
                              doc="a crossing is through a surface when the beam's return lies "
                                  "this far behind the surface's line")
    line_radius_cells: int = _p(2, "cells", "[E] 25 cm squares: a pane's or wall's cells around "
                                "a cell give its line; a few stray returns in front of a wall "
                                "lie on the wall's", lo=1,
                                doc="cells either side whose returns fit each cell's surface "
                                    "line")
    narrow_resultant: float = _p(0.9, "-", "mean resultant length of directions spread "
                                 "evenly over +-45 deg: a pane's or mirror's returns, near its "
                                 "normal, are narrower; a wall's, seen as the robot passes, "
                                 "wider", lo=0.0, hi=1.0,
                                 doc="a cell whose returns' directions are this concentrated "
                                     "lies on its own line (their mean position, across their "
                                     "mean direction)")
    band_rad: float = _p(0.6981, "rad", "40 deg: glass returns of a sensitive time-of-flight "
                         "scanner reach p90 31 deg off normal (labelled real data), a "
                         "triangulation scanner's a few degrees", lo=0.0, lo_open=True, hi=1.5,
                         doc="a specular surface may return beams this far off its normal")
    grazing_rad: float = _p(1.2217, "rad", "70 deg: steeper beams cross a wall's own cells "
                            "before returning from it (a 5 cm cell, noise)", lo=0.0,
                            lo_open=True, hi=1.5708,
                            doc="beams this far off the normal or more are not oblique "
                                "evidence")
    min_normal_hits: int = _p(3, "returns", "[E] one or two returns are a passer-by or noise",
                              lo=1, doc="returns within the band a specular cell needs")
    peak_return_share: float = _p(0.05, "-", "[E] a mirror returns ~0.5 of beams within 2 deg of "
                                  "normal and folds the rest: ~0.1-0.15 of a 20 deg window; a "
                                  "cell a passer-by stood in is crossed from that direction "
                                  "many more times than it returned", lo=0.0, hi=1.0,
                                  doc="returns / (returns + passes) of the best 20 deg window")
    min_oblique_beams: int = _p(20, "beams", "[E] a surface passed by seen from several "
                                "directions (a pane's cells are crossed hundreds of times)",
                                lo=1, doc="beams from between band and grazing a specular "
                                          "cell needs")
    min_oblique_bins: int = _p(2, "bins", "[E] from at least two directions", lo=1,
                               doc="direction bins those beams come from")
    oblique_return_share: float = _p(0.2, "-", "[E] glass returns ~3 % and a mirror none of "
                                     "its oblique beams, a wall nearly all", lo=0.0, hi=1.0,
                                     doc="a specular cell returns at most this share of its "
                                         "oblique beams")
    normal_agree_rad: float = _p(0.5236, "rad", "30 deg: a pane's cells share one normal; a "
                                 "box's faces meet at 90 deg", lo=0.0, lo_open=True,
                                 doc="neighbouring specular cells join one surface when their "
                                     "normals agree this well")
    min_surface_cells: int = _p(6, "cells", "[E] 30 cm at 5 cm cells: panes and mirrors are "
                                "larger; smaller specular groups are noise",
                                lo=1, doc="cells of the smallest surface drawn")
    max_surface_spread_m: float = _p(0.05, "m", "one cell: a pane is straight", lo=0.0,
                                     lo_open=True,
                                     doc="a surface's cells lie within this of its line")
    match_m: float = _p(0.10, "m", "two cells: the folded cell or its neighbour (the line's "
                        "normal known to a few degrees)", lo=0.0, lo_open=True,
                        doc="a folded return within this of directly seen structure matches")
    mirror_fold_share: float = _p(0.5, "-", "[E] most of a mirror's behind-returns fold onto "
                                  "what the robot saw directly", lo=0.0, hi=1.0,
                                  doc="a surface is a mirror from this share of matches")
    glass_fold_share: float = _p(0.25, "-", "[E] returns through a pane fold onto real "
                                 "structure only by chance", lo=0.0, hi=1.0,
                                 doc="a surface is glass up to this share of matches")
    min_behind_returns: int = _p(10, "returns", "[E] enough to tell the two apart",
                                 lo=1, doc="returns behind a surface needed to name its kind")
    max_rounds: int = _p(3, "rounds", "[E] a mirror's images of walls drop out in the first "
                         "round; the surfaces are then stable", lo=1,
                         doc="attribution rounds at most (each reads the recording once)")
    ghost_via_share: float = _p(0.8, "-", "[E] nearly all of a ghost's returns came through a "
                                "surface", lo=0.0, hi=1.0,
                                doc="share of a cell's returns through a surface that can make "
                                    "it a ghost")




@dataclass(frozen=True)
class DetectionParams:
    """In-scan detection: where in the scan the failure is. Every detector below has its own
    `enabled`; without a map the paper profile runs none, with one the map-aware suite."""

    # The numbers every detector shares. The `detection` block of a parameter set is a
    # subclass made from the detector registry (:func:`detection_class`): one block per
    # registered detector (its own dataclass, in its file) plus `reflections`.

    range_sigma_m: float = _p(0.01, "m", "RPLidar A2 (1 cm, as the mvsim simulator models it)",
                              lo=0.0, lo_open=True, doc="range noise floor of a diffuse surface")
    range_sigma_rel: float = _p(0.01, "-", "RPLidar datasheets: < 1 % of range",
                                lo=0.0, doc="range noise = max(floor, rel x range)")
    n_sigma: float = _p(3.0, "-", "3 sigma", lo=0.0, lo_open=True,
                        doc="a residual beyond n_sigma x its noise is a detection")
    min_error_m: float = _p(0.05, "m", "slam_toolbox's default map resolution (one cell)",
                            lo=0.0, doc="a beam is flagged only when its error also exceeds "
                                        "this: a smaller one moves no return out of its cell")
    object_min_beams: int = _p(3, "beams", "a person spans 2-3 beams of a 1 deg scanner at "
                               "10 m and 20 or more of a 0.2 deg one; foil's spurious ranges are "
                               "independent per beam, three on one surface are rare", lo=0,
                               doc="a return short of what the map or the earlier views expect "
                                   "that is one of at least this many consecutive short "
                                   "returns on one surface is an object they lack (a person, a "
                                   "chair, a door leaf, a pane the map missed), not a sensor "
                                   "failure: never flagged by the map or flicker tests; 0 "
                                   "flags every short return")
    object_break_angle_rad: float = _p(0.1745, "rad", "adaptive breakpoint detector (Borges "
                                       "and Aldon 2004): 10 deg", lo=0.0, lo_open=True,
                                       hi=1.5,
                                       doc="consecutive returns lie on one surface when the "
                                           "gap between them is below what a surface seen "
                                           "at this grazing angle leaves, plus n_sigma range "
                                           "noise")


# The order of the detection blocks in a parameter file, as earlier versions wrote them (kept
# so that files, the dump and the reference read the same); `reflections` is the mapping's
# block, not a detector. A detector not named here follows, in registry order.
_DETECTION_LAYOUT = ("sector", "beam_cross", "map", "ghost", "localizability", "evidence",
                     "mirror", "flicker", "reflections", "scan_mirror", "scan_glass")
_DETECTION_FIXED: dict[str, type] = {"reflections": ReflectionParams}
_detection_classes: dict[tuple[Any, ...], type] = {}


def detection_class() -> type:
    """The `detection` block's class for the detectors registered now: :class:`DetectionParams`
    plus one field per detector (its ``parameters`` dataclass, named by the detector)."""
    from .core.detectors.registry import entries, registry_key

    key = registry_key()
    cls = _detection_classes.get(key)
    if cls is not None:
        return cls
    blocks = {e.name: e.parameters for e in entries()}
    taken = {f.name for f in dataclasses.fields(DetectionParams)} | set(_DETECTION_FIXED)
    clash = sorted(taken & set(blocks))
    if clash:
        raise ValueError(f"detector {clash[0]!r}: its name is a key of the detection block")
    every = {**blocks, **_DETECTION_FIXED}
    order = [n for n in _DETECTION_LAYOUT if n in every] + \
        [n for n in blocks if n not in _DETECTION_LAYOUT]
    cls = dataclasses.make_dataclass(
        "DetectionParams",
        [(n, every[n], field(default_factory=every[n])) for n in order],
        bases=(DetectionParams,), frozen=True)
    cls.__module__ = __name__
    cls.__doc__ = DetectionParams.__doc__
    _detection_classes[key] = cls
    return cls


def _default_detection() -> DetectionParams:
    return detection_class()()


def _detection_from_values(values: tuple[tuple[str, Any], ...]) -> DetectionParams:
    """Unpickling: the block rebuilt in this process's class (the class is made per process
    from the registry, so pickle cannot name it)."""
    cls = detection_class()
    names = {f.name for f in dataclasses.fields(cls)}
    missing = [k for k, _ in values if k not in names]
    if missing:
        raise ValueError(f"detector {missing[0]!r} is not registered in this process")
    return cls(**dict(values))


def _reduce_detection(self: DetectionParams) -> tuple[Any, ...]:
    return (_detection_from_values,
            (tuple((f.name, getattr(self, f.name)) for f in dataclasses.fields(self)),))


DetectionParams.__reduce__ = _reduce_detection  # type: ignore[method-assign,assignment]


@dataclass(frozen=True)
class SessionMapParams:
    """The session's own reflection-aware map: without a reference map, the evidence of every
    scan so far (tiles around the robot) becomes the map detector's map once a place has been
    seen well enough, and ``/sentinel/reflections`` (off in the paper)."""

    enabled: bool = _p(False, source="false = paper", doc="keep the session map; the map "
                       "detector uses it when no reference map is given")
    cell_m: float = _p(0.05, "m", "slam_toolbox's default map resolution (one cell)",
                       lo=0.0, lo_open=True, doc="cell size of the session map")
    keyframe_m: float = _p(0.1, "m", "a mirror returns within ~3 deg of its normal: a 10 cm "
                           "patch at 1 m, so keyframes this close see each of its cells near "
                           "normal; a cell's per-direction evidence changes when the laser "
                           "moves, not when it turns in place", lo=0.0,
                           doc="a scan joins the map when the laser moved this far since the "
                               "last one that did")
    beam_stride: int = _p(2, "beams", "[E] 0.4 deg of an 1800-beam scan: 2 cm apart at 3 m, "
                          "under a cell", lo=1, doc="every this-many-th valid beam is added")
    refresh_s: float = _p(2.0, "s", "[E] a robot at 0.5 m/s covers 1 m: a pane seen from "
                          "enough directions is drawn before it is passed", lo=0.0,
                          lo_open=True, doc="re-classify at most this often (and publish "
                                            "the reflections grid)")
    radius_m: float = _p(20.0, "m", "[E] beyond an indoor 2D LiDAR's reach (12 m) and a floor's "
                         "loop: a room is still held when the robot returns", lo=0.0,
                         lo_open=True, doc="tiles farther than this from the laser are dropped")
    max_mb: float = _p(64.0, "MB", "[E] a small robot computer's share", lo=1.0,
                       doc="beyond this memory the farthest tiles are dropped first")
    max_travel_m: float = _p(200.0, "m", "odometry drift per metre travelled (see the "
                             "reflections page): evidence this old is no longer where the "
                             "robot sees the same wall", lo=0.0, lo_open=True,
                             doc="a tile is forgotten this much travel after it was created")
    track_pose: bool = _p(True, source="odometry drifts a few cm and a fraction of a degree per "
                          "metre (see the reflections page); the map test's refined pose does "
                          "not", doc="place keyframes at the map test's refined pose and carry "
                                     "its correction (no reference map)")
    min_match_beams: int = _p(100, "beams", "[E] a refinement on a few returns is not a pose",
                              lo=1, doc="returns the refinement must match for its pose to be "
                                        "taken")
    max_step_m: float = _p(0.10, "m", "[E] ten times the drift of one 0.1 s scan at 1 m/s; a "
                           "larger jump is a wrong match", lo=0.0, lo_open=True,
                           doc="a refinement moving the pose further is not followed")
    max_step_rad: float = _p(0.0524, "rad", "3 deg, as above", lo=0.0, lo_open=True,
                             doc="a refinement turning the pose further is not followed")
    map_sigma_m: float = _p(0.05, "m", "the tracked pose stayed within 16 cm of the truth over "
                            "the simulated office's loop driven twice (64 m; odometry alone: "
                            "2 m): 16 cm at the map test's 3 sigma", lo=0.0,
                            doc="where the session map's walls can be (the map test's map_sigma_m "
                                "for the session map, at least the reference map's)")
    min_seen: int = _p(5, "beams", "[E] a cell crossed or hit by a few beams of more than one "
                       "scan", lo=1, doc="beams that saw a cell before it is known")
    min_hit_scans: int = _p(3, "scans", "[E] a passer-by returns from a cell in one or two "
                            "keyframes", lo=1, doc="keyframes that returned from a wall cell")
    occupied_ratio: float = _p(0.1, "-", "slam_toolbox's occupancy_threshold (sentinel map)",
                               lo=0.0, hi=1.0, doc="returns / beams that saw a cell above "
                                                   "which it is a wall")


@dataclass(frozen=True)
class LiveParams:
    domain_id: int = _p(0, source="ROS_DOMAIN_ID", lo=0, hi=232)
    status_period_s: float = _p(5.0, "s", lo=0.0, lo_open=True,
                                doc="period of the one-line status on stderr")
    no_publisher_after_s: float = _p(5.0, "s", lo=0.0, lo_open=True,
                                     doc="warn when no /scan publisher matched after this")
    # Bounds on what one received message may make the node allocate: anything larger is
    # dropped before decoding (counted, warned once per kind), so a misbehaving or hostile
    # participant cannot exhaust memory or stall the scan path.
    max_message_bytes: int = _p(
        16 * 1024 * 1024, "B", lo=65536,
        doc="received messages larger than this are dropped before decoding; the largest "
            "input it must admit is a 1280x720 32FC1 depth image (3.7 MB)")
    max_beams: int = _p(
        20000, lo=1,
        doc="scans with more beams are dropped; 360-degree 2D LiDARs give 360-3200 beams per "
            "revolution (a 32 kHz sensor at 5 Hz: 6400)")
    max_image_pixels: int = _p(
        1920 * 1080, lo=1,
        doc="depth images with more pixels (width x height) are dropped; a RealSense D435i "
            "gives at most 1280x720")
    max_transforms: int = _p(
        1000, lo=1,
        doc="/tf_static messages with more transforms are dropped (each costs a Python-level "
            "insert); a robot_state_publisher of a large robot sends a few hundred")
    # A clock jump: a replayed bag looping (`ros2 bag play -l`), a simulator reset, a robot
    # whose clock was set. What a stamp may legitimately lag the newest one on its topic: TF
    # broadcasters post-date their transforms (amcl's transform_tolerance 1 s, slam_toolbox's
    # transform_timeout 0.2 s) and a topic with several publishers interleaves them; a looping
    # bag jumps back by its whole length (tens of seconds).
    time_jump_s: float = _p(
        3.0, "s", "above TF post-dating (amcl: 1 s)", lo=0.0, lo_open=True,
        doc="a stamp this much earlier than the newest on its topic is a clock jump: the "
            "TF buffer, the detectors' windows and the watchdog are reset (one log line)")
    use_sim_time: bool = _p(
        False, source="ROS 2 use_sim_time",
        doc="the watchdog follows /clock (a simulator, `ros2 bag play --clock`) instead of "
            "the time elapsed since the last scan; the rclpy node takes its use_sim_time")


@dataclass(frozen=True)
class Params:
    profile: str = _p("paper", doc="the profile this file was made from")
    calibration: str = _p("", source="sentinel calibrate",
                          doc="empty = the profile's values; else what they were learned from")
    topics: TopicParams = field(default_factory=TopicParams)
    geometric: GeometricParams = field(default_factory=GeometricParams)
    cross_modal: CrossModalParams = field(default_factory=CrossModalParams)
    extrinsic: ExtrinsicParams = field(default_factory=ExtrinsicParams)
    watchdog: WatchdogParams = field(default_factory=WatchdogParams)
    adaptation: AdaptationParams = field(default_factory=AdaptationParams)
    fusion: FusionParams = field(default_factory=FusionParams)
    gate: GateParams = field(default_factory=GateParams)
    detection: DetectionParams = field(default_factory=_default_detection)
    live: LiveParams = field(default_factory=LiveParams)
    session_map: SessionMapParams = field(default_factory=SessionMapParams)

    @property
    def profile_label(self) -> str:
        """The profile name for outputs: ``deployment``, or ``deployment+calibrated``."""
        return f"{self.profile}+calibrated" if self.calibration else self.profile

    def replace(self, **changes: Any) -> Params:
        return dataclasses.replace(self, **changes)

    def with_detectors(self, *names: str) -> Params:
        """A copy with the named detectors on, with or without a map (``enabled: true``, and
        ``without_map: true`` where the block has it), validated."""
        values: dict[str, Any] = {}
        for n in names:
            values[f"detection.{n}.enabled"] = True
            if hasattr(getattr(self.detection, n, None), "without_map"):
                values[f"detection.{n}.without_map"] = True
        return self.with_values(values)

    def with_values(self, values: dict[str, Any]) -> Params:
        """Return a copy with dotted keys overridden, e.g. {"gate.pass_above": 0.7}, validated."""
        d = params_to_dict(self)
        for dotted, v in values.items():
            node = d
            parts = dotted.split(".")
            for i, part in enumerate(parts[:-1]):
                if part not in node or not isinstance(node[part], dict):
                    prefix = "".join(x + "." for x in parts[:i])
                    siblings = [k for k, x in node.items() if isinstance(x, dict)]
                    raise ParameterError(_unknown(prefix, ".".join(parts[i:]), siblings))
                node = node[part]
            node[parts[-1]] = v
        return params_from_dict(d, base=self)


def _deployment() -> Params:
    """Real buildings: the paper's method with its arena-bound constants made
    scale-free; every value not set here is the paper's. The shipping default.

    - s uses var(ln b), which does not change when a room of the same shape is bigger, with
      rel_var_max = var_max x median var(ln b) / median var(b) over the clean simulated paper
      arena = 2.0 x 0.390 / 0.246 = 3.17 when the profile was made, 2.0 x 0.397 / 0.261 = 3.05
      with today's simulator (benchmarks/bench_real_buildings.py --derive): the paper's var_max
      expressed in the scan's own scale, so the paper's clean arena keeps the paper's median s.
      3.2 stays: 5 % above today's value, the larger limit is the safer side for buildings
      nobody has measured (every scan's s is a little higher, so fewer clean scans fail).
    - watchdog timeout = max(1 s, 10 nominal periods): the paper's 1 s at its 10 Hz LiDAR,
      identical there, and no dropout between every pair of scans of a 3 s recording.
    - gate hysteresis as the paper's time constants, 0.5 s to reject and 1.0 s to restore (its
      5 and 10 frames at 10 Hz, identical there), at least 2 frames: a 3 s recording needs 2
      good scans (6 s) to leave REJECT, not 10 (30 s).
    - the map-less detectors (evidence grid, mirror symmetry, flicker) are on: they run only
      without a reference map (with one the map-aware detectors decide), and their false
      alarms through `sentinel score` stay under 1 % of valid beams on clean simulated bags
      (arena 0.26 % / 0.23 %, office 0.92 % / 0.43 %, trials 0 / 1) and on the real
      buildings (0.12 % / 0.22 %), the rule for making them the default. In the default gate
      mode their flags do not change /scan_adapted (CSV, /diagnostics, /sentinel/beams);
      they cost ~3-5 ms CPU per 1800-beam scan compiled.
    - the single-scan cues (a pane's square-on patch with see-through on both sides, a
      mirror's fold symmetry) are on, by the same rule and one more: precision >= 0.90 on
      every simulated failure run through `sentinel score` (glass 0.94 arena / 1.00 office,
      mirror 1.00 / 0.97) and together at most 0.15 % of the real buildings' valid beams
      (benchmarks/bench_single_scan.py). They need no pose; they cost 0.2-0.5 ms (glass) and
      0.7-2.8 ms (mirror) CPU per 1800-beam scan on the loaded development machine.
    - with a reference map (--map) the map-aware detectors run instead, as in the paper
      profile: the map test and the ghost test (they need the map), the per-beam cross-modal
      agreement and the sector score (both only with a map: ``without_map: false``).
    """
    d = _default_detection()
    on = {n: dataclasses.replace(getattr(d, n), enabled=True)
          for n in _DEPLOYMENT_DETECTORS if hasattr(d, n)}
    return Params(
        profile="deployment",
        geometric=GeometricParams(variance_model="log", rel_var_max=3.2),
        watchdog=WatchdogParams(timeout_periods=10.0),
        gate=GateParams(reject_after_s=0.5, restore_after_s=1.0),
        detection=dataclasses.replace(d, **on),
    )


# The detectors the deployment profile switches on (see :func:`_deployment`).
_DEPLOYMENT_DETECTORS = ("evidence", "mirror", "flicker", "scan_mirror", "scan_glass")


class _Profiles(Mapping[str, "Params"]):
    """The built-in profiles by name, made for the detectors registered now (a detector
    registered later gets its block, at its defaults, in every profile)."""

    _made: dict[tuple[Any, ...], dict[str, Params]] = {}  # noqa: RUF012 (one cache)

    def _all(self) -> dict[str, Params]:
        from .core.detectors.registry import registry_key

        key = registry_key()
        got = self._made.get(key)
        if got is None:
            got = {"paper": Params(), "deployment": _deployment()}
            self._made[key] = got
        return got

    # the names without making the profiles (a help text lists them: no detector imported)
    _names = ("paper", "deployment")

    def __getitem__(self, name: str) -> Params:
        if name not in self._names:
            raise KeyError(name)
        return self._all()[name]

    def __contains__(self, name: object) -> bool:
        return name in self._names

    def __iter__(self) -> Iterator[str]:
        return iter(self._names)

    def __len__(self) -> int:
        return len(self._names)


PROFILES: Mapping[str, Params] = _Profiles()

# The per-beam suite one switch turned on in earlier versions (``detection.enabled``).
BEAM_SUITE = ("sector", "beam_cross", "map", "ghost")
DEFAULT_PROFILE = "deployment"


_MOVED = {"SectorParams", "BeamCrossParams", "MapConsistencyParams", "GhostParams",
          "LocalizabilityParams", "EvidenceParams", "MirrorParams", "FlickerParams",
          "ScanMirrorParams", "ScanGlassParams"}


def __getattr__(name: str) -> Any:
    """A detector's parameter block by its class name (they live in the detectors' files)."""
    if name in _MOVED:
        from .core.detectors.registry import entries

        for e in entries():
            if e.parameters.__name__ == name:
                return e.parameters
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def get_profile(name: str) -> Params:
    try:
        return PROFILES[name]
    except KeyError:
        known = ", ".join(sorted(PROFILES))
        raise ParameterError(f"unknown profile '{name}' (known: {known})") from None


# --------------------------------------------------------------------------- conversion


def params_to_dict(p: Any) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for f in dataclasses.fields(p):
        v = getattr(p, f.name)
        if dataclasses.is_dataclass(v):
            out[f.name] = params_to_dict(v)
        elif isinstance(v, tuple):
            out[f.name] = list(v)
        else:
            out[f.name] = v
    return out


_hints_cache: dict[type, dict[str, Any]] = {}


def _hints(cls: type) -> dict[str, Any]:
    """The fields' types; the `detection` block's is the class of the registry now."""
    if cls not in _hints_cache:
        _hints_cache[cls] = typing.get_type_hints(cls)
    hints = _hints_cache[cls]
    if DetectionParams in hints.values():
        det = detection_class()
        hints = {k: det if h is DetectionParams else h for k, h in hints.items()}
    return hints



def _coerce(key: str, value: Any, hint: Any, meta: Any) -> Any:
    origin = typing.get_origin(hint)
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise ParameterError(f"parameter '{key}' must be a list of numbers, got {value!r}")
        default = meta.get("_default")
        if default is not None and len(value) != len(default):
            raise ParameterError(
                f"parameter '{key}' must have {len(default)} elements, got {len(value)}"
            )
        return tuple(_coerce(f"{key}[{i}]", x, float, {}) for i, x in enumerate(value))
    if isinstance(hint, types.UnionType) or origin is typing.Union:
        raise TypeError(f"union parameter types are not supported ({key})")
    if hint is bool:
        if not isinstance(value, bool):
            raise ParameterError(f"parameter '{key}' must be true or false, got {value!r}")
        return value
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ParameterError(f"parameter '{key}' must be an integer, got {value!r}")
        return value
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParameterError(f"parameter '{key}' must be a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise ParameterError(f"parameter '{key}' must be finite, got {value!r}")
        return value
    if hint is str:
        if not isinstance(value, str):
            raise ParameterError(f"parameter '{key}' must be a string, got {value!r}")
        return value
    raise TypeError(f"unsupported parameter type {hint!r} for {key}")


def _check_range(key: str, value: Any, meta: Any) -> None:
    choices = meta.get("choices")
    if choices is not None and value not in choices:
        raise ParameterError(
            f"parameter '{key}' must be one of {', '.join(choices)}, got {value!r}"
        )
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        lo, hi = meta.get("lo"), meta.get("hi")
        if lo is not None and (value <= lo if meta.get("lo_open") else value < lo):
            op = ">" if meta.get("lo_open") else ">="
            raise ParameterError(f"parameter '{key}' must be {op} {lo}, got {value!r}")
        if hi is not None and (value >= hi if meta.get("hi_open") else value > hi):
            op = "<" if meta.get("hi_open") else "<="
            raise ParameterError(f"parameter '{key}' must be {op} {hi}, got {value!r}")


# Keys of earlier versions: what to write instead (one line, the key named).
RETIRED: dict[str, str] = {
    "detection.enabled": "each detector has its own enabled now; for what 'true' did, write "
                         "detection.sector.without_map: true and "
                         "detection.beam_cross.without_map: true (the map and ghost tests run "
                         "whenever a map is given); for 'false' delete the line; sentinel "
                         "params --dump lists what is on",
}


def _all_keys(cls: type | None = None, prefix: str = "") -> list[str]:
    cls = Params if cls is None else cls
    out: list[str] = []
    for f in dataclasses.fields(cls):
        hint = _hints(cls)[f.name]
        if dataclasses.is_dataclass(hint):
            out.extend(_all_keys(hint, f"{prefix}{f.name}."))
        else:
            out.append(prefix + f.name)
    return out


def _unknown(prefix: str, key: str, siblings: list[str]) -> str:
    """The message for an unknown key: what replaced it if it was retired, else the nearest
    known key (in its block first, then anywhere)."""
    dotted = prefix + key
    if dotted in RETIRED:
        return f"parameter '{dotted}' is retired: {RETIRED[dotted]}"
    near = [] if "." in key else difflib.get_close_matches(key, siblings, n=1, cutoff=0.6)
    if near:
        return f"unknown parameter '{dotted}'; did you mean '{prefix}{near[0]}'?"
    keys = _all_keys()
    near = difflib.get_close_matches(dotted, keys, n=1, cutoff=0.6)
    if not near:  # the same leaf name in another block (gate.alpha -> geometric.alpha)
        near = [k for k in keys if k.rsplit(".", 1)[-1] == key][:1]
    if near:
        return f"unknown parameter '{dotted}'; did you mean '{near[0]}'?"
    return f"unknown parameter '{dotted}'"


def _build(cls: type, data: Any, base: Any, prefix: str) -> Any:
    if not isinstance(data, dict):
        raise ParameterError(f"parameter '{prefix.rstrip('.')}' must be a mapping, got {data!r}")
    hints = _hints(cls)
    names = {f.name: f for f in dataclasses.fields(cls)}
    for k in data:
        if k not in names:
            raise ParameterError(_unknown(prefix, str(k), list(names)))
    kwargs: dict[str, Any] = {}
    for name, f in names.items():
        key = prefix + name
        hint = hints[name]
        block = dataclasses.is_dataclass(hint)
        current = getattr(base, name, None)
        if block and current is None:
            current = hint()  # a block the base lacks: made before its detector was registered
        if name not in data:
            # a base made for another registry: its values in this registry's block
            kwargs[name] = current if not block or type(current) is hint else \
                _build(hint, {}, current, key + ".")
            continue
        value = data[name]
        if dataclasses.is_dataclass(hint):
            kwargs[name] = _build(hint, value, current, key + ".")
            continue
        meta = dict(f.metadata)
        meta["_default"] = f.default if isinstance(f.default, tuple) else None
        v = _coerce(key, value, hint, meta)
        _check_range(key, v, meta)
        kwargs[name] = v
    return cls(**kwargs)


def _mask_blocks(p: Params) -> list[str]:
    """Names of the detection blocks that can mask (they have `enabled` and `mask`)."""
    return [f.name for f in dataclasses.fields(p.detection)
            if dataclasses.is_dataclass(getattr(p.detection, f.name))
            and hasattr(getattr(p.detection, f.name), "enabled")
            and hasattr(getattr(p.detection, f.name), "mask")]


def masking_detectors(p: Params) -> list[str]:
    """The detectors whose flags make the per-beam mask (enabled and mask on), in field
    order: what ``gate.mode: mask`` removes from the published scan."""
    return [n for n in _mask_blocks(p)
            if getattr(p.detection, n).enabled and getattr(p.detection, n).mask]


def mask_sources(p: Params) -> str:
    """The masking detectors in words, grouped by when they run: 'beam_cross, map, ghost
    (with a map); evidence, mirror, flicker (without a map)'; "" when none masks."""
    when = dict(detector_switches(p))
    groups: dict[str, list[str]] = {}
    for name in masking_detectors(p):
        setting = when[name].split(",")[0]
        key = {"needs a map": "with a map", "with a map": "with a map",
               "without a map": "without a map"}.get(setting, "always")
        groups.setdefault(key, []).append(name)
    return "; ".join(", ".join(ns) + ("" if k == "always" else f" ({k})")
                     for k, ns in groups.items())


def running_maskers(p: Params, with_map: bool) -> list[str]:
    """The masking detectors that run in this map setting (with a reference map or not)."""
    when = dict(detector_switches(p))
    skip = ("without a map",) if with_map else ("needs a map", "with a map")
    return [n for n in masking_detectors(p) if not when[n].startswith(skip)]


def detector_switches(p: Params) -> list[tuple[str, str]]:
    """(detector, when it runs) for every detection block with an `enabled`: "off",
    "always", "without a map", "with a map" or "needs a map"; field order."""
    from .core.detectors.registry import map_only as _map_only

    map_only = _map_only()
    out: list[tuple[str, str]] = []
    for f in dataclasses.fields(p.detection):
        b = getattr(p.detection, f.name)
        if not dataclasses.is_dataclass(b) or not hasattr(b, "enabled"):
            continue
        if not b.enabled:
            when = "off"
        elif f.name in map_only:
            when = "needs a map"
        elif getattr(b, "when_map", True) is False:
            when = "without a map"
        elif getattr(b, "without_map", True) is False:
            when = "with a map"
        else:
            when = "always"
        masks = getattr(b, "mask", None)
        if b.enabled and masks is not None:
            when += ", masks" if masks else ", flags only"
        out.append((f.name, when))
    return out


def _check_cross(p: Params) -> None:
    if not p.gate.reject_below < p.gate.pass_above:
        raise ParameterError(
            f"parameter 'gate.reject_below' ({p.gate.reject_below}) must be below "
            f"'gate.pass_above' ({p.gate.pass_above})"
        )
    g = p.geometric
    if g.override_range_limits and not g.r_min < g.r_max:
        raise ParameterError(
            f"parameter 'geometric.r_min' ({g.r_min}) must be below 'geometric.r_max' ({g.r_max})"
        )
    if p.gate.mode == "mask" and not masking_detectors(p):
        raise ParameterError("parameter 'gate.mode' is 'mask' but no detector that masks is "
                             "enabled: set detection.<name>.enabled and .mask true for one of "
                             + ", ".join(_mask_blocks(p)))
    if p.cross_modal.depth_window % 2 != 1:
        raise ParameterError(
            f"parameter 'cross_modal.depth_window' must be odd, got {p.cross_modal.depth_window}"
        )


def params_from_dict(data: Any, base: Params | None = None) -> Params:
    """Build Params from the ``ros__parameters`` mapping. Missing keys come from the profile
    the mapping names (or from `base` when given and the mapping names none)."""
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ParameterError("parameters must be a mapping of names to values")
    if "profile" in data:
        prof = data["profile"]
        if not isinstance(prof, str):
            raise ParameterError(f"parameter 'profile' must be a string, got {prof!r}")
        start = get_profile(prof)
    else:
        start = base if base is not None else get_profile(DEFAULT_PROFILE)
    p = _build(Params, data, start, "")
    _check_cross(p)
    return p


def params_from_yaml(text: str, origin: str = "<string>") -> Params:
    """Parse a ROS 2 parameter file's text."""
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" line {mark.line + 1}" if mark is not None else ""
        raise ParameterError(f"{origin}:{where} is not valid YAML") from None
    if doc is None:
        return get_profile(DEFAULT_PROFILE)
    if not isinstance(doc, dict):
        raise ParameterError(f"{origin}: expected 'sentinel: {{ros__parameters: ...}}'")
    node_keys = [k for k in doc if k in (NODE_NAME, "/" + NODE_NAME, "/**")]
    extra = [k for k in doc if k not in node_keys]
    if extra:
        raise ParameterError(f"{origin}: unknown top-level key '{extra[0]}' (expected 'sentinel')")
    merged: dict[str, Any] = {}
    for k in node_keys:
        node = doc[k]
        if not isinstance(node, dict) or set(node) - {"ros__parameters"}:
            raise ParameterError(f"{origin}: '{k}' must hold exactly 'ros__parameters'")
        merged.update(node.get("ros__parameters") or {})
    try:
        return params_from_dict(merged)
    except ParameterError as exc:
        raise ParameterError(f"{origin}: {exc}") from None


def load_params(path: str | Path | None) -> Params:
    """Load a parameter file; None gives the shipping default profile."""
    if path is None:
        return get_profile(DEFAULT_PROFILE)
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ParameterError(f"parameter file not found: {path}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ParameterError(f"cannot read parameter file {path}: {exc}") from None
    return params_from_yaml(text, origin=str(path))


# --------------------------------------------------------------------------- dumping


def _fmt(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        r = repr(v)
        # YAML 1.1 (PyYAML, ROS 2) needs a dot to read a float, and ROS 2 types a parameter
        # from its literal: 2 would be an integer.
        if "e" in r and "." not in r.split("e")[0]:
            m, e = r.split("e")
            r = f"{m}.0e{e}"
        elif "." not in r and "e" not in r and "inf" not in r and "nan" not in r:
            r += ".0"
        return r
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return yaml.safe_dump(v, default_style='"').strip()
    if isinstance(v, tuple):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    raise TypeError(v)


def _dump_lines(obj: Any, indent: int) -> list[str]:
    lines = []
    pad = " " * indent
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        if dataclasses.is_dataclass(v):
            lines.append(f"{pad}{f.name}:")
            lines.extend(_dump_lines(v, indent + 2))
            continue
        meta = f.metadata
        source = meta.get("source")
        if source and f.default is not dataclasses.MISSING and v != f.default:
            # The source explains the field's default (the paper profile's value); say so when
            # this file differs from it.
            source = f"paper {_fmt(f.default)}: {source}"
        notes = [x for x in (meta.get("unit") and f"[{meta['unit']}]", source,
                             meta.get("doc")) if x]
        comment = ("  # " + "; ".join(notes)) if notes else ""
        lines.append(f"{pad}{f.name}: {_fmt(v)}{comment}")
    return lines


def dump_params(p: Params) -> str:
    """ROS 2 parameter-file text for `p`, with units and sources as comments."""
    head = [
        "# SENTINEL parameters (ROS 2 parameter file).",
        f"# Profile '{p.profile_label}'. Load with `sentinel ... --params FILE` or a ROS 2 launch "
        "file.",
    ]
    head += [f"# {line}" for line in describe_detectors(p)]
    head += [f"{NODE_NAME}:", "  ros__parameters:"]
    return "\n".join(head + _dump_lines(p, 4)) + "\n"


def describe_detectors(p: Params) -> list[str]:
    """What `p` switches on, in words: one line per detector, then what the mask gate uses."""
    switches = detector_switches(p)
    width = max(len(n) for n, _ in switches)
    lines = ["Detectors (each switched by detection.<name>.enabled):"]
    lines += [f"  {n:<{width}}  {when}" for n, when in switches]
    masking = mask_sources(p)
    if p.gate.mode == "mask":
        lines.append("gate.mode mask: /scan_adapted drops the beams flagged by " + masking)
    elif masking:
        lines.append("gate.mode scan: the mask (" + masking + ") is reported, "
                     "/scan_adapted keeps every beam; gate.mode mask removes them")
    else:
        lines.append("gate.mode scan: no detector masks; gate.mode mask needs one")
    return lines
