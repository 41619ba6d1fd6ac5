import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxplan import apf
from jaxplan.maps import _cases as cases
from jaxplan.status import Status

EPS = 1e-3


def _closest_on_square(q, c):
    return np.clip(q, c - 0.5, c + 0.5)


def test_attractive_force_matches_eq16():
    rng = np.random.default_rng(0)
    for _ in range(20):
        q, g = rng.uniform(0, 10, size=(2, 2)).astype(np.float32)
        k = float(rng.uniform(1, 30))
        f = -jax.grad(apf.attractive_potential)(jnp.asarray(q), jnp.asarray(g), k)
        np.testing.assert_allclose(np.asarray(f), k * (g - q), rtol=1e-5, atol=1e-4)
        np.testing.assert_allclose(np.linalg.norm(f), k * np.linalg.norm(g - q), rtol=1e-5)


def _pos_with_distance(rng, c, rho0):
    while True:
        q = c + rng.uniform(-rho0 - 0.5, rho0 + 0.5, size=2)
        d = np.linalg.norm(q - _closest_on_square(q, c))
        if 0.05 < d < rho0 - 0.01:
            return q.astype(np.float32), d


def test_classic_repulsive_force_matches_eq18():
    rng = np.random.default_rng(1)
    c = np.array([5.0, 5.0], np.float32)
    for _ in range(30):
        rho0, k = float(rng.uniform(1.0, 3.0)), float(rng.uniform(1, 30))
        q, d = _pos_with_distance(rng, c, rho0)

        def u(x, k=k, rho0=rho0):
            return apf.classic_repulsive(apf.obstacle_distance(x, jnp.asarray(c), EPS), k, rho0)

        f = np.asarray(-jax.grad(u)(jnp.asarray(q)))
        mag = k / d**2 * (1 / d - 1 / rho0)
        away = (q - _closest_on_square(q, c)) / d
        np.testing.assert_allclose(f, mag * away, rtol=2e-3, atol=1e-3)


def test_improved_repulsive_force_matches_eq23_eq24():
    rng = np.random.default_rng(2)
    c = np.array([5.0, 5.0], np.float32)
    for _ in range(30):
        rho0, k = float(rng.uniform(1.0, 3.0)), float(rng.uniform(1, 30))
        q, d = _pos_with_distance(rng, c, rho0)
        g = rng.uniform(0, 10, size=2).astype(np.float32)
        dg = np.linalg.norm(g - q)
        if dg < 0.1:
            continue

        def u(x, g=g, k=k, rho0=rho0):
            return apf.improved_repulsive(
                apf.obstacle_distance(x, jnp.asarray(c), EPS),
                apf.goal_distance(x, jnp.asarray(g), EPS),
                k,
                rho0,
            )

        f = np.asarray(-jax.grad(u)(jnp.asarray(q)))
        rep1 = 0.5 * k * (1 / d - 1 / rho0) ** 2 / (2 * np.sqrt(dg))  # eq. 23, toward the goal
        rep2 = k / d**2 * (1 / d - 1 / rho0) * np.sqrt(dg)  # eq. 24, away from the obstacle
        want = rep1 * (g - q) / dg + rep2 * (q - _closest_on_square(q, c)) / d
        np.testing.assert_allclose(f, want, rtol=2e-3, atol=2e-3)


def _numpy_rollout(occ, q, g, steps, k_att, k_rep, rho0, step):
    """Independent NumPy APF (sum over all obstacle cells, improved repulsion, closed forms)."""
    cells = np.argwhere(occ).astype(np.float64)
    out = [q.copy()]
    for _ in range(steps):
        dg = np.linalg.norm(g - q)
        f = k_att * (g - q)
        for c in cells:
            cl = np.clip(q, c - 0.5, c + 0.5)
            d = np.linalg.norm(q - cl)
            if d <= rho0:
                f = f + 0.5 * k_rep * (1 / d - 1 / rho0) ** 2 / (2 * np.sqrt(dg)) * (g - q) / dg
                f = f + k_rep / d**2 * (1 / d - 1 / rho0) * np.sqrt(dg) * (q - cl) / d
        q = q + step * f / np.linalg.norm(f)
        out.append(q.copy())
    return np.array(out)


def test_rollout_matches_numpy_reference():
    occ = np.zeros((12, 12), bool)
    occ[5, 4:8] = True
    occ[3, 9] = True
    q0, g = np.array([9.0, 5.0]), np.array([1.0, 6.3])
    p = apf.default_params(step_apf=0.1)
    r = apf.rollout(occ, q0, g, p, config=apf.APFConfig(max_steps=40))
    ref = _numpy_rollout(occ, q0, g, 40, 20.0, 20.0, 2.0, 0.1)
    n = min(int(r.n_points), 41)
    np.testing.assert_allclose(np.asarray(r.traj[:n]), ref[:n], atol=2e-3)


@pytest.mark.parametrize("improved", [False, True])
@pytest.mark.slow
def test_no_nan_at_goal_boundary_inside(improved):
    occ = jnp.zeros((6, 6), bool).at[2, 3].set(True)
    cfg = apf.APFConfig(improved=improved)
    p = apf.default_params()
    goal = jnp.array([2.0, 2.0])  # next to the obstacle, inside rho0
    for q in ([2.0, 2.0], [2.0, 2.5], [2.5, 2.5], [2.0, 3.0], [1.5, 3.0]):
        f = apf.apf_force(occ, jnp.array(q), goal, p, config=cfg)
        assert np.all(np.isfinite(np.asarray(f))), (q, f)
    moving = jnp.array([[[2.0, 2.0], [2.0, 4.0]]])
    f = apf.apf_force(occ, goal, goal, p, moving, jnp.array([0.0]), config=cfg)
    assert np.all(np.isfinite(np.asarray(f)))


def test_moving_positions_triangle_wave():
    ends = jnp.array([[[17.0, 5.0], [15.0, 5.0]]])
    ts = jnp.linspace(0, 20, 81)
    pos = jax.vmap(lambda t: apf.moving_positions(ends, jnp.array([0.5]), t))(ts)[:, 0]
    want = 17.0 - np.interp(np.mod(0.5 * np.asarray(ts), 4.0), [0, 2, 4], [0, 2, 0])
    np.testing.assert_allclose(np.asarray(pos[:, 0]), want, atol=1e-5)
    np.testing.assert_allclose(np.asarray(pos[:, 1]), 5.0)


def _status_batch():
    """One vmapped rollout producing each status code from a constructed case."""
    occ = np.zeros((20, 20), bool)
    u = cases.u_trap()
    starts, goals, ends, maps = [], [], [], []
    park = np.full((1, 2, 2), -1000.0, np.float32)
    # OK: free straight line
    maps.append(occ), starts.append([2.0, 2.0]), goals.append([2.0, 8.0]), ends.append(park)
    # COLLISION: a moving obstacle sweeps across the robot's straight line
    (
        maps.append(occ),
        starts.append([10.0, 2.0]),
        goals.append([10.0, 18.0]),
        ends.append(np.array([[[10.0, 4.0], [10.0, 2.0]]], np.float32)),
    )
    # STALLED: the U trap
    (
        maps.append(u.occ),
        starts.append(u.start.astype(float)),
        goals.append(u.goal.astype(float)),
        ends.append(park),
    )
    # OUT_OF_STEPS: too far for the cap
    maps.append(occ), starts.append([0.0, 0.0]), goals.append([19.0, 19.0]), ends.append(park)
    return (np.stack(maps), np.array(starts, np.float32), np.array(goals, np.float32), np.stack(ends))


def test_status_codes_and_no_retrace():
    maps, starts, goals, ends = _status_batch()
    cfg = apf.APFConfig(max_steps=400)
    f = jax.jit(
        jax.vmap(
            lambda o, s, g, p, me: apf.rollout(o, s, g, p, me, jnp.array([2.0]), config=cfg),
            (0, 0, 0, None, 0),
        )
    )
    r = f(maps, starts, goals, apf.default_params(), ends)
    assert r.status.tolist() == [Status.OK, Status.COLLISION, Status.STALLED, Status.OUT_OF_STEPS]
    assert int(r.steps[3]) == 400 and int(r.n_points[3]) == 401
    # finished lanes are masked: the tail repeats the last position
    tail = np.asarray(r.traj[0, int(r.steps[0]) :])
    np.testing.assert_array_equal(tail, np.broadcast_to(tail[:1], tail.shape))
    # the collision lane ends with the robot on the moving square
    assert float(r.min_clear_moving[1]) == 0.0
    # new parameter values reuse the compiled function
    r2 = f(maps, starts, goals, apf.default_params(k_rep=10.0, step_apf=0.1), ends)
    assert f._cache_size() == 1
    assert int(r2.steps[0]) < int(r.steps[0])
    # start inside an obstacle: refused at the door, INVALID_INPUT at step 0 inside jit
    occ = np.ones((3, 3), bool)
    with pytest.raises(ValueError, match="start"):
        apf.rollout(occ, jnp.array([1.0, 1.0]), jnp.array([0.0, 0.0]), apf.default_params())
    r3 = jax.jit(lambda o, s, g: apf.rollout(o, s, g, apf.default_params()))(
        occ, jnp.array([1.0, 1.0]), jnp.array([0.0, 0.0])
    )
    assert int(r3.status) == Status.INVALID_INPUT and int(r3.steps) == 0


@pytest.mark.slow
def test_goal_near_obstacle_case():
    c = cases.goal_near_obstacle()
    cfg_cl = apf.APFConfig(max_steps=1000, improved=False)
    cfg_im = apf.APFConfig(max_steps=1000, improved=True)
    s, g = jnp.float32(c.start), jnp.float32(c.goal)
    for k_rep, want_classic, want_improved in (
        (c.params["k_rep"], Status.STALLED, Status.OK),
        (20.0, Status.STALLED, Status.STALLED),
    ):
        p = apf.default_params(k_rep=k_rep)
        rc = apf.rollout(c.occ, s, g, p, config=cfg_cl)
        ri = apf.rollout(c.occ, s, g, p, config=cfg_im)
        assert int(rc.status) == want_classic, k_rep
        assert int(ri.status) == want_improved, k_rep
        d_c = float(jnp.linalg.norm(rc.traj[rc.steps] - g))
        d_i = float(jnp.linalg.norm(ri.traj[ri.steps] - g))
        assert d_i < d_c  # the improved field always ends closer to the goal


def test_a_concrete_call_runs_one_compiled_program():
    # outside jit the rollout and the fusion run one compiled program per configuration and
    # shape (the same as under jit), not one per operation; new values reuse it
    from jaxplan import hybrid

    occ = np.zeros((9, 9), bool)
    cfg = apf.APFConfig(max_steps=200)
    first = apf.rollout(occ, np.array([4, 2]), np.array([4, 6]), apf.default_params(), config=cfg)
    jitted = jax.jit(lambda o, s, g: apf.rollout(o, s, g, apf.default_params(), config=cfg))
    same = jitted(occ, np.array([4.0, 2.0]), np.array([4.0, 6.0]))
    for f in first._fields:
        np.testing.assert_array_equal(np.asarray(getattr(first, f)), np.asarray(getattr(same, f)), err_msg=f)
    size = apf._rollout_jit._cache_size()
    apf.rollout(occ, np.array([3, 2]), np.array([5, 6]), apf.default_params(k_rep=9.0), config=cfg)
    assert apf._rollout_jit._cache_size() == size
    hcfg = hybrid.HybridConfig(apf=cfg, close_concave=False)
    res = hybrid.hybrid_plan(occ, (4, 2), (4, 6), hybrid.default_params(), config=hcfg)
    size = hybrid._hybrid_jit._cache_size()
    again = hybrid.hybrid_plan(occ, (3, 2), (5, 6), hybrid.default_params()._replace(w=0.7), config=hcfg)
    assert hybrid._hybrid_jit._cache_size() == size and int(res.status) == int(again.status) == Status.OK
