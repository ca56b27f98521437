"""Optical materials: what a ray of one sensor band does when it meets a surface.

A material holds one `BandOptics` per sensor band (`lidar785`, `ir850`, `visible`). Each band gives
the probabilities of the five outcomes of an interaction as piecewise-linear functions of the
angle of incidence (0 = normal), read from a YAML library (`materials/default.yaml` documents every
value and its source). Outcomes are sampled per interaction, so a ray can transmit through one pane,
fold at a mirror and return from a wall: the physics lives in data, not in per-scenario code.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ..errors import WorldError

__all__ = [
    "BANDS",
    "OUTCOMES",
    "BandOptics",
    "BeamEvent",
    "Material",
    "MaterialLibrary",
    "load_materials",
]

BANDS = ("lidar785", "ir850", "visible")
# Order of the sampled outcomes; index i of a cumulative table is outcome OUTCOMES[i].
OUTCOMES = ("diffuse", "transmit", "specular", "scatter", "drop")
_ANGLE_STEP_DEG = 0.25  # sampling lookup-table resolution (knots stay exact)


class BeamEvent(enum.IntEnum):
    """What a ray did at the first surface it met (stored per beam as int8).

    NO_HIT: nothing within the sensor's range (a correct no-return).
    DIFFUSE: a true return from the first surface (the range is right up to noise).
    TRANSMIT: passed through (glass, acrylic); the range, if any, comes from something behind.
    SPECULAR: folded at a mirror-like surface; the range is the folded path length (a ghost).
    SCATTER: a spurious range between the sensor and the surface (foil multipath).
    DROP: the surface returned nothing (no return although something is there).
    BELOW_MIN: a true surface closer than the sensor's physical minimum range (no return).
    """

    NO_HIT = 0
    DIFFUSE = 1
    TRANSMIT = 2
    SPECULAR = 3
    SCATTER = 4
    DROP = 5
    BELOW_MIN = 6


# Sampled outcome index -> BeamEvent
OUTCOME_EVENTS = np.array(
    [BeamEvent.DIFFUSE, BeamEvent.TRANSMIT, BeamEvent.SPECULAR, BeamEvent.SCATTER, BeamEvent.DROP],
    dtype=np.int8,
)


@dataclass(frozen=True, eq=False)
class BandOptics:
    """Behaviour of one material in one sensor band.

    `probs` is (n_knots, 5) over `angles_deg` (incidence, degrees, 0..90), columns in OUTCOMES
    order, each row summing to 1. `sigma_scale` multiplies the sensor's own range/depth noise;
    noise also grows as 1/cos(theta)^`sigma_cos_power` (capped at `sigma_cos_cap`).
    `scatter_range` is the spurious range as a fraction [lo, hi] of the true distance.
    `fade_m` = (start, end): the drop probability rises linearly to 1 between these ranges
    (weak returns from dark surfaces); None = no range dependence within the sensor's range.
    """

    angles_deg: np.ndarray
    probs: np.ndarray
    sigma_scale: float = 1.0
    sigma_cos_power: float = 1.0
    sigma_cos_cap: float = 3.0
    scatter_range: tuple[float, float] = (0.0, 1.0)
    fade_m: tuple[float, float] | None = None
    source: str = ""
    cdf_table: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        grid = np.arange(0.0, 90.0 + _ANGLE_STEP_DEG / 2, _ANGLE_STEP_DEG)
        p = np.stack([np.interp(grid, self.angles_deg, self.probs[:, k]) for k in range(5)], 1)
        p /= p.sum(axis=1, keepdims=True)
        object.__setattr__(self, "cdf_table", np.cumsum(p, axis=1)[:, :4].copy())

    def probabilities(self, theta_rad: np.ndarray | float) -> np.ndarray:
        """Outcome probabilities (..., 5) at incidence angles `theta_rad` (exact interpolation)."""
        deg = np.degrees(np.clip(np.abs(np.asarray(theta_rad, dtype=np.float64)), 0, math.pi / 2))
        return np.stack([np.interp(deg, self.angles_deg, self.probs[:, k]) for k in range(5)], -1)

    def sample(
        self, theta_rad: np.ndarray, dist_m: np.ndarray, u: np.ndarray
    ) -> np.ndarray:
        """Outcome index (0..4 in OUTCOMES order) for uniforms `u` at incidence/range."""
        idx = np.rint(np.degrees(np.abs(theta_rad)) / _ANGLE_STEP_DEG).astype(np.intp)
        np.clip(idx, 0, self.cdf_table.shape[0] - 1, out=idx)
        cdf = self.cdf_table[idx]
        if self.fade_m is not None:
            # Weak returns: scale the non-drop outcomes by (1 - p_fade); drop (last) takes the rest.
            lo, hi = self.fade_m
            p_fade = np.clip((np.asarray(dist_m) - lo) / (hi - lo), 0.0, 1.0)
            cdf = cdf * (1.0 - p_fade)[:, None]
        return (u[:, None] >= cdf).sum(axis=1).astype(np.int8)

    def sigma_factor(self, theta_rad: np.ndarray) -> np.ndarray:
        """Noise multiplier at incidence `theta_rad`: sigma_scale / cos(theta)^p, capped."""
        c = np.maximum(np.cos(theta_rad), 1e-6) ** self.sigma_cos_power
        return self.sigma_scale * np.minimum(1.0 / c, self.sigma_cos_cap)


@dataclass(frozen=True, eq=False)
class Material:
    """A named surface material with its behaviour per sensor band."""

    name: str
    bands: dict[str, BandOptics]
    failure_surface: bool
    description: str = ""
    variants: dict[str, BandOptics] = field(default_factory=dict)

    def band(self, band: str, variant: str = "") -> BandOptics:
        """Optics in `band`; `variant` (e.g. 'paper') selects `band@variant` when defined."""
        if variant and f"{band}@{variant}" in self.variants:
            return self.variants[f"{band}@{variant}"]
        try:
            return self.bands[band]
        except KeyError:
            raise WorldError(f"material {self.name!r} has no optics for band {band!r}") from None


@dataclass(frozen=True, eq=False)
class MaterialLibrary:
    """Materials by name; index order is stable (used as the material id in ray bookkeeping)."""

    materials: dict[str, Material]
    source: str = ""

    def __getitem__(self, name: str) -> Material:
        try:
            return self.materials[name]
        except KeyError:
            known = ", ".join(sorted(self.materials))
            raise WorldError(f"unknown material {name!r} (known: {known})") from None

    def __contains__(self, name: str) -> bool:
        return name in self.materials

    @property
    def names(self) -> list[str]:
        return list(self.materials)

    def index(self, name: str) -> int:
        self[name]
        return self.names.index(name)


def _num(v: Any, key: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
        raise WorldError(f"{key}: expected a finite number, got {v!r}")
    return float(v)


def _parse_band(d: Any, key: str) -> BandOptics:
    if not isinstance(d, dict):
        raise WorldError(f"{key}: expected a mapping")
    allowed = {"angles_deg", "sigma_scale", "sigma_cos_power", "sigma_cos_cap", "scatter_range",
               "fade_m", "source", *OUTCOMES}
    for k in d:
        if k not in allowed:
            raise WorldError(f"{key}.{k}: unknown key (allowed: {', '.join(sorted(allowed))})")
    angles = d.get("angles_deg", [0.0, 90.0])
    if not isinstance(angles, list) or not angles:
        raise WorldError(f"{key}.angles_deg: expected a non-empty list")
    a = np.array([_num(x, f"{key}.angles_deg") for x in angles])
    if a[0] != 0.0 or a[-1] != 90.0 or np.any(np.diff(a) <= 0):
        raise WorldError(f"{key}.angles_deg: must increase strictly from 0 to 90")
    cols = []
    for name in OUTCOMES:
        v = d.get(name, 0.0)
        vals = v if isinstance(v, list) else [v] * len(a)
        if len(vals) != len(a):
            raise WorldError(f"{key}.{name}: {len(vals)} values for {len(a)} angles")
        col = np.array([_num(x, f"{key}.{name}") for x in vals])
        if np.any(col < 0) or np.any(col > 1):
            raise WorldError(f"{key}.{name}: probabilities must lie in [0, 1]")
        cols.append(col)
    probs = np.stack(cols, 1)
    sums = probs.sum(1)
    bad = np.flatnonzero(np.abs(sums - 1.0) > 1e-6)
    if bad.size:
        i = int(bad[0])
        raise WorldError(f"{key}: outcome probabilities sum to {sums[i]:.4f} at "
                         f"{a[i]:g} deg (must be 1)")
    sr = d.get("scatter_range", [0.0, 1.0])
    if not (isinstance(sr, list) and len(sr) == 2):
        raise WorldError(f"{key}.scatter_range: expected [lo, hi]")
    lo, hi = _num(sr[0], f"{key}.scatter_range"), _num(sr[1], f"{key}.scatter_range")
    if not 0 <= lo <= hi <= 1:
        raise WorldError(f"{key}.scatter_range: need 0 <= lo <= hi <= 1")
    fade = d.get("fade_m")
    if fade is not None:
        if not (isinstance(fade, list) and len(fade) == 2):
            raise WorldError(f"{key}.fade_m: expected [start, end]")
        fade = (_num(fade[0], f"{key}.fade_m"), _num(fade[1], f"{key}.fade_m"))
        if not 0 <= fade[0] < fade[1]:
            raise WorldError(f"{key}.fade_m: need 0 <= start < end")
    scale = _num(d.get("sigma_scale", 1.0), f"{key}.sigma_scale")
    power = _num(d.get("sigma_cos_power", 1.0), f"{key}.sigma_cos_power")
    cap = _num(d.get("sigma_cos_cap", 3.0), f"{key}.sigma_cos_cap")
    if scale < 0 or power < 0 or cap < 1:
        raise WorldError(f"{key}: sigma_scale and sigma_cos_power must be >= 0, sigma_cos_cap >= 1")
    return BandOptics(a, probs, scale, power, cap, (lo, hi), fade, str(d.get("source", "")))


def parse_materials(doc: Any, source: str = "") -> MaterialLibrary:
    """Build a library from a parsed YAML document (`{materials: {name: {...}}}`)."""
    if not isinstance(doc, dict) or not isinstance(doc.get("materials"), dict):
        raise WorldError(f"{source or 'materials'}: expected a top-level 'materials' mapping")
    mats: dict[str, Material] = {}
    for name, m in doc["materials"].items():
        key = f"materials.{name}"
        if not isinstance(m, dict):
            raise WorldError(f"{key}: expected a mapping")
        bands: dict[str, BandOptics] = {}
        variants: dict[str, BandOptics] = {}
        for k, v in m.items():
            if k in ("description", "failure_surface", "notes"):
                continue
            base = k.split("@", 1)[0]
            if base not in BANDS:
                raise WorldError(f"{key}.{k}: unknown band (known: {', '.join(BANDS)})")
            (variants if "@" in k else bands)[k] = _parse_band(v, f"{key}.{k}")
        for b in BANDS:
            if b not in bands:
                raise WorldError(f"{key}: missing band {b!r}")
        fs = m.get("failure_surface", False)
        if not isinstance(fs, bool):
            raise WorldError(f"{key}.failure_surface: expected true or false")
        mats[str(name)] = Material(str(name), bands, fs, str(m.get("description", "")), variants)
    return MaterialLibrary(mats, source)


_CACHE: dict[str, MaterialLibrary] = {}


def load_materials(path: str | Path | None = None) -> MaterialLibrary:
    """Load a material library file; None or 'default' = the shipped `materials/default.yaml`."""
    if path is None or str(path) == "default":
        if "default" not in _CACHE:
            text = resources.files(__package__).joinpath("materials/default.yaml").read_text()
            _CACHE["default"] = parse_materials(yaml.safe_load(text), "materials/default.yaml")
        return _CACHE["default"]
    p = Path(path)
    try:
        doc = yaml.safe_load(p.read_text())
    except OSError as exc:
        raise WorldError(f"cannot read material file {p}: {exc.strerror or exc}") from None
    except yaml.YAMLError as exc:
        first = str(exc).splitlines()[0]
        raise WorldError(f"material file {p} is not valid YAML: {first}") from None
    return parse_materials(doc, str(p))
