"""The grid model: coordinates, moves, heuristics and the paper's map preprocessing.

This module defines the coordinate conventions and writes their conversions (flat indices,
the paper's Cartesian cells, world metres); the search, path, APF and map modules compute
on ``(row, col)`` arrays in these conventions and convert through the functions here.
Conventions (used everywhere):

* A map is an occupancy array ``occ[row, col]`` of ``bool``, ``True`` = obstacle; row 0 is the
  top row (as in an image or a MovingAI file).
* A cell is ``(row, col)``; a flat index is ``row * width + col`` (:func:`to_flat`,
  :func:`from_flat`).
* Continuous positions (APF, Bezier curves) are ``(row, col)`` floats: cell ``(r, c)`` is the
  unit square centred on ``(r, c)``.
* The paper speaks in Cartesian ``(x, y)``, 1-based, origin at the lower-left cell:
  :func:`paper_to_rc` and :func:`rc_to_paper` convert (``row = H - y``, ``col = x - 1``).

Moves are the 8-neighbourhood with cost 1 (straight) and ``float32(sqrt(2))`` (diagonal).
The diagonal rule decides when a diagonal move is legal; it looks at the two orthogonal
cells the move passes:

* ``"no_corner_cutting"`` (default; the MovingAI rule and the paper's fix of Fig. 12):
  both must be free;
* ``"no_squeeze"``: at least one must be free (no squeezing between two diagonal blocks);
* ``"allow"``: always legal.

Preprocessing (paper section 2, Fig. 4): :func:`inflate` grows obstacles by the robot
radius; :func:`close_concave` fills the free cells of concave obstacle pockets with virtual
obstacles. The JAX adaptation of the closing is explained in its docstring: it is a local,
table-driven rule applied in nine interleaved phases, so every sweep is a handful of
whole-array shifts and one gather, and it is exact (it provably keeps every shortest
distance between the cells it keeps).
"""

from __future__ import annotations

import functools
import math
from typing import Literal

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax
from jaxtyping import Array, ArrayLike, Bool, Float, Int, Real

from jaxplan._checks import is_traced as _is_traced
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


def world_to_rc(x, y, origin, resolution: float, height: int):
    """World ``(x, y)`` in metres (a ROS map's frame) to continuous ``(row, col)``.

    ``origin`` is the world ``(x, y)`` of the lower-left corner of the lower-left cell (the
    ROS ``map_server`` convention; yaw 0), ``resolution`` the cell side in metres. Cell
    centres map to integers: ``row = height - 1 - ((y - oy) / res - 0.5)``,
    ``col = (x - ox) / res - 0.5``. Round (:func:`cell_of`) for the cell.

    >>> world_to_rc(0.25, 0.25, (0.0, 0.0), 0.5, 10)
    (9.0, 0.0)
    """
    col = (x - origin[0]) / resolution - 0.5
    row = height - 1 - ((y - origin[1]) / resolution - 0.5)
    return row, col


def rc_to_world(row, col, origin, resolution: float, height: int):
    """``(row, col)`` to world ``(x, y)`` in metres; inverse of :func:`world_to_rc`.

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


# --------------------------------------------------------------------------------------
# Exact float32 arithmetic helpers
# --------------------------------------------------------------------------------------


def rounded(x: Array) -> Array:
    """Return ``x`` unchanged but force it to be rounded to float32 here.

    XLA contracts ``a * b + c`` into a fused multiply-add, which rounds once instead of
    twice; the result then differs in the last bit from a NumPy or Python reference. Passing
    the product through an integer bit-or with an opaque zero (``x != x`` is ``False`` for
    every non-NaN ``x``) stops the contraction at no measurable cost, so search keys equal
    the reference's ``fl(fl(w * g) + fl((1 - w) * h))`` exactly.

    Args:
        x: a float32 array (a product that feeds an add).

    Returns:
        ``x``, the same shape and value.
    """
    x = jnp.asarray(x, jnp.float32)
    bits = lax.bitcast_convert_type(x, jnp.int32) | (x != x).astype(jnp.int32)
    return lax.bitcast_convert_type(bits, jnp.float32)


def square_gap(
    q: Float[Array, "... 2"], centres: Float[Array, "... 2"] | float = 0.0
) -> Float[Array, "... 2"]:
    """Signed per-axis gap from points ``q`` to the closed unit squares centred on
    ``centres`` (cell ``(r, c)`` is the square centred on ``(r, c)``); 0 inside or on a
    square. ``|square_gap|`` is the vector from the square's nearest point to ``q``. With
    ``centres = 0``, ``q`` is the offset from the centre (any shape).

    Args:
        q: ``(..., 2)`` points.
        centres: ``(..., 2)`` square centres (broadcast against ``q``), or 0.

    Returns:
        ``(..., 2)`` float32 gaps.

    >>> square_gap(jnp.array([2.0, 0.2]), jnp.array([0.0, 0.0])).tolist()
    [1.5, 0.0]
    """
    q = jnp.asarray(q)
    if not jnp.issubdtype(q.dtype, jnp.floating):  # integer cells: float32; float64 stays float64
        q = q.astype(jnp.float32)
    x = q - centres
    return x - jnp.clip(x, -0.5, 0.5)


def square_distance(p: Float[Array, "... 2"], centres: Float[Array, "... 2"]) -> Float[Array, "..."]:
    """Euclidean distance from ``p`` to the closed unit squares centred on ``centres`` (the
    norm of :func:`square_gap`): zero inside or on a square, not clamped (the APF clamps it,
    :func:`jaxplan.apf.obstacle_distance`).

    Args:
        p: ``(..., 2)`` points.
        centres: ``(..., 2)`` square centres (broadcast against ``p``).

    Returns:
        ``(...)`` float32 distances.

    >>> float(square_distance(jnp.array([2.0, 0.0]), jnp.array([0.0, 0.0])))
    1.5
    """
    d = square_gap(p, centres)
    # each square rounded on its own: XLA versions differ in whether a reduce over the pair
    # fuses a multiply-add (the native path kernel computes these bits too)
    return jnp.sqrt(rounded(d[..., 0] * d[..., 0]) + rounded(d[..., 1] * d[..., 1]))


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


# --------------------------------------------------------------------------------------
# Preprocessing: robot size
# --------------------------------------------------------------------------------------


def _in_disc(d_row: int, d_col: int, radius: float) -> bool:
    """The disc rule, written once: offset ``(d_row, d_col)`` is within ``radius`` (with
    ``|d_row|, |d_col| <= floor(radius)``, which callers enforce)."""
    return d_row * d_row + d_col * d_col <= radius * radius + 1e-9


def _disc_radius(radius: float) -> int | None:
    """``floor(radius)`` (the disc's bounding box), ``None`` for an infinite radius; a NaN
    is a ``ValueError``."""
    if math.isnan(radius):
        raise ValueError(f"radius must be a number, got {radius!r}")
    return None if math.isinf(radius) else math.floor(radius)


def disc_offsets(radius: float) -> list[tuple[int, int]]:
    """Cell offsets within Euclidean distance ``radius`` of the origin (static).

    The disc of :func:`inflate`: ``(d_row, d_col)`` with ``|d_row|, |d_col| <= floor(radius)``
    and ``d_row**2 + d_col**2 <= radius**2 + 1e-9``.

    Args:
        radius: the radius in cells (finite).

    Returns:
        ``(d_row, d_col)`` offsets, the origin included (empty for ``radius < 0``).

    >>> len(disc_offsets(1.0)), len(disc_offsets(1.5)), len(disc_offsets(2.0))
    (5, 9, 13)
    """
    r = _disc_radius(radius)
    if r is None:
        raise ValueError("disc_offsets needs a finite radius")
    return [(i, j) for i in range(-r, r + 1) for j in range(-r, r + 1) if _in_disc(i, j, radius)]


def disc_profile(radius: float, n: int, cap: int) -> np.ndarray:
    """The disc of :func:`disc_offsets` as half-widths: ``out[k]`` is the largest ``j`` (at
    most ``cap``) with ``(k, j)`` in the disc (the disc is symmetric: ``(j, k)`` too), ``-1``
    if none, for ``k = 0 .. n - 1``; ``out[n]`` is ``-1`` (the entry of "no obstacle").

    Args:
        radius: the radius in cells (``inf``: every offset).
        n: the number of offsets ``k`` (a map's side: larger ones reach no cell).
        cap: the largest half-width wanted (the other side minus one: it reaches every
            cell).

    Returns:
        ``(n + 1,)`` int32.

    >>> disc_profile(2.3, 4, 8).tolist()
    [2, 2, 1, -1, -1]
    """
    r = _disc_radius(radius)
    out = np.full(n + 1, -1, np.int32)
    if r is not None and r < 0:
        return out
    top = cap if r is None else min(r, cap)
    for k in range(n if r is None else min(r + 1, n)):
        if r is None:
            out[k] = top
            continue
        # a first guess from the integer square root, then the rule itself decides (it is
        # monotone in j), so the table holds exactly the cells of disc_offsets
        bound = radius * radius + 1e-9 - k * k
        j = min(top, math.isqrt(max(0, math.floor(bound)))) if math.isfinite(bound) else top
        while j < top and _in_disc(k, j + 1, radius):
            j += 1
        while j >= 0 and not _in_disc(k, j, radius):
            j -= 1
        out[k] = j
    return out


def inflate(occ: Bool[Array, "H W"], radius: float) -> Bool[Array, "H W"]:
    """Grow obstacles by the robot radius (in cells, static): a cell becomes an obstacle if
    the centre of an obstacle cell lies within ``radius`` of its centre (the offsets of
    :func:`disc_offsets`). ``radius < 1`` is the identity. The map border is not treated as
    an obstacle.

    JAX adaptation: no loop over the disc's offsets (``O(radius**2)`` shifted copies of the
    map); a separable distance transform, the same cost for any radius. Down each column, a
    running max and a running min (one loop over the rows, both directions at once) give
    the row distance ``k`` from every cell to the nearest obstacle of its column (only the
    nearest matters: it reaches the farthest along the row). The disc covers a row interval
    of half-width :func:`disc_profile` ``[k]`` around that cell (a table built in Python
    from the disc rule, so the cells are exactly the disc's). A cell is covered if one of
    these intervals in its row contains it: one centred to its left reaches it (a running
    max of ``col + half`` along the row) or one centred to its right does (a running min of
    ``col - half``): a second loop, over the columns, both directions at once, on the
    transposed distances. ``O(H W)`` work in two loops of ``H`` and ``W`` steps whatever the
    radius. The table is an argument of the compiled program, so concrete calls compile
    once per map shape for every radius; under an outer ``jit`` it is a constant of that
    program.

    Args:
        occ: the map, ``(H, W)`` bool.
        radius: the robot's radius in cells, a Python number (static under ``jit``; any
            size: ``inf`` covers every cell of a map with an obstacle; NaN is a
            ``ValueError``).

    Returns:
        ``(H, W)`` bool, the inflated map.

    >>> import jax.numpy as jnp
    >>> occ = jnp.zeros((5, 5), bool).at[2, 2].set(True)
    >>> int(inflate(occ, 1.0).sum()), int(inflate(occ, 2.0).sum())
    (5, 13)
    """
    occ = jnp.asarray(occ, bool)
    r = _disc_radius(radius)
    if r is not None and r < 1:
        return occ
    h, w = occ.shape
    return _inflate_by_profile(occ, jnp.asarray(disc_profile(radius, h, w - 1)))


def inflate_checked(
    occ: ArrayLike, radius: float, name: str = "robot_radius", inflated: ArrayLike | None = None
) -> np.ndarray:
    """:func:`inflate` of a concrete map for a planner, refusing a radius that leaves no
    free cell (a search there could only report ``NO_PATH`` or a start "on an obstacle").

    Args:
        occ: the map, ``(H, W)`` bool (concrete).
        radius: the robot's radius in cells.
        name: the radius's name in the caller, for the message.
        inflated: ``inflate(occ, radius)`` when the caller has it already (from a compiled
            program of its own): then it is only checked.

    Returns:
        ``(H, W)`` bool NumPy array, the inflated map.

    Raises:
        ValueError: the inflated map has no free cell while ``occ`` had one, naming
            ``name`` and the map's size.

    >>> int(inflate_checked(np.zeros((3, 3), bool), 5.0).sum())
    0
    >>> inflate_checked(np.eye(3, dtype=bool), 1.5)
    Traceback (most recent call last):
    ...
    ValueError: robot_radius=1.5 leaves no free cell on the 3 x 3 map: every cell is within 1.5 cells of an obstacle
    """
    occ = np.asarray(occ, bool)
    out = np.asarray(inflate(occ, radius) if inflated is None else inflated, bool)
    if out.all() and not occ.all():
        h, w = occ.shape
        raise ValueError(
            f"{name}={radius!r} leaves no free cell on the {h} x {w} map: every cell is within"
            f" {radius!r} cells of an obstacle"
        )
    return out


def _running_both_ways(fwd: Array, bwd: Array, start_f: Array, start_b: Array, step):
    """One loop over the leading axis of ``fwd`` and ``bwd`` (``n`` rows), forward through
    one and backward through the other: at ``i`` (and ``j = n - 1 - i``),
    ``step(i, j, carry_f, carry_b, fwd[i], bwd[j])`` returns the new carries and the rows to
    write at ``i`` (forward output) and ``j`` (backward output). Returns the two outputs."""
    n = fwd.shape[0]
    _, _, row_f, row_b = jax.eval_shape(step, 0, 0, start_f, start_b, fwd[0], bwd[0])

    def body(i, c):
        cf, cb, out_f, out_b = c
        j = n - 1 - i
        cf, cb, rf, rb = step(i, j, cf, cb, fwd[i], bwd[j])
        return cf, cb, out_f.at[i].set(rf), out_b.at[j].set(rb)

    out = (jnp.zeros((n,) + row_f.shape, row_f.dtype), jnp.zeros((n,) + row_b.shape, row_b.dtype))
    return lax.fori_loop(0, n, body, (start_f, start_b, *out))[2:]


@jax.jit
def _inflate_by_profile(occ: Bool[Array, "H W"], half: Int[Array, "H1"]) -> Bool[Array, "H W"]:
    """:func:`inflate` with the disc given as :func:`disc_profile` (``(H + 1,)``: indexed by
    the row distance to an obstacle, ``H`` for none; half-widths at most ``W - 1``)."""
    h, w = occ.shape
    rows = jnp.arange(h, dtype=jnp.int32)[:, None]

    def nearest(i, j, above, below, row_i, row_j):  # the nearest obstacle row above / below
        above, below = jnp.maximum(above, row_i), jnp.minimum(below, row_j)
        return above, below, above, below

    none_above, none_below = jnp.full((w,), -(h + 1), jnp.int32), jnp.full((w,), 2 * h + 1, jnp.int32)
    above, below = _running_both_ways(
        jnp.where(occ, rows, -(h + 1)), jnp.where(occ, rows, 2 * h + 1), none_above, none_below, nearest
    )
    k_t = jnp.minimum(jnp.minimum(rows - above, below - rows), h).T  # (W, H)

    def reach(i, j, left, right, k_i, k_j):  # the farthest interval ends from the left / right
        left = jnp.maximum(left, i + half[k_i])
        right = jnp.minimum(right, j - half[k_j])
        return left, right, left >= i, right <= j

    none_left, none_right = jnp.full((h,), -(w + 1), jnp.int32), jnp.full((h,), 2 * w + 1, jnp.int32)
    from_left, from_right = _running_both_ways(k_t, k_t, none_left, none_right, reach)
    return (from_left | from_right).T


# --------------------------------------------------------------------------------------
# Preprocessing: closing concave obstacles
# --------------------------------------------------------------------------------------


_BAND = 256  # close_concave peels maps taller than this in bands of rows (memory ~ band x W)


def _peel(occ: Array, protected: Array, max_pocket) -> Array:
    """:func:`_peel_rows` of the whole map, in bands of ``_BAND`` rows on taller maps (each
    band with the row above and below it; a row's result depends only on its neighbours)."""
    h, w = occ.shape
    if h <= _BAND:
        return _peel_rows(occ, protected, max_pocket)
    nb = -(-h // _BAND)
    rows = ((1, nb * _BAND - h + 1), (0, 0))  # one row outside the map above, the rest below
    occ_p = jnp.pad(occ, rows, constant_values=True)
    prot_p = jnp.pad(protected, rows)
    inside_p = jnp.pad(jnp.ones((h,), bool), rows[0])

    def band(i):
        r0 = i * _BAND
        o = lax.dynamic_slice_in_dim(occ_p, r0, _BAND + 2, 0)
        p = lax.dynamic_slice_in_dim(prot_p, r0, _BAND + 2, 0)
        ins = lax.dynamic_slice_in_dim(inside_p, r0, _BAND + 2, 0)
        return _peel_rows(o, p, max_pocket, ins)[1:-1]

    return lax.map(band, jnp.arange(nb)).reshape(nb * _BAND, w)[:h]


def _peel_rows(occ: Array, protected: Array, max_pocket, inside: Array | None = None) -> Array:
    """One peeling step for pockets closed *below*: the cells of every qualifying horizontal
    run (see :func:`close_concave`), as a bool mask. Other orientations are handled by the
    caller by flipping / transposing the map. Row prefix sums and running max / min of
    obstacle columns give every cell its run's ends, so the cost is a few whole-array
    scans, independent of ``max_pocket``. ``inside``: ``(H,)`` which rows are in the map
    (default all; rows outside are obstacles and never a closed side)."""
    h, w = occ.shape
    free = ~occ
    cols = jnp.broadcast_to(jnp.arange(w, dtype=jnp.int32), (h, w))
    # end obstacles of each cell's run: -1 / w mean the map border
    left = lax.cummax(jnp.where(occ, cols, -1), axis=1)
    right = lax.cummin(jnp.where(occ, cols, w), axis=1, reverse=True)
    ends_real = (left >= 0) & (right <= w - 1)
    length = right - left - 1
    lo = jnp.clip(left, 0, w - 1)  # window [left, right] (the run plus its two end cells)
    hi = jnp.clip(right, 0, w - 1)

    def window_sum(x):  # sum of x[r, lo..hi] per cell, x int32 (H, W)
        cs = jnp.cumsum(x, axis=1)
        upto_hi = jnp.take_along_axis(cs, hi, axis=1)
        before_lo = jnp.where(lo > 0, jnp.take_along_axis(cs, jnp.maximum(lo - 1, 0), axis=1), 0)
        return upto_hi - before_lo

    below_free = shift(free, 1, 0, False).astype(jnp.int32)  # the closed side: real obstacles,
    inside = jnp.ones_like(occ) if inside is None else jnp.broadcast_to(inside[:, None], (h, w))
    below_inside = shift(inside, 1, 0, False).astype(jnp.int32)  # not the border
    above = shift(free, -1, 0, False)
    rising = (above & ~shift(above, 0, -1, False)).astype(jnp.int32)
    first_above = jnp.take_along_axis(above, lo, axis=1).astype(jnp.int32)
    first_rising = jnp.take_along_axis(rising, lo, axis=1)
    n_runs_above = window_sum(rising) - first_rising + first_above
    closed_below = (window_sum(below_free) == 0) & (window_sum(below_inside) == hi - lo + 1)
    no_prot = window_sum(protected.astype(jnp.int32)) == 0
    return free & ends_real & (length <= max_pocket) & closed_below & (n_runs_above <= 1) & no_prot


def close_concave(
    occ: Bool[Array, "H W"],
    start: Int[Array, "2"],
    goal: Int[Array, "2"],
    *,
    max_pocket: int = 8,
    max_sweeps: int | None = None,
) -> Bool[Array, "H W"]:
    """Fill the free cells of concave obstacle pockets with virtual obstacles (Fig. 4).

    Algorithm (jittable, vmappable over maps, starts and goals): *peel pockets one row at a
    time from their closed end*. A horizontal *run* is a maximal row segment of free cells
    of length at most ``max_pocket`` (static) whose two ends are real obstacles (not the map
    border). The run is filled when

    * the whole row on its closed side (below, say), from one end obstacle to the other,
      is obstacle,
    * the free cells of the row on its open side (same span) form one contiguous segment,
    * it contains neither the start nor the goal.

    Then the only free cells next to the run lie in one straight free segment, so any path
    that entered the run can be replaced by the straight segment, which is never longer:
    every shortest distance between the remaining cells is unchanged (for every diagonal
    rule). Runs closed below, above, left and right (the last two on the transposed map) are
    peeled in turn; sweeps repeat until nothing changes (static cap ``max_sweeps``, default
    ``H + W``). U- and C-shaped pockets up to ``max_pocket`` wide are filled from the bottom
    to the line of their arm tips; open space, corridors with two exits, L corners (no
    closed side) and the map border are left alone. Run it after :func:`inflate` and use
    the result for the search only (the APF keeps repelling from the real obstacles).

    Per sweep: 4 orientations x a few row scans (prefix sums, running max / min); no heap,
    no labelling, no data-dependent shapes. ``max_pocket`` may be traced.

    Args:
        occ: the map, ``(H, W)`` bool.
        start: ``(2,)`` int start cell (never filled).
        goal: ``(2,)`` int goal cell (never filled).
        max_pocket: widest run that is filled, in cells.
        max_sweeps: cap on the sweeps (static; default ``H + W``).

    Returns:
        ``(H, W)`` bool: the map with its pockets filled.

    >>> import jax.numpy as jnp  # doctest: +SLOW
    >>> occ = jnp.zeros((7, 7), bool)
    >>> occ = occ.at[1:6, 1].set(True).at[1:6, 5].set(True).at[5, 1:6].set(True)  # a U
    >>> closed = close_concave(occ, jnp.array([0, 3]), jnp.array([6, 3]))
    >>> int(closed.sum() - occ.sum())  # the 4 x 3 pocket is filled
    12
    """
    occ = jnp.asarray(occ, bool)
    h, w = occ.shape
    start = jnp.asarray(start, jnp.int32)
    goal = jnp.asarray(goal, jnp.int32)
    rows = jnp.arange(h)[:, None]
    cols = jnp.arange(w)[None, :]
    protected = ((rows == start[0]) & (cols == start[1])) | ((rows == goal[0]) & (cols == goal[1]))
    cap = (h + w) if max_sweeps is None else max_sweeps
    views = [
        (lambda a: a, lambda a: a),  # runs closed below
        (lambda a: a[::-1], lambda a: a[::-1]),  # closed above
        (lambda a: a.T, lambda a: a.T),  # closed right (columns of the transposed map)
        (lambda a: a.T[::-1], lambda a: a[::-1].T),  # closed left
    ]

    def sweep(o):
        for fwd, back in views:
            o = o | back(_peel(fwd(o), fwd(protected), max_pocket))
        return o

    # the first sweep runs inside the loop too (i == 0): one copy of the sweep in the program
    def cond(state):
        o, prev, i = state
        return (i == 0) | (jnp.any(o != prev) & (i < cap))

    def body(state):
        o, _, i = state
        return sweep(o), o, i + 1

    out, _, _ = lax.while_loop(cond, body, (occ, occ, jnp.int32(0)))
    return out


# --------------------------------------------------------------------------------------
# Reachability
# --------------------------------------------------------------------------------------


def component_labels(
    occ: Bool[Array, "H W"], diagonal: DiagonalRule = "no_corner_cutting", max_iters: int | None = None
) -> Int[Array, "H W"]:
    """Connected components of the free cells under the 8-move graph: each free cell gets
    the smallest flat index of its component, obstacles ``-1``.

    Min-label propagation with pointer jumping (``label = label[label]``) until stable;
    a few dozen whole-array sweeps on typical maps, capped by ``max_iters`` (default H*W).
    Two cells are mutually reachable iff their labels are equal (all moves are symmetric).

    Args:
        occ: the map, ``(H, W)`` bool.
        diagonal: the diagonal rule (static).
        max_iters: cap on the propagation sweeps (static; default ``H * W``).

    Returns:
        ``(H, W)`` int32 labels.
    """
    occ = jnp.asarray(occ, bool)
    h, w = occ.shape
    n = h * w
    moves = move_mask(occ, diagonal)
    big = jnp.int32(n)
    init = jnp.where(occ, big, jnp.arange(n, dtype=jnp.int32).reshape(h, w))
    cap = n if max_iters is None else max_iters

    def step(lab):
        best = lab
        for k, (dr, dc) in enumerate(OFFSETS.tolist()):
            best = jnp.minimum(best, jnp.where(moves[k], shift(lab, dr, dc, fill=n), big))
        flat = best.reshape(-1)
        jumped = flat[jnp.clip(flat, 0, n - 1)]
        flat = jnp.where(flat < n, jnp.minimum(flat, jumped), flat)
        return flat.reshape(h, w)

    def cond(s):  # the first step runs inside the loop too (i == 0): one copy in the program
        lab, prev, i = s
        return (i == 0) | (jnp.any(lab != prev) & (i < cap))

    def body(s):
        lab, _, i = s
        return step(lab), lab, i + 1

    lab, _, _ = lax.while_loop(cond, body, (init, init, jnp.int32(0)))
    return jnp.where(occ, -1, lab)


# --------------------------------------------------------------------------------------
# Python-boundary validation (before jit)
# --------------------------------------------------------------------------------------


def is_traced(*trees: object) -> bool:
    """Whether any leaf of ``trees`` is a JAX tracer (inside ``jit`` / ``vmap`` / ``grad``):
    the entry points validate concrete inputs and run them as one compiled program, and
    leave traced ones to the caller's transformation.

    Args:
        trees: the inputs (arrays, Python values or pytrees of them), any number.

    Returns:
        True if one of them is traced.

    >>> import jax
    >>> seen = []
    >>> _ = jax.jit(lambda x: seen.append(is_traced(x)) or x)(1.0)
    >>> is_traced(1.0, (np.zeros(2), None)), seen
    (False, [True])
    """
    return _is_traced(*trees)  # the one test, in jaxplan._checks (the layers below grid use it too)


OCCUPANCY_CONVENTION = "bool with True = obstacle, or integers 0/1 with 1 = obstacle"
"""The obstacle convention of every map input (arrays and ``.npy`` files)."""


def as_occupancy(occ: ArrayLike, name: str = "occ") -> np.ndarray:
    """Validate and convert a map to a NumPy ``bool[H, W]``, ``True`` = obstacle.

    Accepted: ``bool`` arrays (``True`` = obstacle) and integer arrays holding only 0 and 1
    (1 = obstacle). Refused with a ``ValueError`` that says how to convert, because each has
    two plausible readings and the wrong one inverts the map:

    * float arrays, even of 0.0 / 1.0 (a normalised image has 1.0 = white = free);
    * integer arrays with other values (a grayscale image, 0..255: ``img < 128`` if dark
      cells are obstacles);
    * arrays that are not 2-D (an RGB image: reduce it to one channel first).

    An integer 0/1 array is always read with 1 = obstacle; an image stored as 0/1 with
    1 = white = free must be inverted first (``arr == 0``). The ``.npy`` loader
    (:func:`jaxplan.maps.read_npy`) also refuses a 0/1 file whose cells are mostly 1.

    Args:
        occ: the map: bool, or integers 0/1, ``(H, W)``.
        name: the argument's name, for the messages.

    Returns:
        ``(H, W)`` bool NumPy array.

    Raises:
        ValueError: an array that has two readings (float, an image, not 2-D), saying how
            to convert it.

    >>> as_occupancy(np.array([[0, 1], [0, 0]], np.uint8)).tolist()
    [[False, True], [False, False]]
    >>> as_occupancy(np.array([[0, 255], [0, 0]], np.uint8))  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    ValueError: occ holds values [0, 255], not only 0/1: a grayscale image? ...
    """
    try:
        arr = np.asarray(occ)
    except Exception as e:  # pragma: no cover - exotic inputs
        raise ValueError(f"{name} must be a 2-D boolean-convertible array, got {type(occ).__name__}") from e
    if arr.ndim == 3 and arr.shape[-1] in (3, 4):
        raise ValueError(
            f"{name} has shape {arr.shape}: an RGB(A) image? Reduce it to a 2-D map ({OCCUPANCY_CONVENTION}),"
            f" e.g. occ = img[..., :3].mean(-1) < 128 if dark = obstacle"
        )
    if arr.ndim != 2:
        raise ValueError(f"{name} must be 2-D (H, W), got shape {arr.shape}")
    if arr.shape[0] < 1 or arr.shape[1] < 1:
        raise ValueError(f"{name} must be non-empty, got shape {arr.shape}")
    if arr.dtype == bool:
        return arr
    if arr.dtype.kind == "f":
        raise ValueError(
            f"{name} is a float array ({arr.dtype}), which has no single obstacle reading (1.0 is"
            f" white = free in a normalised image): pass {OCCUPANCY_CONVENTION}, e.g."
            f" occ = arr > 0.5 if 1.0 = obstacle, occ = arr < 0.5 if 1.0 = free"
        )
    if arr.dtype.kind in "iu":
        vals = np.unique(arr)
        if np.all(np.isin(vals, [0, 1])):
            return arr.astype(bool)
        shown = vals[:5].tolist() + (["..."] if vals.size > 5 else [])
        hint = (
            "a grayscale image? Convert it, e.g. occ = img < 128 if dark = obstacle"
            " (np.save(path, img < 128) for a map file); labels? occ = arr != 0 if nonzero = obstacle"
        )
        raise ValueError(
            f"{name} holds values {shown}, not only 0/1: {hint}. Maps are {OCCUPANCY_CONVENTION}"
        )
    raise ValueError(f"{name} must be {OCCUPANCY_CONVENTION}, got dtype {arr.dtype}")


def check_cell(occ: np.ndarray, cell: Int[ArrayLike, "2"] | tuple[int, int], name: str) -> np.ndarray:
    """Validate one ``(row, col)`` cell against a NumPy map (raises ``ValueError``).

    Args:
        occ: the map, ``(H, W)`` bool NumPy array.
        cell: ``(row, col)``: a pair of integers (or an integer array of shape ``(2,)``).
        name: the argument's name, for the message.

    Returns:
        ``(2,)`` int32 NumPy cell.

    Raises:
        ValueError: not two integers, outside the map, or on an obstacle.
    """
    c = np.asarray(cell)
    if c.shape != (2,) or c.dtype.kind not in "iu":
        if c.shape == (2,) and c.dtype.kind == "f" and np.all(np.mod(c, 1) == 0):
            c = c.astype(np.int64)
        else:
            raise ValueError(f"{name} must be an integer (row, col) pair, got {cell!r}")
    r, k = int(c[0]), int(c[1])
    h, w = occ.shape
    if not (0 <= r < h and 0 <= k < w):
        raise ValueError(f"{name}={(r, k)} is outside the map of shape {(h, w)}")
    if occ[r, k]:
        raise ValueError(f"{name}={(r, k)} is on an obstacle")
    return np.array([r, k], dtype=np.int32)


def batch_size(shared: str = "", **sizes: int | None) -> int:
    """The one batch size of a batched call's arguments, each given by its leading size.

    Args:
        shared: what the caller broadcasts (e.g. ``"occ may be one (H, W) map"``), for the
            message.
        **sizes: ``name=`` the argument's batch size, or ``None`` for an argument given once
            for the whole batch (a shared map, a scalar weight), which does not count.

    Returns:
        The common size (1 when every argument is shared).

    Raises:
        ValueError: the sizes differ, naming every argument with its size.

    >>> batch_size(occ=8, starts=8, goals=8, w=None)
    8
    >>> batch_size(occ=8, starts=5, goals=8)
    Traceback (most recent call last):
    ...
    ValueError: batch sizes differ: occ 8, starts 5, goals 8; each needs one row per query
    """
    given = {k: int(v) for k, v in sizes.items() if v is not None}
    if len(set(given.values())) > 1:
        listed = ", ".join(f"{k} {v}" for k, v in given.items())
        raise ValueError(
            f"batch sizes differ: {listed}; each needs one row per query" + (f" ({shared})" if shared else "")
        )
    return next(iter(given.values()), 1)


def check_choice(value: str, choices: tuple[str, ...], name: str) -> str:
    """Check a static string option.

    Args:
        value: the option's value.
        choices: the allowed values.
        name: the option's name, for the message.

    Returns:
        ``value``.

    Raises:
        ValueError: ``value`` is not one of ``choices``, naming the option.
    """
    if value not in choices:
        raise ValueError(f"{name} must be one of {choices}, got {value!r}")
    return value


def check_unit_interval(value: Float[ArrayLike, ""] | float, name: str) -> float:
    """A float in [0, 1] (not NaN), for ``w`` at the API boundary.

    Args:
        value: the number.
        name: the argument's name, for the message.

    Returns:
        ``value`` as a float.

    Raises:
        ValueError: NaN, or outside [0, 1].
    """
    try:
        v = float(value)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{name} must be a number in [0, 1], got {value!r}") from e
    if not (0.0 <= v <= 1.0):  # False for NaN too
        raise ValueError(f"{name} must be in [0, 1], got {value!r}")
    return v


__all__ = [
    "DIAGONAL_RULES",
    "HEURISTICS",
    "MOVE_COST",
    "OFFSETS",
    "SQRT2",
    "OCCUPANCY_CONVENTION",
    "as_occupancy",
    "batch_size",
    "cell_of",
    "check_cell",
    "check_choice",
    "check_unit_interval",
    "close_concave",
    "component_labels",
    "disc_profile",
    "disc_offsets",
    "from_flat",
    "heuristic_map",
    "heuristic_value",
    "in_bounds",
    "inflate",
    "inflate_checked",
    "is_traced",
    "move_mask",
    "neighbour_moves",
    "paper_to_rc",
    "rc_to_paper",
    "rounded",
    "shift",
    "square_distance",
    "square_gap",
    "to_flat",
    "weighted_priority",
]
