"""`sentinel score` with the session map and no map: /sentinel/reflections in the output bag,
decoded by Foxglove's readers, offered transient local, at most one per refresh; the session
map is off in the paper profile and in the default one until it is switched on."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from sentinel_slam.apps.scoring import score_bag
from sentinel_slam.params import get_profile
from sentinel_slam.ros.reflections_topic import REFLECTIONS_TOPIC
from sentinel_slam.sim import builtin_world, simulate_run, write_bag


@pytest.fixture(scope="module")
def arena(tmp_path_factory):
    run = simulate_run(builtin_world("arena", "glass").with_duration(8.0), trial=0, seed=2)
    path = tmp_path_factory.mktemp("sim") / "glass"
    write_bag(run, path)
    return run, path


def test_reflections_in_the_output_bag_decode_with_foxglove_readers(arena, tmp_path):
    mcap_reader = pytest.importorskip("mcap.reader")
    decoder = pytest.importorskip("mcap_ros2.decoder")
    run, path = arena
    params = get_profile("deployment").with_values({"session_map.enabled": True,
                                                    "session_map.refresh_s": 1.0})
    out = tmp_path / "out"
    score_bag(path, out, params)
    (mcap_file,) = sorted(Path(out).glob("*.mcap"))
    grids, stamps = [], []
    with open(mcap_file, "rb") as f:
        reader = mcap_reader.make_reader(f, decoder_factories=[decoder.DecoderFactory()])
        for schema, _channel, message, msg in reader.iter_decoded_messages(
                topics=[REFLECTIONS_TOPIC]):
            assert schema.name == "nav_msgs/msg/OccupancyGrid"
            grids.append(msg)
            stamps.append(message.log_time)
    assert grids
    duration_s = (run.end_ns - run.start_ns) * 1e-9
    assert len(grids) <= duration_s / 1.0 + 1
    assert np.all(np.diff(stamps) >= 1.0e9 - 1)        # at most 1 Hz in bag time
    for g in grids:
        assert g.header.frame_id == "odom"
        data = np.asarray(g.data)
        assert data.size == g.info.width * g.info.height
        assert set(np.unique(data).tolist()) <= {-1, 0, 100}
    assert (np.asarray(grids[-1].data) == 0).any()     # the arena's walls were seen
    # the bag offers the topic as a map server does: reliable (1), transient local (1) in
    # rosbag2's version-8 metadata
    meta = yaml.safe_load((out / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    (topic,) = [t["topic_metadata"] for t in meta["topics_with_message_count"]
                if t["topic_metadata"]["name"] == REFLECTIONS_TOPIC]
    (qos,) = yaml.safe_load(topic["offered_qos_profiles"])
    assert (qos["reliability"], qos["durability"], qos["depth"]) == (1, 1, 1)


def test_off_in_paper_and_by_default():
    assert get_profile("paper").session_map.enabled is False
    assert get_profile("deployment").session_map.enabled is False
