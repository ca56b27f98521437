"""QoS profiles of the ROS 2 graph around SENTINEL, and their mapping to Cyclone DDS.

Who publishes and subscribes with what (read from the sources; see the README):

- LiDAR drivers: ydlidar_ros2_driver publishes /scan with SensorDataQoS (best effort);
  sllidar_ros2 with the default (reliable, keep last 10). A *reliable* subscriber receives
  nothing from a best-effort publisher (the paper's QoS failure); a *best-effort* subscriber
  matches both. So SENTINEL reads /scan best effort, keep last 5, volatile.
- realsense-ros (4.x) publishes images with ``SYSTEM_DEFAULT`` (under rmw_cyclonedds: Cyclone's
  writer default, reliable) and camera_info with ``DEFAULT`` (reliable, keep last 10); a user
  may switch either to ``SENSOR_DATA``. A best-effort volatile reader matches all of these.
- tf2_ros: static transforms are latched (reliable, transient local; listener depth 100).
- nav2_map_server and slam_toolbox publish the map reliable, transient local, keep last 1 (a
  ROS 1 latched topic): a subscriber that joins later gets the last map only if it requests
  transient local too, and a republished map (map_server's load_map, slam_toolbox's updates)
  replaces it in the one-sample history.
- slam_toolbox subscribes to its scan topic with ``rmw_qos_profile_sensor_data`` (best effort);
  rviz2 displays default to reliable, keep last 5. A reliable writer matches both, so the
  outputs are published reliable (a best-effort writer would leave rviz with nothing).

Matching rules (rmw_dds_common ``qos_profile_check_compatible``): an offered best-effort vs a
requested reliable, or an offered volatile vs a requested transient-local, never match.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

__all__ = [
    "BEST_EFFORT",
    "DEFAULT",
    "MAP",
    "OUTPUT_SCAN",
    "POLICY_NAMES",
    "RELIABLE",
    "SENSOR_DATA",
    "SYSTEM_DEFAULT_IMAGE",
    "TF",
    "TF_STATIC_PUB",
    "TF_STATIC_SUB",
    "TRANSIENT_LOCAL",
    "VOLATILE",
    "QosProfile",
    "incompatibilities",
    "policy_name",
]

RELIABLE = "reliable"
BEST_EFFORT = "best_effort"
VOLATILE = "volatile"
TRANSIENT_LOCAL = "transient_local"


@dataclass(frozen=True)
class QosProfile:
    """The ROS-visible part of a QoS profile (history is always keep-last).

    `max_blocking_ms` is how long a reliable writer may block when its history is full
    (ROS uses 100 ms); it does not take part in matching.
    """

    reliability: str
    durability: str
    depth: int
    max_blocking_ms: int = 100

    def __post_init__(self) -> None:
        if self.reliability not in (RELIABLE, BEST_EFFORT):
            raise ValueError(f"reliability must be {RELIABLE} or {BEST_EFFORT}")
        if self.durability not in (VOLATILE, TRANSIENT_LOCAL):
            raise ValueError(f"durability must be {VOLATILE} or {TRANSIENT_LOCAL}")
        if self.depth < 1:
            raise ValueError("history depth must be >= 1")

    def with_depth(self, depth: int) -> QosProfile:
        return replace(self, depth=depth)

    def describe(self) -> str:
        return f"{self.reliability}, keep last {self.depth}, {self.durability}"

    def to_cyclone(self, userdata: bytes | None = None):  # -> cyclonedds.core.Qos
        """Cyclone Qos: ROS' policies plus XCDR1 data representation (what rmw_cyclonedds
        requests) and, when given, USER_DATA (the ``typehash=RIHS01_...;`` entry)."""
        from cyclonedds.core import Policy, Qos
        from cyclonedds.util import duration

        policies = [
            Policy.Reliability.Reliable(duration(milliseconds=self.max_blocking_ms))
            if self.reliability == RELIABLE
            else Policy.Reliability.BestEffort,
            Policy.Durability.TransientLocal
            if self.durability == TRANSIENT_LOCAL
            else Policy.Durability.Volatile,
            Policy.History.KeepLast(self.depth),
            Policy.DataRepresentation(use_cdrv0_representation=True),
        ]
        if self.durability == TRANSIENT_LOCAL:
            # Late joiners get the writer's history (what rmw sets for transient local).
            policies.append(
                Policy.DurabilityService(
                    cleanup_delay=0,
                    history=Policy.History.KeepLast(self.depth),
                    max_samples=-1,
                    max_instances=-1,
                    max_samples_per_instance=-1,
                )
            )
        if userdata:
            policies.append(Policy.Userdata(data=userdata))
        return Qos(*policies)


SENSOR_DATA = QosProfile(BEST_EFFORT, VOLATILE, 5)
"""rclcpp SensorDataQoS (ydlidar_ros2_driver, slam_toolbox's scan subscription)."""

DEFAULT = QosProfile(RELIABLE, VOLATILE, 10)
"""The ROS 2 default (sllidar_ros2, realsense camera_info, most publishers)."""

SYSTEM_DEFAULT_IMAGE = QosProfile(RELIABLE, VOLATILE, 1)
"""realsense-ros image topics (``SYSTEM_DEFAULT`` -> Cyclone's writer default)."""

OUTPUT_SCAN = QosProfile(RELIABLE, VOLATILE, 5)
"""/scan_adapted: reliable, so both slam_toolbox (best effort) and rviz (reliable) match."""

TF = QosProfile(RELIABLE, VOLATILE, 100)
"""tf2_ros dynamic broadcaster / listener."""

TF_STATIC_SUB = QosProfile(RELIABLE, TRANSIENT_LOCAL, 100)
"""tf2_ros static listener: receives every latched static transform on joining."""

TF_STATIC_PUB = QosProfile(RELIABLE, TRANSIENT_LOCAL, 1)
"""tf2_ros StaticTransformBroadcaster (one message carrying all static transforms)."""

CLOCK = QosProfile(BEST_EFFORT, VOLATILE, 1)
"""/clock as rclcpp's ClockQoS publishes it (rosbag2's player, simulators) and rclpy reads it."""

MAP = QosProfile(RELIABLE, TRANSIENT_LOCAL, 1)
"""An OccupancyGrid topic, as nav2_map_server and slam_toolbox publish it and nav2's costmap
subscribes to it (the last map reaches a late joiner)."""


# DDS QosPolicyId_t values as Cyclone reports them in incompatible-QoS statuses.
POLICY_NAMES: dict[int, str] = {
    0: "invalid",
    1: "user_data",
    2: "durability",
    3: "presentation",
    4: "deadline",
    5: "latency_budget",
    6: "ownership",
    7: "ownership_strength",
    8: "liveliness",
    9: "time_based_filter",
    10: "partition",
    11: "reliability",
    12: "destination_order",
    13: "history",
    14: "resource_limits",
    15: "entity_factory",
    16: "writer_data_lifecycle",
    17: "reader_data_lifecycle",
    18: "topic_data",
    19: "group_data",
    20: "transport_priority",
    21: "lifespan",
    22: "durability_service",
    23: "property",
    24: "type_consistency",
    25: "data_representation",
}


def policy_name(policy_id: int) -> str:
    return POLICY_NAMES.get(int(policy_id), f"policy {int(policy_id)}")


def incompatibilities(offered: QosProfile, requested: QosProfile) -> list[str]:
    """Names of the policies that stop a writer offering `offered` from matching a reader
    requesting `requested` (empty: they match)."""
    out = []
    if offered.reliability == BEST_EFFORT and requested.reliability == RELIABLE:
        out.append("reliability")
    if offered.durability == VOLATILE and requested.durability == TRANSIENT_LOCAL:
        out.append("durability")
    return out
