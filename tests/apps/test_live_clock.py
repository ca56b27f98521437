"""A robot's clock jumping back, with real processes: `sentinel replay --loop` (as `ros2 bag play
-l`) feeds `sentinel live`; at each new lap the stamps jump back by the bag's length.

The node must say so once per jump, keep scoring (the second lap is scored like the first, with
the camera still configured), emit no timeout for the jump itself, and keep a working watchdog.
With use_sim_time and `--clock` the jump is seen on /clock, and the watchdog follows /clock: it
stops with it (as ROS timers on sim time do)."""

from __future__ import annotations

from pathlib import Path

import pytest

from sentinel_slam.params import dump_params, get_profile
from sentinel_slam.transport import qos as Q
from sentinel_slam.transport.dds import DdsGraph

from .live_support import (
    Collector,
    Proc,
    diag_values,
    domain_for,
    processes,
    until,
    write_glass_run,
)

pytestmark = [pytest.mark.dds, pytest.mark.slow]

LAP_S = 2.0
SCANS_PER_LAP = 20  # 10 Hz
# /scan is best effort: on a loaded machine (seen: 17 of 20 at a load of 20 on two cores,
# while the node's first scans ran on the numpy path) a few are lost; a lap is not
MIN_PER_LAP = int(0.75 * SCANS_PER_LAP)


@pytest.fixture(scope="module")
def short_bag(tmp_path_factory: pytest.TempPathFactory):
    return write_glass_run(tmp_path_factory.mktemp("clock") / "lap", duration_s=LAP_S,
                           glass=(10.0, 11.0))  # clean throughout


def _params(tmp_path: Path, sim_time: bool) -> Path:
    # a lap jumps back by ~2 s: the default threshold (3 s, sized for TF post-dating) is
    # lowered below it, as a user replaying short bags in a loop would
    p = get_profile("deployment").with_values({
        "live.time_jump_s": 1.0, "live.use_sim_time": sim_time, "live.status_period_s": 1.0,
        "watchdog.timeout_s": 0.5,
    })
    path = tmp_path / "params.yaml"
    path.write_text(dump_params(p))
    return path


def _collector(domain: int) -> Collector:
    c = Collector(DdsGraph(domain, loopback=True))
    c.add("adapted", "/scan_adapted", "sensor_msgs/msg/LaserScan", Q.SENSOR_DATA)
    c.add("diag", "/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", Q.DEFAULT)
    return c.start()


def _verdicts(c: Collector) -> list[dict[str, str]]:
    return [diag_values(d) for d in c.decoded("diag")
            if d.status[0].name == "sentinel" and diag_values(d).get("gate")]


@pytest.mark.parametrize("sim_time", [False, True], ids=["wall", "sim_time"])
def test_looping_replay_resets_once_per_lap_and_keeps_scoring(short_bag, tmp_path, sim_time):
    domain = domain_for(40 + sim_time)
    c = _collector(domain)
    try:
        with processes() as procs:
            live = Proc(["live", "--loopback", "--domain-id", str(domain), "--params",
                         str(_params(tmp_path, sim_time))], tmp_path / "live.log")
            procs.append(live)
            assert live.wait_for("subscribed to", 60), live.output()
            replay = Proc(["replay", str(short_bag.path), "--loopback", "--domain-id",
                           str(domain), "--loop", "2", "--wait", "20", "--quiet",
                           *(["--clock"] if sim_time else [])], tmp_path / "replay.log")
            procs.append(replay)
            assert replay.wait(60) == 0, replay.output()
            # after the replay: wall time runs on, sim time stopped with /clock
            until(lambda: _verdicts(c)[-1]["kind"] == "watchdog", 3.0)
            verdicts = _verdicts(c)
            assert live.terminate() == 0
            out = live.output()
    finally:
        c.stop()
    jumps = [line for line in out.splitlines() if "clock jump" in line]
    assert len(jumps) == 1, out
    assert ("/clock jumped back" if sim_time else "/scan jumped back") in jumps[0]
    stamps = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for _t, m in
              c.timed("adapted")]
    back = [i for i in range(1, len(stamps)) if stamps[i] < stamps[i - 1]]
    assert len(back) == 1, "the adapted scans follow the input stamps back, once"
    lap1, lap2 = stamps[:back[0]], stamps[back[0]:]
    # best effort on loopback: a scan may be lost, a lap not
    assert len(lap1) >= MIN_PER_LAP
    assert len(lap2) >= MIN_PER_LAP
    assert lap2[0] <= short_bag.scan_stamps[1]  # the second lap starts from the bag's start
    last_scan = max(i for i, v in enumerate(verdicts) if v["kind"] == "scan")
    played, after = verdicts[:last_scan + 1], verdicts[last_scan + 1:]
    # the second lap is scored like the first: cross-modal (camera kept), clean room -> pass
    assert {v["gate"] for v in played} == {"pass"}, played
    assert all(v["r_cross"] not in ("", "nan") for v in played[-5:]), played[-5:]
    # no timeout for the jump itself
    assert not [v for v in played if v["kind"] == "watchdog"]
    if sim_time:
        assert not [v for v in after if v["kind"] == "watchdog"], \
            "on sim time the watchdog stops with /clock"
    else:
        assert [v for v in after if v["kind"] == "watchdog"], \
            "the watchdog, reset at the jump, still fires when the scans stop"
