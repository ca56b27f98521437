"""One scan stream through one engine: decoded messages in, verdicts out, for every path.

Bag scoring (``sentinel score``, ``batch``), the live node (both transports, through
``NodeCore``), the simulator's drive and the paper's analyses hand what they read to one
:class:`Stream`; it is the one place that builds an :class:`~..core.engine.Engine` and feeds it,
always through its :class:`~..core.driver.Driver`::

    stream = Stream(params, ref_map=grid)       # or map_topic="/map"; camera=, extrinsic=
    stream.on_tf(transforms, static=False)      # every /tf and /tf_static message
    stream.on_map(grid)                         # every OccupancyGrid on the map topic
    stream.on_pose(pose, frame, child)          # with pose_topic: every pose message
    stream.on_camera(camera); stream.on_depth(frame)
    verdicts = stream.on_scan(scan)             # the ticks due before it, then its verdict
    verdicts = stream.take_released()           # after on_tf: scans that waited for it
    grid = stream.take_reflections()            # the session map's grid when it changed
    verdicts = stream.clock(now_ns)             # the watchdog's ticks due by then
    verdicts = stream.flush()                   # the end: the scans still waiting

What the stream holds follows from the parameters and what it is given, decided here only:

- one transform buffer (:class:`~.tf.TfBuffer`) for every consumer: the map pose's chains at a
  scan's stamp, the odometry feed's mount and, unless the extrinsic was resolved beforehand,
  the driver's extrinsic and mount (static chains);
- with a map (a grid or a map topic), :class:`~.map_aware.MapAware`: the map and the scan's
  map pose before each scan; its note ("no map yet", "no map pose: ...") is added to the scan
  verdict's reason here;
- :class:`~.odom_feed.OdomFeed` when a map-less detector runs (beside a map only those with
  ``when_map``) or the session map runs without a map: the odom pose from TF;
- :class:`~.session_layer.SessionLayer` with ``session_map.enabled``: each scored scan joins the
  session map after its verdict is made; its reflections grid is handed back when it changed.

Every pose, mount and map reaches the engine as one of the driver's events: the feeds above
write to the stream's event face, never to the engine.

A scan waits for the odometry after its sweep (``deskew.max_wait_s``). Each beam's odom pose is
interpolated between the odometry poses that bracket the sweep (:mod:`..core.poses`), and in
message order the pose after a sweep's last beam comes after the scan. When the map-less
detectors read the odom pose, a scan whose last beam is newer than the newest odometry pose is
held until an odometry pose at or after its last beam arrives, or until a scan or the clock
says ``max_wait_s`` of stamp time has passed since that beam (then it is scored with the first
beam's twist, as without the wait); the scans, depth frames and camera models after it wait
behind it, in order. Stamp time, not wall time: live, the clock (:meth:`clock`, the watchdog's
now) releases it, so a stalled odometry delays a verdict by at most ``max_wait_s``. The
watchdog's ticks stop short of a held scan's stamp until it is scored (it did arrive: no
timeout may be emitted for the time it waited). Verdicts a TF or pose message completes are
kept for the next call that returns verdicts, or :meth:`take_released`; :meth:`flush` scores
what still waits (the end of a bag). ``held`` counts the scans that waited, ``waited_out``
those whose odometry did not come in time.
"""

from __future__ import annotations

import dataclasses
from collections import deque
from collections.abc import Callable, Iterator
from typing import Any

from ..core.beam_rays import sweep_end_ns
from ..core.detectors import needs_odometry
from ..core.driver import (
    CameraEvent,
    ClockEvent,
    DepthEvent,
    Driver,
    Event,
    MapEvent,
    MountEvent,
    PoseEvent,
    ScanEvent,
    TransformEvent,
)
from ..core.engine import Engine
from ..core.grid_map import GridMap
from ..core.poses import FRAME_MAP, FRAME_ODOM
from ..params import Params
from ..types import CameraModel, DepthFrame, Pose2D, Scan, Transform, Verdict
from .map_aware import MapAware
from .odom_feed import OdomFeed
from .session_layer import SessionLayer
from .tf import TfBuffer

__all__ = ["KEPT_STATIC_MESSAGES", "Stream"]

# /tf_static messages kept to start a stream again (a clock jump): one per broadcaster is what
# matters; the bound keeps a chatty one from growing the list without end
KEPT_STATIC_MESSAGES = 256
_EMPTY_SCAN = "empty scan"  # the engine's geometric reason for a scan without beams

Stamped = list[tuple[int, Transform]]


class _EventFace:
    """What the pose, map and session feeds see of the engine: every call is a driver event."""

    def __init__(self, driver: Driver) -> None:
        self._driver = driver

    @property
    def poses(self):
        return self._driver.engine.poses

    def feed_pose(self, pose: Pose2D, v_mps: float = 0.0, w_rps: float = 0.0,
                  frame: str = FRAME_MAP) -> None:
        self._driver.feed(PoseEvent(pose, v_mps, w_rps, frame))

    def set_mount(self, laser_in_base: Transform | None) -> None:
        self._driver.feed(MountEvent(laser_in_base))

    def set_map(self, ref_map: Any, laser_in_base: Transform | None = None) -> None:
        if laser_in_base is not None:
            self._driver.feed(MountEvent(laser_in_base))
        self._driver.feed(MapEvent(ref_map))


class _StaticChains:
    """The driver's transform store: the stream's buffer, looked up along static edges."""

    def __init__(self, tf: TfBuffer) -> None:
        self._tf = tf

    def add(self, tr: Transform, static: bool = False) -> None:
        self._tf.add(tr, static=static)

    def lookup(self, target: str, source: str) -> Transform | None:
        return self._tf.static_lookup(target, source)


@dataclasses.dataclass(frozen=True, eq=False)
class _Held:
    """A scan waiting for the odometry after its sweep: scored once an odometry pose at or
    after `end_ns` is fed, or once stamp time reaches `deadline_ns` (`waits` False: it only
    keeps its place behind one that waits)."""

    scan: Scan
    undecodable: str
    waits: bool
    end_ns: int
    deadline_ns: int


class Stream:
    """One scan stream's engine and the feeds around it (module docstring).

    Args:
        params: the parameters (they decide which feeds exist).
        camera, extrinsic: a depth camera and T_cam<-laser resolved beforehand (a bag's
            pre-pass, the simulator); they stay fixed. Without them the camera comes from
            :meth:`on_camera` and, with `tf_configures`, the extrinsic from /tf_static.
        ref_map: a reference map (GridMap) for the map detector; `map_topic`: its maps arrive
            by :meth:`on_map` instead (both: `ref_map` until the topic's first).
        pose_topic: the scan's map pose from :meth:`on_pose` instead of the TF chain.
        tf_configures: the driver re-resolves the extrinsic and the mount from the static
            transforms as they arrive (live: nothing is read ahead); default: when no
            extrinsic is given. False for a bag whose pre-pass resolved what it needed.
        log: receives a line when the camera configuration changes.
        engine: drive this engine instead of building one (tests, hooks).
    """

    def __init__(self, params: Params, *, camera: CameraModel | None = None,
                 extrinsic: Transform | None = None, ref_map: GridMap | None = None,
                 map_topic: str | None = None, pose_topic: str | None = None,
                 tf_configures: bool | None = None, log: Callable[[str], None] | None = None,
                 engine: Engine | None = None) -> None:
        self.params = params
        self.map_topic = map_topic or None
        self.pose_topic = pose_topic or None
        self._log = log
        self.engine = engine if engine is not None else Engine(params, camera, extrinsic)
        self._tf_configures = self.engine.extrinsic is None if tf_configures is None \
            else bool(tf_configures)
        self.tf = TfBuffer()
        self.driver = Driver(self.engine,
                             transforms=_StaticChains(self.tf) if self._tf_configures else None,
                             tf_source=params.topics.tf_static, log=log)
        face = _EventFace(self.driver)
        self.aware: MapAware | None = None
        if ref_map is not None or self.map_topic is not None:
            self.aware = MapAware(face, grid=ref_map, map_topic=self.map_topic,
                                  pose_topic=self.pose_topic, tf=self.tf)
        with_map = self.aware is not None
        self.session = SessionLayer.create(face, params, map_given=with_map)
        # the map-less detectors read the odom pose from TF (beside a map only those that run
        # there, `when_map`); so does the session map without a map, through its layer
        self.odom: OdomFeed | None = None
        if needs_odometry(params, with_map=with_map) or (self.session is not None
                                                         and not with_map):
            self.odom = OdomFeed(self.session or face, tf=self.tf)
        self._poses = self.session or face  # where given poses go (the session corrects them)
        self._kept_static: list[Stamped] = []
        # the wait for the odometry after a sweep (module docstring): only where the odom
        # pose is read and the pose provider can say how new its odometry is
        self._wait_ns = round(params.deskew.max_wait_s * 1e9)
        self._holds = self.odom is not None and self._wait_ns > 0
        self._queue: deque[_Held | Event] = deque()   # held scans and the events behind them
        self._released: list[Verdict] = []            # completed by a TF or pose message
        self._now_ns: int | None = None               # the latest scan's or clock's stamp
        self.held = 0
        self.waited_out = 0

    # ------------------------------------------------------------------ what it reads

    @property
    def wants_tf(self) -> bool:
        """Whether a feed reads dynamic /tf (the map pose's chain, the odom pose)."""
        return self.aware is not None or self.odom is not None

    @property
    def publishes_reflections(self) -> bool:
        return self.session is not None

    # ------------------------------------------------------------------ inputs

    def on_tf(self, transforms: Stamped, static: bool = False) -> None:
        """One TF message's (stamp, transform) pairs into the stream's buffer."""
        if static:
            self._kept_static.append(transforms)
            del self._kept_static[:-KEPT_STATIC_MESSAGES]
            if self._tf_configures:
                # a new broadcaster may complete or change the chain: the driver re-resolves
                self.driver.feed(TransformEvent(tuple(tr for _s, tr in transforms), static=True))
            else:
                for _stamp, tr in transforms:
                    self.tf.add(tr, static=True)
        elif not self.wants_tf:
            return
        elif self.aware is not None:
            # the map pose reads chains at a time; the odom feed takes its pose from the
            # message itself, so without a map the dynamic edges are not kept
            for stamp, tr in transforms:
                self.tf.add(tr, stamp)
        if self.odom is not None:
            self.odom.on_tf(transforms, static=static)
            if self._queue and not static:
                self._released.extend(v for chunk in self._release() for v in chunk)

    def on_map(self, grid: GridMap) -> None:
        """A map from the map topic (used from the next scan)."""
        if self.aware is not None:
            self.aware.on_map(grid)

    def on_pose(self, pose: Pose2D, frame: str, child: str | None = None) -> None:
        """A localiser's pose message (with `pose_topic`)."""
        if self.aware is not None:
            self.aware.on_pose(pose, frame, child)

    def on_camera(self, camera: CameraModel) -> None:
        self._in_order(CameraEvent(camera))

    def on_depth(self, frame: DepthFrame) -> None:
        self._in_order(DepthEvent(frame))

    def _in_order(self, event: Event) -> None:
        """Feed `event` now, or behind the scans that wait (a depth frame pairs with the
        scans before it)."""
        if self._queue:
            self._queue.append(event)
        else:
            self.driver.feed(event)

    def feed(self, event: Event) -> list[Verdict]:
        """A driver event built by the caller (the simulator's poses, maps and mounts); a
        scan goes through :meth:`on_scan`, a pose through the session layer when it runs,
        the clock through :meth:`clock`."""
        if isinstance(event, ScanEvent):
            return self.on_scan(event.scan)
        if isinstance(event, PoseEvent):
            self._poses.feed_pose(event.pose, event.v_mps, event.w_rps, event.frame)
            if self._queue:
                self._released.extend(v for chunk in self._release() for v in chunk)
            return self.take_released()
        if isinstance(event, TransformEvent):
            self.on_tf([(event.stamp_ns, tr) for tr in event.transforms], event.static)
            return self.take_released()
        if isinstance(event, ClockEvent):
            return self.clock(event.now_ns)
        if isinstance(event, (DepthEvent, CameraEvent)) and self._queue:
            self._queue.append(event)
            return self.take_released()
        return self.take_released() + self.driver.feed(event)

    # ------------------------------------------------------------------ scans and time

    def on_scan(self, scan: Scan) -> list[Verdict]:
        """The verdicts `scan` completes: those released before it, the ticks due before it,
        then its own (the session map has taken it), unless it waits for the odometry after
        its sweep (module docstring)."""
        return [v for chunk in self._scan_iter(scan, "", chunked=False) for v in chunk]

    def scan_iter(self, scan: Scan, undecodable: str = "") -> Iterator[list[Verdict]]:
        """As :meth:`on_scan`, in chunks of at most ~TICKS_PER_CHUNK verdicts; the scan's
        own verdict, when it is scored now, ends the last chunk.

        `undecodable`: why the message could not be decoded (`scan` then stands in for it,
        without beams): the reason replaces the engine's "empty scan", and no map, pose or
        session serves it."""
        return self._scan_iter(scan, undecodable, chunked=True)

    def _scan_iter(self, scan: Scan, undecodable: str, chunked: bool
                   ) -> Iterator[list[Verdict]]:
        if self._released:
            yield self.take_released()
        stamp = int(scan.stamp_ns)
        head = self._first_held()
        if head is not None and stamp < int(head.scan.stamp_ns):
            # time went back: nothing waits for it
            yield from self._release(everything=True, chunked=chunked)
        self._now_ns = stamp
        if self._queue:
            yield from self._release(chunked=chunked)
        end = self._waits_for(scan, undecodable)
        if end is None and not self._queue:
            yield from self._score(scan, undecodable, chunked)
            return
        last = stamp if end is None else end
        self._queue.append(_Held(scan, undecodable, end is not None, last,
                                 last + self._wait_ns))
        self.held += end is not None

    def _score(self, scan: Scan, undecodable: str, chunked: bool = False
               ) -> Iterator[list[Verdict]]:
        """Score `scan` now: its verdicts, in bounded chunks when `chunked`."""
        note = "" if undecodable else self._before_scan(scan)
        if not chunked:
            yield self._after_scan(self.driver.feed(ScanEvent(scan)), note, undecodable)
            return
        verdicts: list[Verdict] = []
        for chunk in self.driver.feed_iter(ScanEvent(scan)):
            if verdicts:
                yield verdicts
            verdicts = chunk
        yield self._after_scan(verdicts, note, undecodable)

    def _odom_newest_ns(self) -> int | None:
        newest = getattr(self.engine.poses, "newest_ns", None)
        return newest(FRAME_ODOM) if newest is not None else None

    def _waits_for(self, scan: Scan, undecodable: str) -> int | None:
        """The stamp of `scan`'s last beam when it should wait for the odometry after it;
        None when it need not (no wait configured, no odometry yet, already covered, an
        undecodable or beamless scan)."""
        if not self._holds or undecodable:
            return None
        newest = self._odom_newest_ns()
        if newest is None:
            return None
        try:
            end = sweep_end_ns(scan)
        except (AttributeError, TypeError, ValueError, IndexError):
            return None  # not a scan the engine can read: scored now, with its reason
        if end <= int(scan.stamp_ns) or newest >= end:
            return None
        return end

    def _first_held(self) -> _Held | None:
        for item in self._queue:
            if isinstance(item, _Held):
                return item
        return None

    def _release(self, everything: bool = False, chunked: bool = False
                 ) -> Iterator[list[Verdict]]:
        """Score the queue's head while it may go: its odometry came, its wait is over, it
        did not wait (it kept its place), or `everything`."""
        while self._queue:
            item = self._queue[0]
            if not isinstance(item, _Held):
                self._queue.popleft()
                self.driver.feed(item)
                continue
            if not (everything or not item.waits):
                newest = self._odom_newest_ns()
                if newest is None or newest < item.end_ns:
                    if self._now_ns is None or self._now_ns < item.deadline_ns:
                        return
                    self.waited_out += 1
            self._queue.popleft()
            yield from self._score(item.scan, item.undecodable, chunked)

    def take_released(self) -> list[Verdict]:
        """The verdicts TF or pose messages completed (held scans scored) since the last
        call, in time order."""
        out, self._released = self._released, []
        return out

    def flush(self) -> list[Verdict]:
        """Score every scan still waiting (the end of a recording): the released verdicts,
        then theirs, with the odometry there is."""
        out = self.take_released()
        out.extend(v for chunk in self._release(everything=True) for v in chunk)
        return out

    def _before_scan(self, scan: Scan) -> str:
        """The map and the poses for `scan`; the map's note when it has none."""
        note = self.aware.before_scan(scan) if self.aware is not None else ""
        if self.odom is not None:
            self.odom.set_laser_frame(scan.frame)  # the mount is base -> the scan's frame
        return note

    def _after_scan(self, verdicts: list[Verdict], note: str, undecodable: str = ""
                    ) -> list[Verdict]:
        v = verdicts[-1]
        if note:
            v = dataclasses.replace(v, reason="; ".join(r for r in (v.reason, note) if r))
        if undecodable:
            v = dataclasses.replace(v, reason=v.reason.replace(_EMPTY_SCAN, undecodable, 1))
        verdicts[-1] = v
        if self.session is not None and not undecodable:
            self.session.after_scan(v)  # scored first: a scan never meets its own map
        return verdicts

    def take_reflections(self) -> GridMap | None:
        """The session map's reflections grid when it changed since the last one taken."""
        return self.session.take_reflections() if self.session is not None else None

    def clock(self, now_ns: int) -> list[Verdict]:
        """The watchdog's verdicts due up to `now_ns` (the scans' clock), after the scans
        whose wait it ends; short of a scan still waiting."""
        return [v for chunk in self._clock(now_ns, chunked=False) for v in chunk]

    def clock_iter(self, now_ns: int) -> Iterator[list[Verdict]]:
        """As :meth:`clock`, in bounded chunks."""
        return self._clock(now_ns, chunked=True)

    def _clock(self, now_ns: int, chunked: bool) -> Iterator[list[Verdict]]:
        now = int(now_ns)
        if self._released:
            yield self.take_released()
        if self._queue:
            self._now_ns = now
            yield from self._release(chunked=chunked)
            head = self._first_held()
            if head is not None:
                # the ticks strictly before the waiting scan: it arrived, so none after it
                now = min(now, int(head.scan.stamp_ns) - 1)
        if chunked:
            yield from self.driver.feed_iter(ClockEvent(now))
        else:
            yield self.driver.feed(ClockEvent(now))

    def skip_ticks(self, scan: Scan) -> int:
        """Re-arm the watchdog at `scan` without the ticks before it (a forward clock jump
        live); how many were skipped."""
        return self.engine.skip_ticks(scan)

    # ------------------------------------------------------------------ starting again

    def restarted(self) -> Stream:
        """A fresh stream of the same configuration, as after a clock jump: new engine and
        buffer, the kept /tf_static messages, the camera model and the map in use carried
        over."""
        grid = self.aware.grid if self.aware is not None else None
        eng = self.engine
        given = not self._tf_configures and eng.extrinsic is not None  # resolved beforehand
        out = Stream(self.params, camera=eng.camera if given else None,
                     extrinsic=eng.extrinsic if given else None, ref_map=grid,
                     map_topic=self.map_topic, pose_topic=self.pose_topic,
                     tf_configures=self._tf_configures, log=self._log)
        for stamped in self._kept_static:
            out.on_tf(stamped, static=True)
        camera = self.driver.camera
        if camera is not None:
            out.on_camera(camera)
        return out
