"""In-scan detectors as plugins of one protocol (see :mod:`.base`).

The registry (:mod:`.registry`) lists them, one line each, in the engine's calling order (the
order of the CSV columns); a detector's module is imported when the registry is first read. A
detector is added by its own module and one line in :data:`.registry.DETECTORS` (or
:func:`.registry.register` for one defined outside the package).
"""

from .base import Detector, DetectorResult, ScanContext
from .registry import (
    DETECTORS,
    REGISTRY,
    Output,
    build_detectors,
    detector_columns,
    detector_names,
    detector_outputs,
    needs_odometry,
    register,
    registered,
)

__all__ = [
    "DETECTORS",
    "REGISTRY",
    "Detector",
    "DetectorResult",
    "Output",
    "ScanContext",
    "build_detectors",
    "detector_columns",
    "detector_names",
    "detector_outputs",
    "needs_odometry",
    "register",
    "registered",
]
