"""Cost maps: random cost fields (keyed, batched, inside ``jit``), ROS costmap values, and
cost-map files.

A cost map here is a *cost layer*: ``layer[row, col]`` float32 in ``[0, 1]`` for a cell that
may be crossed (0 free, 1 the most costly) and ``+inf`` for a lethal cell. The planners take
cell costs (:mod:`jaxplan.grid`'s cost model); :func:`cell_costs` makes them from a layer and
a **cost scale** ``alpha``, ``cost = 1 + alpha * layer`` (lethal cells stay ``+inf``): a cell of
layer 1 costs ``1 + alpha`` per unit of length, so ``alpha`` says how much a cost unit weighs
against distance, and ``alpha = 0`` is the binary map. ``alpha`` is a traced value, so a sweep
over it never recompiles.

The ROS ``nav2`` convention (:func:`from_nav2`): a costmap byte ``v`` is 0 free, 1-252 graded
cost, 253 inscribed (the robot's centre there means a collision), 254 lethal, 255 unknown; the
layer is ``v / 252`` for 0-252, inscribed cells are lethal (or layer 1 with
``inscribed="cost"``), unknown cells lethal (default), free (``unknown="free"``) or a given
layer value.

Generators, each a pure function of a key (or a map) with static shapes and traced
parameters, so ``vmap`` batches maps and parameters alike:

* :func:`inflation`: nav2's inflation layer around the obstacles of a map, ``exp(-decay *
  (d - inscribed_radius))`` of the Euclidean distance ``d`` (cells) from a cell's centre to
  the nearest obstacle cell's centre within ``radius`` (0 beyond), inscribed cells (``d <=
  inscribed_radius``) layer 1 or lethal;
* :func:`terrain`: smooth random terrain, white noise on a coarse grid of ``scale``-cell
  squares resized smoothly to the map and stretched to ``[0, 1]``;
* :func:`terrain_clutter`: terrain with uniform clutter of lethal cells.

JAX adaptation of the inflation: the distance is a minimum over the static disc of offsets
of radius ``max_radius`` (one whole-map shift per offset, no distance transform with
data-dependent loops); the traced ``radius`` only masks it, so sweeping it is free.

Files: :func:`read_costmap` reads a ROS ``map_server`` YAML and its image: ``mode: raw``
as nav2 cost bytes; ``scale`` as ``map_server`` does, from the occupancy probability ``p``
(``(255 - v) / 255``, or ``v / 255`` with ``negate: 1``): lethal above ``occupied_thresh``,
free (0) below ``free_thresh`` and ``(p - free_thresh) / (occupied_thresh - free_thresh)``
between; ``trinary`` as free / lethal with the cells between unknown. A PNG / PGM alone
reads like ``scale`` with ``map_server``'s default thresholds (0.65, 0.196), so a black and
white map gives lethal walls on free ground; a float ``.npy`` is a layer as stored; binary
maps (``.map``, bool ``.npy``) read as layers of 0 and ``+inf``. :func:`write_costmap` writes a
nav2-style costmap (a PGM of cost bytes and a YAML with ``mode: raw``).
"""

from __future__ import annotations

import functools
import math
import os
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Float

from jaxplan import grid
from jaxplan.maps._generators import check_shape, random_map

NAV2_FREE = 0
"""The ``nav2`` costmap byte of a free cell."""
NAV2_MAX_GRADED = 252
"""The highest graded ``nav2`` cost (layer 1)."""
NAV2_INSCRIBED = 253
"""The ``nav2`` byte of an inscribed cell (the robot's centre there collides)."""
NAV2_LETHAL = 254
"""The ``nav2`` byte of a lethal cell (an obstacle)."""
NAV2_UNKNOWN = 255
"""The ``nav2`` byte of a cell of unknown cost."""


def cell_costs(
    layer: Float[ArrayLike, "*B H W"], alpha: Float[ArrayLike, ""] | float = 1.0
) -> Float[Array, "*B H W"]:
    """The planners' cell costs ``1 + alpha * layer`` of a cost layer (lethal cells ``+inf``).

    Args:
        layer: ``(..., H, W)`` float32 cost layer (``[0, 1]``, ``+inf`` lethal).
        alpha: the cost scale, ``>= 0`` (traced under ``vmap``).

    Returns:
        ``(..., H, W)`` float32 costs for :func:`jaxplan.astar`'s ``cost``.

    >>> cell_costs(jnp.array([[0.0, 0.5, jnp.inf]]), 4.0).tolist()
    [[1.0, 3.0, inf]]
    """
    layer = jnp.asarray(layer, jnp.float32)
    lethal = layer == jnp.inf
    return jnp.where(lethal, jnp.inf, 1.0 + jnp.asarray(alpha, jnp.float32) * jnp.where(lethal, 0.0, layer))


def from_nav2(values: ArrayLike, *, inscribed: str = "lethal", unknown: str | float = "lethal") -> np.ndarray:
    """A cost layer from ``nav2`` costmap bytes (module docstring).

    Args:
        values: ``(H, W)`` integers 0-255.
        inscribed: ``"lethal"`` (default) or ``"cost"`` (layer 1).
        unknown: ``"lethal"`` (default), ``"free"`` (layer 0) or a layer value in ``[0, 1]``.

    Returns:
        ``(H, W)`` float32 layer.

    Raises:
        ValueError: values outside 0-255 or a bad option.

    >>> from_nav2(np.array([[0, 126, 252, 253, 254, 255]])).tolist()
    [[0.0, 0.5, 1.0, inf, inf, inf]]
    """
    v = np.asarray(values)
    if not np.issubdtype(v.dtype, np.integer) or v.size and (v.min() < 0 or v.max() > 255):
        raise ValueError("nav2 costmap values must be integers 0-255")
    if inscribed not in ("lethal", "cost"):
        raise ValueError(f"inscribed must be 'lethal' or 'cost', got {inscribed!r}")
    unknown_layer = _unknown_layer(unknown)
    layer = np.minimum(v, NAV2_MAX_GRADED).astype(np.float32) / np.float32(NAV2_MAX_GRADED)
    layer[v == NAV2_INSCRIBED] = np.inf if inscribed == "lethal" else 1.0
    layer[v == NAV2_LETHAL] = np.inf
    layer[v == NAV2_UNKNOWN] = unknown_layer
    return layer


def _unknown_layer(unknown: str | float) -> np.float32:
    if unknown == "lethal":
        return np.float32(np.inf)
    if unknown == "free":
        return np.float32(0.0)
    if isinstance(unknown, str) or not (0.0 <= float(unknown) <= 1.0):
        raise ValueError(f"unknown must be 'lethal', 'free' or a layer value in [0, 1], got {unknown!r}")
    return np.float32(unknown)


def to_nav2(layer: ArrayLike) -> np.ndarray:
    """``nav2`` costmap bytes of a cost layer: ``round(252 * layer)``, lethal 254 (the inverse
    of :func:`from_nav2` up to the rounding to 253 levels).

    Args:
        layer: ``(H, W)`` cost layer (``[0, 1]``, ``+inf`` lethal).

    Returns:
        ``(H, W)`` uint8 bytes.

    >>> to_nav2(np.array([[0.0, 0.5, 1.0, np.inf]])).tolist()
    [[0, 126, 252, 254]]
    """
    a = np.asarray(layer, np.float32)
    out = np.rint(np.clip(np.where(np.isinf(a), 0.0, a), 0.0, 1.0) * NAV2_MAX_GRADED).astype(np.uint8)
    out[np.isinf(a)] = NAV2_LETHAL
    return out


# --------------------------------------------------------------------------------------
# Generators
# --------------------------------------------------------------------------------------


@functools.cache
def _disc(max_radius: int) -> tuple[tuple[int, int, float], ...]:
    r = int(max_radius)
    return tuple(
        (i, j, math.hypot(i, j)) for i in range(-r, r + 1) for j in range(-r, r + 1) if i * i + j * j <= r * r
    )


def obstacle_distance(occ: Bool[Array, "H W"], max_radius: int) -> Float[Array, "H W"]:
    """Euclidean distance (cells, centre to centre) from every cell to the nearest obstacle
    cell within ``max_radius`` (static), ``+inf`` beyond; 0 on obstacles.

    Args:
        occ: ``(H, W)`` bool, ``True`` = obstacle.
        max_radius: the largest distance looked at, cells (a static integer).

    Returns:
        ``(H, W)`` float32.

    >>> obstacle_distance(jnp.array([[True, False, False, False]]), 2).tolist()
    [[0.0, 1.0, 2.0, inf]]
    """
    occ = jnp.asarray(occ, bool)
    d = jnp.full(occ.shape, jnp.inf, jnp.float32)
    for i, j, dist in _disc(max_radius):
        d = jnp.where(grid.shift(occ, i, j, fill=False), jnp.minimum(d, jnp.float32(dist)), d)
    return d


def inflation(
    occ: Bool[Array, "H W"],
    radius: Float[ArrayLike, ""] | float,
    decay: Float[ArrayLike, ""] | float,
    inscribed_radius: Float[ArrayLike, ""] | float = 0.0,
    *,
    max_radius: int = 10,
    inscribed: str = "cost",
) -> Float[Array, "H W"]:
    """nav2's inflation layer of a map, as a cost layer (module docstring).

    Args:
        occ: ``(H, W)`` bool, ``True`` = obstacle (lethal in the layer).
        radius: the inflation radius, cells (traced; at most ``max_radius`` counts).
        decay: nav2's ``cost_scaling_factor``, per cell (traced).
        inscribed_radius: cells within it of an obstacle are inscribed (traced).
        max_radius: the static bound of ``radius`` (the disc of offsets looked at).
        inscribed: ``"cost"`` (default: layer 1) or ``"lethal"``.

    Returns:
        ``(H, W)`` float32 layer.

    >>> layer = inflation(jnp.array([[True, False, False, False]]), 2.0, 1.0)
    >>> [round(float(x), 4) for x in layer[0]]
    [inf, 0.3679, 0.1353, 0.0]
    """
    if inscribed not in ("lethal", "cost"):
        raise ValueError(f"inscribed must be 'lethal' or 'cost', got {inscribed!r}")
    occ = jnp.asarray(occ, bool)
    d = obstacle_distance(occ, max_radius)
    r_ins = jnp.asarray(inscribed_radius, jnp.float32)
    graded = jnp.exp(-jnp.asarray(decay, jnp.float32) * (d - r_ins))
    layer = jnp.where(d <= jnp.asarray(radius, jnp.float32), graded, 0.0)
    layer = jnp.where(d <= r_ins, jnp.inf if inscribed == "lethal" else 1.0, layer)
    return jnp.where(occ, jnp.inf, layer)


def terrain(key: Array, shape: tuple[int, int], scale: int = 8) -> Float[Array, "H W"]:
    """Smooth random terrain: uniform noise on a grid of ``scale``-cell squares, resized to the
    map with a cubic kernel and stretched to ``[0, 1]`` (module docstring).

    Args:
        key: a PRNG key.
        shape: ``(H, W)``, static.
        scale: the terrain's feature size in cells (static, ``>= 1``).

    Returns:
        ``(H, W)`` float32 layer in ``[0, 1]``.

    >>> t = terrain(jax.random.key(0), (16, 24))
    >>> t.shape, float(t.min()), float(t.max())
    ((16, 24), 0.0, 1.0)
    """
    h, w = check_shape(shape)
    if isinstance(scale, bool) or int(scale) != scale or scale < 1:
        raise ValueError(f"scale must be an integer >= 1, got {scale!r}")
    coarse = (max(2, -(-h // int(scale)) + 1), max(2, -(-w // int(scale)) + 1))
    noise = jax.random.uniform(key, coarse, jnp.float32)
    t = jax.image.resize(noise, (h, w), "cubic")
    lo, hi = jnp.min(t), jnp.max(t)
    return jnp.where(hi > lo, (t - lo) / jnp.maximum(hi - lo, 1e-12), 0.0).astype(jnp.float32)


class CostProblem(NamedTuple):
    """A random cost map with its obstacles (:func:`terrain_clutter`)."""

    occ: Bool[Array, "H W"]  # (H, W), bool: the lethal cells
    layer: Float[Array, "H W"]  # (H, W), float32: the cost layer, +inf on occ


def terrain_clutter(
    key: Array, shape: tuple[int, int], density: Float[ArrayLike, ""] | float = 0.1, scale: int = 8
) -> CostProblem:
    """Terrain (:func:`terrain`) with uniform clutter of lethal cells (``density``, traced).

    Args:
        key: a PRNG key.
        shape: ``(H, W)``, static.
        density: the obstacle probability of each cell.
        scale: the terrain's feature size in cells (static).

    Returns:
        A :class:`CostProblem`.

    >>> p = jax.vmap(lambda k: terrain_clutter(k, (8, 8), 0.2))(jax.random.split(jax.random.key(1), 3))
    >>> p.layer.shape, bool(jnp.all(jnp.isinf(p.layer) == p.occ))
    ((3, 8, 8), True)
    """
    k_terrain, k_occ = jax.random.split(key)
    occ = random_map(k_occ, shape, density)
    return CostProblem(occ, jnp.where(occ, jnp.inf, terrain(k_terrain, shape, scale)))


# --------------------------------------------------------------------------------------
# Files
# --------------------------------------------------------------------------------------


class CostMap(NamedTuple):
    """A cost map read by :func:`read_costmap` (NumPy)."""

    layer: np.ndarray  # (H, W), float32: the cost layer ([0, 1], +inf lethal)
    unknown: np.ndarray  # (H, W), bool: cells of unknown cost (as read, before the choice)
    resolution: float  # metres per cell (1.0 when the file has none)
    origin: tuple  # (x, y, yaw) of the lower-left cell's corner ((0, 0, 0) when none)


def read_costmap(
    path: str | os.PathLike,
    *,
    inscribed: str = "lethal",
    unknown: str | float = "lethal",
    memory: int | None = None,
) -> CostMap:
    """A cost layer from a file (module docstring for each format's rule).

    Args:
        path: a ROS ``.yaml`` (``map_server``), ``.png`` / ``.pgm`` (nav2 cost bytes),
            ``.npy`` (a float layer, or a binary map) or ``.map`` file, or ``"sample:arena"``.
        inscribed: nav2's inscribed cells ``"lethal"`` (default) or ``"cost"`` (layer 1).
        unknown: unknown cells ``"lethal"`` (default), ``"free"`` or a layer value in ``[0, 1]``.
        memory: the memory budget of the reading in bytes (``None``: what is available).

    Returns:
        A :class:`CostMap`.

    Raises:
        ValueError: a malformed file or values that are not a cost layer, in one line
            naming the file.

    >>> import tempfile, os
    >>> d = tempfile.mkdtemp()
    >>> write_costmap(os.path.join(d, "c.yaml"), np.array([[0.0, 0.5, np.inf]]), 0.05)
    >>> read_costmap(os.path.join(d, "c.yaml")).layer.tolist()
    [[0.0, 0.5, inf]]
    """
    from jaxplan.maps import _files, _movingai

    if isinstance(path, str) and path.startswith(_movingai.SAMPLE_PREFIX):
        path = _movingai.sample_path(path)
    name = os.fspath(path)
    ext = os.path.splitext(name)[1].lower()
    unknown_layer = _unknown_layer(unknown)
    if ext in (".yaml", ".yml"):
        f = _files._ros_fields(path)
        with _files.reading(f["image"]):
            v = np.rint(_files._gray(f["image"], _files.ROS_BYTES_PER_CELL, memory) * 255.0).astype(np.int64)
            if f["mode"] == "raw":
                layer = from_nav2(v, inscribed=inscribed, unknown="lethal")
                unknown_cells = v == NAV2_UNKNOWN
            else:
                p = v / 255.0 if f["negate"] else (255 - v) / 255.0
                layer, unknown_cells = _scale_layer(
                    p, f["occupied_thresh"], f["free_thresh"], f["mode"] == "trinary"
                )
            layer[unknown_cells] = unknown_layer
        return CostMap(layer, unknown_cells, f["resolution"], f["origin"])
    if ext in (".png", ".pgm"):
        with _files.reading(name):
            gray = _files._gray(name, _files.IMAGE_BYTES_PER_CELL, memory)
            layer, unknown_cells = _scale_layer(1.0 - gray, 0.65, 0.196, trinary=False)
        return CostMap(layer, unknown_cells, 1.0, (0.0, 0.0, 0.0))
    if ext == ".npy":
        arr = np.load(name, allow_pickle=False, mmap_mode="r")
        if arr.size > _files.MAX_CELLS:
            raise ValueError(f"{name}: {arr.size} cells, more than the {_files.MAX_CELLS} a map may have")
        if np.issubdtype(arr.dtype, np.floating):
            layer = np.asarray(arr, np.float32)
            bad = ~((layer >= 0.0) & (layer <= 1.0) | (layer == np.inf))
            if layer.ndim != 2 or bad.any():
                raise ValueError(
                    f"{name}: a float .npy cost layer must be (H, W) with values in [0, 1] or +inf"
                    f" (lethal); got shape {layer.shape}"
                    + (f" and {int(bad.sum())} values outside" if layer.ndim == 2 else "")
                )
            return CostMap(layer, np.zeros(layer.shape, bool), 1.0, (0.0, 0.0, 0.0))
    occ = _files.load_map(path, memory=memory)
    return CostMap(
        np.where(occ, np.float32(np.inf), np.float32(0.0)), np.zeros(occ.shape, bool), 1.0, (0.0, 0.0, 0.0)
    )


def _scale_layer(p: np.ndarray, occupied_thresh: float, free_thresh: float, trinary: bool):
    """``(layer, unknown)`` from occupancy probabilities ``p`` by ``map_server``'s thresholds:
    lethal above ``occupied_thresh``, 0 below ``free_thresh``, graded between (unknown there
    when ``trinary``)."""
    lethal = p > occupied_thresh
    free = p < free_thresh
    unknown = ~lethal & ~free if trinary else np.zeros(p.shape, bool)
    graded = np.clip((p - free_thresh) / max(occupied_thresh - free_thresh, 1e-12), 0.0, 1.0)
    layer = np.where(free, 0.0, graded).astype(np.float32)
    layer[lethal] = np.inf
    return layer, unknown


def write_costmap(
    path: str | os.PathLike, layer: ArrayLike, resolution: float, origin: tuple[float, ...] = (0.0, 0.0)
) -> None:
    """Write a cost layer as a nav2-style costmap: a PGM of cost bytes (:func:`to_nav2`) and a
    ``map_server`` YAML beside it with ``mode: raw``, which :func:`read_costmap` reads back
    (to the 253 levels of the bytes).

    Args:
        path: the YAML file to write.
        layer: ``(H, W)`` float32 cost layer.
        resolution: metres per cell.
        origin: ``(x, y)`` or ``(x, y, yaw)`` of the lower-left corner (yaw written as 0).
    """
    from PIL import Image

    base = os.path.splitext(os.fspath(path))[0]
    image = base + ".pgm"
    Image.fromarray(to_nav2(layer), mode="L").save(image)
    ox, oy = (float(v) for v in origin[:2])
    with open(path, "w") as fh:
        fh.write(
            f"image: {os.path.basename(image)}\nresolution: {float(resolution)!r}\norigin: [{ox!r}, {oy!r}, 0.0]\n"
            "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\nmode: raw\n"
        )


__all__ = [
    "NAV2_FREE",
    "NAV2_INSCRIBED",
    "NAV2_LETHAL",
    "NAV2_MAX_GRADED",
    "NAV2_UNKNOWN",
    "CostMap",
    "CostProblem",
    "cell_costs",
    "from_nav2",
    "inflation",
    "obstacle_distance",
    "read_costmap",
    "terrain",
    "terrain_clutter",
    "to_nav2",
    "write_costmap",
]
