"""Input checks that every layer may use (it imports nothing from jaxplan, so the lowest
modules can call it): whether a value is traced."""

from __future__ import annotations

import jax
import numpy as np  # noqa: F401  (the doctest's)


def is_traced(*trees: object) -> bool:
    """Whether any leaf of ``trees`` is a JAX tracer (inside ``jit`` / ``vmap`` / ``grad``).

    The one test behind :func:`jaxplan.grid.is_traced` and every door that checks concrete
    inputs only.

    >>> seen = []
    >>> _ = jax.jit(lambda x: seen.append(is_traced(x)) or x)(1.0)
    >>> is_traced(1.0, (np.zeros(2), None)), seen
    (False, [True])
    """
    return any(isinstance(x, jax.core.Tracer) for x in jax.tree.leaves(trees))


__all__ = ["is_traced"]
