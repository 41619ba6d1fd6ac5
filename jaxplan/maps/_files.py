"""Map files: one loader per format, each with an explicit obstacle convention.

* ``.map`` (MovingAI, :func:`jaxplan.maps.read_map`): the characters decide, ``.``
  and ``G`` free, ``@ O T S W`` obstacles.
* ``.png`` / ``.pgm`` (:func:`read_image`): a picture, dark = obstacle by default (as in ROS
  maps): a cell is an obstacle when its gray level (0 black .. 1 white) is below
  ``threshold`` (0.5); ``invert=True`` makes light cells obstacles. Colour images are
  converted to gray (ITU-R 601 luma) first; alpha is ignored.
* ``.yaml`` (:func:`read_ros`): a ROS ``map_server`` map, the YAML file naming its image
  (``image``, ``resolution``, ``origin``, ``negate``, ``occupied_thresh``, ``free_thresh``,
  ``mode`` ``trinary`` / ``scale`` / ``raw``); see :func:`read_ros` for the cell rule.
  Unknown cells are obstacles unless ``unknown_free=True``. :class:`RosMap` keeps the
  resolution and origin, so world coordinates in metres convert with
  :func:`jaxplan.grid.world_to_rc`.
* ``.npy`` (:func:`read_npy`): a 2-D array, ``bool`` with ``True`` = obstacle, or integers
  0/1 with 1 = obstacle (:data:`jaxplan.grid.OCCUPANCY_CONVENTION`). Anything whose reading
  is a guess is refused with a message that says how to convert it: float arrays, images
  (0..255, RGB), and 0/1 integer files whose cells are mostly 1, the usual sign of an image
  stored with 1 = white = free. Store a map that really is mostly obstacles as ``bool``.
  To write a map from a grayscale image where dark cells are obstacles:
  ``np.save(path, img < 128)``.

:func:`load_map` picks the loader by the file's extension. Writers
(:func:`write_image`, :func:`write_ros`, ``np.save`` of a bool array,
:func:`jaxplan.maps.write_map`) round-trip with the readers. Malformed, truncated or
oversized files (more than :data:`MAX_CELLS` cells declared) raise ``ValueError`` naming the
file; nothing is unpickled. Every reader checks the size its file declares (and the memory
the reading needs against a budget, ``memory=``) before it reads a cell.
"""

from __future__ import annotations

import math
import os
from typing import TYPE_CHECKING, Any, NamedTuple, TextIO

import numpy as np
from jaxtyping import ArrayLike

from jaxplan import grid
from jaxplan._optional import require
from jaxplan.maps import _movingai as movingai
from jaxplan.maps._size import MAX_CELLS as _MAX_CELLS
from jaxplan.maps._size import check_size, reading

if TYPE_CHECKING:
    from collections.abc import Callable

#: a file name: a string or an ``os.PathLike``
PathLike = str | os.PathLike

MAP_FORMATS = (".map", ".npy", ".png", ".pgm", ".yaml", ".yml")
"""Extensions :func:`load_map` reads."""
MAX_CELLS = _MAX_CELLS
"""The largest map a reader accepts (cells), against files that declare absurd sizes: every
reader checks the shape its file declares against it (and the memory reading it needs
against the budget) before reading the cells."""
NPY_BYTES_PER_CELL = 2
"""Bytes per cell :func:`read_npy` holds beside two copies of the stored data (the array
read, and the sorted copy that checks an integer map's values): the bool map and slack."""
IMAGE_BYTES_PER_CELL = 24
"""Peak bytes per pixel of reading an image (the decoded image, its gray copy, the float64
gray levels and their scaled copy, the bool map)."""
ROS_BYTES_PER_CELL = 40
"""Peak bytes per pixel of :func:`read_ros` (an image's, plus the occupancy probabilities and
the occupied / unknown masks)."""
ROS_MODES = ("trinary", "scale", "raw")
"""The ``mode`` values of a ROS map YAML that :func:`read_ros` reads."""


class RosMap(NamedTuple):
    """A ROS ``map_server`` map read by :func:`read_ros`."""

    occ: np.ndarray  # (H, W), bool: True = obstacle (unknown cells too, unless unknown_free)
    unknown: np.ndarray  # (H, W), bool: cells that were neither free nor occupied
    resolution: float  # metres per cell
    origin: tuple  # (x, y, yaw) of the lower-left cell's corner, metres / radians
    image: str  # path of the image file


def _gray(path, bytes_per_cell: float = IMAGE_BYTES_PER_CELL, memory: int | None = None) -> np.ndarray:
    """Gray levels in [0, 1] of a PNG / PGM, ``(H, W)`` float64 (``ValueError`` naming it),
    its size checked from the header first (against :data:`MAX_CELLS` and the memory budget)."""
    Image = require("PIL.Image", "image maps")

    name = os.fspath(path)
    Image.MAX_IMAGE_PIXELS = MAX_CELLS
    try:
        with Image.open(name) as im, reading(name):
            check_size(name, (im.height, im.width), bytes_per_cell, memory)
            im.load()
            if im.mode in ("I;16", "I;16B", "I;16L", "I", "F"):
                arr = np.asarray(im, np.float64)
                top = 65535.0 if im.mode.startswith("I;16") else max(float(arr.max()), 1.0)
                return arr / top
            return np.asarray(im.convert("L"), np.float64) / 255.0
    except FileNotFoundError:
        raise ValueError(f"{name}: no such file") from None
    except Image.DecompressionBombError as e:
        raise ValueError(f"{name}: image too large ({e})") from None
    except (OSError, SyntaxError) as e:  # PIL's errors for truncated / unreadable files
        raise ValueError(f"{name}: not a readable image ({e})") from None
    except ValueError as e:  # older Pillow: a truncated file is "buffer is not large enough"
        if str(e).startswith(f"{name}:"):
            raise
        raise ValueError(f"{name}: not a readable image ({e})") from None


def read_image(
    path: PathLike, threshold: float = 0.5, invert: bool = False, *, memory: int | None = None
) -> np.ndarray:
    """A map from a PNG or PGM image (the ``io`` extra: Pillow).

    Args:
        path: the image file; colour images are read as gray.
        threshold: gray level in ``(0, 1)`` below which a pixel is an obstacle.
        invert: light pixels (gray above ``1 - threshold``) are the obstacles instead.
        memory: the memory budget of the reading in bytes (:data:`IMAGE_BYTES_PER_CELL` per
            pixel), or ``None`` for what the system reports available.

    Returns:
        The map, ``(H, W)`` bool NumPy array, ``True`` = obstacle; row 0 is the image's top
        row.

    Raises:
        ValueError: a missing or unreadable file, more than :data:`MAX_CELLS` pixels, or
            ``threshold`` outside ``(0, 1)``.
        jaxplan.memory.MemoryBudgetError: the reading does not fit in ``memory``.

    >>> import tempfile, os
    >>> p = os.path.join(tempfile.mkdtemp(), "m.png")
    >>> write_image(p, np.array([[True, False], [False, False]]))
    >>> read_image(p).tolist()
    [[True, False], [False, False]]
    """
    if not 0.0 < threshold < 1.0:
        raise ValueError(f"threshold must be in (0, 1), got {threshold!r}")
    with reading(os.fspath(path)):
        gray = _gray(path, IMAGE_BYTES_PER_CELL, memory)
        return (gray > 1.0 - threshold) if invert else (gray < threshold)


def write_image(path: PathLike, occ: ArrayLike) -> None:
    """Write a map as an 8-bit gray PNG or PGM (by extension): obstacles black, free white.

    Args:
        path: a ``.png`` or ``.pgm`` file.
        occ: the map, ``(H, W)`` bool or 0/1 integers (1 = obstacle).
    """
    Image = require("PIL.Image", "image maps")

    occ = grid.as_occupancy(occ)
    ext = os.path.splitext(os.fspath(path))[1].lower()
    if ext not in (".png", ".pgm"):
        raise ValueError(f"{os.fspath(path)}: write_image writes .png or .pgm, not {ext!r}")
    Image.fromarray(np.where(occ, 0, 255).astype(np.uint8), mode="L").save(path)


def read_document(
    path: PathLike, parse: Callable[[TextIO], Any], error: type[Exception], kind: str
) -> tuple[str, Any]:
    """``(name, parse(file))`` of a text file; a missing file or one ``parse`` rejects (raising
    ``error``) is a ``ValueError`` naming the file: ``"<name>: not valid <kind> (...)"``.

    Args:
        path: the file to read.
        parse: the parser, called once on the file opened as text (e.g. ``json.load``,
            ``yaml.safe_load``).
        error: the exception type by which ``parse`` rejects its input (e.g.
            ``json.JSONDecodeError``); other exceptions pass through unchanged.
        kind: what the file should be, for the message (``"JSON"``, ``"YAML"``).

    Returns:
        ``(name, document)``: the file name (``os.fspath(path)``) and what ``parse``
        returned.

    Raises:
        ValueError: the file does not exist (``"<name>: no such file"``) or ``parse`` raised
            ``error`` (``"<name>: not valid <kind> (<error>)"``).
    """
    name = os.fspath(path)
    try:
        with open(name) as fh:
            return name, parse(fh)
    except FileNotFoundError:
        raise ValueError(f"{name}: no such file") from None
    except error as e:
        raise ValueError(f"{name}: not valid {kind} ({e})") from None


def _ros_fields(path) -> dict:
    yaml = require("yaml", "ROS map files")

    name, doc = read_document(path, yaml.safe_load, yaml.YAMLError, "YAML")
    if not isinstance(doc, dict):
        raise ValueError(f"{name}: a ROS map YAML is a mapping of keys (image, resolution, origin, ...)")
    missing = [k for k in ("image", "resolution", "origin") if k not in doc]
    if missing:
        raise ValueError(f"{name}: missing key(s) {', '.join(missing)}")
    known = {"image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh", "mode"}
    unknown = sorted(set(doc) - known)
    if unknown:
        raise ValueError(f"{name}: unknown key(s) {', '.join(map(str, unknown))}")
    f = {"negate": 0, "occupied_thresh": 0.65, "free_thresh": 0.196, "mode": "trinary", **doc}

    def num(key, lo=None, hi=None):
        v = f[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ValueError(f"{name}: {key} must be a number, got {v!r}")
        if (lo is not None and v < lo) or (hi is not None and v > hi):
            raise ValueError(f"{name}: {key} = {v} is outside [{lo}, {hi}]")
        return float(v)

    res = num("resolution", 0.0)
    if res <= 0:
        raise ValueError(f"{name}: resolution must be > 0, got {res}")
    occ_t, free_t = num("occupied_thresh", 0.0, 1.0), num("free_thresh", 0.0, 1.0)
    if free_t > occ_t:
        raise ValueError(f"{name}: free_thresh {free_t} is above occupied_thresh {occ_t}")
    origin = f["origin"]
    if not (
        isinstance(origin, list) and len(origin) == 3 and all(isinstance(v, (int, float)) for v in origin)
    ):
        raise ValueError(f"{name}: origin must be [x, y, yaw], got {origin!r}")
    if origin[2] != 0:
        raise ValueError(f"{name}: origin yaw {origin[2]} is not supported (rotated maps); only 0")
    if f["negate"] not in (0, 1, True, False):
        raise ValueError(f"{name}: negate must be 0 or 1, got {f['negate']!r}")
    if f["mode"] not in ROS_MODES:
        raise ValueError(f"{name}: mode must be one of {ROS_MODES}, got {f['mode']!r}")
    image = str(f["image"])
    if not os.path.isabs(image):
        image = os.path.join(os.path.dirname(os.path.abspath(name)), image)
    return dict(
        image=image,
        resolution=res,
        origin=tuple(float(v) for v in origin),
        negate=int(f["negate"]),
        occupied_thresh=occ_t,
        free_thresh=free_t,
        mode=f["mode"],
    )


def read_ros(path: PathLike, unknown_free: bool = False, *, memory: int | None = None) -> RosMap:
    """A ROS ``map_server`` map: the YAML at ``path`` and the image it names.

    Args:
        path: the map's YAML file (``image``, ``resolution``, ``origin``, ``negate``,
            ``occupied_thresh``, ``free_thresh``, optional ``mode``).
        unknown_free: read unknown cells as free (by default they are obstacles).
        memory: the memory budget of the reading in bytes (:data:`ROS_BYTES_PER_CELL` per
            pixel), or ``None`` for what the system reports available.

    Returns:
        A :class:`RosMap`: ``occ`` and ``unknown`` ``(H, W)`` bool, the resolution in metres
        per cell, the origin ``(x, y, yaw)`` and the image's path.

    Raises:
        ValueError: a missing or malformed file, or an image of more than
            :data:`MAX_CELLS` pixels, naming it.
        jaxplan.memory.MemoryBudgetError: the reading does not fit in ``memory``.

    As ``map_server`` does: a pixel's occupancy probability is ``p = (255 - v) / 255`` for
    an 8-bit gray value ``v`` (``p = v / 255`` when ``negate: 1``); in ``trinary`` and
    ``scale`` mode the cell is occupied when ``p > occupied_thresh``, free when
    ``p < free_thresh`` and unknown in between (a boolean map holds no probability, so
    ``scale`` reads like ``trinary`` here); in ``raw`` mode the value itself is the
    occupancy in percent: occupied when ``v >= 100 * occupied_thresh`` (up to 100), unknown
    above 100. Unknown cells are obstacles, or free with ``unknown_free=True``.

    >>> import tempfile, os
    >>> d = tempfile.mkdtemp()
    >>> write_ros(os.path.join(d, "m.yaml"), np.array([[True, False, False]]), 0.05, (1.0, 2.0))
    >>> m = read_ros(os.path.join(d, "m.yaml"))
    >>> m.occ.tolist(), m.resolution, m.origin
    ([[True, False, False]], 0.05, (1.0, 2.0, 0.0))
    """
    f = _ros_fields(path)
    with reading(f["image"]):
        gray = _gray(f["image"], ROS_BYTES_PER_CELL, memory)
        if f["mode"] == "raw":
            v = np.rint(gray * 255.0)
            occupied = (v >= 100.0 * f["occupied_thresh"]) & (v <= 100.0)
            unknown = v > 100.0
        else:
            p = gray if f["negate"] else 1.0 - gray
            occupied = p > f["occupied_thresh"]
            unknown = ~occupied & ~(p < f["free_thresh"])
        occ = occupied | (unknown & (not unknown_free))
    return RosMap(occ, unknown, f["resolution"], f["origin"], f["image"])


def write_ros(
    path: PathLike, occ: ArrayLike, resolution: float, origin: tuple[float, ...] = (0.0, 0.0)
) -> None:
    """Write a map as a ROS ``map_server`` map: the YAML and a PGM beside it (same stem),
    trinary, obstacles black (occupancy 1), free white.

    Args:
        path: the YAML file to write.
        occ: the map, ``(H, W)`` bool or 0/1 integers (1 = obstacle).
        resolution: metres per cell.
        origin: the world position ``(x, y)`` (or ``(x, y, yaw)``, yaw written as 0) of the
            lower-left corner of the map.
    """
    occ = grid.as_occupancy(occ)
    base = os.path.splitext(os.fspath(path))[0]
    image = base + ".pgm"
    write_image(image, occ)
    ox, oy = (float(v) for v in origin[:2])
    with open(path, "w") as fh:
        fh.write(
            f"image: {os.path.basename(image)}\nresolution: {float(resolution)!r}\norigin: [{ox!r}, {oy!r}, 0.0]\n"
            "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\nmode: trinary\n"
        )


def _npy_header(name: str, fh) -> tuple[tuple[int, ...], bool, np.dtype]:
    """``(shape, fortran_order, dtype)`` from an open ``.npy`` file's header, the file left at
    its data; an empty, truncated or foreign file is a ``ValueError`` naming it."""
    head = fh.read(6)
    if not head:
        raise ValueError(f"{name}: an empty file, not a NumPy .npy map")
    if head.startswith(b"PK"):
        raise ValueError(f"{name}: an .npz archive; save one 2-D map with np.save")
    fh.seek(0)
    fmt = np.lib.format
    try:
        version = fmt.read_magic(fh)
        if version == (1, 0):
            return fmt.read_array_header_1_0(fh)
        if version == (2, 0):
            return fmt.read_array_header_2_0(fh)
        raise ValueError(f".npy format version {version[0]}.{version[1]} (structured field names?)")
    except ValueError as e:
        raise ValueError(f"{name}: not a plain NumPy .npy array file ({e})") from None


def read_npy(path: PathLike, *, memory: int | None = None) -> np.ndarray:
    """Read a NumPy ``.npy`` map; the module docstring says what is accepted.

    The header is read first: the shape and dtype it declares are checked (2-D, at most
    :data:`MAX_CELLS` cells, data of that size present in the file, the reading within
    ``memory``) before any cell is read.

    Args:
        path: the ``.npy`` file: bool (``True`` = obstacle) or 0/1 integers (1 = obstacle).
        memory: the memory budget of the reading in bytes (twice the stored data, plus
            :data:`NPY_BYTES_PER_CELL` per cell), or ``None`` for what the system reports
            available.

    Returns:
        The map, ``(H, W)`` bool NumPy array, ``True`` = obstacle.

    Raises:
        ValueError: naming the file: empty, truncated or not a plain array, not 2-D, more
            than :data:`MAX_CELLS` cells, not a map, or an integer map that is mostly 1
            (likely an image where 1 means free).
        jaxplan.memory.MemoryBudgetError: the reading does not fit in ``memory``.

    >>> import tempfile, os
    >>> p = os.path.join(tempfile.mkdtemp(), "m.npy")
    >>> np.save(p, np.array([[0, 1, 0], [0, 0, 0]], np.uint8))
    >>> read_npy(p).astype(int).tolist()
    [[0, 1, 0], [0, 0, 0]]
    """
    name = os.fspath(path)
    try:
        fh = open(name, "rb")
    except FileNotFoundError:
        raise ValueError(f"{name}: no such file") from None
    with fh:
        shape, fortran, dtype = _npy_header(name, fh)
        if dtype.hasobject:
            raise ValueError(f"{name}: an array of Python objects ({dtype}), not a map; nothing is unpickled")
        if len(shape) == 3 and shape[-1] in (3, 4):
            raise ValueError(
                f"{name}: shape {shape}: an RGB(A) image? Reduce it to a 2-D map"
                f" ({grid.OCCUPANCY_CONVENTION}), e.g. np.save(path, img[..., :3].mean(-1) < 128)"
                " if dark = obstacle"
            )
        if len(shape) != 2:
            raise ValueError(f"{name}: a map is a 2-D array (H, W), this one has shape {shape}")
        check_size(name, shape, 2 * dtype.itemsize + NPY_BYTES_PER_CELL, memory)
        need = shape[0] * shape[1] * dtype.itemsize
        have = os.fstat(fh.fileno()).st_size - fh.tell()
        if have < need:
            raise ValueError(
                f"{name}: truncated: its header declares {shape[0]} x {shape[1]} {dtype}"
                f" ({need} bytes of data), the file holds {have}"
            )
        with reading(name):
            arr = np.fromfile(fh, dtype=dtype, count=shape[0] * shape[1])
            arr = arr.reshape(shape, order="F" if fortran else "C")
            occ = grid.as_occupancy(arr, name)
            share = float(occ.mean()) if occ.size else 0.0
    if arr.dtype != bool and share > 0.5:
        raise ValueError(
            f"{name}: {share:.0%} of the cells are 1, which this loader reads as obstacles"
            f" ({grid.OCCUPANCY_CONVENTION}). If 1 means free here (an image, white = 1), save"
            " np.save(path, arr == 0); if the map really is mostly obstacles, save it as bool:"
            " np.save(path, arr.astype(bool))"
        )
    return occ


def load_map(
    path: PathLike,
    *,
    threshold: float = 0.5,
    invert: bool = False,
    unknown_free: bool = False,
    memory: int | None = None,
) -> np.ndarray:
    """A map from a file of any supported format, chosen by its extension.

    Every reader checks the size its file declares before reading the cells: more than
    :data:`MAX_CELLS` cells is a ``ValueError``, a reading above ``memory`` a
    :class:`~jaxplan.memory.MemoryBudgetError`.

    Args:
        path: a ``.map`` (MovingAI), ``.npy``, ``.png``, ``.pgm`` or ROS ``.yaml`` file, or
            ``"sample:arena"``, the MovingAI map shipped with jaxplan
            (:func:`jaxplan.maps.sample_path`).
        threshold: for images, see :func:`read_image`.
        invert: for images, see :func:`read_image`.
        unknown_free: for ROS maps, see :func:`read_ros`.
        memory: the memory budget of the reading in bytes, or ``None`` for what the
            system reports available.

    Returns:
        The map, ``(H, W)`` bool NumPy array, ``True`` = obstacle.

    Raises:
        ValueError: an unknown extension, or what the format's reader raises.
        jaxplan.memory.MemoryBudgetError: the reading does not fit in ``memory``.

    >>> load_map("sample:arena").shape
    (49, 49)
    """
    if isinstance(path, str) and path.startswith(movingai.SAMPLE_PREFIX):
        path = movingai.sample_path(path)
    ext = os.path.splitext(os.fspath(path))[1].lower()
    if ext == ".npy":
        return read_npy(path, memory=memory)
    if ext == ".map":
        return movingai.read_map(path, memory=memory)
    if ext in (".png", ".pgm"):
        return read_image(path, threshold, invert, memory=memory)
    if ext in (".yaml", ".yml"):
        return read_ros(path, unknown_free, memory=memory).occ
    raise ValueError(f"{os.fspath(path)}: unknown map format {ext!r}; supported: {', '.join(MAP_FORMATS)}")


__all__ = [
    "IMAGE_BYTES_PER_CELL",
    "MAP_FORMATS",
    "MAX_CELLS",
    "NPY_BYTES_PER_CELL",
    "ROS_BYTES_PER_CELL",
    "ROS_MODES",
    "RosMap",
    "load_map",
    "read_image",
    "read_npy",
    "read_ros",
    "write_image",
    "write_ros",
]
