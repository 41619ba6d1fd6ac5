"""Map inputs: the obstacle convention (bool True = obstacle, integer 0/1 with 1 = obstacle)
and the refusal, with a conversion hint, of inputs that have two readings."""

from __future__ import annotations

import numpy as np
import pytest

from jaxplan import cli, grid
from jaxplan.maps import load_map, read_npy, write_map


def image(free_value=1, dtype=np.uint8):
    """A 6 x 8 'image' with a dark wall (0) in column 4: free cells carry ``free_value``."""
    img = np.full((6, 8), free_value, dtype)
    img[1:5, 4] = 0
    return img


def test_as_occupancy_accepts_bool_and_integer_01():
    occ = np.zeros((3, 4), bool)
    occ[1, 2] = True
    assert grid.as_occupancy(occ) is occ
    for dt in (np.uint8, np.int32, np.int64):
        assert np.array_equal(grid.as_occupancy(occ.astype(dt)), occ)  # 1 = obstacle


@pytest.mark.parametrize(
    "arr, hint",
    [
        (image(255), "img < 128"),  # a grayscale image, 0..255
        (image(200, np.int32), "img < 128"),
        (np.array([[0, 1], [2, 0]]), "arr != 0"),  # labels
        (np.array([[0, -1], [0, 0]]), "arr != 0"),
        (image(1).astype(np.float32), "arr < 0.5"),  # a normalised image: floats are refused
        (np.zeros((4, 4), np.float64), "arr > 0.5"),
        (np.zeros((4, 4, 3), np.uint8), "RGB"),
    ],
)
def test_as_occupancy_refuses_ambiguous_input_with_a_hint(arr, hint):
    with pytest.raises(ValueError, match="obstacle") as e:
        grid.as_occupancy(arr, "map")
    assert hint in str(e.value)


def test_read_npy_conventions(tmp_path):
    occ = image(1) == 0  # the wall as obstacles
    for arr in (occ, occ.astype(np.uint8), occ.astype(np.int64)):
        np.save(tmp_path / "m.npy", arr)
        assert np.array_equal(read_npy(tmp_path / "m.npy"), occ)
        assert np.array_equal(load_map(tmp_path / "m.npy"), occ)
    # a 0/1 image with white = 1 = free: mostly 1, refused (it would be read inverted)
    np.save(tmp_path / "img01.npy", image(1))
    with pytest.raises(ValueError, match="img01.npy") as e:
        read_npy(tmp_path / "img01.npy")
    assert "arr == 0" in str(e.value) and "astype(bool)" in str(e.value)
    # a map that really is mostly obstacles loads when stored as bool
    mostly = np.ones((5, 5), bool)
    mostly[2, 1:4] = False
    np.save(tmp_path / "mostly.npy", mostly)
    assert np.array_equal(read_npy(tmp_path / "mostly.npy"), mostly)
    np.save(tmp_path / "gray.npy", image(255))
    with pytest.raises(ValueError, match=r"np\.save\(path, img < 128\)"):
        read_npy(tmp_path / "gray.npy")
    np.savez(tmp_path / "two.npz", a=occ)
    with pytest.raises(ValueError, match="npz"):
        read_npy(tmp_path / "two.npz")
    np.save(tmp_path / "obj.npy", np.array([{"a": 1}], dtype=object))
    with pytest.raises(ValueError, match="obj.npy"):
        read_npy(tmp_path / "obj.npy")
    write_map(tmp_path / "m.map", occ)
    assert np.array_equal(load_map(tmp_path / "m.map"), occ)
    with pytest.raises(ValueError, match="unknown map format"):
        load_map(tmp_path / "m.bmp")


def test_plan_refuses_an_image_stored_as_01(tmp_path, capsys):
    """``jaxplan plan`` on a white = 1 = free image: refused with the conversion, not planned
    on the inverted map; the converted file plans."""
    img = image(1)
    np.save(tmp_path / "img.npy", img)
    argv = ["--start", "2", "0", "--goal", "2", "7"]
    assert cli.main(["plan", str(tmp_path / "img.npy"), *argv]) == 2
    assert "np.save(path, arr == 0)" in capsys.readouterr().err
    np.save(tmp_path / "fixed.npy", img == 0)
    assert cli.main(["plan", str(tmp_path / "fixed.npy"), *argv]) == 0
    assert "status=OK" in capsys.readouterr().out
