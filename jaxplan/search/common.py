"""What the search engines share: the cost of a returned path, computed once.

Every engine that returns a path (:func:`jaxplan.search.astar.search_core` and
:func:`~jaxplan.search.astar.astar`, :func:`jaxplan.search.refill.search_refill`,
:func:`jaxplan.search.wavefront.band_astar`, :func:`jaxplan.search.wavefront.bellman_ford`,
and through them :func:`jaxplan.search.batched.plan_batch`) reports as ``cost`` the length of
that path from its move counts, :func:`path_cost`: ``n_straight + n_diag * float32(sqrt 2)``
rounded to float32 *once*. The float32 ``g`` a search accumulates move by move rounds at
every addition (1777.9921 for a path of 1440 straight and 239 diagonal moves, whose length
is 1777.99704); the keys that order the search stay those float32 sums.

JAX adaptation. There is no float64 under JAX's default 32-bit mode, so the exact value is
formed in int32 limbs: with ``float32(sqrt 2) = 11863283 / 2**23`` exactly, the length times
``2**23`` is the integer ``M = n_straight * 2**23 + n_diag * 11863283``. Both counts are
split into 12-bit halves, so every partial product stays below ``2**24`` and every limb sum
below ``2**31``; ``M = hi * 2**24 + lo`` with ``hi, lo < 2**24`` (both exact in float32),
so the single float32 addition ``hi * 2**24 + lo`` is the one rounding, and the scale by
``2**-23`` is exact. Valid for up to :data:`MAX_MOVES` moves of each kind (a static check
on the path buffer).

:func:`path_cost64` is the float64 length with the exact ``sqrt(2)`` (NumPy), for comparing
with published optima printed to 8 decimals (MovingAI ``.scen`` files).
"""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, Int

#: ``float32(sqrt 2) == SQRT2_NUMERATOR / 2**23`` exactly (24 significant bits).
SQRT2_NUMERATOR = 11863283
#: Most moves of one kind that :func:`count_cost` rounds exactly (its int32 limbs' range).
MAX_MOVES = 1 << 22

_LO12 = (1 << 12) - 1


def move_counts(
    path: Int[Array, "... P 2"], path_len: Int[Array, "..."]
) -> tuple[Int[Array, "..."], Int[Array, "..."]]:
    """``(n_straight, n_diag)``, int32 ``(...)``: the moves of ``-1``-padded ``(row, col)``
    paths whose first ``path_len`` cells are valid.

    >>> n_s, n_d = move_counts(jnp.array([[0, 0], [1, 1], [1, 2], [-1, -1]]), 3)
    >>> int(n_s), int(n_d)
    (1, 1)
    """
    path = jnp.asarray(path, jnp.int32)
    n = jnp.asarray(path_len, jnp.int32)
    step = jnp.abs(jnp.diff(path, axis=-2)) > 0  # (..., P-1, 2): row / column changes
    live = jnp.arange(path.shape[-2] - 1) < (n[..., None] - 1)
    diag = step[..., 0] & step[..., 1] & live
    straight = (step[..., 0] ^ step[..., 1]) & live
    return jnp.sum(straight, axis=-1, dtype=jnp.int32), jnp.sum(diag, axis=-1, dtype=jnp.int32)


def count_cost(n_straight: Int[Array, "..."], n_diag: Int[Array, "..."]) -> Float[Array, "..."]:
    """float32 ``n_straight + n_diag * float32(sqrt 2)``, rounded once (see the module
    docstring); counts up to :data:`MAX_MOVES`.

    >>> float(count_cost(jnp.int32(1440), jnp.int32(239)))
    1777.9970703125
    """
    ns = jnp.asarray(n_straight, jnp.int32)
    nd = jnp.asarray(n_diag, jnp.int32)
    c1, c0 = SQRT2_NUMERATOR >> 12, SQRT2_NUMERATOR & _LO12
    d1, d0 = nd >> 12, nd & _LO12
    s1, s0 = ns >> 12, ns & _LO12
    # M = ns * 2**23 + nd * (c1 * 2**12 + c0) in base-2**12 limbs l2, l1, l0
    l0 = d0 * c0
    l1 = d1 * c0 + d0 * c1 + s0 * (1 << 11) + (l0 >> 12)
    l2 = d1 * c1 + s1 * (1 << 11) + (l1 >> 12)  # < 2**24 for counts < 2**22
    lo = (l1 & _LO12) * (1 << 12) + (l0 & _LO12)  # < 2**24
    total = l2.astype(jnp.float32) * jnp.float32(2.0**24) + lo.astype(jnp.float32)  # the one rounding
    return total * jnp.float32(2.0**-23)


def path_cost(path: Int[Array, "... P 2"], path_len: Int[Array, "..."]) -> Float[Array, "..."]:
    """float32 length of ``-1``-padded paths from their move counts (:func:`count_cost`):
    0 for a single cell, ``inf`` where ``path_len == 0`` (no path).

    >>> float(path_cost(jnp.array([[0, 0], [1, 1], [1, 2], [-1, -1]]), 3))
    2.4142136573791504
    """
    if path.shape[-2] - 1 > MAX_MOVES:
        raise ValueError(f"path buffers of more than {MAX_MOVES + 1} cells are not supported")
    n_s, n_d = move_counts(path, path_len)
    return jnp.where(jnp.asarray(path_len) > 0, count_cost(n_s, n_d), jnp.float32(jnp.inf))


def path_cost64(path, path_len) -> np.ndarray:
    """Exact float64 length of grid paths (straight moves 1, diagonal moves ``sqrt(2)``),
    as NumPy ``(...)``: ``inf`` where ``path_len == 0``.

    ``path`` is ``(..., P, 2)`` ``(row, col)`` padded with -1. This is what to compare with a
    ``.scen`` optimal length printed to 8 decimals (float32 carries about 7 digits).

    >>> path_cost64(np.array([[0, 0], [1, 1], [1, 2], [-1, -1]]), 3).round(6).item()
    2.414214
    """
    n_s, n_d = (np.asarray(c, np.float64) for c in move_counts(np.asarray(path), np.asarray(path_len)))
    return np.where(np.asarray(path_len) > 0, n_s + math.sqrt(2.0) * n_d, np.inf)


__all__ = ["MAX_MOVES", "SQRT2_NUMERATOR", "count_cost", "move_counts", "path_cost", "path_cost64"]
