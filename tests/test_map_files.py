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


def _npy_header_only(path, shape, descr="|b1"):
    """An .npy file that declares ``shape`` and holds no data (what a cut download leaves)."""
    with open(path, "wb") as fh:
        np.lib.format.write_array_header_1_0(fh, {"descr": descr, "fortran_order": False, "shape": shape})


def test_npy_size_is_checked_from_the_header_before_any_cell_is_read(tmp_path, monkeypatch, capsys):
    """A 60000 x 60000 or a 15000 x 15000 .npy is refused from its header (more cells than any
    reader takes), an empty or truncated one is a one-line ValueError naming the file, and the
    command line reports each as invalid input (exit 2), not as a traceback."""
    from jaxplan.maps import _files as files

    read = []
    real_fromfile = np.fromfile
    monkeypatch.setattr(np, "fromfile", lambda *a, **k: read.append(1) or real_fromfile(*a, **k))
    for shape in [(60000, 60000), (15000, 15000)]:
        _npy_header_only(tmp_path / "huge.npy", shape)
        with pytest.raises(
            ValueError, match=rf"huge.npy: {shape[0]} x {shape[1]} is more than {files.MAX_CELLS} cells"
        ):
            read_npy(tmp_path / "huge.npy")
    _npy_header_only(tmp_path / "cut.npy", (300, 200), "<i8")
    with open(tmp_path / "cut.npy", "ab") as fh:
        fh.write(b"\0" * 1000)
    with pytest.raises(
        ValueError,
        match=r"cut.npy: truncated: .* 300 x 200 int64 \(480000 bytes of data\), the file holds 1000",
    ):
        read_npy(tmp_path / "cut.npy")
    (tmp_path / "empty.npy").write_bytes(b"")
    with pytest.raises(ValueError, match="empty.npy: an empty file"):
        load_map(tmp_path / "empty.npy")
    (tmp_path / "head.npy").write_bytes(b"\x93NUMPY\x01\x00\x76\x00{'descr'")
    with pytest.raises(ValueError, match="head.npy: not a plain NumPy .npy array file"):
        read_npy(tmp_path / "head.npy")
    np.save(tmp_path / "rgb.npy", np.zeros((4, 5, 3), np.uint8))
    with pytest.raises(ValueError, match=r"rgb.npy: shape \(4, 5, 3\): an RGB\(A\) image"):
        read_npy(tmp_path / "rgb.npy")
    assert read == []  # none of these read a cell
    argv = ["--start", "0", "0", "--goal", "1", "1"]
    for name in ("huge.npy", "cut.npy", "empty.npy"):
        assert cli.main(["plan", str(tmp_path / name), *argv]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and name in err and "Traceback" not in err


def test_every_reader_keeps_to_the_memory_budget(tmp_path, monkeypatch):
    """The budget holds for every format before the cells are read, and a MemoryError while
    reading (an address-space limit below what the system reports free) is the same one-line
    MemoryBudgetError naming the file."""
    from jaxplan.maps import _files as files
    from jaxplan.memory import MemoryBudgetError

    occ = image(1) == 0
    np.save(tmp_path / "m.npy", occ)
    write_map(tmp_path / "m.map", occ)
    paths = [tmp_path / "m.npy", tmp_path / "m.map"]
    try:
        files.write_image(tmp_path / "m.png", occ)
        files.write_ros(tmp_path / "r.yaml", occ, 0.05)
        paths += [tmp_path / "m.png", tmp_path / "r.yaml"]
    except Exception:  # noqa: BLE001 (without the io extra: the two formats that need it)
        pass
    for p in paths:
        assert np.array_equal(load_map(p, memory=1 << 20), occ)
        with pytest.raises(MemoryBudgetError, match=rf"reading .*{p.stem}\.\w+ \(6 x 8 cells\)"):
            load_map(p, memory=100)

    def no_memory(*a, **k):
        raise MemoryError("Unable to allocate 27 GiB")

    monkeypatch.setattr(np, "fromfile", no_memory)
    with pytest.raises(MemoryBudgetError, match="m.npy"):
        read_npy(tmp_path / "m.npy")
