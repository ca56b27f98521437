"""rosbags' QoS profile YAML, parsed and dumped once per distinct value.

rosbags turns every connection's offered QoS profiles from and to YAML with ruamel's pure-Python
parser and emitter: opening a bag parses the profiles of every topic in ``metadata.yaml`` and of
every MCAP channel, and writing one dumps them for every connection twice (when it is added,
and into ``metadata.yaml`` when the bag closes), ~5-10 ms each, most of the time it takes to
open a bag and a tenth of a second of every scoring run's start-up. A bag's connections share a
handful of profiles, so :func:`memoize_qos_yaml` has rosbags call the same functions once per
distinct string (parsing) or profile list (dumping, version 8 metadata as the writer writes):
the results are the functions' own, and the profiles are immutable (named tuples).
"""

from __future__ import annotations

import functools
from typing import Any

__all__ = ["memoize_qos_yaml"]


@functools.lru_cache(maxsize=1)
def memoize_qos_yaml() -> None:
    """Route rosbags' QoS parsing and version-8 dumping through caches (once per process)."""
    from rosbags.rosbag2 import metadata, reader, storage_mcap, storage_sqlite3, writer

    parse, dump_v8 = metadata.parse_qos, metadata.dump_qos_v8

    @functools.lru_cache(maxsize=256)
    def parsed(text: str) -> tuple[Any, ...]:
        return tuple(parse(text))

    def parse_qos(dcts: Any) -> list[Any]:
        if isinstance(dcts, str):
            return list(parsed(dcts))  # a new list each time, as rosbags' own returns
        return parse(dcts)

    @functools.lru_cache(maxsize=256)
    def dumped(profiles: tuple[Any, ...]) -> str:
        return dump_v8(list(profiles))

    def dump_qos_v8(qos: Any) -> str:
        return dumped(tuple(qos))

    for module in (reader, storage_mcap, storage_sqlite3):
        if getattr(module, "parse_qos", None) is parse:
            module.parse_qos = parse_qos
    if getattr(writer, "dump_qos_v8", None) is dump_v8:
        writer.dump_qos_v8 = dump_qos_v8
