"""Map files and OccupancyGrid messages with nav2 map_server's semantics; bad maps are bad
input."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sentinel_slam.core.grid_map import GridMap
from sentinel_slam.errors import MapError
from sentinel_slam.ros import messages as m
from sentinel_slam.ros.maps import (
    decode_pixels,
    grid_from_msg,
    grid_to_msg,
    load_map_file,
    read_pgm,
    write_map_file,
    write_pgm,
)

YAML = """image: {image}
mode: {mode}
resolution: 0.05
origin: [-1.0, 2.0, {yaw}]
negate: {negate}
occupied_thresh: 0.65
free_thresh: 0.196
"""


def _map_server_cell(shade: float, alpha: float, mode: str, negate: bool, occ_t: float,
                     free_t: float) -> int:
    """Plain per-pixel transcription of map_server's loadMapFromFile switch."""
    occ = shade if negate else 1.0 - shade
    if mode == "trinary":
        if occ_t < occ:
            return 100
        if occ < free_t:
            return 0
        return -1
    if mode == "scale":
        if alpha < 1.0:
            return -1
        if occ_t < occ:
            return 100
        if occ < free_t:
            return 0
        return int(np.rint((occ - free_t) / (occ_t - free_t) * 100.0))
    pct = round(shade * 255)
    return pct if 0 <= pct <= 100 else -1


@pytest.mark.parametrize("mode", ["trinary", "scale", "raw"])
@pytest.mark.parametrize("negate", [False, True])
def test_decode_matches_a_per_pixel_transcription(mode, negate):
    rng = np.random.default_rng(3)
    grey = rng.integers(0, 256, (7, 9)) / 255.0
    grey[0, :4] = [0.0, 254 / 255, 205 / 255, 1.0]
    alpha = np.where(rng.random((7, 9)) < 0.2, 0.5, 1.0) if mode == "scale" else None
    got = decode_pixels(grey[..., None], alpha, mode, negate, 0.65, 0.196)
    for (i, j), v in np.ndenumerate(got):
        a = 1.0 if alpha is None else alpha[i, j]
        assert v == _map_server_cell(grey[i, j], a, mode, negate, 0.65, 0.196), (i, j)


def test_saved_trinary_values_load_back():
    # map_saver's pixels: occupied 0, free 254, unknown 205 (with free_thresh 0.196)
    got = decode_pixels(np.array([[0.0, 254 / 255, 205 / 255]])[..., None], None, "trinary",
                        False, 0.65, 0.196)
    assert got.tolist() == [[100, 0, -1]]


def test_trinary_averages_alpha_in():
    colour = np.zeros((1, 1, 3))            # black: occupied ...
    alpha = np.zeros((1, 1))                # ... but fully transparent: mean shade 0 -> occ 1
    assert decode_pixels(colour, alpha, "trinary", False, 0.65, 0.196)[0, 0] == 100
    colour[:] = 1.0                         # white + transparent: shade 0.75 -> occ 0.25
    assert decode_pixels(colour, alpha, "trinary", False, 0.65, 0.196)[0, 0] == -1


def _write(tmp_path, pixels, mode="trinary", negate=0, yaw=0.0, name="m"):
    write_pgm(tmp_path / f"{name}.pgm", pixels)
    (tmp_path / f"{name}.yaml").write_text(YAML.format(image=f"{name}.pgm", mode=mode,
                                                       negate=negate, yaw=yaw))
    return tmp_path / f"{name}.yaml"


def test_pgm_map_file_rows_flip_and_origin(tmp_path):
    px = np.full((3, 4), 254, np.uint8)
    px[0, 0] = 0                             # top-left pixel: the highest row of the map
    g = load_map_file(_write(tmp_path, px, yaw=0.5))
    assert g.data.shape == (3, 4)
    assert g.data[2, 0] == 100
    assert g.data[0, 0] == 0
    assert g.origin == (-1.0, 2.0, 0.5)
    assert g.resolution_m == 0.05
    assert g.frame == "map"


def test_png_map_file(tmp_path):
    from PIL import Image

    rgba = np.zeros((2, 2, 4), np.uint8)
    rgba[..., :3] = 254
    rgba[..., 3] = 255
    rgba[1, 1, :3] = 0
    rgba[0, 1, 3] = 0                        # transparent: unknown in scale mode
    Image.fromarray(rgba, "RGBA").save(tmp_path / "p.png")
    (tmp_path / "p.yaml").write_text(YAML.format(image="p.png", mode="scale", negate=0, yaw=0))
    g = load_map_file(tmp_path / "p.yaml")
    assert g.data[::-1].tolist() == [[0, -1], [0, 100]]


def test_ascii_and_16_bit_pgm(tmp_path):
    (tmp_path / "a.pgm").write_bytes(b"P2\n# comment\n2 1\n255\n0 255\n")
    assert read_pgm(tmp_path / "a.pgm").tolist() == [[0.0, 1.0]]
    (tmp_path / "b.pgm").write_bytes(b"P5 2 1 65535\n" + np.array([0, 65535], ">u2").tobytes())
    assert read_pgm(tmp_path / "b.pgm").tolist() == [[0.0, 1.0]]


def test_write_then_load_round_trip(tmp_path):
    data = np.array([[0, 100, -1], [100, 0, 0]], np.int8)
    g = GridMap(data, 0.1, (1.0, -2.0, 0.25))
    y = write_map_file(g, tmp_path / "out")
    back = load_map_file(y)
    assert np.array_equal(back.data, data)
    assert back.origin == g.origin
    assert back.resolution_m == 0.1


@pytest.mark.parametrize(("text", "words"), [
    ("resolution: 0.05\norigin: [0, 0, 0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.2\n",
     "no 'image'"),
    ("image: missing.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nnegate: 0\n"
     "occupied_thresh: 0.65\nfree_thresh: 0.2\n", "not found"),
    ("image: m.pgm\nresolution: 0\norigin: [0, 0, 0]\nnegate: 0\noccupied_thresh: 0.65\n"
     "free_thresh: 0.2\n", "resolution must be positive"),
    ("image: m.pgm\nresolution: 0.05\norigin: [0, 0]\nnegate: 0\noccupied_thresh: 0.65\n"
     "free_thresh: 0.2\n", "origin must be three numbers"),
    ("image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nnegate: 0\noccupied_thresh: 0.65\n"
     "free_thresh: 0.2\nmode: fancy\n", "unknown mode"),
    ("image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nnegate: 0\noccupied_thresh: 0.2\n"
     "free_thresh: 0.65\n", "free_thresh < occupied_thresh"),
    ("image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0]\noccupied_thresh: 0.65\n"
     "free_thresh: 0.2\n", "no 'negate'"),
    ("[1, 2]\n", "not a map_server map"),
    ("image: [\n", "not valid YAML"),
])
def test_bad_map_files(tmp_path, text, words):
    write_pgm(tmp_path / "m.pgm", np.zeros((2, 2), np.uint8))
    (tmp_path / "bad.yaml").write_text(text)
    with pytest.raises(MapError, match=words):
        load_map_file(tmp_path / "bad.yaml")


def test_truncated_and_foreign_images(tmp_path):
    (tmp_path / "t.pgm").write_bytes(b"P5\n10 10\n255\n" + bytes(20))
    (tmp_path / "t.yaml").write_text(YAML.format(image="t.pgm", mode="trinary", negate=0, yaw=0))
    with pytest.raises(MapError, match="fewer pixels"):
        load_map_file(tmp_path / "t.yaml")
    (tmp_path / "j.pgm").write_bytes(b"GIF89a....")
    (tmp_path / "j.yaml").write_text(YAML.format(image="j.pgm", mode="trinary", negate=0, yaw=0))
    with pytest.raises(MapError, match="neither PGM nor PNG"):
        load_map_file(tmp_path / "j.yaml")
    with pytest.raises(MapError, match="cannot read map file"):
        load_map_file(tmp_path / "nope.yaml")


def test_occupancy_grid_message_round_trip():
    data = np.array([[0, 100, -1], [50, 0, 0]], np.int8)
    g = GridMap(data, 0.05, (1.5, -0.5, math.radians(30)), "map", 1_700_000_000_000_000_000)
    msg = m.deserialize(m.serialize(grid_to_msg(g)), "nav_msgs/msg/OccupancyGrid")
    back = grid_from_msg(msg)
    assert np.array_equal(back.data, data)
    assert back.frame == "map"
    assert back.stamp_ns == g.stamp_ns
    assert np.allclose(back.origin, g.origin, atol=1e-12)


def test_inconsistent_occupancy_grid_is_refused():
    msg = grid_to_msg(GridMap(np.zeros((2, 3), np.int8), 0.05))
    msg.info.width = 4
    with pytest.raises(MapError, match="carries 6 values"):
        grid_from_msg(msg)
    msg.info.width, msg.info.resolution = 3, 0.0
    with pytest.raises(MapError, match="resolution"):
        grid_from_msg(msg)
