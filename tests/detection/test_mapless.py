"""Map-less detectors (evidence grid, mirror symmetry, flicker): loop references, synthetic
glass / mirror / foil scenes cast here from first principles, and the real recordings."""

from __future__ import annotations

import math

import numpy as np
import pytest

from real_recordings import real_recording
from sentinel_slam.core import kernels
from sentinel_slam.core.detectors import REGISTRY, build_detectors
from sentinel_slam.core.detectors.base import ScanContext
from sentinel_slam.core.detectors.evidence import (
    Evidence,
    OdomGrid,
    Rays,
    beam_rays,
    crossings,
    direction_bin,
    near_bits,
)
from sentinel_slam.core.detectors.flicker import MAX_PASSES, Flicker, consensus, reproject
from sentinel_slam.core.detectors.mirror import Mirror, fold
from sentinel_slam.core.map_consistency import LaserMotion
from sentinel_slam.params import Params, get_profile
from sentinel_slam.types import Scan

N = 720
INC = 2 * math.pi / N
WALLS = np.array([[0.0, 0.0, 6.0, 0.0], [6.0, 0.0, 6.0, 4.0], [6.0, 4.0, 0.0, 4.0],
                  [0.0, 4.0, 0.0, 0.0]])
PANE = np.array([2.0, 1.0, 2.0, 3.0])   # a vertical pane / mirror at x = 2, y in [1, 3]


def _hit(ox, oy, dx, dy, seg):
    """Ray parameter t of rays (o, d) against segments (S, 4); inf when missed: (R, S)."""
    ax, ay, bx, by = (seg[:, k][None, :] for k in range(4))
    ex, ey = bx - ax, by - ay
    den = dx[:, None] * ey - dy[:, None] * ex
    qx, qy = ax - ox[:, None], ay - oy[:, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (qx * ey - qy * ex) / den
        u = (qx * dy[:, None] - qy * dx[:, None]) / den
    ok = (np.abs(den) > 1e-12) & (t > 1e-9) & (u >= 0) & (u <= 1)
    return np.where(ok, t, np.inf)


def cast(x, y, yaw, kind, rng=None, noise=0.0):
    """Ranges from laser pose (x, y, yaw) in the box room with the pane made of `kind`:
    'opaque', 'glass' (returns within 4 deg of normal, else transmits) or 'mirror' (returns
    within 2 deg, else folds: the folded path length along the beam). Returns (ranges,
    wrong) where wrong marks returns off the opaque-world range."""
    th = -math.pi + np.arange(N) * INC
    dx, dy = np.cos(th + yaw), np.sin(th + yaw)
    ox, oy = np.full(N, x), np.full(N, y)
    t_wall = _hit(ox, oy, dx, dy, WALLS).min(axis=1)
    t_pane = _hit(ox, oy, dx, dy, PANE[None, :])[:, 0]
    on_pane = t_pane < t_wall
    r = np.where(on_pane, t_pane, t_wall)
    truth = r.copy()
    if kind != "opaque":
        inc_deg = np.degrees(np.arccos(np.abs(dx)))  # pane normal is the x axis
        band = 4.0 if kind == "glass" else 2.0
        through = on_pane & (inc_deg > band)
        t_pane = np.where(on_pane, t_pane, 0.0)
        if kind == "glass":
            r = np.where(through, t_wall, r)
        else:
            px, py = ox + t_pane * dx, oy + t_pane * dy
            fx, fy = -dx, dy
            t2 = _hit(px, py, fx, fy, WALLS).min(axis=1)
            r = np.where(through, t_pane + t2, r)
    if noise:
        r = r + rng.normal(0.0, noise, N)
    return r.astype(np.float32), np.abs(r - truth) > 0.05


def drive(kind, n_scans=60, speed=0.2, x0=1.0, y0=0.6, noise=0.0, seed=0, yaw=0.0):
    """Contexts and wrong-beam labels of a robot driving north at x0 (laser yaw `yaw`)."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n_scans):
        y = y0 + speed * 0.1 * k
        r, wrong = cast(x0, y, yaw, kind, rng, noise)
        sc = Scan(ranges=r, angle_min=-math.pi, angle_increment=INC, range_min=0.05,
                  range_max=12.0, stamp_ns=1_000_000_000 + k * 100_000_000)
        valid = np.isfinite(r) & (r > 0.05) & (r < 12.0)
        lm = LaserMotion(x0, y, yaw, 0.0, 0.0, 0.0)   # scans are cast at one pose: no sweep
        out.append((ScanContext(scan=sc, valid=valid, limits=(0.05, 12.0), laser_in_odom=lm),
                    wrong))
    return out


def _params(**kv) -> Params:
    base = {"detection.evidence.enabled": True, "detection.mirror.enabled": True,
            "detection.flicker.enabled": True}
    return Params().with_values({**base, **kv})


# ---------------------------------------------------------------------------- registry


def test_detectors_are_registered_off_in_the_paper_and_on_in_deployment():
    for name in ("evidence", "mirror", "flicker"):
        assert name in REGISTRY
    mapless = {"evidence", "mirror", "flicker"}
    assert not mapless & {d.name for d in build_detectors(get_profile("paper"))}
    assert mapless <= {d.name for d in build_detectors(get_profile("deployment"))}
    assert mapless <= {d.name for d in build_detectors(_params())}


def test_with_a_reference_map_they_step_aside_unless_asked():
    ctx, _ = drive("glass", 1)[0]
    mapped = ScanContext(scan=ctx.scan, valid=ctx.valid, limits=ctx.limits,
                         laser_in_odom=ctx.laser_in_odom, ref_map=object())
    for cls, key in ((Evidence, "evidence"), (Mirror, "mirror"), (Flicker, "flicker")):
        res = cls(_params()).score(mapped)
        assert res.reason == "map given"
        assert res.flags is None
        res = cls(_params(**{f"detection.{key}.when_map": True})).score(mapped)
        assert res.reason == ""
        assert res.flags is not None


def test_no_odom_pose_is_reported_not_guessed():
    ctx, _ = drive("opaque", 1)[0]
    bare = ScanContext(scan=ctx.scan, valid=ctx.valid, limits=ctx.limits)
    for cls in (Evidence, Mirror, Flicker):
        res = cls(_params()).score(bare)
        assert math.isnan(res.score)
        assert res.reason == "no odom pose"
        assert res.flags is None


# ---------------------------------------------------------------------------- evidence grid


def _loop_surface(grid: OdomGrid, loc: int, min_hits: int) -> list[int]:
    """Surface bins of a cell, from its counts, one bin at a time."""
    out = []
    for b in range(grid.n_bins):
        h, q = int(grid.hits[loc, b]), int(grid.passes[loc, b])
        if h >= min_hits and h >= grid.hit_share * (h + q):
            out.append(b)
    return out


def _loop_narrow(surf: list[int], nb: int) -> bool:
    return len(surf) == 1 or (len(surf) == 2 and (surf[1] - surf[0]) % nb in (1, nb - 1))


def _loop_moments(grid: OdomGrid, hits) -> dict[int, list[float]]:
    """Per local cell: count, sums of u, v, u^2, v^2, u v of the returns (x, y) in `hits`, in
    the cell's own coordinates, one return at a time."""
    mom: dict[int, list[float]] = {}
    inv = 1.0 / grid.cell_m
    for x, y in hits:
        gx, gy = math.floor(x * inv), math.floor(y * inv)
        lx, ly = gx - grid.origin[0], gy - grid.origin[1]
        if not (0 <= lx < grid.n and 0 <= ly < grid.n):
            continue
        u, v = x - gx * grid.cell_m, y - gy * grid.cell_m
        m = mom.setdefault(ly * grid.n + lx, [0.0] * 6)
        for j, val in enumerate((1.0, u, v, u * u, v * v, u * v)):
            m[j] += val
    return mom


def _loop_through(grid, mom, loc, gx, gy, ox, oy, phi, margin):
    """The extent test for one sample, written out."""
    k, su, sv, suu, svv, suv = mom[loc]
    mu, mv = su / k, sv / k
    dc, ds = float(grid.dir_c[loc]), float(grid.dir_s[loc])
    norm = math.sqrt(dc * dc + ds * ds)
    nx, ny = dc / norm, ds / norm
    tx, ty = -ny, nx
    var_t = tx * tx * (suu / k - mu * mu) + ty * ty * (svv / k - mv * mv) \
        + 2.0 * tx * ty * (suv / k - mu * mv)
    ext = math.sqrt(max(var_t, 0.0) * 3.0)
    c, s = np.cos(phi), np.sin(phi)
    ou, ov = ox - gx * grid.cell_m, oy - gy * grid.cell_m
    un = c * nx + s * ny
    if abs(un) <= 1e-6:
        return False
    t = ((mu - ou) * nx + (mv - ov) * ny) / un
    tau = (ou + t * c - mu) * tx + (ov + t * s - mv) * ty
    return abs(tau) <= ext + margin


def _loop_crossings(grid: OdomGrid, rays: Rays, margin_m, max_range_m, free_cells,
                    min_hits, mom=None, extent_margin_m=math.inf):
    """Plain-loop reference of `crossings` (one ray, one sample at a time)."""
    nb = grid.n_bins
    flagged = np.zeros(rays.r.size, dtype=bool)
    first_d = np.full(rays.r.size, np.nan)
    for i in range(rays.r.size):
        reach = min(rays.r[i] - margin_m, max_range_m)
        c = math.floor((rays.phi[i] % (2 * math.pi)) * nb / (2 * math.pi)) % nb
        near = {c, (c + 1) % nb, (c - 1) % nb}
        samples = []
        j = 0
        while (j + 0.5) * grid.cell_m < reach:
            d = (j + 0.5) * grid.cell_m
            gx = math.floor((rays.ox[i] + d * math.cos(rays.phi[i])) / grid.cell_m)
            gy = math.floor((rays.oy[i] + d * math.sin(rays.phi[i])) / grid.cell_m)
            lx, ly = gx - grid.origin[0], gy - grid.origin[1]
            samples.append((d, ly * grid.n + lx if 0 <= lx < grid.n and 0 <= ly < grid.n
                            else -1, gx, gy))
            j += 1
        for s, (d, loc, gx, gy) in enumerate(samples):
            if loc < 0:
                continue
            surf = _loop_surface(grid, loc, min_hits)
            if not surf or not _loop_narrow(surf, nb):
                continue
            if any(b in near for b in surf) or not any(b not in near for b in surf):
                continue
            behind = samples[s + 1: s + 1 + free_cells]
            if len(behind) < free_cells or any(
                    lb < 0 or grid.any_mask[lb] != 0 for _, lb, _, _ in behind):
                continue
            if mom is not None and not _loop_through(grid, mom, loc, gx, gy, rays.ox[i],
                                                     rays.oy[i], rays.phi[i],
                                                     extent_margin_m):
                continue
            flagged[i] = True
            first_d[i] = d
            break
    return flagged, first_d


@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_crossings_match_a_loop_reference(backend):
    """Both surface thresholds (the evidence test's two returns, the mirror's one) from one
    sampling pass, on each kernel backend, against the loop, without and with the extent
    test; the pass-through evidence is every sample on a cell with returns."""
    if backend == "numba":
        pytest.importorskip("numba")
    with kernels.use(backend):
        p = _params()
        ev = Evidence(p)
        seq = drive("glass", 60)
        hits = []
        for ctx, _ in seq[:55]:
            ev.score(ctx)
            r = beam_rays(ctx)
            hits += list(zip(r.ex, r.ey, strict=True))
        ctx = seq[55][0]
        rays = beam_rays(ctx)
        e = ev.p
        g = ev.grid
        crs, passes = crossings(g, rays, e.margin_m, e.max_range_m, e.free_cells, (1, 2))
        ext, _ = crossings(g, rays, e.margin_m, e.max_range_m, e.free_cells, (1, 2),
                           e.extent_margin_m)
    mom = _loop_moments(g, hits)
    for cell, m in mom.items():
        np.testing.assert_allclose(g.mom[cell], m, rtol=1e-12, atol=1e-15)
    for cr, cx, t in zip(crs, ext, (1, 2), strict=True):
        ref_f, ref_d = _loop_crossings(g, rays, e.margin_m, e.max_range_m, e.free_cells, t)
        assert cr.flagged.sum() > 20          # the scene has something to find
        np.testing.assert_array_equal(cr.flagged, ref_f)
        np.testing.assert_allclose(cr.first_d[ref_f], ref_d[ref_f], atol=1e-12)
        ref_f, ref_d = _loop_crossings(g, rays, e.margin_m, e.max_range_m, e.free_cells, t,
                                       mom, e.extent_margin_m)
        assert 0 < cx.flagged.sum() < cr.flagged.sum()
        np.testing.assert_array_equal(cx.flagged, ref_f)
        np.testing.assert_allclose(cx.first_d[ref_f], ref_d[ref_f], atol=1e-12)
    assert passes.gx.size > 0
    assert np.all(g.any_mask[g.local(passes.gx, passes.gy)] != 0)


def test_both_backends_give_the_same_grid_and_flags():
    pytest.importorskip("numba")

    def run():
        dets = build_detectors(_params())
        out = []
        for ctx, _ in drive("mirror", 50, noise=0.01):
            res = {d.name: d.score(ctx) for d in dets}
            out.append(np.concatenate([res[k].flags for k in ("evidence", "mirror", "flicker")]))
        g = next(d for d in dets if d.name == "evidence").grid
        return (np.vstack(out), g.hits.copy(), g.passes.copy(), g.dir_c.copy(),
                g.any_mask.copy(), g.mom.copy())

    fast, slow = kernels.on_both(run)
    assert fast[0].sum() > 0
    for a, b in zip(fast, slow, strict=True):
        np.testing.assert_array_equal(a, b)



def test_both_backends_count_the_same_glass_cells_and_mirror_ghosts():
    """The probable glass cells each scan crosses and the mirror's folded-endpoint test, on
    the compiled kernels and on numpy, scan by scan."""
    pytest.importorskip("numba")

    def run(kind):
        dets = build_detectors(_params())
        out = []
        for ctx, _ in drive(kind, 50, noise=0.01):
            res = {d.name: d.score(ctx) for d in dets}
            out.append((res["evidence"].values["n_glass_cells"], res["mirror"].n_flagged,
                        res["evidence"].n_flagged))
        return np.array(out)

    for kind in ("glass", "mirror"):
        fast, slow = kernels.on_both(lambda kind=kind: run(kind))
        np.testing.assert_array_equal(fast, slow)
        assert slow[:, 0].sum() > 0
        assert slow[:, 1].sum() > 0

def test_evidence_and_mirror_share_one_grid_sampled_once():
    dets = build_detectors(_params())
    ev = next(d for d in dets if d.name == "evidence")
    mi = next(d for d in dets if d.name == "mirror")
    assert ev.odom is mi.odom
    assert ev.odom.thresholds == (1, 2)
    alone_ev, alone_mi = Evidence(_params()), Mirror(_params())
    for ctx, _ in drive("mirror", 40):
        np.testing.assert_array_equal(ev.score(ctx).flags, alone_ev.score(ctx).flags)
        np.testing.assert_array_equal(mi.score(ctx).flags, alone_mi.score(ctx).flags)
    assert ev.grid.n_scans == alone_ev.grid.n_scans == 40
    np.testing.assert_array_equal(ev.grid.passes, alone_ev.grid.passes)


def test_grid_counts_match_a_loop_over_the_window_and_survive_recentring():
    # a 4 m window re-centres twice on a 2.4 m drive; the counts must stay those of a plain
    # recount of the retained scans
    p = _params(**{"detection.evidence.size_m": 4.0, "detection.evidence.window_s": 1.5})
    ev = Evidence(p)
    seq = drive("opaque", 60, speed=0.4)
    kept: list[tuple[int, np.ndarray, np.ndarray, np.ndarray]] = []
    origins = set()
    for ctx, _ in seq:
        ev.score(ctx)
        rays = beam_rays(ctx)
        kept.append((ctx.stamp_ns, rays.ex, rays.ey, rays.phi))
        origins.add(ev.grid.origin)
    g = ev.grid
    assert len(origins) >= 3
    now = seq[-1][0].stamp_ns
    ref: dict[tuple[int, int], int] = {}
    for st, ex, ey, phi in kept:
        if st < now - g.window_ns:
            continue
        for x, y, a in zip(ex, ey, phi, strict=True):
            gx, gy = math.floor(x / g.cell_m), math.floor(y / g.cell_m)
            lx, ly = gx - g.origin[0], gy - g.origin[1]
            if 0 <= lx < g.n and 0 <= ly < g.n:
                b = direction_bin(np.array([a]), g.n_bins)[0]
                key = (ly * g.n + lx, int(b))
                ref[key] = ref.get(key, 0) + 1
    hits = g.hits.reshape(-1, g.n_bins)
    got = {(int(c), int(b)): int(hits[c, b]) for c, b in zip(*np.nonzero(hits), strict=True)}
    assert got == ref


def test_glass_pane_is_found_and_clean_room_is_not_flagged():
    p = _params()
    ev = Evidence(p)
    tp = fp = fn = 0
    for ctx, wrong in drive("glass", 60):
        f = ev.score(ctx).flags
        tp += int(np.count_nonzero(f & wrong))
        fp += int(np.count_nonzero(f & ~wrong))
        fn += int(np.count_nonzero(~f & wrong))
    # every flag is a see-through beam but those passing within one cell of the pane's end
    # (the cell holds the end's returns: the grid's resolution)
    assert tp > 0
    assert tp / (tp + fp) > 0.9
    # findable: beams crossing the part of the pane swept near-normally within the window, at
    # least two direction bins (~15 deg) off its normal: about a tenth of them on this drive
    assert tp / (tp + fn) > 0.08
    assert len(ev.grid.glass_cells(p.detection.evidence.min_hits,
                                   p.detection.evidence.min_passes)) > 0
    ev = Evidence(p)
    rng_flags = [ev.score(ctx).n_flagged for ctx, _ in drive("opaque", 60, noise=0.01)]
    assert sum(rng_flags) <= 0.001 * 60 * N


def test_the_grid_is_allocated_only_once_a_pose_arrives():
    ev = Evidence(_params())
    assert ev.grid.hits.size == 0
    ctx, _ = drive("glass", 1)[0]
    ev.score(ScanContext(scan=ctx.scan, valid=ctx.valid, limits=ctx.limits))
    assert ev.grid.hits.size == 0
    ev.score(ctx)
    assert ev.grid.hits.size == ev.grid.n * ev.grid.n * ev.grid.n_bins
    ev.reset()
    assert int(ev.grid.hits.sum()) == 0


def test_evidence_is_forgotten_after_the_window():
    p = _params(**{"detection.evidence.window_s": 0.5})
    ev = Evidence(p)
    seq = drive("glass", 40)
    for ctx, _ in seq:
        ev.score(ctx)
    assert ev.grid.n_scans <= 6           # 0.5 s at 10 Hz, plus the current scan
    assert int(ev.grid.hits.sum()) <= 6 * N


def test_time_going_backwards_starts_afresh():
    ev = Evidence(_params())
    seq = drive("glass", 10)
    for ctx, _ in seq:
        ev.score(ctx)
    ev.score(seq[0][0])
    assert ev.grid.n_scans == 1


def test_near_bits_are_circular():
    b = near_bits(np.array([0, 5, 35]), 36)
    assert int(b[0]) == (1 | 2 | 1 << 35)
    assert int(b[1]) == (1 << 4 | 1 << 5 | 1 << 6)
    assert int(b[2]) == (1 | 1 << 34 | 1 << 35)


# ---------------------------------------------------------------------------- mirror


def test_fold_is_a_reflection():
    ex, ey = np.array([3.0, 2.5]), np.array([1.0, -4.0])
    fx, fy = fold(ex, ey, np.array([2.0, 2.0]), np.array([0.0, 0.0]), np.array([0.0, math.pi]))
    np.testing.assert_allclose(fx, [1.0, 1.5])
    np.testing.assert_allclose(fy, [1.0, -4.0])
    gx, gy = fold(fx, fy, np.array([2.0, 2.0]), np.array([0.0, 0.0]), np.array([0.3, 0.3]))
    hx, hy = fold(gx, gy, np.array([2.0, 2.0]), np.array([0.0, 0.0]), np.array([0.3, 0.3]))
    np.testing.assert_allclose(np.c_[hx, hy], np.c_[fx, fy], atol=1e-12)


def test_mirror_ghosts_are_found_and_glass_is_told_apart():
    out = {}
    for kind in ("mirror", "glass"):
        m = Mirror(_params())
        tp = fp = fn = 0
        for ctx, wrong in drive(kind, 60):
            f = m.score(ctx).flags
            tp += int(np.count_nonzero(f & wrong))
            fp += int(np.count_nonzero(f & ~wrong))
            fn += int(np.count_nonzero(~f & wrong))
        out[kind] = (tp, fp, fn)
    tp, fp, fn = out["mirror"]
    assert tp > 0
    assert tp / (tp + fp) > 0.95
    assert tp / (tp + fn) > 0.1
    tp_g = out["glass"][0]
    assert tp_g < 0.2 * tp      # a transmitted far end, folded back, lands in free space


# ---------------------------------------------------------------------------- flicker


def test_reproject_matches_a_loop_over_beams():
    rng = np.random.default_rng(3)
    n = 360
    inc = 2 * math.pi / n
    ox = 1.0 + 0.001 * np.arange(n)
    oy = 2.0 + 0.0005 * np.arange(n)
    yaw = 0.3 + 0.0002 * np.arange(n)
    px, py = rng.uniform(-3, 5, 200), rng.uniform(-2, 6, 200)
    idx, rng_m = reproject(px, py, ox, oy, yaw, -math.pi, inc, True)
    for k in range(px.size):
        i = 0
        for _ in range(MAX_PASSES):     # until the beam whose own pose sees the point
            a = math.atan2(py[k] - oy[i], px[k] - ox[i]) - yaw[i] + math.pi
            j = round((a % (2 * math.pi)) / inc) % n
            if j == i:
                break
            i = j
        assert idx[k] == i
        assert rng_m[k] == pytest.approx(math.hypot(px[k] - ox[i], py[k] - oy[i]), abs=1e-12)


def _sweeping(kind, n_scans, beams, span, inc_sign=1.0, seed=0):
    """Contexts of a robot turning and driving through the box room while each scan sweeps
    (a deskew per beam), cast over `beams` beams spanning `span` rad (clockwise when
    inc_sign < 0), with range noise and a few multipath returns in front."""
    rng = np.random.default_rng(seed)
    out = []
    inc = inc_sign * span / beams
    for k in range(n_scans):
        x, y, yaw = 1.5 + 0.03 * k, 1.2 + 0.02 * k, 0.3 + 0.04 * k
        th = -0.5 * inc_sign * span + np.arange(beams) * inc
        dx, dy = np.cos(th + yaw), np.sin(th + yaw)
        ox, oy = np.full(beams, x), np.full(beams, y)
        r = np.minimum(_hit(ox, oy, dx, dy, WALLS).min(axis=1),
                       _hit(ox, oy, dx, dy, PANE[None, :])[:, 0])
        r = r + rng.normal(0.0, 0.01, beams)
        bad = rng.random(beams) < 0.02
        r[bad] -= rng.uniform(0.1, 0.5, int(bad.sum()))
        sc = Scan(ranges=r.astype(np.float32), angle_min=float(th[0]), angle_increment=inc,
                  range_min=0.05, range_max=12.0, stamp_ns=k * 100_000_000,
                  time_increment=0.1 / beams)
        valid = np.isfinite(r) & (r > 0.05) & (r < 12.0)
        lm = LaserMotion(x, y, yaw, 0.3, 0.05, 0.4)
        out.append(ScanContext(scan=sc, valid=valid, limits=(0.05, 12.0), laser_in_odom=lm))
    return out


@pytest.mark.parametrize(("beams", "span", "inc_sign"), [
    (720, 2 * math.pi, 1.0),              # a full turn
    (721, 2 * math.pi - INC, 1.0),        # a full turn one beam short of closing
    (541, 1.5 * math.pi, 1.0),            # 270 degrees
    (181, math.pi, 1.0),                  # 180 degrees
    (360, 2 * math.pi, -1.0),             # clockwise
])
def test_flicker_compiled_path_flags_what_the_numpy_path_does(beams, span, inc_sign):
    """The compiled re-projection and consensus against the numpy path, scan by scan, on a
    turning, driving, sweeping laser over full and partial fields of view."""
    pytest.importorskip("numba")
    ctxs = _sweeping("opaque", 25, beams, span, inc_sign)

    def run():
        fl = Flicker(_params())
        res = [fl.score(c) for c in ctxs]
        return (np.vstack([r.flags for r in res]),
                [r.values["flicker_judged"] for r in res])

    (f_fast, j_fast), (f_slow, j_slow) = kernels.on_both(run)
    assert f_slow.sum() > 0
    assert sum(j_slow) > 0.5 * 24 * beams
    np.testing.assert_array_equal(f_fast, f_slow)
    assert j_fast == j_slow


def test_consensus_matches_a_loop():
    rng = np.random.default_rng(5)
    v = rng.normal(2.0, 0.03, (50, 9))
    v[rng.random(v.shape) < 0.3] = np.nan
    v[:5] = np.nan
    v[10, :5] = 4.0
    tol = np.full(50, 0.05)
    med, ok = consensus(v, tol, 0.6, 4)
    for i in range(50):
        xs = [x for x in v[i] if np.isfinite(x)]
        if not xs:
            assert math.isnan(med[i])
            assert not ok[i]
            continue
        m = float(np.median(xs))
        assert med[i] == pytest.approx(m)
        agree = sum(abs(x - m) <= 0.05 for x in xs)
        assert ok[i] == (len(xs) >= 4 and agree >= 0.6 * len(xs))


def test_flicker_flags_a_range_off_the_consensus_and_nothing_on_matte_walls():
    p = _params()
    fl = Flicker(p)
    seq = drive("opaque", 30, noise=0.01, seed=2)
    flags = [fl.score(ctx).flags for ctx, _ in seq[:20]]
    assert sum(int(f.sum()) for f in flags) <= 0.002 * 20 * N
    ctx = seq[20][0]
    r = np.array(ctx.scan.ranges)
    bad = [100, 300, 500]
    r[bad] = r[bad] - np.array([0.3, 0.15, 0.5], dtype=np.float32)   # multipath: in front
    sc = Scan(ranges=r, angle_min=ctx.scan.angle_min, angle_increment=INC, range_min=0.05,
              range_max=12.0, stamp_ns=ctx.stamp_ns)
    res = fl.score(ScanContext(scan=sc, valid=ctx.valid, limits=ctx.limits,
                               laser_in_odom=ctx.laser_in_odom))
    assert set(bad) <= set(np.flatnonzero(res.flags).tolist())
    assert res.n_flagged <= len(bad) + 3
    assert res.values["flicker_judged"] > 0.9 * N



@pytest.mark.parametrize("min_beams", [3, 0])
def test_flicker_leaves_a_surface_that_stepped_in_on_both_paths(min_beams):
    """Short runs on one surface (a person in the middle of the scan, another across the
    full turn's seam) are true returns, not flicker, unless object_min_beams is 0; an
    isolated short return is flagged. The compiled path (objects found inside its kernel)
    and the numpy path (surfaces.unmapped_objects) flag the same beams."""
    pytest.importorskip("numba")
    seq = drive("opaque", 22, noise=0.005, seed=4)
    ctx = seq[20][0]
    r = np.array(ctx.scan.ranges)
    middle = np.arange(200, 208)
    seam = np.r_[N - 2:N, 0:2]       # a run of 4: two beams either side of the seam
    lone = [400, 410]
    r[middle] = 0.9
    r[seam] = 0.7
    r[lone] -= 0.4
    sc = Scan(ranges=r, angle_min=ctx.scan.angle_min, angle_increment=INC, range_min=0.05,
              range_max=12.0, stamp_ns=ctx.stamp_ns)
    odd = ScanContext(scan=sc, valid=ctx.valid, limits=ctx.limits,
                      laser_in_odom=ctx.laser_in_odom)

    def run():
        fl = Flicker(_params(**{"detection.object_min_beams": min_beams}))
        for c, _ in seq[:20]:
            fl.score(c)
        return fl.score(odd).flags

    fast, slow = kernels.on_both(run)
    np.testing.assert_array_equal(fast, slow)
    assert set(lone) <= set(np.flatnonzero(slow).tolist())
    stepped_in = np.r_[middle, seam]
    if min_beams:
        assert not slow[stepped_in].any()
    else:
        assert slow[stepped_in].all()


# ---------------------------------------------------------------------------- real recordings


@pytest.mark.parametrize("name", ["intel-lab", "aces3"])
def test_real_recordings_false_alarms_stay_under_one_percent(name):
    from sentinel_slam.paper.analysis.mapless import bag_contexts, run_detectors

    p = _params()
    ctxs = list(bag_contexts(real_recording(name), p))
    assert all(c.laser_in_odom is not None for c in ctxs)   # odom TF at every scan
    valid = np.vstack([c.valid for c in ctxs])
    flags, scores, _ = run_detectors(ctxs, p)
    union = np.zeros_like(valid)
    for k in ("evidence", "mirror", "flicker"):
        assert np.all(np.isfinite(scores[k]))
        union |= flags[k]
    assert np.count_nonzero(union & valid) / np.count_nonzero(valid) <= 0.01


def test_evaluate_takes_the_office_world_and_rejects_an_unknown_one(tmp_path, capsys):
    from sentinel_slam.cli import main
    from sentinel_slam.paper.evaluation.run import EvaluationConfig, plan

    tasks = plan(EvaluationConfig(conditions=("office", "clean"), trials=1, world="office",
                                  streams=("raw", "mask_mapless")), get_profile("paper"))
    assert [t.condition for t in tasks] == ["office", "clean"]
    assert main(["evaluate", "--out", str(tmp_path / "o"), "--world", "nowhere"]) == 2
    err = capsys.readouterr().err
    assert "unknown world 'nowhere'" in err
    assert "Traceback" not in err
    assert not (tmp_path / "o").exists()


def test_score_without_a_map_runs_them_on_the_bags_odometry(tmp_path):
    """`sentinel score` with the map-less detectors switched on: they get the odom pose from
    the bag's /tf and flag beams on the glass-walled corridor; the same bag with the detectors
    off gives identical paper scores (they flag, they do not change R)."""
    from sentinel_slam.apps.scoring import score_bag
    from sentinel_slam.sim import simulate_run, write_bag
    from sentinel_slam.sim.world import builtin_world

    run = simulate_run(builtin_world("office").with_sensors(depth_enabled=False)
                       .with_duration(6.0), 0, 0)
    bag = write_bag(run, tmp_path / "office")
    got: list = []
    on = get_profile("deployment")                          # the shipping default: on
    score_bag(bag, None, on, on_verdict=got.append, progress=False)
    scans = [v for v in got if v.scan is not None]
    assert len(scans) == len(run.scans)
    ev = [v.detection["evidence"] for v in scans]
    assert all(r.reason == "" for r in ev[1:])             # an odom pose for every scan
    assert sum(r.n_flagged for r in ev) > 0
    off = get_profile("deployment").with_values(
        {f"detection.{k}.enabled": False for k in ("evidence", "mirror", "flicker")})
    ref: list = []
    score_bag(bag, None, off, on_verdict=ref.append, progress=False)
    assert [v.r for v in ref] == [v.r for v in got]


def test_warm_loads_the_compiled_grid_kernels():
    kern = pytest.importorskip("sentinel_slam.core.kernels_numba")
    from sentinel_slam.core.odom_grid import warm

    with kernels.use("numba"):
        warm()
    for name in ("odom_apply", "odom_scan", "odom_glass_count", "odom_mirror"):
        assert getattr(kern, name).signatures, name
    with kernels.use("numpy"):
        warm()                                   # the numpy path runs it too, no kernels


def test_flicker_tolerances_match_a_loop():
    """The flag and agreement tolerances: the range-residual rule along the beam (1 / cos of
    the incidence from the consensus gradient, capped), plus one consensus step (the larger
    range change to a neighbouring beam) for the beam's own range and w + 1/2 steps for a
    pooled view; partial scans clamp at their ends, a full turn wraps."""
    rng = np.random.default_rng(8)
    med = rng.uniform(0.5, 6.0, 40)
    med[[3, 4, 17, 39]] = np.nan
    med[20:25] = 2.0 + 0.3 * np.arange(5)        # an oblique surface
    med[30] = 5.5                                # an occlusion edge
    p = _params()
    d = p.detection
    fl = Flicker(p)
    inc = 0.5 * math.pi / 180
    for full in (True, False):
        for w in (0, 1, 2):
            t_flag, t_agree = fl.tolerances(med, inc, full, w)
            n = med.size
            for i in range(n):
                def at(j, full=full, n=n):
                    if full:
                        return med[j % n]
                    return med[min(max(j, 0), n - 1)]
                m = med[i]
                m0 = m if math.isfinite(m) else 0.0
                tol = max(d.n_sigma * max(d.range_sigma_m, d.range_sigma_rel * m0),
                          d.min_error_m)
                tan_i = abs(at(i + 1) - at(i - 1)) / (2 * inc * m)
                cos_i = 1.0 / math.sqrt(1.0 + tan_i * tan_i)
                if not math.isfinite(cos_i):
                    cos_i = 1.0
                along = tol / max(cos_i, 1.0 / 3.0)
                steps = [abs(at(j) - m) for j in (i + 1, i - 1)]
                steps = [s for s in steps if math.isfinite(s)]
                step = max(steps) if steps else 0.0
                assert t_flag[i] == pytest.approx(along + step, rel=1e-12)
                assert t_agree[i] == pytest.approx(along + (w + 0.5) * step, rel=1e-12)
    assert t_flag[30] > 2.0                      # the edge's jump: not judged as flicker


def _jumped(ctxs, at, dyaw):
    """`ctxs` with the odometry's yaw off by `dyaw` from scan `at` on (a slip or a jump)."""
    out = []
    for k, c in enumerate(ctxs):
        lm = c.laser_in_odom
        if k >= at:
            lm = LaserMotion(lm.x, lm.y, lm.yaw + dyaw, lm.vx, lm.vy, lm.w)
        out.append(ScanContext(scan=c.scan, valid=c.valid, limits=c.limits, laser_in_odom=lm))
    return out


def test_flicker_drops_views_whose_pose_jumped_on_both_paths():
    """An odometry yaw jump of 3 deg misregisters every earlier view: the compiled path drops
    the same views as the numpy path, and the jump's false flags fall."""
    pytest.importorskip("numba")
    ctxs = _jumped(_sweeping("opaque", 25, 720, 2 * math.pi), 15, math.radians(3.0))

    def run(sectors):
        fl = Flicker(_params().with_values({"detection.flicker.align_sectors": sectors}))
        res = [fl.score(c) for c in ctxs]
        return np.vstack([r.flags for r in res]), [r.values["flicker_judged"] for r in res]

    (f_fast, j_fast), (f_slow, j_slow) = kernels.on_both(lambda: run(8))
    np.testing.assert_array_equal(f_fast, f_slow)
    assert j_fast == j_slow
    f_off, _ = run(0)
    # the sectors where most returns still agree keep their views: a third fewer flags
    assert f_slow[15:18].sum() < 0.75 * f_off[15:18].sum()


def test_misregistered_matches_a_loop():
    rng = np.random.default_rng(9)
    n, k = 100, 6
    p = _params()
    fl = Flicker(p)
    ranges = (2.5 + 0.5 * np.sin(np.arange(n) * 0.07)).astype(np.float32)   # smooth walls
    ranges[70] = 6.0                             # an occlusion edge
    valid = rng.random(n) > 0.1
    views = ranges[None, :] + rng.normal(0.0, 0.01, (k, n))
    views[1, 30:60] += 0.5                       # scan 1 misregistered over beams 30-59
    views[rng.random((k, n)) < 0.2] = np.nan
    inc = 2 * math.pi / n
    drop = fl._misregistered(views, valid, ranges, inc, True, 1)
    cur = np.where(valid, ranges.astype(np.float64), np.nan)
    tol_a, _ = fl.tolerances(cur, inc, True, 1)
    g = p.detection.flicker.align_sectors
    for s in range(k):
        for sec in range(g):
            beams = range((sec * n) // g, ((sec + 1) * n) // g)
            common = [i for i in beams if valid[i] and np.isfinite(views[s, i])]
            agree = sum(abs(views[s, i] - cur[i]) <= tol_a[i] for i in common)
            want = agree < p.detection.flicker.align_share * len(common)
            assert all(drop[s, i] == want for i in beams)
    assert drop[1, 40]
    assert not drop[0, 40]
