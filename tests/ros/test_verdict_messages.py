"""A verdict's output messages (ros.verdict_messages), the ones `sentinel score` writes and the
live node publishes: their order, their bytes against rosbags' serialiser, and the /diagnostics
key-values both carry."""

from __future__ import annotations

import dataclasses

import numpy as np

from sentinel_slam.core.detectors.base import DetectorResult
from sentinel_slam.params import get_profile
from sentinel_slam.ros import messages as m
from sentinel_slam.ros.beams import beams_msg
from sentinel_slam.ros.verdict_messages import (
    OUTPUT_TYPES,
    VerdictMessages,
    diagnostic_values,
    output_topic,
)
from sentinel_slam.types import GateState, Scan, Verdict, VerdictKind

# the paper's contract, then the keys added for the robot (mask, detectors), in this order
CONTRACT = ("r_geo", "r_cross", "r", "validity", "variance", "n_compare", "n_agree", "gate",
            "reason", "n_masked")


def _verdict(kind=VerdictKind.SCAN, detection=None):
    scan = None
    if kind is VerdictKind.SCAN:
        ranges = np.linspace(0.5, 4.0, 8).astype(np.float32)
        ranges[2] = np.inf
        scan = Scan(ranges=ranges, angle_min=-1.0, angle_increment=0.25, range_min=0.1,
                    range_max=10.0, stamp_ns=3_000_000_007, frame="laser", scan_time=0.1)
    return Verdict(
        stamp_ns=3_000_000_007, r_geo=0.7, r_cross=0.1, r=0.514, validity=0.875, variance=0.25,
        n_beams=8 if scan else 0, n_valid=7 if scan else 0, n_compare=12, n_agree=3,
        gate=GateState.DEGRADED if scan else GateState.REJECT,
        reason="" if scan else "timeout", kind=kind,
        adapted=np.full(8, np.inf, np.float32) if scan else None, scan=scan,
        mask=np.zeros(8, bool) if detection else None, detection=detection,
    )


def _kv(payload):
    msg = m.deserialize(payload, OUTPUT_TYPES["diagnostics"])
    (status,) = msg.status
    return msg, status, [(x.key, x.value) for x in status.values]


def test_a_scan_gives_every_output_in_order_with_rosbags_bytes():
    params = get_profile("paper")
    v = _verdict()
    got = list(VerdictMessages(params).payloads(v))
    assert [k for k, _ in got] == ["scan_adapted", "r_geo", "r_cross", "reliability",
                                   "diagnostics", "beams"]
    out = dict(got)
    # the fast encoders against rosbags' generic serialiser (a second code path)
    assert out["scan_adapted"] == m.serialize(m.adapted_scan_msg(v))
    for key, x in (("r_geo", v.r_geo), ("r_cross", v.r_cross), ("reliability", v.r)):
        assert out[key] == m.serialize(m.float32_msg(x))
    assert out["beams"] == m.serialize(beams_msg(v, params))
    msg, status, kv = _kv(out["diagnostics"])
    assert out["diagnostics"] == m.serialize(msg)
    assert status.level == 1
    assert status.name == "sentinel"
    assert status.hardware_id == "laser"
    assert m.stamp_ns(msg.header.stamp) == v.stamp_ns
    assert [k for k, _ in kv] == [*CONTRACT, "kind", "n_beams", "n_valid", "profile"]
    assert dict(kv)["kind"] == "scan"
    assert dict(kv)["n_valid"] == "7"
    assert dict(kv)["profile"] == params.profile_label
    assert float(dict(kv)["r"]) == v.r


def test_a_watchdog_tick_has_scores_and_diagnostics_only():
    v = _verdict(VerdictKind.WATCHDOG)
    got = dict(VerdictMessages(get_profile("paper")).payloads(v))
    assert list(got) == ["r_geo", "r_cross", "reliability", "diagnostics"]
    msg, status, kv = _kv(got["diagnostics"])
    assert status.level == 3
    assert status.message == "timeout: no scan"
    assert dict(kv)["kind"] == "watchdog"
    assert dict(kv)["n_beams"] == "0"
    assert msg.header.frame_id == ""
    assert status.hardware_id == ""
    # the live node names its laser frame: the tick's header and hardware id carry it
    msg, status, _ = _kv(dict(VerdictMessages(get_profile("paper")).payloads(
        v, frame="base_laser"))["diagnostics"])
    assert msg.header.frame_id == "base_laser"
    assert status.hardware_id == "base_laser"


def test_detector_values_then_the_shared_keys_then_the_callers():
    loc = DetectorResult(score=0.5, values={"degenerate_dir_deg": 90.0})
    v = _verdict(detection={"localizability": loc})
    params = get_profile("paper").with_values({"detection.localizability.enabled": True})
    got = list(VerdictMessages(params, beams=False).payloads(
        v, extra=(("scans_received", "4"),)))
    keys = [k for k, _ in got]
    assert keys == ["scan_adapted", "r_geo", "r_cross", "reliability", "diagnostics",
                    "localizability"]
    assert dict(got)["localizability"] == m.serialize(m.float32_msg(0.5))
    _, _, kv = _kv(dict(got)["diagnostics"])
    assert [k for k, _ in kv] == [*CONTRACT, "localizability", "degenerate_dir_deg", "kind",
                                  "n_beams", "n_valid", "profile", "scans_received"]
    assert kv[len(CONTRACT):len(CONTRACT) + 2] == [("localizability", "0.5"),
                                                   ("degenerate_dir_deg", "90.0")]
    assert diagnostic_values(v, "p") == [("kind", "scan"), ("n_beams", "8"), ("n_valid", "7"),
                                         ("profile", "p")]


def test_a_callable_extra_runs_once_the_adapted_scan_was_taken():
    taken = []

    def extra():
        return [("adapted_taken", str(taken == ["scan_adapted"]))]

    for key, payload in VerdictMessages(get_profile("paper")).payloads(_verdict(), extra=extra):
        taken.append(key)
        if key == "diagnostics":
            assert dict(_kv(payload)[2])["adapted_taken"] == "True"
    assert taken[-1] == "beams"


def test_outputs_are_on_distinct_topics_that_follow_the_parameters():
    params = get_profile("paper").with_values({"topics.scan_adapted": "/base_scan_gated"})
    topics = {key: output_topic(params, key) for key in OUTPUT_TYPES}
    assert topics["scan_adapted"] == "/base_scan_gated"
    assert topics["beams"] == "/sentinel/beams"
    assert topics["reflections"] == "/sentinel/reflections"
    assert len(set(topics.values())) == len(topics)


def test_the_diagnostics_payload_is_rosbags_bytes_of_the_diagnostics_message():
    """The direct encoder (no message objects) against rosbags' serialiser of the message
    object :meth:`VerdictMessages.diagnostics` builds: scans and ticks, with and without the
    caller's frame, strings of every length modulo 4 and beyond ASCII."""
    loc = DetectorResult(score=0.25, values={"degenerate_dir_deg": 12.5})
    params = get_profile("paper").with_values({"detection.localizability.enabled": True})
    vm = VerdictMessages(params)
    cases = [_verdict(), _verdict(VerdictKind.WATCHDOG),
             _verdict(detection={"localizability": loc})]
    for reason in ("a", "ab", "abc", "abcd", "bad ranges; stale cross",
                   "glace \u00e0 \u00e9t\u00e9"):
        v = _verdict()
        cases.append(dataclasses.replace(v, reason=reason))
    for v in cases:
        for frame in ("", "l", "base_laser"):
            for extra in ((), (("scans_received", "4"),), (("k" * 5, "v" * 7), ("x", ""))):
                got = vm.diagnostics_payload(v, frame, extra)
                assert got == m.serialize(vm.diagnostics(v, frame, extra))
                assert got == dict(vm.payloads(v, frame=frame, extra=extra))["diagnostics"]
