"""The native path stage (jaxplan/path/_native.py) against the jaxplan.path functions, bit for bit.

Every test runs ``prune_path``, ``smooth_path`` and ``resample`` (the JAX code) and the kernel
on the same A* paths and compares every output as bits: random maps of several shapes and
densities with per-lane clearances, trims and spacings (the zero clearance, where touching a
corner blocks a shortcut, included), the paths' edge cases (no path, one cell, a straight
line, a trajectory buffer too small), shared parameters and nested ``vmap``, the exact
clearance, the ``"none"`` mode, maps where the JAX line of sight runs in windows, and the
fusion's pre-rollout stage with either backend.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from backends import needs_native
from draws import random_problems

from jaxplan import backend, hybrid, metrics
from jaxplan import path as jpath
from jaxplan.grid import _native as closing
from jaxplan.path import _native as trajectory
from jaxplan.search import SearchConfig, search_core

pytestmark = needs_native

FIELDS = ("nodes", "n_nodes", "n_sharp", "points", "n_points", "length", "curvature", "overflow")


@functools.cache
def stages(capacity, samples=16, clear_cap=2.0, mode="segmented", shared=False, costs=False):
    """``(jax, native)``: ``jit(vmap(...))`` of the two stages over (occ, path, path_len,
    clearance, trim, spacing), each returning the :data:`FIELDS`; ``shared``: the three
    parameters are not mapped; ``costs``: two more arguments, the cell costs (mapped) and the
    tolerance (mapped unless ``shared``)."""

    kw = dict(capacity=capacity, samples=samples, clear_cap=clear_cap, mode=mode)

    def on_costs(c):
        return dict(cost=c[0], tolerance=c[1]) if c else {}

    def jax_stage(o, path, n, clearance, trim, spacing, *c):  # prune_path, smooth_path, resample
        r = trajectory.path_stage(o, path, n, clearance, trim, spacing, backend="jax", **kw, **on_costs(c))
        return r.pruned.nodes, r.pruned.n_nodes, r.n_sharp, *r.trajectory

    def native_stage(o, path, n, clearance, trim, spacing, *c):
        r = trajectory.trajectory(o, path, n, clearance, trim, spacing, **kw, **on_costs(c))
        return r.pruned.nodes, r.pruned.n_nodes, r.n_sharp, *r.trajectory

    axes = (0, 0, 0) + ((None,) * 3 if shared else (0,) * 3)
    if costs:
        axes += (0, None if shared else 0)
    return tuple(jax.jit(jax.vmap(f, in_axes=axes)) for f in (jax_stage, native_stage))


def bits(x):
    x = np.asarray(x)
    return x.view(np.int32) if x.dtype == np.float32 else x


def assert_same(args, capacity, **kw):
    """Both stages on a batch, equal bit for bit; returns the JAX outputs by field (NumPy)."""
    jx, nat = stages(capacity, **kw)
    a = dict(zip(FIELDS, jax.tree.map(np.asarray, jx(*args))))
    b = dict(zip(FIELDS, jax.tree.map(np.asarray, nat(*args))))
    for name in FIELDS:
        x, y = bits(a[name]), bits(b[name])
        bad = np.nonzero((x != y).reshape(len(x), -1).any(axis=1))[0]
        assert bad.size == 0, f"{name}: {bad.size} of {len(x)} lanes differ, first {bad[:5].tolist()}"
    return a


@functools.cache
def searched(seed, n, shape, density):
    """Closed maps and their A* paths (the native closing and search, w = 0.5, octile)."""
    occ, start, goal = random_problems(seed, n, shape, density)
    cfg = SearchConfig(heuristic="octile")
    cfg = cfg._replace(max_path=cfg.path_capacity(shape))

    def one(o, s, g):
        c = closing.native_close_concave(o, s, g, max_pocket=8)
        r = search_core(c, s, g, 0.5, config=cfg)
        return c, r.path, r.path_len

    return jax.tree.map(np.asarray, jax.jit(jax.vmap(one))(occ, start, goal))


def params(seed, n, clearance=(0.0, 0.25, 0.5, 1.0), trim=(0.7, 2.0, 3.5), spacing=(0.3, 0.5, 0.7, 1.0)):
    """Per-lane clearances, trims and spacings, drawn from the given values."""
    rng = np.random.default_rng(seed)
    return tuple(rng.choice(np.asarray(v, np.float32), n) for v in (clearance, trim, spacing))


@pytest.mark.parametrize("shape", ((20, 20), (14, 27)), ids=lambda s: f"{s[0]}x{s[1]}")
@pytest.mark.slow
def test_random_paths_equal_the_jax_stage(shape):
    n = 128
    occ, path, plen = searched(shape[0] * 37 + shape[1], n, shape, 0.25)
    cap = 2 * path.shape[1] + 2
    out = assert_same((occ, path, plen, *params(1, n)), cap)
    found = plen > 0
    assert found.sum() > n // 2 and (~found).any()  # paths and failed searches
    turns = np.maximum(out["n_nodes"] - 2, 0)
    assert (out["n_sharp"] > 0).any() and (out["n_sharp"] < turns).any()  # turns kept sharp and smoothed


def test_edge_paths_equal_the_jax_stage():
    occ = np.ones((20, 20), bool)  # a 6 x 9 room in the corner of the 20 x 20 maps below
    occ[:6, :9] = False
    occ[2, 3:6] = True
    p = 12

    def padded(cells, rows):
        out = np.full((rows, 2), -1, np.int32)
        out[: len(cells)] = np.asarray(cells, np.int32).reshape(-1, 2)
        return out, len(cells)

    cases = [
        [],  # no path
        [(1, 1)],  # start == goal
        [(1, 1), (1, 2)],  # one move
        [(0, c) for c in range(9)],  # a straight line
        [
            (1, 2),
            (1, 3),
            (1, 4),
            (1, 5),
            (1, 6),
            (2, 7),
            (3, 7),
            (3, 6),
            (3, 5),
            (3, 4),
            (3, 3),
            (4, 2),
        ],  # full
        [(0, 0), (1, 1), (0, 2), (1, 3), (0, 4), (1, 5)],  # zigzag
    ]
    # a trajectory buffer too small (3) overflows alike; the large one is the program of the
    # test below (its batch, path buffer and capacity)
    rows = searched(5, 32, (20, 20), 0.25)[1].shape[1]
    for cap, n, width in ((3, len(cases), p), (2 * rows + 2, 32, 400)):
        padded_cases = [padded(c, width) for c in (cases * n)[:n]]
        paths = np.stack([c[0] for c in padded_cases])
        lens = np.array([c[1] for c in padded_cases], np.int32)
        clr, trim, spacing = (np.full(n, v, np.float32) for v in (0.0, 2.0, 0.5))
        out = assert_same((np.broadcast_to(occ, (n, 20, 20)), paths, lens, clr, trim, spacing), cap)
        assert out["overflow"].any() == (cap == 3)
    assert out["n_nodes"].tolist()[:4] == [0, 1, 2, 2]


def test_path_buffers_whose_arc_lengths_sum_over_several_levels():
    # a path capacity of 400 gives a dense buffer of 2 + 398 * 16 rows: the arc lengths' prefix
    # sums recurse over three levels of blocks (each level's scratch row is sized before the
    # recursion; growing them inside it had the caller read freed memory, make test-sanitize)
    n = 32
    occ, path, plen = searched(5, n, (20, 20), 0.25)
    long = np.full((n, 400, 2), -1, np.int32)
    long[:, : path.shape[1]] = path
    out = assert_same((occ, long, plen, *params(4, n)), 2 * path.shape[1] + 2)
    assert (out["n_points"] > 2).any()


@pytest.mark.slow
def test_shared_parameters_and_nested_vmap():
    occ, path, plen = searched(5, 24, (16, 16), 0.2)
    cap = 2 * path.shape[1] + 2
    # shared scalars: XLA multiplies by a broadcast value's reciprocal, and so does the model
    for spacing in (0.3, 0.7):
        assert_same(
            (occ, path, plen, np.float32(0.5), np.float32(2.0), np.float32(spacing)), cap, shared=True
        )

    def both(fn):
        def per_map(o, pa, n):  # a grid of (clearance, spacing) per map
            return jax.vmap(lambda c, s: fn(o, pa, n, c, 2.0, s))(
                jnp.array([0.0, 0.5]), jnp.array([0.3, 0.9])
            )

        return jax.tree.map(np.asarray, jax.jit(jax.vmap(per_map))(occ, path, plen))

    def jax_fn(o, pa, n, c, t, s):
        pr = jpath.prune_path(o, pa, n, c, 2.0)
        sm = jpath.smooth_path(o, pr.nodes, pr.n_nodes, c, t, clear_cap=2.0)
        return jpath.resample(sm.points, sm.n_points, s, cap)

    def native_fn(o, pa, n, c, t, s):
        return trajectory.trajectory(o, pa, n, c, t, s, capacity=cap, clear_cap=2.0).trajectory

    for name, a, b in zip(jpath.Trajectory._fields, both(jax_fn), both(native_fn)):
        np.testing.assert_array_equal(bits(a), bits(b), err_msg=name)


@pytest.mark.slow
def test_one_path_unbatched():
    occ, path, plen = searched(6, 4, (12, 12), 0.2)
    cap = 2 * path.shape[1] + 2

    @jax.jit
    def jax_fn(o, pa, n):
        pr = jpath.prune_path(o, pa, n, 0.5, 2.0)
        sm = jpath.smooth_path(o, pr.nodes, pr.n_nodes, 0.5, 2.0, clear_cap=2.0)
        return jpath.resample(sm.points, sm.n_points, 0.5, cap)

    nat = trajectory.trajectory(
        occ[0], path[0], plen[0], 0.5, 2.0, 0.5, capacity=cap, clear_cap=2.0
    ).trajectory
    for name, a, b in zip(jpath.Trajectory._fields, jax_fn(occ[0], path[0], plen[0]), nat):
        np.testing.assert_array_equal(bits(a), bits(b), err_msg=name)


@pytest.mark.slow
def test_mode_none_and_the_exact_clearance():
    occ, path, plen = searched(7, 64, (20, 20), 0.3)
    cap = 2 * path.shape[1] + 2
    args = (occ, path, plen, *params(2, 64))
    assert_same(args, cap, mode="none")
    out = assert_same(args, cap, clear_cap=None)
    assert (out["n_sharp"] > 0).any()


@pytest.mark.slow
def test_maps_where_line_of_sight_runs_in_windows():
    # over 64 x 64 cells the JAX test visits windows along each segment; the kernel, every
    # cell near it: the same answers
    occ, path, plen = searched(8, 16, (72, 90), 0.25)
    assert_same((occ, path, plen, *params(3, 16)), 2 * path.shape[1] + 2)


def test_prepare_runs_the_stage_its_backend_selects(monkeypatch):
    calls = []
    native = trajectory.trajectory
    monkeypatch.setattr(trajectory, "trajectory", lambda *a, **k: calls.append(1) or native(*a, **k))
    occ, start, goal = random_problems(15, 1, (12, 12), 0.25)
    params_ = hybrid.default_params()
    for b, mode, used in (
        ("jax", "segmented", False),
        ("native", "segmented", True),
        ("native", "global", False),
    ):
        calls.clear()
        cfg = hybrid.HybridConfig(backend=b, smoothing=mode)
        jax.make_jaxpr(lambda o, s, g, cfg=cfg: hybrid.prepare(o, s, g, params_, config=cfg))(
            occ[0], start[0], goal[0]
        )
        assert bool(calls) == used, (b, mode)
    assert "trajectory" in backend.KERNELS


def test_wrong_inputs_raise():
    occ = np.zeros((4, 4), bool)
    path = np.zeros((5, 2), np.int32)
    with pytest.raises(ValueError, match="modes"):
        trajectory.trajectory(occ, path, 2, 0.0, 1.0, 0.5, capacity=8, mode="global")
    with pytest.raises(ValueError, match="occ must be"):
        trajectory.trajectory(occ[0], path, 2, 0.0, 1.0, 0.5, capacity=8)
    with pytest.raises(ValueError, match="path must be"):
        trajectory.trajectory(occ, path[:, 0], 2, 0.0, 1.0, 0.5, capacity=8)
    with pytest.raises(ValueError, match="capacity"):
        trajectory.trajectory(occ, path, 2, 0.0, 1.0, 0.5, capacity=0)


def test_min_clearance_equals_the_path_metrics():
    occ, path, plen = searched(9, 64, (20, 20), 0.3)
    cap = 2 * path.shape[1] + 2
    stage = stages(cap)[1]
    _, _, _, pts, n, *_ = stage(occ, path, plen, *params(4, 64))
    occ_empty = np.zeros_like(occ)
    for o, clear_cap in ((occ, 3.0), (occ, 1.5), (occ, None), (occ_empty, None), (occ_empty, 2.0)):

        def both(o_, p_, n_, clear_cap=clear_cap):
            return (
                metrics.path_metrics(o_, p_, n_, clear_cap=clear_cap).min_clearance,
                trajectory.native_min_clearance(o_, p_, n_, clear_cap),
            )

        a, b = jax.jit(jax.vmap(both))(o, pts, np.asarray(n) * (np.arange(64) % 7 != 0))  # n = 0 too
        np.testing.assert_array_equal(bits(a), bits(b), err_msg=str(clear_cap))
        assert np.isfinite(a).any() == (o is occ or clear_cap is not None)
