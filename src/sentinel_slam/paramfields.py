"""The field helper of every parameter block: a dataclass field carrying its unit, where its
value comes from and its admissible range.

Kept apart from :mod:`.params` so that a detector's own parameter block (a frozen dataclass in
the detector's file, found by the loader through the detector registry) is written with the
same helper without importing the loader.
"""

from __future__ import annotations

from dataclasses import field
from typing import Any

__all__ = ["param"]


def param(
    default: Any,
    unit: str = "",
    source: str = "",
    *,
    lo: float | None = None,
    hi: float | None = None,
    lo_open: bool = False,
    hi_open: bool = False,
    choices: tuple[str, ...] | None = None,
    doc: str = "",
) -> Any:
    """A parameter field carrying unit, provenance and its admissible range."""
    meta = {
        "unit": unit,
        "source": source,
        "lo": lo,
        "hi": hi,
        "lo_open": lo_open,
        "hi_open": hi_open,
        "choices": choices,
        "doc": doc,
    }
    if isinstance(default, (list, tuple)):
        value = tuple(default)
        return field(default=value, metadata=meta)
    return field(default=default, metadata=meta)
