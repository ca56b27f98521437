"""sentinel-slam: SENTINEL per-scan reliability scoring and gating for range-only 2D LiDAR.

The library surface (see docs/api.md): :func:`score_bag` scores a recording as ``sentinel
score`` does; :class:`Engine` scores scans one by one; :class:`Stream` feeds one engine from a
stream's decoded messages (TF, map, camera, depth, scans) as every command does;
:class:`Params` / :func:`load_params` are the parameters; :class:`Scan`, :class:`Verdict` and
the other data types are what goes in and out. Everything else is importable by its module
path and may change between versions.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from .errors import (
    BagError,
    ConfigError,
    InputError,
    ParameterError,
    SentinelError,
    TransportError,
    WorldError,
)

if TYPE_CHECKING:
    from .apps.scoring import ScoreResult, score_bag
    from .core.engine import Engine
    from .params import Params, dump_params, get_profile, load_params, params_from_yaml
    from .ros.stream import Stream
    from .types import (
        CameraModel,
        DepthFrame,
        GateState,
        Pose2D,
        Scan,
        Transform,
        Verdict,
        VerdictKind,
    )

__version__ = "0.1.0"

# The parameter model (yaml), the data types (numpy), the engine and bag scoring (rosbags) load
# on first use, not with the package: `import sentinel_slam`, `sentinel --help` and
# `sentinel score --help` then import none of them.
_LAZY = {
    "score_bag": "apps.scoring",
    "ScoreResult": "apps.scoring",
    "Engine": "core.engine",
    # the stream pipeline: one object that turns a recording's or a live stream's decoded
    # messages (scans, depth, camera_info, TF, map, poses) into the engine's events
    "Stream": "ros.stream",
    **dict.fromkeys(("Params", "dump_params", "get_profile", "load_params", "params_from_yaml"),
                    "params"),
    **dict.fromkeys(("CameraModel", "DepthFrame", "GateState", "Pose2D", "Scan", "Transform",
                     "Verdict", "VerdictKind"), "types"),
}


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_LAZY})

__all__ = [
    "BagError",
    "CameraModel",
    "ConfigError",
    "DepthFrame",
    "Engine",
    "GateState",
    "InputError",
    "ParameterError",
    "Params",
    "Pose2D",
    "Scan",
    "ScoreResult",
    "SentinelError",
    "Stream",
    "Transform",
    "TransportError",
    "Verdict",
    "VerdictKind",
    "WorldError",
    "__version__",
    "dump_params",
    "get_profile",
    "load_params",
    "params_from_yaml",
    "score_bag",
]
