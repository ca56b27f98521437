"""The parameter blocks of the pipeline around the detectors: topics, the two scores, the
extrinsic, the watchdog, the adaptive baseline, fusion, the gate, the reflection-aware map, the
session map and the live node. Each is a frozen dataclass of :func:`~.paramfields.param`
fields (value, unit, source, range, doc); :mod:`.params` assembles them, with the detectors'
own blocks, into :class:`~.params.Params` and reads, validates and dumps them."""

from __future__ import annotations

import math
from dataclasses import dataclass

from .paramfields import param

__all__ = [
    "AdaptationParams",
    "CrossModalParams",
    "DeskewParams",
    "ExtrinsicParams",
    "FusionParams",
    "GateParams",
    "GeometricParams",
    "LiveParams",
    "ReflectionParams",
    "SessionMapParams",
    "TopicParams",
    "WatchdogParams",
]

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
    oblique_side_share: float = _p(0.1, "-", "[E] a pane or mirror beside the path is crossed "
                                   "obliquely both ahead of and behind the robot (0.34-0.44 "
                                   "of the arena's panes' oblique beams on the smaller side); "
                                   "a wall's end or face drawn off by pose error is passed "
                                   "only by the beams going round it, on one side (0 on a "
                                   "clean office floor)", lo=0.0, hi=0.5,
                                   doc="each side of a surface's normal holds at least this "
                                       "share of the oblique beams of its cells (sentinel "
                                       "map)")
    line_return_share: float = _p(0.25, "-", "[E] a pane's returns lie on its line (the "
                                  "arena's panes and mirror faces 0.52-1.0 of them within a "
                                  "cell), nothing returns within a few decimetres either side; "
                                  "foil's multipath puts spurious ranges anywhere short of its "
                                  "face, a haze tens of centimetres deep whose far layer is "
                                  "returned near normal and crossed by the beams that reach "
                                  "the face (0.05)", lo=0.0, hi=1.0,
                                  doc="a surface holds at least this share of the direct "
                                      "returns within pass_margin_m either side of its line "
                                      "(within a cell of it; sentinel map)")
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
class DeskewParams:
    """Each beam's pose over a sweep (the map-less detectors' odom pose): interpolated between
    the odometry poses that bracket the sweep, for which a scan waits a bounded time in stamp
    time; without the pose after it, the poses inside the sweep interpolated and the rest
    extrapolated with the latest one's twist (none inside: the first beam's over the sweep)."""

    max_wait_s: float = _p(
        0.1, "s", "one period of a 10 Hz odometry: the sample after a sweep's end comes within "
        "it from any odometry at 10 Hz or faster", lo=0.0,
        doc="a scan waits at most this long in stamp time after its last beam for an odometry "
            "pose at or after it, then is scored with what there is; 0 = never wait")
    max_gap_s: float = _p(
        1.0, "s", "the odometry feed's own limit: samples further apart give no twist", lo=0.0,
        lo_open=True, doc="odometry poses further apart than this are not interpolated across")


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
