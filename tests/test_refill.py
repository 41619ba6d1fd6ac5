"""Lane refill (:mod:`jaxplan.search`): every per-query field bit-identical to the
chunked batched core (:func:`search_batched`) and / or to the heapq reference, on per-query maps
and on one shared map, with caps, path overflow and invalid queries; and the
``plan_batch(..., refill=True)`` driver equal to the chunked one."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest
from draws import random_problems
from reference import astar_ref, f32_sum_tolerance

from jaxplan.search._astar import search_batched
from jaxplan.search._batched import plan_batch
from jaxplan.search._refill import search_refill
from jaxplan.status import Status

FIELDS = ("found", "status", "cost", "path", "path_len", "expanded", "generated", "steps")
WS = np.array([0.0, 0.25, 0.5, 0.75, 1.0], np.float32)


def _problems(seed, n, shape, density=0.3):
    return random_problems(seed, n, shape, density)


def _assert_same(occ, s, g, w, res, **kw):
    q = len(s)
    ob = np.broadcast_to(occ, (q,) + occ.shape[-2:]) if occ.ndim == 2 else occ
    ref = search_batched(jnp.asarray(ob), s, g, w, **kw)
    for name in FIELDS:
        a, b = np.asarray(getattr(ref, name)), np.asarray(getattr(res, name))
        assert np.array_equal(a, b), (name, np.flatnonzero((a != b).reshape(q, -1).any(1))[:5])


def _assert_heapq(occ, s, g, w, res, heuristic="euclidean", diagonal="no_corner_cutting"):
    for i in range(len(s)):
        o = occ if occ.ndim == 2 else occ[i]
        ref = astar_ref(o, s[i], g[i], float(w[i]), heuristic, diagonal)
        assert bool(res.found[i]) == ref.found
        assert int(res.expanded[i]) == ref.expanded and int(res.generated[i]) == ref.generated
        if ref.found:
            assert np.float32(res.cost[i]) == np.float32(ref.length)
            assert abs(float(res.cost[i]) - ref.cost) <= f32_sum_tolerance(len(ref.path) - 1, ref.cost)
            assert [tuple(p) for p in np.asarray(res.path[i][: res.path_len[i]]).tolist()] == ref.path


@pytest.mark.slow
def test_per_query_maps_match_core_and_heapq():
    occ, s, g = _problems(0, 200, (14, 17))
    w = np.random.default_rng(0).choice(WS, len(s))
    res = search_refill(occ, s, g, w, lanes=16, resets=3, trace_unroll=2)
    _assert_heapq(occ, s, g, w, res)  # (search_batched itself is checked below)
    # search_core's loop counts one iteration per expansion, plus the one finding the
    # open list empty
    assert np.array_equal(res.steps, res.expanded + ~np.asarray(res.found))
    assert np.array_equal(res.status, np.where(res.found, Status.OK, Status.NO_PATH))
    assert int(res.iterations) * 16 >= int(res.steps.sum())


@pytest.mark.slow
def test_shared_map_with_invalid_queries():
    occ, s, g = _problems(1, 120, (16, 24), density=0.25)
    occ = occ[0]
    s, g = s.copy(), g.copy()
    s[5] = (-1, 3)  # off the map
    g[9] = np.argwhere(occ)[0]  # on an obstacle
    w = np.random.default_rng(1).choice(WS, len(s))
    w[11] = 1.5  # outside [0, 1]
    res = search_refill(occ, s, g, w, lanes=9, resets=2, trace_unroll=4)
    _assert_same(occ, s, g, w, res)
    assert [int(res.status[i]) for i in (5, 9, 11)] == [Status.INVALID_INPUT] * 3
    free = ~occ[s[:, 0].clip(0, 15), s[:, 1].clip(0, 23)] & ~occ[g[:, 0], g[:, 1]]
    ok = np.setdiff1d(np.flatnonzero(free), [5, 9, 11])
    assert (np.asarray(res.status)[np.setdiff1d(np.arange(len(s)), ok)] == Status.INVALID_INPUT).all()
    _assert_heapq(occ, s[ok], g[ok], w[ok], res._replace(**{f: getattr(res, f)[ok] for f in FIELDS}))


@pytest.mark.slow
def test_caps_and_path_overflow():
    occ, s, g = _problems(2, 100, (12, 12), density=0.2)
    w = np.random.default_rng(2).choice(WS, len(s))
    kw = dict(heuristic="octile", diagonal="no_squeeze", max_expansions=25, max_path=5)
    res = search_refill(occ, s, g, w, lanes=7, resets=1, trace_unroll=2, **kw)
    st = np.asarray(res.status)
    assert (
        (st == Status.OUT_OF_STEPS).any() and (st == Status.PATH_OVERFLOW).any() and (st == Status.OK).any()
    )
    _assert_same(occ, s, g, w, res, **kw)


@pytest.mark.parametrize("shared", [False, True])
@pytest.mark.slow
def test_plan_batch_refill_equals_chunked(shared):
    occ, s, g = _problems(3, 120, (12, 12))
    if shared:
        occ = occ[0]
    a = plan_batch(occ, s, g, w=0.5, chunk=32, backend="jax")
    b = plan_batch(occ, s, g, w=0.5, chunk=32, refill=True, backend="jax")
    for name in FIELDS:
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert b.n_chunks == 1 and 0 < b.useful_fraction <= 1
    assert b.n_screened == a.n_screened


def test_refill_needs_exact_mode():
    with pytest.raises(ValueError, match="refill"):
        plan_batch(np.zeros((4, 4), bool), [[0, 0]], [[3, 3]], mode="bf", refill=True)
