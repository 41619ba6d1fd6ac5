"""The generators of jaxplan.maps refuse what they cannot draw, before any JAX work and with
the argument named (one set of checks in jaxplan.maps): a map too small for what
it must hold, sizes and counts below their least value, a density outside [0, 1]."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxplan.maps import _generators as gen
from jaxplan.maps import _structured as structured

KEY = jax.random.key(0)


@pytest.mark.parametrize("shape", [(1, 1), (0, 8), (-3, 8), (2.5, 4), (4,)])
def test_random_problems_needs_room_for_a_start_and_a_distinct_goal(shape):
    match = "a start and a distinct goal" if shape == (1, 1) else "shape"
    with pytest.raises(ValueError, match=match):
        gen.random_problems(KEY, 4, shape, 0.2)
    with pytest.raises(ValueError, match=match):
        gen.random_problem(KEY, shape, 0.2)
    with pytest.raises(ValueError, match=match):
        structured.problem(KEY, shape, "clutter")


def test_the_smallest_problem_is_drawn():
    occ, s, g = gen.random_problems(KEY, 3, (1, 2), 0.0)
    assert occ.shape == (3, 1, 2) and bool(jnp.all(jnp.any(s != g, axis=1)))


@pytest.mark.parametrize("density", [1.5, -0.1, float("nan"), np.array([0.2, 1.01])])
def test_a_density_outside_0_1_is_refused_by_every_generator_that_takes_one(density):
    calls = [
        lambda: gen.random_problems(KEY, 2, (6, 6), density),
        lambda: gen.random_map(KEY, (6, 6), density),
        lambda: gen.random_problem(KEY, (6, 6), density),
        lambda: structured.clutter(KEY, (6, 6), density),
        lambda: structured.mixture(KEY, (20, 20), "traps", density),
        lambda: structured.problem(KEY, (20, 20), "mixture", {"density": density}),
    ]
    for call in calls:
        with pytest.raises(ValueError, match=r"density must be in \[0, 1\]"):
            call()


def test_a_traced_density_is_left_to_the_caller_and_the_ends_of_the_range_are_kept():
    maps = jax.vmap(lambda k, d: gen.random_map(k, (5, 7), d))(
        jax.random.split(KEY, 2), jnp.array([0.0, 1.0])
    )
    assert not bool(maps[0].any()) and bool(maps[1].all())
    occ, _, _ = gen.random_problems(KEY, 2, (6, 6), 1.0)
    assert bool(occ.all())


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: gen.random_problems(KEY, -1, (6, 6), 0.2), "n must be >= 0, got -1"),
        (lambda: gen.random_free_cells(KEY, np.zeros((2, 2), bool), 5), r"n must be in \[0, 4\], got 5"),
        (lambda: gen.random_map(KEY, (0, 4), 0.1), r"shape must be at least 1 x 1, got \(0, 4\)"),
        (lambda: structured.traps(KEY, (20, 20), n=-1), "n must be >= 0, got -1"),
        (lambda: structured.traps(KEY, (20, 20), 3, 0, 0), "min_size must be >= 1, got 0"),
        (lambda: structured.traps(KEY, (20, 20), 3, 8, 4), "max_size must be >= 8, got 4"),
        (lambda: structured.traps(KEY, (20, 20), kinds=("U", "Z")), "kinds must be some of"),
        (lambda: structured.traps(KEY, (0, 20)), r"shape must be at least 1 x 1"),
        (lambda: structured.rectangles(KEY, (20, 20), 3, 6, 2), "max_side must be >= 6, got 2"),
        (lambda: structured.rectangles(KEY, (20, -1)), "shape must be at least 1 x 1"),
        (lambda: structured.rooms(KEY, (20, 20), 0), "room must be >= 3, got 0"),
        (lambda: structured.rooms(KEY, (20, 20), 5, 0), "door must be >= 1, got 0"),
        (lambda: structured.maze(KEY, (2, 2)), r"shape must be at least 3 x 3, got \(2, 2\)"),
        (lambda: structured.passages(KEY, (12, 12), -1), "n must be >= 0, got -1"),
        (lambda: structured.passages(KEY, (12, 12), 2, 0), "gap must be >= 1, got 0"),
        (lambda: structured.problem(KEY, (10, 10), "clutter", n_moving=-1), "n_moving must be >= 0, got -1"),
        (
            lambda: structured.moving(KEY, np.zeros((10, 10), bool), np.array([0, 0]), 2, 5, 2),
            "max_len must be >= 5, got 2",
        ),
        (
            lambda: structured.moving(KEY, np.zeros((10, 10), bool), np.array([0, 0]), speed=(0.8, 0.2)),
            "speed must be a range",
        ),
    ],
)
def test_sizes_and_counts_below_their_least_value_are_refused_by_name(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_the_checks_hold_under_jit_and_vmap():
    """Shapes and counts are static: the check runs while tracing, so a jitted or vmapped
    generator refuses them with the same message."""
    with pytest.raises(ValueError, match=r"shape must be at least 3 x 3"):
        jax.jit(lambda k: structured.maze(k, (2, 9)))(KEY)
    with pytest.raises(ValueError, match="n must be >= 0"):
        jax.vmap(lambda k: structured.traps(k, (20, 20), n=-2))(jax.random.split(KEY, 3))
