"""`sentinel live` on Cyclone DDS: :class:`~.live.NodeCore` behind ROS 2-compatible endpoints.

Readers and writers with ROS 2's names and QoS (:mod:`.live_endpoints`), one wait loop, graph
events, signals, the periodic status line. Samples taken in one wake-up are fed in the order
their writers published them (DDS source timestamps), which for a replayed bag is the bag's
order.
"""

from __future__ import annotations

import gc
import signal
import threading
import time
from collections.abc import Callable
from typing import Any

from ..errors import TransportError
from ..params import Params
from ..ros.verdict_messages import output_topic
from .live import NodeCore, log_stderr
from .live_endpoints import (
    INPUTS,
    input_qos,
    node_outputs,
    output_qos,
    outputs_for,
    resolve_domain_id,
    subscribed_inputs,
)

__all__ = ["LiveNode"]

# Full cyclic-GC passes are scheduled by the node loop (LiveNode.run): this gen2 threshold
# never triggers one on its own; one pass every _FULL_GC_PERIOD_S keeps reference cycles
# collected, the first after _WARMUP_FULL_GC_S of running.
_NO_AUTO_FULL_GC = 1_000_000_000
_FULL_GC_PERIOD_S = 5.0
_WARMUP_FULL_GC_S = 3.0



class LiveNode:
    """`sentinel live` on Cyclone DDS: NodeCore behind ROS 2-compatible endpoints."""

    def __init__(
        self,
        params: Params,
        *,
        domain_id: int | None = None,
        loopback: bool = False,
        participant_index: int | str = "auto",
        log: Callable[[str], None] = log_stderr,
        ref_map: Any = None,
        map_topic: str | None = None,
    ) -> None:
        from ..transport.dds import DdsGraph

        self.params = params
        self.log = log
        self.domain_id = resolve_domain_id(domain_id, params)
        # On loopback Cyclone itself discards samples over the bound (never reassembled here);
        # otherwise NodeCore drops them before decoding.
        self.graph = DdsGraph(self.domain_id, loopback=loopback,
                              participant_index=participant_index,
                              max_sample_bytes=params.live.max_message_bytes)
        self.writers = {}
        try:
            for key, msgtype in outputs_for(params).items():
                self.writers[key] = self.graph.writer(output_topic(params, key), msgtype,
                                                      output_qos(key))
            self.core = NodeCore(params, self._publish, log=log, ref_map=ref_map,
                                 map_topic=map_topic)
            # then those that exist by what the core runs (/sentinel/beams, reflections)
            for key, (topic, msgtype) in node_outputs(self.core).items():
                if key not in self.writers:
                    self.writers[key] = self.graph.writer(topic, msgtype, output_qos(key))
            self.readers = {}
            for key in subscribed_inputs(self.core):
                self.readers[key] = self.graph.reader(self.core.topics[key], INPUTS[key],
                                                      input_qos(key))
        except Exception:
            self.graph.close()
            raise
        self._by_topic = {self.core.topics[k]: k for k in self.readers}
        self._write_failures = 0
        self.stop_event = threading.Event()

    def _publish(self, key: str, payload: bytes | memoryview) -> None:
        w = self.writers[key]
        if not w.write(payload) and w.failed in (1, 10, 100, 1000):
            self.log(f"{w.last_error} ({w.failed} so far)")

    def _drain_events(self) -> None:
        for ev in self.graph.events():
            key = self._by_topic.get(ev.topic)
            if ev.role == "reader" and key is not None and ev.kind in ("matched", "unmatched"):
                self.core.on_publishers(key, ev.count)
                self.log(ev.describe())
            elif ev.kind == "incompatible_qos":
                self.core.on_problem(f"qos {ev.role} {ev.topic}", ev.describe())
            elif ev.kind == "sample_lost":
                self.core.on_problem(f"lost {ev.topic}", ev.describe())
            elif ev.kind in ("matched", "unmatched"):
                self.log(ev.describe())

    def step(self, timeout_s: float = 0.05) -> int:
        """One wake-up: wait, take everything, feed it in publication order, tick."""
        self.graph.wait(timeout_s)
        batch = []
        for key, reader in self.readers.items():
            for s in reader.take():
                batch.append((s.source_ns, key, s.data))
        if len(batch) > 1:
            batch.sort(key=lambda x: x[0])
        for src, key, data in batch:
            self.core.handle(key, data, src)
        self._drain_events()
        self.core.tick()
        return len(batch)

    def run(self, duration_s: float | None = None) -> int:
        """Run until SIGINT/SIGTERM/SIGHUP, `stop_event`, or `duration_s`; the exit code."""
        handlers = {}
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
                handlers[sig] = signal.signal(sig, lambda *_: self.stop_event.set())
        p = self.params
        topics = ", ".join(self.core.topics[k] for k in self.readers)
        self.log(f"domain {self.domain_id}, profile '{p.profile_label}', subscribed to {topics}"
                 f"{'' if self.core.use_camera else ' (LiDAR-only)'}")
        period = p.live.status_period_s
        # Everything allocated so far (modules, typestore, endpoints) lives for the whole run:
        # keep it out of the cyclic collector's full passes, which would stall a scan.
        gc.collect()
        gc.freeze()
        # Automatic full (gen2) passes fire whenever the allocator counts say so, which can be
        # in the middle of a depth frame just ahead of a scan (20-35 ms measured, bench_live).
        # Young generations stay automatic (sub-ms); full passes run here, just after a
        # scan's outputs are written, when the next scan is a whole scan period away.
        thresholds = gc.get_threshold()
        gc.set_threshold(thresholds[0], thresholds[1], _NO_AUTO_FULL_GC)
        next_full_gc = time.monotonic() + _WARMUP_FULL_GC_S
        refreeze = True
        start = time.monotonic()
        next_status = start + period
        window = self.core.window_snapshot()
        try:
            while not self.stop_event.is_set():
                now = time.monotonic()
                if duration_s is not None and now - start >= duration_s:
                    break
                scans = self.core.stats.received["scan"]
                self.step(0.05)
                now = time.monotonic()
                scanned = self.core.stats.received["scan"] != scans
                if now >= next_full_gc and (scanned or now >= next_full_gc + _FULL_GC_PERIOD_S):
                    # (without scans, e.g. no driver yet, a pass is due anyway a period later)
                    gc.collect()
                    if refreeze:
                        # what survived the first scans (lazily built codecs, engine state)
                        # is as long-lived as the start-up objects: freeze it too
                        gc.freeze()
                        refreeze = False
                    now = time.monotonic()
                    next_full_gc = now + _FULL_GC_PERIOD_S
                if now >= next_status:
                    self.log(self.core.status_line(window, period))
                    window = self.core.window_snapshot()
                    next_status = now + period
        except TransportError as exc:
            self.log(f"transport failure: {exc}")
            return 1
        finally:
            gc.set_threshold(*thresholds)
            for sig, h in handlers.items():
                signal.signal(sig, h)
            self.log("stopping: " + self.core.status_line())
            self.graph.close()
        return 0

    def close(self) -> None:
        self.graph.close()
