"""Clock jumps on a live graph: a stamp far earlier than the newest on its topic.

A bag replayed in a loop (`ros2 bag play -l`), a simulator reset or a robot whose clock was set
makes the stamps jump back. Everything the node keeps in time order would then be wrong: the TF
buffer answers "extrapolation into the past", the detectors' windows hold the future, the
watchdog waits for a time that already passed. tf2 clears its buffer on such a jump; the node
does the same for all of it (see `NodeCore`).

Only stamps that move with time are watched: the scan, the depth image, /tf and /clock
(/tf_static, CameraInfo and maps carry arbitrary or fixed stamps).
"""

from __future__ import annotations

from typing import Any

from ..ros import messages as M

__all__ = ["CLOCK_TOPIC", "JumpWatch", "message_stamp_ns"]

CLOCK_TOPIC = "/clock"  # fixed by ROS 2 (rclpy's TimeSource subscribes it)
_WATCHED = ("scan", "depth", "tf", "clock")


def message_stamp_ns(key: str, msg: Any) -> int | None:
    """The time a message of input `key` stands for (None: not a watched input or no stamp).
    A TFMessage stands for its newest transform."""
    if key in ("scan", "depth"):
        return M.stamp_ns(msg.header.stamp)
    if key == "tf":
        stamps = [M.stamp_ns(t.header.stamp) for t in msg.transforms]
        return max(stamps) if stamps else None
    if key == "clock":
        return M.stamp_ns(msg.clock)
    return None


class JumpWatch:
    """The newest stamp per watched input; :meth:`check` says how far a stamp jumped back."""

    def __init__(self, threshold_s: float) -> None:
        self.threshold_ns = round(threshold_s * 1e9)
        self.newest: dict[str, int] = {}

    def check(self, key: str, stamp_ns: int | None) -> int:
        """How many ns `stamp_ns` lies before the newest on `key` when that exceeds the
        threshold (a jump), else 0; the stamp becomes the newest when it is newer."""
        if stamp_ns is None or key not in _WATCHED:
            return 0
        newest = self.newest.get(key)
        if newest is not None and newest - stamp_ns > self.threshold_ns:
            return newest - stamp_ns
        if newest is None or stamp_ns > newest:
            self.newest[key] = stamp_ns
        return 0

    def restart(self, key: str, stamp_ns: int) -> None:
        """After a reset: every topic starts again, from this stamp on `key`."""
        self.newest = {key: stamp_ns}
