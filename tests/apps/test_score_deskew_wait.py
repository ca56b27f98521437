"""`sentinel score` with scans that wait for the odometry after their sweep: every scan's
outputs still come at the scan's own bag time, none is lost at the bag's end."""

from __future__ import annotations

from rosbags.highlevel import AnyReader

from sentinel_slam.apps import scoring
from sentinel_slam.params import get_profile
from sentinel_slam.ros import messages as m
from sentinel_slam.ros.stream import Stream
from sentinel_slam.sim import builtin_world, simulate_run, write_bag
from sentinel_slam.types import VerdictKind


def test_waiting_scans_are_written_at_their_own_bag_time(tmp_path, monkeypatch):
    run = simulate_run(builtin_world("arena", "clean").with_duration(3.0).with_sensors(
        depth_enabled=False), trial=0, seed=3)
    bag = write_bag(run, tmp_path / "in")
    streams: list[Stream] = []

    class Recorded(Stream):
        def __init__(self, *a, **k):
            super().__init__(*a, **k)
            streams.append(self)

    monkeypatch.setattr(scoring, "Stream", Recorded)
    got = []
    scoring.score_bag(bag, tmp_path / "out", get_profile("deployment"), on_verdict=got.append,
                      progress=False)
    (stream,) = streams
    # the simulator's odometry (50 Hz TF) comes after each 10 Hz sweep in bag order: the scans
    # waited for it, all but the last got it
    assert stream.held >= len(run.scans) - 2
    assert stream.waited_out <= 1
    scans = [v for v in got if v.kind is VerdictKind.SCAN]
    assert [v.stamp_ns for v in scans] == [s.stamp_ns for s in run.scans]
    with AnyReader([bag]) as r:
        scan_t = [t for c, t, _ in r.messages() if c.topic == "/scan"]
    with AnyReader([tmp_path / "out"], default_typestore=m.TYPESTORE) as r:
        adapted = [(t, r.deserialize(d, c.msgtype)) for c, t, d in r.messages()
                   if c.topic == "/scan_adapted"]
    assert [t for t, _ in adapted] == scan_t
    assert [m.stamp_ns(x.header.stamp) for _, x in adapted] == [s.stamp_ns for s in run.scans]
