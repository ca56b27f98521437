"""The loopback-only Cyclone DDS XML profile (no cyclonedds import: writing it needs no extra).

:func:`loopback_config` confines Cyclone to ``lo``, without multicast, with unicast discovery to
127.0.0.1 and a participant index (Cyclone needs one to find peers by unicast; Humble's default
is none, so ROS nodes must use the same file).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

__all__ = ["fastdds_loopback_profile", "loopback_config", "write_dds_config",
           "write_fastdds_profile"]


def loopback_config(participant_index: int | str = "auto", max_participants: int = 32,
                    max_sample_bytes: int | None = None) -> str:
    """Cyclone XML for single-machine operation: interface ``lo``, no multicast, unicast
    discovery to 127.0.0.1, an explicit participant index (``auto`` or a number).

    Large UDP datagrams on loopback (MTU 65536) cut an 848x480 depth image from ~600 fragments
    to 13, and a 4 MB receive buffer (the kernel's rmem_max permitting) absorbs bursts.
    The same file serves the user's ROS 2 nodes (``CYCLONEDDS_URI=file://...``).

    `max_sample_bytes` (the node's own participant only, never the written file: it would
    limit the user's nodes too) makes Cyclone discard larger samples before they reach the
    node, so a 100 MB message is never reassembled into the node's memory.
    """
    if isinstance(participant_index, str):
        if participant_index != "auto":
            raise ValueError("participant index must be 'auto' or an integer")
    elif not 0 <= int(participant_index) <= 119:
        raise ValueError("participant index must be in 0..119")
    if not 1 <= int(max_participants) <= 119:
        raise ValueError("max participants must be in 1..119")
    return (
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        "<!-- SENTINEL loopback-only Cyclone DDS configuration.\n"
        "     Use it for every ROS 2 node on this machine:\n"
        "       export RMW_IMPLEMENTATION=rmw_cyclonedds_cpp\n"
        "       export CYCLONEDDS_URI=file://$PWD/THIS_FILE -->\n"
        '<CycloneDDS xmlns="https://cdds.io/config">\n'
        '  <Domain Id="any">\n'
        "    <General>\n"
        "      <Interfaces>\n"
        '        <NetworkInterface name="lo"/>\n'
        "      </Interfaces>\n"
        "      <AllowMulticast>false</AllowMulticast>\n"
        "      <MaxMessageSize>65500B</MaxMessageSize>\n"
        "    </General>\n"
        "    <Discovery>\n"
        f"      <ParticipantIndex>{participant_index}</ParticipantIndex>\n"
        f"      <MaxAutoParticipantIndex>{int(max_participants)}</MaxAutoParticipantIndex>\n"
        "      <Peers>\n"
        '        <Peer address="127.0.0.1"/>\n'
        "      </Peers>\n"
        "    </Discovery>\n"
        "    <Internal>\n"
        '      <SocketReceiveBufferSize min="default" max="4MB"/>\n'
        + (f"      <MaxSampleSize>{int(max_sample_bytes)}B</MaxSampleSize>\n"
           if max_sample_bytes is not None else "")
        + "    </Internal>\n"
        "  </Domain>\n"
        "</CycloneDDS>\n"
    )


def write_dds_config(path: str | Path, force: bool = False, **kwargs: Any) -> Path:
    """Write :func:`loopback_config` to `path` atomically; returns the absolute path."""
    from ..atomic import atomic_file

    path = Path(path)
    with atomic_file(path, force=force) as fh:
        fh.write(loopback_config(**kwargs))
    return path.resolve()


def fastdds_loopback_profile() -> str:
    """Fast DDS XML profile for ROS 2 nodes on the default RMW (rmw_fastrtps_cpp) on the same
    machine as ``sentinel live --loopback``: UDPv4 on 127.0.0.1 only, no shared memory, and
    127.0.0.1 as an initial unicast peer.

    The peer is what makes it work: the loopback Cyclone node sends no multicast, so a Fast DDS
    participant whose discovery relies on multicast (its default, and a localhost-only
    transport alone) never finds it; with 127.0.0.1 as an initial peer each side announces
    itself by unicast on the well-known ports. Verified with a Fast DDS 2.9 participant
    publishing /scan and 848x480 depth to the node (the Fast DDS interop test), and with rclpy
    on Jazzy (Fast DDS 2.14) and Kilted (Fast DDS 3.2).

    Type propagation is off: Fast DDS 3 sends XTypes type objects that Cyclone 11 rejects as
    invalid, after which no topic with a nested type (LaserScan, Image, TFMessage) matches;
    Fast DDS 2 does not know the property and ignores it.
    """
    return (
        '<?xml version="1.0" encoding="UTF-8" ?>\n'
        "<!-- SENTINEL: Fast DDS profile for ROS 2 nodes on this machine talking to\n"
        "     `sentinel live` on loopback. Use it for every ROS 2 node on this machine:\n"
        "       export RMW_IMPLEMENTATION=rmw_fastrtps_cpp\n"
        "       export FASTRTPS_DEFAULT_PROFILES_FILE=$PWD/THIS_FILE   (Fast DDS 2)\n"
        "       export FASTDDS_DEFAULT_PROFILES_FILE=$PWD/THIS_FILE    (Fast DDS 3) -->\n"
        '<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">\n'
        "  <transport_descriptors>\n"
        "    <transport_descriptor>\n"
        "      <transport_id>sentinel_udp_localhost</transport_id>\n"
        "      <type>UDPv4</type>\n"
        "      <interfaceWhiteList><address>127.0.0.1</address></interfaceWhiteList>\n"
        "    </transport_descriptor>\n"
        "  </transport_descriptors>\n"
        '  <participant profile_name="sentinel_localhost" is_default_profile="true">\n'
        "    <rtps>\n"
        "      <userTransports><transport_id>sentinel_udp_localhost</transport_id>"
        "</userTransports>\n"
        "      <useBuiltinTransports>false</useBuiltinTransports>\n"
        "      <builtin>\n"
        "        <initialPeersList>\n"
        "          <locator><udpv4><address>127.0.0.1</address></udpv4></locator>\n"
        "        </initialPeersList>\n"
        "      </builtin>\n"
        "      <propertiesPolicy><properties>\n"
        "        <property><name>fastdds.type_propagation</name><value>disabled</value>"
        "</property>\n"
        "      </properties></propertiesPolicy>\n"
        "    </rtps>\n"
        "  </participant>\n"
        "</profiles>\n"
    )


def write_fastdds_profile(path: str | Path, force: bool = False) -> Path:
    """Write :func:`fastdds_loopback_profile` to `path` atomically; returns the absolute path."""
    from ..atomic import atomic_file

    path = Path(path)
    with atomic_file(path, force=force) as fh:
        fh.write(fastdds_loopback_profile())
    return path.resolve()

