"""Robust bag I/O for offline scoring: open any recorded bag, stream it in time order, copy it.

One import path for the pieces, each a module of its own:

- :mod:`.bag_reader`: :class:`BagReader` (any ROS 2 / ROS 1 bag; every reader failure a
  one-line ``BagError`` naming the bag) and :class:`RawMessage`;
- :mod:`.mcap_read`: zero-copy reading of indexed MCAP files under rosbags' reader;
- :mod:`.bag_writer`: :class:`BagWriter` (raw copies of the input's messages plus new topics);
- :mod:`.mcap_write` and :mod:`.mcap_copy`: the MCAP writer with fewer copies per message and
  the chunk-by-chunk copy of an MCAP input.
"""

from __future__ import annotations

from .bag_reader import STORAGES, BagReader, RawMessage, bag_storage
from .bag_writer import BagWriter

__all__ = [
    "STORAGES",
    "BagReader",
    "BagWriter",
    "RawMessage",
    "bag_storage",
]
