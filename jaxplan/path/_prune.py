"""Redundant-node removal: collinear nodes, then greedy line-of-sight shortcuts."""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import lax
from jaxtyping import Array, ArrayLike, Bool, Float, Int

from jaxplan.path._clearance import segment_free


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
    n = jnp.asarray(path_len, jnp.int32)
    p = path.shape[0]
    i = jnp.arange(p)
    prev = path[jnp.clip(i - 1, 0, p - 1)]
    nxt = path[jnp.clip(i + 1, 0, p - 1)]
    straight = jnp.all((path - prev) == (nxt - path), axis=-1)
    interior = (i > 0) & (i < n - 1)
    keep = (i < n) & ~(interior & straight)
    out, cnt = _compact(path, keep)
    return PrunedPath(out, cnt)


def shortcut(
    occ: Bool[Array, "H W"],
    nodes: Int[Array, "P 2"],
    n_nodes: Int[Array, ""],
    clearance: Float[ArrayLike, ""] | float = 0.0,
    clear_cap: float | None = None,
) -> PrunedPath:
    """Greedy line-of-sight shortcutting: drop node ``i`` when the last kept node sees ``i + 1``.

    Endpoints are always kept; one pass over the ``n_nodes`` valid nodes (a
    ``lax.while_loop``, each iteration one :func:`segment_free` test; under ``vmap`` the
    batch runs until its longest path is done, not for the whole capacity ``P``).

    Args:
        occ: the map used for line of sight, ``(H, W)`` bool.
        nodes: ``(P, 2)`` int nodes, -1 padded.
        n_nodes: ``()`` the number of valid nodes.
        clearance: ``()`` distance a shortcut keeps from every obstacle square.
        clear_cap: static bound above ``clearance`` (:func:`segment_free`), or ``None``.

    Returns:
        A :class:`PrunedPath` of capacity ``P``.
    """
    nodes = jnp.asarray(nodes, jnp.int32)
    n = jnp.asarray(n_nodes, jnp.int32)
    p = nodes.shape[0]
    pts = nodes.astype(jnp.float32)

    def body(i, carry):
        keep, last = carry
        interior = (i > 0) & (i < n - 1)
        sees = segment_free(occ, pts[last], pts[jnp.minimum(i + 1, p - 1)], clearance, clear_cap)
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
) -> PrunedPath:
    """Redundant-node removal: :func:`remove_collinear`, then :func:`shortcut`.

    Args:
      occ: ``bool[H, W]`` map used for line of sight (the preprocessed search map).
      path: ``(P, 2)`` int32 grid path, ``-1`` padded (e.g. ``AStarResult.path``).
      path_len: number of valid rows.
      clearance: shortcuts keep at least this distance from every obstacle square (may be
        traced). Edges of the original path are kept whatever their clearance.
      clear_cap: static bound above ``clearance``: line of sight is then tested near each
        segment only (:func:`segment_free`), or ``None``.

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
    r = remove_collinear(path, path_len)
    return shortcut(occ, r.nodes, r.n_nodes, clearance, clear_cap)
