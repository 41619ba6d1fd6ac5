"""Keyed, jittable random map generators (key first, as everywhere in jaxplan), and the
checks of their arguments that every generator of :mod:`jaxplan.maps` shares.

Shapes and counts are static (Python integers), so they are checked even under ``jit`` and
``vmap``: :func:`check_shape` (two integers >= 1, room for what the generator places),
:func:`check_count` (an integer in a range). A density may be traced (``vmap`` over it);
:func:`check_density` checks a concrete one (in [0, 1], not NaN) and leaves a traced one to
the caller's transformation. Each raises a ``ValueError`` naming the argument.
"""

from __future__ import annotations

import functools
import operator

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Float, Int

from jaxplan._checks import is_traced


def check_shape(
    shape: tuple[int, int], name: str = "shape", *, min_side: int = 1, min_cells: int = 1, need: str = ""
) -> tuple[int, int]:
    """A map's ``(H, W)`` as Python integers, refused with a ``ValueError`` unless both are
    integers of at least ``min_side`` and the map has at least ``min_cells`` cells.

    Args:
        shape: the shape given.
        name: the argument's name, for the message.
        min_side: the least side.
        min_cells: the least number of cells (e.g. 2 for a start and a distinct goal).
        need: what the cells are needed for, for the message.

    Returns:
        ``(H, W)``.

    >>> check_shape((4, 6))
    (4, 6)
    >>> check_shape((1, 1), min_cells=2, need="a start and a distinct goal")
    Traceback (most recent call last):
    ...
    ValueError: shape (1, 1) has 1 cell; a start and a distinct goal need at least 2
    """
    try:
        h, w = (operator.index(v) for v in shape)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be two integers (H, W), got {shape!r}") from None
    if h < min_side or w < min_side:
        raise ValueError(f"{name} must be at least {min_side} x {min_side}, got {(h, w)}")
    if h * w < min_cells:
        cells = f"{h * w} cell" + ("s" if h * w != 1 else "")
        raise ValueError(f"{name} {(h, w)} has {cells}; {need or 'this generator'} need at least {min_cells}")
    return h, w


def check_count(value: int, name: str, low: int = 0, high: int | None = None) -> int:
    """A static count or size as a Python integer in ``[low, high]`` (``ValueError`` naming it).

    Args:
        value: the value given.
        name: the argument's name, for the message.
        low: the least value.
        high: the largest value, or ``None``.

    Returns:
        ``value`` as an ``int``.

    >>> check_count(3, "n")
    3
    """
    try:
        v = operator.index(value)
    except TypeError:
        raise ValueError(f"{name} must be an integer, got {value!r}") from None
    if v < low or (high is not None and v > high):
        span = f">= {low}" if high is None else f"in [{low}, {high}]"
        raise ValueError(f"{name} must be {span}, got {v}")
    return v


def check_density(density: Float[ArrayLike, "..."] | float, name: str = "density") -> None:
    """A concrete obstacle probability (or an array of them) must lie in [0, 1] (not NaN); a
    traced one is not checked (``vmap`` over densities).

    Args:
        density: the value(s).
        name: the argument's name, for the message.

    Raises:
        ValueError: a value outside [0, 1] or NaN, naming the argument.

    >>> check_density(1.5)
    Traceback (most recent call last):
    ...
    ValueError: density must be in [0, 1] (an obstacle probability per cell), got 1.5
    """
    if is_traced(density):
        return
    d = np.asarray(density, np.float64)
    if not np.all((d >= 0.0) & (d <= 1.0)):  # False for NaN too
        flat = d.ravel()
        bad = float(flat[~((flat >= 0.0) & (flat <= 1.0))][0])
        raise ValueError(f"{name} must be in [0, 1] (an obstacle probability per cell), got {bad!r}")


def random_map(key: Array, shape: tuple[int, int], density: Float[Array, ""] | float) -> Bool[Array, "H W"]:
    """Uniform random obstacles: each cell is an obstacle with probability ``density``.

    Args:
        key: a JAX PRNG key.
        shape: ``(H, W)``, static.
        density: probability of an obstacle per cell, ``()``; may be traced (vmap over it).

    Returns:
        The map, ``(H, W)`` bool, ``True`` = obstacle.

    Raises:
        ValueError: a shape that is not two integers >= 1, or a concrete density outside
            [0, 1] (:func:`check_shape`, :func:`check_density`).

    >>> import jax
    >>> occ = random_map(jax.random.key(0), (8, 8), 0.25)
    >>> occ.shape, occ.dtype
    ((8, 8), dtype('bool'))
    """
    shape = check_shape(shape)
    check_density(density)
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

    Raises:
        ValueError: ``n`` is not in ``[0, H * W]``.
    """
    h, w = occ.shape
    n = check_count(n, "n", 0, h * w)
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

    Raises:
        ValueError: a shape of fewer than 2 cells, or a concrete density outside [0, 1].
    """
    shape = check_shape(shape, min_cells=2, need="a start and a distinct goal")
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

    Raises:
        ValueError: ``n < 0``, a shape of fewer than 2 cells (a start and a distinct goal),
            or a density outside [0, 1], naming the argument.

    >>> import jax  # doctest: +SLOW
    >>> occ, start, goal = random_problems(jax.random.key(0), 4, (16, 16), 0.2)
    >>> occ.shape, start.shape, goal.shape
    ((4, 16, 16), (4, 2), (4, 2))
    """
    n = check_count(n, "n")
    shape = check_shape(shape, min_cells=2, need="a start and a distinct goal")
    check_density(density)
    return _random_problems(key, n, shape, jnp.asarray(density, jnp.float32))


@functools.partial(jax.jit, static_argnums=(1, 2))
def _random_problems(key, n, shape, density):
    """One compiled program per ``(n, shape)`` (op by op, each operation would compile)."""
    keys = jax.random.split(key, n)
    dens = jnp.broadcast_to(density, (n,))
    return jax.vmap(lambda k, d: random_problem(k, shape, d))(keys, dens)


__all__ = [
    "check_count",
    "check_density",
    "check_shape",
    "random_free_cells",
    "random_map",
    "random_problem",
    "random_problems",
]
