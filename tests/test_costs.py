"""Exact A* on cost maps (jaxplan.grid's cost model) against the independent references.

* every field equal to the plain-Python heapq A* on costs (tests/reference.py), both rules,
  every heuristic, several weights, both backends;
* the costs of ``w = 0.5`` searches equal to scipy's Dijkstra on the same weighted graph to
  float32 rounding, on three kinds of random cost maps (uniform, smooth terrain, an inflation
  layer; costs 1-100 and lethal cells), both backends bit for bit: a fast slice here, the
  1,000 maps of 20 x 20 to 256 x 256 behind the slow mark;
* binary maps are the cost map of ones: the same search, bit for bit;
* invalid costs refused at the door and ``INVALID_INPUT`` inside ``jit``;
* a swept cost scale under ``vmap`` compiles once.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from backends import BACKENDS, NATIVE_OK, needs_native
from draws import COST_KINDS, random_costs, random_problems
from reference import astar_ref, dijkstra_ref, f32_sum_tolerance, move_graph

import jaxplan
from jaxplan import grid
from jaxplan.search import plan_batch
from jaxplan.status import Status


def _problems(seed, n, shape, kind, density=0.2):
    """``(occ, cost, start, goal)``: random maps, cost maps of ``kind`` with start and goal
    on finite costs."""
    occ, s, g = random_problems(seed, n, shape, density)
    cost = random_costs(seed + 1, occ, kind)
    lanes = np.arange(n)
    for cells in (s, g):
        c = cost[lanes, cells[:, 0], cells[:, 1]]
        cost[lanes, cells[:, 0], cells[:, 1]] = np.where(np.isinf(c), 50.0, c)
    return occ, cost, s, g


def _vmapped(backend, rule="mean", heuristic="euclidean"):
    def one(o, c, s, g, w):
        return jaxplan.astar(o, s, g, w, cost=c, cost_rule=rule, heuristic=heuristic, backend=backend)

    return jax.jit(jax.vmap(one))


HEAPQ_CASES = [
    ("uniform", (17, 23), "euclidean"),
    ("terrain", (12, 9), "octile"),
    ("inflated", (20, 14), "manhattan"),
    ("uniform", (8, 26), "chebyshev"),
]


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("rule", grid.COST_RULES)
@pytest.mark.parametrize(
    "cases", [HEAPQ_CASES[:2], HEAPQ_CASES[2:]], ids=["euclid-octile", "manhattan-chebyshev"]
)
@pytest.mark.slow_ids(
    "euclid-octile-entered-jax",
    "euclid-octile-entered-native",
    "manhattan-chebyshev-mean-jax",
    "manhattan-chebyshev-entered-jax",
    "manhattan-chebyshev-mean-native",
    "manhattan-chebyshev-entered-native",
)
def test_matches_heapq_reference(backend, rule, cases):
    w = np.array([0.5, 0.8, 1.0, 0.3], np.float32)
    for i, (kind, shape, heur) in enumerate(cases):
        occ, cost, s, g = _problems(100 + i, 4, shape, kind)
        res = jax.tree.map(np.asarray, _vmapped(backend, rule, heur)(occ, cost, s, g, w))
        for j in range(4):
            ref = astar_ref(occ[j], s[j], g[j], w[j], heur, cost=cost[j], cost_rule=rule)
            case = (kind, shape, heur, w[j])
            assert bool(res.found[j]) == ref.found, case
            assert int(res.expanded[j]) == ref.expanded and int(res.generated[j]) == ref.generated, case
            if ref.found:
                assert np.float32(res.cost[j]) == np.float32(ref.cost), case  # the float32 g, bit for bit
                n = int(res.path_len[j])
                assert [tuple(p) for p in res.path[j, :n].tolist()] == ref.path, case
            else:
                assert int(res.status[j]) == Status.NO_PATH and np.isinf(res.cost[j]), case


def _check_dijkstra(occ, cost, s, g, rule, res):
    """Each lane's cost equals the float64 Dijkstra optimum to float32 rounding."""
    for i in range(len(occ)):
        d = dijkstra_ref(occ[i], s[i], graph=move_graph(occ[i], cost=cost[i], cost_rule=rule))[
            g[i][0], g[i][1]
        ]
        if np.isinf(d):
            assert int(res.status[i]) == Status.NO_PATH, i
            continue
        assert int(res.status[i]) == Status.OK, i
        n_moves = int(res.path_len[i]) - 1
        # each move's cost carries up to three roundings, each sum one more
        tol = f32_sum_tolerance(3 * n_moves + 3, d)
        assert abs(float(res.cost[i]) - d) <= tol, (i, float(res.cost[i]), d)


def _dijkstra_case(seed, n, shape, kind, rule, heuristic):
    occ, cost, s, g = _problems(seed, n, shape, kind)
    w = np.full(n, 0.5, np.float32)
    out = {}
    for backend in ("jax", "native") if NATIVE_OK else ("jax",):
        res = jax.tree.map(np.asarray, _vmapped(backend, rule, heuristic)(occ, cost, s, g, w))
        _check_dijkstra(occ, cost, s, g, rule, res)
        out[backend] = res
    if "native" in out:
        for name, a, b in zip(out["jax"]._fields, out["jax"], out["native"]):
            np.testing.assert_array_equal(a, b, err_msg=name)


@pytest.mark.parametrize("kind", COST_KINDS)
def test_dijkstra_optimal_both_backends(kind):
    rule = "mean" if kind != "terrain" else "entered"
    _dijkstra_case(11, 24, (20, 20), kind, rule, "euclidean")


@pytest.mark.slow
def test_dijkstra_thousand_maps():
    """1,000 random weighted maps, 20 x 20 to 256 x 256, three kinds, both rules."""
    sizes = [((20, 20), 400), ((48, 64), 300), ((128, 128), 200), ((256, 256), 100)]
    seed = 1000
    for shape, n in sizes:
        for k, kind in enumerate(COST_KINDS):
            m = n // 3 + (1 if k < n % 3 else 0)
            rule = grid.COST_RULES[k % 2]
            _dijkstra_case(seed, m, shape, kind, rule, ("euclidean", "octile")[seed % 2])
            seed += 1


@pytest.mark.parametrize("backend", BACKENDS)
def test_binary_map_is_the_cost_map_of_ones(backend):
    occ, s, g = random_problems(3, 16, (24, 24), 0.25)
    w = np.linspace(0.3, 1.0, 16).astype(np.float32)
    ones = np.ones_like(occ, np.float32)
    plain = jax.jit(jax.vmap(lambda o, s, g, w: jaxplan.astar(o, s, g, w, backend=backend)))(occ, s, g, w)
    weighted = _vmapped(backend)(occ, ones, s, g, w)
    for name in ("found", "status", "path", "path_len", "expanded", "generated", "steps", "closed", "opened"):
        np.testing.assert_array_equal(getattr(plain, name), getattr(weighted, name), err_msg=name)
    # cost: the float32 running sum on a cost map, the length rounded once on a binary map
    ok = np.asarray(plain.found)
    diff = np.abs(np.asarray(plain.cost)[ok] - np.asarray(weighted.cost)[ok])
    tol = [
        f32_sum_tolerance(int(n), float(c))
        for n, c in zip(np.asarray(plain.path_len)[ok], np.asarray(plain.cost)[ok])
    ]
    assert np.all(diff <= np.asarray(tol))


@pytest.mark.parametrize("backend", BACKENDS)
def test_invalid_costs_inside_jit(backend):
    occ, cost, s, g = _problems(5, 4, (10, 10), "uniform")
    cost[1, 3, 3] = np.nan
    cost[2, 0, 0] = -1.0
    cost[3, s[3][0], s[3][1]] = np.inf  # the start on a lethal cell
    res = _vmapped(backend)(occ, cost, s, g, np.full(4, 0.5, np.float32))
    assert int(res.status[0]) in (Status.OK, Status.NO_PATH)
    assert [int(x) for x in res.status[1:]] == [Status.INVALID_INPUT] * 3


def test_invalid_costs_at_the_door():
    occ = np.zeros((5, 5), bool)
    cost = np.ones((5, 5), np.float32)
    with pytest.raises(ValueError, match="shape"):
        jaxplan.astar(occ, (0, 0), (4, 4), cost=np.ones((5, 4)))
    bad = cost.copy()
    bad[2, 3] = np.nan
    with pytest.raises(ValueError, match=r"cost must be >= 0 .*row 2, col 3"):
        jaxplan.astar(occ, (0, 0), (4, 4), cost=bad)
    lethal = cost.copy()
    lethal[4, 4] = np.inf
    with pytest.raises(ValueError, match="goal"):
        jaxplan.astar(occ, (0, 0), (4, 4), cost=lethal)
    with pytest.raises(ValueError, match="cost_rule"):
        jaxplan.astar(occ, (0, 0), (4, 4), cost=cost, cost_rule="max")
    with pytest.raises(ValueError, match="cost maps need mode 'exact'"):
        plan_batch(occ, [[0, 0]], [[4, 4]], cost=cost, mode="bf")
    with pytest.raises(ValueError, match=r"cost must be one \(H, W\) cost map"):
        plan_batch(occ, [[0, 0]] * 2, [[4, 4]] * 2, cost=np.ones((3, 5, 5)))


def test_lethal_cells_are_walls():
    occ = np.zeros((5, 7), bool)
    cost = np.ones((5, 7), np.float32)
    cost[:4, 3] = np.inf  # a lethal wall with a gap at the bottom
    res = jaxplan.astar(occ, (0, 0), (0, 6), cost=cost, heuristic="octile")
    path = np.asarray(res.path[: int(res.path_len)])
    assert int(res.status) == Status.OK and np.all(np.isfinite(cost[path[:, 0], path[:, 1]]))
    assert (4, 3) in [tuple(p) for p in path.tolist()]


def test_costs_steer_the_path():
    """A cheap corridor around a costly middle: the path takes the corridor."""
    cost = np.full((7, 7), 10.0, np.float32)
    cost[0, :] = cost[:, 0] = cost[6, :] = cost[:, 6] = 1.0
    res = jaxplan.astar(np.zeros((7, 7), bool), (3, 0), (3, 6), cost=cost)
    path = np.asarray(res.path[: int(res.path_len)])
    assert np.all(cost[path[:, 0], path[:, 1]] == 1.0)
    assert float(res.cost) == pytest.approx(8 + 2 * np.sqrt(2))  # round the corners diagonally


def test_cost_scale_sweep_compiles_once():
    occ, cost, s, g = _problems(9, 1, (16, 16), "terrain")
    raw = (cost[0] - 1.0) / 99.0  # [0, 1], inf lethal
    lethal = np.isinf(raw)
    raw[lethal] = 0.0

    def scaled(a):
        c = jnp.where(lethal, jnp.inf, 1.0 + a * raw)
        return jaxplan.astar(occ[0], s[0], g[0], cost=c, backend="jax").cost

    fn = jax.jit(jax.vmap(scaled))
    c1 = np.asarray(fn(jnp.linspace(0.0, 10.0, 8)))
    c2 = np.asarray(fn(jnp.linspace(20.0, 30.0, 8)))
    assert fn._cache_size() == 1
    assert np.all(np.isfinite(c1))
    assert float(c1[0]) == pytest.approx(float(jaxplan.astar(occ[0] | lethal, s[0], g[0]).cost), rel=1e-6)
    assert np.all(np.diff(c1) > 0) and c2[0] > c1[-1]  # a higher scale costs more (no free path)


@pytest.mark.parametrize("shared_cost", [True, False])
@needs_native
def test_plan_batch_backends_agree(shared_cost):
    occ, cost, s, g = _problems(21, 40, (32, 32), "inflated")
    cmaps = cost[0] if shared_cost else cost
    occ0 = occ[0]
    if shared_cost:  # start and goal of every query on a finite cost of the shared map
        bad = np.isinf(cmaps[s[:, 0], s[:, 1]]) | np.isinf(cmaps[g[:, 0], g[:, 1]])
        s, g = s[~bad], g[~bad]
    rj = plan_batch(occ0, s, g, 0.5, cost=cmaps, backend="jax", chunk=16)
    rn = plan_batch(occ0, s, g, 0.5, cost=cmaps, backend="native")
    for name in ("found", "status", "cost", "path", "path_len"):
        np.testing.assert_array_equal(getattr(rj, name), getattr(rn, name), err_msg=name)
    ok = rn.status == Status.OK
    assert ok.sum() >= len(s) // 2
    for i in np.flatnonzero(ok)[:8]:
        c = cmaps if shared_cost else cmaps[i]
        d = dijkstra_ref(occ0, s[i], cost=c)[g[i][0], g[i][1]]
        assert abs(float(rn.cost[i]) - d) <= f32_sum_tolerance(3 * int(rn.path_len[i]), d)


def test_edge_costs_table():
    cost = jnp.array([[1.0, 2.0], [4.0, jnp.inf]])
    e = np.asarray(grid.edge_costs(cost))
    k_e, k_s, k_se = 1, 2, 5  # east, south, south-east in grid.OFFSETS
    assert grid.OFFSETS[k_e].tolist() == [0, 1] and grid.OFFSETS[k_se].tolist() == [1, 1]
    assert e[0, 0, k_e] == np.float32(1.5) and e[0, 0, k_s] == np.float32(2.5)
    assert np.isinf(e[0, 0, k_se])  # into a lethal cell
    assert np.isinf(e[0, 1, k_e])  # off the map
    entered = np.asarray(grid.edge_costs(cost, "entered"))
    assert entered[1, 0, 0] == np.float32(1.0)  # north from (1, 0) enters (0, 0)
    assert entered[0, 1, 6] == np.float32(4.0) * np.float32(grid.SQRT2)  # south-west enters (1, 0)


def test_sweep_over_cost_parameters(tmp_path):
    from jaxplan.maps import cell_costs, inflation
    from jaxplan.sweep import SweepSpec, problems_for, run_sweep

    spec = SweepSpec(
        "astar",
        n_maps=6,
        size=16,
        density=0.2,
        seed=5,
        params={"cost_scale": [0.0, 2.0, 8.0], "inflation_radius": [1.5, 4.0]},
        static={"costs": "inflation", "max_inflation": 6},
        chunk=3,
    )
    out = run_sweep(spec, str(tmp_path / "s"), progress=False)
    assert out["complete"] and out["cost"].shape == (6, 6) and "length" in out
    occ, start, goal = problems_for(spec, np.arange(6))

    @jax.jit
    def direct(o, s, g, radius, scale):  # the sweep's row, written out independently of the runner
        return jaxplan.astar(o, s, g, cost=cell_costs(inflation(o, radius, 0.5, 0.0, max_radius=6), scale))

    for i in range(6):
        for j, combo in enumerate(out["combos"]):
            res = direct(occ[i], start[i], goal[i], combo["inflation_radius"], combo["cost_scale"])
            assert int(res.status) == out["status"][i, j] and int(res.expanded) == out["expanded"][i, j]
            if bool(res.found):
                assert np.float32(res.cost) == np.float32(out["cost"][i, j])
    found = out["found"].all(axis=1)
    assert found.any()
    # a higher cost scale never lowers the optimal cost (same radius)
    c = out["cost"][found]
    assert np.all(c[:, 2:4] >= c[:, 0:2] - 1e-4) and np.all(c[:, 4:6] >= c[:, 2:4] - 1e-4)


def test_sweep_cost_options_checked():
    from jaxplan.sweep import SweepSpec, run_sweep

    def spec(params, static):
        return SweepSpec("astar", n_maps=2, size=8, density=0.2, seed=0, params=params, static=static)

    with pytest.raises(ValueError, match="need the static option costs"):
        run_sweep(spec({"cost_scale": [1.0]}, {}), "/nonexistent/never", progress=False)
    with pytest.raises(ValueError, match=r"inflation_radius must be in \[0, max_inflation = 3\]"):
        run_sweep(
            spec({"inflation_radius": [4.0]}, {"costs": "inflation", "max_inflation": 3}),
            "/nonexistent/never",
        )
    with pytest.raises(ValueError, match="costs must be one of"):
        run_sweep(spec({"w": [0.5]}, {"costs": "terrain"}), "/nonexistent/never")
