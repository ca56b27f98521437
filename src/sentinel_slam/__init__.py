"""sentinel-slam: SENTINEL per-scan reliability scoring and gating for range-only 2D LiDAR."""

from .errors import (
    BagError,
    ConfigError,
    InputError,
    ParameterError,
    SentinelError,
    TransportError,
    WorldError,
)
from .params import Params, dump_params, get_profile, load_params, params_from_yaml
from .types import CameraModel, DepthFrame, GateState, Pose2D, Scan, Transform, Verdict, VerdictKind

__version__ = "0.1.0"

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
