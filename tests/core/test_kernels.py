"""The compiled kernels against the numpy path (bit for bit) and the loop references."""

from __future__ import annotations

import math
import subprocess
import sys
import textwrap
from dataclasses import replace

import numpy as np
import pytest

from sentinel_slam.core import Engine, kernels, score_geometric, warmup
from sentinel_slam.core.cross_modal import CrossModalScorer
from sentinel_slam.core.detectors.sector import local_inconsistency
from sentinel_slam.params import BEAM_SUITE, CrossModalParams, GeometricParams, Params

from .conftest import (
    depth_frame,
    forward_extrinsic,
    make_scan,
    numba_missing,
    small_camera,
)
from .reference import cross_loop, geometric_loop

needs_numba = pytest.mark.skipif(numba_missing(), reason="numba is not installed")


def _random_ranges(rng, n, dtype):
    r = rng.uniform(0.0, 14.0, n).astype(dtype)
    pick = rng.random(n)
    r[pick < 0.05] = np.inf
    r[(pick >= 0.05) & (pick < 0.08)] = np.nan
    r[(pick >= 0.08) & (pick < 0.1)] = -1.0
    return r


def test_use_selects_backend():
    with kernels.use("numpy"):
        assert kernels.backend() == "numpy"
        assert kernels.compiled() is None
    with pytest.raises(ValueError, match="unknown kernel backend"), kernels.use("fortran"):
        pass


@needs_numba
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("seed", range(18))
def test_geometric_bit_identical(seed, dtype):
    # every size class of numpy's pairwise summation: below one 8-lane group, one block,
    # block edges, trees of several depths with remainders
    rng = np.random.default_rng(seed)
    n = [1, 2, 7, 8, 9, 127, 128, 129, 136, 255, 256, 257, 360, 1081, 1800, 4000, 100_003,
         int(rng.integers(1, 5000))][seed]
    scan = replace(make_scan(np.ones(n)), ranges=_random_ranges(rng, n, dtype))
    params = GeometricParams()
    (fast, fv), (slow, sv) = kernels.on_both(lambda: score_geometric(scan, params))
    assert fast == slow  # every field, bit for bit (NamedTuple equality of floats)
    assert np.array_equal(fv, sv)
    r, v, var, k = geometric_loop(scan.ranges, scan.range_min, scan.range_max)
    assert fast.n_valid == k
    assert fast.validity == v
    # the loop sums left to right, numpy pairwise: a few ulp apart at most
    assert fast.variance == pytest.approx(var, rel=1e-12, abs=1e-15)
    assert fast.r_geo == pytest.approx(r, rel=1e-12)


@needs_numba
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("seed", range(12))
def test_geometric_log_model_bit_identical(seed, dtype):
    # the deployment profile's log variance model: its kernels around numpy's log against the
    # numpy path, every size class of the pairwise sums, a given limit too; then a loop
    rng = np.random.default_rng(100 + seed)
    n = [1, 2, 3, 8, 9, 128, 129, 257, 1081, 1800, 4000, int(rng.integers(1, 5000))][seed]
    ranges = _random_ranges(rng, n, dtype)
    ranges[rng.random(n) < 0.05] = 0.0  # valid beams at 0 with range_min < 0: no logarithm
    scan = replace(make_scan(np.ones(n)), ranges=ranges, range_min=-0.5)
    params = GeometricParams(variance_model="log")
    for limit in (None, 0.05, 7.0):
        (fast, fv), (slow, sv) = kernels.on_both(
            lambda lim=limit: score_geometric(scan, params, lim))
        assert fast == slow  # every field, bit for bit
        assert np.array_equal(fv, sv)
    pos = [math.log(float(b)) for b in ranges if -0.5 < b < scan.range_max and b > 0]
    if len(pos) >= 2:
        mean = sum(pos) / len(pos)
        q = sum((y - mean) ** 2 for y in pos) / len(pos)
        assert fast.dispersion == pytest.approx(q, rel=1e-9, abs=1e-15)
    else:
        assert fast.dispersion == math.inf


@needs_numba
def test_geometric_float64_overflow_is_infinite_variance():
    scan = replace(make_scan([1.0, 2.0, 3.0]), ranges=np.array([1e200, -1e200, 3e200]),
                   range_min=-1e308, range_max=1e308)
    (fast, _), (slow, _) = kernels.on_both(lambda: score_geometric(scan, GeometricParams()))
    assert fast == slow
    assert fast.variance == math.inf


def _room_case(rng, encoding, invalid=0.1, size=(160, 120)):
    """A camera 0.1 m ahead of the laser facing a wall 1.5-4 m away, with pixel noise and a
    share `invalid` of invalid pixels."""
    cam = small_camera(width=size[0], height=size[1], f=100.0 * size[0] / 160)
    ext = forward_extrinsic(0.1, 0.05)
    n = 720
    theta = -math.pi + np.arange(n) * (2 * math.pi / n)
    wall = float(rng.uniform(1.5, 4.0))
    with np.errstate(divide="ignore"):
        d = np.where(np.cos(theta) > 0.05, np.minimum(wall / np.cos(theta), 1.3 * wall), wall)
    ranges = (d + rng.normal(0, 0.02, n)).astype(np.float32)
    ranges[rng.random(n) < 0.05] = np.inf
    scan = make_scan(ranges, angle_min=-math.pi, angle_increment=2 * math.pi / n)
    z_mm = (wall - 0.1) * 1000.0 + rng.normal(0, 40.0, (cam.height, cam.width))
    if encoding == "16UC1":
        img = np.clip(np.round(z_mm), 0, 65535).astype(np.uint16)
        img[rng.random(img.shape) < invalid] = 0
    else:
        img = (z_mm / 1000.0).astype(np.float32)
        pick = rng.random(img.shape)
        img[pick < invalid] = np.nan
        img[pick < invalid * 0.5] = -1.0  # negative, infinite and zero depths are invalid too
        img[pick < invalid * 0.3] = np.inf
        img[pick < invalid * 0.1] = 0.0
    return scan, cam, ext, img


def _cross_on_both(scan, cam, ext, img, encoding, window, d_range):
    """R_cross and the per-beam comparison on both paths and in the loop reference, checked
    equal; returns the comparison count."""
    params = CrossModalParams(depth_window=window)
    valid = score_geometric(scan)[1]
    frame = depth_frame(img, encoding=encoding)

    def run():
        scorer = CrossModalScorer(params, cam, ext)
        return scorer.score(scan, valid, frame, d_range), scorer.compare(
            scan, valid, frame, d_range)

    (res_f, comp_f), (res_s, comp_s) = kernels.on_both(run)
    assert res_f == res_s
    for name in ("beam", "row", "col", "z", "d_cam", "agree"):
        assert np.array_equal(getattr(comp_f, name), getattr(comp_s, name)), name
    r, nc, na, compared = cross_loop(
        scan.ranges, scan.angle_min, scan.angle_increment, valid, cam.k.tolist(), cam.width,
        cam.height, ext.matrix.tolist(), img, encoding, window=window)
    assert comp_f.beam.tolist() == compared
    assert (res_f.n_compare, res_f.n_agree, res_f.r_cross) == (nc, na, r)
    return nc


@needs_numba
@pytest.mark.parametrize("encoding", ["16UC1", "32FC1"])
@pytest.mark.parametrize("window", [1, 3, 5])
@pytest.mark.parametrize("seed", range(4))
def test_cross_bit_identical(seed, window, encoding):
    rng = np.random.default_rng(50 + seed)
    scan, cam, ext, img = _room_case(rng, encoding)
    nc = _cross_on_both(scan, cam, ext, img, encoding, window, (0.25, 12.0))
    assert nc > 50  # the case really compares beams


@needs_numba
@pytest.mark.parametrize("encoding", ["16UC1", "32FC1"])
@pytest.mark.parametrize("size", [(160, 120), (7, 5), (2, 2)])
@pytest.mark.parametrize("invalid", [0.5, 0.9])
def test_cross_window_counts_and_borders(invalid, size, encoding):
    # every count of valid pixels in a 3x3 window (0..9) and windows clipped at the border
    rng = np.random.default_rng(int(invalid * 10) + size[0])
    scan, cam, ext, img = _room_case(rng, encoding, invalid=invalid, size=size)
    nc = _cross_on_both(scan, cam, ext, img, encoding, 3, (0.0, math.inf))
    assert nc > 0 or size == (2, 2)  # four pixels may all be invalid


@needs_numba
def test_cross_float64_image_and_3d_single_channel():
    rng = np.random.default_rng(7)
    scan, cam, ext, img = _room_case(rng, "32FC1")
    valid = score_geometric(scan)[1]
    for image in (img.astype(np.float64), img[:, :, None]):
        frame = depth_frame(image, encoding="32FC1")
        fast, slow = kernels.on_both(lambda f=frame: CrossModalScorer(None, cam, ext).score(
            scan, valid, f, (0.25, 12.0)))
        assert fast == slow
        assert fast.n_compare > 50


@needs_numba
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("full_circle", [True, False])
@pytest.mark.parametrize("seed", range(6))
def test_sector_inconsistency_bit_identical(seed, full_circle, dtype):
    rng = np.random.default_rng(seed)
    n = int(rng.choice([5, 6, 17, 360, 1800]))
    base = 2.0 + np.sin(np.arange(n) * 0.05) + rng.normal(0, 0.02, n)
    x = base.astype(dtype)
    spikes = rng.random(n) < 0.05
    x[spikes] += dtype(rng.uniform(-1.0, 1.0, int(spikes.sum())))
    valid = (x > 0.15) & (x < 12.0) & (rng.random(n) > 0.1)
    inc = 2 * math.pi / n if full_circle else 0.004
    fast, slow = kernels.on_both(
        lambda: local_inconsistency(x, valid, inc, 2, 3.0, 0.01, 0.01, 0.03))
    assert fast.dtype == slow.dtype == np.bool_
    assert np.array_equal(fast, slow)


def _engine_stream(seed, n_scans=200):
    rng = np.random.default_rng(seed)
    cases = [_room_case(rng, "16UC1") for _ in range(4)]
    events = []
    for i in range(n_scans):
        scan, _, _, img = cases[i % 4]
        t = i * 100_000_000
        events.append(("depth", depth_frame(img, stamp_ns=t + 5_000_000)))
        ranges = scan.ranges.copy()
        if 80 <= i < 120:  # a failure stretch: the gate degrades and rejects
            ranges[: len(ranges) * 3 // 4] = np.inf
        events.append(("scan", make_scan(ranges, stamp_ns=t, angle_min=scan.angle_min,
                                         angle_increment=scan.angle_increment,
                                         scan_time=0.1)))
    return cases[0][1], cases[0][2], events


@needs_numba
@pytest.mark.parametrize("detection", [False, True])
def test_engine_verdicts_identical(detection):
    cam, ext, events = _engine_stream(3)
    params = Params()
    if detection:
        params = params.with_detectors(*BEAM_SUITE)

    def run():
        eng = Engine(params, cam, ext)
        out = []
        for kind, value in events:
            if kind == "scan":
                out.extend(eng.feed_scan(value))
            else:
                eng.feed_depth(value)
        return out

    fast, slow = kernels.on_both(run)
    assert len(fast) == len(slow) == 200
    states = set()
    for a, b in zip(fast, slow, strict=True):
        for name in ("r_geo", "r_cross", "r", "validity", "variance", "n_valid", "n_compare",
                     "n_agree", "gate", "reason"):
            assert getattr(a, name) == getattr(b, name), name
        if detection:
            assert list(a.detection) == list(b.detection)
            for name, ra in a.detection.items():
                rb = b.detection[name]
                assert ra.score == rb.score or (math.isnan(ra.score) and math.isnan(rb.score))
                assert ra.reason == rb.reason, name
                assert dict(ra.values) == dict(rb.values), name
                for x, y in ((ra.flags, rb.flags), (ra.detail, rb.detail)):
                    if isinstance(x, np.ndarray):
                        assert np.array_equal(x, y, equal_nan=x.dtype.kind == "f"), name
                    else:
                        assert (x is None) == (y is None), name
            assert np.array_equal(a.mask, b.mask)
        assert np.array_equal(a.adapted, b.adapted, equal_nan=True)
        states.add(a.gate.value)
    assert len(states) >= 2  # the stream moves the gate


def test_numpy_path_without_numba(tmp_path):
    """Where numba cannot be imported the package runs on numpy (a fresh process in which the
    import of numba fails)."""
    code = (
        "import sys; sys.modules['numba'] = None\n"
        "from sentinel_slam.core import kernels, score_geometric\n"
        "from sentinel_slam.types import Scan\n"
        "import numpy as np\n"
        "s = Scan(ranges=np.array([1.0, 2.0, 3.0], np.float32), angle_min=0.0,"
        " angle_increment=0.1, range_min=0.1, range_max=10.0, stamp_ns=0)\n"
        "print(kernels.backend(), score_geometric(s)[0].n_valid)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=tmp_path)
    assert out.stdout.split() == ["numpy", "3"]


def test_environment_forces_numpy(tmp_path):
    code = "from sentinel_slam.core import kernels; print(kernels.backend())"
    env = {"SENTINEL_KERNELS": "numpy", "PATH": ""}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=tmp_path, env=env)
    assert out.stdout.strip() == "numpy"



def test_warm_loads_the_scoring_kernels():
    with kernels.use("numpy"):
        assert warmup.warm() == "numpy"
    if not numba_missing():
        with kernels.use("numba"):
            assert warmup.warm() == "numba"
            mod = kernels.compiled()
            # every kernel the scoring path calls has a signature ready
            for name in ("geo_row", "geo_log_prepare", "geo_log_score", "cross_counts",
                         "cross_detail", "median5_inconsistent", "degrade", "map_cast",
                         "map_rays", "map_refine", "map_noise", "map_tests", "map_edge_fit",
                         "map_lateral", "odom_sweep", "odom_apply", "odom_scan", "odom_any_near",
                         "odom_glass_count", "odom_mirror", "refl_returns", "refl_crossings",
                         "refl_bucket", "refl_apply", "refl_line_sums", "mirror_fold",
                         "mirror_judge", "scan_walk"):
                assert getattr(mod, name).signatures, name
            from sentinel_slam.core import kernels_flicker

            assert kernels_flicker.flicker_scan.signatures


def test_set_default_and_environment(tmp_path):
    code = ("from sentinel_slam.core import kernels\n"
            "kernels.set_default('numpy')\n"
            "print(kernels.backend())\n")
    env = {"PATH": ""}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=tmp_path, env=env)
    assert out.stdout.strip() == "numpy"
    if not numba_missing():
        env["SENTINEL_KERNELS"] = "numba"  # the environment overrides a command's default
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                             check=True, cwd=tmp_path, env=env)
        assert out.stdout.strip() == "numba"
    with pytest.raises(ValueError, match="unknown kernel backend"):
        kernels.set_default("gpu")


@needs_numba
def test_kernels_load_in_the_background_while_numpy_scores(tmp_path):
    """A live process's start-up: the numpy path scores the scans that arrive while a thread
    loads the compiled kernels, then the kernels take over with the same verdicts."""
    code = textwrap.dedent("""
        import numpy as np
        from sentinel_slam.core import Engine, kernels
        from sentinel_slam.core.warmup import warm_in_background
        from sentinel_slam.types import Scan

        def verdict(engine, k):
            r = (2.0 + 0.01 * np.sin(np.arange(360) * 0.1 + k)).astype(np.float32)
            scan = Scan(ranges=r, angle_min=-np.pi, angle_increment=2 * np.pi / 360,
                        range_min=0.1, range_max=10.0, stamp_ns=k * 100_000_000)
            return engine.feed_scan(scan)[-1].r_geo

        thread = warm_in_background()
        during = kernels.compiled()
        engine = Engine()
        first = [verdict(engine, k) for k in range(3)]
        thread.join()
        mod = kernels.compiled()
        again = [verdict(Engine(), k) for k in range(1)] + [verdict(engine, k) for k in (3,)]
        ref = Engine()
        with kernels.use("numpy"):
            ref_v = [verdict(ref, k) for k in range(4)]
        print(during is None, kernels.loading(), mod.__name__, mod.geo_row.signatures != [],
              first + again[1:] == ref_v, again[0] == ref_v[0])
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=tmp_path, timeout=600)
    assert out.stdout.split() == ["True", "False", "sentinel_slam.core.kernels_numba", "True",
                                  "True", "True"]


@needs_numba
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("seed", range(4))
def test_degraded_output_bit_identical(seed, dtype):
    from sentinel_slam.core.gate import adapt_ranges
    from sentinel_slam.params import GateParams
    from sentinel_slam.types import GateState

    rng = np.random.default_rng(seed)
    n = int(rng.choice([1, 7, 360, 1800]))
    ranges = _random_ranges(rng, n, dtype)
    if dtype is np.float64:
        ranges[: n // 10] = 1e300  # beyond float32: +inf in the output
    valid = score_geometric(replace(make_scan(np.ones(n)), ranges=ranges))[1]
    params = GateParams()

    def run():
        gen = np.random.default_rng(99)
        out = adapt_ranges(GateState.DEGRADED, ranges, valid, params, gen)
        return out, gen.random()  # the generator advanced by the same draws

    (fast, after_f), (slow, after_s) = kernels.on_both(run)
    assert fast.dtype == slow.dtype == np.float32
    assert fast.tobytes() == slow.tobytes()  # NaN payloads included
    assert after_f == after_s
    assert not np.array_equal(fast[valid], ranges[valid].astype(np.float32)) or not valid.any()


@needs_numba
def test_the_kernels_namespace_gathers_every_core_kernel():
    # kernels.compiled() hands out core/kernels_numba.py, which gathers the kernels kept
    # beside their concepts (core/kernels_<concept>.py): a kernel added to a concept module
    # must be gathered there too, or its caller would find no attribute
    import importlib
    from pathlib import Path

    import sentinel_slam.core as core_pkg
    from sentinel_slam.core import kernels_numba

    own_loader = {"kernels_flicker"}  # the flicker detector imports its module itself
    helpers = {"kernels_numpy_ops": {"fmax", "fmin", "pairwise_sum"}}  # used inside kernels
    concept = sorted(p.stem for p in Path(core_pkg.__file__).parent.glob("kernels_*.py")
                     if p.stem not in ("kernels_numba", *own_loader))
    assert {"kernels_geometric", "kernels_cross_modal", "kernels_map", "kernels_odom_grid",
            "kernels_gate", "kernels_sector", "kernels_beam_cross"} <= set(concept)
    for stem in concept:
        module = importlib.import_module(f"sentinel_slam.core.{stem}")
        for name in set(module.__all__) - helpers.get(stem, set()):
            assert getattr(kernels_numba, name) is getattr(module, name), f"{stem}.{name}"
            assert name in kernels_numba.__all__, f"{stem}.{name}"


def test_finish_background_stops_the_loader_at_its_next_step(tmp_path):
    """A live node stopped while its kernels still load waits for the step under way and
    loads no more (a process ending while numba compiles in a daemon thread aborts in LLVM)."""
    code = textwrap.dedent("""
        import time
        from sentinel_slam.core import kernels
        steps = []
        def warm():
            for i in range(200):
                if kernels.stopping():
                    break
                steps.append(i)
                time.sleep(0.02)
        thread = kernels.load_in_background(warm)
        deadline = time.monotonic() + 30.0
        while not steps and time.monotonic() < deadline:  # numba imported, warming begun
            time.sleep(0.01)
        t0 = time.monotonic()
        done = kernels.finish_background(5.0)
        print(thread is not None, done, thread.is_alive(), 0 < len(steps) < 200,
              time.monotonic() - t0 < 2.0)
    """)
    env = {"PATH": "", "SENTINEL_KERNELS": "numba"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=tmp_path, env=env)
    if numba_missing():
        return
    assert out.stdout.split() == ["True", "True", "False", "True", "True"], out.stdout
