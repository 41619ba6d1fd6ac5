"""Coordinates: flat indices, the paper's Cartesian cells, world metres and cell lookups (the
conventions of :mod:`jaxplan.grid`)."""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Bool, Float, Int, Real

# --------------------------------------------------------------------------------------
# Coordinates
# --------------------------------------------------------------------------------------


def paper_to_rc(x: Real[ArrayLike, "..."] | float, y: Real[ArrayLike, "..."] | float, height: int) -> tuple:
    """Paper Cartesian ``(x, y)`` (1-based, origin lower-left) to ``(row, col)``.

    Works on Python numbers, NumPy and JAX arrays, integer or float (continuous points).

    Args:
        x: the paper's column coordinate, 1-based from the left.
        y: the paper's row coordinate, 1-based from the bottom.
        height: the map's ``H``.

    Returns:
        ``(row, col)``, of the type of ``x`` and ``y``.

    >>> paper_to_rc(6, 3, 20)
    (17, 5)
    """
    return height - y, x - 1


def rc_to_paper(
    row: Real[ArrayLike, "..."] | float, col: Real[ArrayLike, "..."] | float, height: int
) -> tuple:
    """``(row, col)`` to the paper's Cartesian ``(x, y)``; inverse of :func:`paper_to_rc`.

    Args:
        row: row, 0 on top.
        col: column, 0 on the left.
        height: the map's ``H``.

    Returns:
        ``(x, y)``, of the type of ``row`` and ``col``.

    >>> rc_to_paper(17, 5, 20)
    (6, 3)
    """
    return col + 1, height - row


def world_to_rc(
    x: Real[ArrayLike, "..."] | float,
    y: Real[ArrayLike, "..."] | float,
    origin: tuple[float, ...],
    resolution: float,
    height: int,
) -> tuple:
    """World ``(x, y)`` in metres (a ROS map's frame) to continuous ``(row, col)``.

    ``origin`` is the world ``(x, y)`` of the lower-left corner of the lower-left cell (the
    ROS ``map_server`` convention; yaw 0), ``resolution`` the cell side in metres. Cell
    centres map to integers: ``row = height - 1 - ((y - oy) / res - 0.5)``,
    ``col = (x - ox) / res - 0.5``. Round (:func:`cell_of`) for the cell.

    Args:
        x: world x in metres (a number or an array).
        y: world y in metres, broadcast against ``x``.
        origin: the map's origin ``(x, y)`` or ``(x, y, yaw)`` (yaw is not read: 0).
        resolution: the cell side in metres.
        height: the map's number of rows.

    Returns:
        ``(row, col)``, floats or arrays of ``x``'s shape.

    >>> world_to_rc(0.25, 0.25, (0.0, 0.0), 0.5, 10)
    (9.0, 0.0)
    """
    col = (x - origin[0]) / resolution - 0.5
    row = height - 1 - ((y - origin[1]) / resolution - 0.5)
    return row, col


def rc_to_world(
    row: Real[ArrayLike, "..."] | float,
    col: Real[ArrayLike, "..."] | float,
    origin: tuple[float, ...],
    resolution: float,
    height: int,
) -> tuple:
    """``(row, col)`` to world ``(x, y)`` in metres; inverse of :func:`world_to_rc`.

    Args:
        row: the row (a number or an array; continuous rows are fine).
        col: the column, broadcast against ``row``.
        origin: the map's origin ``(x, y)`` or ``(x, y, yaw)`` (yaw is not read: 0).
        resolution: the cell side in metres.
        height: the map's number of rows.

    Returns:
        ``(x, y)`` in metres, floats or arrays of ``row``'s shape.

    >>> rc_to_world(9, 0, (0.0, 0.0), 0.5, 10)
    (0.25, 0.25)
    """
    x = origin[0] + (col + 0.5) * resolution
    y = origin[1] + (height - 1 - row + 0.5) * resolution
    return x, y


def to_flat(
    rc: Int[ArrayLike, "... 2"], width: int, offset: Int[ArrayLike, "..."] | None = None
) -> Int[Array, "..."]:
    """``(..., 2)`` ``(row, col)`` cells to flat indices ``row * width + col``, or
    ``offset + row * width + col`` (summed in that order: for the gathers of the A* step,
    XLA:CPU compiled ``offset + (row * width + col)`` into a 1.4x slower loop).

    Args:
        rc: ``(..., 2)`` int cells.
        width: the map's ``W``.
        offset: ``(...)`` int offsets (a lane's first cell in a flat batch), or ``None``.

    Returns:
        ``(...)`` int32 flat indices.
    """
    rc = jnp.asarray(rc)
    row = rc[..., 0] * width
    return (row if offset is None else offset + row) + rc[..., 1]


def from_flat(idx: Int[ArrayLike, "..."], width: int) -> Int[Array, "... 2"]:
    """Flat indices to ``(..., 2)`` ``(row, col)`` int32 cells.

    Args:
        idx: ``(...)`` int flat indices.
        width: the map's ``W``.

    Returns:
        ``(..., 2)`` int32 cells.
    """
    idx = jnp.asarray(idx)
    return jnp.stack([idx // width, idx % width], axis=-1).astype(jnp.int32)


def in_bounds(rc: Int[ArrayLike, "... 2"], shape: tuple[int, int]) -> Bool[Array, "..."]:
    """Whether ``(..., 2)`` cells lie inside a map of ``shape = (H, W)``.

    Args:
        rc: ``(..., 2)`` int cells.
        shape: the map's ``(H, W)``.

    Returns:
        ``(...)`` bool.
    """
    rc = jnp.asarray(rc)
    return (rc[..., 0] >= 0) & (rc[..., 0] < shape[0]) & (rc[..., 1] >= 0) & (rc[..., 1] < shape[1])


def cell_of(p: Float[Array, "... 2"]) -> Int[Array, "... 2"]:
    """The cell ``(row, col)`` that contains the continuous point ``p`` (round half up).

    Args:
        p: ``(..., 2)`` float points.

    Returns:
        ``(..., 2)`` int32 cells.
    """
    return jnp.floor(jnp.asarray(p) + 0.5).astype(jnp.int32)
