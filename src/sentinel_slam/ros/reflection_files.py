"""The reflection-aware map's files: map, class layer and surfaces (`sentinel map`).

A directory holds

- ``map.yaml`` + ``map.pgm``: the map_server map (trinary), specular surfaces occupied, a
  mirror's ghosts free or unknown;
- ``reflections.yaml`` + ``reflections.pgm``: one class per cell, same size, resolution and
  origin. The YAML is itself a map_server map file (trinary, map_saver's thresholds): the grey
  values are chosen so that loaded as a map, the specular surfaces are occupied and every other
  cell free (a layer nav2's costmap can take as a second static layer). Its ``classes`` key
  names the grey value of each class; editing the layer is painting pixels with those values;
- ``surfaces.yaml``: each specular surface as a segment in the map frame (class, ends,
  normal, confidence, the cells it is drawn in, those its segment crosses, as [column, row] of
  the PGM's grid, row 0 the lowest).

Each file is written atomically (a temporary sibling renamed into place); an existing file is
refused unless forced, and all five are checked before any is written.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ..atomic import atomic_file, check_output
from ..core.grid_map import GridMap
from ..core.reflections import CLASS_CODES, ReflectionMap
from ..core.specular_surfaces import segment_cells
from ..errors import MapError
from .maps import read_pgm, write_map_file, write_pgm

__all__ = ["CLASS_VALUES", "FILES", "check_outputs", "load_reflections", "write_reflection_map"]

# PGM grey value per class. Loaded as a trinary map (occ = 1 - value / 255; occupied above
# 0.65, free below 0.196): the three specular classes are occupied, a ghost and none free.
CLASS_VALUES = {"none": 254, "glass": 0, "mirror": 40, "other_specular": 80, "ghost": 230}
FILES = ("map.yaml", "map.pgm", "reflections.yaml", "reflections.pgm", "surfaces.yaml")

_HEADER = """\
# The reflection-aware map's class layer: one class per cell of reflections.pgm (same size,
# resolution and origin as map.pgm). `classes` gives the grey value of each class:
#   none            nothing specular seen here (or nothing seen at all)
#   glass           a pane: returned beams near its normal, let the others through to real
#                   structure behind it (occupied in map.pgm)
#   mirror          a mirror's face: returned beams near its normal, folded the others; what
#                   they reported behind it is the room in front, mirrored (occupied)
#   other_specular  returned near its normal only and was seen through, but what lies behind
#                   it did not tell glass from mirror (occupied)
#   ghost           returns that came through a surface and fold back onto structure seen
#                   directly: a reflection, not a wall (free or unknown in map.pgm)
# To correct the layer, paint pixels with one of these values in any image editor; loaded as
# a map_server map, the specular classes are occupied and every other cell free.
"""


def check_outputs(directory: str | Path, force: bool) -> None:
    """Refuse before any work if one of the files exists (unless `force`)."""
    d = Path(directory)
    if d.is_dir():
        for name in FILES:
            check_output(d / name, force)


def _pixels(classes: np.ndarray) -> np.ndarray:
    px = np.full(classes.shape, CLASS_VALUES["none"], np.uint8)
    for name, code in CLASS_CODES.items():
        px[classes == code] = CLASS_VALUES[name]
    return px[::-1]


def _surface_doc(result: ReflectionMap, s) -> dict[str, Any]:
    ix0, iy0, _, _ = result.window
    def fin(v):
        return (round(float(v), 4) if math.isfinite(v) else None)
    return {
        "id": int(s.sid),
        "class": s.kind,
        "p0": [round(float(v), 4) for v in s.p0],
        "p1": [round(float(v), 4) for v in s.p1],
        "length_m": round(s.length_m, 4),
        "normal_deg": round(math.degrees(s.normal_rad), 2),
        "confidence": round(float(s.confidence), 4),
        "behind_returns": int(s.behind),
        "fold_share": fin(s.fold_share),
        "direct_share": fin(s.direct_share),
        "cells": [[int(c - ix0), int(r - iy0)] for c, r in
                  segment_cells(s, result.x0, result.y0, result.cell_m, result.window).tolist()],
    }


def write_reflection_map(result: ReflectionMap, origin: tuple[float, float],
                         directory: str | Path, force: bool = False) -> Path:
    """Write the five files into `directory` (created if missing); returns map.yaml's path.
    `origin` is the map-frame corner of the result's window's cell (0, 0)."""
    d = Path(directory)
    check_outputs(d, force)
    d.mkdir(parents=True, exist_ok=True)
    res = float(result.cell_m)
    org = (float(origin[0]), float(origin[1]), 0.0)
    path = write_map_file(GridMap(result.occupancy, res, org), d, force=force)
    write_pgm(d / "reflections.pgm", _pixels(result.classes), force=force)
    counts = {k: result.count(k) for k in CLASS_CODES}
    doc = {"image": "reflections.pgm", "mode": "trinary", "resolution": res,
           "origin": list(org), "negate": 0, "occupied_thresh": 0.65, "free_thresh": 0.196,
           "classes": dict(CLASS_VALUES), "cells": counts, "surfaces": "surfaces.yaml"}
    with atomic_file(d / "reflections.yaml", force) as f:
        f.write(_HEADER + yaml.safe_dump(doc, sort_keys=False))
    sdoc = {"frame": "map", "resolution": res, "origin": list(org),
            "surfaces": [_surface_doc(result, s) for s in result.surfaces]}
    with atomic_file(d / "surfaces.yaml", force) as f:
        f.write("# Specular surfaces as segments in the map frame (m); cells as [column, row]\n"
                "# of the map's grid (row 0 the lowest, as in the YAML's origin).\n"
                + yaml.safe_dump(sdoc, sort_keys=False, default_flow_style=None))
    return path


def load_reflections(yaml_path: str | Path) -> tuple[GridMap, np.ndarray]:
    """A class layer (reflections.yaml): its grid geometry (data: 100 specular, 0 else) and
    the class per cell as :data:`~sentinel_slam.core.reflections.CLASS_CODES` (row 0 the
    lowest). A pixel with a grey value no class has is a :class:`MapError`."""
    p = Path(yaml_path)
    try:
        doc = yaml.safe_load(p.read_text(encoding="utf-8"))
    except (OSError, yaml.YAMLError) as e:
        raise MapError(f"cannot read reflection layer {p}: {e}") from None
    if not isinstance(doc, dict) or "image" not in doc or "classes" not in doc:
        raise MapError(f"reflection layer {p} needs the keys image and classes")
    values = doc["classes"]
    if not isinstance(values, dict) or set(values) != set(CLASS_CODES):
        raise MapError(f"reflection layer {p}: classes must name {', '.join(CLASS_CODES)}")
    shade = read_pgm(p.parent / str(doc["image"]))[::-1]
    grey = np.rint(shade * 255.0).astype(np.int64)
    classes = np.full(grey.shape, 255, np.uint8)
    for name, v in values.items():
        classes[grey == int(v)] = CLASS_CODES[name]
    if (classes == 255).any():
        bad = sorted(set(np.unique(grey[classes == 255]).tolist()))[:5]
        raise MapError(f"reflection layer {p}: grey values {bad} are no class "
                       f"(classes: {values})")
    try:
        res = float(doc["resolution"])
        origin = tuple(float(v) for v in doc["origin"])
    except (KeyError, TypeError, ValueError):
        raise MapError(f"reflection layer {p}: bad resolution or origin") from None
    if not res > 0 or len(origin) != 3:
        raise MapError(f"reflection layer {p}: bad resolution or origin")
    spec = np.isin(classes, [CLASS_CODES[k] for k in ("glass", "mirror", "other_specular")])
    return GridMap(np.where(spec, 100, 0).astype(np.int8), res, origin), classes
