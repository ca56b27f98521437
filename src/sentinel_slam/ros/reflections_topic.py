"""`/sentinel/reflections`: the specular surfaces the robot has found, as an occupancy grid.

nav_msgs/OccupancyGrid in the map's frame (the reference map's when one is given, else odom):
100 = a specular surface (a glass pane, a mirror's face), 0 = seen and not specular, -1 = not
seen. Offered reliable and transient local (depth 1), as map_server offers a map, so a costmap
layer started later still receives the latest one; published at most once per session-map
refresh and only when it changed. nav2's StaticLayer reads it as it reads /map (see the
reflections page of the documentation).
"""

from __future__ import annotations

from typing import Any

from ..core.grid_map import GridMap
from .maps import OCCUPANCY_GRID, grid_to_msg
from .messages import qos_transient_local

__all__ = ["REFLECTIONS_QOS_DEPTH", "REFLECTIONS_TOPIC", "reflections_msg", "reflections_qos"]

REFLECTIONS_TOPIC = "/sentinel/reflections"
REFLECTIONS_TYPE = OCCUPANCY_GRID
REFLECTIONS_QOS_DEPTH = 1


def reflections_qos() -> Any:
    """The offered QoS (reliable, transient local, keep last 1) as the bag metadata records it."""
    return qos_transient_local(REFLECTIONS_QOS_DEPTH)


def reflections_msg(grid: GridMap, stamp_ns: int | None = None) -> Any:
    """The grid as a nav_msgs/OccupancyGrid message (stamp `stamp_ns`, default the grid's)."""
    return grid_to_msg(grid, stamp_ns)
