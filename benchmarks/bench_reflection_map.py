"""The reflection-aware map (`sentinel map`) against the simulated world and on real buildings.

    .venv/bin/python benchmarks/bench_reflection_map.py [--world arena]
        [--conditions glass,mirror,clean] [--figure docs/figures/reflection_map_office.png]
        [--map-trial 0] [--score-trial 4] [--seed 11] [--duration-s S] [--real DIR ...]

Simulated (`--world arena` or `office`): per condition the map is built by `build_map` (the
library behind `sentinel map`) from one trial's bag (pose from the bag's TF, never ground truth)
and, beside it, the plain map (`--plain`). Against the world's walls:

- *drawn*: per glass / mirror wall, the share of its length (one sample per cell length) with a
  cell classed specular (glass, mirror or other specular) within one cell (the cell itself or a
  neighbour, 8-connected); and the share classed as the wall's own kind;
- *ghost cells kept*: of the plain map's occupied cells more than 0.15 m from every wall of
  the world (returns that come from nothing there: a mirror's or a pane's reflections; pose
  error and noise draw a wall up to ~0.1 m thick), the share still occupied in the
  reflection-aware map;
- *specular cells* in total (a clean world should have none).

Then another trial is scored through `score_bag(..., map_spec=DIR/map.yaml)` (the
`deployment` profile with the beam detectors sector, beam_cross, map and ghost on, as
`bench_map_aware` runs them) and its masks compared with the per-beam labels of the
independent ray cast of the simulated world (`bench_map_aware`'s counting): precision and
recall over all 360 deg, share of valid beams masked.

`--reference`: the scored trial also with the bag's own /map (the floor plan's map, what a
localised robot is given), for comparison. Where the world has foil, the line adds the foil
beams that came back more than 10 cm off their surface (the label's off-surface distance: the
range error projected on the surface's normal) and the share of them masked.

`--real DIR ...`: per recording a map of the first half (reflection-aware, and plain for
comparison), its specular cells as a share of its occupied cells, and the second half scored
with each (`bench_map_aware._real`: share of valid beams masked).

Prints the tables and the machine's load.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_map_aware import _masks, _pr, _real, _sim_counts
from sentinel_slam.apps.mapping import build_map
from sentinel_slam.core.reflections import CLASS_CODES
from sentinel_slam.params import BEAM_SUITE, get_profile
from sentinel_slam.ros.maps import load_map_file
from sentinel_slam.ros.reflection_files import load_reflections
from sentinel_slam.sim import bag as simbag
from sentinel_slam.sim.run import simulate_run
from sentinel_slam.sim.world import builtin_world

SPECULAR = [CLASS_CODES[k] for k in ("glass", "mirror", "other_specular")]


def _centres(g):
    rows, cols = np.mgrid[0:g.height, 0:g.width]
    x, y = g.to_map(cols + 0.5, rows + 0.5)
    return x, y


def _dist_to_walls(x, y, walls) -> np.ndarray:
    d = np.full(x.shape, np.inf)
    for w in walls:
        (x0, y0), (x1, y1) = w.p0, w.p1
        tx, ty = x1 - x0, y1 - y0
        t = np.clip(((x - x0) * tx + (y - y0) * ty) / max(tx * tx + ty * ty, 1e-12), 0, 1)
        d = np.minimum(d, np.hypot(x - (x0 + t * tx), y - (y0 + t * ty)))
    return d


def _near(mask: np.ndarray, r: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Whether mask holds a cell within one (8-neighbourhood) of cells (r, c)."""
    out = np.zeros(r.size, bool)
    h, w = mask.shape
    for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
            rr, cc = r + dr, c + dc
            ok = (rr >= 0) & (rr < h) & (cc >= 0) & (cc < w)
            out[ok] |= mask[rr[ok], cc[ok]]
    return out


def map_quality(world, map_dir: Path, plain_dir: Path) -> dict:
    """Drawn length per failure wall, ghost cells kept, specular cells (module docstring)."""
    g = load_map_file(map_dir / "map.yaml")
    plain = load_map_file(plain_dir / "map.yaml")
    _, classes = load_reflections(map_dir / "reflections.yaml")
    spec = np.isin(classes, SPECULAR)
    out: dict = {"walls": [], "specular_cells": int(spec.sum()),
                 "occupied": int(g.occupied().sum())}
    for w in world.walls:
        if w.material not in ("glass", "mirror"):
            continue
        n = max(int(math.hypot(w.p1[0] - w.p0[0], w.p1[1] - w.p0[1]) / g.resolution_m), 1)
        f = (np.arange(n) + 0.5) / n
        px = w.p0[0] + f * (w.p1[0] - w.p0[0])
        py = w.p0[1] + f * (w.p1[1] - w.p0[1])
        c, r = g.to_grid(px, py)
        c, r = np.floor(c).astype(int), np.floor(r).astype(int)
        own = classes == CLASS_CODES[w.material]
        out["walls"].append((w.name, w.material, float(_near(spec, r, c).mean()),
                             float(_near(own, r, c).mean())))
    x, y = _centres(plain)
    far = _dist_to_walls(x, y, world.walls) > 0.15
    ghost = plain.occupied() & far
    out["ghost_plain"] = int(ghost.sum())
    out["ghost_kept"] = int((ghost & g.occupied()).sum())
    return out


_COLOURS = {"glass": (0.0, 0.55, 1.0), "mirror": (0.9, 0.0, 0.9),
            "other_specular": (0.0, 0.7, 0.0), "ghost": (1.0, 0.6, 0.0)}


def figure(world, map_dir: Path, out: Path, title: str) -> None:
    """The built map (black occupied, white free, grey unknown) with each cell's class
    coloured, and the world's glass and mirror walls as thin lines beside it (matplotlib
    Agg)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    g = load_map_file(map_dir / "map.yaml")
    _, classes = load_reflections(map_dir / "reflections.yaml")
    shade = np.where(g.occupied(), 0.0, np.where(g.data == 0, 1.0, 0.75))
    rgb = np.dstack([shade] * 3)
    for name, col in _COLOURS.items():
        rgb[classes == CLASS_CODES[name]] = col
    x0, y0 = g.origin[0], g.origin[1]
    ext = [x0, x0 + g.width * g.resolution_m, y0, y0 + g.height * g.resolution_m]
    fig, ax = plt.subplots(figsize=(11, 6.5))
    ax.imshow(rgb, origin="lower", extent=ext, interpolation="nearest")
    for w in world.walls:
        if w.material in ("glass", "mirror"):
            ax.plot([w.p0[0], w.p1[0]], [w.p0[1], w.p1[1]], color=_COLOURS[w.material],
                    lw=0.8, ls=":", alpha=0.9)
    ax.legend(handles=[Patch(color=c, label=n.replace("_", " ")) for n, c in _COLOURS.items()],
              loc="upper right", fontsize=8)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title, fontsize=10)
    ax.set_aspect("equal")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)


FOIL_FAR_M = 0.10


def _foil_far(run, masks) -> tuple[int, int]:
    """(foil beams returned more than FOIL_FAR_M off their surface, how many of them masked):
    the first surface the beam met is foil, the distance as the labels measure it (their
    rule with FOIL_FAR_M as the tolerance)."""
    from sentinel_slam.paper.analysis.detection import beam_labels

    lab = beam_labels(run, tol_m=FOIL_FAR_M)
    t = run.true_ranges
    measurable = (t >= run.lidar.physical_min_m) & (t <= run.lidar.range_max)
    surf = run.beam_surfaces
    hit = surf >= 0
    mat = np.array([w.material for w in run.world.walls])
    far = lab.wrong & measurable & hit & (mat[np.where(hit, surf, 0)] == "foil")
    m = np.vstack([np.zeros(far.shape[1], bool) if x is None else x for x in masks])
    return int(far.sum()), int((far & m).sum())


def _simulated(world_name, cond, map_trial, score_trial, seed, duration, params, work,
               figure_path: Path | None = None, reference: bool = False):
    world = builtin_world(world_name, cond)
    if duration:
        world = world.with_duration(duration)
    run = simulate_run(world, map_trial, seed)
    bag = work / f"{world_name}_{cond}_{map_trial}"
    simbag.write_bag(run, bag, force=True)
    t0 = time.perf_counter()
    map_dir = work / f"map_{world_name}_{cond}"
    _, info = build_map(bag, map_dir, params=params, force=True)
    t_map = time.perf_counter() - t0
    plain_dir = work / f"plain_{world_name}_{cond}"
    build_map(bag, plain_dir, params=params, force=True, plain=True)
    q = map_quality(world, map_dir, plain_dir)
    if figure_path is not None:
        figure(world, map_dir, figure_path, f"sentinel map of the simulated {world_name} "
               f"({cond}, trial {map_trial}): the robot's own reflection-aware map; dotted: "
               "the world's glass and mirror walls")
    q["build_s"], q["tiles"], q["tile_mb"] = t_map, info.tiles, info.tile_bytes / 1e6
    scored = {}
    if score_trial is not None:
        srun = simulate_run(world, score_trial, seed)
        sbag = work / f"{world_name}_{cond}_{score_trial}"
        simbag.write_bag(srun, sbag, force=True)
        specs = [("reflection-aware", str(map_dir / "map.yaml")),
                 ("plain", str(plain_dir / "map.yaml"))]
        if reference:
            specs.append(("reference /map", "/map"))
        for name, spec in specs:
            masks, _ = _masks(sbag, params, map_spec=spec)
            scored[name] = _sim_counts(srun, masks)
            scored[name]["foil_far"], scored[name]["foil_far_masked"] = _foil_far(srun, masks)
    return q, scored


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--world", default="arena")
    ap.add_argument("--conditions", default="")
    ap.add_argument("--map-trial", type=int, default=0)
    ap.add_argument("--score-trial", type=int, default=4)
    ap.add_argument("--no-score", action="store_true")
    ap.add_argument("--seed", type=int, default=11)
    ap.add_argument("--duration-s", type=float, default=0.0, help="0: the world's")
    ap.add_argument("--profile", default="deployment")
    ap.add_argument("--real", nargs="*", default=[])
    ap.add_argument("--reference", action="store_true",
                    help="score also with the bag's /map (the floor plan's)")
    ap.add_argument("--figure", type=Path, default=None,
                    help="draw the first condition's built map into this PNG")
    a = ap.parse_args(argv)
    params = get_profile(a.profile).with_detectors(*BEAM_SUITE)     # as bench_map_aware
    conds = [c for c in a.conditions.split(",") if c] or (
        ["glass", "mirror", "clean"] if a.world == "arena" else ["office", "clean"])
    print(f"load before: {os.getloadavg()}")
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="bench_reflection_map.") as tmp:
        work = Path(tmp)
        if not a.real or a.conditions:
            for k, cond in enumerate(conds):
                q, scored = _simulated(a.world, cond, a.map_trial,
                                       None if a.no_score else a.score_trial, a.seed,
                                       a.duration_s, params, work, a.figure if k == 0 else None,
                                       a.reference)
                print(f"\n{a.world} {cond}: map from trial {a.map_trial} (seed {a.seed}), "
                      f"built in {q['build_s']:.0f} s, {q['tiles']} tiles {q['tile_mb']:.1f} MB")
                for name, kind, drawn, own in q["walls"]:
                    print(f"  {name:14s} {kind:6s}  drawn {100 * drawn:5.1f} %  "
                          f"as {kind} {100 * own:5.1f} %")
                gp = q["ghost_plain"]
                print(f"  ghost cells: plain {gp}, kept {q['ghost_kept']} "
                      f"({100 * q['ghost_kept'] / gp if gp else 0:.1f} %)")
                print(f"  specular cells {q['specular_cells']} of {q['occupied']} occupied")
                for name, c in scored.items():
                    p, r, share = _pr(c)
                    line = (f"  score trial {a.score_trial} with the {name} map: precision "
                            f"{p:.3f} recall {r:.3f} masked {100 * share:.3f} % "
                            f"(tp {c['tp']} fp {c['fp']} fn {c['fn']})")
                    if c["foil_far"]:
                        line += (f"; foil > {100 * FOIL_FAR_M:.0f} cm off: "
                                 f"{c['foil_far_masked'] / c['foil_far']:.3f} masked "
                                 f"({c['foil_far_masked']} of {c['foil_far']})")
                    print(line)
        if a.real:
            for plain in (False, True):
                for name, s in _real(a.real, params, work, plain=plain):
                    kind = "plain" if plain else "reflection-aware"
                    line = (f"\n{name:10s} {kind:16s} second half: "
                            f"{100 * s['masked'] / max(s['valid'], 1):.2f} % of valid beams "
                            f"masked ({s['masked']} of {s['valid']})")
                    if not plain:
                        d = work / f"map_{name}_refl"
                        _, classes = load_reflections(d / "reflections.yaml")
                        occ = load_map_file(d / "map.yaml").occupied().sum()
                        spec = int(np.isin(classes, SPECULAR).sum())
                        line += (f"; first-half map: {spec} specular cells of {occ} occupied "
                                 f"({100 * spec / max(occ, 1):.2f} %), "
                                 f"{int((classes == CLASS_CODES['ghost']).sum())} ghost")
                    print(line)
    print(f"\nwall {time.perf_counter() - t0:.0f} s; load after: {os.getloadavg()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
