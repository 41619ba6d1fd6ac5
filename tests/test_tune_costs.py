"""Tuning on cost maps: the problems' costs, the executed trajectories' integrated cost in the
real evaluation, the ``objective="cost"`` ranking of every method, the surrogate's cost term
(against a NumPy sum over its path and against central differences) and ``jaxplan tune
--costs``.

Small maps (10 x 10) and short runs keep the default slice cheap; the rest is ``slow``.
"""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxplan import apf, hybrid, maps, metrics, tune
from jaxplan.status import Status

SIZE = 10
COSTS = {"cost_scale": 8.0, "inflation_radius": 3.0}
SETTINGS = tune.TuneSettings(size=SIZE, density=0.15, costs=COSTS, objective="cost", max_steps=600)


@pytest.fixture(scope="module")
def problems():
    return tune.make_problems(SETTINGS, "train", 8)


@pytest.mark.slow
def test_problems_carry_the_sweeps_inflation_costs(problems):
    """Each problem's costs are 1 + cost_scale x the nav2 inflation layer of its map (the
    other options at the sweep's defaults), and its plan is the fusion's search and smoothing
    on those costs."""
    opts = SETTINGS.cost_options()
    assert opts["inflation_decay"] == 0.5 and opts["max_inflation"] == 10
    layer = jax.vmap(lambda o: maps.inflation(o, 3.0, 0.5, 0.0, max_radius=10))(problems.occ)
    np.testing.assert_array_equal(np.asarray(problems.cost), np.asarray(maps.cell_costs(layer, 8.0)))
    assert problems.has_costs
    cfg = tune._settings.prepare_config(SETTINGS)
    for i in range(2):
        ref = hybrid.prepare(
            problems.occ[i], problems.start[i], problems.goal[i], hybrid.default_params(), config=cfg,
            cost=problems.cost[i],
        )  # fmt: skip
        np.testing.assert_array_equal(np.asarray(ref.traj_points), np.asarray(problems.plan.traj_points[i]))
    binary = tune.make_problems(SETTINGS._replace(costs={}, objective="length"), "train", 4)
    assert binary.cost.shape == (binary.occ.shape[0], 0, 0) and not binary.has_costs


@pytest.mark.slow  # the default suite's time: the CLI, settings and surrogate tests stay in it
def test_evaluation_measures_the_executed_trajectorys_cost(problems):
    """On cost maps the evaluation's ``cost`` is the integrated cost of the trajectory the
    fusion executed (the recorded rollout of hybrid.follow on the costs), and recording it
    changes nothing else: status, steps and length equal a rollout without a record."""
    p = apf.default_params(k_att=40.0, k_rep=2.5)
    ev = tune.evaluate(problems, p, config=tune.hybrid_config(SETTINGS))
    assert set(ev) == set(tune._evaluation.EVAL_FIELDS) | {"cost"}
    full = hybrid.HybridConfig(apf=apf.APFConfig(max_steps=600, record="full"))
    none = hybrid.HybridConfig(apf=apf.APFConfig(max_steps=600, record="none"))
    for i in range(3):
        plan = jax.tree.map(lambda x, i=i: x[i], problems.plan)
        args = (problems.occ[i], problems.start[i], problems.goal[i], plan, p)
        ro = hybrid.follow(*args, config=full, cost=problems.cost[i])
        bare = hybrid.follow(*args, config=none, cost=problems.cost[i])
        want = float(metrics.trajectory_cost(problems.cost[i], ro.traj, ro.n_points))
        assert ev["cost"][i] == pytest.approx(want, rel=1e-6)
        assert int(bare.steps) == ev["steps"][i] and float(bare.length) == pytest.approx(ev["length"][i])
    ok = ev["status"] == Status.OK
    assert ok.any()
    # each cell costs at least 1: the integrated cost is never below the length
    assert np.all(ev["cost"][ok] >= ev["length"][ok] * (1 - 1e-5))
    s = tune.summarize(ev)
    assert s["cost"] == pytest.approx(float(np.mean(ev["cost"][ok])))


def test_settings_errors():
    check = tune.check_settings
    with pytest.raises(ValueError, match="objective 'cost' needs cost maps"):
        check(tune.TuneSettings(objective="cost"))
    with pytest.raises(ValueError, match="objective must be one of length, cost"):
        check(tune.TuneSettings(objective="time"))
    with pytest.raises(ValueError, match="costs option 'scale' is unknown"):
        check(tune.TuneSettings(costs={"scale": 2.0}))
    with pytest.raises(ValueError, match="costs option cost_scale must be a finite number >= 0"):
        check(tune.TuneSettings(costs={"cost_scale": -1.0}))
    with pytest.raises(ValueError, match="max_inflation must be an integer >= 1"):
        check(tune.TuneSettings(costs={"max_inflation": 2.5}))
    with pytest.raises(
        ValueError, match=r"costs option inflation_radius must be in \[0, max_inflation = 3\]"
    ):
        check(tune.TuneSettings(costs={"inflation_radius": 4.0, "max_inflation": 3}))
    from jaxplan.sweep import COST_FIELDS

    assert set(tune.COST_OPTIONS) == set(COST_FIELDS) | {"max_inflation"}


def _bilinear_np(c, q):
    h, w = c.shape
    r, k = min(max(q[0], 0.0), h - 1), min(max(q[1], 0.0), w - 1)
    r0, k0 = min(int(np.floor(r)), h - 2), min(int(np.floor(k)), w - 2)
    fr, fk = r - r0, k - k0
    return (
        c[r0, k0] * (1 - fr) * (1 - fk) + c[r0, k0 + 1] * (1 - fr) * fk
        + c[r0 + 1, k0] * fr * (1 - fk) + c[r0 + 1, k0 + 1] * fr * fk
    )  # fmt: skip


def test_surrogate_cost_term_is_the_sum_over_its_path(problems):
    """The surrogate's excess cost is sum |q_(n+1) - q_n| (c(q_(n+1)) - c_min) / L0 over its
    own path, ``c`` the bilinear interpolation with lethal cells at the largest finite cost
    (a NumPy sum of the returned path), it enters the loss with ``w_cost`` gated by the
    arrival, and it is 0 without costs."""
    sc = tune.SurrogateConfig(horizon=60)
    p = apf.default_params()
    i = 0
    out = tune.surrogate_batch(
        p, problems.occ[:1], problems.start[:1], problems.goal[:1], problems.traj[:1],
        problems.plan.n_traj[:1], cost=problems.cost[:1], surrogate=sc,
    )  # fmt: skip
    c = np.asarray(problems.cost[i], np.float64)
    fin = np.isfinite(c)
    read = np.where(fin, c, c[fin].max())
    path = np.asarray(out.path[0], np.float64)
    steps = np.linalg.norm(np.diff(path, axis=0), axis=1)
    ends = np.array([_bilinear_np(read, q) for q in path[1:]])
    l0 = max(np.linalg.norm(np.asarray(problems.goal[i], float) - np.asarray(problems.start[i], float)), 1.0)
    want = float(np.sum(steps * (ends - c[fin].min())) / l0)
    assert float(out.excess_cost[0]) == pytest.approx(want, rel=1e-4, abs=1e-6)
    no_cost = tune.surrogate_batch(
        p, problems.occ[:1], problems.start[:1], problems.goal[:1], problems.traj[:1],
        problems.plan.n_traj[:1], surrogate=sc,
    )  # fmt: skip
    assert float(no_cost.excess_cost[0]) == 0.0
    loss = float(out.loss[0])
    gate = float(jax.lax.stop_gradient(out.reached[0]))
    terms = dict(
        final=float(out.final_dist[0]), mean=float(out.mean_dist[0]), excess=float(out.excess_length[0]),
        turn=float(out.turn[0]), clear=float(out.clearance[0]), cost=float(out.excess_cost[0]),
    )  # fmt: skip
    composed = (
        sc.w_final * terms["final"] + sc.w_mean * terms["mean"] + sc.w_clear * terms["clear"]
        + gate * (sc.w_excess * terms["excess"] + sc.w_turn * terms["turn"] + sc.w_cost * terms["cost"])
    )  # fmt: skip
    assert loss == pytest.approx(composed, rel=1e-5)


@pytest.mark.slow
def test_surrogate_cost_gradient_matches_central_differences(problems):
    """Reverse-mode derivative of the excess cost against central differences in float64 along
    random directions of the tuned gains (4 maps x 2 gain settings): relative error < 1e-2
    where the differences at two step sizes agree."""
    space = tune.Space(("k_att", "k_rep", "rho0", "k_att_tra"))
    rng = np.random.default_rng(1)
    with jax.enable_x64(True):
        sc = tune.SurrogateConfig(horizon=80, dtype="float64")
        base = apf.APFParams(*(jnp.float64(v) for v in apf.APFParams()))

        def term(x, i):
            p = tune.from_raw(dict(zip(space.names, x)), base, space)
            occ = jnp.asarray(problems.occ[i]) | ~jnp.isfinite(problems.cost[i])
            out = tune.surrogate_rollout(
                occ, problems.start[i], problems.goal[i], p, problems.traj[i], problems.plan.n_traj[i],
                cost=problems.cost[i], surrogate=sc,
            )  # fmt: skip
            return out.excess_cost

        grad = jax.jit(jax.vmap(jax.grad(term)))
        val = jax.jit(jax.vmap(term))
        xs, dirs, idx = [], [], []
        for over in ({}, dict(k_att=40.0, k_rep=5.0, rho0=1.2, k_att_tra=6.0)):
            r0 = tune.to_raw(apf.default_params(**over), space)
            for i in range(4):
                xs.append([float(r0[n]) for n in space.names])
                dirs.append(rng.normal(size=len(space.names)))
                idx.append(i)
        xs, dirs, idx = np.array(xs), np.array(dirs), jnp.asarray(idx)
        ad = np.einsum("cg,cg->c", np.asarray(grad(jnp.asarray(xs), idx)), dirs)
        fd = {
            h: (
                np.asarray(val(jnp.asarray(xs + h * dirs), idx))
                - np.asarray(val(jnp.asarray(xs - h * dirs), idx))
            )
            / (2 * h)
            for h in (1e-5, 1e-6)
        }
    smooth = np.abs(fd[1e-5] - fd[1e-6]) <= 1e-4 * np.maximum(np.abs(fd[1e-6]), 1e-6)
    assert smooth.mean() >= 0.5
    rel = np.abs(ad - fd[1e-6]) / np.maximum(np.abs(fd[1e-6]), 1e-6)
    assert np.all(rel[smooth] < 1e-2), rel
    assert np.any(np.abs(fd[1e-6][smooth]) > 1e-4)


def test_objective_cost_ranks_the_grid_by_integrated_cost(problems):
    """grid_rollouts with ``objective="cost"`` picks, among the cells with the most successes,
    the one whose successes cost least on average (reference: the evaluation of every cell);
    with ``objective="length"`` the shortest."""
    grid = {"k_att": [20.0, 60.0], "k_rep": [2.5, 10.0]}
    cells = [dict(k_att=a, k_rep=r) for a in grid["k_att"] for r in grid["k_rep"]]
    cfg = tune.hybrid_config(SETTINGS)
    evs = [tune.evaluate(problems, apf.default_params(**c), config=cfg) for c in cells]
    for objective in ("cost", "length"):
        s = SETTINGS._replace(objective=objective)
        g = tune.grid_rollouts(s, problems, grid=grid, n_maps=8, cells_per_call=4)
        keys = [
            (-int((e["status"] == Status.OK).sum()), tune._evaluation.successes_mean(e, objective))
            for e in evs
        ]
        assert g["cell"] == cells[min(range(len(cells)), key=lambda k: keys[k])], (objective, keys)


def test_better_and_scores_read_the_objective():
    from jaxplan.tune._methods import better
    from jaxplan.tune._search import _ranks, _score

    assert better(0.5, 40.0, (0.5, 41.0)) and not better(0.5, 41.0, (0.5, 40.0))
    assert better(0.6, 1e9, (0.5, 1.0))
    # costs of thousands never outweigh one success more (the ranking key is a pair)
    assert _score(0.5, 1.0) < _score(0.51, 5e4)
    assert _ranks([_score(0.5, 3.0), _score(0.5, 2.0), _score(0.5, 3.0)]).tolist() == [0.0, 1.0, 0.0]


@pytest.mark.slow
def test_cli_tunes_on_cost_maps_with_the_cost_objective(tmp_path):
    """``jaxplan tune --costs ... --objective cost``: a small run writes params.json with the
    costs and objective, the validations' mean cost, and a summary with the test maps'
    integrated cost per method; the grid baseline runs on the tuner's own rollouts."""
    out = tmp_path / "run"
    rc = tune.main(
        ["--out", str(out), "--size", str(SIZE), "--maps", "8", "--val-maps", "8", "--test-maps", "8",
         "--grid-maps", "8", "--grid-param", "k_rep=2.5,10", "--grid-param", "k_att=20,60", "--steps", "4",
         "--batch", "4", "--eval-every", "2", "--horizon", "40", "--max-steps", "600", "--no-progress",
         "--costs", json.dumps(COSTS), "--objective", "cost"]
    )  # fmt: skip
    assert rc == 0
    doc = json.loads((out / "params.json").read_text())
    assert doc["config"]["costs"] == COSTS and doc["config"]["objective"] == "cost"
    assert len(doc["history"]["val_cost"]) == len(doc["history"]["val_rate"]) >= 2
    assert set(doc["test"]["summary"]) == {"tuned", "table3", "grid_best"}
    assert all("cost" in s for s in doc["test"]["summary"].values())
    text = (out / "summary.md").read_text()
    assert "| integrated cost |" in text and "objective cost" in text


@pytest.mark.parametrize(
    "args, message",
    [
        (["--objective", "cost"], "--objective 'cost' needs cost maps"),
        (["--costs", "[1]"], "--costs must be a JSON object"),
        (["--costs", "{bad"], "--costs is not valid JSON"),
        (["--costs", '{"radius": 2}'], "--costs option 'radius' is unknown"),
    ],
)
def test_cli_cost_errors_are_one_line_exit_2(tmp_path, capsys, args, message):
    with pytest.raises(SystemExit) as e:
        tune.main(["--out", str(tmp_path / "x"), *args])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err
