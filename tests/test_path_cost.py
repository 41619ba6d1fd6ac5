"""The reported ``cost`` of every search mode is the returned path's length from its move
counts, ``n_straight + n_diag * float32(sqrt 2)`` computed in float64 and rounded once to
float32 (not the float32 running sum of the search); ``inf`` without a path."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from draws import random_problems

import jaxplan
from jaxplan import Status, grid
from jaxplan.search import band_astar, bellman_ford, plan_batch, search_refill
from jaxplan.search._common import MAX_MOVES, SQRT2_NUMERATOR, count_cost, path_cost, path_cost64

S64 = float(np.float32(math.sqrt(2.0)))  # the diagonal move cost, as float64


def counts(path, n):
    """``(n_straight, n_diag)`` of one path, counted in plain Python."""
    cells = [tuple(c) for c in np.asarray(path)[: int(n)].tolist()]
    diag = sum(1 for a, b in zip(cells[:-1], cells[1:]) if a[0] != b[0] and a[1] != b[1])
    return len(cells) - 1 - diag, diag


def expected(path, n) -> np.float32:
    n_s, n_d = counts(path, n)
    return np.float32(n_s + n_d * S64)  # exact in float64, one rounding


def running_sum(path, n) -> np.float32:
    """What a search's float32 ``g`` holds at the goal: the move costs added one by one."""
    g = np.float32(0.0)
    cells = np.asarray(path)[: int(n)]
    for a, b in zip(cells[:-1], cells[1:]):
        g = np.float32(g + (grid.SQRT2 if (a != b).all() else np.float32(1.0)))
    return g


def test_count_cost_rounds_once():
    assert SQRT2_NUMERATOR / 2**23 == float(grid.SQRT2)  # bit for bit
    rng = np.random.default_rng(0)
    n_s = np.concatenate(
        [rng.integers(0, MAX_MOVES + 1, 20000), rng.integers(0, 3000, 20000), [MAX_MOVES, 0]]
    )
    n_d = np.concatenate(
        [rng.integers(0, MAX_MOVES + 1, 20000), rng.integers(0, 3000, 20000), [MAX_MOVES, 1]]
    )
    want = (n_s + n_d * S64).astype(np.float32)
    got = np.asarray(jax.jit(count_cost)(jnp.asarray(n_s, jnp.int32), jnp.asarray(n_d, jnp.int32)))
    np.testing.assert_array_equal(got, want)
    # the example: 1440 straight + 239 diagonal moves (exact length 1777.99704)
    assert float(count_cost(jnp.int32(1440), jnp.int32(239))) == float(np.float32(1440 + 239 * S64))
    naive = n_s.astype(np.float32) + n_d.astype(np.float32) * grid.SQRT2  # two roundings or more
    assert (naive != want).any()


def test_path_cost_edges():
    p = jnp.array([[[2, 2], [-1, -1], [-1, -1]], [[0, 0], [1, 1], [1, 2]], [[-1, -1]] * 3])
    out = np.asarray(path_cost(p, jnp.array([1, 3, 0])))
    assert out[0] == 0.0 and out[1] == np.float32(1 + S64) and math.isinf(out[2])
    assert path_cost64(np.asarray(p), np.array([1, 3, 0])).tolist() == [0.0, 1 + math.sqrt(2.0), math.inf]


@pytest.fixture(scope="module")
def problems():
    return random_problems(3, 24, (40, 56), 0.2)


def check(res, what):
    """Every found path's cost is ``expected``; unfound ones are inf. Returns the number of
    paths whose float32 running sum differs from it (the old reports)."""
    differ = 0
    found = np.asarray(res.found)
    assert found.sum() >= 10, what
    for i in range(len(found)):
        if not found[i]:
            assert math.isinf(float(res.cost[i])), (what, i)
            continue
        assert int(res.status[i]) == Status.OK, (what, i)
        want = expected(res.path[i], res.path_len[i])
        assert np.float32(res.cost[i]) == want, (what, i, float(res.cost[i]), float(want))
        differ += int(running_sum(res.path[i], res.path_len[i]) != want)
    return differ


@pytest.mark.slow
def test_every_mode_reports_the_path_length(problems):
    occ, s, g = problems
    w = np.full(len(s), 0.5, np.float32)
    one = jax.jit(jax.vmap(lambda o, a, b, ww: jaxplan.astar(o, a, b, w=ww, heuristic="octile")))
    res = jax.tree.map(np.asarray, one(occ, s, g, w))
    # the test can fail: on these maps the running sum differs from the once-rounded length
    assert check(res, "astar") > 0
    check(jax.tree.map(np.asarray, search_refill(occ, s, g, w, lanes=8, heuristic="octile")), "refill")
    band = jax.jit(jax.vmap(lambda o, a, b: band_astar(o, a, b, 0.5, 2.0, heuristic="octile")))
    check(jax.tree.map(np.asarray, band(occ, s, g)), "band")
    bf = jax.jit(jax.vmap(lambda o, a, b: bellman_ford(o, a, b)))
    check(jax.tree.map(np.asarray, bf(occ, s, g)), "bf")
    for kw in (dict(mode="exact"), dict(mode="exact", refill=True), dict(mode="band"), dict(mode="bf")):
        check(plan_batch(occ, s, g, heuristic="octile", chunk=8, **kw), kw)


def test_single_astar_and_overflow():
    occ = np.zeros((30, 60), bool)
    res = jaxplan.astar(occ, (0, 0), (29, 59), heuristic="octile")  # 29 diagonal + 30 straight
    assert counts(res.path, res.path_len) == (30, 29)
    assert np.float32(res.cost) == np.float32(30 + 29 * S64)
    # a path longer than the buffer: the buffer holds part of it, cost is the search's g
    short = jaxplan.astar(occ, (0, 0), (29, 59), heuristic="octile", max_path=10)
    assert int(short.status) == Status.PATH_OVERFLOW
    assert abs(float(short.cost) - float(res.cost)) <= 60 * 2.0**-24 * float(res.cost)
    walled = np.zeros((5, 5), bool)
    walled[1:4, 1:4] = True
    walled[2, 2] = False  # a free cell inside a ring of obstacles
    none = jaxplan.astar(walled, (0, 0), (2, 2))
    assert int(none.status) == Status.NO_PATH and math.isinf(float(none.cost))
