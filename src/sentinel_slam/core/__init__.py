"""The pure SENTINEL core: scores, fusion, gate, watchdog, streaming engine and batch scorer.

No ROS, bag, DDS, plotting or file I/O here: plain typed values in, immutable Verdicts out.

What is exported here is the surface a user or a detector plugin needs: the engine and the
driver that feeds it events, the detector protocol and its registration, and the scores one
may call on a single scan or a table. Everything else (the gate, the watchdog, the map
consistency, the kernels...) stays importable by its module path
(``sentinel_slam.core.gate.Gate``) and may change between versions.
"""

from .batch import score_batch
from .cross_modal import score_cross_modal
from .detectors import (
    Detector,
    DetectorResult,
    ScanContext,
    build_detectors,
    detector_columns,
    detector_names,
    register,
)
from .driver import (
    CameraEvent,
    ClockEvent,
    DepthEvent,
    Driver,
    Event,
    MapEvent,
    PoseEvent,
    ScanEvent,
    TransformEvent,
)
from .engine import Engine, EngineCounters
from .geometric import score_geometric
from .verdict_table import VerdictTable

__all__ = [
    "CameraEvent",
    "ClockEvent",
    "DepthEvent",
    "Detector",
    "DetectorResult",
    "Driver",
    "Engine",
    "EngineCounters",
    "Event",
    "MapEvent",
    "PoseEvent",
    "ScanContext",
    "ScanEvent",
    "TransformEvent",
    "VerdictTable",
    "build_detectors",
    "detector_columns",
    "detector_names",
    "register",
    "score_batch",
    "score_cross_modal",
    "score_geometric",
]
