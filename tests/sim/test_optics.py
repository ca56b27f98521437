"""Material interactions: folded ghosts, transmission, outcome statistics, noise scaling."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sentinel_slam.sim.depth import DEPTH_PRESETS, DepthRenderer
from sentinel_slam.sim.geometry import segment_arrays
from sentinel_slam.sim.lidar import LIDAR_PRESETS, simulate_scans
from sentinel_slam.sim.materials import OUTCOMES, BeamEvent, load_materials
from sentinel_slam.sim.trace import trace_rays
from sentinel_slam.sim.world import Wall


def _world(lib, band, *walls):
    ws = [Wall(f"w{i}", a, b, 1.0, m) for i, (a, b, m) in enumerate(walls)]
    segs, n = segment_arrays(ws)
    return segs, n, [lib[w.material].band(band) for w in ws]


def _ray(angle, n=1):
    return np.zeros(n), np.zeros(n), np.full(n, math.cos(angle)), np.full(n, math.sin(angle))


def test_mirror_ghost_is_at_the_folded_path_length(rng, exact_lib):
    lib = exact_lib
    segs, n, opt = _world(lib, "lidar785", ((1.0, -3.0), (1.0, 3.0), "perfect_mirror"),
                          ((-5.0, 2.0), (5.0, 2.0), "white"))
    a = math.radians(30)
    tr = trace_rays(*_ray(a), segs, n, opt, rng, 20.0)
    leg1 = 1.0 / math.cos(a)                      # to the mirror at (1, tan 30)
    leg2 = (2.0 - math.tan(a)) / math.sin(a)      # reflected, up to the wall y = 2
    assert tr.path_m[0] == pytest.approx(leg1 + leg2, abs=1e-5)
    assert tr.first_event[0] == BeamEvent.SPECULAR
    assert tr.true_m[0] == pytest.approx(leg1, abs=1e-6)   # opaque-world range: the mirror
    assert tr.folds[0] == 1


def test_glass_transmission_reaches_the_wall_behind(rng, exact_lib):
    lib = exact_lib
    segs, n, opt = _world(lib, "lidar785", ((1.0, -3.0), (1.0, 3.0), "clear"),
                          ((1.5, -3.0), (1.5, 3.0), "clear"), ((3.0, -3.0), (3.0, 3.0), "white"))
    tr = trace_rays(*_ray(0.0), segs, n, opt, rng, 20.0)
    assert tr.path_m[0] == pytest.approx(3.0, abs=1e-6)
    assert tr.first_event[0] == BeamEvent.TRANSMIT
    assert tr.first_surface[0] == 0
    assert tr.last_surface[0] == 2


def test_bounce_limit_ends_a_hall_of_mirrors(rng, exact_lib):
    lib = exact_lib
    segs, n, opt = _world(lib, "lidar785", ((1.0, -3.0), (1.0, 3.0), "perfect_mirror"),
                          ((-1.0, -3.0), (-1.0, 3.0), "perfect_mirror"))
    tr = trace_rays(*_ray(0.0), segs, n, opt, rng, 50.0, bounce_limit=3)
    assert math.isinf(tr.path_m[0])   # never returns: no range


@pytest.mark.parametrize(("material", "theta_deg"), [("glass", 30.0), ("glass", 80.0),
                                                     ("mirror", 20.0), ("foil", 10.0)])
def test_outcome_shares_match_the_material_within_sampling_error(material, theta_deg):
    lib = load_materials()
    optic = lib[material].band("lidar785")
    p = optic.probabilities(math.radians(theta_deg))
    # One surface crossed at a fixed incidence, an opaque wall far behind.
    th = math.radians(theta_deg)
    segs, n, opt = _world(lib, "lidar785", ((1.0, -50.0), (1.0, 50.0), material),
                          ((8.0, -80.0), (8.0, 80.0), "cardboard"),
                          ((-9.0, -80.0), (-9.0, 80.0), "cardboard"))
    m = 40_000
    tr = trace_rays(*_ray(th, m), segs, n, opt, np.random.default_rng(7), 200.0)
    events = {"diffuse": BeamEvent.DIFFUSE, "transmit": BeamEvent.TRANSMIT,
              "specular": BeamEvent.SPECULAR, "scatter": BeamEvent.SCATTER,
              "drop": BeamEvent.DROP}
    for k, name in enumerate(OUTCOMES):
        share = float(np.mean(tr.first_event == events[name]))
        sigma = math.sqrt(max(p[k] * (1 - p[k]), 1e-12) / m)
        assert abs(share - p[k]) < 4 * sigma + 1e-9, (name, share, p[k])


def test_lidar_noise_scales_as_specified():
    lib = load_materials()
    spec = LIDAR_PRESETS["rplidar_a2m12"]
    out = {}
    for dist in (1.0, 8.0):
        segs, n, opt = _world(lib, "lidar785", ((dist, -60.0), (dist, 60.0), "cardboard"))
        m = 400
        z = np.zeros(m)
        b = simulate_scans(spec, segs, n, opt, z, z, z, z, z, z, np.random.default_rng(3))
        # The beam straight ahead (angle 0) in every scan: normal incidence.
        i0 = int(np.argmin(np.abs(spec.angles())))
        r = b.ranges[:, i0].astype(float)
        r = r[np.isfinite(r)]
        out[dist] = (r.mean(), r.std())
    assert out[1.0][0] == pytest.approx(1.0, abs=0.003)
    assert out[1.0][1] == pytest.approx(0.01, rel=0.15)          # the 1 cm floor
    assert out[8.0][1] == pytest.approx(0.005 * 8.0, rel=0.15)   # 0.5 % of range


def test_depth_noise_grows_with_z_squared(exact_lib):
    lib = exact_lib
    spec = DEPTH_PRESETS["d435i_424x240"]
    stds = {}
    for z in (1.0, 3.0):
        ws = [Wall("w", (z, -20.0), (z, 20.0), 3.0, "white")]
        segs, n = segment_arrays(ws)
        r = DepthRenderer(spec, segs, n, np.array([0.0]), np.array([3.0]),
                          [lib["white"].band("ir850")], 0.14, np.random.default_rng(5))
        img = r.render(0.0, 0.0, 0.0, np.random.default_rng(6)).astype(float)
        # Rows around the horizon see the wall at constant forward depth z in every column.
        band = img[95:126]
        assert np.median(band) == pytest.approx(z * 1000, abs=3)
        stds[z] = band.std()
    k = spec.subpixel / (spec.camera().fx * spec.baseline_m)
    assert stds[3.0] == pytest.approx(9 * k * 1000, rel=0.1)
    assert stds[3.0] / stds[1.0] == pytest.approx(9.0, rel=0.2)


def test_depth_camera_sees_through_glass_and_ghosts_in_mirrors(exact_lib):
    lib = exact_lib
    spec = DEPTH_PRESETS["d435i_424x240"]
    for mat, expect in (("clear", 3.0), ("perfect_mirror", 1.0 + 4.0)):
        ws = [Wall("pane", (1.0, -20.0), (1.0, 20.0), 3.0, mat),
              Wall("back", (3.0, -20.0), (3.0, 20.0), 3.0, "white"),
              Wall("front", (-3.0, -20.0), (-3.0, 20.0), 3.0, "white")]
        segs, n = segment_arrays(ws)
        r = DepthRenderer(spec, segs, n, np.zeros(3), np.full(3, 3.0),
                          [lib[w.material].band("ir850") for w in ws], 0.14,
                          np.random.default_rng(5))
        img = r.render(0.0, 0.0, 0.0, np.random.default_rng(6)).astype(float)
        # Centre column, horizon row: the wall behind the pane / the wall behind the camera.
        assert np.median(img[115:125, 205:219]) == pytest.approx(expect * 1000, rel=0.02)


def test_depth_floor_and_low_wall_geometry(exact_lib):
    lib = exact_lib
    spec = DEPTH_PRESETS["d435i_424x240"]
    cam = spec.camera()
    ws = [Wall("low", (1.0, -20.0), (1.0, 20.0), 0.3, "white"),
          Wall("tall", (4.0, -20.0), (4.0, 20.0), 3.0, "white")]
    segs, n = segment_arrays(ws)
    h = 0.14
    r = DepthRenderer(spec, segs, n, np.zeros(2), np.array([0.3, 3.0]),
                      [lib["white"].band("ir850")] * 2, h, np.random.default_rng(0))
    img = r.render(0.0, 0.0, 0.0, np.random.default_rng(1)).astype(float)
    c = spec.width // 2
    v_bottom = spec.height - 1
    floor_z = h * cam.fy / (v_bottom - cam.cy)
    assert img[v_bottom, c] == pytest.approx(floor_z * 1000, rel=0.02)
    v_top_low = cam.cy + (h - 0.3) * cam.fy / 1.0   # the low wall's top edge at 1 m
    v = int(v_top_low)
    assert np.median(img[v + 2:v + 5, c - 3:c + 3]) == pytest.approx(1000, rel=0.02)
    # Above the low wall's top the camera sees the tall wall behind it.
    assert np.median(img[v - 6:v - 2, c - 3:c + 3]) == pytest.approx(4000, rel=0.03)
