"""The node on real ROS 2: rclpy 7 (Jazzy, from PyPI) on rmw_fastrtps_cpp, with real rclpy
publishers and subscribers around it (`rclpy_peer.py`, a subprocess standing in for the robot's
drivers, slam_toolbox and a diagnostics aggregator).

- `sentinel live --rclpy --map /map`: /scan best effort, 848x480 depth with CameraInfo,
  /tf_static and /tf, the map latched before the node starts; the node's outputs read back; a
  reader whose QoS no volatile writer serves, reported by the node.
- The node as `ros2 run sentinel_slam_ros sentinel` starts it (the colcon package's console
  entry, parameters as --ros-args), on a reliable /scan, LiDAR-only and without detectors: it
  needs no tf2_msgs then, and runs without it.
- Without tf2_msgs where it is needed: one line naming the package, exit 2.
- Across middlewares: the same rclpy peer on Fast DDS and `sentinel live` on Cyclone DDS.
- A robot's clock: a looping replay with /clock into the node on rclpy with use_sim_time.

tf2_msgs is not on PyPI: it is built with PyPI's rosidl tools (`ros2_msgs.py` beside this
file); these tests skip, saying why, where rclpy or that toolchain is missing.
"""

from __future__ import annotations

import json
import math
import os
import re
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from .live_support import domain_for
from .ros2_msgs import MissingToolchain, build_tf2_msgs, rclpy_problem, ros_python_env

pytestmark = [pytest.mark.slow, pytest.mark.dds]

HERE = Path(__file__).resolve().parent
ROS2 = HERE.parents[1] / "ros2"
SCANS = 30
# The node reads /scan best effort (it matches best-effort and reliable drivers alike), so a
# scan may be lost when the machine is loaded (seen: 34 of 40 at 20 Hz with a load of 11 on two
# cores); the path is what is tested here, the loss is bounded, not forbidden.
MIN_BACK = int(0.8 * SCANS)
_TIMEOUT_S = 90


@pytest.fixture(scope="module")
def tf2_install() -> Path:
    why = rclpy_problem()
    if why:
        pytest.skip(why)
    try:
        return build_tf2_msgs()
    except MissingToolchain as exc:
        pytest.skip(f"tf2_msgs cannot be built here: {exc}")


def _peer(tmp: Path, env: dict[str, str], **cfg) -> tuple[subprocess.Popen, Path]:
    out = tmp / "peer.json"
    cfg = {"scans": SCANS, "scan_qos": "best_effort", "out": str(out), **cfg}
    (tmp / "peer_cfg.json").write_text(json.dumps(cfg))
    proc = subprocess.Popen([sys.executable, str(HERE / "rclpy_peer.py"),
                             str(tmp / "peer_cfg.json")], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    return proc, out


def _run(tmp: Path, node_cmd: list[str], node_env: dict[str, str], peer_env: dict[str, str],
         **cfg) -> tuple[dict, str]:
    """Start the peer (its latched topics first), then the node; the peer's record and the
    node's log once the peer is done."""
    peer, out = _peer(tmp, peer_env, **cfg)
    log = tmp / "node.log"
    with open(log, "w") as fh:
        node = subprocess.Popen(node_cmd, env=node_env, stdout=fh, stderr=subprocess.STDOUT)
        try:
            deadline = time.monotonic() + _TIMEOUT_S
            while peer.poll() is None and node.poll() is None and time.monotonic() < deadline:
                time.sleep(0.1)
            if peer.poll() is None:
                peer.kill()
            peer_out = peer.communicate(timeout=20)[0]
            assert peer.returncode == 0, peer_out + log.read_text()
        finally:
            if node.poll() is None:
                node.terminate()
            rc = node.wait(20)
    text = log.read_text()
    assert rc == 0, f"exit code {rc}\n{text}"
    return json.loads(out.read_text()), text


def _fastdds_profile(tmp: Path) -> dict[str, str]:
    """The loopback profile `sentinel live --write-fastdds-profile` writes, under the variable
    names of Fast DDS 2 (Jazzy: FASTRTPS_...) and 3 (Kilted: FASTDDS_...)."""
    from sentinel_slam.transport.dds_config import write_fastdds_profile

    path = str(write_fastdds_profile(tmp / "fastdds.xml"))
    return {"FASTRTPS_DEFAULT_PROFILES_FILE": path, "FASTDDS_DEFAULT_PROFILES_FILE": path}


def _verdicts(res: dict) -> list[dict[str, str]]:
    return [s["values"] for d in res["diag"] for s in d
            if s["name"] == "sentinel" and s["values"].get("kind") == "scan"]


def _check_scored(res: dict, cross_modal: bool) -> None:
    sent = set(res["sent"])
    adapted = set(res["adapted"])
    assert adapted <= sent, "every /scan_adapted carries the stamp of a scan sent"
    assert len(adapted) >= MIN_BACK, f"{len(adapted)} of {SCANS} scans came back"
    for key in ("r", "r_geo", "r_cross"):
        assert len(res[key]) >= len(adapted), key
    verdicts = _verdicts(res)
    assert len(verdicts) >= len(adapted)
    assert min(float(v["r_geo"]) for v in verdicts) > 0.9  # the round room, all on the wall
    r_cross = [float(v["r_cross"]) for v in verdicts[-10:]]
    if cross_modal:  # the 848x480 depth agrees with the scan once the camera is configured
        why = [(v["r_cross"], v.get("reason", "")) for v in verdicts[-10:]]
        assert all(math.isfinite(x) and x > 0.9 for x in r_cross), why
    assert {v["gate"] for v in verdicts[-10:]} == {"pass"}


def _qos(res: dict, topic: str) -> list[tuple[str, str]]:
    return [(s["reliability"], s["durability"]) for s in res["subscriptions"][topic]]


def test_rclpy_node_end_to_end_with_depth_tf_and_a_latched_map(tf2_install, tmp_path):
    domain = domain_for(60)
    env = ros_python_env(tf2_install, domain)
    cmd = [sys.executable, "-m", "sentinel_slam", "live", "--rclpy", "--map", "/map"]
    res, log = _run(tmp_path, cmd, env, env, map=True, incompatible=True, await_cross=True)
    assert res["rmw"] == "rmw_fastrtps_cpp"
    _check_scored(res, cross_modal=True)
    assert len(res["beams"]) >= len(res["adapted"])  # the map detector's per-beam masks
    # the node's subscriptions as the graph reports them
    assert _qos(res, "/map") == [("reliable", "transient_local")]  # as map_server publishes
    assert _qos(res, "/tf_static") == [("reliable", "transient_local")]
    assert _qos(res, "/scan") == [("best_effort", "volatile")]  # matches either driver
    assert len(_qos(res, "/tf")) == 1  # the map pose needs /tf
    assert "in use" in log  # the latched map reached a node started after it was sent
    assert "incompatible QoS on /scan_adapted" in log
    assert res["latched_adapted"] == []
    transport = [s for d in res["warm_diag"] + res["diag"] for s in d
                 if s["name"] == "sentinel/transport"]
    assert any("incompatible QoS on /scan_adapted" in s["message"] for s in transport)


def test_node_as_ros2_run_starts_it_reliable_lidar_only_without_tf2_msgs(tf2_install, tmp_path):
    """What `ros2 run sentinel_slam_ros sentinel --ros-args -p ...` executes: the console entry
    `sentinel = sentinel_slam_ros.node:main` of the colcon package, argv as ros2 run passes it.
    No camera and no detector that needs a pose: no transform is read, so the node needs no
    tf2_msgs."""
    domain = domain_for(61)
    node_env = ros_python_env(None, domain)  # no tf2_msgs on the path
    node_env["PYTHONPATH"] = str(ROS2)
    entry = ("import sys; from sentinel_slam_ros.node import main; "
             "sys.argv[0] = 'sentinel'; sys.exit(main())")
    # the map-less detectors (on in the default profile) read the odom pose from /tf
    overrides = ["topics.depth:=''", "cross_modal.enabled:=false",
                 *(f"detection.{k}.enabled:=false" for k in ("evidence", "mirror", "flicker"))]
    cmd = [sys.executable, "-c", entry, "--ros-args",
           *(a for o in overrides for a in ("-p", o))]
    res, log = _run(tmp_path, cmd, node_env, ros_python_env(tf2_install, domain),
                    scan_qos="reliable", depth=False)
    _check_scored(res, cross_modal=False)
    assert res["subscriptions"]["/tf_static"] == []
    assert res["subscriptions"]["/tf"] == []
    assert _qos(res, "/scan") == [("best_effort", "volatile")]  # a reliable driver matches it
    assert "tf2_msgs" not in log


def test_a_callback_that_finds_the_context_shut_down_ends_the_node_with_exit_0(tmp_path):
    """rclpy shuts its context down on SIGTERM; a callback the executor had already taken
    (the node's graph poll) then finds it invalid and raises rclpy's RCLError. That is the
    node stopping, not a crash: exit 0, no traceback (seen on Kilted in CI)."""
    why = rclpy_problem()
    if why:
        pytest.skip(why)
    code = textwrap.dedent("""
        import sys
        import rclpy
        from sentinel_slam.apps import rclpy_node
        from sentinel_slam.params import get_profile

        def tick(self):  # SIGTERM lands between the executor taking the timer and running it
            rclpy.shutdown()
            self.node.count_publishers("/scan")

        rclpy_node.SentinelRclpyNode._tick = tick
        p = get_profile("deployment").with_values({
            "topics.depth": "", "cross_modal.enabled": False,
            **{f"detection.{k}.enabled": False for k in ("evidence", "mirror", "flicker")}})
        sys.exit(rclpy_node.run(p))
    """)
    run = subprocess.run([sys.executable, "-c", code], env=ros_python_env(None, domain_for(64)),
                         capture_output=True, text=True, timeout=_TIMEOUT_S, check=False)
    assert run.returncode == 0, run.stdout + run.stderr
    assert "Traceback" not in run.stderr
    assert "stopping" in run.stdout + run.stderr


def test_missing_message_package_is_one_line_exit_2(tf2_install, tmp_path):
    env = ros_python_env(None, domain_for(62))  # rclpy, but no tf2_msgs
    run = subprocess.run([sys.executable, "-m", "sentinel_slam", "live", "--rclpy"], check=False,
                         env=env,
                         capture_output=True, text=True, timeout=_TIMEOUT_S)
    assert run.returncode == 2, run.stderr
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1, run.stderr
    assert "tf2_msgs" in lines[0]
    assert "apt install ros-$ROS_DISTRO-tf2-msgs" in lines[0]
    assert "Traceback" not in run.stderr


def test_rclpy_on_fast_dds_and_sentinel_live_on_cyclone_exchange_everything(tf2_install,
                                                                             tmp_path):
    domain = domain_for(63)
    peer_env = ros_python_env(tf2_install, domain)
    peer_env.update(_fastdds_profile(tmp_path))
    node_env = ros_python_env(None, domain)
    cmd = [sys.executable, "-m", "sentinel_slam", "live", "--loopback", "--domain-id",
           str(domain), "--map", "/map"]
    res, log = _run(tmp_path, cmd, node_env, peer_env, map=True)
    assert res["rmw"] == "rmw_fastrtps_cpp"
    _check_scored(res, cross_modal=True)
    assert len(res["beams"]) >= len(res["adapted"])
    assert "in use" in log  # the map, latched on Fast DDS, reached Cyclone
    assert _qos(res, "/map") == [("reliable", "transient_local")]


def test_rclpy_node_on_sim_time_survives_a_looping_replay(tf2_install, tmp_path):
    """`sentinel replay --loop 2 --clock` (as `ros2 bag play -l --clock`, on Cyclone) into the
    node on rclpy with use_sim_time: the jump is seen on /clock once, scoring goes on."""
    from .live_support import write_glass_run

    bag = write_glass_run(tmp_path / "lap", duration_s=2.0, glass=(10.0, 11.0))
    domain = domain_for(64)
    node_env = ros_python_env(tf2_install, domain)
    node_env.update(_fastdds_profile(tmp_path))
    node_env["PYTHONPATH"] += f"{os.pathsep}{ROS2}"
    entry = "import sys; from sentinel_slam_ros.node import main; sys.exit(main())"
    # LiDAR-only: the depth images of this bag from Cyclone into Fast DDS (UDP, best effort)
    # made the node lose most scans of the second lap (seen here, not yet explained); the jump
    # handling is the same code either way
    overrides = ["use_sim_time:=true", "live.time_jump_s:=1.0", "live.status_period_s:=1.0",
                 "topics.depth:=''"]
    log = tmp_path / "node.log"
    with open(log, "w") as fh:
        node = subprocess.Popen([sys.executable, "-c", entry, "--ros-args",
                                 *(a for o in overrides for a in ("-p", o))],
                                env=node_env, stdout=fh, stderr=subprocess.STDOUT)
        try:
            replay = subprocess.run(
                [sys.executable, "-m", "sentinel_slam", "replay", str(bag.path), "--loopback",
                 "--domain-id", str(domain), "--loop", "2", "--clock", "--wait", "60",
                 "--quiet"], env=ros_python_env(None, domain), capture_output=True, text=True,
                timeout=_TIMEOUT_S, check=False)
            assert replay.returncode == 0, replay.stderr
            assert "lap 2" in replay.stderr
        finally:
            node.send_signal(signal.SIGINT)
            rc = node.wait(20)
    text = log.read_text()
    assert rc == 0, f"exit code {rc}\n{text}"
    jumps = [line for line in text.splitlines() if "clock jump" in line]
    assert len(jumps) == 1, text
    assert "/clock jumped back" in jumps[0]
    after = text[text.index(jumps[0]):]
    rates = [float(m) for m in re.findall(r"(\d+\.\d) scans/s", after)]
    assert max(rates, default=0.0) >= 5.0, after  # the second lap is scored at ~10 Hz
    assert "pass 100%" in after


def test_built_tf2_msgs_has_ros_type_hash(tf2_install):
    """The rebuilt TFMessage is ROS's: its RIHS01 type hash (what Jazzy's graph compares)
    equals the one rosbags computes from ROS's definition."""
    from sentinel_slam.ros.messages import TYPESTORE

    doc = json.loads((tf2_install / "share" / "tf2_msgs" / "msg" / "TFMessage.json").read_text())
    ours = next(h["hash_string"] for h in doc["type_hashes"]
                if h["type_name"] == "tf2_msgs/msg/TFMessage")
    assert ours == TYPESTORE.hash_rihs01("tf2_msgs/msg/TFMessage")
