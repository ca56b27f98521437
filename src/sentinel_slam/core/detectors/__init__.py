"""In-scan detectors as plugins of one protocol (see :mod:`.base`).

Importing this package registers the built-in detectors; the registry's order (the engine's
calling order, the order of the CSV columns) is the order of the imports below. A detector is
added by its own module here and one import line; a detector defined outside the package
registers itself when its module is imported (after these).
"""

from . import (  # noqa: F401  (importing registers them, in this order)
    beam_cross,
    evidence,
    flicker,
    ghost,
    localizability,
    map,
    mirror,
    scan_glass,
    scan_mirror,
    sector,
)
from .base import (
    REGISTRY,
    Detector,
    DetectorResult,
    ScanContext,
    build_detectors,
    detector_columns,
    detector_names,
    register,
)

__all__ = [
    "REGISTRY",
    "Detector",
    "DetectorResult",
    "ScanContext",
    "build_detectors",
    "detector_columns",
    "detector_names",
    "register",
]
