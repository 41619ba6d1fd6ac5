"""The fusion on cost maps: integrated costs, the path stage held to its tolerance, both backends.

* :func:`jaxplan.path.segment_cost` against an exact rational walk over the cells a segment
  crosses (``fractions``, independent of the float32 code), grid moves against the
  ``"mean"`` rule, the overflow of ``lines``;
* the pruned path and the smoothed trajectory never cost more than ``1 + tolerance`` times
  what they replace, and never enter a lethal cell;
* the native path stage equals the JAX functions bit for bit on cost maps, and a cost map of
  ones gives the binary stage's bits;
* :func:`jaxplan.hybrid.hybrid_plan` with ``cost``: both backends, batched == single, the
  door's errors, ``INVALID_INPUT`` in ``jit``; ``plan_one`` and ``jaxplan plan --costs`` with
  the hybrid and APF planners; the hybrid sweep kind on cost maps.
"""

from __future__ import annotations

import math
import os
from fractions import Fraction

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from backends import NATIVE_OK, needs_native
from draws import office_costmap, random_costs, random_problems
from test_trajectory_native import FIELDS, bits, stages

from jaxplan import apf, grid, hybrid, maps, metrics
from jaxplan import path as jpath
from jaxplan.cli import main
from jaxplan.planner import plan_one
from jaxplan.search import SearchConfig, search_core
from jaxplan.status import Status

# ---------------------------------------------------------------------------------------
# an exact reference of the integrated cost
# ---------------------------------------------------------------------------------------


def exact_segment_cost(cost: np.ndarray, a, b) -> float:
    """The integral of the cell costs along a -> b in rational arithmetic: every crossing with
    a cell boundary k + 1/2, each piece's cell from its exact midpoint."""
    a = [Fraction(float(x)) for x in a]
    b = [Fraction(float(x)) for x in b]
    ts = {Fraction(0), Fraction(1)}
    for ax in (0, 1):
        d = b[ax] - a[ax]
        if d == 0:
            continue
        lo, hi = sorted((a[ax], b[ax]))
        k = math.floor(lo + Fraction(1, 2))
        while Fraction(2 * k + 1, 2) < hi:
            t = (Fraction(2 * k + 1, 2) - a[ax]) / d
            if 0 < t < 1:
                ts.add(t)
            k += 1
    ts = sorted(ts)
    length = math.hypot(float(b[0] - a[0]), float(b[1] - a[1]))
    total = 0.0
    for t0, t1 in zip(ts[:-1], ts[1:]):
        tm = (t0 + t1) / 2
        r = math.floor(a[0] + tm * (b[0] - a[0]) + Fraction(1, 2))
        c = math.floor(a[1] + tm * (b[1] - a[1]) + Fraction(1, 2))
        total += float(t1 - t0) * length * float(cost[r, c])
    return total


def test_segment_cost_equals_the_exact_walk():
    rng = np.random.default_rng(3)
    cost = rng.uniform(1.0, 100.0, (17, 23)).astype(np.float32)
    fn = jax.jit(jax.vmap(lambda a, b: jpath.segment_cost(cost, a, b)))
    pts = np.concatenate(
        [
            rng.integers(0, (17, 23), (200, 2)).astype(np.float32),  # cell centres (shortcuts)
            rng.uniform((-0.5, -0.5), (16.49, 22.49), (200, 2)).astype(np.float32),  # anywhere
        ]
    )
    a, b = pts[:200], pts[200:]
    a = np.concatenate([a, a[:50] + 0.0, b[:50]])
    b = np.concatenate([b, np.minimum(np.round(a[:50]) + 1.0, np.float32([16, 22])), b[:50]])  # and a = b
    got = np.asarray(fn(a, b))
    want = np.array([exact_segment_cost(cost, x, y) for x, y in zip(a, b)])
    np.testing.assert_allclose(got, want, rtol=2e-5, atol=1e-5)
    assert (got[-50:] == 0).all()


def test_grid_moves_cost_the_mean_rule():
    rng = np.random.default_rng(4)
    cost = rng.uniform(1.0, 50.0, (9, 9)).astype(np.float32)
    edges = np.asarray(grid.edge_costs(cost))
    for k, (dr, dc) in enumerate(grid.OFFSETS.tolist()):
        a = np.array([4.0, 4.0], np.float32)
        got = float(jpath.segment_cost(cost, a, a + np.array([dr, dc], np.float32)))
        assert got == pytest.approx(float(edges[4, 4, k]), rel=1e-6)


def test_lines_overflow_and_polyline_cost():
    cost = np.ones((8, 8), np.float32)
    a, b = np.array([0.0, 0.0], np.float32), np.array([0.0, 5.0], np.float32)
    assert float(jpath.segment_cost(cost, a, b)) == 5.0
    assert float(jpath.segment_cost(cost, a, b, lines=4)) == math.inf  # five boundaries
    assert float(jpath.segment_cost(cost, a, b, lines=5)) == 5.0
    pts = np.array([[0.0, 0.0], [0.0, 1.0], [0.0, 2.0], [5.0, 5.0]], np.float32)
    assert float(jpath.polyline_cost(cost, pts, 3)) == 2.0
    assert math.isnan(float(jpath.polyline_cost(cost, pts, 4)))  # a step over a cell is not measured
    c = np.asarray(jpath.move_costs(cost * 3, np.array([[0, 0], [0, 1], [1, 2], [-1, -1]]), 3))
    np.testing.assert_allclose(c, [0.0, 3.0, 3.0 + 3.0 * np.sqrt(2), 3.0 + 3.0 * np.sqrt(2)], rtol=1e-6)


# ---------------------------------------------------------------------------------------
# the path stage on costs
# ---------------------------------------------------------------------------------------


def cost_problems(seed: int, n: int, shape, kind: str, density: float = 0.15, lanes: int = 64):
    """Random maps with costs (lethal cells among them), the searched obstacles (the map's and
    the lethal cells), the costs as the searches read them and the A* paths on them: the
    first ``lanes`` of ``n`` problems whose search found a path (one batch shape, one program)."""
    occ, start, goal = random_problems(seed, n, shape, density)
    cost = random_costs(seed, occ, kind, lethal=0.03)
    ci = grid.cost_inputs(occ, cost)
    obst = np.asarray(ci.obstacles)
    cfg = SearchConfig(heuristic="octile")
    cfg = cfg._replace(max_path=cfg.path_capacity(shape))
    free = ~obst[np.arange(n), start[:, 0], start[:, 1]] & ~obst[np.arange(n), goal[:, 0], goal[:, 1]]
    res = jax.jit(jax.vmap(lambda o, s, g, c: search_core(o, s, g, 0.5, cost=c, config=cfg)))(
        obst, start, goal, ci.cost
    )
    keep = np.nonzero(free & np.asarray(res.found))[0][:lanes]
    assert keep.size == lanes
    return (
        obst[keep],
        np.asarray(ci.cost)[keep],
        np.asarray(res.path)[keep],
        np.asarray(res.path_len)[keep],
    )


@pytest.fixture(scope="module")
def problems():
    return {kind: cost_problems(11 + i, 96, (24, 31), kind) for i, kind in enumerate(("uniform", "inflated"))}


def stage_args(obst, cost, path, plen, tolerance):
    n = len(plen)
    rng = np.random.default_rng(int(plen.sum()))
    clearance = rng.choice(np.float32([0.0, 0.25, 0.5]), n)
    trim = rng.choice(np.float32([0.7, 2.0, 3.5]), n)
    spacing = rng.choice(np.float32([0.3, 0.5, 1.0]), n)
    return (obst, path, plen, clearance, trim, spacing, cost, np.full(n, tolerance, np.float32))


@needs_native
@pytest.mark.parametrize(
    "kind, tolerance",
    [("uniform", 0.0), ("inflated", 0.1)]
    + [pytest.param(*c, marks=pytest.mark.slow) for c in (("uniform", 0.1), ("inflated", 0.0))],
)
def test_native_stage_equals_the_jax_stage_on_costs(problems, kind, tolerance):
    args = stage_args(*problems[kind], tolerance)
    cap = 2 * args[1].shape[1] + 2
    jx, nat = stages(cap, costs=True)
    a = dict(zip(FIELDS, jax.tree.map(np.asarray, jx(*args))))
    b = dict(zip(FIELDS, jax.tree.map(np.asarray, nat(*args))))
    for name in FIELDS:
        bad = np.nonzero((bits(a[name]) != bits(b[name])).reshape(len(args[2]), -1).any(axis=1))[0]
        assert bad.size == 0, f"{name}: {bad.size} lanes differ, first {bad[:5].tolist()}"
    turns = np.maximum(a["n_nodes"] - 2, 0)
    assert (a["n_sharp"] > 0).any() and (a["n_sharp"] < turns).any()


@pytest.mark.slow
@pytest.mark.parametrize("tolerance", (0.0, 0.1))
def test_stage_never_costs_more_than_its_tolerance(problems, tolerance):
    obst, cost, path, plen = problems["inflated"]
    args = stage_args(obst, cost, path, plen, tolerance)
    cap = 2 * path.shape[1] + 2
    jx, _ = stages(cap, costs=True)
    out = dict(zip(FIELDS, jax.tree.map(np.asarray, jx(*args))))
    grid_cost = np.asarray(jax.vmap(jpath.move_costs)(cost, path, plen))[:, -1]
    nodes = out["nodes"].astype(np.float32)
    pruned = np.asarray(
        jax.vmap(lambda c, p, n: jpath.polyline_cost(c, p, n, lines=max(cost.shape[1:])))(
            cost, nodes, out["n_nodes"]
        )
    )
    factor = 1.0 + tolerance
    assert np.isfinite(pruned).all()  # no shortcut through a lethal cell
    assert (pruned <= factor * grid_cost * (1 + 1e-5)).all()
    assert (pruned < grid_cost * (1 - 1e-3)).any()  # shortcuts were taken
    traj = np.asarray(jax.vmap(jpath.polyline_cost)(cost, out["points"], out["n_points"]))
    fine = args[5] <= 1.0  # spacing within a cell: the trajectory's cost is measured
    assert np.isfinite(traj[fine]).all()
    # the turn curves replace A -> node -> C by at most factor times its cost; the trajectory
    # points sample the curve, so allow their chords a little
    assert (traj[fine] <= factor * pruned[fine] * (1 + 1e-3)).all()


@pytest.mark.slow
def test_binary_costs_give_the_binary_stage(problems):
    """On a cost map of ones the cost tests never refuse what the binary stage takes, once the
    tolerance is above the rounding of the integrals (at 0, a turn whose sampled curve costs
    its straight legs to within rounding may stay sharp: one of these 64 lanes)."""
    obst, cost, path, plen = problems["uniform"]
    args = stage_args(obst, np.ones_like(cost), path, plen, 1e-4)
    cap = 2 * path.shape[1] + 2
    for k in (0, 1) if NATIVE_OK else (0,):  # the JAX stage, the kernel where installed
        a = jax.tree.map(np.asarray, stages(cap, costs=True)[k](*args))
        b = jax.tree.map(np.asarray, stages(cap)[k](*args[:6]))
        for name, x, y in zip(FIELDS, a, b):
            assert (bits(x) == bits(y)).all(), name


# ---------------------------------------------------------------------------------------
# the fusion, the planners and the sweep on costs
# ---------------------------------------------------------------------------------------


def fusion_set(n=24, shape=(20, 26)):
    occ, start, goal = random_problems(5, n, shape, 0.12)
    layer = np.asarray(jax.vmap(lambda o: maps.inflation(o, 4.0, 0.5, 0.0, max_radius=8))(occ))
    cost = np.array(maps.cell_costs(layer, 6.0))
    cost[:, 0, :] = np.inf  # a lethal row on every map's border
    free = ~(np.isinf(cost) | occ)
    ok = free[np.arange(n), start[:, 0], start[:, 1]] & free[np.arange(n), goal[:, 0], goal[:, 1]]
    return occ[ok], start[ok], goal[ok], cost[ok]


FUSION = hybrid.HybridConfig(apf=apf.APFConfig(max_steps=600), cost_tolerance=0.05)


@pytest.mark.slow
@needs_native
def test_hybrid_on_costs_backends_and_batches_agree():
    occ, start, goal, cost = fusion_set()
    p = hybrid.default_params()
    out = {}
    for b in ("native", "jax"):
        cfg = FUSION._replace(backend=b)
        out[b] = jax.jit(
            jax.vmap(lambda o, s, g, c, cfg=cfg: hybrid.hybrid_plan(o, s, g, p, config=cfg, cost=c))
        )(occ, start, goal, cost)
    same = jax.tree.map(
        lambda x, y: np.array_equal(np.asarray(x), np.asarray(y), equal_nan=True), *out.values()
    )
    assert all(jax.tree.leaves(same)), same
    r = out["native"]
    assert (np.asarray(r.search_status) == Status.OK).all()
    one = hybrid.hybrid_plan(occ[3], start[3], goal[3], p, config=FUSION, cost=cost[3])
    for x, y in zip(jax.tree.leaves(one), jax.tree.leaves(r)):
        assert np.array_equal(np.asarray(x), np.asarray(y)[3], equal_nan=True)
    # lethal cells are obstacles of the search and the rollout
    cells = np.asarray(r.search_path)
    lethal = np.isinf(cost)[
        np.arange(len(cost))[:, None], np.maximum(cells[..., 0], 0), np.maximum(cells[..., 1], 0)
    ]
    assert not (lethal & (cells[..., 0] >= 0)).any()
    assert (np.asarray(r.search_occ)[:, 0, :]).all()


def test_hybrid_on_costs_door_and_traced_errors():
    occ, start, goal, cost = fusion_set(8)
    p = hybrid.default_params()
    with pytest.raises(ValueError, match="start"):
        hybrid.hybrid_plan(occ[0], (0, 3), goal[0], p, cost=cost[0])  # on the lethal border
    with pytest.raises(ValueError, match="cost"):
        hybrid.hybrid_plan(occ[0], start[0], goal[0], p, cost=-cost[0])
    with pytest.raises(ValueError, match="cost_tolerance"):
        hybrid.hybrid_plan(
            occ[0], start[0], goal[0], p, config=FUSION._replace(cost_tolerance=-1.0), cost=cost[0]
        )
    with pytest.raises(ValueError, match="global"):
        hybrid.hybrid_plan(
            occ[0], start[0], goal[0], p, config=FUSION._replace(smoothing="global"), cost=cost[0]
        )
    bad = cost[0].copy()
    bad[5, 5] = np.nan
    r = jax.jit(lambda c: hybrid.hybrid_plan(occ[0], start[0], goal[0], p, config=FUSION, cost=c))(bad)
    assert int(r.status) == Status.INVALID_INPUT and int(r.rollout.steps) == 0


@pytest.mark.slow
def test_cost_of_ones_gives_the_binary_fusion():
    occ, start, goal, _ = fusion_set(12)
    p = hybrid.default_params()
    cfg = FUSION._replace(close_concave=False)
    f = jax.jit(jax.vmap(lambda o, s, g, c: hybrid.hybrid_plan(o, s, g, p, config=cfg, cost=c)))
    a = f(occ, start, goal, np.ones(occ.shape, np.float32))
    b = jax.jit(jax.vmap(lambda o, s, g: hybrid.hybrid_plan(o, s, g, p, config=cfg)))(occ, start, goal)
    for name in hybrid.HybridResult._fields:
        if name != "search_cost":  # a running sum of moves against the length rounded once
            assert jax.tree.all(jax.tree.map(np.array_equal, getattr(a, name), getattr(b, name))), name
    np.testing.assert_allclose(np.asarray(a.search_cost), np.asarray(b.search_cost), rtol=1e-5)


@pytest.mark.slow
def test_plan_metrics_report_the_trajectory_cost():
    occ, start, goal, cost = fusion_set(6)
    p = hybrid.default_params()
    r = hybrid.hybrid_plan(occ[1], start[1], goal[1], p, config=FUSION, cost=cost[1])
    m = metrics.plan_metrics(occ[1], r, cost=cost[1])
    want = jpath.polyline_cost(cost[1], r.traj_points, r.n_traj)
    assert float(m["traj_cost"]) == float(want) and float(want) >= float(m["traj_length"])
    assert "traj_cost" not in metrics.plan_metrics(occ[1], r)


@pytest.mark.parametrize("planner", (pytest.param("hybrid", marks=pytest.mark.slow), "apf"))
def test_plan_one_on_costs(planner):
    occ = np.zeros((24, 32), bool)
    occ[4:20, 14] = True
    cost = np.asarray(maps.cell_costs(maps.inflation(jnp.asarray(occ), 6.0, 0.5, 1.0), 6.0))
    start, goal = (12, 3), (12, 28)
    if planner == "apf":
        start, goal = (12.0, 3.0), (12.0, 28.0)
    rep = plan_one(occ, start, goal, planner=planner, cost=cost)
    assert rep.costs is not None and math.isfinite(rep.metrics["integrated_cost"])
    assert rep.metrics["integrated_cost"] >= rep.metrics["length"]  # every cell costs >= 1
    if planner == "hybrid":
        assert rep.status == Status.OK and rep.metrics["traj_cost"] <= rep.metrics["search_cost"] * 1.001
        assert rep.cost == pytest.approx(float(jax.jit(lambda: search_core(
            np.isinf(cost) | occ, jnp.array(start), jnp.array(goal), 0.5, cost=cost,
            config=SearchConfig(max_path=FUSION.search.path_capacity(occ.shape)),
        ).cost)()))  # fmt: skip
    with pytest.raises(ValueError, match="'mean' rule"):
        plan_one(occ, (12, 3), (12, 28), planner="replan", cost=cost, cost_rule="entered")


def test_cli_plan_costs_with_the_fusion(tmp_path, capsys):
    _, path = office_costmap(tmp_path)
    args = ["plan", path, "--start", "12", "3", "--goal", "12", "28", "--costs", "--cost-scale", "6"]
    fig = str(tmp_path / "hybrid.png")
    assert main([*args, "--planner", "hybrid", "--out", fig]) == 0
    out = capsys.readouterr().out
    assert "status=OK planner=hybrid" in out and "traj_cost=" in out and "integrated_cost=" in out
    assert main([*args, "--planner", "dwa"]) == 0
    out = capsys.readouterr().out
    assert "status=OK planner=dwa" in out and "integrated_cost=" in out


@pytest.mark.slow
def test_hybrid_sweep_kind_on_costs():
    from jaxplan.sweep._kinds import check_spec

    static = {"costs": "inflation", "max_steps": 400}
    kind = check_spec("hybrid", {"cost_scale": [0.0, 8.0], "k_att": [0.5]}, static)
    fn = kind.build(static, {})
    occ, start, goal = random_problems(9, 4, (20, 20), 0.12)
    f = jax.jit(jax.vmap(lambda o, s, g, a: fn(o, s, g, {"cost_scale": a}, {"k_att": jnp.float32([0.5, 1.0])}),
                         (0, 0, 0, None)))  # fmt: skip
    rows = f(occ, start, goal, jnp.float32(8.0))
    assert f._cache_size() == 1
    f(occ, start, goal, jnp.float32(2.0))
    assert f._cache_size() == 1  # a new scale does not recompile
    cost = np.asarray(
        jax.vmap(lambda o: maps.cell_costs(maps.inflation(o, 5.0, 0.5, 0.0, max_radius=10), 8.0))(occ)
    )
    cfg = hybrid.HybridConfig(
        apf=apf.APFConfig(max_steps=400, record="none", rho0_max=apf.APFConfig().rho0_max)
    )
    for i in range(4):
        pl = hybrid.prepare(occ[i], start[i], goal[i], hybrid.default_params(), config=cfg, cost=cost[i])
        assert float(rows["search_cost"][i, 0]) == float(pl.search_cost)
        assert float(rows["traj_cost"][i, 0]) == float(
            jpath.polyline_cost(cost[i], pl.traj_points, pl.n_traj)
        )
    with pytest.raises(ValueError, match="close_concave"):
        check_spec("hybrid", {"cost_scale": [1.0]}, {"costs": "inflation", "close_concave": True})
    with pytest.raises(ValueError, match="need the static option costs"):
        check_spec("hybrid", {"cost_scale": [1.0]}, {})


@pytest.mark.slow
@pytest.mark.parametrize("planner", ("replan", "dwa"))
def test_baselines_on_costs(planner):
    from jaxplan import baselines

    occ, start, goal, cost = fusion_set(10)
    if planner == "replan":
        p, cfg, run = (
            baselines.replan_defaults(),
            baselines.ReplanConfig(max_steps=500),
            baselines.replan_rollout,
        )
    else:
        p, cfg, run = baselines.dwa_defaults(), baselines.DWAConfig(max_steps=500), baselines.dwa_rollout
    me, ms = apf.no_moving()
    f = jax.jit(jax.vmap(lambda o, s, g, c: run(o, s, g, p, me, ms, config=cfg, cost=c)))
    r = f(occ, start, goal, cost)
    assert (np.asarray(r.search_status) == Status.OK).all()
    want = jax.vmap(lambda o, s, g, c: search_core(
        o | jnp.isinf(c), s, g, 0.5, cost=c, config=SearchConfig(max_path=cfg.max_path or 4 * sum(occ.shape[1:]))
    ).cost)(occ, start, goal, cost)  # fmt: skip
    np.testing.assert_array_equal(np.asarray(r.search_cost), np.asarray(want))  # the first A* on the costs
    single = (baselines.replan_plan if planner == "replan" else baselines.dwa_plan)(
        occ[2], start[2], goal[2], p, config=cfg, cost=cost[2]
    )
    for x, y in zip(jax.tree.leaves(single), jax.tree.leaves(r)):
        assert np.array_equal(np.asarray(x), np.asarray(y)[2], equal_nan=True)
    ones = f(occ, start, goal, np.ones_like(cost))
    binary = jax.jit(jax.vmap(lambda o, s, g: run(o, s, g, p, me, ms, config=cfg)))(occ, start, goal)
    assert np.array_equal(np.asarray(ones.rollout.traj), np.asarray(binary.rollout.traj))


@pytest.mark.slow
def test_cli_scen_costs(tmp_path, capsys):
    from jaxplan.cli import input_path

    occ = maps.read_map(input_path("sample:arena"))
    layer = np.asarray(maps.inflation(jnp.asarray(occ), 4.0, 0.5, 0.0))
    costmap = str(tmp_path / "arena.yaml")
    maps.write_costmap(costmap, layer, 1.0)
    out_csv = tmp_path / "c.csv"
    args = ["scen", costmap, "sample:arena", "--out", str(out_csv), "--quiet", "--costs", "--cost-scale", "8"]
    assert main(args) == 0
    assert "mismatches=0" in capsys.readouterr().out
    rows = np.genfromtxt(out_csv, delimiter=",", names=True)
    scen = maps.read_scen(input_path("sample:arena", "scen"))
    cost = np.asarray(maps.cell_costs(maps.read_costmap(costmap).layer, 8.0))
    for i in (0, 37, 159):  # the column holds each query's A* cost on the costs
        want = jaxplan_astar_cost(cost, scen.start_rc[i], scen.goal_rc[i])
        assert rows["cost"][i] == pytest.approx(want, rel=1e-7)
    assert (rows["cost"] >= rows["optimal"] - 1e-4).all()  # every cell costs at least 1
    assert main([*args[:-2], "--refill", "on"]) == 2
    assert "--refill on" in capsys.readouterr().err


def jaxplan_astar_cost(cost, start, goal) -> float:
    import jaxplan

    return float(jaxplan.astar(np.isinf(cost), tuple(start), tuple(goal), cost=cost, heuristic="octile").cost)


@pytest.mark.slow
def test_a_cost_sweep_row_replays_on_its_costs(tmp_path):
    from jaxplan import sweep

    spec = sweep.SweepSpec(
        "hybrid", 3, 16, 0.15, 2, {"cost_scale": [0.0, 6.0]}, static={"costs": "inflation", "max_steps": 300}
    )
    sweep.run_sweep(spec, str(tmp_path), progress=False, load=False)
    rp = sweep.replay(str(tmp_path), 3)  # map 1, cost_scale 6
    assert rp.reproduced and rp.costs is not None
    cfg = hybrid.HybridConfig(apf=apf.APFConfig(max_steps=300, record="none"))
    pl = hybrid.prepare(rp.occ, rp.start, rp.goal, hybrid.default_params(), config=cfg, cost=rp.costs)
    np.testing.assert_array_equal(rp.path, np.asarray(pl.search_path)[: int(pl.search_path_len)])
    assert float(rp.rerun["traj_cost"]) == float(jpath.polyline_cost(rp.costs, pl.traj_points, pl.n_traj))
    files = sweep.draw(rp, str(tmp_path / "row.png"))
    assert os.path.getsize(files[0]) > 0
