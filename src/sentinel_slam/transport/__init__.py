"""DDS transport without a ROS install: Cyclone DDS participants, the CDR codec, the
IDL of the ROS 2 message types, QoS profiles and the Cyclone configuration.
"""
