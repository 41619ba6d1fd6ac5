"""jaxplan.astar against the independent heapq reference and scipy's Dijkstra, on both search
backends (``jax`` and the native kernel, ``tests/backends.py``; the reference runs once).

The main test runs every random map with every ``w`` and every heuristic, batched with
``jit(vmap)`` once per (shape, heuristic), and demands exact agreement with
``tests/reference.py``: same ``found``, same path cells, same ``expanded`` / ``generated``,
bit-equal float32 cost (the path's length rounded once, :func:`reference.path_length_f32`;
within the float32 rounding of a running sum of the reference's ``g``), on 510 maps of 6 shapes (8 x 8 to 64 x 64), densities 0..0.45 (many
goals are unreachable: NO_PATH), one map per shape with ``start == goal``.
"""

from __future__ import annotations

import functools
import math

import jax
import numpy as np
import pytest
from backends import BACKENDS
from backends import batched_astar as batched
from draws import random_problems
from reference import DIAGONAL_RULES, HEURISTICS, astar_ref, dijkstra_ref, f32_sum_tolerance

import jaxplan
from jaxplan import Status

WS = (0.0, 0.25, 0.5, 0.75, 1.0)
#: (H, W) -> number of maps: one compile per shape and heuristic, 510 maps in all (fewer of
#: the large ones to keep the file fast). Non-square shapes catch row/col mix-ups.
MAPS = {(8, 8): 120, (16, 16): 110, (24, 40): 90, (32, 32): 80, (48, 20): 70, (64, 64): 40}
SHAPES = tuple(MAPS)
#: h <= c * (true distance): Euclidean, Chebyshev and octile are admissible (c = 1) on the
#: 8-connected grid; Manhattan is not (it overestimates a diagonal step by up to sqrt 2), so
#: with it weighted A* is bounded by max(1, eps * sqrt 2) with eps = (1 - w) / w.
INFLATION = {"euclidean": 1.0, "chebyshev": 1.0, "octile": 1.0, "manhattan": math.sqrt(2.0)}


@functools.cache
def problems(shape, n, seed=0):
    """``n`` random problems of one shape, densities spread over [0, 0.45]; map 0 has
    ``start == goal``. NumPy arrays."""
    seed = 1000 * seed + 7 * shape[0] + shape[1]
    occ, start, goal = random_problems(seed, n, shape, np.linspace(0.0, 0.45, n))
    goal = goal.copy()
    goal[0] = start[0]
    return occ, start, goal


@functools.cache
def reference_cross(shape, heuristic, diagonal="no_corner_cutting", n=None, seed=0):
    """``(refs, opt)``: the heapq reference of every map x every w (``refs[i][j]``) and the
    Dijkstra optimum of every map, computed once per process for both backends."""
    n = MAPS[shape] if n is None else n
    occ, start, goal = problems(shape, n, seed)
    refs = [[astar_ref(occ[i], start[i], goal[i], w, heuristic, diagonal) for w in WS] for i in range(n)]
    opt = [dijkstra_ref(occ[i], start[i], diagonal)[tuple(goal[i])] for i in range(n)]
    return refs, opt


def run_cross(shape, heuristic, diagonal="no_corner_cutting", n=None, seed=0, backend="jax"):
    """Every map x every w in one batched call; returns inputs and NumPy results (n, 5)."""
    n = MAPS[shape] if n is None else n
    occ, start, goal = problems(shape, n, seed)
    h, w = shape
    k = len(WS)
    rep = lambda a: np.repeat(a, k, axis=0)  # noqa: E731
    ws = np.tile(np.array(WS, np.float32), n)
    out = batched(heuristic, diagonal, max_path=h * w, backend=backend)(rep(occ), rep(start), rep(goal), ws)
    out = jax.tree.map(lambda x: np.asarray(x).reshape((n, k) + x.shape[1:]), out)
    return occ, start, goal, out


def assert_same(out, i, j, ref, what):
    found = bool(out.found[i, j])
    assert found == ref.found, what
    assert int(out.expanded[i, j]) == ref.expanded, what
    assert int(out.generated[i, j]) == ref.generated, what
    if ref.found:
        assert int(out.status[i, j]) == Status.OK, what
        assert np.float32(out.cost[i, j]) == np.float32(ref.length), what
        tol = f32_sum_tolerance(len(ref.path) - 1, ref.cost)
        assert abs(float(out.cost[i, j]) - ref.cost) <= tol, what
        n = int(out.path_len[i, j])
        assert out.path[i, j, :n].tolist() == [list(c) for c in ref.path], what
        assert (out.path[i, j, n:] == -1).all(), what
    else:
        assert int(out.status[i, j]) == Status.NO_PATH, what
        assert math.isinf(float(out.cost[i, j])) and int(out.path_len[i, j]) == 0, what


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("heuristic", HEURISTICS)
@pytest.mark.parametrize("shape", SHAPES, ids=lambda s: f"{s[0]}x{s[1]}")
@pytest.mark.slow_unless(  # every heuristic at two sizes, the JAX search once, one big map
    *(f"{n}-{h}-native" for n in ("8x8", "16x16") for h in HEURISTICS),
    "16x16-manhattan-jax",
    "64x64-octile-native",
)
def test_exact_agreement_with_heapq_reference(shape, heuristic, backend):
    occ, start, goal, out = run_cross(shape, heuristic, backend=backend)
    refs, opts = reference_cross(shape, heuristic)
    n_no_path = 0
    for i in range(len(occ)):
        opt = opts[i]
        for j, w in enumerate(WS):
            what = f"map {i} of {shape}, w={w}, {heuristic}, {backend}"
            ref = refs[i][j]
            assert_same(out, i, j, ref, what)
            # completeness; optimality (w >= 0.5, admissible h) and the weighted-A* bound
            assert ref.found == np.isfinite(opt), what
            if not ref.found:
                n_no_path += 1
                continue
            cost = float(out.cost[i, j])
            if w > 0:
                bound = max(1.0, (1 - w) / w * INFLATION[heuristic])
                assert cost <= bound * opt * (1 + 1e-5) + 1e-5, what
                if bound == 1.0:
                    assert cost == pytest.approx(opt, rel=1e-5, abs=1e-5), what
            assert cost >= opt * (1 - 1e-5) - 1e-5, what
    if shape[0] >= 16:
        assert n_no_path > 0, "the sample must contain unreachable goals"


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("diagonal", DIAGONAL_RULES)
@pytest.mark.slow_ids("allow-jax", "no_corner_cutting-jax", "no_squeeze-jax")
def test_diagonal_rules_against_reference(diagonal, backend):
    shape = (20, 28)
    n = 40
    for heuristic in ("octile", "euclidean"):
        occ, start, goal, out = run_cross(shape, heuristic, diagonal, n=n, seed=1, backend=backend)
        refs, opts = reference_cross(shape, heuristic, diagonal, n=n, seed=1)
        for i in range(n):
            opt = opts[i]
            for j, w in enumerate(WS):
                ref = refs[i][j]
                assert_same(out, i, j, ref, f"map {i}, w={w}, {heuristic}, {diagonal}, {backend}")
                if w >= 0.5 and ref.found:  # both heuristics here are admissible
                    assert float(out.cost[i, j]) == pytest.approx(opt, rel=1e-5)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.slow_ids("jax")
def test_diagonal_rules_differ_on_the_corner_case(backend):
    # two diagonal obstacles: the move (0,0)->(1,1) squeezes between them
    occ = np.array([[0, 1, 0], [1, 0, 0], [0, 0, 0]], bool)
    costs = {
        d: float(jaxplan.astar(occ, (0, 0), (1, 1), diagonal=d, backend=backend).cost)
        for d in ("allow", "no_squeeze")
    }
    assert costs["allow"] == pytest.approx(math.sqrt(2))
    assert math.isinf(costs["no_squeeze"])
    occ2 = np.array([[0, 1, 0], [0, 0, 0], [0, 0, 0]], bool)  # one side blocked
    cost = jaxplan.astar(occ2, (0, 0), (1, 1), diagonal="no_squeeze", backend=backend).cost
    assert float(cost) == pytest.approx(math.sqrt(2))
    assert float(jaxplan.astar(occ2, (0, 0), (1, 1), backend=backend).cost) == pytest.approx(2.0)


#: jaxpr traces seen by JAX's own monitoring (one event per traced jit), for the retrace test
_TRACES: list[str] = []
_TRACE_EVENT = "/jax/core/compile/jaxpr_trace_duration"
jax.monitoring.register_event_duration_secs_listener(
    lambda event, _secs, **_: _TRACES.append(event) if event == _TRACE_EVENT else None
)


@pytest.mark.slow
def test_sweep_does_not_retrace():
    shape = (12, 12)
    f = batched("octile", max_path=144)
    occ, start, goal = problems(shape, n=6, seed=2)
    f(occ, start, goal, np.full(6, 0.5, np.float32))
    occ2, start2, goal2 = problems(shape, n=6, seed=3)
    assert not np.array_equal(occ, occ2)
    count, cached = len(_TRACES), f.jitted._cache_size()
    out = f(occ2, start2, goal2, np.linspace(0, 1, 6, dtype=np.float32))
    assert len(_TRACES) == count and f.jitted._cache_size() == cached
    for i, w in enumerate(np.linspace(0, 1, 6, dtype=np.float32)):
        assert int(out.expanded[i]) == astar_ref(occ2[i], start2[i], goal2[i], w, "octile").expanded
    # the unbatched entry point is cached as well
    o = np.zeros((9, 9), bool)
    jaxplan.astar(o, (0, 0), (8, 8), w=0.3).cost.block_until_ready()
    count = len(_TRACES)
    jaxplan.astar(o.copy(), (1, 0), (8, 7), w=0.9).cost.block_until_ready()
    assert len(_TRACES) == count


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.slow_ids("jax")
def test_invalid_inputs_inside_vmap(backend):
    occ = np.zeros((6, 7), bool)
    occ[2, 3] = True
    cases = [  # (start, goal, w)
        ((0, 0), (5, 6), 0.5),  # valid
        ((2, 3), (5, 6), 0.5),  # start on obstacle
        ((0, 0), (2, 3), 0.5),  # goal on obstacle
        ((-1, 0), (5, 6), 0.5),  # start outside
        ((0, 0), (6, 0), 0.5),  # goal outside
        ((0, 0), (5, 7), 0.5),  # goal outside (column)
        ((0, 0), (5, 6), float("nan")),
        ((0, 0), (5, 6), 1.5),
        ((0, 0), (5, 6), -0.1),
    ]
    b = len(cases)
    out = batched("euclidean", backend=backend)(
        np.broadcast_to(occ, (b,) + occ.shape),
        np.array([c[0] for c in cases], np.int32),
        np.array([c[1] for c in cases], np.int32),
        np.array([c[2] for c in cases], np.float32),
    )
    status = np.asarray(out.status)
    assert status[0] == Status.OK and bool(out.found[0])
    assert (status[1:] == Status.INVALID_INPUT).all(), status
    assert not np.asarray(out.found[1:]).any()
    assert np.isinf(np.asarray(out.cost[1:])).all()
    assert (np.asarray(out.path_len[1:]) == 0).all()
    assert (np.asarray(out.generated[1:]) == 0).all()


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(occ=np.zeros((3, 3, 3), bool)), "occ"),
        (dict(occ=np.zeros(5, bool)), "occ"),
        (dict(occ=np.full((4, 4), 2)), "occ"),
        (dict(occ=np.full((4, 4), 0.5)), "occ"),
        (dict(start=(4, 0)), "start"),
        (dict(start=(0, -1)), "start"),
        (dict(start=(1, 1)), "start"),  # obstacle
        (dict(start=(0.5, 1)), "start"),
        (dict(goal=(0, 4)), "goal"),
        (dict(goal=(1, 1)), "goal"),
        (dict(w=1.5), "w"),
        (dict(w=-0.01), "w"),
        (dict(w=float("nan")), "w"),
        (dict(heuristic="diagonal"), "heuristic"),
        (dict(diagonal="sometimes"), "diagonal"),
    ],
)
@pytest.mark.parametrize("backend", BACKENDS)
def test_python_boundary_validation(kwargs, match, backend):
    occ = np.zeros((4, 4), bool)
    occ[1, 1] = True
    args = dict(occ=occ, start=(0, 0), goal=(3, 3))
    args.update(kwargs)
    occ_, start, goal = args.pop("occ"), args.pop("start"), args.pop("goal")
    with pytest.raises(ValueError, match=rf"\b{match}\b"):
        jaxplan.astar(occ_, start, goal, backend=backend, **args)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.slow_ids("jax")
def test_max_expansions_gives_out_of_steps(backend):
    occ = np.zeros((10, 10), bool)
    res = jaxplan.astar(occ, (0, 0), (9, 9), w=1.0, max_expansions=5, backend=backend)
    assert int(res.status) == Status.OUT_OF_STEPS
    assert not bool(res.found) and math.isinf(float(res.cost))
    assert int(res.expanded) == 5
    # the same cap inside vmap, next to a lane that finishes in time
    out = batched("euclidean", max_expansions=5, backend=backend)(
        np.stack([occ, occ]), np.array([[0, 0], [0, 0]]), np.array([[9, 9], [0, 1]]), np.array([1.0, 0.5])
    )
    assert np.asarray(out.status).tolist() == [Status.OUT_OF_STEPS, Status.OK]
    assert float(out.cost[1]) == 1.0


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.slow_ids("jax")
def test_tiny_max_path_gives_path_overflow_with_correct_cost(backend):
    occ = np.zeros((12, 12), bool)
    occ[3:9, 6] = True
    ref = astar_ref(occ, (5, 0), (5, 11), 0.5, "euclidean")
    assert len(ref.path) > 3
    res = jaxplan.astar(occ, (5, 0), (5, 11), max_path=3, backend=backend)
    assert int(res.status) == Status.PATH_OVERFLOW
    assert bool(res.found)
    assert np.float32(res.cost) == np.float32(ref.cost)
    assert int(res.expanded) == ref.expanded
    full = jaxplan.astar(occ, (5, 0), (5, 11), max_path=len(ref.path), backend=backend)
    assert int(full.status) == Status.OK and int(full.path_len) == len(ref.path)
