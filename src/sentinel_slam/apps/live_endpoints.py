"""What the online node subscribes to and publishes, with which QoS (both transports).

Inputs and outputs are keyed as the parameters name their topics (``params.topics.scan``, ...);
the outputs are those of :mod:`sentinel_slam.ros.verdict_messages`, which `sentinel score`
writes into its output bag.
"""

from __future__ import annotations

import os
from typing import Any

from ..errors import ConfigError
from ..params import Params
from ..ros import messages as M
from ..ros.maps import OCCUPANCY_GRID
from ..ros.verdict_messages import OUTPUT_TYPES, output_topic, output_types
from ..transport import qos as Q

__all__ = [
    "INPUTS",
    "OUTPUTS",
    "input_qos",
    "node_outputs",
    "output_qos",
    "outputs_for",
    "resolve_domain_id",
    "subscribed_inputs",
]

# Topic keys (names are in params.topics) -> message type.
INPUTS: dict[str, str] = {
    "scan": M.MSGTYPES["scan"],
    "depth": M.MSGTYPES["image"],
    "camera_info": M.MSGTYPES["camera_info"],
    "tf_static": M.MSGTYPES["tf"],
    # dynamic TF: subscribed when a detector needs a pose (the map detector's map -> ... ->
    # laser, the map-less detectors' odom -> base_link)
    "tf": M.MSGTYPES["tf"],
    # an OccupancyGrid topic (`--map /map`): its name comes from the command line
    "map": OCCUPANCY_GRID,
    # the simulated clock, subscribed with live.use_sim_time
    "clock": M.MSGTYPES["clock"],
}
# The outputs named in params.topics (/sentinel/beams and /sentinel/reflections have fixed
# names and exist by what runs: NodeCore.publishes_beams, publishes_reflections).
OUTPUTS: dict[str, str] = {
    k: OUTPUT_TYPES[k] for k in ("scan_adapted", "r_geo", "r_cross", "reliability", "diagnostics")
}


def outputs_for(params: Params) -> dict[str, str]:
    """The outputs a node with `params` publishes (key -> message type): :data:`OUTPUTS`,
    then the extra topics its enabled detectors declare (e.g. ``localizability``)."""
    return {k: t for k, t in output_types(params).items()
            if k in OUTPUTS or k not in OUTPUT_TYPES}


def node_outputs(core: Any) -> dict[str, tuple[str, str]]:
    """key -> (topic, message type) of everything node `core` (a NodeCore) publishes: the
    outputs of :func:`outputs_for`, /sentinel/beams when a per-beam detector runs and
    /sentinel/reflections with the session map, in the order of
    :func:`~sentinel_slam.ros.verdict_messages.output_types`."""
    on = {*outputs_for(core.params), *(["beams"] if core.publishes_beams else []),
          *(["reflections"] if core.publishes_reflections else [])}
    return {k: (output_topic(core.params, k), t) for k, t in output_types(core.params).items()
            if k in on}


def input_qos(key: str) -> Q.QosProfile:
    """Subscriber QoS per input (see :mod:`.qos` for why)."""
    if key == "tf_static":
        return Q.TF_STATIC_SUB
    if key == "map":
        return Q.MAP  # transient local: the map published before the node started arrives
    return Q.SENSOR_DATA  # best effort matches both best-effort and reliable drivers


def subscribed_inputs(core: Any) -> list[str]:
    """The inputs a node subscribes to (both transports): the camera's only when cross-modal
    scoring is on, /tf only when a detector needs a pose, /tf_static only when something reads
    it (the camera's extrinsic, a pose's chain), the map topic only when given,
    /clock only with live.use_sim_time."""
    out = []
    for key in INPUTS:
        if key in ("depth", "camera_info") and not core.use_camera:
            continue
        if key == "clock" and not core.sim_time:
            continue
        if (key == "tf" and not core.wants_tf) or (key == "map" and core.maps is None):
            continue
        if key == "tf_static" and not core.wants_tf_static:
            continue
        out.append(key)
    return out


def output_qos(key: str) -> Q.QosProfile:
    if key == "reflections":
        return Q.MAP  # latched like a map: a costmap started later still gets the last one
    return Q.OUTPUT_SCAN if key == "scan_adapted" else Q.DEFAULT


def resolve_domain_id(cli_value: int | None, params: Params) -> int:
    """--domain-id, else ROS_DOMAIN_ID (as ROS nodes use it), else `live.domain_id`."""
    if cli_value is not None:
        return int(cli_value)
    env = os.environ.get("ROS_DOMAIN_ID", "").strip()
    if env:
        try:
            return int(env)
        except ValueError:
            raise ConfigError(f"ROS_DOMAIN_ID must be an integer, got {env!r}") from None
    return int(params.live.domain_id)
