"""The pure SENTINEL core: scores, fusion, gate, watchdog, streaming engine and batch scorer.

No ROS, bag, DDS, plotting or file I/O here: plain typed values in, immutable Verdicts out.
"""

from .batch import BatchResult, score_batch
from .cross_modal import (
    Comparison,
    CrossModalScorer,
    CrossResult,
    camera_problem,
    depth_problem,
    score_cross_modal,
    window_median,
)
from .engine import Engine, EngineCounters
from .fusion import fuse
from .gate import Gate, adapt_ranges
from .geometric import GeoResult, scan_problem, score_geometric
from .map_consistency import LaserMotion, MapConsistency, MapResult, SegmentMap
from .mask import Detector, masked_ranges
from .sector import SectorResult, score_sectors
from .watchdog import Watchdog

__all__ = [
    "BatchResult",
    "Comparison",
    "CrossModalScorer",
    "CrossResult",
    "Detector",
    "Engine",
    "EngineCounters",
    "Gate",
    "GeoResult",
    "LaserMotion",
    "MapConsistency",
    "MapResult",
    "SectorResult",
    "SegmentMap",
    "Watchdog",
    "adapt_ranges",
    "camera_problem",
    "depth_problem",
    "fuse",
    "masked_ranges",
    "scan_problem",
    "score_batch",
    "score_cross_modal",
    "score_geometric",
    "score_sectors",
    "window_median",
]
