"""Redundant-node removal: collinear nodes, then greedy line-of-sight shortcuts."""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import lax
from jaxtyping import Array, ArrayLike, Bool, Float, Int

from jaxplan._f32 import rounded
from jaxplan.path._clearance import segment_free
from jaxplan.path._costs import move_costs, segment_cost


class PrunedPath(NamedTuple):
    """Key nodes after redundant-node removal (add a leading axis under ``vmap``)."""

    nodes: Int[Array, "P 2"]  # (P, 2), int32: kept (row, col) cells, start -> goal, -1 padded
    n_nodes: Int[Array, ""]  # (), int32: number of valid rows of `nodes`


# --------------------------------------------------------------------------------------
# Redundant-node removal
# --------------------------------------------------------------------------------------


def _compact(points: Int[Array, "P 2"], keep: Bool[Array, "P"]):
    """Move the rows where ``keep`` to the front (stable), pad with -1; returns (out, count)."""
    p = points.shape[0]
    pos = jnp.cumsum(keep) - 1
    tgt = jnp.where(keep, pos, p)
    out = jnp.full_like(points, -1).at[tgt].set(points, mode="drop")
    return out, jnp.sum(keep).astype(jnp.int32)


def _collinear_keep(path: Int[Array, "P 2"], n: Int[Array, ""]) -> Bool[Array, "P"]:
    """The rows of a grid path that :func:`remove_collinear` keeps."""
    p = path.shape[0]
    i = jnp.arange(p)
    prev = path[jnp.clip(i - 1, 0, p - 1)]
    nxt = path[jnp.clip(i + 1, 0, p - 1)]
    straight = jnp.all((path - prev) == (nxt - path), axis=-1)
    interior = (i > 0) & (i < n - 1)
    return (i < n) & ~(interior & straight)


@jax.jit
def remove_collinear(path: Int[Array, "P 2"], path_len: Int[Array, ""]) -> PrunedPath:
    """Drop interior nodes where the grid path goes straight on (same move in and out).

    Args:
        path: ``(P, 2)`` int grid path, -1 padded.
        path_len: ``()`` its number of cells.

    Returns:
        A :class:`PrunedPath` of capacity ``P``.

    >>> import jax.numpy as jnp
    >>> path = jnp.array([[0, 0], [0, 1], [0, 2], [1, 3], [-1, -1]])
    >>> r = remove_collinear(path, jnp.int32(4))
    >>> r.nodes[: int(r.n_nodes)].tolist()
    [[0, 0], [0, 2], [1, 3]]
    """
    path = jnp.asarray(path, jnp.int32)
    out, cnt = _compact(path, _collinear_keep(path, jnp.asarray(path_len, jnp.int32)))
    return PrunedPath(out, cnt)


def shortcut(
    occ: Bool[Array, "H W"],
    nodes: Int[Array, "P 2"],
    n_nodes: Int[Array, ""],
    clearance: Float[ArrayLike, ""] | float = 0.0,
    clear_cap: float | None = None,
    *,
    cost: Float[Array, "H W"] | None = None,
    node_costs: Float[Array, "P"] | None = None,
    tolerance: Float[ArrayLike, ""] | float = 0.0,
) -> PrunedPath:
    """Greedy line-of-sight shortcutting: drop node ``i`` when the last kept node sees ``i + 1``.

    Endpoints are always kept; one pass over the ``n_nodes`` valid nodes (a
    ``lax.while_loop``, each iteration one :func:`segment_free` test; under ``vmap`` the
    batch runs until its longest path is done, not for the whole capacity ``P``).

    On a cost map (``cost`` and ``node_costs`` given) a shortcut must also cost no more than
    ``(1 + tolerance)`` times the path it replaces: ``segment_cost(last, i + 1) <=
    (1 + tolerance) * (node_costs[i + 1] - node_costs[last])``, so the pruned path costs at
    most ``1 + tolerance`` times the path it prunes.

    Args:
        occ: the map used for line of sight, ``(H, W)`` bool.
        nodes: ``(P, 2)`` int nodes, -1 padded.
        n_nodes: ``()`` the number of valid nodes.
        clearance: ``()`` distance a shortcut keeps from every obstacle square.
        clear_cap: static bound above ``clearance`` (:func:`segment_free`), or ``None``.
        cost: ``(H, W)`` float32 cell costs, or ``None`` (line of sight only).
        node_costs: ``(P,)`` the path's integrated cost from its start to each node (for
            the nodes of a grid path, its :func:`move_costs` at their cells).
        tolerance: ``()`` the cost a shortcut may add, as a fraction of what it replaces.

    Returns:
        A :class:`PrunedPath` of capacity ``P``.
    """
    nodes = jnp.asarray(nodes, jnp.int32)
    n = jnp.asarray(n_nodes, jnp.int32)
    p = nodes.shape[0]
    pts = nodes.astype(jnp.float32)
    if cost is not None:
        factor = jnp.float32(1.0) + jnp.asarray(tolerance, jnp.float32)

    def body(i, carry):
        keep, last = carry
        interior = (i > 0) & (i < n - 1)
        j = jnp.minimum(i + 1, p - 1)
        sees = segment_free(occ, pts[last], pts[j], clearance, clear_cap)
        if cost is not None:
            budget = rounded(factor * (node_costs[j] - node_costs[last]))
            sees = sees & (segment_cost(cost, pts[last], pts[j]) <= budget)
        drop = interior & sees
        keep = keep.at[i].set((i < n) & ~drop)
        last = jnp.where(interior & ~drop, i, last)
        return keep, last

    def cond(c):
        return c[0] < n

    def step(c):
        i, keep, last = c
        return (i + 1, *body(i, (keep, last)))

    _, keep, _ = lax.while_loop(cond, step, (jnp.int32(0), jnp.zeros((p,), bool), jnp.int32(0)))
    out, cnt = _compact(nodes, keep)
    return PrunedPath(out, cnt)


@functools.partial(jax.jit, static_argnames=("clear_cap",))
def prune_path(
    occ: Bool[Array, "H W"],
    path: Int[Array, "P 2"],
    path_len: Int[Array, ""],
    clearance: Float[ArrayLike, ""] | float = 0.0,
    clear_cap: float | None = None,
    *,
    cost: Float[Array, "H W"] | None = None,
    tolerance: Float[ArrayLike, ""] | float = 0.0,
) -> PrunedPath:
    """Redundant-node removal: :func:`remove_collinear`, then :func:`shortcut`.

    On a cost map (``cost``) a shortcut is taken only where it costs at most
    ``1 + tolerance`` times the part of the grid path it replaces (integrated costs,
    :func:`segment_cost`); the pruned path then costs at most ``1 + tolerance`` times the
    grid path's integrated cost (:func:`move_costs`).

    Args:
      occ: ``bool[H, W]`` map used for line of sight (the preprocessed search map).
      path: ``(P, 2)`` int32 grid path, ``-1`` padded (e.g. ``AStarResult.path``).
      path_len: number of valid rows.
      clearance: shortcuts keep at least this distance from every obstacle square (may be
        traced). Edges of the original path are kept whatever their clearance.
      clear_cap: static bound above ``clearance``: line of sight is then tested near each
        segment only (:func:`segment_free`), or ``None``.
      cost: ``(H, W)`` float32 cell costs (``inf`` lethal, which ``occ`` must hold as
        obstacles), or ``None`` for a binary map.
      tolerance: ``()`` the cost a shortcut may add, as a fraction of what it replaces.

    Returns:
      :class:`PrunedPath` with the same capacity ``P``.

    Example:
      >>> import jax.numpy as jnp
      >>> occ = jnp.zeros((4, 4), bool).at[1, 1].set(True)
      >>> path = jnp.array([[0, 0], [0, 1], [0, 2], [1, 3], [2, 3], [3, 3]])
      >>> r = prune_path(occ, path, jnp.int32(6))
      >>> r.nodes[: int(r.n_nodes)].tolist()
      [[0, 0], [0, 2], [3, 3]]
    """
    if cost is None:
        r = remove_collinear(path, path_len)
        return shortcut(occ, r.nodes, r.n_nodes, clearance, clear_cap)
    path = jnp.asarray(path, jnp.int32)
    n = jnp.asarray(path_len, jnp.int32)
    keep = _collinear_keep(path, n)
    nodes, cnt = _compact(path, keep)
    along, _ = _compact(move_costs(cost, path, n)[:, None], keep)
    return shortcut(
        occ, nodes, cnt, clearance, clear_cap, cost=cost, node_costs=along[:, 0], tolerance=tolerance
    )
