"""Map files: images and ROS maps round-trip, thresholds / inversion / negate / modes follow
the documented rules, world coordinates convert both ways, broken files are refused by name."""

import numpy as np
import pytest
from PIL import Image

from jaxplan import grid
from jaxplan.maps import _files as files

RNG = np.random.default_rng(0)
OCC = RNG.random((13, 17)) < 0.3


@pytest.mark.parametrize("ext", [".png", ".pgm"])
def test_image_round_trip_and_conventions(tmp_path, ext):
    p = tmp_path / f"m{ext}"
    files.write_image(p, OCC)
    np.testing.assert_array_equal(files.read_image(p), OCC)
    np.testing.assert_array_equal(files.load_map(p), OCC)
    np.testing.assert_array_equal(files.read_image(p, invert=True), ~OCC)  # light = obstacle
    # gray levels against the threshold: 0.2 dark, 0.6 light
    g = tmp_path / f"g{ext}"
    Image.fromarray(np.array([[51, 153]], np.uint8), mode="L").save(g)
    assert files.read_image(g).tolist() == [[True, False]]
    assert files.read_image(g, threshold=0.7).tolist() == [[True, True]]
    assert files.read_image(g, threshold=0.1).tolist() == [[False, False]]


def test_colour_png_reads_as_gray(tmp_path):
    rgb = np.zeros((2, 2, 3), np.uint8)
    rgb[0, 1] = 255  # white
    rgb[1, 0] = (255, 0, 0)  # red: luma 0.30 < 0.5 -> obstacle
    p = tmp_path / "c.png"
    Image.fromarray(rgb, mode="RGB").save(p)
    assert files.read_image(p).tolist() == [[True, False], [True, True]]


def test_ros_round_trip_and_world_coordinates(tmp_path):
    y = tmp_path / "lab.yaml"
    files.write_ros(y, OCC, 0.05, (-1.0, 2.0))
    m = files.read_ros(y)
    np.testing.assert_array_equal(m.occ, OCC)
    assert not m.unknown.any() and m.resolution == 0.05 and m.origin == (-1.0, 2.0, 0.0)
    np.testing.assert_array_equal(files.load_map(y), OCC)
    h = OCC.shape[0]
    for r, c in [(0, 0), (h - 1, 0), (5, 9)]:
        x, yy = grid.rc_to_world(r, c, m.origin, m.resolution, h)
        rr, cc = grid.world_to_rc(x, yy, m.origin, m.resolution, h)
        assert abs(rr - r) < 1e-9 and abs(cc - c) < 1e-9
    # the lower-left cell's centre is half a cell from the origin
    assert grid.rc_to_world(h - 1, 0, m.origin, m.resolution, h) == pytest.approx((-0.975, 2.025))


def _ros(tmp_path, values, **keys):
    img = tmp_path / "v.pgm"
    Image.fromarray(np.array([values], np.uint8), mode="L").save(img)
    lines = [f"image: {img.name}", "resolution: 0.1", "origin: [0.0, 0.0, 0.0]"]
    lines += [f"{k}: {v}" for k, v in keys.items()]
    y = tmp_path / "v.yaml"
    y.write_text("\n".join(lines) + "\n")
    return y


def test_ros_trinary_negate_raw_and_unknown(tmp_path):
    # p = (255 - v) / 255: 0 -> 1 (occupied), 254 -> 0.004 (free), 205 -> 0.196... (unknown)
    y = _ros(tmp_path, [0, 254, 180], occupied_thresh=0.65, free_thresh=0.196)
    m = files.read_ros(y)
    assert m.occ.tolist() == [[True, False, True]] and m.unknown.tolist() == [[False, False, True]]
    assert files.read_ros(y, unknown_free=True).occ.tolist() == [[True, False, False]]
    yn = _ros(tmp_path, [0, 254, 180], negate=1)  # p = v / 255
    assert files.read_ros(yn).occ.tolist() == [[False, True, True]]
    yr = _ros(tmp_path, [0, 100, 70, 255], mode="raw")  # percent occupancy, > 100 unknown
    mr = files.read_ros(yr)
    assert mr.occ.tolist() == [[False, True, True, True]] and mr.unknown.tolist() == [
        [False, False, False, True]
    ]


@pytest.mark.parametrize(
    "text, match",
    [
        ("image: nope.pgm\nresolution: 0.1\norigin: [0, 0, 0]\n", "no such file"),
        ("image: v.pgm\norigin: [0, 0, 0]\n", "missing key"),
        ("image: v.pgm\nresolution: -1\norigin: [0, 0, 0]\n", "resolution"),
        ("image: v.pgm\nresolution: 0.1\norigin: [0, 0]\n", "origin"),
        ("image: v.pgm\nresolution: 0.1\norigin: [0, 0, 0.5]\n", "yaw"),
        ("image: v.pgm\nresolution: 0.1\norigin: [0, 0, 0]\nmode: fancy\n", "mode"),
        ("image: v.pgm\nresolution: 0.1\norigin: [0, 0, 0]\nfree_thresh: 0.9\n", "free_thresh"),
        ("image: v.pgm\nresolution: 0.1\norigin: [0, 0, 0]\ncolour: red\n", "unknown key"),
        ("image: [v.pgm\n", "not valid YAML"),
        ("- just\n- a list\n", "mapping"),
    ],
)
def test_broken_ros_files_are_refused_by_name(tmp_path, text, match):
    Image.fromarray(np.zeros((2, 2), np.uint8), mode="L").save(tmp_path / "v.pgm")
    y = tmp_path / "bad.yaml"
    y.write_text(text)
    with pytest.raises(ValueError, match=match) as e:
        files.read_ros(y)
    assert "bad.yaml" in str(e.value) or "nope.pgm" in str(e.value)


def test_broken_and_huge_images_are_refused(tmp_path):
    t = tmp_path / "t.pgm"
    t.write_bytes(b"P5\n4 4\n255\n\x00\x01")  # truncated pixel data
    with pytest.raises(ValueError, match="t.pgm"):
        files.read_image(t)
    h = tmp_path / "h.pgm"
    h.write_bytes(b"P5\n100000 100000\n255\n\x00")  # declares 10^10 cells
    with pytest.raises(ValueError, match="h.pgm"):
        files.read_image(h)
    junk = tmp_path / "j.png"
    junk.write_bytes(b"not an image at all")
    with pytest.raises(ValueError, match="j.png"):
        files.load_map(junk)
    with pytest.raises(ValueError, match="unknown map format"):
        files.load_map(tmp_path / "m.bmp")
