"""The pure SENTINEL core: scores, fusion, gate, watchdog, streaming engine and batch scorer.

No ROS, bag, DDS, plotting or file I/O here: plain typed values in, immutable Verdicts out.
"""

from .batch import score_batch
from .cross_modal import (
    Comparison,
    CrossModalScorer,
    CrossResult,
    camera_problem,
    depth_problem,
    score_cross_modal,
    window_median,
)
from .detectors import (
    Detector,
    DetectorResult,
    ScanContext,
    build_detectors,
    detector_columns,
    detector_names,
    register,
)
from .detectors.sector import SectorResult, score_sectors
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
from .fusion import fuse
from .gate import Gate, adapt_ranges, masked_ranges
from .geometric import GeoResult, scan_problem, score_geometric
from .map_consistency import LaserMotion, MapConsistency, MapResult, SegmentMap
from .poses import FedPoses, PoseProvider
from .verdict_table import VerdictTable
from .watchdog import Watchdog

__all__ = [
    "CameraEvent",
    "ClockEvent",
    "Comparison",
    "CrossModalScorer",
    "CrossResult",
    "DepthEvent",
    "Detector",
    "DetectorResult",
    "Driver",
    "Engine",
    "EngineCounters",
    "Event",
    "FedPoses",
    "Gate",
    "GeoResult",
    "LaserMotion",
    "MapConsistency",
    "MapEvent",
    "MapResult",
    "PoseEvent",
    "PoseProvider",
    "ScanContext",
    "ScanEvent",
    "SectorResult",
    "SegmentMap",
    "TransformEvent",
    "VerdictTable",
    "Watchdog",
    "adapt_ranges",
    "build_detectors",
    "camera_problem",
    "depth_problem",
    "detector_columns",
    "detector_names",
    "fuse",
    "masked_ranges",
    "register",
    "scan_problem",
    "score_batch",
    "score_cross_modal",
    "score_geometric",
    "score_sectors",
    "window_median",
]
