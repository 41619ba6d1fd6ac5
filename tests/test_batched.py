"""The batch driver and the batched exact core: agreement with the heapq reference,
screening, grouping, chunking and the useful-slot fraction."""

from __future__ import annotations

import importlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from draws import random_problems
from reference import astar_ref, dijkstra_ref, f32_sum_tolerance

from jaxplan.search import _batched as batched
from jaxplan.search._batched import plan_batch, screen
from jaxplan.status import Status

astar_mod = importlib.import_module("jaxplan.search._astar")


def _problems(seed, n=40, shape=(14, 14), density=0.3):
    return random_problems(seed, n, shape, density)


@pytest.mark.parametrize("heuristic,diagonal", [("euclidean", "no_corner_cutting"), ("octile", "no_squeeze")])
def test_exact_mode_matches_heapq_reference(heuristic, diagonal):
    occ, s, g = _problems(0)
    w = np.random.default_rng(0).choice([0.0, 0.25, 0.5, 0.75, 1.0], len(s)).astype(np.float32)
    res = plan_batch(occ, s, g, w=w, heuristic=heuristic, diagonal=diagonal, chunk=16)
    for i in range(len(s)):
        ref = astar_ref(occ[i], s[i], g[i], float(w[i]), heuristic, diagonal)
        assert bool(res.found[i]) == ref.found
        if ref.found:
            assert np.float32(res.cost[i]) == np.float32(ref.length)
            assert abs(float(res.cost[i]) - ref.cost) <= f32_sum_tolerance(len(ref.path) - 1, ref.cost)
            assert int(res.expanded[i]) == ref.expanded and int(res.generated[i]) == ref.generated
            path = [tuple(p) for p in res.path[i][: res.path_len[i]].tolist()]
            assert path == ref.path
        else:
            assert int(res.status[i]) == Status.NO_PATH


def test_nested_vmap_equals_loop():
    """maps x weights through the custom_vmap rule equals one call per (map, w)."""
    occ, s, g = _problems(1, n=4)
    ws = jnp.array([0.0, 0.5, 1.0])
    f = jax.vmap(
        jax.vmap(
            lambda o, a, b, w: astar_mod.search_core(o, a, b, w, max_expansions=25),
            in_axes=(None, None, None, 0),
        ),
        in_axes=(0, 0, 0, None),
    )
    out = jax.jit(f)(occ, s, g, ws)
    single = jax.jit(lambda o, a, b, w: astar_mod.search_core(o, a, b, w, max_expansions=25))
    for i in range(len(s)):
        for j in range(3):
            one = single(occ[i], s[i], g[i], ws[j])
            for name in one._fields:
                np.testing.assert_array_equal(
                    np.asarray(getattr(out, name))[i, j], np.asarray(getattr(one, name))
                )


@pytest.mark.slow
def test_grouping_and_chunking_do_not_change_results():
    occ, s, g = _problems(2, n=37)
    a = plan_batch(occ, s, g, chunk=8, group=True, backend="jax")
    b = plan_batch(occ, s, g, chunk=37, group=False, screen_unreachable=False, backend="jax")
    for name in ("found", "status", "cost", "path", "path_len"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    for name in ("expanded", "generated"):  # screened queries do no search at all
        np.testing.assert_array_equal(getattr(a, name)[a.found], getattr(b, name)[b.found])
    assert a.n_chunks == -(-(37 - a.n_screened) // 8) and 0.0 < a.useful_fraction <= 1.0
    assert a.backend == b.backend == "jax"


@pytest.mark.slow
def test_screening_is_sound():
    occ, s, g = _problems(3, n=48, shape=(16, 16), density=0.4)
    valid, reach_local = screen(occ, s, g, method="local", sweeps=4)
    _, reach_labels = screen(occ, s, g, method="labels")
    truth = np.array([np.isfinite(dijkstra_ref(occ[i], s[i])[tuple(g[i])]) for i in range(len(s))])
    np.testing.assert_array_equal(reach_labels, truth & valid)
    assert np.all(reach_local >= reach_labels)  # local screening never drops a reachable query
    assert (~reach_labels).sum() > 0  # this seed has unreachable goals to screen
    res = plan_batch(occ, s, g, chunk=16, backend="jax")
    assert np.all(res.status[~truth] == Status.NO_PATH)
    assert np.all(res.steps[~reach_local] == 0)  # screened: no search


@pytest.mark.slow
def test_shared_map_invalid_and_modes():
    occ = np.zeros((8, 8), bool)
    occ[:, 4] = True
    occ[0, 0] = True
    s = np.array([[1, 0], [0, 0], [1, 1], [9, 9]])
    g = np.array([[7, 3], [7, 3], [1, 6], [0, 1]])
    for mode in batched.MODES:
        r = plan_batch(occ, s, g, mode=mode, chunk=4, backend="jax")
        assert [int(x) for x in r.status] == [
            Status.OK,
            Status.INVALID_INPUT,
            Status.NO_PATH,
            Status.INVALID_INPUT,
        ]
        assert r.n_screened == 3
        assert np.isfinite(r.cost[0])
    costs = [plan_batch(occ, s[:1], g[:1], mode=m).cost[0] for m in batched.MODES]
    np.testing.assert_allclose(costs, costs[0], rtol=1e-5)


def test_default_chunk():
    from jaxplan.search._batched import DENSE_CHUNK_CELLS, default_chunk

    assert default_chunk("exact", (512, 512)) == 256
    assert default_chunk("bf", (256, 256)) == DENSE_CHUNK_CELLS // 65536 == 16
    assert default_chunk("band", (20, 20)) == 1024  # capped
    assert default_chunk("bf", (2048, 2048)) == 1  # never 0


def test_progress_bar(capsys):
    occ = np.zeros((8, 8), bool)
    starts, goals = np.array([[0, 0]] * 5), np.array([[7, 7], [0, 7], [7, 0], [3, 3], [5, 2]])
    quiet = plan_batch(occ, starts, goals, chunk=2)
    assert capsys.readouterr().err == ""
    res = plan_batch(occ, starts, goals, chunk=2, progress=True)
    err = capsys.readouterr().err
    assert "plan_batch exact" in err and "5/5" in err
    np.testing.assert_array_equal(res.cost, quiet.cost)


@pytest.mark.parametrize("backend", ["jax", "native"])
def test_mismatched_batch_sizes_are_refused_by_name(backend):
    """8 maps with 5 starts (or 5 weights, or a batch of one map) is no batch: every batched
    entry point refuses it before any work, naming each argument and its size."""
    from jaxplan.search._astar import search_batched
    from jaxplan.search._refill import search_refill

    occ, s, g = _problems(2, n=8, shape=(10, 10))
    bad = [
        ((occ, s[:5], g), {}, r"occ 8, starts 5, goals 8"),
        ((occ, s, g[:7]), {}, r"occ 8, starts 8, goals 7"),
        ((occ, s, g), {"w": np.full(5, 0.5, np.float32)}, r"occ 8, starts 8, goals 8, w 5"),
        ((occ[:1], s, g), {}, r"occ 1, starts 8, goals 8"),
        ((occ[0], s[:5], g), {}, r"starts 5, goals 8"),
    ]
    for args, kw, match in bad:
        with pytest.raises(ValueError, match="batch sizes differ: " + match):
            plan_batch(*args, backend=backend, **kw)
        with pytest.raises(ValueError, match="batch sizes differ: " + match.replace("s ", " ")):
            search_batched(*args, kw.get("w", 0.5), backend=backend)
        if backend == "jax":
            with pytest.raises(ValueError, match="batch sizes differ: " + match):
                search_refill(*args, **kw)
    with pytest.raises(ValueError, match=r"starts must be \(Q, 2\)"):
        plan_batch(occ, s.reshape(-1), g, backend=backend)


@pytest.mark.parametrize("backend", ["jax", "native"])
@pytest.mark.slow_ids("jax")
def test_what_is_shared_by_design_still_broadcasts(backend):
    """One map, one weight, one query as a pair: each broadcasts against the batch."""
    from jaxplan.search._astar import search_batched

    occ, s, g = _problems(2, n=8, shape=(10, 10))
    shared = plan_batch(occ[0], s[:3], g[:3], w=0.5, backend=backend)
    assert shared.status.shape == (3,)
    assert plan_batch(occ[0], s[0], g[0], backend=backend).status.shape == (1,)
    one = search_batched(occ[0], s[:3], g[:3], 0.5, backend=backend)
    np.testing.assert_array_equal(np.asarray(one.cost), shared.cost)
