"""Band A* and goal-bounded Bellman-Ford against scipy Dijkstra and MovingAI optimal lengths."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from draws import random_problems
from reference import dijkstra_ref

from jaxplan.maps import _movingai as movingai
from jaxplan.search._common import path_cost64
from jaxplan.search._wavefront import band_astar, bellman_ford, eps_bound
from jaxplan.status import Status

DATA = movingai.sample_dir()  # arena.map ships inside the package


def _problems(seed, n=24, shape=(16, 16), density=0.3):
    return random_problems(seed, n, shape, density)


def _opt(occ, s, g, diagonal="no_corner_cutting"):
    d = dijkstra_ref(occ, s, diagonal)
    return float(d[int(g[0]), int(g[1])])


def _path_ok(occ, path, n, s, g):
    p = np.asarray(path)[:n]
    if n == 0:
        return True
    steps = np.abs(np.diff(p, axis=0))
    return (
        tuple(p[0]) == tuple(s)
        and tuple(p[-1]) == tuple(g)
        and np.all(steps.max(axis=1) == 1)
        and not np.any(occ[p[:, 0], p[:, 1]])
    )


@pytest.mark.parametrize("heuristic", ["euclidean", "octile"])
@pytest.mark.slow
def test_band_astar_optimal_for_w_at_least_half(heuristic):
    occ, s, g = _problems(1)
    n = len(s)
    rng = np.random.default_rng(0)
    w = jnp.asarray(rng.choice([0.5, 0.6, 0.8, 1.0], n), jnp.float32)
    delta = jnp.asarray(rng.choice([0.0, 0.5, 1.0, 3.0], n), jnp.float32)
    f = jax.jit(jax.vmap(lambda o, a, b, ww, d: band_astar(o, a, b, ww, d, heuristic=heuristic)))
    r = f(occ, s, g, w, delta)
    for i in range(n):
        opt = _opt(occ[i], s[i], g[i])
        if np.isinf(opt):
            assert int(r.status[i]) == Status.NO_PATH and not bool(r.found[i])
            continue
        assert int(r.status[i]) == Status.OK
        assert float(r.cost[i]) == pytest.approx(opt, rel=1e-5)
        assert _path_ok(occ[i], r.path[i], int(r.path_len[i]), s[i], g[i])
        assert int(r.steps[i]) <= int(r.expanded[i]) + 1


@pytest.mark.slow
def test_band_astar_eps_bound_below_half():
    occ, s, g = _problems(2, n=32, shape=(20, 20), density=0.25)
    n = len(s)
    w = jnp.asarray(np.random.default_rng(1).choice([0.1, 0.2, 0.3, 0.45], n), jnp.float32)
    r = jax.jit(jax.vmap(lambda o, a, b, ww: band_astar(o, a, b, ww, 1.0)))(occ, s, g, w)
    for i in range(n):
        opt = _opt(occ[i], s[i], g[i])
        if np.isinf(opt):
            continue
        c = float(r.cost[i])
        assert opt * (1 - 1e-6) <= c <= float(eps_bound(float(w[i]))) * opt * (1 + 1e-5)


@pytest.mark.slow
def test_delta_zero_takes_more_steps_than_wide_band():
    occ, s, g = _problems(3, n=8, shape=(24, 24), density=0.2)
    f = jax.jit(jax.vmap(lambda o, a, b, d: band_astar(o, a, b, 0.5, d), in_axes=(0, 0, 0, None)))
    narrow, wide = f(occ, s, g, 0.0), f(occ, s, g, 4.0)
    np.testing.assert_allclose(np.asarray(narrow.cost), np.asarray(wide.cost), rtol=1e-5)
    assert int(narrow.steps.sum()) > int(wide.steps.sum())


@pytest.mark.parametrize("diagonal", ["no_corner_cutting", "allow"])
@pytest.mark.slow_ids("no_corner_cutting")
def test_bellman_ford_cost_and_field(diagonal):
    occ, s, g = _problems(4)
    fb = jax.jit(jax.vmap(lambda o, a, b: bellman_ford(o, a, b, diagonal=diagonal)))
    fu = jax.jit(jax.vmap(lambda o, a, b: bellman_ford(o, a, b, diagonal=diagonal, bounded=False)))
    rb, ru = fb(occ, s, g), fu(occ, s, g)
    for i in range(len(s)):
        field = dijkstra_ref(occ[i], g[i], diagonal)  # moves are symmetric: cost-to-go
        opt = float(field[int(s[i][0]), int(s[i][1])])
        for r in (rb, ru):
            if np.isinf(opt):
                assert int(r.status[i]) == Status.NO_PATH
            else:
                assert float(r.cost[i]) == pytest.approx(opt, rel=1e-5)
                assert _path_ok(occ[i], r.path[i], int(r.path_len[i]), s[i], g[i])
        np.testing.assert_allclose(np.asarray(ru.field[i]), field, rtol=1e-5)
        assert int(rb.steps[i]) <= int(ru.steps[i])


@pytest.mark.slow
def test_invalid_input():
    occ = jnp.zeros((6, 6), bool).at[2, 2].set(True)
    r = band_astar(occ, jnp.array([2, 2]), jnp.array([0, 0]))
    assert int(r.status) == Status.INVALID_INPUT and not bool(r.found)
    r = bellman_ford(occ, jnp.array([0, 0]), jnp.array([9, 0]))
    assert int(r.status) == Status.INVALID_INPUT


@pytest.mark.slow
def test_movingai_optimal_lengths():
    from jaxplan.maps import _movingai as movingai

    occ = movingai.read_map(f"{DATA}/arena.map")
    sc = movingai.read_scen(f"{DATA}/arena.map.scen")
    idx = np.linspace(0, len(sc.optimal) - 1, 24).round().astype(int)
    s, g = jnp.asarray(sc.start_rc[idx]), jnp.asarray(sc.goal_rc[idx])
    rb = jax.jit(jax.vmap(lambda a, b: band_astar(occ, a, b, 0.5, 2.0, heuristic="octile")))(s, g)
    rf = jax.jit(jax.vmap(lambda a, b: bellman_ford(occ, a, b)))(s, g)
    for r in (rb, rf):
        c64 = path_cost64(np.asarray(r.path), np.asarray(r.path_len))
        np.testing.assert_array_less(np.abs(c64 - sc.optimal[idx]), sc.tolerance[idx] + 1e-9)


@pytest.mark.slow
def test_bellman_ford_batching_rule():
    """vmap, nested vmap and one map give the same fields (the custom_vmap batching rule
    runs every map in one sweep loop; a converged map's extra sweeps must be no-ops)."""
    occ, s, g = _problems(9, n=12, shape=(13, 19), density=0.3)
    s = s.copy()
    s[0] = (-1, 0)  # an invalid query in the batch
    f = jax.jit(jax.vmap(lambda o, a, b: bellman_ford(o, a, b)))
    flat = f(occ, s, g)
    nested = jax.jit(jax.vmap(jax.vmap(lambda o, a, b: bellman_ford(o, a, b))))(
        *(x.reshape((3, 4) + x.shape[1:]) for x in (occ, s, g))
    )
    for name in flat._fields:
        a = np.asarray(getattr(flat, name))
        np.testing.assert_array_equal(np.asarray(getattr(nested, name)).reshape(a.shape), a, err_msg=name)
        for i in (0, 5):
            one = bellman_ford(occ[i], s[i], g[i])
            np.testing.assert_array_equal(np.asarray(getattr(one, name)), a[i], err_msg=f"{name} {i}")
    assert int(flat.status[0]) == Status.INVALID_INPUT
    assert len(set(np.asarray(flat.steps[1:]).tolist())) > 1  # per-map sweep counts, not the batch max
