"""Simulator worlds: a site (walls with materials, tiles; :mod:`sentinel_slam.site`) plus a
robot path, sensors, the material physics and faults.

A world file is YAML (see `worlds/arena.yaml` for every key, documented). Distances in metres,
times in seconds, angles in degrees in the file (`_deg` keys) and radians once loaded. Every
malformed key raises `WorldError` naming the key, so `sentinel simulate --world FILE` fails with
one line instead of a traceback.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ..errors import WorldError
from ..site import (
    BUILTIN_WORLDS,
    Reader,
    Site,
    Tile,
    Wall,
    builtin_world_text,
    parse_site,
    read_point,
    read_world_file,
    tile_at,
    tiles_at,
)
from .materials import MaterialLibrary, load_materials
from .robot import DEFAULT_VARIABILITY, PathSpec, PathVariability, RobotSpec, build_trajectory

__all__ = [
    "BUILTIN_WORLDS",
    "DepthSetup",
    "FaultSpec",
    "LidarSetup",
    "Mount",
    "Phase",
    "Tile",
    "Wall",
    "World",
    "builtin_world",
    "load_world",
    "parse_world",
]


@dataclass(frozen=True)
class Mount:
    """A sensor pose on its parent frame: translation (m) and roll/pitch/yaw (rad)."""

    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float]


@dataclass(frozen=True)
class LidarSetup:
    preset: str
    mount: Mount
    qos: str  # "best_effort" | "reliable": what the driver offers (recorded in the bag)
    frame: str | None = None
    rate_hz: float | None = None


@dataclass(frozen=True)
class DepthSetup:
    preset: str
    mount: Mount  # camera_link on base_link; the optical frame follows the REP 103 rotation
    rate_hz: float
    model: str  # "paper" (mirror/foil measured correctly) | "literature" (ghosts and holes)
    enabled: bool = True


@dataclass(frozen=True)
class FaultSpec:
    dropouts: tuple[tuple[float, float], ...] = ()   # (start_s, length_s)
    stall_rate_per_min: float = 0.0
    stall_length_s: tuple[float, float] = (0.1, 0.5)


@dataclass(frozen=True)
class Phase:
    name: str
    start_s: float
    end_s: float


@dataclass(frozen=True, eq=False)
class World:
    """A loaded world with one condition applied (wall materials resolved)."""

    name: str
    description: str
    materials: MaterialLibrary
    walls: tuple[Wall, ...]
    tiles: tuple[Tile, ...]
    failure_zone: tuple[str, ...]
    path: PathSpec
    lidar: LidarSetup
    depth: DepthSetup
    robot: RobotSpec
    faults: FaultSpec
    duration_s: float
    start_stamp_ns: int
    conditions: dict[str, dict[str, Any]]
    condition: str
    phases: tuple[Phase, ...] = ()
    source: str = ""
    doc: dict[str, Any] = field(default_factory=dict, repr=False)

    # -- tiles ------------------------------------------------------------------------------
    @property
    def tile_names(self) -> list[str]:
        return [t.name for t in self.tiles]

    def tile_at(self, x: float, y: float) -> str | None:
        """Name of the first tile containing (x, y), or None."""
        return tile_at(self.tiles, x, y)

    def tiles_at(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Tile name per point (object array; '' outside every tile)."""
        return tiles_at(self.tiles, x, y)

    @property
    def site(self) -> Site:
        """The floor plan alone (what production code places verdicts on)."""
        return Site(name=self.name, walls=self.walls, tiles=self.tiles,
                    failure_zone=self.failure_zone, conditions=self.conditions,
                    condition=self.condition, source=self.source)

    # -- conditions -------------------------------------------------------------------------
    def with_condition(self, condition: str) -> World:
        """The same world with `condition` applied to the base materials."""
        return parse_world(self.doc, self.source, condition=condition, materials=self.materials)

    def with_sensors(
        self, *, depth_preset: str | None = None, depth_rate_hz: float | None = None,
        depth_model: str | None = None, lidar_preset: str | None = None,
        scan_qos: str | None = None, depth_enabled: bool | None = None,
    ) -> World:
        """A copy with sensor settings overridden (validated like the file's)."""
        depth, lidar = self.depth, self.lidar
        if depth_preset is not None:
            _check_preset(depth_preset, "depth", "sensors.depth.preset")
            depth = replace(depth, preset=depth_preset)
        if depth_rate_hz is not None:
            if not (math.isfinite(depth_rate_hz) and 0 < depth_rate_hz <= 90):
                raise WorldError(f"depth rate must lie in (0, 90] Hz, got {depth_rate_hz}")
            depth = replace(depth, rate_hz=float(depth_rate_hz))
        if depth_model is not None:
            if depth_model not in ("paper", "literature"):
                raise WorldError(f"depth model must be paper or literature, got {depth_model!r}")
            depth = replace(depth, model=depth_model)
        if depth_enabled is not None:
            depth = replace(depth, enabled=bool(depth_enabled))
        if lidar_preset is not None:
            _check_preset(lidar_preset, "lidar", "sensors.lidar.preset")
            lidar = replace(lidar, preset=lidar_preset)
        if scan_qos is not None:
            if scan_qos not in ("best_effort", "reliable"):
                raise WorldError(f"scan QoS must be best_effort or reliable, got {scan_qos!r}")
            lidar = replace(lidar, qos=scan_qos)
        return replace(self, depth=depth, lidar=lidar)

    def with_variability(self, variability: PathVariability | None) -> World:
        """A copy whose trials drive with `variability` (None: the nominal path every trial)."""
        return replace(self, path=replace(self.path,
                                          variability=variability or PathVariability()))

    def with_faults(self, faults: FaultSpec) -> World:
        return replace(self, faults=faults)

    def with_duration(self, duration_s: float) -> World:
        if not (math.isfinite(duration_s) and duration_s > 0):
            raise WorldError(f"duration must be > 0 s, got {duration_s}")
        return replace(self, duration_s=float(duration_s))

    def failure_wall_mask(self) -> np.ndarray:
        """Per wall: is its material a failure surface (glass, mirror, foil...)?"""
        return np.array([self.materials[w.material].failure_surface for w in self.walls], bool)


# --- parsing ---------------------------------------------------------------------------------


def _check_preset(name: str, kind: str, key: str, src: str = "") -> None:
    if kind == "lidar":
        from .lidar import LIDAR_PRESETS as presets
    else:
        from .depth import DEPTH_PRESETS as presets
    if name not in presets:
        prefix = f"{src}: " if src else ""
        raise WorldError(f"{prefix}{key}: unknown {kind} preset {name!r} "
                         f"(known: {', '.join(sorted(presets))})")


def _mount(r: Reader) -> Mount:
    xyz = r.point("xyz", 3)
    rpy = r.point("rpy_deg", 3, default=[0.0, 0.0, 0.0])
    r.done()
    return Mount(xyz, tuple(math.radians(a) for a in rpy))  # type: ignore[arg-type]



def _variability(pr: Reader) -> PathVariability:
    """`path.variability`: a mapping (missing keys take DEFAULT_VARIABILITY), or false / off."""
    raw = pr.raw("variability", default=None)
    if raw is None:
        return DEFAULT_VARIABILITY
    if raw is False or raw == "off":
        return PathVariability(clearance_m=DEFAULT_VARIABILITY.clearance_m)
    vr = pr.sub("variability")
    d = DEFAULT_VARIABILITY

    def frac(name: str, default: float, hi: float) -> float:
        return vr.num(name, default=default, lo=0.0, hi=hi)

    v = PathVariability(
        goal_sigma_m=frac("goal_sigma_m", d.goal_sigma_m, 0.1),
        goal_tolerance_m=vr.num("goal_tolerance_m", default=d.goal_tolerance_m, lo=0.0,
                                lo_open=True, hi=2.0),
        lateral_sigma_m=frac("lateral_sigma_m", d.lateral_sigma_m, 0.1),
        speed_sigma_frac=frac("speed_sigma_frac", d.speed_sigma_frac, 0.2),
        accel_sigma_frac=frac("accel_sigma_frac", d.accel_sigma_frac, 0.3),
        start_sigma_m=frac("start_sigma_m", d.start_sigma_m, 0.1),
        start_yaw_sigma=math.radians(frac("start_yaw_sigma_deg",
                                          math.degrees(d.start_yaw_sigma), 15.0)),
        start_delay_max_s=frac("start_delay_max_s", d.start_delay_max_s, 10.0),
        corner_radius_sigma_frac=frac("corner_radius_sigma_frac", d.corner_radius_sigma_frac,
                                      0.3),
        clearance_m=vr.num("clearance_m", default=d.clearance_m, lo=0.0, hi=2.0),
    )
    vr.done()
    return v



def parse_world(
    doc: Any, source: str = "world", condition: str | None = None,
    materials: MaterialLibrary | None = None,
) -> World:
    """Build a `World` from a parsed YAML document, applying `condition` (default: the file's)."""
    src = Path(source).name if source else "world"
    r = Reader(doc, "", src)
    name = r.text("name", default=Path(source).stem if source else "world")
    description = r.text("description", default="")
    mat_ref = r.text("materials", default="default")
    if materials is None:
        if mat_ref == "default":
            materials = load_materials()
        else:
            mp = Path(mat_ref)
            if not mp.is_absolute() and source:
                mp = Path(source).parent / mp
            materials = load_materials(mp)
    site = parse_site(r, name, source, condition, materials.__getitem__)

    pr = r.sub("path")
    wps_raw = pr.items("waypoints")
    if not wps_raw:
        raise pr.err("waypoints", "need at least one waypoint")
    wps = np.array([read_point(p, 2, src, f"path.waypoints[{j}]") for j, p in enumerate(wps_raw)])
    dwell = pr.raw("dwell_s", default="auto")
    if dwell == "auto":
        dwell_v: float | None = None
    else:
        dwell_v = pr.num("dwell_s", lo=0.0)
    start_yaw = pr.raw("start_yaw_deg", default=None)
    path = PathSpec(
        waypoints=wps,
        speed_mps=pr.num("speed_mps", lo=0.0, hi=5.0),
        accel_mps2=pr.num("accel_mps2", default=0.5, lo=0.0, lo_open=True),
        yaw_rate_rps=math.radians(pr.num("yaw_rate_deg_s", default=45.0, lo=0.0, lo_open=True)),
        yaw_accel_rps2=math.radians(pr.num("yaw_accel_deg_s2", default=90.0, lo=0.0,
                                           lo_open=True)),
        stop_at_waypoints=pr.flag("stop_at_waypoints", default=True),
        turn_radius_m=pr.num("turn_radius_m", default=0.15, lo=0.0),
        dwell_s=dwell_v,
        start_yaw=None if start_yaw is None else math.radians(pr.num("start_yaw_deg")),
        variability=_variability(pr),
    )
    pr.done()

    sr = r.sub("sensors")
    lr = sr.sub("lidar")
    lpreset = lr.text("preset")
    _check_preset(lpreset, "lidar", "sensors.lidar.preset", src)
    lidar = LidarSetup(
        preset=lpreset, mount=_mount(lr.sub("mount")),
        qos=lr.text("qos", default="best_effort", choices=("best_effort", "reliable")),
        frame=lr.text("frame", default=None) if lr.has("frame") else None,
        rate_hz=lr.num("rate_hz", lo=0.5, hi=50.0) if lr.has("rate_hz") else None,
    )
    lr.done()
    dr = sr.sub("depth")
    dpreset = dr.text("preset")
    _check_preset(dpreset, "depth", "sensors.depth.preset", src)
    depth = DepthSetup(
        preset=dpreset, mount=_mount(dr.sub("mount")),
        rate_hz=dr.num("rate_hz", default=5.0, lo=0.0, hi=90.0, lo_open=True),
        model=dr.text("model", default="paper", choices=("paper", "literature")),
        enabled=dr.flag("enabled", default=True),
    )
    for a in depth.mount.rpy[:2]:
        if abs(a) > 1e-9:
            raise dr.err("mount.rpy_deg", "the 2.5D depth renderer needs a level camera "
                         "(roll = pitch = 0)")
    dr.done()
    sr.done()

    rr = r.sub("robot", default={})
    ir = rr.sub("imu", default={})
    ys = rr.point("yaw_slip", default=[0.10, 0.30])
    if not 0 <= ys[0] <= ys[1] < 1:
        raise rr.err("yaw_slip", "need 0 <= lo <= hi < 1")
    robot = RobotSpec(
        track_m=rr.num("track_m", default=0.17, lo=0.01, lo_open=True),
        wheel_radius_m=rr.num("wheel_radius_m", default=0.039, lo=0.001),
        wheel_radius_nominal_m=rr.num("wheel_radius_nominal_m", default=0.040, lo=0.001),
        ticks_per_rev=int(rr.num("ticks_per_rev", default=1800, lo=1)),
        skid_multiplier=rr.num("skid_multiplier", default=1.5, lo=1.0),
        yaw_slip=ys,  # type: ignore[arg-type]
        wheel_noise=rr.num("wheel_noise", default=0.01, lo=0.0, hi=0.5),
        wheel_rate_hz=rr.num("wheel_rate_hz", default=20.0, lo=1.0, hi=1000.0),
        imu_rate_hz=ir.num("rate_hz", default=68.0, lo=1.0, hi=1000.0),
        imu_bias_sigma_dps=ir.num("bias_sigma_dps", default=0.1, lo=0.0),
        imu_noise_density_dps_rthz=ir.num("noise_density_dps_rthz", default=0.014, lo=0.0),
        imu_resolution_dps=ir.num("resolution_dps", default=0.0625, lo=0.0),
        ekf_rate_hz=rr.num("ekf_rate_hz", default=50.0, lo=1.0, hi=1000.0),
        ground_truth_rate_hz=rr.num("ground_truth_rate_hz", default=50.0, lo=1.0, hi=1000.0),
    )
    ir.done()
    rr.done()

    fr = r.sub("faults", default={})
    drops = []
    for j, dd in enumerate(fr.items("dropouts", default=[])):
        s0, ln = read_point(dd, 2, src, f"faults.dropouts[{j}]")
        if s0 < 0 or ln <= 0:
            raise fr.err(f"dropouts[{j}]", "need start >= 0 and length > 0")
        drops.append((s0, ln))
    sl = fr.point("stall_length_s", default=[0.1, 0.5])
    if not 0 < sl[0] <= sl[1]:
        raise fr.err("stall_length_s", "need 0 < lo <= hi")
    faults = FaultSpec(tuple(drops), fr.num("stall_rate_per_min", default=0.0, lo=0.0),
                       sl)  # type: ignore[arg-type]
    fr.done()

    phases = []
    for j, ph in enumerate(r.items("phases", default=[])):
        phr = Reader(ph, f"phases[{j}]", src)
        a, b = phr.num("start_s", lo=0.0), phr.num("end_s", lo=0.0)
        if not a < b:
            raise phr.err("end_s", "must be after start_s")
        phases.append(Phase(phr.text("name"), a, b))
        phr.done()

    duration = r.num("duration_s", default=60.0, lo=0.0, lo_open=True, hi=3600.0)
    start = r.num("start_stamp_s", default=1_700_000_000.0, lo=0.0)
    r.done()
    # the path must be drivable (speed, turn radius)
    try:
        build_trajectory(path, duration)
    except WorldError as exc:
        raise WorldError(f"{src}: {exc}") from None
    return World(
        name=name, description=description, materials=materials, walls=site.walls,
        tiles=site.tiles, failure_zone=site.failure_zone, path=path, lidar=lidar, depth=depth,
        robot=robot, faults=faults, duration_s=duration, start_stamp_ns=round(start * 1e9),
        conditions=site.conditions, condition=site.condition, phases=tuple(phases),
        source=str(source), doc=doc,
    )


def load_world(path: str | Path, condition: str | None = None) -> World:
    """Read a world YAML file (WorldError on unreadable or malformed input)."""
    return parse_world(read_world_file(path), str(Path(path)), condition=condition)


def builtin_world(name: str = "arena", condition: str | None = None) -> World:
    """A world shipped with the package (one of `BUILTIN_WORLDS`): 'arena' (the paper's), 'corridor'
    (its acrylic-sheet validation), and the localizability worlds 'corridor_long',
    'corridor_doors' and 'round_room'."""
    text, source = builtin_world_text(name)
    return parse_world(yaml.safe_load(text), source, condition=condition)
