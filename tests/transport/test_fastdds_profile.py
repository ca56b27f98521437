"""The Fast DDS profile `sentinel live --write-fastdds-profile` writes: well-formed XML (a strict
parser, not only Fast DDS' lenient one), loopback UDP only, 127.0.0.1 as the initial peer, and
type propagation off (Fast DDS 3 sends type objects Cyclone 11 rejects; the rclpy tests run it
against Fast DDS 2.14 and 3.2)."""

from __future__ import annotations

import xml.etree.ElementTree as ET

from sentinel_slam.transport.dds_config import fastdds_loopback_profile

NS = {"p": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}


def test_profile_is_well_formed_and_says_what_the_interop_needs():
    root = ET.fromstring(fastdds_loopback_profile())
    rtps = root.find("p:participant/p:rtps", NS)
    assert rtps.findtext("p:useBuiltinTransports", namespaces=NS) == "false"
    peers = rtps.findall("p:builtin/p:initialPeersList/p:locator/p:udpv4/p:address", NS)
    assert [a.text for a in peers] == ["127.0.0.1"]
    props = {p.findtext("p:name", namespaces=NS): p.findtext("p:value", namespaces=NS)
             for p in rtps.findall("p:propertiesPolicy/p:properties/p:property", NS)}
    assert props == {"fastdds.type_propagation": "disabled"}
    (transport,) = root.findall("p:transport_descriptors/p:transport_descriptor", NS)
    assert transport.findtext("p:type", namespaces=NS) == "UDPv4"
