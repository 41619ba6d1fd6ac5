"""The fusion planner on the paper scenario and the U trap, in one compiled batch.

``max_pocket=4`` (the widest pocket in these maps is 4 cells) keeps the compile of
``grid.close_concave`` short; the filled map equals the default ``max_pocket=8`` one here.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxplan import apf, hybrid, metrics
from jaxplan.maps import _cases as cases
from jaxplan.maps import paper_scenario
from jaxplan.status import Status

CFG = hybrid.HybridConfig(apf=apf.APFConfig(max_steps=1500), max_pocket=4)
PARK = np.full((2, 2, 2), -1000.0, np.float32)  # moving obstacles parked far off the map


def _plan(o, s, g, p, me, ms):
    return hybrid.hybrid_plan(o, s, g, p, me, ms, config=CFG)


PLAN = jax.jit(jax.vmap(_plan, in_axes=(0, 0, 0, None, 0, 0)))


@pytest.fixture(scope="module")
def batch():
    sc = paper_scenario()
    u = cases.u_trap()
    occ = np.stack([sc.occ] * 4 + [u.occ])
    st = np.stack([sc.start, sc.start, sc.goal, sc.goal, u.start])
    gl = np.stack([sc.goal, sc.goal, sc.start, sc.start, u.goal])
    me = np.stack([PARK, sc.moving_ends, PARK, sc.moving_ends, PARK])
    ms = np.stack([sc.moving_speed] * 5)
    res = PLAN(occ, st, gl, hybrid.default_params(), me, ms)
    jax.block_until_ready(res)
    assert PLAN._cache_size() == 1
    return sc, u, (occ, st, gl, me, ms), res


@pytest.mark.slow
def test_paper_scenario_reaches_goal_static_and_moving(batch):
    sc, _, _, res = batch
    # forward s -> g and backward g -> s, each without (parked) and with the two moving obstacles
    assert res.search_status[:4].tolist() == [Status.OK] * 4
    assert res.status[:4].tolist() == [Status.OK] * 4
    np.testing.assert_allclose(np.asarray(res.search_cost[:4]), 26.970558, rtol=1e-5)
    for b, goal in ((0, sc.goal), (1, sc.goal), (2, sc.start), (3, sc.start)):
        end = np.asarray(res.rollout.traj[b, int(res.rollout.steps[b])])
        assert np.linalg.norm(end - goal) <= 0.1
    assert float(res.rollout.min_clear_static[:4].min()) > 0.5
    assert float(np.asarray(res.rollout.min_clear_moving)[[1, 3]].min()) > 0.3  # dodged the moving obstacles
    assert int(res.n_traj[0]) < int(res.search_path_len[0]) * 3


@pytest.mark.slow
def test_u_trap_hybrid_passes_where_apf_stalls(batch):
    _, u, _, res = batch
    assert int(res.status[4]) == Status.OK
    # the search map has the pocket closed, the APF still sees the real U
    assert int(res.search_occ[4].sum()) > int(u.occ.sum())
    ro = hybrid.apf_plan(
        u.occ, jnp.asarray(u.start), jnp.asarray(u.goal), hybrid.default_params(), config=CFG
    )
    assert int(ro.status) == Status.STALLED
    inside = np.asarray(ro.traj[int(ro.steps)])
    assert 6 <= inside[0] <= 12 and 7 < inside[1] < 12  # stuck inside the U


def test_apf_alone_on_paper_scenario_stalls():
    sc = paper_scenario()
    ro = hybrid.apf_plan(
        sc.occ, jnp.asarray(sc.start), jnp.asarray(sc.goal), hybrid.default_params(), config=CFG
    )
    assert int(ro.status) == Status.STALLED


@pytest.mark.slow
def test_symmetry_on_paper_scenario(batch):
    _, _, _, res = batch
    # the paper's criterion: the same cost both ways, and trajectories close in Frechet distance
    # (cell-by-cell equality of the grid paths is reported, not required: the (key, h, flat
    # index) tie-break is direction dependent)
    sym = metrics.path_symmetric(
        res.search_path[0], res.search_path_len[0], res.search_path[2], res.search_path_len[2]
    )
    np.testing.assert_allclose(float(res.search_cost[0]), float(res.search_cost[2]), rtol=1e-6)  # same cost
    d_traj = float(
        metrics.trajectory_symmetry(res.traj_points[0], res.n_traj[0], res.traj_points[2], res.n_traj[2])
    )
    d_roll = float(
        metrics.trajectory_symmetry(
            res.rollout.traj[0], res.rollout.n_points[0], res.rollout.traj[2], res.rollout.n_points[2]
        )
    )
    assert d_traj < 2.0 and d_roll < 2.0
    print(
        f"symmetry: grid path equal={bool(sym)}, Frechet trajectory points={d_traj:.3f}, rollout={d_roll:.3f}"
    )


def test_run_metrics_and_no_retrace(batch):
    _, _, args, res = batch
    occ = args[0]
    m = jax.jit(metrics.batch_run_metrics)(occ, res)
    assert m["status"].tolist() == res.status.tolist()
    assert np.all(np.asarray(m["length"][:4]) >= np.asarray(res.traj_length[:4]) * 0.9)
    assert np.all(np.asarray(m["traj_turn_angle"]) > 0)
    res2 = PLAN(*args[:3], hybrid.default_params(step_apf=0.1), *args[3:])
    assert PLAN._cache_size() == 1  # new parameter values, same compiled program
    assert np.all(np.asarray(res2.rollout.steps) < np.asarray(res.rollout.steps))
