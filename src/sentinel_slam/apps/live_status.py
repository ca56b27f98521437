"""What the online node tells about itself: its counters, the state of its links and the
periodic status line.

- :class:`NodeStats`: received, dropped and published counts, gate states, processing times.
- :class:`LinkHealth`: matched publishers per input and transport problems (incompatible QoS,
  lost samples, no publisher on the scan topic after ``live.no_publisher_after_s``), each said
  once on stderr and as a ``sentinel/transport`` status on /diagnostics; before the first scan,
  a STALE ``sentinel`` status once a second ("no publisher on /scan").
- :func:`status_line`: rates, gate shares, the last R, processing time, mask and map state,
  and since the start the causes of REJECT / DEGRADED and what the detectors found.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..params import running_maskers
from ..ros import messages as M
from ..transport.dds_codec import encode
from ..types import GateState
from .findings import cause_lines, short_status
from .live_endpoints import INPUTS, OUTPUTS

__all__ = ["LinkHealth", "NodeStats", "status_line", "window_snapshot"]

_IDLE_PERIOD_NS = 1_000_000_000  # the "no scan yet" status, once a second


@dataclass
class NodeStats:
    """Counters of one node run (what the status line and the final summary report)."""

    received: dict[str, int] = field(default_factory=lambda: dict.fromkeys(INPUTS, 0))
    malformed: dict[str, int] = field(default_factory=lambda: dict.fromkeys(INPUTS, 0))
    # Dropped inputs per kind (malformed CDR, oversized, too many beams, ...), all topics.
    dropped: dict[str, int] = field(default_factory=dict)
    published: dict[str, int] = field(default_factory=lambda: dict.fromkeys(OUTPUTS, 0))
    verdicts: int = 0
    timeouts: int = 0
    clock_jumps: int = 0
    gate: dict[str, int] = field(default_factory=lambda: {s.value: 0 for s in GateState})
    proc_ns: deque[int] = field(default_factory=lambda: deque(maxlen=2000))
    # how long scored scans waited for the odometry after their sweep (deskew.max_wait_s)
    wait_ns: deque[int] = field(default_factory=lambda: deque(maxlen=2000))

    def proc_percentiles_ms(self) -> tuple[float, float]:
        return _percentiles_ms(self.proc_ns)

    def wait_percentiles_ms(self) -> tuple[float, float]:
        return _percentiles_ms(self.wait_ns)


def _percentiles_ms(ns: deque[int]) -> tuple[float, float]:
    if not ns:
        return math.nan, math.nan
    a = np.fromiter(ns, dtype=np.float64) * 1e-6
    return float(np.percentile(a, 50)), float(np.percentile(a, 99))


class LinkHealth:
    """The links of a node `core` (a :class:`~.live.NodeCore`: its topics, parameters, clocks,
    log and publish sink), from `started_ns` on its monotonic clock (see the module
    docstring)."""

    def __init__(self, core: Any, started_ns: int) -> None:
        self.core = core
        self.publishers: dict[str, int] = dict.fromkeys(INPUTS, 0)
        self.problems: dict[str, str] = {}
        self._no_publisher_since_ns: int | None = started_ns
        self._no_publisher_warned = False
        self._idle_due_ns = started_ns

    def on_publishers(self, key: str, count: int) -> None:
        """The number of matched publishers of input `key` changed."""
        before = self.publishers.get(key, 0)
        self.publishers[key] = count
        if key == "scan":
            if count == 0 and before > 0:
                self._no_publisher_since_ns = self.core.mono_ns()
                self._no_publisher_warned = False
            elif count > 0:
                self._no_publisher_since_ns = None

    def on_problem(self, key: str, text: str) -> None:
        """A transport problem (incompatible QoS, lost samples): stderr and /diagnostics."""
        if self.problems.get(key) == text:
            return
        self.problems[key] = text
        self.core.log(text)
        self._publish_transport(text, level=1)

    def clear_problem(self, key: str) -> None:
        self.problems.pop(key, None)

    def idle(self, now_ns: int) -> None:
        """Before the first scan: the STALE "no publisher" / "no scan yet" status when due."""
        if now_ns < self._idle_due_ns:
            return
        self._idle_due_ns = now_ns + _IDLE_PERIOD_NS
        core = self.core
        n = self.publishers.get("scan", 0)
        topic = core.topics["scan"]
        message = (f"no publisher on {topic}" if n == 0 else
                   f"waiting for the first scan on {topic} ({n} publisher{'s' * (n != 1)})")
        self._publish(3, "sentinel", message, [
            ("gate", ""), ("reason", "no publisher" if n == 0 else "no scan yet"),
            ("publishers", str(n)), ("profile", core.profile),
        ])

    def check(self, now_ns: int) -> None:
        """Warn once when the scan topic has had no publisher for too long."""
        since = self._no_publisher_since_ns
        if since is None or self._no_publisher_warned:
            return
        waited = (now_ns - since) * 1e-9
        if waited >= self.core.params.live.no_publisher_after_s:
            self._no_publisher_warned = True
            text = f"no publisher on {self.core.topics['scan']} after {waited:.0f} s"
            self.core.log(text)
            self.problems["no_publisher"] = text
            self._publish_transport(text, level=2)

    def _publish_transport(self, text: str, level: int) -> None:
        topics = self.core.topics
        self._publish(level, "sentinel/transport", text, [
            (f"publishers {topics[k]}", str(n)) for k, n in self.publishers.items()
        ])

    def _publish(self, level: int, name: str, message: str, values: list[tuple[str, str]]
                 ) -> None:
        """A status that belongs to no scan, stamped with the wall clock."""
        core = self.core
        T = M.TYPESTORE.types
        kv = T["diagnostic_msgs/msg/KeyValue"]
        frame = core.laser_frame
        status = T["diagnostic_msgs/msg/DiagnosticStatus"](
            level=level, name=name, message=message, hardware_id=frame,
            values=[kv(key=k, value=v) for k, v in values],
        )
        header = T["std_msgs/msg/Header"](stamp=M.ns_to_time(core.wall_ns()), frame_id=frame)
        diag = T[OUTPUTS["diagnostics"]](header=header, status=[status])
        core.publish("diagnostics", encode(diag, OUTPUTS["diagnostics"]))
        core.stats.published["diagnostics"] += 1


def window_snapshot(stats: NodeStats) -> dict[str, int]:
    """The counters a later :func:`status_line` takes its rates and shares against."""
    snap = {"scan": stats.received["scan"], "depth": stats.received["depth"]}
    snap.update({"gate_" + g: n for g, n in stats.gate.items()})
    return snap


def status_line(core: Any, window: dict[str, int] | None = None, period_s: float = 0.0) -> str:
    """One line about node `core`: input rates and gate shares over the window (since
    `window`, `period_s` ago), last R, processing time, and the rest (module docstring)."""
    st = core.stats
    rate = ""
    if window is not None and period_s > 0:
        rate = (f"{(st.received['scan'] - window.get('scan', 0)) / period_s:.1f} scans/s, "
                f"{(st.received['depth'] - window.get('depth', 0)) / period_s:.1f} depth/s | ")
    gates = {g: st.gate[g] - (window or {}).get("gate_" + g, 0) for g in st.gate}
    total = sum(gates.values())
    share = " ".join(f"{g} {100 * n / total:.0f}%" for g, n in gates.items()) if total \
        else "no verdicts"
    v = core.last_verdict
    last = (f"last R {v.r:.3f} {v.gate.value}{' (timeout)' if v.is_timeout else ''}"
            if v is not None else "no scan yet")
    p50, p99 = st.proc_percentiles_ms()
    proc = f" | proc p50 {p50:.2f} ms p99 {p99:.2f} ms" if st.proc_ns else ""
    if any(st.wait_ns):
        w50, w99 = st.wait_percentiles_ms()
        proc += f", odometry wait p50 {w50:.1f} ms p99 {w99:.1f} ms"
    health = core.health
    pubs = f" | publishers {core.topics['scan']}: {health.publishers.get('scan', 0)}"
    probs = f" | {'; '.join(health.problems.values())}" if health.problems else ""
    dropped = (" | dropped " + ", ".join(f"{n} {k}" for k, n in sorted(st.dropped.items()))
               if st.dropped else "")
    mode = "cross-modal" if core.extrinsic is not None and core.use_camera else "lidar-only"
    params, aware = core.params, core.aware
    mask = ""
    if core.publishes_beams:
        valid, masked = core.beams_valid, core.beams_masked
        share_m = (100.0 * masked / valid) if valid else 0.0
        # outside gate.mode mask the masked beams are flags (/sentinel/beams, the
        # diagnostics): say so, a user reading "mask" would think they were dropped
        kept = ("" if params.gate.mode == "mask" or not masked else
                ", flags only: /scan_adapted keeps them")
        by = running_maskers(params, aware is not None)
        mask = (f" | mask {masked} of {valid} valid beams "
                f"({share_m:.2f}%{kept})" + (f" by {', '.join(by)}" if by else ""))
    if aware is not None:
        mask += f", {aware.counts.scans_without_pose} scans without a map pose"
        if core.maps is not None:
            g, topic = aware.grid, core.topics["map"]
            mask += (f", {aware.counts.scans_without_map} scans before a map on "
                     f"{topic}" if g is None else
                     f", map {g.width}x{g.height} from {topic} "
                     f"({st.received['map']} received)")
    # each detector's own part (a declared status_text of its last result: localizability's)
    loc = "".join(f" | {text(core.last_results[n])}"
                  for n, text in core.status_texts.items() if n in core.last_results)
    found = core.findings.result()
    why = "; ".join(cause_lines(found)[:2])  # reject and degraded by cause, since start
    seen = short_status(found)
    tail = (f" | since start: {why}" if why else "") + (f" | {seen}" if seen else "")
    return (f"{rate}{share} | {last}{loc}{proc}{pubs} | profile {core.profile}, {mode}"
            f"{mask}{tail}{probs}{dropped}")
