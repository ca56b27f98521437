"""QoS profiles, their Cyclone mapping, the matching matrix and the loopback configuration."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import pytest

pytest.importorskip("cyclonedds")

from cyclonedds.core import Policy

from sentinel_slam.apps.live import input_qos, output_qos
from sentinel_slam.apps.replay import topic_qos
from sentinel_slam.errors import InputError
from sentinel_slam.params import get_profile
from sentinel_slam.transport import qos as Q
from sentinel_slam.transport.dds import loopback_config, write_dds_config

YDLIDAR = Q.SENSOR_DATA          # ydlidar_ros2_driver: SensorDataQoS
SLLIDAR = Q.DEFAULT              # sllidar_ros2: reliable, keep last 10
REALSENSE_IMAGE = Q.SYSTEM_DEFAULT_IMAGE
SLAM_TOOLBOX_SCAN = Q.SENSOR_DATA  # rmw_qos_profile_sensor_data
RVIZ = Q.QosProfile(Q.RELIABLE, Q.VOLATILE, 5)
TF2_STATIC_LISTENER = Q.TF_STATIC_SUB


def test_sensor_data_maps_to_cyclone():
    q = Q.SENSOR_DATA.to_cyclone()
    assert Policy.Reliability.BestEffort in q
    assert Policy.Durability.Volatile in q
    assert Policy.History.KeepLast(5) in q
    assert Policy.DataRepresentation(use_cdrv0_representation=True) in q


def test_reliable_transient_local_maps_to_cyclone():
    q = Q.TF_STATIC_SUB.to_cyclone(b"typehash=x;")
    assert q[Policy.Reliability] == Policy.Reliability.Reliable(max_blocking_time=100_000_000)
    assert Policy.Durability.TransientLocal in q
    assert q[Policy.History] == Policy.History.KeepLast(100)
    assert q[Policy.Userdata] == Policy.Userdata(data=b"typehash=x;")
    assert q[Policy.DurabilityService].history == Policy.History.KeepLast(100)


def test_incompatibility_rules():
    assert Q.incompatibilities(YDLIDAR, Q.DEFAULT) == ["reliability"]  # the paper's failure
    assert Q.incompatibilities(SLLIDAR, Q.SENSOR_DATA) == []
    assert Q.incompatibilities(Q.DEFAULT, Q.TF_STATIC_SUB) == ["durability"]
    assert Q.incompatibilities(YDLIDAR, Q.TF_STATIC_SUB) == ["reliability", "durability"]


def test_node_inputs_match_every_driver():
    for driver in (YDLIDAR, SLLIDAR):
        assert Q.incompatibilities(driver, input_qos("scan")) == []
    for image in (REALSENSE_IMAGE, Q.SENSOR_DATA, Q.DEFAULT):
        assert Q.incompatibilities(image, input_qos("depth")) == []
        assert Q.incompatibilities(image, input_qos("camera_info")) == []
    assert Q.incompatibilities(Q.TF_STATIC_PUB, input_qos("tf_static")) == []


def test_node_outputs_match_slam_toolbox_and_rviz():
    for reader in (SLAM_TOOLBOX_SCAN, RVIZ):
        assert Q.incompatibilities(output_qos("scan_adapted"), reader) == []
    for key in ("r_geo", "r_cross", "reliability", "diagnostics"):
        assert Q.incompatibilities(output_qos(key), RVIZ) == []
        assert Q.incompatibilities(output_qos(key), Q.DEFAULT) == []


def test_replay_uses_the_drivers_qos():
    p = get_profile("paper")
    assert topic_qos("/scan", "sensor_msgs/msg/LaserScan", p, "best_effort") == YDLIDAR
    assert topic_qos("/scan", "sensor_msgs/msg/LaserScan", p, "reliable") == SLLIDAR
    tf = topic_qos("/tf_static", "tf2_msgs/msg/TFMessage", p, n_messages=3)
    assert tf.durability == Q.TRANSIENT_LOCAL
    assert tf.depth == 3
    assert Q.incompatibilities(tf, TF2_STATIC_LISTENER) == []
    img = topic_qos("/camera/depth/image_rect_raw", "sensor_msgs/msg/Image", p)
    assert img == REALSENSE_IMAGE
    with pytest.raises(InputError, match="--qos"):
        topic_qos("/scan", "sensor_msgs/msg/LaserScan", p, "sometimes")


def test_policy_names():
    assert Q.policy_name(11) == "reliability"
    assert Q.policy_name(2) == "durability"
    assert Q.policy_name(24) == "type_consistency"
    assert Q.policy_name(25) == "data_representation"
    assert Q.policy_name(99) == "policy 99"


def test_profile_validation():
    with pytest.raises(ValueError, match="reliability"):
        Q.QosProfile("sometimes", Q.VOLATILE, 1)
    with pytest.raises(ValueError, match="depth"):
        Q.QosProfile(Q.RELIABLE, Q.VOLATILE, 0)


def test_loopback_config_content():
    root = ET.fromstring(loopback_config())
    ns = {"c": "https://cdds.io/config"}
    dom = root.find("c:Domain", ns)
    assert dom.get("Id") == "any"
    assert dom.find("c:General/c:Interfaces/c:NetworkInterface", ns).get("name") == "lo"
    assert dom.find("c:General/c:AllowMulticast", ns).text == "false"
    assert dom.find("c:Discovery/c:Peers/c:Peer", ns).get("address") == "127.0.0.1"
    assert dom.find("c:Discovery/c:ParticipantIndex", ns).text == "auto"
    fixed = ET.fromstring(loopback_config(participant_index=7))
    assert fixed.find("c:Domain/c:Discovery/c:ParticipantIndex", ns).text == "7"
    with pytest.raises(ValueError, match="participant index"):
        loopback_config(participant_index="none")


def test_write_dds_config_atomic_and_refuses_existing(tmp_path):
    out = tmp_path / "cyclonedds.xml"
    path = write_dds_config(out)
    assert path == out.resolve()
    assert "NetworkInterface" in out.read_text()
    with pytest.raises(InputError, match="exists"):
        write_dds_config(out)
    write_dds_config(out, force=True, participant_index=3)
    assert "<ParticipantIndex>3</ParticipantIndex>" in out.read_text()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cyclonedds.xml"]


def test_cli_write_dds_config(tmp_path, capsys):
    from sentinel_slam.cli import main

    out = tmp_path / "dds.xml"
    assert main(["live", "--write-dds-config", str(out)]) == 0
    err = capsys.readouterr().err
    assert f"CYCLONEDDS_URI=file://{out.resolve()}" in err
    assert main(["live", "--write-dds-config", str(out)]) == 2
    assert "exists" in capsys.readouterr().err


def test_replay_latches_maps_as_map_server_does():
    """The simulator's /map goes out reliable, transient local, keep last 1: a node (or nav2's
    costmap) that subscribes later still gets it."""
    p = get_profile("paper")
    q = topic_qos("/map", "nav_msgs/msg/OccupancyGrid", p)
    assert q == Q.MAP
    assert Q.incompatibilities(q, input_qos("map")) == []
    cq = q.to_cyclone()
    assert Policy.Durability.TransientLocal in cq
    assert cq[Policy.History] == Policy.History.KeepLast(1)
