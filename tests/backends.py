"""The search backends the tests run on: ``jax`` always, ``native`` when its library is built
(skipped with the reason otherwise; ``make test`` builds it first)."""

from __future__ import annotations

import functools

import jax
import numpy as np
import pytest

import jaxplan
from jaxplan.native import availability

NATIVE_OK, NATIVE_WHY = availability()
#: skip mark for tests of the native kernel
needs_native = pytest.mark.skipif(not NATIVE_OK, reason=f"native kernels not built: {NATIVE_WHY}")
#: ``@pytest.mark.parametrize("backend", BACKENDS)``
BACKENDS = ("jax", pytest.param("native", marks=needs_native))


@functools.cache
def batched_astar(
    heuristic="euclidean", diagonal="no_corner_cutting", max_path=None, max_expansions=None, backend="jax"
):
    """``jit(vmap(jaxplan.astar))`` over (occ, start, goal, w), cached per static configuration,
    returning NumPy arrays."""

    def one(o, s, g, w):
        return jaxplan.astar(
            o,
            s,
            g,
            w=w,
            heuristic=heuristic,
            diagonal=diagonal,
            max_path=max_path,
            max_expansions=max_expansions,
            backend=backend,
        )

    run = jax.jit(jax.vmap(one))

    # NumPy results: the tests index them per lane, which on JAX arrays would compile a
    # slicing program per distinct index shape
    def numpy_run(*args):
        return jax.tree.map(np.asarray, run(*args))

    numpy_run.jitted = run  # the compiled function itself (its cache, its lowering)
    return numpy_run
