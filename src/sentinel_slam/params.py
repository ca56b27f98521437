"""SENTINEL parameters: nested frozen dataclasses with the paper's defaults.

Every number of the method lives here, with its unit and where it comes from; a detector's
own block lives in the detector's file and joins ``detection`` through the detector registry
(:func:`detection_class`), so files, overrides, dumps and the reference include it. One YAML
file in ROS 2 parameter-file form (``sentinel: {ros__parameters: {...}}``) serves the library,
the CLI and a ROS 2 launch. Loading never clamps or "fixes" a value: an unknown key, a wrong
type or an out-of-range value raises :class:`~sentinel_slam.errors.ParameterError` naming the key.

A file may be partial: missing keys take the defaults of the profile the file names
(the shipping default, ``deployment``, if it names none).
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import types
import typing
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from .errors import ParameterError
from .param_blocks import (
    AdaptationParams,
    CrossModalParams,
    DeskewParams,
    ExtrinsicParams,
    FusionParams,
    GateParams,
    GeometricParams,
    LiveParams,
    ReflectionParams,
    SessionMapParams,
    TopicParams,
    WatchdogParams,
)
from .paramfields import param

__all__ = [
    "BEAM_SUITE",
    "DEFAULT_PROFILE",
    "PROFILES",
    "AdaptationParams",
    "CrossModalParams",
    "DeskewParams",
    "DetectionParams",
    "ExtrinsicParams",
    "FusionParams",
    "GateParams",
    "GeometricParams",
    "LiveParams",
    "Params",
    "ReflectionParams",
    "SessionMapParams",
    "TopicParams",
    "WatchdogParams",
    "describe_detectors",
    "detection_class",
    "detector_switches",
    "dump_params",
    "get_profile",
    "load_params",
    "mask_sources",
    "masking_detectors",
    "params_from_dict",
    "params_from_yaml",
    "params_to_dict",
    "running_maskers",
]

NODE_NAME = "sentinel"


# The field helper every block uses (detectors' own blocks too).
_p = param


@dataclass(frozen=True)
class DetectionParams:
    """In-scan detection: where in the scan the failure is. Every detector below has its own
    `enabled`; without a map the paper profile runs none, with one the map-aware suite."""

    # The numbers every detector shares. The `detection` block of a parameter set is a
    # subclass made from the detector registry (:func:`detection_class`): one block per
    # registered detector (its own dataclass, in its file) plus `reflections`.

    range_sigma_m: float = _p(0.01, "m", "RPLidar A2 (1 cm, as the mvsim simulator models it)",
                              lo=0.0, lo_open=True, doc="range noise floor of a diffuse surface")
    range_sigma_rel: float = _p(0.01, "-", "RPLidar datasheets: < 1 % of range",
                                lo=0.0, doc="range noise = max(floor, rel x range)")
    n_sigma: float = _p(3.0, "-", "3 sigma", lo=0.0, lo_open=True,
                        doc="a residual beyond n_sigma x its noise is a detection")
    min_error_m: float = _p(0.05, "m", "slam_toolbox's default map resolution (one cell)",
                            lo=0.0, doc="a beam is flagged only when its error also exceeds "
                                        "this: a smaller one moves no return out of its cell")
    object_min_beams: int = _p(3, "beams", "a person spans 2-3 beams of a 1 deg scanner at "
                               "10 m and 20 or more of a 0.2 deg one; foil's spurious ranges are "
                               "independent per beam, three on one surface are rare", lo=0,
                               doc="a return short of what the map or the earlier views expect "
                                   "that is one of at least this many consecutive short "
                                   "returns on one surface is an object they lack (a person, a "
                                   "chair, a door leaf, a pane the map missed), not a sensor "
                                   "failure: never flagged by the map or flicker tests; 0 "
                                   "flags every short return")
    object_break_angle_rad: float = _p(0.1745, "rad", "adaptive breakpoint detector (Borges "
                                       "and Aldon 2004): 10 deg", lo=0.0, lo_open=True,
                                       hi=1.5,
                                       doc="consecutive returns lie on one surface when the "
                                           "gap between them is below what a surface seen "
                                           "at this grazing angle leaves, plus n_sigma range "
                                           "noise")


# The order of the detection blocks in a parameter file, as earlier versions wrote them (kept
# so that files, the dump and the reference read the same); `reflections` is the mapping's
# block, not a detector. A detector not named here follows, in registry order.
_DETECTION_LAYOUT = ("sector", "beam_cross", "map", "ghost", "localizability", "evidence",
                     "mirror", "flicker", "reflections", "scan_mirror", "scan_glass")
_DETECTION_FIXED: dict[str, type] = {"reflections": ReflectionParams}
_detection_classes: dict[tuple[Any, ...], type] = {}


def detection_class() -> type:
    """The `detection` block's class for the detectors registered now: :class:`DetectionParams`
    plus one field per detector (its ``parameters`` dataclass, named by the detector)."""
    from .core.detectors.registry import entries, registry_key

    key = registry_key()
    cls = _detection_classes.get(key)
    if cls is not None:
        return cls
    blocks = {e.name: e.parameters for e in entries()}
    taken = {f.name for f in dataclasses.fields(DetectionParams)} | set(_DETECTION_FIXED)
    clash = sorted(taken & set(blocks))
    if clash:
        raise ValueError(f"detector {clash[0]!r}: its name is a key of the detection block")
    every = {**blocks, **_DETECTION_FIXED}
    order = [n for n in _DETECTION_LAYOUT if n in every] + \
        [n for n in blocks if n not in _DETECTION_LAYOUT]
    cls = dataclasses.make_dataclass(
        "DetectionParams",
        [(n, every[n], field(default_factory=every[n])) for n in order],
        bases=(DetectionParams,), frozen=True)
    cls.__module__ = __name__
    cls.__doc__ = DetectionParams.__doc__
    _detection_classes[key] = cls
    return cls


def _default_detection() -> DetectionParams:
    return detection_class()()


def _detection_from_values(values: tuple[tuple[str, Any], ...]) -> DetectionParams:
    """Unpickling: the block rebuilt in this process's class (the class is made per process
    from the registry, so pickle cannot name it)."""
    cls = detection_class()
    names = {f.name for f in dataclasses.fields(cls)}
    missing = [k for k, _ in values if k not in names]
    if missing:
        raise ValueError(f"detector {missing[0]!r} is not registered in this process")
    return cls(**dict(values))


def _reduce_detection(self: DetectionParams) -> tuple[Any, ...]:
    return (_detection_from_values,
            (tuple((f.name, getattr(self, f.name)) for f in dataclasses.fields(self)),))


DetectionParams.__reduce__ = _reduce_detection  # type: ignore[method-assign,assignment]


@dataclass(frozen=True)
class Params:
    profile: str = _p("paper", doc="the profile this file was made from")
    calibration: str = _p("", source="sentinel calibrate",
                          doc="empty = the profile's values; else what they were learned from")
    topics: TopicParams = field(default_factory=TopicParams)
    geometric: GeometricParams = field(default_factory=GeometricParams)
    cross_modal: CrossModalParams = field(default_factory=CrossModalParams)
    extrinsic: ExtrinsicParams = field(default_factory=ExtrinsicParams)
    watchdog: WatchdogParams = field(default_factory=WatchdogParams)
    adaptation: AdaptationParams = field(default_factory=AdaptationParams)
    fusion: FusionParams = field(default_factory=FusionParams)
    gate: GateParams = field(default_factory=GateParams)
    detection: DetectionParams = field(default_factory=_default_detection)
    deskew: DeskewParams = field(default_factory=DeskewParams)
    live: LiveParams = field(default_factory=LiveParams)
    session_map: SessionMapParams = field(default_factory=SessionMapParams)

    @property
    def profile_label(self) -> str:
        """The profile name for outputs: ``deployment``, or ``deployment+calibrated``."""
        return f"{self.profile}+calibrated" if self.calibration else self.profile

    def replace(self, **changes: Any) -> Params:
        return dataclasses.replace(self, **changes)

    def with_detectors(self, *names: str) -> Params:
        """A copy with the named detectors on, with or without a map (``enabled: true``, and
        ``without_map: true`` where the block has it), validated."""
        values: dict[str, Any] = {}
        for n in names:
            values[f"detection.{n}.enabled"] = True
            if hasattr(getattr(self.detection, n, None), "without_map"):
                values[f"detection.{n}.without_map"] = True
        return self.with_values(values)

    def with_values(self, values: dict[str, Any]) -> Params:
        """Return a copy with dotted keys overridden, e.g. {"gate.pass_above": 0.7}, validated."""
        d = params_to_dict(self)
        for dotted, v in values.items():
            node = d
            parts = dotted.split(".")
            for i, part in enumerate(parts[:-1]):
                if part not in node or not isinstance(node[part], dict):
                    prefix = "".join(x + "." for x in parts[:i])
                    siblings = [k for k, x in node.items() if isinstance(x, dict)]
                    raise ParameterError(_unknown(prefix, ".".join(parts[i:]), siblings))
                node = node[part]
            node[parts[-1]] = v
        return params_from_dict(d, base=self)


def _deployment() -> Params:
    """Real buildings: the paper's method with its arena-bound constants made
    scale-free; every value not set here is the paper's. The shipping default.

    - s uses var(ln b), which does not change when a room of the same shape is bigger, with
      rel_var_max = var_max x median var(ln b) / median var(b) over the clean simulated paper
      arena = 2.0 x 0.390 / 0.246 = 3.17 when the profile was made, 2.0 x 0.397 / 0.261 = 3.05
      with today's simulator (benchmarks/bench_real_buildings.py --derive): the paper's var_max
      expressed in the scan's own scale, so the paper's clean arena keeps the paper's median s.
      3.2 stays: 5 % above today's value, the larger limit is the safer side for buildings
      nobody has measured (every scan's s is a little higher, so fewer clean scans fail).
    - watchdog timeout = max(1 s, 10 nominal periods): the paper's 1 s at its 10 Hz LiDAR,
      identical there, and no dropout between every pair of scans of a 3 s recording.
    - gate hysteresis as the paper's time constants, 0.5 s to reject and 1.0 s to restore (its
      5 and 10 frames at 10 Hz, identical there), at least 2 frames: a 3 s recording needs 2
      good scans (6 s) to leave REJECT, not 10 (30 s).
    - the map-less detectors (evidence grid, mirror symmetry, flicker) are on: they run only
      without a reference map (with one the map-aware detectors decide), and their false
      alarms through `sentinel score` stay under 1 % of valid beams on clean simulated bags
      (arena 0.26 % / 0.23 %, office 0.92 % / 0.43 %, trials 0 / 1) and on the real
      buildings (0.12 % / 0.22 %), the rule for making them the default. In the default gate
      mode their flags do not change /scan_adapted (CSV, /diagnostics, /sentinel/beams);
      they cost ~3-5 ms CPU per 1800-beam scan compiled.
    - the single-scan cues (a pane's square-on patch with see-through on both sides, a
      mirror's fold symmetry) are on, by the same rule and one more: precision >= 0.90 on
      every simulated failure run through `sentinel score` (glass 0.94 arena / 1.00 office,
      mirror 1.00 / 0.97) and together at most 0.15 % of the real buildings' valid beams
      (benchmarks/bench_single_scan.py). They need no pose; they cost 0.2-0.5 ms (glass) and
      0.7-2.8 ms (mirror) CPU per 1800-beam scan on the loaded development machine.
    - with a reference map (--map) the map-aware detectors run instead, as in the paper
      profile: the map test and the ghost test (they need the map), the per-beam cross-modal
      agreement and the sector score (both only with a map: ``without_map: false``).
    """
    d = _default_detection()
    on = {n: dataclasses.replace(getattr(d, n), enabled=True)
          for n in _DEPLOYMENT_DETECTORS if hasattr(d, n)}
    return Params(
        profile="deployment",
        geometric=GeometricParams(variance_model="log", rel_var_max=3.2),
        watchdog=WatchdogParams(timeout_periods=10.0),
        gate=GateParams(reject_after_s=0.5, restore_after_s=1.0),
        detection=dataclasses.replace(d, **on),
    )


# The detectors the deployment profile switches on (see :func:`_deployment`).
_DEPLOYMENT_DETECTORS = ("evidence", "mirror", "flicker", "scan_mirror", "scan_glass")


class _Profiles(Mapping[str, "Params"]):
    """The built-in profiles by name, made for the detectors registered now (a detector
    registered later gets its block, at its defaults, in every profile)."""

    _made: dict[tuple[Any, ...], dict[str, Params]] = {}  # noqa: RUF012 (one cache)

    def _all(self) -> dict[str, Params]:
        from .core.detectors.registry import registry_key

        key = registry_key()
        got = self._made.get(key)
        if got is None:
            got = {"paper": Params(), "deployment": _deployment()}
            self._made[key] = got
        return got

    # the names without making the profiles (a help text lists them: no detector imported)
    _names = ("paper", "deployment")

    def __getitem__(self, name: str) -> Params:
        if name not in self._names:
            raise KeyError(name)
        return self._all()[name]

    def __contains__(self, name: object) -> bool:
        return name in self._names

    def __iter__(self) -> Iterator[str]:
        return iter(self._names)

    def __len__(self) -> int:
        return len(self._names)


PROFILES: Mapping[str, Params] = _Profiles()

# The per-beam suite one switch turned on in earlier versions (``detection.enabled``).
BEAM_SUITE = ("sector", "beam_cross", "map", "ghost")
DEFAULT_PROFILE = "deployment"


_MOVED = {"SectorParams", "BeamCrossParams", "MapConsistencyParams", "GhostParams",
          "LocalizabilityParams", "EvidenceParams", "MirrorParams", "FlickerParams",
          "ScanMirrorParams", "ScanGlassParams"}


def __getattr__(name: str) -> Any:
    """A detector's parameter block by its class name (they live in the detectors' files)."""
    if name in _MOVED:
        from .core.detectors.registry import entries

        for e in entries():
            if e.parameters.__name__ == name:
                return e.parameters
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def get_profile(name: str) -> Params:
    try:
        return PROFILES[name]
    except KeyError:
        known = ", ".join(sorted(PROFILES))
        raise ParameterError(f"unknown profile '{name}' (known: {known})") from None


# --------------------------------------------------------------------------- conversion


def params_to_dict(p: Any) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for f in dataclasses.fields(p):
        v = getattr(p, f.name)
        if dataclasses.is_dataclass(v):
            out[f.name] = params_to_dict(v)
        elif isinstance(v, tuple):
            out[f.name] = list(v)
        else:
            out[f.name] = v
    return out


_hints_cache: dict[type, dict[str, Any]] = {}


def _hints(cls: type) -> dict[str, Any]:
    """The fields' types; the `detection` block's is the class of the registry now."""
    if cls not in _hints_cache:
        _hints_cache[cls] = typing.get_type_hints(cls)
    hints = _hints_cache[cls]
    if DetectionParams in hints.values():
        det = detection_class()
        hints = {k: det if h is DetectionParams else h for k, h in hints.items()}
    return hints



def _coerce(key: str, value: Any, hint: Any, meta: Any) -> Any:
    origin = typing.get_origin(hint)
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise ParameterError(f"parameter '{key}' must be a list of numbers, got {value!r}")
        default = meta.get("_default")
        if default is not None and len(value) != len(default):
            raise ParameterError(
                f"parameter '{key}' must have {len(default)} elements, got {len(value)}"
            )
        return tuple(_coerce(f"{key}[{i}]", x, float, {}) for i, x in enumerate(value))
    if isinstance(hint, types.UnionType) or origin is typing.Union:
        raise TypeError(f"union parameter types are not supported ({key})")
    if hint is bool:
        if not isinstance(value, bool):
            raise ParameterError(f"parameter '{key}' must be true or false, got {value!r}")
        return value
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ParameterError(f"parameter '{key}' must be an integer, got {value!r}")
        return value
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParameterError(f"parameter '{key}' must be a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise ParameterError(f"parameter '{key}' must be finite, got {value!r}")
        return value
    if hint is str:
        if not isinstance(value, str):
            raise ParameterError(f"parameter '{key}' must be a string, got {value!r}")
        return value
    raise TypeError(f"unsupported parameter type {hint!r} for {key}")


def _check_range(key: str, value: Any, meta: Any) -> None:
    choices = meta.get("choices")
    if choices is not None and value not in choices:
        raise ParameterError(
            f"parameter '{key}' must be one of {', '.join(choices)}, got {value!r}"
        )
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        lo, hi = meta.get("lo"), meta.get("hi")
        if lo is not None and (value <= lo if meta.get("lo_open") else value < lo):
            op = ">" if meta.get("lo_open") else ">="
            raise ParameterError(f"parameter '{key}' must be {op} {lo}, got {value!r}")
        if hi is not None and (value >= hi if meta.get("hi_open") else value > hi):
            op = "<" if meta.get("hi_open") else "<="
            raise ParameterError(f"parameter '{key}' must be {op} {hi}, got {value!r}")


# Keys of earlier versions: what to write instead (one line, the key named).
RETIRED: dict[str, str] = {
    "detection.enabled": "each detector has its own enabled now; for what 'true' did, write "
                         "detection.sector.without_map: true and "
                         "detection.beam_cross.without_map: true (the map and ghost tests run "
                         "whenever a map is given); for 'false' delete the line; sentinel "
                         "params --dump lists what is on",
}


def _all_keys(cls: type | None = None, prefix: str = "") -> list[str]:
    cls = Params if cls is None else cls
    out: list[str] = []
    for f in dataclasses.fields(cls):
        hint = _hints(cls)[f.name]
        if dataclasses.is_dataclass(hint):
            out.extend(_all_keys(hint, f"{prefix}{f.name}."))
        else:
            out.append(prefix + f.name)
    return out


def _unknown(prefix: str, key: str, siblings: list[str]) -> str:
    """The message for an unknown key: what replaced it if it was retired, else the nearest
    known key (in its block first, then anywhere)."""
    dotted = prefix + key
    if dotted in RETIRED:
        return f"parameter '{dotted}' is retired: {RETIRED[dotted]}"
    near = [] if "." in key else difflib.get_close_matches(key, siblings, n=1, cutoff=0.6)
    if near:
        return f"unknown parameter '{dotted}'; did you mean '{prefix}{near[0]}'?"
    keys = _all_keys()
    near = difflib.get_close_matches(dotted, keys, n=1, cutoff=0.6)
    if not near:  # the same leaf name in another block (gate.alpha -> geometric.alpha)
        near = [k for k in keys if k.rsplit(".", 1)[-1] == key][:1]
    if near:
        return f"unknown parameter '{dotted}'; did you mean '{near[0]}'?"
    return f"unknown parameter '{dotted}'"


def _build(cls: type, data: Any, base: Any, prefix: str) -> Any:
    if not isinstance(data, dict):
        raise ParameterError(f"parameter '{prefix.rstrip('.')}' must be a mapping, got {data!r}")
    hints = _hints(cls)
    names = {f.name: f for f in dataclasses.fields(cls)}
    for k in data:
        if k not in names:
            raise ParameterError(_unknown(prefix, str(k), list(names)))
    kwargs: dict[str, Any] = {}
    for name, f in names.items():
        key = prefix + name
        hint = hints[name]
        block = dataclasses.is_dataclass(hint)
        current = getattr(base, name, None)
        if block and current is None:
            current = hint()  # a block the base lacks: made before its detector was registered
        if name not in data:
            # a base made for another registry: its values in this registry's block
            kwargs[name] = current if not block or type(current) is hint else \
                _build(hint, {}, current, key + ".")
            continue
        value = data[name]
        if dataclasses.is_dataclass(hint):
            kwargs[name] = _build(hint, value, current, key + ".")
            continue
        meta = dict(f.metadata)
        meta["_default"] = f.default if isinstance(f.default, tuple) else None
        v = _coerce(key, value, hint, meta)
        _check_range(key, v, meta)
        kwargs[name] = v
    return cls(**kwargs)


def _mask_blocks(p: Params) -> list[str]:
    """Names of the detection blocks that can mask (they have `enabled` and `mask`)."""
    return [f.name for f in dataclasses.fields(p.detection)
            if dataclasses.is_dataclass(getattr(p.detection, f.name))
            and hasattr(getattr(p.detection, f.name), "enabled")
            and hasattr(getattr(p.detection, f.name), "mask")]


def masking_detectors(p: Params) -> list[str]:
    """The detectors whose flags make the per-beam mask (enabled and mask on), in field
    order: what ``gate.mode: mask`` removes from the published scan."""
    return [n for n in _mask_blocks(p)
            if getattr(p.detection, n).enabled and getattr(p.detection, n).mask]


def mask_sources(p: Params) -> str:
    """The masking detectors in words, grouped by when they run: 'beam_cross, map, ghost
    (with a map); evidence, mirror, flicker (without a map)'; "" when none masks."""
    when = dict(detector_switches(p))
    groups: dict[str, list[str]] = {}
    for name in masking_detectors(p):
        setting = when[name].split(",")[0]
        key = {"needs a map": "with a map", "with a map": "with a map",
               "without a map": "without a map"}.get(setting, "always")
        groups.setdefault(key, []).append(name)
    return "; ".join(", ".join(ns) + ("" if k == "always" else f" ({k})")
                     for k, ns in groups.items())


def running_maskers(p: Params, with_map: bool) -> list[str]:
    """The masking detectors that run in this map setting (with a reference map or not)."""
    when = dict(detector_switches(p))
    skip = ("without a map",) if with_map else ("needs a map", "with a map")
    return [n for n in masking_detectors(p) if not when[n].startswith(skip)]


def detector_switches(p: Params) -> list[tuple[str, str]]:
    """(detector, when it runs) for every detection block with an `enabled`: "off",
    "always", "without a map", "with a map" or "needs a map"; field order."""
    from .core.detectors.registry import map_only as _map_only

    map_only = _map_only()
    out: list[tuple[str, str]] = []
    for f in dataclasses.fields(p.detection):
        b = getattr(p.detection, f.name)
        if not dataclasses.is_dataclass(b) or not hasattr(b, "enabled"):
            continue
        if not b.enabled:
            when = "off"
        elif f.name in map_only:
            when = "needs a map"
        elif getattr(b, "when_map", True) is False:
            when = "without a map"
        elif getattr(b, "without_map", True) is False:
            when = "with a map"
        else:
            when = "always"
        masks = getattr(b, "mask", None)
        if b.enabled and masks is not None:
            when += ", masks" if masks else ", flags only"
        out.append((f.name, when))
    return out


def _check_cross(p: Params) -> None:
    if not p.gate.reject_below < p.gate.pass_above:
        raise ParameterError(
            f"parameter 'gate.reject_below' ({p.gate.reject_below}) must be below "
            f"'gate.pass_above' ({p.gate.pass_above})"
        )
    g = p.geometric
    if g.override_range_limits and not g.r_min < g.r_max:
        raise ParameterError(
            f"parameter 'geometric.r_min' ({g.r_min}) must be below 'geometric.r_max' ({g.r_max})"
        )
    if p.gate.mode == "mask" and not masking_detectors(p):
        raise ParameterError("parameter 'gate.mode' is 'mask' but no detector that masks is "
                             "enabled: set detection.<name>.enabled and .mask true for one of "
                             + ", ".join(_mask_blocks(p)))
    if p.cross_modal.depth_window % 2 != 1:
        raise ParameterError(
            f"parameter 'cross_modal.depth_window' must be odd, got {p.cross_modal.depth_window}"
        )


def params_from_dict(data: Any, base: Params | None = None) -> Params:
    """Build Params from the ``ros__parameters`` mapping. Missing keys come from the profile
    the mapping names (or from `base` when given and the mapping names none)."""
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ParameterError("parameters must be a mapping of names to values")
    if "profile" in data:
        prof = data["profile"]
        if not isinstance(prof, str):
            raise ParameterError(f"parameter 'profile' must be a string, got {prof!r}")
        start = get_profile(prof)
    else:
        start = base if base is not None else get_profile(DEFAULT_PROFILE)
    p = _build(Params, data, start, "")
    _check_cross(p)
    return p


def params_from_yaml(text: str, origin: str = "<string>") -> Params:
    """Parse a ROS 2 parameter file's text."""
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" line {mark.line + 1}" if mark is not None else ""
        raise ParameterError(f"{origin}:{where} is not valid YAML") from None
    if doc is None:
        return get_profile(DEFAULT_PROFILE)
    if not isinstance(doc, dict):
        raise ParameterError(f"{origin}: expected 'sentinel: {{ros__parameters: ...}}'")
    node_keys = [k for k in doc if k in (NODE_NAME, "/" + NODE_NAME, "/**")]
    extra = [k for k in doc if k not in node_keys]
    if extra:
        raise ParameterError(f"{origin}: unknown top-level key '{extra[0]}' (expected 'sentinel')")
    merged: dict[str, Any] = {}
    for k in node_keys:
        node = doc[k]
        if not isinstance(node, dict) or set(node) - {"ros__parameters"}:
            raise ParameterError(f"{origin}: '{k}' must hold exactly 'ros__parameters'")
        merged.update(node.get("ros__parameters") or {})
    try:
        return params_from_dict(merged)
    except ParameterError as exc:
        raise ParameterError(f"{origin}: {exc}") from None


def load_params(path: str | Path | None) -> Params:
    """Load a parameter file; None gives the shipping default profile."""
    if path is None:
        return get_profile(DEFAULT_PROFILE)
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ParameterError(f"parameter file not found: {path}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ParameterError(f"cannot read parameter file {path}: {exc}") from None
    return params_from_yaml(text, origin=str(path))


# --------------------------------------------------------------------------- dumping


def _fmt(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        r = repr(v)
        # YAML 1.1 (PyYAML, ROS 2) needs a dot to read a float, and ROS 2 types a parameter
        # from its literal: 2 would be an integer.
        if "e" in r and "." not in r.split("e")[0]:
            m, e = r.split("e")
            r = f"{m}.0e{e}"
        elif "." not in r and "e" not in r and "inf" not in r and "nan" not in r:
            r += ".0"
        return r
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return yaml.safe_dump(v, default_style='"').strip()
    if isinstance(v, tuple):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    raise TypeError(v)


def _dump_lines(obj: Any, indent: int) -> list[str]:
    lines = []
    pad = " " * indent
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        if dataclasses.is_dataclass(v):
            lines.append(f"{pad}{f.name}:")
            lines.extend(_dump_lines(v, indent + 2))
            continue
        meta = f.metadata
        source = meta.get("source")
        if source and f.default is not dataclasses.MISSING and v != f.default:
            # The source explains the field's default (the paper profile's value); say so when
            # this file differs from it.
            source = f"paper {_fmt(f.default)}: {source}"
        notes = [x for x in (meta.get("unit") and f"[{meta['unit']}]", source,
                             meta.get("doc")) if x]
        comment = ("  # " + "; ".join(notes)) if notes else ""
        lines.append(f"{pad}{f.name}: {_fmt(v)}{comment}")
    return lines


def dump_params(p: Params) -> str:
    """ROS 2 parameter-file text for `p`, with units and sources as comments."""
    head = [
        "# SENTINEL parameters (ROS 2 parameter file).",
        f"# Profile '{p.profile_label}'. Load with `sentinel ... --params FILE` or a ROS 2 launch "
        "file.",
    ]
    head += [f"# {line}" for line in describe_detectors(p)]
    head += [f"{NODE_NAME}:", "  ros__parameters:"]
    return "\n".join(head + _dump_lines(p, 4)) + "\n"


def describe_detectors(p: Params) -> list[str]:
    """What `p` switches on, in words: one line per detector, then what the mask gate uses."""
    switches = detector_switches(p)
    width = max(len(n) for n, _ in switches)
    lines = ["Detectors (each switched by detection.<name>.enabled):"]
    lines += [f"  {n:<{width}}  {when}" for n, when in switches]
    masking = mask_sources(p)
    if p.gate.mode == "mask":
        lines.append("gate.mode mask: /scan_adapted drops the beams flagged by " + masking)
    elif masking:
        lines.append("gate.mode scan: the mask (" + masking + ") is reported, "
                     "/scan_adapted keeps every beam; gate.mode mask removes them")
    else:
        lines.append("gate.mode scan: no detector masks; gate.mode mask needs one")
    return lines
