"""Bounds on what the online node accepts, checked before a message costs memory or time.

Each check returns ``(kind, detail)`` for a message to drop (the node counts drops by kind and
logs the first of each), or None. See the hostile-input section of the live documentation.
"""

from __future__ import annotations

import struct
from typing import Any

__all__ = ["input_problem", "payload_problem"]


def _too_many_transforms(n: int, live: Any) -> tuple[str, str]:
    return ("tf message with too many transforms",
            f"{n} > live.max_transforms {live.max_transforms}")


def payload_problem(key: str, payload: bytes | memoryview, live: Any) -> tuple[str, str] | None:
    """Bounds checked on the raw bytes, before decoding: size, and the transform count of a
    TFMessage (its first field; decoding a sequence of structs costs Python time per element,
    seconds for 10^5 of them)."""
    size = len(payload)
    if size > live.max_message_bytes:
        return ("oversized message",
                f"{size} bytes > live.max_message_bytes {live.max_message_bytes}")
    tf = key in ("tf_static", "tf")
    if tf and size >= 8 and bytes(payload[:2]) in (b"\x00\x00", b"\x00\x01"):
        (n,) = struct.unpack_from("<I" if payload[1] == 1 else ">I", payload, 4)
        if n > live.max_transforms:
            return _too_many_transforms(n, live)
    return None


def input_problem(key: str, msg: Any, live: Any) -> tuple[str, str] | None:
    """(kind, detail) when a decoded message exceeds a bound or contradicts its own header,
    else None. Checked on the zero-copy views, before anything is allocated for it."""
    if key == "scan":
        n = len(msg.ranges)
        if n > live.max_beams:
            return "scan with too many beams", f"{n} beams > live.max_beams {live.max_beams}"
    elif key == "depth":
        h, w, step = int(msg.height), int(msg.width), int(msg.step)
        if h * w > live.max_image_pixels:
            return ("oversized depth image",
                    f"{w}x{h} > live.max_image_pixels {live.max_image_pixels}")
        item = {"16UC1": 2, "mono16": 2, "32FC1": 4}.get(str(msg.encoding), 1)
        if step < w * item or len(msg.data) < h * step:
            return ("depth image whose data disagrees with its header",
                    f"{len(msg.data)} bytes for {w}x{h} {msg.encoding} with step {step}")
    elif key == "camera_info" and int(msg.width) * int(msg.height) > live.max_image_pixels:
        return ("oversized camera model", f"{msg.width}x{msg.height} > "
                f"live.max_image_pixels {live.max_image_pixels}")
    elif key in ("tf_static", "tf") and len(msg.transforms) > live.max_transforms:
        return _too_many_transforms(len(msg.transforms), live)
    return None
