"""The nav2 costmap example on the reflections page parses and uses nav2's real keys."""

from __future__ import annotations

import re
from pathlib import Path

import yaml

from sentinel_slam.ros.reflections_topic import REFLECTIONS_TOPIC

PAGE = Path(__file__).resolve().parents[2] / "docs" / "reflections.md"

# nav2_costmap_2d StaticLayer parameters (nav2's configuration guide, Static Layer Parameters)
STATIC_LAYER_KEYS = {"plugin", "enabled", "footprint_clearing_enabled",
                     "restore_cleared_footprint", "subscribe_to_updates",
                     "map_subscribe_transient_local", "transform_tolerance", "map_topic"}
# costmap-wide parameters the example sets (nav2's Costmap 2D configuration guide)
COSTMAP_KEYS = {"global_frame", "robot_base_frame", "resolution", "track_unknown_space",
                "use_maximum", "plugins"}


def _yaml_blocks() -> list[dict]:
    text = PAGE.read_text()
    return [yaml.safe_load(b) for b in re.findall(r"```yaml\n(.*?)```", text, re.S)]


def test_the_costmap_example_takes_the_topic_as_a_second_static_layer() -> None:
    (doc,) = _yaml_blocks()
    costmap = doc["global_costmap"]["global_costmap"]["ros__parameters"]
    layers = costmap["plugins"]
    assert {k for k in costmap if k not in layers} <= COSTMAP_KEYS
    static = [n for n in layers if costmap[n]["plugin"] == "nav2_costmap_2d::StaticLayer"]
    assert len(static) == 2
    for name in static:
        assert set(costmap[name]) <= STATIC_LAYER_KEYS, name
        assert costmap[name]["map_subscribe_transient_local"] is True
    topics = {costmap[n]["map_topic"] for n in static}
    assert topics == {"/map", REFLECTIONS_TOPIC}
    # the panes add to the map's walls rather than overwrite them
    assert costmap["use_maximum"] is True
    # the obstacle layer comes after both static layers
    assert layers.index("obstacle_layer") > max(layers.index(n) for n in static)
