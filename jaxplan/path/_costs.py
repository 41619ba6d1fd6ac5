"""Integrated cost along segments and polylines of a cost map: the line of sight on costs.

The cost of crossing a cell is its cost per unit of length (:mod:`jaxplan.grid`'s cost model),
so a straight segment costs the integral of the piecewise-constant cost field along it: the
sum, over the cells it crosses, of the cell's cost times the segment's length inside the cell.
For a grid move this is the ``"mean"`` rule's cost (half of each cell is crossed, a diagonal
move through the shared corner), so a grid path's integral is the sum of its moves' mean-rule
costs, up to float32 rounding.

How it is computed (:func:`segment_cost`): the segment ``a -> b`` meets the cell boundaries
``k + 0.5`` of each axis at parameters ``t = ((k + 0.5) - a) * (1 / (b - a))``; those in
``(0, 1)`` are sorted with 0 and 1, each piece between two consecutive parameters lies in the
cell of its midpoint, and the pieces' ``length * cost`` (each product rounded on its own; a
piece of length 0, as at a corner, adds 0) are summed in :func:`jaxplan.path.block_sum`'s
order. ``lines`` (static) is how many boundaries per axis the computation holds: a segment
that crosses more of them gets ``inf`` (a test that compares costs then refuses it). A
segment inside a map of ``H x W`` cells crosses at most ``max(H, W) - 1``; one no longer than
a cell in each axis at most 2. The native path stage (``jaxplan/native/trajectory.cc``)
computes the same parameters, pieces and sums, so both backends take the same decisions.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float, Int

from jaxplan._f32 import block_sum, norm, prefix_sums, rounded
from jaxplan.path._clearance import fill_tail


def _crossings(p0: Float[Array, ""], p1: Float[Array, ""], lines: int):
    """The parameters of the first ``lines`` boundaries ``k + 0.5`` that ``p0 -> p1`` crosses
    on one axis (1 in unused slots), and whether it crosses more."""
    d = p1 - p0
    inv = 1.0 / jnp.where(d != 0, d, 1.0)
    k0 = jnp.floor(jnp.minimum(p0, p1) + 0.5)
    j = jnp.arange(lines + 1, dtype=jnp.float32)
    t = (((k0 + j) + 0.5) - p0) * inv
    ok = (d != 0) & (t > 0.0) & (t < 1.0)
    return jnp.where(ok[:lines], t[:lines], 1.0), ok[lines]


def segment_cost_checked(
    cost: Float[Array, "H W"], a: Float[Array, "2"], b: Float[Array, "2"], lines: int
) -> tuple[Float[Array, ""], Array]:
    """The integrated cost of segment ``a -> b`` and whether it crossed more than ``lines``
    boundaries on an axis (then the value is partial; :func:`segment_cost` gives ``inf``).

    Args:
        cost: ``(H, W)`` float32 cell costs.
        a: ``(2,)`` float ``(row, col)`` start point.
        b: ``(2,)`` float ``(row, col)`` end point.
        lines: boundaries held per axis, static.

    Returns:
        ``(value, overflow)``: ``()`` float32 and ``()`` bool.
    """
    cost = jnp.asarray(cost, jnp.float32)
    a = jnp.asarray(a, jnp.float32)
    b = jnp.asarray(b, jnp.float32)
    h, w = cost.shape
    tr, over_r = _crossings(a[0], b[0], lines)
    tc, over_c = _crossings(a[1], b[1], lines)
    t = jnp.sort(jnp.concatenate([jnp.zeros((1,)), tr, tc, jnp.ones((1,))]))
    t0, t1 = t[:-1], t[1:]
    d = b - a
    piece = rounded((t1 - t0) * norm(d[0], d[1]))
    tm = (t0 + t1) * 0.5
    r = jnp.clip(jnp.floor((a[0] + rounded(tm * d[0])) + 0.5), 0, h - 1).astype(jnp.int32)
    c = jnp.clip(jnp.floor((a[1] + rounded(tm * d[1])) + 0.5), 0, w - 1).astype(jnp.int32)
    part = jnp.where(piece > 0.0, rounded(piece * cost[r, c]), 0.0)
    return block_sum(part), over_r | over_c


@functools.partial(jax.jit, static_argnames=("lines",))
def segment_cost(
    cost: Float[Array, "H W"], a: Float[ArrayLike, "2"], b: Float[ArrayLike, "2"], lines: int | None = None
) -> Float[Array, ""]:
    """The integral of the cell costs along the segment ``a -> b`` (module docstring).

    Args:
        cost: ``(H, W)`` float32 cell costs (``inf`` lethal).
        a: ``(2,)`` float ``(row, col)`` start point.
        b: ``(2,)`` float ``(row, col)`` end point.
        lines: boundaries held per axis, static; ``None``: ``max(H, W)`` (every segment
            inside the map).

    Returns:
        ``()`` float32: the integrated cost, ``inf`` for a segment that crosses more than
        ``lines`` boundaries on an axis.

    >>> import jax.numpy as jnp
    >>> cost = jnp.array([[1.0, 3.0, 5.0]])
    >>> float(segment_cost(cost, jnp.array([0.0, 0.0]), jnp.array([0.0, 2.0])))  # 0.5 + 3 + 2.5
    6.0
    """
    cost = jnp.asarray(cost, jnp.float32)
    value, over = segment_cost_checked(cost, a, b, max(cost.shape) if lines is None else int(lines))
    return jnp.where(over, jnp.inf, value)


def move_costs(
    cost: Float[Array, "H W"], path: Int[Array, "P 2"], path_len: Int[ArrayLike, ""]
) -> Float[Array, "P"]:
    """The integrated cost of a grid path from its start to each of its cells: the prefix sums
    (:func:`jaxplan.path.prefix_sums`' order) of its moves' :func:`segment_cost`, ``0`` at the
    start; cells past ``path_len`` repeat the total.

    Args:
        cost: ``(H, W)`` float32 cell costs.
        path: ``(P, 2)`` int grid path, ``-1`` padded.
        path_len: ``()`` its number of cells.

    Returns:
        ``(P,)`` float32.
    """
    pts = fill_tail(jnp.asarray(path, jnp.float32), jnp.asarray(path_len, jnp.int32))
    moves = jax.vmap(lambda a, b: segment_cost_checked(cost, a, b, 1)[0])(pts[:-1], pts[1:])
    return jnp.concatenate([jnp.zeros((1,)), prefix_sums(moves)])


@functools.partial(jax.jit, static_argnames=("lines",))
def polyline_cost(
    cost: Float[Array, "H W"], points: Float[Array, "N 2"], n: Int[ArrayLike, ""], lines: int = 2
) -> Float[Array, ""]:
    """The integrated cost of the polyline through the first ``n`` points (a trajectory): its
    segments' :func:`segment_cost` summed in :func:`jaxplan.path.block_sum`'s order.

    Args:
        cost: ``(H, W)`` float32 cell costs.
        points: ``(N, 2)`` float ``(row, col)`` points; rows past ``n`` do not count.
        n: ``()`` the number of valid points.
        lines: boundaries held per axis and segment, static (2: exact for steps no longer
            than a cell in each axis, as trajectory points at a spacing ``<= 1`` and rollout
            steps ``<= 1`` are).

    Returns:
        ``()`` float32: the integrated cost; ``nan`` if a segment crosses more than ``lines``
        boundaries on an axis (the value is not measured).

    >>> import jax.numpy as jnp
    >>> pts = jnp.array([[0.0, 0.0], [0.0, 0.5], [0.0, 1.0], [9.0, 9.0]])
    >>> float(polyline_cost(jnp.array([[1.0, 3.0]]), pts, 3))
    2.0
    """
    cost = jnp.asarray(cost, jnp.float32)
    if points.shape[0] < 2:
        return jnp.float32(0.0)
    pts = fill_tail(points, jnp.asarray(n, jnp.int32))
    value, over = jax.vmap(lambda a, b: segment_cost_checked(cost, a, b, int(lines)))(pts[:-1], pts[1:])
    return jnp.where(jnp.any(over), jnp.nan, block_sum(value))


__all__ = ["move_costs", "polyline_cost", "segment_cost", "segment_cost_checked"]
