"""sentinel-slam: SENTINEL per-scan reliability scoring and gating for range-only 2D LiDAR."""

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
    from .params import Params, dump_params, get_profile, load_params, params_from_yaml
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

# The parameter model (yaml) and the data types (numpy) load on first use, not with the package:
# `sentinel --help` and `sentinel score --help` then import neither.
_LAZY = {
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
    "GateState",
    "InputError",
    "ParameterError",
    "Params",
    "Pose2D",
    "Scan",
    "SentinelError",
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
]
