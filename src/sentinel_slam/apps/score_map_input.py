"""The reference map of a scoring run: the `--map` argument (a map file, a GridMap or a topic in
the bag), the checks of the map and pose topics, and the routing of /tf, /tf_static, map and
pose messages to the run's :class:`~sentinel_slam.ros.stream.Stream`."""

from __future__ import annotations

import contextlib
from pathlib import Path

from ..core.grid_map import GridMap
from ..errors import BagError
from ..ros.bag import BagReader, RawMessage
from ..ros.maps import OCCUPANCY_GRID, grid_from_msg, is_map_topic, load_map_file
from ..ros.messages import MSGTYPES, odometry_to_pose, tfmsg_to_transforms
from ..ros.stream import Stream

__all__ = ["POSE_TYPES", "check_map_topic", "check_pose_topic", "feed_stream_input", "resolve_map"]

POSE_TYPES = ("geometry_msgs/msg/PoseWithCovarianceStamped", MSGTYPES["odometry"])


def resolve_map(spec: str | Path | GridMap | None
                 ) -> tuple[GridMap | None, str | None, str | None]:
    """(grid, topic, description) of a map argument; MapError for a bad map file."""
    if spec is None:
        return None, None, None
    if isinstance(spec, GridMap):
        return spec, None, f"a {spec.width}x{spec.height} grid"
    text = str(spec)
    if is_map_topic(text):
        return None, text, f"topic {text}"
    grid = load_map_file(text)
    return grid, None, f"{text} ({grid.width}x{grid.height} cells at {grid.resolution_m:g} m)"


def check_map_topic(bag: BagReader, topic: str) -> None:
    have = bag.topics().get(topic)
    if have is None:
        grids = sorted(k for k, v in bag.topics().items() if v == OCCUPANCY_GRID)
        hint = f" (OccupancyGrid topics: {', '.join(grids)})" if grids else \
            " (the bag has no OccupancyGrid topic; give a map file instead)"
        raise BagError(f"map topic {topic} not found in {bag.path}{hint}")
    if have != OCCUPANCY_GRID:
        raise BagError(f"map topic {topic} in {bag.path} has type {have}, expected "
                       f"{OCCUPANCY_GRID}")


def check_pose_topic(bag: BagReader, topic: str) -> None:
    have = bag.topics().get(topic)
    if have is None:
        raise BagError(f"pose topic {topic} not found in {bag.path}")
    if have not in POSE_TYPES:
        raise BagError(f"pose topic {topic} in {bag.path} has type {have}, expected "
                       f"{' or '.join(POSE_TYPES)}")


def feed_stream_input(stream: Stream, bag: BagReader, raw: RawMessage, topic: str,
                      tf_topics: dict[str, bool], tf_type: str) -> bool:
    """Hand a /tf, /tf_static, map or pose message to `stream`; True if it was one (a bad
    message of these is skipped: the scans it would have served say so in their reason)."""
    msgtype = bag.cdr_msgtype(raw.connection)
    if topic in tf_topics and msgtype == tf_type:
        with contextlib.suppress(Exception):
            stream.on_tf(tfmsg_to_transforms(bag.deserialize(raw)), static=tf_topics[topic])
        return True
    if stream.aware is None:
        return False
    if topic == stream.map_topic and msgtype == OCCUPANCY_GRID:
        with contextlib.suppress(Exception):
            stream.on_map(grid_from_msg(bag.deserialize(raw)))
        return True
    if topic == stream.pose_topic and msgtype in POSE_TYPES:
        with contextlib.suppress(Exception):
            msg = bag.deserialize(raw)
            pose = odometry_to_pose(msg)
            child = getattr(msg, "child_frame_id", None)
            stream.on_pose(pose, str(msg.header.frame_id), str(child) if child else None)
        return True
    return False
