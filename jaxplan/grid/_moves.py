"""Moves and heuristics: the 8-neighbourhood, the diagonal rule, the A* heuristics and the
weighted priority (the conventions of :mod:`jaxplan.grid`)."""

from __future__ import annotations

import functools
import math
from typing import Literal

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Float, Int

from jaxplan._f32 import rounded
from jaxplan.grid._coords import in_bounds
from jaxplan.native import layout

DiagonalRule = Literal["no_corner_cutting", "no_squeeze", "allow"]
Heuristic = Literal["euclidean", "manhattan", "chebyshev", "octile"]
DIAGONAL_RULES: tuple[str, ...] = ("no_corner_cutting", "no_squeeze", "allow")
"""The diagonal rules (:func:`move_mask`): ``no_corner_cutting`` (default, MovingAI's rule),
``no_squeeze``, ``allow``."""
HEURISTICS: tuple[str, ...] = ("euclidean", "manhattan", "chebyshev", "octile")
"""The A* heuristics (:func:`heuristic_value`); ``euclidean`` is the paper's."""

SQRT2 = np.float32(math.sqrt(2.0))
"""``float32(sqrt 2)``, the cost of a diagonal move."""
OFFSETS = np.array(layout.MOVES, dtype=np.int32)
"""The 8 moves as ``(d_row, d_col)``: the 4 straight moves first (N, E, S, W), then the
diagonals (NE, SE, SW, NW) (:data:`jaxplan.native.layout.MOVES`, from which the native A*
kernel's header is generated)."""
MOVE_COST = np.array([1, 1, 1, 1, SQRT2, SQRT2, SQRT2, SQRT2], dtype=np.float32)
"""Cost of each move in :data:`OFFSETS`, float32."""


# --------------------------------------------------------------------------------------
# Weighted priority (eq. 8)
# --------------------------------------------------------------------------------------


def weighted_priority(
    w: Float[ArrayLike, "*S"], g: Float[Array, "*S"], h: Float[Array, "*S"]
) -> Float[Array, "*S"]:
    """The paper's eq. (8) priority ``f = w * g + (1 - w) * h`` in float32, each product rounded.

    Args:
        w: the weight, ``()`` or broadcastable.
        g: cost from the start, float32 array.
        h: heuristic to the goal, float32 array of ``g``'s shape.

    Returns:
        ``f`` of ``g``'s shape, float32.
    """
    w = jnp.asarray(w, jnp.float32)
    return rounded(w * g) + rounded((jnp.float32(1.0) - w) * h)


# --------------------------------------------------------------------------------------
# Heuristics (eq. 10-12 and octile)
# --------------------------------------------------------------------------------------


def heuristic_value(
    d_row: Float[Array, "*S"], d_col: Float[Array, "*S"], kind: str = "euclidean"
) -> Float[Array, "*S"]:
    """Heuristic from absolute row / column differences (float32 arrays), eq. (10)-(12).

    ``octile`` is ``max + (sqrt(2) - 1) * min``, the exact 8-connected free-space distance.

    Args:
        d_row: absolute row differences, float32 array.
        d_col: absolute column differences, the same shape.
        kind: ``euclidean``, ``manhattan``, ``chebyshev`` or ``octile`` (static).

    Returns:
        The heuristic, float32, of the differences' shape.
    """
    dr = jnp.abs(jnp.asarray(d_row, jnp.float32))
    dc = jnp.abs(jnp.asarray(d_col, jnp.float32))
    if kind == "euclidean":
        return jnp.sqrt(dr * dr + dc * dc)
    if kind == "manhattan":
        return dr + dc
    if kind == "chebyshev":
        return jnp.maximum(dr, dc)
    if kind == "octile":
        return jnp.maximum(dr, dc) + rounded(jnp.float32(SQRT2 - 1) * jnp.minimum(dr, dc))
    raise ValueError(f"heuristic must be one of {HEURISTICS}, got {kind!r}")


def heuristic_map(
    goal: Int[Array, "2"], shape: tuple[int, int], kind: str = "euclidean"
) -> Float[Array, "H W"]:
    """``h[row, col]``: heuristic from every cell to ``goal``, ``Float[Array, "H W"]``.

    Bit-exact under ``jit``: the octile term ``fl32(fl32(sqrt(2) - 1) * min)`` is read from a
    table built in NumPy (index ``min``), because when the differences come from integers
    LLVM proves the product is never NaN, folds the ``x != x`` of :func:`rounded` away and
    contracts ``max + k * min`` into an FMA (1 ulp off the documented value on ~1/8 of the
    cells; found by the heapq reference test). A gathered value cannot be contracted.

    Args:
        goal: ``(2,)`` int goal cell.
        shape: the map's ``(H, W)``, static.
        kind: the heuristic (static).

    Returns:
        ``(H, W)`` float32.
    """
    goal = jnp.asarray(goal, jnp.int32)
    rows = jnp.arange(shape[0], dtype=jnp.int32)[:, None]
    cols = jnp.arange(shape[1], dtype=jnp.int32)[None, :]
    if kind == "octile":
        dr = jnp.abs(rows - goal[0])
        dc = jnp.abs(cols - goal[1])
        n = max(int(shape[0]), int(shape[1]))
        table = jnp.asarray(np.float32(SQRT2 - 1) * np.arange(n, dtype=np.float32))  # (max(H, W),)
        lo = jnp.clip(jnp.minimum(dr, dc), 0, n - 1)
        return jnp.maximum(dr, dc).astype(jnp.float32) + table[lo]
    return heuristic_value(rows - goal[0], cols - goal[1], kind)


# --------------------------------------------------------------------------------------
# Moves
# --------------------------------------------------------------------------------------


def shift(a: Array, d_row: int, d_col: int, fill: bool | float = False) -> Array:
    """``b[r, c] = a[r + d_row, c + d_col]``, ``fill`` outside the map (static offsets).

    Args:
        a: ``(H, W)`` array.
        d_row: row offset, static.
        d_col: column offset, static.
        fill: the value outside the map.

    Returns:
        ``(H, W)`` shifted array.
    """
    h, w = a.shape[-2:]
    p = max(abs(d_row), abs(d_col))
    if p == 0:
        return a
    pad = [(0, 0)] * (a.ndim - 2) + [(p, p), (p, p)]
    ap = jnp.pad(a, pad, constant_values=fill)
    return ap[..., p + d_row : p + d_row + h, p + d_col : p + d_col + w]


def _diagonal_ok(side1, side2, diagonal: str):
    if diagonal == "no_corner_cutting":
        return side1 & side2
    if diagonal == "no_squeeze":
        return side1 | side2
    if diagonal == "allow":
        return jnp.ones_like(side1)
    raise ValueError(f"diagonal must be one of {DIAGONAL_RULES}, got {diagonal!r}")


@functools.partial(jax.jit, static_argnames=("diagonal",))
def move_mask(occ: Bool[Array, "H W"], diagonal: DiagonalRule = "no_corner_cutting") -> Bool[Array, "8 H W"]:
    """``valid[k, r, c]``: the move ``OFFSETS[k]`` from free cell ``(r, c)`` is legal.

    Args:
        occ: the map, ``(H, W)`` bool.
        diagonal: the diagonal rule (:data:`DIAGONAL_RULES`, static).

    Returns:
        ``(8, H, W)`` bool.
    """
    free = ~jnp.asarray(occ, bool)
    out = []
    for dr, dc in OFFSETS.tolist():
        ok = free & shift(free, dr, dc)
        if dr != 0 and dc != 0:
            ok = ok & _diagonal_ok(shift(free, dr, 0), shift(free, 0, dc), diagonal)
        out.append(ok)
    return jnp.stack(out)


def neighbour_moves(
    occ: Bool[Array, "H W"], cell: Int[Array, "2"], diagonal: DiagonalRule = "no_corner_cutting"
) -> tuple[Int[Array, "8 2"], Bool[Array, "8"]]:
    """The 8 neighbours of one cell and whether each move is legal.

    Costs are :data:`MOVE_COST`. One gather per neighbour: O(1) per call. A reference for one
    cell (the search loops read the legal moves of every cell packed into a byte instead,
    :func:`jaxplan.search._common.pack_moves`).

    Args:
        occ: the map, ``(H, W)`` bool.
        cell: ``(2,)`` int cell.
        diagonal: the diagonal rule (static).

    Returns:
        ``(nbr, valid)``: ``(8, 2)`` int32 cells (clipped into the map where the move is
        invalid) and ``(8,)`` bool.
    """
    h, w = occ.shape
    cell = jnp.asarray(cell, jnp.int32)
    offs = jnp.asarray(OFFSETS)
    nbr = cell[None, :] + offs

    def free_at(rc):
        inside = in_bounds(rc, (h, w))
        rcc = jnp.clip(rc, 0, jnp.array([h - 1, w - 1]))
        return inside & ~occ[rcc[..., 0], rcc[..., 1]]

    ok = free_at(nbr)
    side1 = free_at(cell[None, :] + offs * jnp.array([1, 0]))
    side2 = free_at(cell[None, :] + offs * jnp.array([0, 1]))
    diag = (offs[:, 0] != 0) & (offs[:, 1] != 0)
    ok = ok & jnp.where(diag, _diagonal_ok(side1, side2, diagonal), True) & free_at(cell)
    return jnp.clip(nbr, 0, jnp.array([h - 1, w - 1])), ok
