"""The input streams the downstream evaluation compares, as a registry.

A stream turns one simulated run into what SLAM would receive: for every scan, the ranges it
publishes (an array, possibly all +inf) or None (nothing published); or None for the whole run
(odometry only: no scan reaches SLAM). Built in:

- `raw`: `/scan` as the LiDAR publishes it.
- `gated`: `/scan_adapted` from the SENTINEL Engine with the run's parameters (PASS unchanged,
  DEGRADED with noise, REJECT all +inf or nothing, per `gate.reject_output`).
- `odometry`: `/odometry/filtered` alone.
- `beam_oracle` / `scan_oracle` (ground truth, not available on a robot): the simulator's own
  record of which beams are wrong (`SimRun.corrupted_beams`, 5 cm tolerance). `beam_oracle`
  sets exactly those beams to +inf (a perfect per-beam mask); `scan_oracle` suppresses whole
  scans with at least 5 % wrong beams (a perfect whole-scan gate). They bound what a better
  gate could do, per beam and per scan.

More streams register with `register_stream`, e.g. an engine with another gate mode::

    register_stream(engine_stream("mask", "gate mode mask", {"gate.mode": "mask"}))
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ...errors import InputError
from ...params import Params
from ...types import Verdict, VerdictKind

__all__ = [
    "DEFAULT_STREAMS",
    "STREAMS",
    "Stream",
    "StreamContext",
    "engine_stream",
    "register_stream",
    "resolve_streams",
    "scan_verdicts",
]

Ranges = list  # list[np.ndarray | None], one entry per scan

# Share of wrong beams from which the scan oracle suppresses a scan (the detection analysis's
# label).
ORACLE_SCAN_SHARE = 0.05
ORACLE_TOL_M = 0.05


def scan_verdicts(run, params: Params) -> list[Verdict]:
    """One fresh engine (a stream) over the run's scans and depth frames; the scans' verdicts.

    Driven as every path is (`SimRun.drive`); the watchdog ticks carry no scan and are
    dropped here.
    """
    out = run.drive(params)
    scans = [v for v in out if v.kind is VerdictKind.SCAN]
    if len(scans) != len(run.scans):
        raise RuntimeError(f"{len(scans)} scan verdicts for {len(run.scans)} scans")
    return scans


@dataclass(eq=False)
class StreamContext:
    """One run and its parameters; engine verdicts are computed once per parameter set."""

    run: Any
    params: Params
    _verdicts: dict[int, tuple[Params, list[Verdict]]] = field(default_factory=dict)

    def verdicts(self, params: Params | None = None) -> list[Verdict]:
        p = self.params if params is None else params
        hit = self._verdicts.get(id(p))
        if hit is None or hit[0] is not p:
            hit = (p, scan_verdicts(self.run, p))
            self._verdicts[id(p)] = hit
        return hit[1]


@dataclass(frozen=True)
class Stream:
    """A named input stream. `kind`: observed (a robot has it), oracle (ground truth), odometry."""

    name: str
    label: str
    kind: str
    description: str
    build: Callable[[StreamContext], Ranges | None]


def _raw(ctx: StreamContext) -> Ranges:
    return [s.ranges for s in ctx.run.scans]


def _gated(ctx: StreamContext) -> Ranges:
    return [v.adapted for v in ctx.verdicts()]


def _odometry(ctx: StreamContext) -> None:
    return None


def _beam_oracle(ctx: StreamContext) -> Ranges:
    bad = ctx.run.corrupted_beams(ORACLE_TOL_M)
    out = []
    for s, b in zip(ctx.run.scans, bad, strict=True):
        r = np.array(s.ranges, dtype=np.float32)  # a copy: scans stay read-only
        r[b] = np.inf
        out.append(r)
    return out


def _scan_oracle(ctx: StreamContext) -> Ranges:
    share = ctx.run.corrupted_beams(ORACLE_TOL_M).mean(axis=1)
    return [None if f >= ORACLE_SCAN_SHARE else s.ranges
            for s, f in zip(ctx.run.scans, share, strict=True)]


def engine_stream(name: str, label: str, overrides: Mapping[str, Any] | None = None,
                  description: str = "") -> Stream:
    """A `/scan_adapted` stream from the Engine with the run's parameters plus `overrides`
    (dotted keys, as `Params.with_values`)."""
    cache: dict[int, tuple[Params, Params]] = {}

    def build(ctx: StreamContext) -> Ranges:
        if not overrides:
            return [v.adapted for v in ctx.verdicts()]
        hit = cache.get(id(ctx.params))
        if hit is None or hit[0] is not ctx.params:
            hit = (ctx.params, ctx.params.with_values(dict(overrides)))
            cache[id(ctx.params)] = hit
        return [v.adapted for v in ctx.verdicts(hit[1])]

    return Stream(name, label, "observed",
                  description or f"/scan_adapted with {dict(overrides or {})}", build)


STREAMS: dict[str, Stream] = {}


def register_stream(stream: Stream, replace: bool = False) -> Stream:
    """Add a stream to the registry (names are unique unless `replace`)."""
    if not stream.name.replace("_", "").isalnum():
        raise ValueError(f"stream name must be alphanumeric/underscore: {stream.name!r}")
    if stream.name in STREAMS and not replace:
        raise ValueError(f"stream {stream.name!r} is already registered")
    STREAMS[stream.name] = stream
    return stream


for _s in (
    Stream("raw", "raw /scan", "observed", "the LiDAR's scans as published", _raw),
    Stream("gated", "gated /scan_adapted", "observed",
           "SENTINEL's adapted scans with the run's parameters", _gated),
    Stream("odometry", "odometry only", "odometry", "/odometry/filtered alone", _odometry),
    Stream("beam_oracle", "oracle beam mask", "oracle",
           f"ground truth: beams wrong by more than {ORACLE_TOL_M * 100:g} cm set to +inf",
           _beam_oracle),
    Stream("scan_oracle", "oracle scan gate", "oracle",
           f"ground truth: scans with >= {ORACLE_SCAN_SHARE:.0%} wrong beams suppressed",
           _scan_oracle),
):
    register_stream(_s)



def _mask(ctx: StreamContext) -> Ranges:  # SENTINEL's per-beam mask
    from ..analysis.detection import mask_stream

    return mask_stream(ctx.run, ctx.params)


def _mask_nomap(ctx: StreamContext) -> Ranges:
    from ..analysis.detection import mask_stream

    return mask_stream(ctx.run, ctx.params, with_map=False)


register_stream(Stream(
    "mask", "SENTINEL beam mask", "observed",
    "/scan_adapted with gate.mode mask: beams the in-scan detectors find unreliable set to "
    "+inf (reference map + localiser-like pose, per-beam camera agreement), whole-scan REJECT "
    "as gated", _mask))
register_stream(Stream(
    "mask_nomap", "SENTINEL beam mask, no map", "observed",
    "gate.mode mask without a reference map: only the camera's per-beam agreement masks",
    _mask_nomap))

def _mask_own_map(ctx: StreamContext) -> Ranges:
    from ..analysis.detection import mask_stream
    from .own_map import own_map

    return mask_stream(ctx.run, ctx.params, ref_map=own_map(ctx.run, ctx.params))


register_stream(Stream(
    "mask_own_map", "SENTINEL beam mask, own map", "observed",
    "gate.mode mask with the robot's own reflection-aware map (sentinel map of another trial "
    "of the same world: glass drawn, mirror ghosts left out) instead of the world's walls",
    _mask_own_map))


def _mask_mapless(ctx: StreamContext) -> Ranges:
    from ..analysis.mapless import mask_mapless_stream

    return mask_mapless_stream(ctx.run, ctx.params)


register_stream(Stream(
    "mask_mapless", "map-less beam mask", "observed",
    "/scan with the beams the map-less detectors flag (evidence grid, mirror symmetry, "
    "flicker; odometry only, no map, no camera) set to +inf", _mask_mapless))

DEFAULT_STREAMS: tuple[str, ...] = ("raw", "gated", "mask", "mask_mapless", "odometry",
                                    "beam_oracle", "scan_oracle")


def resolve_streams(names: str | tuple[str, ...] | list[str] | None) -> tuple[str, ...]:
    """Validate a stream list (comma-separated string or sequence; None = the default)."""
    if names is None:
        return DEFAULT_STREAMS
    if isinstance(names, str):
        names = [n.strip() for n in names.split(",") if n.strip()]
    names = tuple(names)
    if not names:
        raise InputError("no stream given")
    for n in names:
        if n not in STREAMS:
            raise InputError(f"unknown stream '{n}' (known: {', '.join(STREAMS)})")
    if len(set(names)) != len(names):
        raise InputError("a stream is listed twice")
    return names
