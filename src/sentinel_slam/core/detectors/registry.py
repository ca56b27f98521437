"""The detector registry: one line per detector, in the engine's calling order.

A detector is a class in its own file that declares itself (see :mod:`.base` for the protocol):
its ``name``, its parameter block (``parameters``, a frozen dataclass the parameter loader puts
at ``detection.<name>``: YAML files, ``-p`` overrides, the parameter dump, presets and the
generated reference include it), what it ``needs`` (``odom_pose``, ``map``, ``camera``), its
per-scan ``columns`` (CSV columns and /diagnostics key-values, with ``column_docs``), its extra
``outputs`` (topics), whether it ``caps_gate``, its compiled ``warm_up`` and the
``status_text`` of its last result in the live node's status line. Registering it is
one line in :data:`DETECTORS` (``"package.module:Class"``), as a filter chain lists its filters;
the list's order is the calling order and the order of the CSV columns, whatever imports what.

Everything that asks "which detectors, and what do they need" asks here: the engine builds
them (:func:`build_detectors`), the odometry feed is built when :func:`needs_odometry`, the
outputs follow :func:`detector_outputs`, the warm-up runs :func:`warm_ups`.
"""

from __future__ import annotations

import contextlib
import dataclasses
import importlib
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

if TYPE_CHECKING:
    from .base import Detector, DetectorResult

__all__ = [
    "DETECTORS",
    "NEEDS",
    "REGISTRY",
    "Entry",
    "Output",
    "build_detectors",
    "detector_columns",
    "detector_names",
    "detector_outputs",
    "entries",
    "map_only",
    "needed",
    "needs_odometry",
    "register",
    "registered",
    "registry_key",
    "warm_ups",
]


class Params(Protocol):
    """What the registry reads of a parameter set: its ``detection`` block (the registry is
    a leaf module: the parameter loader imports it to find the detectors' blocks)."""

    detection: Any


def _scan_score(result: DetectorResult) -> float:
    return result.score


@dataclass(frozen=True)
class Output:
    """An extra topic of a detector: std_msgs/Float32 of ``value(result)`` (default: its scan
    score) for every scan it scored, on the topic the parameter `topic_key` names (dotted, e.g.
    ``topics.localizability``, or a ``topic`` field of the detector's own block). `key` names
    the output among the node's outputs."""

    key: str
    topic_key: str
    value: Callable[[DetectorResult], float] = _scan_score

    def topic(self, params: Any) -> str:
        obj: Any = params
        for part in self.topic_key.split("."):
            obj = getattr(obj, part)
        return str(obj)


# The built-in detectors, one line each: the engine calls them in this order and the CSV
# carries their columns in this order.
DETECTORS: list[str | type] = [
    "sentinel_slam.core.detectors.beam_cross:BeamCrossDetector",
    "sentinel_slam.core.detectors.evidence:Evidence",
    "sentinel_slam.core.detectors.flicker:Flicker",
    "sentinel_slam.core.detectors.map:MapDetector",
    "sentinel_slam.core.detectors.ghost:GhostDetector",
    "sentinel_slam.core.detectors.localizability:Localizability",
    "sentinel_slam.core.detectors.mirror:Mirror",
    "sentinel_slam.core.detectors.scan_glass:ScanGlass",
    "sentinel_slam.core.detectors.scan_mirror:ScanMirror",
    "sentinel_slam.core.detectors.sector:SectorDetector",
]

# What a detector may declare it needs:
#   odom_pose  the laser's pose in the odom frame (``ScanContext.laser_in_odom``): the stream
#              feeds odometry from TF when an enabled detector that runs needs it;
#   map        a reference map: it runs only with one (its test is against the map);
#   camera     the depth camera's per-beam comparison (``on_comparison``).
NEEDS = ("odom_pose", "map", "camera")


@dataclass(frozen=True)
class Entry:
    """One registered detector: its class and what the class declares."""

    cls: type

    @property
    def name(self) -> str:
        return str(self.cls.name)  # type: ignore[attr-defined]

    @property
    def parameters(self) -> type:
        """Its parameter block (a frozen dataclass with at least ``enabled``)."""
        return self.cls.parameters  # type: ignore[attr-defined]

    @property
    def needs(self) -> frozenset[str]:
        return frozenset(getattr(self.cls, "needs", ()))

    @property
    def columns(self) -> tuple[str, ...]:
        return tuple(self.cls.columns)  # type: ignore[attr-defined]

    @property
    def outputs(self) -> tuple[Output, ...]:
        return tuple(getattr(self.cls, "outputs", ()))

    @property
    def caps_gate(self) -> bool:
        return bool(getattr(self.cls, "caps_gate", False))

    def block(self, params: Params) -> Any:
        """Its parameter block in `params` (None: a parameter set made before it was
        registered)."""
        return getattr(params.detection, self.name, None)

    def enabled(self, params: Params) -> bool:
        return bool(getattr(self.block(params), "enabled", False))

    def runs(self, params: Params, with_map: bool) -> bool:
        """Whether it is on and runs in this map setting (with a reference map or not):
        ``map`` in its needs = only with one; a block's ``without_map: false`` = only with
        one; ``when_map: false`` = only without one."""
        b = self.block(params)
        if not getattr(b, "enabled", False):
            return False
        if with_map:
            return bool(getattr(b, "when_map", True))
        return "map" not in self.needs and bool(getattr(b, "without_map", True))


def _load(spec: str | type) -> type:
    if isinstance(spec, type):
        return spec
    module, _, attr = spec.partition(":")
    if not module or not attr:
        raise ValueError(f"detector {spec!r}: expected 'package.module:Class'")
    return getattr(importlib.import_module(module), attr)


def _check(cls: type) -> Entry:
    e = Entry(cls)
    where = f"detector {getattr(cls, '__qualname__', cls)!r}"
    name = getattr(cls, "name", None)
    if not isinstance(name, str) or not name.isidentifier():
        raise ValueError(f"{where}: `name` must be an identifier (its parameter block's key)")
    block = getattr(cls, "parameters", None)
    if not (isinstance(block, type) and dataclasses.is_dataclass(block)
            and "enabled" in {f.name for f in dataclasses.fields(block)}):
        raise ValueError(f"{where}: `parameters` must be a dataclass with an `enabled` field")
    unknown = e.needs - set(NEEDS)
    if unknown:
        raise ValueError(f"{where}: unknown needs {sorted(unknown)} (known: {', '.join(NEEDS)})")
    if e.caps_gate and not callable(getattr(cls, "caps", None)):
        raise ValueError(f"{where}: caps_gate needs a `caps(result)` method")
    return e


_cache: dict[tuple[Any, ...], tuple[Entry, ...]] = {}


def registry_key() -> tuple[Any, ...]:
    """What the registry holds now (changes when a detector is registered or removed)."""
    return tuple(DETECTORS)


def entries() -> tuple[Entry, ...]:
    """The registered detectors, in order (their modules imported on first use)."""
    key = registry_key()
    got = _cache.get(key)
    if got is None:
        got = tuple(_check(_load(s)) for s in key)
        names = [e.name for e in got]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ValueError(f"detector {dup[0]!r} registered twice")
        _cache[key] = got
    return got


class _Registry(Mapping[str, Entry]):
    """Name -> :class:`Entry`, live: follows :data:`DETECTORS`."""

    def __getitem__(self, name: str) -> Entry:
        for e in entries():
            if e.name == name:
                return e
        raise KeyError(name)

    def __iter__(self) -> Iterator[str]:
        return iter([e.name for e in entries()])

    def __len__(self) -> int:
        return len(entries())


REGISTRY: Mapping[str, Entry] = _Registry()


def register(spec: str | type) -> str | type:
    """Append a detector (``"package.module:Class"`` or the class) to the registry, after
    the built-in ones; returns `spec`. Use :func:`registered` where it must be undone."""
    if spec not in DETECTORS:
        DETECTORS.append(spec)
    return spec


@contextlib.contextmanager
def registered(*specs: str | type) -> Iterator[None]:
    """The detectors `specs` registered (appended) for the duration of the block; the
    registry is restored afterwards (what tests use)."""
    before = list(DETECTORS)
    try:
        for s in specs:
            register(s)
        entries()  # a bad declaration fails here, inside the block
        yield
    finally:
        DETECTORS[:] = before


# --------------------------------------------------------------------------- queries


def build_detectors(params: Params) -> list[Detector]:
    """The detectors `params` enables (each by its own ``detection.<name>.enabled``), in
    registry order (the engine calls them so). A detector may define ``share(shared)``,
    called once with a dict common to the detectors of one stream (the map-less detectors'
    odom grid)."""
    dets = [e.cls(params) for e in entries() if e.enabled(params)]
    shared: dict[str, Any] = {}
    for d in dets:
        hook = getattr(d, "share", None)
        if hook is not None:
            hook(shared)
    return dets


def detector_names(params: Params | None = None) -> list[str]:
    """Names of the detectors `params` enables (every registered one when None), registry
    order."""
    return [e.name for e in entries() if params is None or e.enabled(params)]


def detector_columns(params: Params | None = None) -> list[str]:
    """Per-scan columns the detectors add (each detector's name, then its `columns`), for the
    enabled ones of `params`, or every registered one when None; registry order."""
    out: list[str] = []
    for e in entries():
        if params is None or e.enabled(params):
            out.append(e.name)
            out.extend(e.columns)
    return out


def needed(params: Params, with_map: bool = False) -> frozenset[str]:
    """What the detectors that run with `params` in this map setting need, together (a
    subset of :data:`NEEDS`): what the stream must supply."""
    return frozenset().union(*(e.needs for e in entries() if e.runs(params, with_map)))


def needs_odometry(params: Params, with_map: bool = False) -> bool:
    """Whether a detector that runs with `params` in this map setting reads the odom-frame
    pose (declares ``odom_pose``), so the stream must feed odometry from TF."""
    return "odom_pose" in needed(params, with_map)


def detector_outputs(params: Params) -> list[tuple[str, Output]]:
    """(detector name, output) of the extra topics the enabled detectors publish, registry
    order."""
    return [(e.name, o) for e in entries() if e.enabled(params) for o in e.outputs]


def warm_ups() -> list[Callable[[], None]]:
    """The detectors' compiled warm-ups (``warm_up``), registry order."""
    return [w for e in entries() if (w := getattr(e.cls, "warm_up", None)) is not None]


def map_only(names: Sequence[str] | None = None) -> list[str]:
    """The registered detectors that run only with a reference map (``map`` in their
    needs)."""
    return [e.name for e in entries() if "map" in e.needs
            and (names is None or e.name in names)]
