"""A verdict's output messages, the same for the output bag (`sentinel score`) and the live node.

One verdict gives, in this order:

- ``scan_adapted``: /scan_adapted (LaserScan), for a scan verdict that lets ranges out;
- ``r_geo``, ``r_cross``, ``reliability``: /sentinel/r_geo, /sentinel/r_cross,
  /sentinel/reliability (Float32);
- ``diagnostics``: /diagnostics, one status ``sentinel`` stamped with the scan's stamp, level OK
  / WARN / ERROR / STALE for PASS / DEGRADED / REJECT / timeout, key-values
  (:func:`diagnostic_values`): ``r_geo r_cross r validity variance n_compare n_agree gate
  reason n_masked``, each enabled detector's score under its name and its columns, then
  ``kind`` (scan or watchdog), ``n_beams``, ``n_valid`` and ``profile``; a caller may add
  key-values of its own after them (the live node its drop accounting and latencies);
- the extra topics the enabled detectors declare (``outputs``; e.g. ``localizability``:
  /sentinel/localizability, Float32), for each scan the detector scored;
- ``beams``: /sentinel/beams (LaserScan, per-beam reliability as intensities), for a scan
  verdict, when the caller publishes beams.

The session map's /sentinel/reflections grid follows a scan's outputs when it changed
(:func:`reflections_payload`). Payloads are CDR bytes, little endian, not padded (a bag stores
them as they are; a DDS writer pads them to a multiple of 4). The keys name the outputs in
``params.topics`` or the parameter a detector's output names (:func:`output_topic`), in the
order a bag writer adds their topics (:func:`output_types`).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from typing import Any

from ..core.detectors import detector_outputs
from ..core.grid_map import GridMap
from ..params import Params
from ..types import Verdict
from .beams import BEAMS_TOPIC, beams_msg
from .cdr_out import diagnostics_cdr, serialize_fast
from .maps import OCCUPANCY_GRID
from .messages import MSGTYPES, adapted_scan_msg, diagnostic_fields, diagnostics_msg, float32_cdr
from .reflections_topic import REFLECTIONS_TOPIC, reflections_msg

__all__ = [
    "OUTPUT_TYPES",
    "VerdictMessages",
    "diagnostic_values",
    "output_topic",
    "output_types",
    "reflections_payload",
]

# Output key -> message type, in the order the topics are created; the detectors' declared
# outputs come after diagnostics (:func:`output_types`).
OUTPUT_TYPES: dict[str, str] = {
    "scan_adapted": MSGTYPES["scan"],
    "r_geo": MSGTYPES["float32"],
    "r_cross": MSGTYPES["float32"],
    "reliability": MSGTYPES["float32"],
    "diagnostics": MSGTYPES["diagnostics"],
    "beams": MSGTYPES["scan"],
    "reflections": OCCUPANCY_GRID,
}
_BEFORE_DETECTORS = ("scan_adapted", "r_geo", "r_cross", "reliability", "diagnostics")


def output_types(params: Params) -> dict[str, str]:
    """:data:`OUTPUT_TYPES` with the outputs the enabled detectors of `params` declare
    (std_msgs/Float32 each) after diagnostics: every output a verdict may have, in order."""
    head = {k: OUTPUT_TYPES[k] for k in _BEFORE_DETECTORS}
    tail = {k: t for k, t in OUTPUT_TYPES.items() if k not in head}
    return {**head, **{o.key: MSGTYPES["float32"] for _, o in detector_outputs(params)},
            **tail}
# outputs whose names are fixed rather than parameters
_FIXED_TOPICS = {"beams": BEAMS_TOPIC, "reflections": REFLECTIONS_TOPIC}

DiagnosticValues = Sequence[tuple[str, str]]


def diagnostic_values(v: Verdict, profile: str) -> list[tuple[str, str]]:
    """The key-values every /diagnostics status of a verdict carries after those of
    :func:`~.messages.diagnostics_msg` (the scores, counts, gate, reason and detectors): what
    the verdict is, its beam counts (the CSV's), and the parameter profile."""
    return [("kind", v.kind.value), ("n_beams", str(v.n_beams)), ("n_valid", str(v.n_valid)),
            ("profile", profile)]


def output_topic(params: Params, key: str) -> str:
    """The topic of output `key` (see :func:`output_types`)."""
    fixed = _FIXED_TOPICS.get(key)
    if fixed is not None:
        return fixed
    for _, o in detector_outputs(params):
        if o.key == key:
            return o.topic(params)
    return str(getattr(params.topics, key))


def reflections_payload(grid: GridMap) -> bytes:
    """CDR bytes of the /sentinel/reflections grid."""
    return serialize_fast(reflections_msg(grid))


class VerdictMessages:
    """Turns verdicts into ``(key, payload)`` pairs (see the module docstring).

    `beams` False leaves /sentinel/beams out (the live node publishes it only when a per-beam
    detector runs). `extra` of :meth:`payloads` appends the caller's own key-values to the
    diagnostics status, after the shared ones.
    """

    def __init__(self, params: Params, *, beams: bool = True) -> None:
        self.params = params
        self.beams = beams
        self.profile = params.profile_label
        self.detector_outputs = detector_outputs(params)

    def diagnostics(self, v: Verdict, frame: str = "", extra: DiagnosticValues = ()) -> Any:
        """The /diagnostics message of `v`. `frame` (the laser frame, when the caller knows
        it) is the status' hardware id and names the header frame of a verdict without a scan
        (a watchdog tick); without it both are the scan's frame."""
        msg = diagnostics_msg(v, hardware_id=frame,
                              extra=[*diagnostic_values(v, self.profile), *extra])
        if frame and v.scan is None:
            msg.header.frame_id = frame
        return msg

    def diagnostics_payload(self, v: Verdict, frame: str = "", extra: DiagnosticValues = ()
                            ) -> bytes:
        """The CDR bytes of :meth:`diagnostics` (the same), encoded from its fields."""
        level, name, message, hardware_id, values = diagnostic_fields(
            v, hardware_id=frame, extra=[*diagnostic_values(v, self.profile), *extra])
        header_frame = frame if frame and v.scan is None else (
            v.scan.frame if v.scan is not None else "")
        return diagnostics_cdr(v.stamp_ns, header_frame, level, name, message, hardware_id,
                               values)

    def payloads(
        self,
        v: Verdict,
        *,
        frame: str = "",
        extra: DiagnosticValues | Callable[[], DiagnosticValues] = (),
    ) -> Iterator[tuple[str, bytes]]:
        """The outputs of `v` in publication order. A callable `extra` is called once the
        /scan_adapted payload has been taken, so a latency it measures covers that message."""
        adapted = adapted_scan_msg(v)
        if adapted is not None:
            yield "scan_adapted", serialize_fast(adapted)
        values = extra() if callable(extra) else extra
        yield "r_geo", float32_cdr(v.r_geo)
        yield "r_cross", float32_cdr(v.r_cross)
        yield "reliability", float32_cdr(v.r)
        yield "diagnostics", self.diagnostics_payload(v, frame, values)
        for name, out in self.detector_outputs:
            res = v.detection.get(name) if v.detection else None
            if res is not None:
                yield out.key, float32_cdr(out.value(res))
        if self.beams:
            beams = beams_msg(v, self.params)
            if beams is not None:
                yield "beams", serialize_fast(beams)
