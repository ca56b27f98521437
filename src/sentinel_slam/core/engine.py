"""The streaming engine: scans and depth frames in, one Verdict per scan and per watchdog tick out.

Feed everything in time order (by stamp)::

    eng = Engine(params, camera, extrinsic)   # camera/extrinsic None -> LiDAR-only (R = R_geo)
    eng.feed_depth(frame)                     # may compute and hold R_cross (rate-limited)
    verdicts = eng.feed_scan(scan)            # watchdog ticks due before the scan, then the scan
    verdicts = eng.pace(stamp_ns)             # another message in time order: ticks before it
    verdicts = eng.advance(now_ns)            # a clock (live): watchdog ticks due up to now
    verdicts = eng.finish(end_ns)             # same as advance(end_ns); nothing if None

Which watchdog ticks exist is decided by the scan stamps and the tick schedule only, never by
which other topics a recording carries: a tick at t is emitted by the first scan stamped after
t, by ``finish(end)`` when t <= end, or earlier by ``pace(stamp)`` when t < stamp (a message
in time order stamped after t means no scan at or before t is still to come). Offline paths
call ``pace`` for non-scan messages, or nothing; only a clock (the live node's wall clock,
where a gap of at least timeout_s is a timeout now) calls the inclusive ``advance``.

The pairing and hold rules are in :mod:`.fusion`, the timeout rule in :mod:`.watchdog`, the gate
in :mod:`.gate` (counts given in seconds follow the watchdog's nominal period, set before every
gate step). The engine never raises on data: a malformed scan or frame becomes a verdict
with a zero score and a reason (reasons of one verdict are joined with "; ").

Reasons: "" normal; "lidar-only"; "no depth yet"; "stale cross"; "timeout"; the geometric ones
("empty scan", "bad ranges", "bad angle_min", "bad angle_increment", "bad range limits",
"intensities length mismatch"); and the cross-modal ones held from the last used depth frame
("few comparable", "unknown encoding", "depth size mismatch", "depth dtype mismatch",
"bad camera model", "bad extrinsic", "scan unusable").
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np

from ..errors import ConfigError
from ..params import DEFAULT_PROFILE, Params, get_profile
from ..types import (
    CameraModel,
    DepthFrame,
    GateState,
    Pose2D,
    Scan,
    Transform,
    Verdict,
    VerdictKind,
)
from .beam_rays import sweep_end_ns
from .cross_modal import (
    REASON_FEW,
    REASON_SCAN,
    CrossModalScorer,
    CrossResult,
    comparison_result,
)
from .detectors import DetectorResult, ScanContext, build_detectors
from .fusion import REASON_STALE, CrossHold, HeldCross, RateLimiter, ScanBuffer, fuse
from .gate import Gate, adapt_ranges, masked_ranges
from .geometric import REASON_RANGES, GeometricScorer, GeoResult, effective_limits
from .grid_map import GridMap
from .map_consistency import LaserMotion, MapConsistency, MapResult, SegmentMap
from .poses import FRAME_MAP, FRAME_ODOM, FedPoses, PoseProvider
from .scale import DispersionBaseline, may_learn, model_limit
from .watchdog import Watchdog

__all__ = ["REASON_LIDAR_ONLY", "REASON_TIMEOUT", "Engine", "EngineCounters"]

REASON_LIDAR_ONLY = "lidar-only"
REASON_TIMEOUT = "timeout"


@dataclass
class EngineCounters:
    """Running counts for summaries. `gate` counts every verdict (watchdog ticks included)."""

    scans: int = 0
    watchdog_ticks: int = 0
    malformed_scans: int = 0
    stale_scans: int = 0
    depth_frames: int = 0
    depth_used: int = 0
    depth_rate_limited: int = 0
    depth_unpaired: int = 0
    depth_unusable: int = 0
    depth_ignored: int = 0
    gate: dict[str, int] = field(default_factory=lambda: {s.value: 0 for s in GateState})

    def as_dict(self) -> dict[str, object]:
        d = dict(self.__dict__)
        d["gate"] = dict(self.gate)
        return d


_verdict = Verdict.from_fields
_held = tuple.__new__
_PASS, _DEGRADED, _REJECT = GateState.PASS, GateState.DEGRADED, GateState.REJECT
_SCAN = VerdictKind.SCAN


def _count(gates: dict[str, int], state: GateState) -> None:
    # by identity: an enum's .value and hash are Python-level calls, slow on a per-scan path
    if state is _PASS:
        gates["pass"] += 1
    elif state is _DEGRADED:
        gates["degraded"] += 1
    else:
        gates["reject"] += 1


def timeout_verdict(stamp_ns: int, gate: GateState, gate_period_ns: int = 0) -> Verdict:
    """The verdict of a watchdog tick: every score and count 0, nothing to publish."""
    return Verdict(
        stamp_ns=stamp_ns, r_geo=0.0, r_cross=0.0, r=0.0, validity=0.0, variance=0.0,
        n_beams=0, n_valid=0, n_compare=0, n_agree=0, gate=gate, reason=REASON_TIMEOUT,
        kind=VerdictKind.WATCHDOG, adapted=None, scan=None, gate_period_ns=gate_period_ns,
    )


class Engine:
    """SENTINEL for one scan stream (and optionally one depth camera)."""

    def __init__(
        self,
        params: Params | None = None,
        camera: CameraModel | None = None,
        extrinsic: Transform | None = None,
    ) -> None:
        self.params = params if params is not None else get_profile(DEFAULT_PROFILE)
        p = self.params
        self.rng = np.random.Generator(np.random.PCG64(p.gate.seed))
        self.gate = Gate(p.gate)
        self.watchdog = Watchdog(p.watchdog)
        # Hysteresis in seconds: the gate's counts follow the watchdog's period.
        self._timed_gate = self.gate.timed
        self.hold = CrossHold(p.cross_modal.stale_s)
        self.rate = RateLimiter(p.cross_modal.rate_hz)
        self.buffer = ScanBuffer(p.cross_modal.sync_tolerance_s)
        self.counters = EngineCounters()
        # per-scan constants of the configuration
        self._geo = GeometricScorer(p.geometric)
        self._cross_enabled = bool(p.cross_modal.enabled)
        self._beta = float(p.fusion.beta)
        self._mask_mode = p.gate.mode == "mask"
        self._gate_params = p.gate
        # Online dispersion baseline; inert unless adaptation.enabled.
        self.baseline = DispersionBaseline(p.adaptation, model_limit(p.geometric))
        self._adaptive = self.baseline.enabled
        # In-scan detectors (plugins, registry order), each switched on by its own block;
        # none in the paper profile.
        self.detectors = build_detectors(p)
        # a detector that runs only with a map (needs_map) waits for set_map
        self._mapless = any(not getattr(d, "needs_map", False) for d in self.detectors)
        self.detecting = self._mapless
        # Detectors that may cap the published state at DEGRADED (``caps_gate``; e.g. a scan
        # that does not fix its pose, with localizability.degrade).
        self._cappers = [d for d in self.detectors if getattr(d, "caps_gate", False)]
        self._comparison_hooks = [d.on_comparison for d in self.detectors  # type: ignore[attr-defined]
                                  if hasattr(d, "on_comparison")]
        self._fed_poses = FedPoses(p.detection.map.pose_stale_s, p.deskew.max_gap_s)
        self.poses: PoseProvider = self._fed_poses
        self.ref_map: Any = None
        self._matcher: MapConsistency | None = None
        self._scorer: CrossModalScorer | None = None
        if camera is not None or extrinsic is not None:
            if camera is None or extrinsic is None:
                raise ConfigError("a camera model needs an extrinsic T_cam<-laser and vice versa")
            self.set_camera(camera, extrinsic)

    # ------------------------------------------------------------------ configuration

    @property
    def lidar_only(self) -> bool:
        """True when R = R_geo: no camera set, or `cross_modal.enabled: false`."""
        return self._scorer is None or not self._cross_enabled

    @property
    def camera(self) -> CameraModel | None:
        return self._scorer.camera if self._scorer is not None else None

    @property
    def extrinsic(self) -> Transform | None:
        return self._scorer.extrinsic if self._scorer is not None else None

    def set_camera(self, camera: CameraModel | None, extrinsic: Transform | None) -> None:
        """Use `camera` (depth intrinsics) and `extrinsic` (T_cam<-laser) from now on.

        A model that cannot project (non-positive focal length, non-finite values, a non-rigid
        extrinsic) is accepted and makes every R_cross 0 with a reason. Setting the same model
        again (CameraInfo arrives with every frame) keeps the per-geometry caches. None for
        either returns to LiDAR-only mode.
        """
        if camera is None or extrinsic is None:
            self._scorer = None
            return
        s = self._scorer
        if (
            s is not None
            and s.camera.width == camera.width
            and s.camera.height == camera.height
            and np.array_equal(s.camera.k, camera.k)
            and np.array_equal(s.extrinsic.matrix, extrinsic.matrix)
        ):
            return
        self._scorer = CrossModalScorer(self.params.cross_modal, camera, extrinsic)

    def set_map(self, ref_map: Any, laser_in_base: Transform | None = None) -> None:
        """Reference map (map frame) for the map-based detectors from now on; None switches
        them off ("no map"). `laser_in_base`, when given, is the LiDAR's mount
        T_base_link<-laser (see :meth:`set_mount`). Detectors with a ``set_map`` hook are
        told. A GridMap (an occupancy grid, e.g. a map_server file) is tested through its
        walls (:meth:`~.grid_map.GridMap.to_segment_map`), as the bag and live paths do."""
        if laser_in_base is not None:
            self.set_mount(laser_in_base)
        if isinstance(ref_map, GridMap):
            ref_map = ref_map.to_segment_map()
        self.ref_map = ref_map
        self.detecting = self._mapless or (ref_map is not None and bool(self.detectors))
        self._matcher = None
        if ref_map is not None and hasattr(ref_map, "matcher"):
            # a map type that brings its own test (MapConsistency's check() signature)
            self._matcher = ref_map.matcher(self.params.detection)
        elif isinstance(ref_map, SegmentMap):
            self._matcher = MapConsistency(self.params.detection, ref_map)
        for d in self.detectors:
            hook = getattr(d, "set_map", None)
            if hook is not None:
                hook(ref_map)

    def set_mount(self, laser_in_base: Transform | None) -> None:
        """The LiDAR's mount T_base_link<-laser, for poses fed as base_link (identity if
        None)."""
        self._fed_poses.set_mount(laser_in_base)

    def set_pose_provider(self, provider: PoseProvider | None) -> None:
        """Ask `provider` for the laser's map / odom pose from now on (None: the fed poses)."""
        self.poses = provider if provider is not None else self._fed_poses

    # ------------------------------------------------------------------ feeding

    def feed_pose(self, pose: Pose2D, v_mps: float = 0.0, w_rps: float = 0.0,
                  frame: str = FRAME_MAP) -> None:
        """A pose estimate of base_link in `frame` ("map": a localiser's output; "odom":
        odometry) with its body twist, for the detectors. Feed in time order."""
        self._fed_poses.feed(pose, v_mps, w_rps, frame)

    def feed_depth(self, frame: DepthFrame) -> None:
        """Offer a depth frame; it may update the held R_cross (see :mod:`.fusion`)."""
        c = self.counters
        c.depth_frames += 1
        if self._scorer is None or not self._cross_enabled:
            c.depth_ignored += 1
            return
        stamp = int(frame.stamp_ns)
        # RateLimiter.ready inlined: most frames (25 of 30 a second) stop here
        last = self.rate.last_ns
        if last is not None and 0 <= stamp - last < self.rate.min_gap_ns:
            c.depth_rate_limited += 1
            return
        paired = self.buffer.nearest(stamp)
        if paired is None:
            c.depth_unpaired += 1
            return
        self.rate.mark(stamp)
        scan, valid, problem = paired
        if problem or self._scorer is None:
            result = CrossResult(0.0, 0, 0, REASON_SCAN)
        elif self._comparison_hooks:
            # the same comparison, kept per beam for the detectors (identical R_cross)
            d_range = effective_limits(scan, self.params.geometric)
            comp = self._scorer.compare(scan, valid, frame, d_range)
            result = comparison_result(comp, self.params.cross_modal)
            for hook in self._comparison_hooks:
                hook(comp, scan, self._scorer.extrinsic)
        else:
            d_range = effective_limits(scan, self.params.geometric)
            result = self._scorer.score(scan, valid, frame, d_range)
        c.depth_used += 1
        r_cross, n_compare, n_agree, reason = result
        if reason and n_compare == 0 and reason != REASON_FEW:
            c.depth_unusable += 1
        # HeldCross without its Python-level __new__ (the same tuple)
        self.hold.update(_held(HeldCross, (r_cross, n_compare, n_agree, stamp, reason)))

    def feed_scan(self, scan: Scan) -> list[Verdict]:
        """Score `scan`: the watchdog verdicts due strictly before its stamp, then its own."""
        # The per-scan path, written for speed (a 10 Hz scan costs a few microseconds here):
        # configuration read once at construction, enum members bound at module level, the
        # verdict built from a dict (see Verdict.from_fields).
        stamp = int(scan.stamp_ns)
        ticks = self.watchdog.due(stamp, inclusive=False)
        out = [self._tick(t) for t in ticks] if ticks else []
        c = self.counters
        geo, valid = self._geo.score(scan, self.baseline.limit() if self._adaptive else None)
        problem = geo.reason
        if problem:
            c.malformed_scans += 1
        # buffered in LiDAR-only mode too: a camera configured later (live: its first CameraInfo
        # after the first scans) pairs its first frame with them, as it would offline
        self.buffer.push(scan, valid, problem)
        if self._scorer is None or not self._cross_enabled:
            r_cross, n_compare, n_agree, cross_reason = 0.0, 0, 0, REASON_LIDAR_ONLY
            r = geo.r_geo
        else:
            r_cross, n_compare, n_agree, cross_reason = self.hold.lookup(stamp)
            if cross_reason == REASON_STALE:
                c.stale_scans += 1
            r = fuse(geo.r_geo, r_cross, self._beta)
        if self._timed_gate:
            period = self.watchdog.nominal_period_ns() or 0
            self.gate.set_period_ns(period or None)
        else:
            period = 0
        state = self.gate.step(r)
        if self._adaptive:
            self._learn(stamp, geo, state, None if self.lidar_only else r_cross)
        mask = detection = None
        if self.detecting:
            mask, detection = self._detect(scan, valid, problem)
        if self._cappers and state is _PASS and detection and self._capped(detection):
            state = _DEGRADED  # what is published; the hysteresis is not changed
        if problem == REASON_RANGES:
            adapted = None  # not a 1-D numeric array: nothing sensible to publish
        elif self._mask_mode and state is not _REJECT:
            adapted = masked_ranges(scan.ranges, mask)
        elif state is _PASS:
            adapted = scan.ranges  # adapt_ranges' PASS: the input itself
        else:
            adapted = adapt_ranges(state, scan.ranges, valid, self._gate_params, self.rng)
        if adapted is not None and adapted.flags.writeable:
            adapted.flags.writeable = False  # ours (a copy), or the scan's own read-only one
        if problem and cross_reason:
            reason = problem + "; " + cross_reason
        else:
            reason = problem or cross_reason
        out.append(_verdict({
            "stamp_ns": stamp, "r_geo": geo.r_geo, "r_cross": r_cross, "r": r,
            "validity": geo.validity, "variance": geo.variance, "n_beams": geo.n_beams,
            "n_valid": geo.n_valid, "n_compare": n_compare, "n_agree": n_agree, "gate": state,
            "reason": reason, "kind": _SCAN, "adapted": adapted, "scan": scan, "mask": mask,
            "detection": detection, "dispersion": geo.dispersion, "gate_period_ns": period,
        }))
        c.scans += 1
        _count(c.gate, state)
        self.watchdog.on_scan(scan)
        return out

    def _capped(self, detection: dict[str, DetectorResult]) -> bool:
        """Whether a detector that caps the gate caps this scan."""
        for d in self._cappers:
            res = detection.get(d.name)
            if res is not None and d.caps(res):  # type: ignore[attr-defined]
                return True
        return False

    def _detect(self, scan: Scan, valid: np.ndarray, problem: str
                ) -> tuple[np.ndarray | None, Mapping[str, DetectorResult]]:
        """Every detector on `scan` in registry order; the mask ORs the flags of the masking
        ones over the valid beams (None for a scan that cannot be interpreted: the
        detectors are not called and each says why)."""
        if problem:
            return None, MappingProxyType(
                {d.name: DetectorResult(reason=problem) for d in self.detectors})
        stamp = int(scan.stamp_ns)
        limits = effective_limits(scan, self.params.geometric)
        # over the whole sweep (its last beam's stamp): a provider holding the poses that
        # bracket it deskews each beam at its own time
        end = sweep_end_ns(scan)
        in_map = self.poses.laser_in(FRAME_MAP, stamp, end)
        in_odom = self.poses.laser_in(FRAME_ODOM, stamp, end)
        ctx = ScanContext(scan=scan, valid=valid, limits=limits, laser_in_map=in_map,
                          laser_in_odom=in_odom, ref_map=self.ref_map,
                          map_check=self._map_check(scan, valid, limits, in_map))
        mask = np.zeros(scan.ranges.shape[0], dtype=bool)
        results: dict[str, DetectorResult] = {}
        for d in self.detectors:
            res = d.score(ctx)
            results[d.name] = res
            if d.masks and res.flags is not None:
                mask |= res.flags
        mask &= valid
        mask.flags.writeable = False  # the verdict's, read-only
        return mask, MappingProxyType(results)

    def _map_check(self, scan: Scan, valid: np.ndarray, limits: tuple[float, float],
                   motion: LaserMotion | None) -> Any:
        """The scan's map test, made on the first call only (detectors share it)."""
        matcher = self._matcher
        if matcher is None or motion is None:
            return None
        memo: list[MapResult] = []

        def check() -> MapResult:
            if not memo:
                memo.append(matcher.check(
                    scan.ranges, valid, float(scan.angle_min), float(scan.angle_increment),
                    float(scan.time_increment), limits, motion, int(scan.stamp_ns)))
            return memo[0]

        return check

    def _learn(self, stamp: int, geo: GeoResult, state: GateState, r_cross: float | None) -> None:
        learn = may_learn(
            params=self.params.adaptation, warming=self.baseline.warming,
            usable=not geo.reason and geo.n_valid >= 2, validity=geo.validity, gate=state,
            r_cross=r_cross,
        )
        self.baseline.observe(stamp, geo.dispersion, learn=learn)

    # ------------------------------------------------------------------ the watchdog's clock

    @property
    def next_tick_ns(self) -> int | None:
        """Stamp of the next watchdog verdict if no scan arrives first (None: not armed)."""
        return self.watchdog.next_tick_ns

    def tick_period_ns(self) -> int:
        """Spacing of the watchdog verdicts (the scans' nominal period)."""
        return self.watchdog.period_ns()

    def skip_ticks(self, scan: Scan) -> int:
        """Re-arm the watchdog at `scan` without emitting the ticks due before it (a live clock
        jump: those ticks never happened); returns how many were skipped. The scan itself is
        still to be fed."""
        due = self.watchdog.next_tick_ns
        stamp = int(scan.stamp_ns)
        if due is None or due >= stamp:
            return 0
        skipped = (stamp - 1 - due) // self.watchdog.period_ns() + 1
        self.watchdog.on_scan(scan)
        return int(skipped)

    def pace(self, stamp_ns: int) -> list[Verdict]:
        """The watchdog verdicts due strictly before `stamp_ns`, the stamp of a non-scan message
        (depth, TF, odometry, anything) fed in time order in the scans' clock.

        These are exactly the ticks the next scan (stamped at or after `stamp_ns`) would emit
        before itself, only emitted earlier: pacing by other topics never changes which ticks
        exist. A scan stamped exactly at a tick's time prevents it, whatever came first.
        """
        return [self._tick(t) for t in self.watchdog.due(int(stamp_ns), inclusive=False)]

    def advance(self, now_ns: int) -> list[Verdict]:
        """The watchdog verdicts due up to and including `now_ns` (a clock's now: live)."""
        return [self._tick(t) for t in self.watchdog.due(int(now_ns), inclusive=True)]

    def finish(self, end_ns: int | None = None) -> list[Verdict]:
        """End of stream: the watchdog verdicts due up to `end_ns` (none if None)."""
        return [] if end_ns is None else self.advance(end_ns)

    def _tick(self, stamp_ns: int) -> Verdict:
        period = 0
        if self._timed_gate:
            period = self.watchdog.nominal_period_ns() or 0
            self.gate.set_period_ns(period or None)
        state = self.gate.step(0.0)
        c = self.counters
        c.watchdog_ticks += 1
        _count(c.gate, state)
        return timeout_verdict(stamp_ns, state, period)
