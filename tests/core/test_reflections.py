"""Reflection-aware mapping on small synthetic scenes: a pane seen from a moving robot, a
mirror with its ghost room, a clean room; and the accumulation against a plain loop.

The scenes are ray-cast here from segments (a wall returns every beam; a pane returns beams
within a few degrees of its normal and transmits the rest; a mirror returns beams within a few
degrees and folds the rest, the sensor reporting the folded path length along the beam)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sentinel_slam.core.reflection_grid import ReflectionGrid, map_rays
from sentinel_slam.core.reflections import CLASS_CODES, classify
from sentinel_slam.params import get_profile

P = get_profile("deployment").detection.reflections
RES = 0.05


def _hit(ox, oy, c, s, seg):
    """Distance along the ray to segment seg = (x0, y0, x1, y1), inf if missed."""
    x0, y0, x1, y1 = seg
    ex, ey = x1 - x0, y1 - y0
    den = c * ey - s * ex
    with np.errstate(divide="ignore", invalid="ignore"):
        t = ((x0 - ox) * ey - (y0 - oy) * ex) / den
        u = ((x0 - ox) * s - (y0 - oy) * c) / den
    ok = (np.abs(den) > 1e-12) & (t > 1e-9) & (u >= 0) & (u <= 1)
    return np.where(ok, t, np.inf)


def _cast(ox, oy, phi, walls, special, kind, cone_rad):
    """Reported ranges of beams from (ox, oy) at angles phi: walls return; the `special`
    segment (kind 'glass' or 'mirror') returns within cone_rad of its normal, else transmits
    (glass) or folds (mirror: the folded path's length, reported along the original beam)."""
    c, s = np.cos(phi), np.sin(phi)
    d_wall = np.min([_hit(ox, oy, c, s, w) for w in walls], axis=0)
    if special is None:
        return d_wall
    d_sp = _hit(ox, oy, c, s, special)
    x0, y0, x1, y1 = special
    tx, ty = (x1 - x0), (y1 - y0)
    n = math.hypot(tx, ty)
    nx, ny = -ty / n, tx / n
    inc = np.arccos(np.clip(np.abs(c * nx + s * ny), 0, 1))
    first = d_sp < d_wall
    out = d_wall.copy()
    out[first & (inc <= cone_rad)] = d_sp[first & (inc <= cone_rad)]
    if kind == "mirror":
        fold = first & (inc > cone_rad)
        d_at = np.where(np.isfinite(d_sp), d_sp, 0.0)  # a miss (inf) folds nowhere
        px, py = ox + d_at * c, oy + d_at * s
        dot = c * nx + s * ny
        rc, rs = c - 2 * dot * nx, s - 2 * dot * ny
        rest = np.min([_hit(px, py, rc, rs, w) for w in walls], axis=0)
        out[fold] = d_sp[fold] + rest[fold]
    return out


ROOM = [(-3.0, -1.0, 3.0, -1.0), (3.0, -1.0, 3.0, 4.0), (3.0, 4.0, -3.0, 4.0),
        (-3.0, 4.0, -3.0, -1.0)]


def scene(kind: str | None, cone_deg: float = 4.0, seed: int = 0):
    """Rays of a robot driving along y = 0 from x = -2 to 2 in a 6 x 5 m room, a 2 m
    special segment at y = 1.2 (x -1..1) when `kind` is given; a 0.5 deg scanner."""
    rng = np.random.default_rng(seed)
    special = (-1.0, 1.2, 1.0, 1.2) if kind else None
    walls = list(ROOM)
    if kind == "glass":
        walls.append((-1.0, 3.0, 1.0, 3.0))      # a table seen through the pane
    phi = np.radians(np.arange(-180.0, 180.0, 0.5))
    scans = []
    for x in np.arange(-2.0, 2.0001, 0.04):
        oy = rng.normal(0.0, 0.005)
        r = _cast(np.full(phi.size, x), np.full(phi.size, oy), phi, walls, special, kind,
                  math.radians(cone_deg))
        r = r + rng.normal(0.0, 0.005, r.size)
        ok = np.isfinite(r) & (r < 12.0)
        scans.append(map_rays(np.full(ok.sum(), x), np.full(ok.sum(), oy), phi[ok], r[ok]))
    return scans


def _build(scans, p=P):
    g = ReflectionGrid.from_params(RES, -3.5, -1.5, p)
    for rays in scans:
        g.add_returns(rays)
    g.update_lines(p.line_radius_cells, p.min_normal_hits, p.narrow_resultant,
                          p.normal_agree_rad)
    for rays in scans:
        g.add_passes(rays)
    res = classify(g, p, both_sides=True)
    for _ in range(p.max_rounds):
        if not res.surfaces:
            break
        g.clear_via(res.surfaces, min_hits=p.min_normal_hits)
        for rays in scans:
            g.attribute(rays, res.first_crossing)
        before = res.surface_id >= 0
        res = classify(g, p, both_sides=True)
        if np.array_equal(before, res.surface_id >= 0):
            break
    return g, res


def _cells_near(res, x0, y0, x1, y1, tol_cells=1):
    """Mask of the result's cells within `tol_cells` cells of segment (x0,y0)-(x1,y1)."""
    ix0, iy0, nx, ny = res.window
    xs = res.x0 + (np.arange(nx) + ix0 + 0.5) * res.cell_m
    ys = res.y0 + (np.arange(ny) + iy0 + 0.5) * res.cell_m
    X, Y = np.meshgrid(xs, ys)
    tx, ty = x1 - x0, y1 - y0
    t = np.clip(((X - x0) * tx + (Y - y0) * ty) / max(tx * tx + ty * ty, 1e-12), 0, 1)
    d = np.hypot(X - (x0 + t * tx), Y - (y0 + t * ty))
    return d <= (tol_cells + 0.5) * res.cell_m


def _length_drawn(res, seg, codes):
    """Share of the segment's length (per cell-length step) with a cell of `codes` within
    one cell."""
    x0, y0, x1, y1 = seg
    cls = np.isin(res.classes, codes)
    n = int(math.hypot(x1 - x0, y1 - y0) / res.cell_m)
    ok = 0
    for k in range(n):
        f = (k + 0.5) / n
        near = _cells_near(res, x0 + f * (x1 - x0), y0 + f * (y1 - y0),
                           x0 + f * (x1 - x0), y0 + f * (y1 - y0))
        ok += bool((cls & near).any())
    return ok / n


SPECULAR = [CLASS_CODES[k] for k in ("glass", "mirror", "other_specular")]


def test_a_pane_seen_from_a_moving_robot_is_drawn_as_glass():
    _, res = _scene_result("glass")
    pane = (-1.0, 1.2, 1.0, 1.2)
    assert _length_drawn(res, pane, [CLASS_CODES["glass"]]) >= 0.9
    # nothing else is specular: the walls and the table behind the pane are not
    near = _cells_near(res, *pane)
    assert not np.isin(res.classes[~near], SPECULAR).any()
    # the pane is occupied in the map; the plain map lacks most of it
    assert (res.occupancy[near & (res.classes == CLASS_CODES["glass"])] == 100).all()
    assert (res.plain[near] == 100).sum() < 0.5 * (res.occupancy[near] == 100).sum()
    # the table behind the pane is real: kept, not a ghost
    table = _cells_near(res, -0.8, 3.0, 0.8, 3.0)
    assert (res.occupancy[table] == 100).sum() >= 0.8 * (res.plain[table] == 100).sum() > 0
    assert not (res.classes[table] == CLASS_CODES["ghost"]).any()
    kinds = {s.kind for s in res.surfaces}
    assert kinds == {"glass"}


def test_a_mirror_is_drawn_and_its_ghost_room_left_out():
    _, res = _scene_result("mirror")
    mirror = (-1.0, 1.2, 1.0, 1.2)
    assert _length_drawn(res, mirror, [CLASS_CODES["mirror"]]) >= 0.9
    # the folded beams draw the room in front behind the mirror (the wall behind the robot
    # mirrored to y = 3.4): the plain map
    # has those ghost walls, the reflection-aware one keeps none of them
    ys = res.y0 + (np.arange(res.window[3]) + res.window[1] + 0.5) * res.cell_m
    xs = res.x0 + (np.arange(res.window[2]) + res.window[0] + 0.5) * res.cell_m
    behind = ((ys > 1.2 + 2 * RES) & (ys < 4.0 - 2 * RES))[:, None] \
        & (np.abs(xs) < 3.0 - 2 * RES)[None, :]        # not the side walls
    plain_ghost = (res.plain == 100) & behind
    assert plain_ghost.sum() > 20
    assert ((res.occupancy == 100) & plain_ghost).sum() <= 0.05 * plain_ghost.sum()
    assert (res.classes[plain_ghost] == CLASS_CODES["ghost"]).mean() >= 0.9
    assert {s.kind for s in res.surfaces} == {"mirror"}


def test_a_clean_room_has_nothing_specular_and_the_plain_map():
    _, res = _scene_result(None)
    assert not np.isin(res.classes, [*SPECULAR, CLASS_CODES["ghost"]]).any()
    assert res.surfaces == ()
    assert np.array_equal(res.occupancy, res.plain)


_CACHE: dict = {}


def _scene_result(kind):
    if kind not in _CACHE:
        _CACHE[kind] = _build(scene(kind))
    return _CACHE[kind]


@pytest.mark.parametrize("cone_deg", [2.0, 30.0])
def test_the_band_covers_narrow_and_wide_returning_panes(cone_deg):
    """A triangulation scanner sees a pane within a few degrees, a sensitive time-of-flight
    one to ~30 deg: both are glass with the one band."""
    _, res = _build(scene("glass", cone_deg=cone_deg, seed=1))
    assert _length_drawn(res, (-1.0, 1.2, 1.0, 1.2), [CLASS_CODES["glass"]]) >= 0.9


def reference_counts(g: ReflectionGrid, scans):
    """The grid's counts by a plain loop over scans, beams and half-cell samples: hits, seen,
    hit scans, direction counts of returns and of through-crossings (the crossing rule on the
    grid's own surface lines)."""
    ix0, iy0, nx, ny = g.extent()
    B = g.bins
    hits = np.zeros((ny, nx), np.int64)
    seen = np.zeros((ny, nx), np.int64)
    hit_scans = np.zeros((ny, nx), np.int64)
    hits_b = np.zeros((ny, nx, B), np.int64)
    passes_b = np.zeros((ny, nx, B), np.int64)
    line = g.dense("line")
    res = g.cell_m

    def cell(x, y):
        return (math.floor((x - g.x0) / res) - ix0, math.floor((y - g.y0) / res) - iy0)

    def bin_of(phi):
        # the expression direction_bin uses (beams on a bin edge fall on the same side)
        return min(math.floor((phi % (2 * math.pi)) * (B / (2 * math.pi))), B - 1)

    for rays in scans:
        hit_cells = set()
        for i in range(rays.r.size):
            c, r = cell(rays.ex[i], rays.ey[i])
            hits[r, c] += 1
            seen[r, c] += 1
            hits_b[r, c, bin_of(rays.phi[i])] += 1
            hit_cells.add((c, r))
        for c, r in hit_cells:
            hit_scans[r, c] += 1
        for i in range(rays.r.size):
            crossed = set()
            k = max(math.floor((rays.r[i] - 0.5 * res) / (0.5 * res)), 0)
            for j in range(k):
                d = (j + 0.5) * 0.5 * res
                cc = cell(rays.ox[i] + d * math.cos(rays.phi[i]),
                          rays.oy[i] + d * math.sin(rays.phi[i]))
                if cc in crossed or cc in hit_cells:
                    continue
                crossed.add(cc)
                c, r = cc
                seen[r, c] += 1
                lx, ly, nxl, nyl = line[r, c]
                if not math.isfinite(lx):
                    continue
                s_o = (rays.ox[i] - lx) * nxl + (rays.oy[i] - ly) * nyl
                s_e = (rays.ex[i] - lx) * nxl + (rays.ey[i] - ly) * nyl
                dc, ds = math.cos(rays.phi[i]), math.sin(rays.phi[i])
                t = -s_o / (dc * nxl + ds * nyl)
                qx = rays.ox[i] + t * dc - (g.x0 + (c + ix0 + 0.5) * res)
                qy = rays.oy[i] + t * ds - (g.y0 + (r + iy0 + 0.5) * res)
                if s_o * s_e < 0 and abs(s_e) > g.pass_margin_m and qx * qx + qy * qy <= res * res:
                    passes_b[r, c, bin_of(rays.phi[i])] += 1
    return hits, seen, hit_scans, hits_b, passes_b


def test_accumulation_matches_a_plain_loop():
    scans = scene("glass", seed=3)[::10]
    g = ReflectionGrid.from_params(RES, -3.5, -1.5, P)
    for rays in scans:
        g.add_returns(rays)
    g.update_lines(P.line_radius_cells, P.min_normal_hits, P.narrow_resultant, P.normal_agree_rad)
    for rays in scans:
        g.add_passes(rays)
    ref = reference_counts(g, scans)
    for name, want in zip(("hits", "seen", "hit_scans", "hits_b", "passes_b"), ref,
                          strict=True):
        assert np.array_equal(g.dense(name).astype(np.int64), want), name
    assert ref[4].sum() > 100          # the pane was crossed: the rule was exercised


def test_tiles_are_allocated_where_beams_go_and_can_be_dropped():
    scans = scene(None)[:3]
    g = ReflectionGrid(RES, -3.5, -1.5, direction_bins=P.direction_bins, tile_cells=16,
                       pass_margin_m=P.pass_margin_m)
    for rays in scans:
        g.add(rays)
    n = len(g.tiles)
    assert 35 <= n <= 9 * 7     # 0.8 m tiles over a 6 x 5 m room (its walls on tile edges)
    before = g.nbytes
    dropped = g.drop_tiles_outside(-2.0, 0.0, 1.5)
    assert dropped > 0
    assert len(g.tiles) == n - dropped
    assert g.nbytes < before
    assert g.nbytes == sum(t.nbytes for t in g.tiles.values())


def test_attribution_marks_the_beams_through_a_surface():
    g, res = _scene_result("glass")
    scans = scene("glass")
    rays = scans[len(scans) // 2]            # the robot at x = 0
    via = g.attribute(rays, res.first_crossing)
    # a beam is via the pane exactly when it crosses the pane's line within its extent,
    # upward, and returns well behind it (the pane's own returns are not)
    c, s = np.cos(rays.phi), np.sin(rays.phi)
    t = (1.2 - rays.oy) / np.where(np.abs(s) > 1e-9, s, np.nan)
    x_at = rays.ox + t * c
    crosses = (s > 0) & (np.abs(x_at) < 1.0) & (rays.ey > 1.2 + P.pass_margin_m + RES)
    assert crosses.sum() > 50
    # judged away from the pane's ends (its cells reach half a cell beyond them) and from
    # the scene's 4 deg edge between returning and transmitting (one or two cells there
    # may miss the surface's run)
    inc = np.degrees(np.abs(np.arctan2(c, s)))
    clear = (np.abs(np.abs(x_at) - 1.0) > 0.06) & ((inc < 3.0) | (inc > 6.0))
    assert np.array_equal((via >= 0)[clear], crosses[clear])


def _loop_first_crossing(rays, surfaces, margin, cell_m):
    """Plain loop: per beam, per surface, the segment crossed from its front, within its
    ends plus half a cell, the return more than `margin` behind its line; the nearest."""
    sid, dist = [], []
    for i in range(rays.r.size):
        c, s = math.cos(rays.phi[i]), math.sin(rays.phi[i])
        best, best_t = -1, math.inf
        for f in surfaces:
            nx, ny = math.cos(f.normal_rad), math.sin(f.normal_rad)
            mx, my = 0.5 * (f.p0[0] + f.p1[0]), 0.5 * (f.p0[1] + f.p1[1])
            den = c * nx + s * ny
            s_o = (rays.ox[i] - mx) * nx + (rays.oy[i] - my) * ny
            s_e = (rays.ex[i] - mx) * nx + (rays.ey[i] - my) * ny
            if den <= 0.0 or s_o >= 0.0 or s_e <= margin:
                continue
            t = -s_o / den
            qx, qy = rays.ox[i] + t * c, rays.oy[i] + t * s
            along = (qx - mx) * -ny + (qy - my) * nx
            if abs(along) <= 0.5 * f.length_m + 0.5 * cell_m and t < best_t:
                best, best_t = f.sid, t
        sid.append(best)
        dist.append(best_t)
    return np.array(sid), np.array(dist)


def test_first_crossing_matches_a_plain_loop():
    from sentinel_slam.core.reflections import ReflectionMap, Surface

    rng = np.random.default_rng(5)
    surfaces = []
    for k in range(5):
        cx, cy = rng.uniform(-2, 2, 2)
        a = rng.uniform(0, 2 * math.pi)
        half = rng.uniform(0.2, 1.0)
        tx, ty = -math.sin(a), math.cos(a)
        surfaces.append(Surface(k, "glass", (cx - half * tx, cy - half * ty),
                                (cx + half * tx, cy + half * ty), a, np.zeros((0, 2), int)))
    n = 3000
    ox, oy = rng.uniform(-3, 3, n), rng.uniform(-3, 3, n)
    rays = map_rays(ox, oy, rng.uniform(-math.pi, math.pi, n), rng.uniform(0.1, 6.0, n))
    z = np.zeros((1, 1))
    rm = ReflectionMap(RES, 0.0, 0.0, (0, 0, 1, 1), z.astype(np.uint8), z.astype(np.int8),
                       z.astype(np.int8), z.astype(np.int32), tuple(surfaces), True)
    sid, dist = rm.first_crossing(rays, P.pass_margin_m)
    ref_sid, ref_dist = _loop_first_crossing(rays, surfaces, P.pass_margin_m, RES)
    assert (ref_sid >= 0).sum() > 100            # the test crosses surfaces
    np.testing.assert_array_equal(sid, ref_sid)
    np.testing.assert_allclose(dist[sid >= 0], ref_dist[sid >= 0], rtol=0, atol=1e-9)
    assert np.all(np.isinf(dist[sid < 0]))


def test_groups_match_a_plain_loop():
    """Specular entries (cell, side direction) join when neighbouring and facing within the
    angle as directions: against a plain union-find over every pair."""
    from sentinel_slam.core.reflections import specular_groups

    rng = np.random.default_rng(2)
    shape = (12, 14)
    cells = rng.integers(0, 12 * 14, 60)
    rows, cols = np.divmod(np.unique(cells), shape[1])
    side = rng.choice([0.1, 0.3, math.pi, 2 * math.pi - 0.1], rows.size)
    # a second entry (the other side) in some cells
    two = rng.random(rows.size) < 0.4
    rows = np.concatenate([rows, rows[two]])
    cols = np.concatenate([cols, cols[two]])
    side = np.concatenate([side, np.mod(side[two] + math.pi, 2 * math.pi)])
    agree = 0.5236
    label = specular_groups(rows, cols, side, shape, agree)
    k = rows.size
    parent = list(range(k))

    def find(a):
        while parent[a] != a:
            a = parent[a]
        return a

    for a in range(k):
        for b in range(k):
            near = max(abs(rows[a] - rows[b]), abs(cols[a] - cols[b])) == 1
            d = abs((side[a] - side[b] + math.pi) % (2 * math.pi) - math.pi)
            if near and d <= agree:
                parent[find(a)] = find(b)
    ref = np.array([find(a) for a in range(k)])
    # the same partition
    for a in range(k):
        np.testing.assert_array_equal(label == label[a], ref == ref[a])


def test_two_sided_matches_a_plain_loop():
    """A run is two-sided when each side of its normal holds the share of its oblique beams:
    against a loop over the bins and their incidence."""
    from sentinel_slam.core.specular_surfaces import two_sided

    rng = np.random.default_rng(5)
    B = P.direction_bins
    for _ in range(200):
        beams = rng.integers(0, 50, B) * (rng.random(B) < 0.3)
        normal = rng.uniform(0.0, 2 * math.pi)
        left = right = 0
        for b in range(B):
            theta = (b + 0.5) * 2 * math.pi / B
            d = (theta - normal + math.pi) % (2 * math.pi) - math.pi
            if P.band_rad < abs(d) <= P.grazing_rad:
                if d > 0:
                    left += beams[b]
                else:
                    right += beams[b]
        ref = left + right > 0 and min(left, right) >= P.oblique_side_share * (left + right)
        assert two_sided(beams, normal, P) == ref


def test_a_face_crossed_obliquely_from_one_side_only_is_no_pane():
    """The cells a wall's end was drawn into beyond the real one (pose error) are crossed only
    by the beams going round that end, turned one way from the normal; a pane beside the path
    is crossed ahead of the robot and behind it."""
    from sentinel_slam.core.specular_surfaces import two_sided

    B = P.direction_bins
    normal = math.pi / 2                   # beams travelling +y returned
    theta = (np.arange(B) + 0.5) * 2 * math.pi / B
    d = (theta - normal + math.pi) % (2 * math.pi) - math.pi
    oblique = (np.abs(d) > P.band_rad) & (np.abs(d) <= P.grazing_rad)
    one_side = np.where(oblique & (d > 0), 40, 0)
    both = np.where(oblique, 40, 0)
    assert not two_sided(one_side, normal, P)
    assert two_sided(both, normal, P)
    # a few stray beams on the other side do not make it a pane
    assert not two_sided(one_side + np.where(oblique & (d < 0), 1, 0), normal, P)


def test_a_pane_is_drawn_one_cell_thick_along_its_segment():
    """The map draws a surface as the cells its segment crosses: the scatter of its returns
    either side (noise, pose error) is not glass, and a pane drawn two cells thick would stop
    the beams that pass just outside its ends."""
    from sentinel_slam.core.specular_surfaces import segment_cells

    _, res = _scene_result("glass")
    (s,) = [t for t in res.surfaces if t.kind == "glass"][:1]
    drawn = segment_cells(s, res.x0, res.y0, res.cell_m, res.window)
    ix0, iy0, _, _ = res.window
    occ = res.occupancy == 100
    on = np.zeros_like(occ)
    on[drawn[:, 1] - iy0, drawn[:, 0] - ix0] = True
    assert occ[on].all()
    # every specular cell is on a segment; the pane's columns hold one occupied cell (two
    # where the line steps from one row to the next)
    assert not (np.isin(res.classes, SPECULAR) & ~on).any()
    near = _cells_near(res, -0.9, 1.2, 0.9, 1.2)
    per_column = (occ & near).sum(axis=0)
    assert per_column[per_column > 0].max() <= 2
    assert np.median(per_column[per_column > 0]) == 1


def test_returns_from_behind_a_wall_are_a_reflections_not_structure():
    """A beam the room's wall stops cannot return from behind it: a return drawn there (a
    pane's grazing image of the room, multipath) came by a fold. The plain map draws such
    returns as a wall outside the room; the reflection-aware map classes them ghost and keeps
    the room's wall."""
    _, res = _build(_behind_wall_scans())
    behind = _cells_near(res, -0.5, -1.6, 0.5, -1.6)
    wall = _cells_near(res, -2.5, -1.0, 2.5, -1.0, tol_cells=0)
    assert (res.plain[behind] == 100).sum() >= 10
    assert not (res.occupancy[behind] == 100).any()
    assert (res.classes[behind & (res.plain == 100)] == CLASS_CODES["ghost"]).all()
    assert (res.occupancy[wall] == 100).sum() >= 0.95 * (res.plain[wall] == 100).sum()
    # the pane is drawn as before
    assert _length_drawn(res, (-1.0, 1.2, 1.0, 1.2), [CLASS_CODES["glass"]]) >= 0.9


def test_line_share_matches_a_plain_loop():
    """The share of the direct returns within a cell of a run, of those within the reach
    along its normal: against a loop over the run's cells and the offsets."""
    from sentinel_slam.core.specular_surfaces import line_share

    rng = np.random.default_rng(7)
    for _ in range(30):
        hits = rng.integers(0, 20, (30, 30))
        n = int(rng.integers(3, 10))
        rows = np.full(n, int(rng.integers(5, 25)))
        cols = np.arange(n) + int(rng.integers(0, 20))
        normal = float(rng.uniform(0, 2 * math.pi))
        reach = int(rng.integers(1, 7))
        near: dict = {}
        for r0, c0 in zip(rows, cols, strict=True):
            for j in range(-reach, reach + 1):
                c = math.floor(c0 + 0.5 + j * math.cos(normal))
                r = math.floor(r0 + 0.5 + j * math.sin(normal))
                if 0 <= r < 30 and 0 <= c < 30:
                    near[(r, c)] = min(near.get((r, c), abs(j)), abs(j))
        total = sum(hits[k] for k in near)
        on = sum(hits[k] for k, j in near.items() if j <= 1)
        ref = on / total if total else 0.0
        assert line_share(hits, rows, cols, normal, reach) == pytest.approx(ref, rel=1e-12)


def test_a_haze_in_front_of_a_face_is_no_pane_a_line_is():
    """Foil's multipath puts spurious ranges anywhere short of its face: a haze of returns tens
    of centimetres deep in front of it, with the face's own returns behind. A pane's returns
    lie on its line."""
    from sentinel_slam.core.specular_surfaces import line_share

    hits = np.zeros((40, 40), np.int64)
    rows, cols = np.full(10, 20), np.arange(15, 25)
    pane = hits.copy()
    pane[20, 15:25] = 30                   # on the line
    pane[21, 15:25] = 5                    # scatter into the next row
    assert line_share(pane, rows, cols, math.pi / 2, 6) > 0.9
    haze = hits.copy()
    haze[14:21, 15:25] = 4                 # 0.3 m of spurious returns up to the run
    haze[26, 15:25] = 60                   # the face itself, 0.3 m beyond
    assert line_share(haze, rows, cols, -math.pi / 2, 6) < P.line_return_share


def _behind_wall_scans(every: int = 1):
    """The glass scene with returns drawn 0.6 m behind the room's south wall (y = -1)."""
    scans = []
    targets = [(x, -1.6) for x in np.arange(-0.5, 0.51, 0.1)]
    for k, rays in enumerate(scene("glass")):
        r = rays.r.copy()
        if k % every == 0:
            ox, oy = float(rays.ox[0]), float(rays.oy[0])
            for gx, gy in targets:
                a = math.atan2(gy - oy, gx - ox)
                j = int(np.argmin(np.abs(np.angle(np.exp(1j * (rays.phi - a))))))
                r[j] = math.hypot(gx - ox, gy - oy)
        scans.append(map_rays(rays.ox, rays.oy, rays.phi, r))
    return scans


def test_blocked_counts_match_a_plain_loop():
    """The beams through opaque structure (a cell returning at least min_hits and at least
    its crossings of a direction, a surface's cells not to the beams into its front) before
    their return, after any surface they went through: against a loop over beams and
    half-cell samples with the crossing rule written out."""
    scans = _behind_wall_scans(every=3)
    g, res = _build(scans)
    B, res_m = g.bins, g.cell_m
    window = g.extent()
    ix0, iy0, nx, ny = window
    direct_b = g.dense("hits_b").astype(np.int64) - g.dense("via_hits_b")
    opaque = (direct_b >= P.min_normal_hits) & (direct_b >= g.dense("passes_b"))
    theta = (np.arange(B) + 0.5) * (2 * math.pi / B)
    for s in res.surfaces:
        into = np.cos(theta - s.normal_rad) > 0.0
        for cx, cy in s.cells.tolist():
            opaque[cy - iy0, cx - ix0, into] = False
    line = g.dense("line")
    g.clear_via(res.surfaces, min_hits=P.min_normal_hits)
    want_h = np.zeros((ny, nx), np.int64)
    want_s = np.zeros((ny, nx), np.int64)
    want_b = np.zeros((ny, nx, B), np.int64)

    def cell(x, y):
        return (math.floor((x - g.x0) / res_m) - ix0, math.floor((y - g.y0) / res_m) - iy0)

    def bin_of(phi):
        return min(math.floor((phi % (2 * math.pi)) * (B / (2 * math.pi))), B - 1)

    for rays in scans[::4]:
        g.attribute(rays, res.first_crossing)
        sid, d_cross = res.first_crossing(rays, g.pass_margin_m)
        for i in range(rays.r.size):
            after = d_cross[i] if sid[i] >= 0 else 0.0
            b = bin_of(rays.phi[i])
            dc, ds = math.cos(rays.phi[i]), math.sin(rays.phi[i])
            first: dict = {}
            k = max(math.floor((rays.r[i] - 0.5 * res_m) / (0.5 * res_m)), 0)
            for j in range(k):
                d = (j + 0.5) * 0.5 * res_m
                first.setdefault(cell(rays.ox[i] + d * dc, rays.oy[i] + d * ds), d)
            d_block = math.inf
            for (c, r), d in first.items():
                if d <= after or not (0 <= r < ny and 0 <= c < nx) or not opaque[r, c, b]:
                    continue
                lx, ly, nxl, nyl = line[r, c]
                if not math.isfinite(lx):
                    continue
                s_o = (rays.ox[i] - lx) * nxl + (rays.oy[i] - ly) * nyl
                s_e = (rays.ex[i] - lx) * nxl + (rays.ey[i] - ly) * nyl
                t = -s_o / (dc * nxl + ds * nyl)
                qx = rays.ox[i] + t * dc - (g.x0 + (c + ix0 + 0.5) * res_m)
                qy = rays.oy[i] + t * ds - (g.y0 + (r + iy0 + 0.5) * res_m)
                if s_o * s_e < 0 and abs(s_e) > g.pass_margin_m \
                        and qx * qx + qy * qy <= res_m * res_m:
                    d_block = min(d_block, d)
            if not math.isfinite(d_block):
                continue
            for (c, r), d in first.items():
                if d > d_block:
                    want_s[r, c] += 1
            c, r = cell(rays.ex[i], rays.ey[i])
            want_h[r, c] += 1
            want_s[r, c] += 1
            want_b[r, c, b] += 1
    assert want_h.sum() > 20                # the rule was exercised
    assert np.array_equal(g.dense("blocked_hits").astype(np.int64), want_h)
    assert np.array_equal(g.dense("blocked_seen").astype(np.int64), want_s)
    assert np.array_equal(g.dense("blocked_hits_b").astype(np.int64), want_b)
