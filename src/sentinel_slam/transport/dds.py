"""Cyclone DDS endpoints that speak ROS 2's wire conventions, carrying raw CDR payloads.

A :class:`DdsGraph` is one DDS participant. Its :class:`RawWriter` / :class:`RawReader` use the
IDL struct of the message type (:mod:`.idl`) only to name the DDS type; samples are written and
taken as serialised bytes (:mod:`.dds_codec`), so no Python-level (de)serialisation runs inside
Cyclone. Every endpoint

- is created on topic ``rt/<name>`` with the rosidl DDS type name and XCDR1 representation,
- carries ``typehash=RIHS01_<sha256>;`` in its USER_DATA, which Iron/Jazzy's rmw parses (Humble
  ignores it),
- reports matched / unmatched peers, incompatible QoS (policy id -> name) and lost samples as
  :class:`GraphEvent` values that the caller drains with :meth:`DdsGraph.events` (listener
  callbacks run on Cyclone threads; they only append to a queue).

Loopback-only operation: :func:`loopback_config` is the XML that confines Cyclone to ``lo``,
without multicast, with unicast discovery to 127.0.0.1 and a participant index (Cyclone needs
one to find peers by unicast; Humble's default is none, so ROS nodes must use the same file).

The raw write/take calls are cyclonedds internals (``cyclonedds._clayer``): the version is
pinned in the ``live`` extra.
"""

from __future__ import annotations

import collections
import contextlib
import threading
import time
from dataclasses import dataclass
from typing import Any

from ..errors import TransportError
from ..ros.messages import TYPESTORE
from . import idl
from .dds_config import loopback_config, write_dds_config
from .qos import QosProfile, policy_name

__all__ = [
    "DdsGraph",
    "GraphEvent",
    "RawReader",
    "RawSample",
    "RawWriter",
    "loopback_config",
    "typehash_userdata",
    "write_dds_config",
]

MAX_DOMAIN_ID = 232  # Cyclone's port mapping: 7400 + 250 * domain must stay below 65536


def typehash_userdata(msgtype: str) -> bytes:
    """``typehash=RIHS01_<hex>;`` (rmw_dds_common's USER_DATA encoding) or b"" if unknown."""
    try:
        return f"typehash={TYPESTORE.hash_rihs01(msgtype)};".encode()
    except Exception:  # a type the typestore does not know: publish without a hash
        return b""


@dataclass(frozen=True)
class GraphEvent:
    """Something that happened to one endpoint.

    kind: ``matched`` (a peer appeared; `count` = peers now), ``unmatched`` (a peer left),
    ``incompatible_qos`` (a peer was refused; `policy` names the first offending policy,
    `count` = total refusals), ``sample_lost`` (`count` = total lost).
    role: ``reader`` or ``writer`` (our endpoint's role).
    """

    kind: str
    topic: str
    role: str
    count: int = 0
    policy: str = ""
    wall_ns: int = 0

    def describe(self) -> str:
        peer = "publisher" if self.role == "reader" else "subscriber"
        if self.kind == "matched":
            return f"{peer} on {self.topic} matched ({self.count} now)"
        if self.kind == "unmatched":
            return f"{peer} on {self.topic} left ({self.count} now)"
        if self.kind == "incompatible_qos":
            return f"incompatible QoS on {self.topic}: {self.policy}"
        if self.kind == "sample_lost":
            return f"samples lost on {self.topic} ({self.count} so far)"
        return f"{self.kind} on {self.topic}"


@dataclass(frozen=True)
class RawSample:
    """One received payload. `source_ns` is the writer's DDS source timestamp (wall clock)."""

    data: bytes
    source_ns: int
    publication: int


class _Endpoint:
    def __init__(self, graph: DdsGraph, topic: str, msgtype: str, qos: QosProfile) -> None:
        self.graph = graph
        self.topic = topic
        self.msgtype = msgtype
        self.qos = qos
        self.matched = 0
        self.incompatible = 0
        self.last_incompatible_policy = ""

    def _listener(self, role: str):  # -> cyclonedds.core.Listener
        from cyclonedds.core import Listener

        push = self.graph._push
        topic = self.topic

        def matched(_entity: Any, status: Any) -> None:
            self.matched = int(status.current_count)
            change = int(status.current_count_change)
            if change:
                push(GraphEvent("matched" if change > 0 else "unmatched", topic, role,
                                self.matched))

        def incompatible(_entity: Any, status: Any) -> None:
            self.incompatible = int(status.total_count)
            self.last_incompatible_policy = policy_name(status.last_policy_id)
            push(GraphEvent("incompatible_qos", topic, role, self.incompatible,
                            self.last_incompatible_policy))

        def lost(_entity: Any, status: Any) -> None:
            push(GraphEvent("sample_lost", topic, role, int(status.total_count)))

        if role == "reader":
            return Listener(on_subscription_matched=matched,
                            on_requested_incompatible_qos=incompatible, on_sample_lost=lost)
        return Listener(on_publication_matched=matched, on_offered_incompatible_qos=incompatible)


class RawWriter(_Endpoint):
    """A DDS writer of already-serialised CDR payloads."""

    def __init__(self, graph: DdsGraph, topic: str, msgtype: str, qos: QosProfile,
                 userdata: bytes | None = None) -> None:
        super().__init__(graph, topic, msgtype, qos)
        from cyclonedds.pub import DataWriter

        ud = typehash_userdata(msgtype) if userdata is None else userdata
        self._writer = DataWriter(graph.participant, graph._topic(topic, msgtype),
                                  qos.to_cyclone(ud), listener=self._listener("writer"))
        self.written = 0
        self.failed = 0
        self.last_error = ""

    def write(self, payload: bytes | bytearray | memoryview, timestamp_ns: int | None = None
              ) -> bool:
        """Write one payload (a CDR sample with its 4-byte header, padded to 4). Returns False
        (and counts it) if Cyclone refuses, e.g. a reliable writer blocked past its limit."""
        from cyclonedds._clayer import ddspy_write, ddspy_write_ts

        if len(payload) & 3:
            from .dds_codec import pad4

            payload = pad4(payload)
        if timestamp_ns is None:
            ret = ddspy_write(self._writer._ref, payload)
        else:
            ret = ddspy_write_ts(self._writer._ref, payload, int(timestamp_ns))
        if ret < 0:
            self.failed += 1
            self.last_error = f"write on {self.topic} failed (DDS return code {ret})"
            return False
        self.written += 1
        return True

    def publish(self, msg: Any) -> bool:
        """Serialise a rosbags message with :func:`.dds_codec.encode` and write it."""
        from .dds_codec import encode

        return self.write(encode(msg, self.msgtype))

    def wait_for_acks(self, timeout_s: float) -> bool:
        """Block until reliable subscribers acknowledged everything (or the timeout)."""
        from cyclonedds.util import duration

        try:
            return bool(self._writer.wait_for_acks(duration(seconds=timeout_s)))
        except Exception:
            return False


class RawReader(_Endpoint):
    """A DDS reader that hands out serialised CDR payloads."""

    def __init__(self, graph: DdsGraph, topic: str, msgtype: str, qos: QosProfile) -> None:
        super().__init__(graph, topic, msgtype, qos)
        from cyclonedds.core import InstanceState, ReadCondition, SampleState, ViewState
        from cyclonedds.sub import DataReader

        self._reader = DataReader(graph.participant, graph._topic(topic, msgtype),
                                  qos.to_cyclone(typehash_userdata(msgtype)),
                                  listener=self._listener("reader"))
        self._mask = SampleState.Any | ViewState.Any | InstanceState.Any
        self.condition = ReadCondition(self._reader, self._mask)
        self.received = 0
        self.invalid = 0

    def take(self, max_samples: int = 64) -> list[RawSample]:
        """Every payload waiting (up to `max_samples`), oldest first. Invalid samples (the
        instance-state notices Cyclone sends when a writer leaves) are dropped and counted."""
        from cyclonedds._clayer import ddspy_take

        ret = ddspy_take(self._reader._ref, self._mask, max_samples)
        if isinstance(ret, int):
            raise TransportError(f"take on {self.topic} failed (DDS return code {ret})")
        out = []
        for data, info in ret:
            if not info.valid_data:
                self.invalid += 1
                continue
            out.append(RawSample(data, int(info.source_timestamp), int(info.publication_handle)))
        self.received += len(out)
        return out

    def matched_publishers(self) -> list[Any]:
        """DcpsEndpoint records (topic, type, QoS incl. USER_DATA) of the matched writers."""
        handles = self._reader.get_matched_publications()
        return [d for d in (self._reader.get_matched_publication_data(h) for h in handles)
                if d is not None]


# One Domain object per domain id per process: Cyclone applies a configuration when the domain
# is first created, so a second, different configuration for the same id cannot take effect.
_DOMAINS: dict[int, tuple[Any, str | None]] = {}
_DOMAINS_LOCK = threading.Lock()


def _domain(domain_id: int, config: str | None) -> None:
    from cyclonedds.domain import Domain

    with _DOMAINS_LOCK:
        if domain_id in _DOMAINS:
            if _DOMAINS[domain_id][1] != config:
                raise TransportError(
                    f"DDS domain {domain_id} is already configured differently in this process"
                )
            return
        if config is None:
            _DOMAINS[domain_id] = (None, None)
            return
        try:
            dom = Domain(domain_id, config)
        except Exception as exc:
            raise TransportError(f"cannot create DDS domain {domain_id}: {exc}") from None
        _DOMAINS[domain_id] = (dom, config)


def _delete_entity(entity: Any) -> None:
    ref = getattr(entity, "_ref", None)
    registry = getattr(entity, "_entities", None)
    if ref is None or registry is None or ref not in registry:
        return
    del registry[ref]
    with contextlib.suppress(Exception):  # already gone with its parent
        entity._delete(ref)


class DdsGraph:
    """One DDS participant with raw-payload readers and writers (see module docstring).

    `loopback=True` confines it to 127.0.0.1 (:func:`loopback_config`); otherwise Cyclone's
    configuration comes from ``CYCLONEDDS_URI`` (or its defaults), exactly as for ROS nodes.
    """

    def __init__(self, domain_id: int = 0, *, loopback: bool = False,
                 config: str | None = None, participant_index: int | str = "auto",
                 max_sample_bytes: int | None = None) -> None:
        if not 0 <= int(domain_id) <= MAX_DOMAIN_ID:
            raise TransportError(f"DDS domain id must be in 0..{MAX_DOMAIN_ID}, got {domain_id}")
        try:
            from cyclonedds.core import WaitSet
            from cyclonedds.domain import DomainParticipant
        except ImportError:
            raise TransportError(
                "the live node needs cyclonedds: pip install 'sentinel-slam[live]'"
            ) from None
        if loopback and config is None:
            config = loopback_config(participant_index, max_sample_bytes=max_sample_bytes)
        self.domain_id = int(domain_id)
        _domain(self.domain_id, config)
        try:
            self.participant = DomainParticipant(self.domain_id)
        except Exception as exc:
            raise TransportError(f"cannot join DDS domain {domain_id}: {exc}") from None
        self._topics: dict[str, Any] = {}
        self._events: collections.deque[GraphEvent] = collections.deque(maxlen=1000)
        self._waitset = WaitSet(self.participant)
        self.readers: list[RawReader] = []
        self.writers: list[RawWriter] = []
        self.closed = False

    # ------------------------------------------------------------------ endpoints

    def _topic(self, topic: str, msgtype: str) -> Any:
        from cyclonedds.topic import Topic

        cls = idl.idl_type(msgtype)
        if cls is None:
            raise TransportError(f"no DDS type for {msgtype} (topic {topic})")
        name = idl.dds_topic_name(topic)
        existing = self._topics.get(name)
        if existing is not None:
            if existing.data_type is not cls:
                raise TransportError(f"topic {topic} is already used with another type")
            return existing
        try:
            t = Topic(self.participant, name, cls)
        except Exception as exc:
            raise TransportError(f"cannot create topic {topic} ({msgtype}): {exc}") from None
        self._topics[name] = t
        return t

    def writer(self, topic: str, msgtype: str, qos: QosProfile,
               userdata: bytes | None = None) -> RawWriter:
        w = RawWriter(self, topic, msgtype, qos, userdata)
        self.writers.append(w)
        return w

    def reader(self, topic: str, msgtype: str, qos: QosProfile) -> RawReader:
        r = RawReader(self, topic, msgtype, qos)
        self._waitset.attach(r.condition)
        self.readers.append(r)
        return r

    # ------------------------------------------------------------------ waiting / events

    def wait(self, timeout_s: float) -> bool:
        """Block until some reader has data or `timeout_s` passed; True if data is waiting."""
        from cyclonedds.util import duration

        if not self.readers:
            time.sleep(max(timeout_s, 0.0))
            return False
        n = self._waitset.wait(duration(seconds=max(timeout_s, 0.0)))
        return n > 0

    def _push(self, ev: GraphEvent) -> None:
        self._events.append(GraphEvent(ev.kind, ev.topic, ev.role, ev.count, ev.policy,
                                       time.time_ns()))

    def events(self) -> list[GraphEvent]:
        """Events since the last call, oldest first."""
        out = []
        while True:
            try:
                out.append(self._events.popleft())
            except IndexError:
                return out

    def close(self) -> None:
        """Delete the participant (and with it every endpoint): peers see us leave at once."""
        if self.closed:
            return
        self.closed = True
        # Children first, then the participant: each dds_delete once (cyclonedds' __del__
        # skips entities no longer in its registry).
        entities = [r.condition for r in self.readers]
        entities += [r._reader for r in self.readers] + [w._writer for w in self.writers]
        entities += [self._waitset, *self._topics.values(), self.participant]
        for e in entities:
            _delete_entity(e)
        self.readers.clear()
        self.writers.clear()
        self._topics.clear()

    def __enter__(self) -> DdsGraph:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
