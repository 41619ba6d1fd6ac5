"""Keyed, jittable random map generators (key first, as everywhere in jaxplan)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jaxtyping import Array, Bool, Float, Int


def random_map(key: Array, shape: tuple[int, int], density: Float[Array, ""] | float) -> Bool[Array, "H W"]:
    """Uniform random obstacles: each cell is an obstacle with probability ``density``.

    ``shape`` is static, ``density`` may be traced (vmap over it).

    >>> import jax
    >>> occ = random_map(jax.random.key(0), (8, 8), 0.25)
    >>> occ.shape, occ.dtype
    ((8, 8), dtype('bool'))
    """
    return jax.random.uniform(key, shape) < density


def random_free_cells(key: Array, occ: Bool[Array, "H W"], n: int) -> Int[Array, "n 2"]:
    """``n`` distinct free cells drawn uniformly (Gumbel top-k over free cells), ``(row, col)``.

    If the map has fewer than ``n`` free cells, obstacle cells fill the remainder (callers
    check ``occ`` at the returned cells or use status codes).
    """
    h, w = occ.shape
    scores = jax.random.uniform(key, (h * w,)) - 2.0 * occ.reshape(-1)
    idx = jax.lax.top_k(scores, n)[1]
    return jnp.stack([idx // w, idx % w], axis=-1).astype(jnp.int32)


def random_problem(key: Array, shape: tuple[int, int], density):
    """A random map with a free start and a free goal (distinct when possible).

    Returns ``(occ, start, goal)``; the goal may be unreachable (search reports NO_PATH).
    """
    k_map, k_cells = jax.random.split(key)
    occ = random_map(k_map, shape, density)
    cells = random_free_cells(k_cells, occ, 2)
    return occ, cells[0], cells[1]


def random_problems(key: Array, n: int, shape: tuple[int, int], density):
    """``n`` random problems, batched: ``occ (n, H, W)``, ``start (n, 2)``, ``goal (n, 2)``."""
    keys = jax.random.split(key, n)
    dens = jnp.broadcast_to(jnp.asarray(density, jnp.float32), (n,))
    return jax.vmap(lambda k, d: random_problem(k, shape, d))(keys, dens)


__all__ = ["random_free_cells", "random_map", "random_problem", "random_problems"]
