"""rosbags' QoS YAML through the caches: the same profiles and strings as its own functions."""

from __future__ import annotations

from rosbags.rosbag2 import metadata, reader, storage_mcap, storage_sqlite3, writer

from sentinel_slam.ros import messages as m
from sentinel_slam.ros.qos_yaml import memoize_qos_yaml


def test_parsing_and_dumping_give_rosbags_own_results():
    memoize_qos_yaml()
    profiles = [[m.qos_sensor_data()], [m.qos_reliable()], [m.qos_transient_local()],
                [m.qos_reliable(), m.qos_sensor_data()], []]
    for qos in profiles:
        text = metadata.dump_qos_v8(qos)  # rosbags' own, not routed
        for _ in range(2):  # the second call comes from the cache
            assert writer.dump_qos_v8(qos) == text
            for module in (reader, storage_mcap, storage_sqlite3):
                got = module.parse_qos(text)
                assert got == metadata.parse_qos(text) == qos
                got.append(None)  # each call returns a list of its own
                assert module.parse_qos(text) == qos
    # profiles given as dictionaries (version 9 metadata) are parsed as before
    dicts = metadata.dump_qos_v9([m.qos_reliable()])
    assert reader.parse_qos(dicts) == metadata.parse_qos(dicts) == [m.qos_reliable()]
