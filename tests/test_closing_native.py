"""The native concave closing (jaxplan/grid/_native.py) against the JAX one, bit for bit.

Every test compares the two masks on the same inputs: random maps of many shapes and
densities (tests/draws.py), structured maps (traps, rooms, mazes), capped sweeps, protected
starts and goals, traced and mapped ``max_pocket``, maps taller than the JAX closing's band
of rows, and the fusion's pre-rollout stage with the native or the JAX closing.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from backends import needs_native
from draws import random_problems

from jaxplan import backend, grid, hybrid
from jaxplan.grid import _native as closing
from jaxplan.maps import _structured as structured

pytestmark = needs_native


@functools.cache
def pair(max_sweeps=None):
    """``(jax, native)``: ``jit(vmap(close))`` of both closings over (occ, start, goal,
    max_pocket), ``max_pocket`` traced (one program for every width)."""

    def make(close):
        return jax.jit(jax.vmap(lambda o, s, g, m: close(o, s, g, max_pocket=m, max_sweeps=max_sweeps)))

    return make(grid.close_concave), make(closing.native_close_concave)


def assert_same(occ, start, goal, max_pocket=8, max_sweeps=None):
    """Both masks on a batch, equal bit for bit; returns the JAX mask (NumPy)."""
    jx, nat = pair(max_sweeps)
    m = np.broadcast_to(np.asarray(max_pocket, np.int32), (len(occ),))
    a = np.asarray(jx(occ, start, goal, m))
    b = np.asarray(nat(occ, start, goal, m))
    bad = np.nonzero((a != b).any(axis=(1, 2)))[0]
    assert bad.size == 0, f"{bad.size} of {len(a)} maps differ, first {bad[:5].tolist()}"
    return a


#: the batch of every 20 x 20 comparison (one compiled JAX closing per sweep cap)
N = 96

SHAPES = ((20, 20), (14, 27), (31, 9), (1, 12), (12, 1), (2, 2))


@pytest.mark.parametrize("shape", SHAPES, ids=lambda s: f"{s[0]}x{s[1]}")
@pytest.mark.slow_ids("14x27", "31x9", "1x12", "12x1")
def test_random_maps_equal_the_jax_closing(shape):
    occ, start, goal = random_problems(shape[0] * 31 + shape[1], N, shape, np.linspace(0.05, 0.5, N))
    closed = assert_same(occ, start, goal)
    if min(shape) >= 9:  # the sample must exercise the filling
        assert (closed.sum() - occ.sum()) > 0


@pytest.mark.slow
def test_structured_maps_equal_the_jax_closing():
    shape = (20, 20)
    keys = jax.random.split(jax.random.key(5), N // 3)
    maps = [
        jax.vmap(lambda k: structured.traps(k, shape))(keys),
        jax.vmap(lambda k: structured.rooms(k, shape))(keys),
        jax.vmap(lambda k: structured.maze(k, shape))(keys),
    ]
    occ = np.concatenate([np.asarray(m, bool) for m in maps])
    _, start, goal = random_problems(3, len(occ), shape, 0.0)  # cells anywhere, obstacles too
    closed = assert_same(occ, start, goal)
    assert (closed.sum() - occ.sum()) > 0


def test_capped_sweeps_equal_the_jax_closing():
    occ, start, goal = random_problems(8, N, (20, 20), 0.3)
    full = assert_same(occ, start, goal).sum(axis=(1, 2))
    one = assert_same(occ, start, goal, max_sweeps=1)
    # the cap is hit: one sweep fills less than the converged closing on some maps
    assert (one.sum(axis=(1, 2)) < full).any()
    # at least one sweep runs, as in the JAX loop (i == 0 always runs)
    nat0 = np.asarray(pair(0)[1](occ, start, goal, np.full(N, 8, np.int32)))
    assert np.array_equal(nat0, one)


def test_narrow_pockets_equal_the_jax_closing():
    occ, start, goal = random_problems(9, N, (20, 20), 0.35)
    sums = [assert_same(occ, start, goal, max_pocket=m).sum() for m in (0, 1, 3)]
    assert sums[0] == occ.sum() and sums[0] < sums[1] < sums[2]
    # a different width per map (mapped max_pocket)
    assert_same(occ, start, goal, max_pocket=np.arange(N) % 11 - 1)


def test_start_and_goal_are_protected():
    # a U pocket open upward, a C pocket open to the left; the start in the first, the goal
    # in the second (fills nothing of either window), then both elsewhere (both filled)
    occ = np.zeros((16, 16), bool)
    occ[3:9, 2] = occ[3:9, 7] = occ[8, 2:8] = True  # U: pocket rows 3..7, cols 3..6
    occ[10, 8:14] = occ[14, 8:14] = occ[10:15, 13] = True  # C: pocket rows 11..13, cols 8..12
    inside = np.array([[6, 4], [12, 10]], np.int32)
    outside = np.array([[0, 0], [15, 15]], np.int32)
    big = np.zeros((20, 20), bool)  # in the comparisons' shape and batch (their program)
    big[:16, :16] = occ
    big[16:, :] = big[:, 16:] = True  # the margin: no pocket
    occ2 = np.broadcast_to(big, (N, 20, 20))
    st = np.tile(np.stack([inside[0], outside[0]]), (N // 2, 1))
    gl = np.tile(np.stack([inside[1], outside[1]]), (N // 2, 1))
    closed = assert_same(occ2, st, gl)
    assert closed[1, 3:8, 3:7].all() and closed[1, 11:14, 8:13].all()
    # peeled up to the row / column of the protected cell, which is left free
    assert closed[0, 7, 3:7].all() and not closed[0, 3:7, 3:7].any()
    assert closed[0, 11:14, 11:13].all() and not closed[0, 11:14, 8:11].any()


@pytest.mark.parametrize(
    "shape", ((grid._preprocess._BAND + 44, 6), (5, grid._preprocess._BAND + 9)), ids=("tall", "wide")
)
@pytest.mark.slow_ids("tall")
def test_maps_taller_and_wider_than_a_band(shape):
    # the JAX closing peels maps of more than grid._preprocess._BAND rows (or columns, for the transposed
    # passes) in bands; the kernel has no bands: the same mask
    occ, start, goal = random_problems(shape[0] + shape[1], 4, shape, 0.3)
    closed = assert_same(occ, start, goal)
    assert (closed.sum() - occ.sum()) > 0


def test_one_map_and_nested_vmap():
    occ, start, goal = random_problems(12, N, (20, 20), 0.3)
    shared = np.broadcast_to(occ[0], occ.shape)
    ref = assert_same(shared, start, goal)  # the JAX closing of one map for N starts and goals
    one = np.asarray(jax.jit(closing.native_close_concave)(occ[0], start[0], goal[0]))
    assert np.array_equal(one, ref[0])
    assert np.array_equal(np.asarray(closing.native_close_concave(occ[0], start[1], goal[1])), ref[1])
    # the shared map passed once (broadcast by the kernel) for an (8, 12) grid of starts and goals
    inner = jax.vmap(lambda o, s, g: closing.native_close_concave(o, s, g), in_axes=(None, 0, 0))
    nested = jax.jit(jax.vmap(inner, in_axes=(None, 0, 0)))
    out = np.asarray(nested(occ[0], start.reshape(8, 12, 2), goal.reshape(8, 12, 2)))
    assert out.shape == (8, 12, 20, 20) and np.array_equal(out.reshape(ref.shape), ref)
    assert len({o.tobytes() for o in ref}) > 1  # the starts and goals change the mask


@pytest.mark.slow
def test_traced_and_float_max_pocket():
    occ, start, goal = random_problems(13, N, (20, 20), 0.3)
    ref = assert_same(occ, start, goal, max_pocket=3)
    # one traced max_pocket for the batch (not mapped: broadcast by the kernel)
    fn = jax.jit(
        lambda o, s, g, m: jax.vmap(lambda *a: closing.native_close_concave(*a, max_pocket=m))(o, s, g)
    )
    assert np.array_equal(np.asarray(fn(occ, start, goal, jnp.int32(3))), ref)
    # a float max_pocket is floored (NaN fills nothing), as the JAX comparison reads it
    floats = np.resize(np.array([2.5, np.nan, -3.0, 7.9, 0.5, 1e12], np.float32), N)
    ints = np.array([2, -1, -3, 7, 0, 2**30], np.int32)
    assert np.array_equal(np.asarray(closing.pocket_limit(floats[:6])), np.maximum(ints, -1))

    def run(close):
        f = jax.jit(jax.vmap(lambda o, s, g, m: close(o, s, g, max_pocket=m)))
        return np.asarray(f(occ, start, goal, floats))

    assert np.array_equal(run(closing.native_close_concave), run(grid.close_concave))


def test_wrong_shapes_raise():
    with pytest.raises(ValueError, match="occ must be"):
        closing.native_close_concave(np.zeros((3,), bool), np.zeros(2, np.int32), np.zeros(2, np.int32))
    with pytest.raises(ValueError, match="start must be"):
        closing.native_close_concave(np.zeros((3, 3), bool), np.zeros(3, np.int32), np.zeros(2, np.int32))


def test_prepare_runs_the_closing_its_backend_selects(monkeypatch):
    calls = []
    native_close = closing.native_close_concave
    monkeypatch.setattr(
        closing, "native_close_concave", lambda *a, **k: calls.append(1) or native_close(*a, **k)
    )
    occ, start, goal = random_problems(15, 1, (12, 12), 0.25)
    params = hybrid.default_params()
    for b in ("jax", "native"):  # traced only (nothing compiled)
        cfg = hybrid.HybridConfig(backend=b)
        jax.make_jaxpr(lambda o, s, g, cfg=cfg: hybrid.prepare(o, s, g, params, config=cfg))(
            occ[0], start[0], goal[0]
        )
        assert bool(calls) == (b == "native") and backend.resolved()["closing"] == b
    assert "closing" in backend.KERNELS


@pytest.mark.slow
def test_prepare_is_the_same_with_the_native_or_the_jax_closing():
    occ, start, goal = random_problems(14, 64, (20, 20), 0.25)
    params = hybrid.default_params()

    def run(b):
        cfg = hybrid.HybridConfig(backend=b)
        fn = jax.jit(jax.vmap(lambda o, s, g: hybrid.prepare(o, s, g, params, config=cfg)))
        return jax.tree.map(np.asarray, fn(occ, start, goal))

    jx, nat = run("jax"), run("native")
    for name, a, b in zip(jx._fields, jx, nat):
        np.testing.assert_array_equal(a, b, err_msg=name)
    assert (jx.search_occ.sum() - occ.sum()) > 0
