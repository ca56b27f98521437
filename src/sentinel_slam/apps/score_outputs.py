"""The topics `sentinel score` adds to the output bag, written from each verdict through the
messages the live node publishes (:mod:`sentinel_slam.ros.verdict_messages`)."""

from __future__ import annotations

from ..core.grid_map import GridMap
from ..errors import BagError
from ..params import Params
from ..ros.bag import BagReader, BagWriter
from ..ros.beams import BEAMS_TOPIC
from ..ros.messages import MSGTYPES
from ..ros.reflections_topic import REFLECTIONS_TOPIC, reflections_qos
from ..ros.verdict_messages import (
    OUTPUT_TYPES,
    VerdictMessages,
    output_topic,
    output_types,
    reflections_payload,
)
from ..types import Verdict

__all__ = ["BagOutputs"]


class BagOutputs:
    """The added topics of the output bag (or nothing when there is no output bag)."""

    def __init__(self, writer: BagWriter | None, params: Params, bag: BagReader) -> None:
        self.writer = writer
        if writer is None:
            return
        t = params.topics
        existing = bag.topics()
        for topic in (t.scan_adapted, t.r_geo, t.r_cross, t.reliability, BEAMS_TOPIC):
            if topic in existing:
                raise BagError(
                    f"{bag.path} already contains {topic} (a scored bag?): score the original "
                    f"recording, or rename the output topics in the parameter file"
                )
        if existing.get(t.diagnostics, MSGTYPES["diagnostics"]) != MSGTYPES["diagnostics"]:
            raise BagError(
                f"{t.diagnostics} in {bag.path} has type {existing[t.diagnostics]}, "
                f"not {MSGTYPES['diagnostics']}: set topics.diagnostics"
            )
        keys = ["scan_adapted", "r_geo", "r_cross", "reliability", "diagnostics"]
        types = output_types(params)
        # the extra topics the enabled detectors declare (/sentinel/localizability)
        for key in [k for k in types if k not in OUTPUT_TYPES]:
            topic = output_topic(params, key)
            if topic in existing:
                raise BagError(f"{bag.path} already contains {topic} (a scored "
                               f"bag?): score the original recording")
            keys.append(key)
        keys.append("beams")
        if params.session_map.enabled:
            if REFLECTIONS_TOPIC in existing:
                raise BagError(f"{bag.path} already contains {REFLECTIONS_TOPIC} (a scored "
                               f"bag?): score the original recording")
            keys.append("reflections")
        # /diagnostics already in the bag: our statuses join that stream (a separate connection
        # unless the QoS matches), as on a live robot where many nodes publish there.
        self.conns = {
            key: writer.add_topic(output_topic(params, key), types[key],
                                  *((reflections_qos(),) if key == "reflections" else ()))
            for key in keys}
        self.messages = VerdictMessages(params)

    def write_reflections(self, grid: GridMap, bag_ns: int) -> None:
        conn = self.conns.get("reflections") if self.writer is not None else None
        if conn is not None:
            self.writer.write(conn, bag_ns, reflections_payload(grid))  # type: ignore[union-attr]

    def write(self, v: Verdict, bag_ns: int) -> None:
        w = self.writer
        if w is None:
            return
        conns = self.conns
        for key, payload in self.messages.payloads(v):
            w.write(conns[key], bag_ns, payload)

