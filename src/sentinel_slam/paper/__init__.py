"""The paper reproduction: the simulated experiment, its analysis and report, the
downstream SLAM evaluation and the profile comparison.

A client of the library: nothing on the robot's paths (core, ros, transport, apps,
the scoring commands) imports it.
"""
