"""Keyed, jittable random map generators (key first, as everywhere in jaxplan)."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
from jaxtyping import Array, Bool, Float, Int


def random_map(key: Array, shape: tuple[int, int], density: Float[Array, ""] | float) -> Bool[Array, "H W"]:
    """Uniform random obstacles: each cell is an obstacle with probability ``density``.

    Args:
        key: a JAX PRNG key.
        shape: ``(H, W)``, static.
        density: probability of an obstacle per cell, ``()``; may be traced (vmap over it).

    Returns:
        The map, ``(H, W)`` bool, ``True`` = obstacle.

    >>> import jax
    >>> occ = random_map(jax.random.key(0), (8, 8), 0.25)
    >>> occ.shape, occ.dtype
    ((8, 8), dtype('bool'))
    """
    # drawn as a vector (the same bits, in row-major order): XLA's CPU compiler takes several
    # times longer on some 2-D and 3-D shapes of random bits than on a vector
    return jax.random.uniform(key, (shape[0] * shape[1],)).reshape(shape) < density


def random_free_cells(key: Array, occ: Bool[Array, "H W"], n: int) -> Int[Array, "n 2"]:
    """``n`` distinct free cells drawn uniformly (top-k of random scores over free cells).

    Args:
        key: a JAX PRNG key.
        occ: the map, ``(H, W)`` bool, ``True`` = obstacle.
        n: how many cells, static.

    Returns:
        ``(n, 2)`` int32 ``(row, col)`` cells. If the map has fewer than ``n`` free cells,
        obstacle cells fill the remainder (callers check ``occ`` at the returned cells or
        read the planners' status codes).
    """
    h, w = occ.shape
    scores = jax.random.uniform(key, (h * w,)) - 2.0 * occ.reshape(-1)
    idx = jax.lax.top_k(scores, n)[1]
    return jnp.stack([idx // w, idx % w], axis=-1).astype(jnp.int32)


def random_problem(
    key: Array, shape: tuple[int, int], density: Float[Array, ""] | float
) -> tuple[Bool[Array, "H W"], Int[Array, "2"], Int[Array, "2"]]:
    """A random map with a free start and a free goal (distinct when possible).

    Args:
        key: a JAX PRNG key.
        shape: ``(H, W)``, static.
        density: obstacle probability per cell, ``()``; may be traced.

    Returns:
        ``(occ, start, goal)``: the map ``(H, W)`` bool and two ``(2,)`` int32 cells. The goal
        may be unreachable (a search reports ``NO_PATH``).
    """
    k_map, k_cells = jax.random.split(key)
    occ = random_map(k_map, shape, density)
    cells = random_free_cells(k_cells, occ, 2)
    return occ, cells[0], cells[1]


def random_problems(
    key: Array, n: int, shape: tuple[int, int], density: Float[Array, ""] | float
) -> tuple[Bool[Array, "n H W"], Int[Array, "n 2"], Int[Array, "n 2"]]:
    """``n`` random problems, batched (one key per problem, split from ``key``).

    Args:
        key: a JAX PRNG key.
        n: number of problems, static.
        shape: ``(H, W)`` of every map, static.
        density: obstacle probability per cell, ``()`` (the same for every map).

    Returns:
        ``(occ, start, goal)``: ``(n, H, W)`` bool maps and ``(n, 2)`` int32 starts and goals.

    >>> import jax
    >>> occ, start, goal = random_problems(jax.random.key(0), 4, (16, 16), 0.2)
    >>> occ.shape, start.shape, goal.shape
    ((4, 16, 16), (4, 2), (4, 2))
    """
    return _random_problems(key, int(n), (int(shape[0]), int(shape[1])), jnp.asarray(density, jnp.float32))


@functools.partial(jax.jit, static_argnums=(1, 2))
def _random_problems(key, n, shape, density):
    """One compiled program per ``(n, shape)`` (op by op, each operation would compile)."""
    keys = jax.random.split(key, n)
    dens = jnp.broadcast_to(density, (n,))
    return jax.vmap(lambda k, d: random_problem(k, shape, d))(keys, dens)


__all__ = ["random_free_cells", "random_map", "random_problem", "random_problems"]
