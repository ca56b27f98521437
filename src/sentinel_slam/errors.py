"""The one domain exception hierarchy. The CLI maps every `SentinelError` to exit code 2."""

from __future__ import annotations

__all__ = [
    "BagError",
    "ConfigError",
    "InputError",
    "MapError",
    "ParameterError",
    "SentinelError",
    "TransportError",
    "WorldError",
]


class SentinelError(Exception):
    """Bad user input or environment: reported as one line, never as a traceback."""


class ParameterError(SentinelError):
    """A parameter file or value is malformed, unknown or out of range (names the key)."""


class ConfigError(SentinelError):
    """A configuration cannot be satisfied (e.g. a camera topic but no extrinsic)."""


class InputError(SentinelError):
    """A user-supplied input (file, path, option value) cannot be used."""


class BagError(InputError):
    """A ROS 2 bag is missing, unreadable, truncated, or lacks a required topic."""


class MapError(InputError):
    """A reference map (map file, image or OccupancyGrid) is missing or malformed."""


class WorldError(InputError):
    """A simulator world file is malformed."""


class TransportError(SentinelError):
    """The DDS / ROS transport cannot be set up."""
