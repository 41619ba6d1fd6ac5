"""Map files: one loader per format, each with an explicit obstacle convention.

* ``.map`` (MovingAI, :func:`jaxplan.maps.movingai.read_map`): the characters decide, ``.``
  and ``G`` free, ``@ O T S W`` obstacles.
* ``.npy`` (:func:`read_npy`): a 2-D array, ``bool`` with ``True`` = obstacle, or integers
  0/1 with 1 = obstacle (:data:`jaxplan.grid.OCCUPANCY_CONVENTION`). Anything whose reading
  is a guess is refused with a message that says how to convert it: float arrays, images
  (0..255, RGB), and 0/1 integer files whose cells are mostly 1, the usual sign of an image
  stored with 1 = white = free. Store a map that really is mostly obstacles as ``bool``.
  To write a map from a grayscale image where dark cells are obstacles:
  ``np.save(path, img < 128)``.

:func:`load_map` picks the loader by the file's extension.
"""

from __future__ import annotations

import os

import numpy as np

from jaxplan import grid
from jaxplan.maps import movingai

#: Extensions :func:`load_map` reads.
MAP_FORMATS = (".map", ".npy")


def read_npy(path) -> np.ndarray:
    """Read a NumPy ``.npy`` map as ``bool[H, W]`` (``True`` = obstacle); see the module
    docstring for what is accepted. Raises ``ValueError`` naming the file.

    >>> import tempfile, os
    >>> p = os.path.join(tempfile.mkdtemp(), "m.npy")
    >>> np.save(p, np.array([[0, 1, 0], [0, 0, 0]], np.uint8))
    >>> read_npy(p).astype(int).tolist()
    [[0, 1, 0], [0, 0, 0]]
    """
    name = os.fspath(path)
    try:
        arr = np.load(path, allow_pickle=False)
    except ValueError as e:  # object arrays, a pickle, not an .npy file
        raise ValueError(f"{name}: not a plain NumPy array file ({e})") from None
    if isinstance(arr, np.lib.npyio.NpzFile):  # pragma: no cover - np.load of an .npz
        raise ValueError(f"{name}: an .npz archive; save one 2-D map with np.save")
    occ = grid.as_occupancy(arr, name)
    if arr.dtype != bool and occ.mean() > 0.5:
        raise ValueError(
            f"{name}: {occ.mean():.0%} of the cells are 1, which this loader reads as obstacles"
            f" ({grid.OCCUPANCY_CONVENTION}). If 1 means free here (an image, white = 1), save"
            " np.save(path, arr == 0); if the map really is mostly obstacles, save it as bool:"
            " np.save(path, arr.astype(bool))"
        )
    return occ


def load_map(path) -> np.ndarray:
    """``bool[H, W]`` occupancy (``True`` = obstacle) from a ``.map`` or ``.npy`` file, by
    extension (``ValueError`` for another one)."""
    ext = os.path.splitext(os.fspath(path))[1].lower()
    if ext == ".npy":
        return read_npy(path)
    if ext == ".map":
        return movingai.read_map(path)
    raise ValueError(f"{os.fspath(path)}: unknown map format {ext!r}; supported: {', '.join(MAP_FORMATS)}")


__all__ = ["MAP_FORMATS", "load_map", "read_npy"]
