"""In-scan detectors as plugins of one protocol (see :mod:`.base`)."""

from .base import (
    REGISTRY,
    Detector,
    DetectorResult,
    ScanContext,
    build_detectors,
    detector_columns,
    register,
)

__all__ = [
    "REGISTRY",
    "Detector",
    "DetectorResult",
    "ScanContext",
    "build_detectors",
    "detector_columns",
    "register",
]

# The map-less detectors register themselves on import (registry order = import order).
from . import evidence, flicker, mirror  # noqa: F401
from . import localizability as _localizability  # noqa: F401  (registers the detector)
