"""R_cross: projection, window median, agreement, n_min, bad inputs, loop reference."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sentinel_slam.core import score_cross_modal, score_geometric
from sentinel_slam.core.cross_modal import CrossModalScorer, window_median
from sentinel_slam.params import CrossModalParams
from sentinel_slam.types import CameraModel, Transform

from .conftest import depth_frame, forward_extrinsic, make_scan, small_camera
from .reference import cross_loop, window_median_loop

# every test here runs on the compiled kernels and on the numpy path
pytestmark = pytest.mark.usefixtures("kernel_backend")


def _fan(ranges, inc=0.01):
    """Beams centred on laser +x, `inc` rad apart."""
    n = len(ranges)
    return make_scan(ranges, angle_min=-inc * (n - 1) / 2, angle_increment=inc)


def _flat_depth_mm(z_m, width=64, height=48):
    # A wall perpendicular to the optical axis has the same optical depth at every pixel.
    return np.full((height, width), round(z_m * 1000), np.uint16)


def _score(scan, image, camera=None, extrinsic=None, **kw):
    camera = camera or small_camera()
    extrinsic = extrinsic or forward_extrinsic()
    return score_cross_modal(scan, depth_frame(image), camera, extrinsic, CrossModalParams(**kw))


def test_hand_computed_agreement():
    # 10 beams; a wall at optical depth 1.9 m; beam i sees z = d cos(theta) - 0.1.
    theta = 0.01 * (np.arange(10) - 4.5)
    d_agree = (1.9 + 0.1) / np.cos(theta)
    ranges = d_agree.copy()
    ranges[[1, 5, 8]] = 4.0  # z ~ 3.9 vs 1.9: disagree
    res = _score(_fan(ranges), _flat_depth_mm(1.9))
    assert (res.n_compare, res.n_agree) == (10, 7)
    assert res.r_cross == 0.7
    assert res.reason == ""


def test_agree_threshold_is_strict():
    theta = 0.01 * (np.arange(10) - 4.5)
    z = 2.0 - 0.1 + 0.0  # optical depth of the beams below
    ranges = (z + 0.1) / np.cos(theta)
    # camera reports z + 0.25 -> agree; z + 0.35 -> disagree at threshold 0.3
    assert _score(_fan(ranges), _flat_depth_mm(z + 0.25)).r_cross == 1.0
    assert _score(_fan(ranges), _flat_depth_mm(z + 0.35)).r_cross == 0.0
    assert _score(_fan(ranges), _flat_depth_mm(z + 0.35), agree_threshold=0.4).r_cross == 1.0


@pytest.mark.parametrize(("n_valid", "expected"), [(9, 0.0), (10, 1.0)])
def test_n_min_boundary(n_valid, expected):
    theta = 0.01 * (np.arange(10) - 4.5)
    ranges = 2.0 / np.cos(theta)
    ranges[n_valid:] = np.inf
    res = _score(_fan(ranges), _flat_depth_mm(1.9))
    assert res.n_compare == n_valid
    assert res.r_cross == expected
    assert res.reason == ("" if n_valid >= 10 else "few comparable")


def test_invalid_beams_are_not_compared():
    ranges = np.full(12, 2.0)
    ranges[:3] = [np.nan, 0.1, 20.0]  # nan, below range_min 0.25, above range_max 12
    res = _score(_fan(ranges), _flat_depth_mm(1.9))
    assert res.n_compare == 9


def test_behind_and_outside_not_comparable():
    cam = small_camera()  # hfov = 2 atan(32/40) ~ 77 deg
    ext = forward_extrinsic()
    # a full circle of beams at 2 m: only those within the field of view are compared
    n = 360
    scan = make_scan(np.full(n, 2.0), angle_min=-math.pi, angle_increment=2 * math.pi / n)
    valid = score_geometric(scan)[1]
    comp = CrossModalScorer(CrossModalParams(), cam, ext).compare(
        scan, valid, depth_frame(_flat_depth_mm(1.9)))
    th = scan.angles()[comp.beam]
    assert np.all(np.abs(th) < math.radians(40))
    assert np.all(comp.z > 0.1)
    assert 60 < comp.beam.size < 90


def test_min_z_excludes_close_points():
    # camera 0.1 m ahead; a beam at 0.15 m has z = 0.05 <= 0.1
    ranges = np.array([0.15] * 5 + [2.0] * 10)
    scan = make_scan(ranges, angle_min=0.0, angle_increment=1e-4, range_min=0.05)
    res = _score(scan, _flat_depth_mm(1.9))
    assert res.n_compare == 10


def test_rounding_to_nearest_pixel():
    # fx = 40, cx = 10.5 -> a point on the optical axis projects to u = 10.5 -> column 11.
    k = np.array([[40.0, 0, 10.5], [0, 40.0, 23.5], [0, 0, 1]])
    cam = CameraModel(k=k, width=64, height=48)
    scan = make_scan([2.0], angle_min=0.0, angle_increment=0.01)
    valid = score_geometric(scan)[1]
    comp = CrossModalScorer(CrossModalParams(), cam, forward_extrinsic()).compare(
        scan, valid, depth_frame(_flat_depth_mm(1.9)))
    assert comp.col.tolist() == [11]
    assert comp.row.tolist() == [24]


def test_window_median_even_count_and_borders():
    img = np.zeros((5, 6), np.uint16)
    img[1, 1], img[1, 2] = 1000, 2000  # two valid pixels around (1, 1): median 1.5 m
    img[0, 0] = 3000
    med, ok = window_median(img, "16UC1", np.array([1, 0, 4]), np.array([1, 0, 5]), 3)
    assert ok.tolist() == [True, True, False]
    assert med[0] == 2.0  # window around (1, 1) holds 3, 1, 2 m
    # corner window (0, 0) holds (0,0)=3, (0,1)=0, (1,0)=0, (1,1)=1: valid {1, 3} -> 2.0
    assert med[1] == 2.0
    img2 = np.zeros((5, 6), np.uint16)
    img2[2, 2], img2[2, 3] = 1000, 2000
    med2, _ = window_median(img2, "16UC1", np.array([2]), np.array([2]), 3)
    assert med2[0] == 1.5


def test_window_median_32fc1_invalid_values():
    img = np.full((4, 4), np.nan, np.float32)
    img[1, 1], img[1, 2], img[2, 1] = 0.0, np.inf, 2.5
    img[2, 2] = -1.0
    med, ok = window_median(img, "32FC1", np.array([1, 3]), np.array([1, 3]), 3)
    assert ok.tolist() == [True, False]
    assert med[0] == 2.5


# image shapes exercising the three gather paths: a padded band of rows, shifted windows over
# a tall image, per-pixel clipping on an image smaller than the window
@pytest.mark.parametrize("shape", [(17, 23), (300, 40), (3, 4)])
@pytest.mark.parametrize("seed", range(8))
@pytest.mark.parametrize("encoding", ["16UC1", "32FC1"])
@pytest.mark.parametrize("window", [1, 3, 5])
def test_window_median_matches_loop(shape, seed, encoding, window):
    rng = np.random.default_rng(seed)
    h, w = shape
    if encoding == "16UC1":
        img = rng.integers(0, 5000, (h, w)).astype(np.uint16)
        img[rng.random((h, w)) < 0.3] = 0
    else:
        img = rng.uniform(0.1, 5, (h, w)).astype(np.float32)
        img[rng.random((h, w)) < 0.2] = np.nan
        img[rng.random((h, w)) < 0.1] = 0.0
    rows = rng.integers(0, h, 200)
    cols = rng.integers(0, w, 200)
    med, ok = window_median(img, encoding, rows, cols, window)
    for i in range(200):
        ref = window_median_loop(img, encoding, int(rows[i]), int(cols[i]), window)
        assert ok[i] == (ref is not None)
        if ref is not None:
            assert med[i] == ref


def _random_case(rng, encoding):
    cam = small_camera(width=int(rng.integers(20, 80)), height=int(rng.integers(15, 60)),
                       f=float(rng.uniform(15, 60)))
    rot = Transform.from_rpy((0, 0, 0), rng.normal(0, 0.15, 3)).rotation
    base = forward_extrinsic(float(rng.uniform(-0.2, 0.3)), float(rng.uniform(-0.1, 0.1)))
    m = base.matrix.copy()
    m[:3, :3] = rot @ m[:3, :3]
    m[:3, 3] = rot @ m[:3, 3] + rng.normal(0, 0.05, 3)
    ext = Transform(m)
    n = int(rng.integers(1, 720))
    ranges = rng.uniform(0.0, 6.0, n).astype(np.float32)
    ranges[rng.random(n) < 0.1] = np.inf
    amin = float(rng.uniform(-math.pi, 0))
    scan = make_scan(ranges, angle_min=amin, angle_increment=float(rng.uniform(0.002, 0.02)))
    hw = (cam.height, cam.width)
    if encoding == "16UC1":
        img = rng.integers(100, 6000, hw).astype(np.uint16)
        img[rng.random(hw) < 0.2] = 0
    else:
        img = rng.uniform(0.1, 6, hw).astype(np.float32)
        img[rng.random(hw) < 0.2] = np.nan
    return scan, cam, ext, img


@pytest.mark.parametrize("seed", range(25))
@pytest.mark.parametrize("encoding", ["16UC1", "32FC1"])
def test_matches_loop_reference(seed, encoding):
    rng = np.random.default_rng(100 + seed)
    scan, cam, ext, img = _random_case(rng, encoding)
    params = CrossModalParams(agree_threshold=float(rng.uniform(0.1, 1.0)),
                              n_min=int(rng.integers(0, 20)),
                              depth_window=int(rng.choice([1, 3, 5])))
    valid = score_geometric(scan)[1]
    scorer = CrossModalScorer(params, cam, ext)
    frame = depth_frame(img, encoding=encoding)
    res = scorer.score(scan, valid, frame, (0.25, 12.0))
    comp = scorer.compare(scan, valid, frame, (0.25, 12.0))
    r, nc, na, compared = cross_loop(
        scan.ranges, scan.angle_min, scan.angle_increment, valid, cam.k.tolist(), cam.width,
        cam.height, ext.matrix.tolist(), img, encoding, window=params.depth_window,
        agree_threshold=params.agree_threshold, n_min=params.n_min)
    assert sorted(comp.beam.tolist()) == compared
    assert (res.n_compare, res.n_agree) == (nc, na)
    assert res.r_cross == r
    # cached geometry gives the same answer on the next frame
    assert scorer.score(scan, valid, frame, (0.25, 12.0)) == res


def test_geometry_cache_drops_beams_that_cannot_reach_the_image():
    cam, ext = small_camera(), forward_extrinsic(0.0, 0.3)  # 0.3 m above the laser
    scan = make_scan(np.full(360, 2.0), angle_min=-math.pi, angle_increment=2 * math.pi / 360)
    scorer = CrossModalScorer(CrossModalParams(), cam, ext)
    cand = scorer._geometry(360, scan.angle_min, scan.angle_increment, 0.25, 12.0)[0]
    th = np.abs(scan.angles()[cand])
    assert th.max() < math.radians(45)  # hfov/2 ~ 38.7 deg, plus the parallax margin
    assert cand.size < 360 / 4


@pytest.mark.parametrize("seed", range(30))
def test_reachability_prefilter_is_conservative(seed):
    rng = np.random.default_rng(500 + seed)
    scan, cam, ext, img = _random_case(rng, "16UC1")
    valid = score_geometric(scan)[1]
    scorer = CrossModalScorer(CrossModalParams(), cam, ext)
    frame = depth_frame(img)
    unfiltered = scorer.compare(scan, valid, frame)
    filtered = scorer.compare(scan, valid, frame, (0.25, 12.0))
    assert filtered.beam.tolist() == unfiltered.beam.tolist()
    assert np.array_equal(filtered.d_cam, unfiltered.d_cam)


@pytest.mark.parametrize(
    ("image", "encoding", "reason"),
    [
        (np.zeros((48, 63), np.uint16), "16UC1", "depth size mismatch"),
        (np.zeros((47, 64), np.uint16), "16UC1", "depth size mismatch"),
        (np.zeros((48, 64, 3), np.uint16), "16UC1", "depth size mismatch"),
        (np.zeros((0, 0), np.uint16), "16UC1", "depth size mismatch"),
        (np.zeros((48, 64), np.uint16), "rgb8", "unknown encoding"),
        (np.zeros((48, 64), np.uint16), "", "unknown encoding"),
        (np.zeros((48, 64), np.float32), "16UC1", "depth dtype mismatch"),
        (np.zeros((48, 64), np.uint16), "32FC1", "depth dtype mismatch"),
        (np.zeros((48, 64), np.float16), "32FC1", "depth dtype mismatch"),
        (np.zeros((48, 64), np.int16), "16UC1", "depth dtype mismatch"),
    ],
)
def test_unusable_depth_frames(image, encoding, reason):
    scan = _fan(np.full(20, 2.0))
    res = score_cross_modal(scan, depth_frame(image, encoding=encoding), small_camera(),
                            forward_extrinsic())
    assert res == type(res)(0.0, 0, 0, reason)


def test_single_channel_3d_image_is_accepted():
    scan = _fan(np.full(20, 2.0))
    img = _flat_depth_mm(1.9)[:, :, None]
    res = score_cross_modal(scan, depth_frame(img, encoding="16UC1"), small_camera(),
                            forward_extrinsic())
    assert res.r_cross == 1.0


@pytest.mark.parametrize(
    "k",
    [
        [[0.0, 0, 32], [0, 40, 24], [0, 0, 1]],
        [[-40.0, 0, 32], [0, 40, 24], [0, 0, 1]],
        [[40.0, 0, np.nan], [0, 40, 24], [0, 0, 1]],
        [[40.0, 0, 32], [0, np.inf, 24], [0, 0, 1]],
    ],
)
def test_bad_camera_model(k):
    cam = CameraModel(k=np.array(k), width=64, height=48)
    res = score_cross_modal(_fan(np.full(20, 2.0)), depth_frame(_flat_depth_mm(1.9)), cam,
                            forward_extrinsic())
    assert (res.r_cross, res.reason) == (0.0, "bad camera model")


def test_bad_extrinsic():
    m = forward_extrinsic().matrix.copy()
    m[0, 3] = np.nan
    res = score_cross_modal(_fan(np.full(20, 2.0)), depth_frame(_flat_depth_mm(1.9)),
                            small_camera(), Transform(m))
    assert res.reason == "bad extrinsic"
    m = forward_extrinsic().matrix.copy()
    m[:3, :3] *= 2.0  # not a rotation
    res = score_cross_modal(_fan(np.full(20, 2.0)), depth_frame(_flat_depth_mm(1.9)),
                            small_camera(), Transform(m))
    assert res.reason == "bad extrinsic"


def test_32fc1_metres_equivalent_to_16uc1():
    theta = 0.01 * (np.arange(30) - 14.5)
    ranges = 2.0 / np.cos(theta)
    ranges[::3] = 3.0
    a = _score(_fan(ranges), _flat_depth_mm(1.9))
    b = _score(_fan(ranges), np.full((48, 64), 1.9, np.float32))
    assert (a.n_compare, a.n_agree) == (b.n_compare, b.n_agree) == (30, 20)


@pytest.mark.parametrize("encoding", ["16UC1", "32FC1"])
def test_window_larger_than_band_and_image(encoding):
    # a 99-pixel window on a 17 x 23 image takes the per-pixel clipping path
    rng = np.random.default_rng(9)
    if encoding == "16UC1":
        img = rng.integers(0, 3000, (17, 23)).astype(np.uint16)
    else:
        img = rng.uniform(0, 3, (17, 23)).astype(np.float32)
    rows, cols = rng.integers(0, 17, 20), rng.integers(0, 23, 20)
    med, ok = window_median(img, encoding, rows, cols, 99)
    for i in range(20):
        ref = window_median_loop(img, encoding, int(rows[i]), int(cols[i]), 99)
        assert ok[i]
        assert med[i] == ref


def test_window_median_float64_image_matches_loop():
    rng = np.random.default_rng(11)
    img = rng.uniform(0.1, 5, (30, 40))
    img[rng.random(img.shape) < 0.3] = np.nan
    img[rng.random(img.shape) < 0.1] = -1.0
    rows, cols = rng.integers(0, 30, 300), rng.integers(0, 40, 300)
    med, ok = window_median(img, "32FC1", rows, cols, 3)
    for i in range(300):
        ref = window_median_loop(img, "32FC1", int(rows[i]), int(cols[i]), 3)
        assert ok[i] == (ref is not None)
        if ref is not None:
            assert med[i] == ref
