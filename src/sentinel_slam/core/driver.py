"""One way to drive the engine: typed events in, verdicts out, for every path.

Every path that scores scans (bag scoring, the live node, the simulator, the paper's analyses)
hands its decoded messages to one stream (:class:`sentinel_slam.ros.stream.Stream`), and the
stream turns them into the events below for one :class:`Driver` of its engine::

    drv = Driver(engine)                       # or Driver(engine, transforms=tree)
    for event in events:                       # ScanEvent, DepthEvent, CameraEvent, ...
        for v in drv.feed(event):              # the verdicts this event completes
            ...
    verdicts = drv.feed(ClockEvent(end_ns))    # end of stream: the ticks due up to then

so a feature added here (the map, the pose) reaches every path at once. The stream owns the
transform buffer and the pose, map and session feeds; their poses, mounts and maps arrive here
as events too, so nothing else touches the engine.

Events. ``ScanEvent`` scores a scan (the watchdog verdicts due strictly before it first);
``DepthEvent`` offers a depth frame; ``CameraEvent`` sets the depth intrinsics; a
``TransformEvent`` carries one TF message's transforms (static or dynamic) into the transform
tree; ``MapEvent`` replaces the reference map; ``MountEvent`` sets the LiDAR's mount on the
base; ``PoseEvent`` feeds a base_link pose estimate (map or odom frame) with its twist;
``ClockEvent`` advances the watchdog to `now_ns` (bag end, or the live node's wall clock
mapped into the scans' stamp domain).

Clock rule. Only scans and clock events move the watchdog: the ticks are decided by the scan
stamps and the tick schedule, so a depth frame, a transform or any other topic never changes
which verdicts come out. Long gaps are emitted in chunks of at most ``TICKS_PER_CHUNK`` ticks
(:meth:`Driver.feed_iter`), so hours without scans cost constant memory.

Extrinsic. T_cam<-laser is resolved here for every path (:func:`..extrinsic.resolve_extrinsic`)
whenever the camera model, the transform tree or the laser frame changes; a path that resolved
it beforehand (a bag's pre-pass) passes it as `extrinsic` and it stays fixed. The LiDAR's
mount on the base (for base_link poses) is read from the tree when it holds
`base_frame` <- laser.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from ..types import CameraModel, DepthFrame, Pose2D, Scan, Transform, Verdict
from .engine import Engine
from .extrinsic import SOURCE_TF, resolve_extrinsic
from .poses import FRAME_MAP

__all__ = [
    "TICKS_PER_CHUNK",
    "CameraEvent",
    "ClockEvent",
    "DepthEvent",
    "Driver",
    "Event",
    "MapEvent",
    "MountEvent",
    "PoseEvent",
    "ScanEvent",
    "TransformEvent",
    "TransformStore",
]

TICKS_PER_CHUNK = 1024


@dataclass(frozen=True, eq=False)
class ScanEvent:
    scan: Scan


@dataclass(frozen=True, eq=False)
class DepthEvent:
    frame: DepthFrame


@dataclass(frozen=True, eq=False)
class CameraEvent:
    """Depth intrinsics (a CameraInfo); `camera.frame` names the optical frame."""

    camera: CameraModel


@dataclass(frozen=True, eq=False)
class TransformEvent:
    """One TF message: its transforms (each T_parent<-child), `static` for /tf_static."""

    transforms: tuple[Transform, ...]
    static: bool = False
    stamp_ns: int = 0


@dataclass(frozen=True, eq=False)
class MapEvent:
    """A reference map (any type the engine's map test accepts); None removes it."""

    map: Any


@dataclass(frozen=True, eq=False)
class MountEvent:
    """The LiDAR's mount T_base<-laser, for poses fed as the base's (None: identity)."""

    mount: Transform | None


@dataclass(frozen=True, eq=False)
class PoseEvent:
    """A base_link pose in `frame` ("map": a localiser; "odom": odometry) with its body twist
    (forward speed m/s, yaw rate rad/s)."""

    pose: Pose2D
    v_mps: float = 0.0
    w_rps: float = 0.0
    frame: str = FRAME_MAP


@dataclass(frozen=True)
class ClockEvent:
    """The watchdog's "now" in the scans' stamp domain (ns)."""

    now_ns: int


Event = (ScanEvent | DepthEvent | CameraEvent | TransformEvent | MapEvent | MountEvent
         | PoseEvent | ClockEvent)


class TransformStore(Protocol):
    """What the driver needs of a transform tree (``ros.tf.TfTree`` is one)."""

    def add(self, tr: Transform, static: bool = False) -> None: ...

    def lookup(self, target: str, source: str) -> Transform | None: ...


class Driver:
    """Feeds one :class:`Engine` from events (see the module docstring).

    Args:
        engine: the engine to drive.
        transforms: the transform tree transform events go into (None: they are ignored).
        extrinsic: a fixed T_cam<-laser (resolved beforehand); None resolves it here.
        base_frame: the robot's base frame, for the LiDAR's mount.
        tf_source: how an extrinsic from the tree is named (`extrinsic_source`, the log).
        log: receives one line when the camera configuration changes.
    """

    def __init__(self, engine: Engine, *, transforms: TransformStore | None = None,
                 extrinsic: Transform | None = None, base_frame: str = "base_link",
                 tf_source: str = SOURCE_TF, log: Callable[[str], None] | None = None) -> None:
        self.engine = engine
        self.tf = transforms
        self.base_frame = base_frame
        self.tf_source = tf_source
        self.log = log
        # an engine built with its camera keeps that extrinsic (the simulator's, a pre-pass's)
        self._fixed_extrinsic = extrinsic if extrinsic is not None else engine.extrinsic
        p = engine.params
        self.laser_frame = p.extrinsic.laser_frame.lstrip("/")
        self.camera: CameraModel | None = engine.camera
        self.extrinsic: Transform | None = engine.extrinsic
        self.extrinsic_source = "given" if engine.extrinsic is not None else ""

    # ------------------------------------------------------------------ feeding

    def feed(self, event: Event) -> list[Verdict]:
        """The verdicts `event` completes, in time order."""
        out: list[Verdict] = []
        for chunk in self.feed_iter(event):
            out.extend(chunk)
        return out

    def feed_iter(self, event: Event) -> Iterator[list[Verdict]]:
        """As :meth:`feed`, in chunks of at most ~TICKS_PER_CHUNK verdicts."""
        eng = self.engine
        if isinstance(event, ScanEvent):
            scan = event.scan
            if (not eng.params.extrinsic.laser_frame and scan.frame
                    and scan.frame.lstrip("/") != self.laser_frame):
                self.laser_frame = scan.frame.lstrip("/")
                self._configure()
            # the ticks strictly before the scan (integer ns), bounded; then the scan
            yield from self._advance(int(scan.stamp_ns) - 1)
            yield eng.feed_scan(scan)
        elif isinstance(event, DepthEvent):
            eng.feed_depth(event.frame)
        elif isinstance(event, ClockEvent):
            yield from self._advance(int(event.now_ns))
        elif isinstance(event, PoseEvent):
            eng.feed_pose(event.pose, event.v_mps, event.w_rps, event.frame)
        elif isinstance(event, CameraEvent):
            self._on_camera(event.camera)
        elif isinstance(event, TransformEvent):
            if self.tf is not None:
                for tr in event.transforms:
                    self.tf.add(tr, static=event.static)
                self._configure()
        elif isinstance(event, MapEvent):
            eng.set_map(event.map)
        elif isinstance(event, MountEvent):
            eng.set_mount(event.mount)
        else:
            raise TypeError(f"not an engine event: {type(event).__name__}")

    def _advance(self, now_ns: int) -> Iterator[list[Verdict]]:
        eng = self.engine
        while True:
            nxt = eng.next_tick_ns
            if nxt is None or nxt > now_ns:
                return
            step = nxt + TICKS_PER_CHUNK * eng.tick_period_ns()
            yield eng.advance(min(now_ns, step))
            if step >= now_ns:
                return

    # ------------------------------------------------------------------ camera / mount

    def _on_camera(self, cam: CameraModel) -> None:
        c = self.camera
        if (c is None or c.width != cam.width or c.height != cam.height or c.frame != cam.frame
                or not np.array_equal(c.k, cam.k)):
            self.camera = cam
            self._configure()

    @property
    def camera_frame(self) -> str:
        return (self.engine.params.extrinsic.camera_frame
                or (self.camera.frame if self.camera is not None else "")).lstrip("/")

    def camera_missing(self) -> str:
        """Why the camera is not configured yet ("" when it is)."""
        if self.extrinsic is not None and self.camera is not None:
            return ""
        if self.camera is None:
            return "no CameraInfo"
        if not self.laser_frame:
            return "laser frame unknown until the first scan"
        return f"no {self.camera_frame} <- {self.laser_frame} transform"

    def _configure(self) -> None:
        """Re-resolve the mount and T_cam<-laser after a change of their inputs."""
        if self.tf is not None and self.laser_frame:
            mount = self.tf.lookup(self.base_frame, self.laser_frame)
            if mount is not None:
                self.engine.set_mount(mount)
        if self.camera is None or not self.laser_frame:
            return
        if self._fixed_extrinsic is not None:
            extrinsic, source = self._fixed_extrinsic, "given"
        else:
            lookup = self.tf.lookup if self.tf is not None else None
            extrinsic, source = resolve_extrinsic(self.engine.params, lookup, self.laser_frame,
                                                  self.camera_frame)
            if source == SOURCE_TF:
                source = self.tf_source
        if extrinsic is None:
            return
        changed = (self.extrinsic is None or source != self.extrinsic_source
                   or not np.array_equal(self.extrinsic.matrix, extrinsic.matrix))
        self.engine.set_camera(self.camera, extrinsic)
        if changed and self.log is not None:
            self.log(f"camera {self.camera.width}x{self.camera.height} in {self.camera_frame}; "
                     f"extrinsic {self.camera_frame} <- {self.laser_frame} from {source}")
        self.extrinsic, self.extrinsic_source = extrinsic, source
