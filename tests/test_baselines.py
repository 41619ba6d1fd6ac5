"""The baselines (``jaxplan.baselines``): replanning A* and the dynamic window follower.

Each one: a problem alone equals its row of a batch bit for bit; the runs agree with the
NumPy references of ``tests/baseline_reference.py`` on small cases; the status codes are
honest (goal, collision, stall, step cap, no path, invalid input); new parameter values
reuse the compiled program."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from backends import needs_native
from baseline_reference import dwa_ref, replan_ref
from draws import random_problems

from jaxplan import metrics
from jaxplan.baselines import (
    DWAConfig,
    ReplanConfig,
    dwa_defaults,
    dwa_plan,
    dwa_rollout,
    replan_defaults,
    replan_plan,
    replan_rollout,
)
from jaxplan.status import Status

H = W = 12
RCFG = ReplanConfig(max_steps=700)
DCFG = DWAConfig(max_steps=250, n_v=3, n_omega=5, sim_steps=6)
NO_ME, NO_MS = jnp.zeros((0, 2, 2), jnp.float32), jnp.zeros((0,), jnp.float32)


def _problems(seed, n, m=2):
    occ, s, g = random_problems(seed, n, (H, W), 0.15)
    rng = np.random.default_rng(seed + 1)
    a = rng.uniform(0, H - 1, (n, m, 2))
    b = rng.uniform(0, H - 1, (n, m, 2))
    me = np.stack([a, b], axis=2).astype(np.float32)
    ms = rng.uniform(0.2, 0.8, (n, m)).astype(np.float32)
    # keep the obstacles off the start at t = 0
    far = np.all(np.abs(a - s[:, None, :]) > 1.5, axis=-1)
    me[~far] = 50.0
    return occ, s, g, me, ms


def _bits(x):
    x = np.asarray(x)
    return x.view(np.uint32) if x.dtype == np.float32 else x


def _row(tree, i):
    return jax.tree.map(lambda x: x[i], tree)


def _assert_same(one, row):
    for a, b in zip(jax.tree.leaves(one), jax.tree.leaves(row)):
        np.testing.assert_array_equal(_bits(a), _bits(b))


REPLAN = jax.jit(jax.vmap(lambda o, s, g, p, me, ms: replan_rollout(o, s, g, p, me, ms, config=RCFG)))
REPLAN_ONE = jax.jit(lambda o, s, g, p, me, ms: replan_rollout(o, s, g, p, me, ms, config=RCFG))
DWA = jax.jit(jax.vmap(lambda o, s, g, p, me, ms: dwa_rollout(o, s, g, p, me, ms, config=DCFG)))
DWA_ONE = jax.jit(lambda o, s, g, p, me, ms: dwa_rollout(o, s, g, p, me, ms, config=DCFG))


def _batch_params(defaults, n, **values):
    p = defaults(**{k: v[0] for k, v in values.items()})
    return jax.tree.map(lambda x: jnp.broadcast_to(x, (n,)), p)._replace(
        **{k: jnp.asarray(v, jnp.float32) for k, v in values.items()}
    )


@pytest.fixture(scope="module")
def replan_batch():
    n = 8
    occ, s, g, me, ms = _problems(3, n)
    p = _batch_params(
        replan_defaults,
        n,
        k=np.linspace(5, 40, n),
        margin=np.linspace(0, 1.5, n),
        ahead=np.linspace(2, 40, n),
    )
    return (occ, s, g, p, me, ms), REPLAN(occ, s, g, p, me, ms)


@pytest.fixture(scope="module")
def dwa_batch():
    n = 6
    occ, s, g, me, ms = _problems(5, n)
    p = _batch_params(dwa_defaults, n, heading=np.linspace(0.5, 1.5, n))
    return (occ, s, g, p, me, ms), DWA(occ, s, g, p, me, ms)


def test_replan_batched_equals_single(replan_batch):
    args, out = replan_batch
    for i in (0, 3, 7):
        _assert_same(REPLAN_ONE(*_row(args, i)), _row(out, i))


@pytest.mark.slow  # the default suite's time: DWA_ONE compiles a second program
def test_dwa_batched_equals_single(dwa_batch):
    args, out = dwa_batch
    for i in (0, 5):
        _assert_same(DWA_ONE(*_row(args, i)), _row(out, i))


def _moving_list(me, ms):
    return [((tuple(e[0]), tuple(e[1])), s) for e, s in zip(np.asarray(me), np.asarray(ms))]


def test_replan_matches_numpy_reference(replan_batch):
    (occ, s, g, p, me, ms), out = replan_batch
    assert {Status.OK, Status.STALLED} <= set(np.asarray(out.status).tolist())  # both kinds of end
    for i in range(8):
        pd = {k: float(np.asarray(v)[i]) for k, v in p._asdict().items()}
        ref = replan_ref(occ[i], s[i], g[i], pd, _moving_list(me[i], ms[i]), RCFG.max_steps)
        assert int(out.status[i]) == ref["status"]
        assert int(out.rollout.steps[i]) == ref["steps"]
        if ref["status"] != Status.NO_PATH:
            assert int(out.replans[i]) == ref["replans"]
        n = ref["steps"] + 1
        np.testing.assert_allclose(np.asarray(out.rollout.traj[i, :n]), np.asarray(ref["traj"]), atol=1e-5)


@pytest.mark.slow  # the default suite's time: the collision / stall reference below stays in it
def test_dwa_matches_numpy_reference(dwa_batch):
    (occ, s, g, p, me, ms), out = dwa_batch
    cfg = dict(DCFG._asdict())
    for i in range(3):
        pd = {k: float(np.asarray(v)[i]) for k, v in p._asdict().items()}
        ref = dwa_ref(occ[i], s[i], g[i], pd, _moving_list(me[i], ms[i]), cfg)
        n = min(ref["steps"], int(out.rollout.steps[i])) + 1
        # np.cos / np.sin and XLA's may differ in the last bit: positions within 1e-4
        np.testing.assert_allclose(
            np.asarray(out.rollout.traj[i, :n]), np.asarray(ref["traj"][:n]), atol=1e-4
        )
        assert int(out.status[i]) == ref["status"]
        assert int(out.rollout.steps[i]) == ref["steps"]


# --------------------------------------------------------------------------------------
# status codes
# --------------------------------------------------------------------------------------

OPEN = np.zeros((9, 9), bool)


def test_replan_reaches_the_goal_and_measures_the_run():
    occ = OPEN.copy()
    occ[1:7, 4] = True
    r = replan_plan(occ, (4, 1), (4, 7), config=ReplanConfig(max_steps=600))
    assert int(r.status) == Status.OK and int(r.search_status) == Status.OK
    m = metrics.rollout_metrics(r.rollout)
    # the followed path is the A* path walked at step 0.05, up to the goal tolerance (0.1)
    assert 0.0 <= float(r.search_cost) - float(m["length"]) <= 0.1 + 1e-4
    assert int(r.rollout.steps) >= round(float(r.search_cost) / 0.05) - 2
    assert float(m["min_clear_static"]) > 0 and np.isinf(float(m["min_clear_moving"]))
    assert int(r.replans) >= int(r.rollout.steps) // 20


def test_replan_collides_with_a_fast_obstacle():
    # an obstacle sweeps the robot's row faster than it can be avoided; no margin, rare replans
    me = np.array([[[4.0, 8.0], [4.0, 0.0]]], np.float32)
    r = replan_plan(OPEN, (4, 1), (4, 7), replan_defaults(k=1e6, margin=0.0), me, np.array([5.0], np.float32))
    assert int(r.status) == Status.COLLISION


def test_replan_waits_and_stalls_when_the_goal_stays_cut_off():
    me = np.array([[[4.0, 6.0], [4.0, 6.0]]], np.float32)  # parked next to the goal, margin 1
    r = replan_plan(OPEN, (4, 1), (4, 7), None, me, np.array([0.0], np.float32), config=RCFG)
    assert int(r.status) == Status.STALLED
    assert int(r.failed_replans) > 0


@pytest.mark.slow
def test_replan_out_of_steps_no_path_and_invalid():
    r = replan_plan(OPEN, (4, 1), (4, 7), config=ReplanConfig(max_steps=10))
    assert int(r.status) == Status.OUT_OF_STEPS and int(r.rollout.steps) == 10
    wall = OPEN.copy()
    wall[:, 4] = True
    r = replan_plan(wall, (4, 1), (4, 7))
    assert int(r.status) == Status.NO_PATH and int(r.rollout.steps) == 0
    with pytest.raises(ValueError, match="ReplanParams.k"):
        replan_plan(OPEN, (4, 1), (4, 7), replan_defaults(k=0.0))
    with pytest.raises(ValueError, match="start"):
        replan_plan(wall, (4, 4), (4, 7))
    bad = jax.tree.map(lambda x: jnp.stack([x, x]), replan_defaults())._replace(margin=jnp.array([1.0, -1.0]))
    f = jax.vmap(
        lambda p: replan_rollout(OPEN, jnp.array([4, 1]), jnp.array([4, 7]), p, NO_ME, NO_MS, config=RCFG)
    )
    out = f(bad)
    assert out.status.tolist() == [Status.OK, Status.INVALID_INPUT]
    assert int(out.rollout.steps[1]) == 0


def test_dwa_reaches_the_goal_around_a_wall():
    occ = np.zeros((10, 10), bool)
    occ[2:8, 5] = True
    r = dwa_plan(occ, (5, 2), (5, 8), config=DWAConfig(max_steps=300))
    assert int(r.status) == Status.OK
    assert float(r.rollout.length) >= float(r.search_cost) - 1.0
    assert float(r.rollout.min_clear_static) > 0


@pytest.mark.slow
def test_dwa_collision_stall_steps_no_path_invalid():
    me = np.array([[[4.0, 8.0], [4.0, 0.0]]], np.float32)  # too fast to dodge
    r = dwa_plan(OPEN, (4, 1), (4, 7), None, me, np.array([6.0], np.float32), config=DCFG)
    assert int(r.status) == Status.COLLISION
    # every velocity sample inadmissible (safety above any clearance): the robot never moves
    r = dwa_plan(OPEN, (4, 1), (4, 7), dwa_defaults(safety=5.0), config=DCFG)
    assert int(r.status) == Status.STALLED and float(r.rollout.length) == 0.0
    assert int(r.braked) == int(r.rollout.steps)
    r = dwa_plan(OPEN, (4, 1), (4, 7), config=DCFG._replace(max_steps=5))
    assert int(r.status) == Status.OUT_OF_STEPS
    wall = OPEN.copy()
    wall[:, 4] = True
    assert int(dwa_plan(wall, (4, 1), (4, 7), config=DCFG).status) == Status.NO_PATH
    with pytest.raises(ValueError, match="DWAParams.dt"):
        dwa_plan(OPEN, (4, 1), (4, 7), dwa_defaults(dt=-1.0))
    bad = jax.tree.map(lambda x: jnp.stack([x, x]), dwa_defaults())._replace(v_max=jnp.array([1.0, jnp.nan]))
    f = jax.vmap(
        lambda p: dwa_rollout(OPEN, jnp.array([4, 1]), jnp.array([4, 7]), p, NO_ME, NO_MS, config=DCFG)
    )
    assert f(bad).status.tolist() == [Status.OK, Status.INVALID_INPUT]


def test_new_parameter_values_do_not_recompile(replan_batch, dwa_batch):
    (occ, s, g, p, me, ms), _ = replan_batch
    before = REPLAN._cache_size()
    REPLAN(occ, s, g, p._replace(k=p.k + 3.0, margin=p.margin * 0.5, horizon=p.horizon + 0.5), me, ms)
    assert REPLAN._cache_size() == before == 1
    (occ, s, g, p, me, ms), _ = dwa_batch
    before = DWA._cache_size()
    DWA(occ, s, g, p._replace(clearance=p.clearance + 0.1, dt=p.dt * 0.9), me, ms)
    assert DWA._cache_size() == before == 1


# --------------------------------------------------------------------------------------
# the doors: plan_one and jaxplan plan
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("planner", ["replan", "dwa"])
@pytest.mark.slow_ids("dwa")
def test_plan_one_and_the_command_line(planner, tmp_path, capsys):
    from jaxplan import cli, hybrid
    from jaxplan.planner import PLANNERS, baseline_params, plan_one

    assert planner in PLANNERS
    occ = np.zeros((10, 10), bool)
    occ[2:8, 5] = True
    rep = plan_one(occ, (5, 2), (5, 8), planner=planner)
    assert rep.status == Status.OK and rep.metrics["status"] == Status.OK
    assert rep.points.shape[1] == 2 and np.allclose(rep.points[0], (5, 2))
    assert abs(float(np.hypot(*(rep.points[-1] - (5, 8))))) <= 0.25
    assert "length" in rep.metrics and "min_clear_static" in rep.metrics
    # the fusion's parameters give the fusion's speed
    p = baseline_params(planner, hybrid.default_params(robot_speed=2.0), 0.5)
    assert float(p.robot_speed if planner == "replan" else p.v_max) == 2.0
    with pytest.raises(ValueError, match="params"):
        plan_one(
            occ,
            (5, 2),
            (5, 8),
            planner=planner,
            params=replan_defaults() if planner == "dwa" else dwa_defaults(),
        )
    np.save(tmp_path / "m.npy", occ)
    rc = cli.main(
        ["plan", str(tmp_path / "m.npy"), "--start", "5", "2", "--goal", "5", "8", "--planner", planner]
    )
    assert rc == 0
    assert f"status=OK planner={planner}" in capsys.readouterr().out


# --------------------------------------------------------------------------------------
# sweeps and replay
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kind,params,static",
    [
        ("replan", {"k": [5.0, 30.0], "margin": [0.0, 1.0]}, {"max_steps": 400}),
        ("dwa", {"heading": [0.5, 1.0], "clearance": [0.2]}, {"max_steps": 200, "n_v": 3, "n_omega": 5}),
    ],
)
@pytest.mark.slow_ids("dwa-params1-static1", "replan-params0-static0")
def test_a_sweep_of_a_baseline_replays_bit_for_bit(kind, params, static, tmp_path, monkeypatch):
    from jaxplan.sweep import SweepSpec, check_spec, load_results, replay, replay_rows, run_sweep

    spec = SweepSpec(kind, 4, 10, 0.15, 2, params, static=static)
    run_sweep(spec, str(tmp_path), progress=False, load=False)
    res = load_results(str(tmp_path))
    assert {"status", "length", "min_clear_static", "search_cost"} <= set(res)
    assert ("replans" in res) == (kind == "replan")
    rows = len(res["map_index"]) * len(res["combos"])
    assert rows == 4 * int(np.prod([len(v) for v in params.values()]))
    assert replay_rows(str(tmp_path), range(0, rows, 3)).all()
    one = replay(str(tmp_path), 1)
    assert one.reproduced and len(one.traj) == one.rerun["steps"] + 1 and one.kind == kind
    assert len(one.path) > 0 and np.array_equal(one.traj[0], one.start)
    if kind == "dwa":  # a figure and an animation of the row (its steps are dt = 0.1 long)
        from jaxplan.sweep import animate, draw

        assert draw(one, str(tmp_path / "row.png"))
        import jaxplan.plot

        seen = {}
        monkeypatch.setattr(jaxplan.plot, "animate_rollout", lambda path, *a, **kw: seen.update(kw) or [path])
        animate(one, str(tmp_path / "row.gif"), frames=3)
        assert abs(seen["dt"] - 0.1) < 1e-6
    with pytest.raises(ValueError, match="k must be"):
        check_spec("replan", {"k": [0.0]}, {})
    with pytest.raises(ValueError, match="unknown static option"):
        check_spec("dwa", {"dt": [0.1]}, {"rho0_max": 3.0})


@needs_native
def test_both_search_backends_give_the_same_runs(replan_batch, dwa_batch):
    for batch, rollout, cfg in ((replan_batch, replan_rollout, RCFG), (dwa_batch, dwa_rollout, DCFG)):
        args, out = batch
        other = cfg._replace(backend="jax" if cfg.backend == "native" else "native")
        f = jax.jit(jax.vmap(lambda o, s, g, p, me, ms, c=other, r=rollout: r(o, s, g, p, me, ms, config=c)))
        _assert_same(f(*args), out)


def test_dwa_reference_on_a_collision_and_a_stall():
    cfg = dict(DCFG._asdict())
    me = np.array([[[4.0, 8.0], [4.0, 0.0]]], np.float32)
    cases = [(dwa_defaults(), me, np.array([6.0], np.float32)), (dwa_defaults(safety=5.0), NO_ME, NO_MS)]
    for p, m_e, m_s in cases:
        r = dwa_plan(
            OPEN, (4, 1), (4, 7), p, m_e if len(m_e) else None, m_s if len(m_s) else None, config=DCFG
        )
        pd = {k: float(v) for k, v in p._asdict().items()}
        ref = dwa_ref(OPEN, (4, 1), (4, 7), pd, _moving_list(m_e, m_s), cfg)
        assert int(r.status) == ref["status"] and int(r.rollout.steps) == ref["steps"]
        n = ref["steps"] + 1
        np.testing.assert_allclose(np.asarray(r.rollout.traj[:n]), np.asarray(ref["traj"]), atol=1e-4)


def test_moving_mask_equals_the_distance_of_every_cell():
    """The replans' map of moving cells (one pass per obstacle over per-row and per-column
    squares) marks exactly the cells whose square distance to an obstacle, computed cell by
    cell (grid.square_distance), is within its reach: random positions, half-cell positions,
    margins 0 to 2.5, horizons 0 and 1, shapes of 1 x 1 and 13 x 17, with and without obstacles."""
    from jaxplan import apf, grid
    from jaxplan.baselines import _world

    rng = np.random.default_rng(7)

    def per_cell(shape, ends, speed, t, margin, horizon):
        pos = apf.moving_positions(ends, speed, t)
        reach = jnp.float32(margin) + jnp.asarray(speed, jnp.float32) * jnp.float32(horizon)
        rows, cols = jnp.meshgrid(jnp.arange(shape[0]), jnp.arange(shape[1]), indexing="ij")
        centres = jnp.stack([rows, cols], -1).astype(jnp.float32)
        d = grid.square_distance(centres[:, :, None, :], pos[None, None])
        return jnp.any(d <= reach, axis=-1)

    settings = jnp.asarray([(0.0, 0.0, 0.0), (1.0, 0.0, 2.5), (0.5, 1.0, 7.25), (2.5, 1.0, 1.0)], jnp.float32)
    for shape in ((1, 1), (13, 17)):
        for m in (1, 6):
            ends = np.round(rng.uniform(-2, max(shape) + 2, (m, 2, 2)) * 2) / 2
            ends[: m // 2] = rng.uniform(-2, max(shape) + 2, (m // 2, 2, 2))
            ends, speed = jnp.asarray(ends, jnp.float32), jnp.asarray(rng.uniform(0.0, 2.0, m), jnp.float32)

            def both(x, shape=shape, ends=ends, speed=speed):  # x: (margin, horizon, t)
                args = (shape, ends, speed, x[2], x[0], x[1])
                return _world.moving_mask(*args), per_cell(*args)

            got, want = jax.jit(jax.vmap(both))(settings)
            np.testing.assert_array_equal(np.asarray(got), np.asarray(want))
    none = _world.moving_mask((3, 4), jnp.zeros((0, 2, 2)), jnp.zeros((0,)), 1.0, 1.0, 0.0)
    assert not np.asarray(none).any() and none.shape == (3, 4)
