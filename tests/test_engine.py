"""The APF rollout engine: closed-form forces vs jax.grad, a problem alone vs in a batch (bit
for bit, on both backends), record modes, online metrics, the stall rule, in-place buffers
(JAX engine), validation."""

import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from backends import BACKENDS
from draws import random_problems

from jaxplan import apf, hybrid, metrics
from jaxplan.apf import _engine as engine
from jaxplan.apf import _potentials as potentials
from jaxplan.maps import paper_scenario
from jaxplan.status import Status

FUSION_VARIANTS = [
    dict(),
    dict(traj_gain="constant"),
    dict(goal_attraction="always"),
    dict(rep_goal="subgoal"),
    dict(improved=False),
    dict(repulsion="nearest"),
]


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("use_traj", [False, True])
@pytest.mark.parametrize("variant", FUSION_VARIANTS)
@pytest.mark.slow_unless("variant1-False-jax", "variant1-False-native", "variant1-True-native")
def test_closed_form_force_matches_grad_of_potential(use_traj, variant, backend):
    """The force each backend steps along (the JAX closed form, the native kernel's) against
    ``jax.grad`` of the potentials, at random points, gains, moving obstacles and times."""
    rng = np.random.default_rng(7)
    # compiled once per configuration (the points, gains and maps are arguments)
    want_fn = jax.jit(potentials.potential_force, static_argnums=(8,), static_argnames="config")
    got_fn = jax.jit(engine.force_at, static_argnames="config")
    for trial in range(12):
        occ = rng.random((12, 12)) < 0.25
        rho0_max = float(rng.choice([2.0, 3.0]))
        cfg = apf.APFConfig(rho0_max=rho0_max, backend=backend, **variant)
        p = apf.default_params(
            k_att=float(rng.uniform(1, 30)),
            k_rep=float(rng.uniform(1, 40)),
            rho0=float(rng.uniform(0.5, rho0_max)),
            k_att_tra=float(rng.uniform(0.5, 5)),
        )
        q = rng.uniform(-0.4, 11.4, 2).astype(np.float32)
        goal = rng.uniform(0, 11, 2).astype(np.float32)
        me = rng.uniform(0, 11, (2, 2, 2)).astype(np.float32)
        ms = rng.uniform(0.1, 1.0, 2).astype(np.float32)
        t = float(rng.uniform(0, 20))
        traj = rng.uniform(0, 11, (6, 2)).astype(np.float32) if use_traj else None
        sub = int(rng.integers(0, 6)) if use_traj else 0
        want = want_fn(occ, q, goal, p, me, ms, t, traj, 6, sub, config=cfg)
        got = got_fn(
            occ,
            q,
            goal,
            p,
            me,
            ms,
            t,
            None if traj is None else traj[sub],
            None if traj is None else sub >= 5,
            config=cfg,
        )
        want, got = np.asarray(want), np.asarray(got)
        assert np.all(np.isfinite(got))
        assert np.linalg.norm(got - want) <= 1e-4 * np.linalg.norm(want) + 1e-4, (trial, q, got, want)


def _problems(n, size=16, seed=1, moving=True):
    occ, st, gl = random_problems(seed, n, (size, size), 0.15)
    sc = paper_scenario()
    jitter = np.random.default_rng(seed + 1).uniform(-4, 4, (n, 2, 2, 2))
    me = (np.asarray(sc.moving_ends) * (size / 20) + jitter).astype(np.float32)
    if not moving:
        me = np.full((n, 2, 2, 2), -1000.0, np.float32)
    ms = np.broadcast_to(np.asarray(sc.moving_speed, np.float32), (n, 2))
    return occ, st, gl, me, ms


def _assert_rollouts_equal(a, b, i=None):
    for f in a._fields:
        x = np.asarray(getattr(a, f))
        y = np.asarray(getattr(b, f))
        y = y if i is None else y[i]
        assert np.array_equal(x, y, equal_nan=True), (f, i, x, y)


@pytest.mark.parametrize(
    "planner, moving",
    [
        ("apf", False),
        ("apf", True),
        ("hybrid", False),
        ("hybrid", True),
    ],
)
@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.slow_unless("native-apf-True")  # the others run the same engines
def test_a_problem_alone_equals_its_row_of_a_batch(planner, moving, backend, monkeypatch):
    n = 40
    occ, st, gl, me, ms = _problems(n, moving=moving)
    p = hybrid.default_params()

    def make(lanes):
        cfg = hybrid.HybridConfig(
            apf=apf.APFConfig(max_steps=600, record="every_k", lanes=lanes, backend=backend), max_pocket=4
        )
        if planner == "apf":
            return lambda o, s, g, e, v: hybrid.apf_plan(o, s, g, p, e, v, config=cfg)
        return lambda o, s, g, e, v: hybrid.hybrid_plan(o, s, g, p, e, v, config=cfg).rollout

    # the JAX engine on refilled lanes (13 for 40 problems: several waves, the last one
    # partial); test_apf_native holds its batches against the native kernel, which runs each
    # problem on its own. The hybrid's rollouts run the same engine.
    lanes = 13 if backend == "jax" else 1024
    batch = jax.jit(jax.vmap(make(lanes)))
    batched = batch(occ, st, gl, me, ms)
    if backend == "native":  # the batch split over 1 or 2 threads (the kernel reads this per call)
        with monkeypatch.context() as m:
            m.setenv("JAXPLAN_NATIVE_THREADS", "1")
            _assert_rollouts_equal(batch(occ, st, gl, me, ms), batched)
    single = jax.jit(make(lanes))
    for i in range(0, n, 5):
        _assert_rollouts_equal(single(occ[i], st[i], gl[i], me[i], ms[i]), batched, i)
    statuses = set(np.asarray(batched.status).tolist())
    assert Status.OK in statuses and len(statuses) >= 2  # the batch mixes outcomes


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.slow
def test_nested_vmap_maps_x_params_equals_single_runs(backend):
    occ, st, gl, _, _ = _problems(6, moving=False)
    cfg = apf.APFConfig(max_steps=500, record="none", backend=backend)
    k_rep = jnp.array([5.0, 20.0, 40.0])

    def run(o, s, g, k):
        return apf.rollout(o, s, g, apf.default_params(k_rep=k), config=cfg)

    grid_out = jax.jit(jax.vmap(jax.vmap(run, (None, None, None, 0)), (0, 0, 0, None)))(occ, st, gl, k_rep)
    assert grid_out.steps.shape == (6, 3)
    one = jax.jit(run)
    for i in range(6):
        for j in range(3):
            r = one(occ[i], st[i], gl[i], k_rep[j])
            for f in r._fields:
                np.testing.assert_array_equal(
                    np.asarray(getattr(r, f)), np.asarray(getattr(grid_out, f))[i, j]
                )


@pytest.mark.slow
@pytest.mark.parametrize("backend", BACKENDS)
def test_record_modes_agree_and_online_metrics_match_the_trajectory(backend):
    occ, st, gl, me, ms = _problems(24, moving=True)
    p = apf.default_params()
    out = {}
    for rec in ("full", "every_k", "none"):
        cfg = apf.APFConfig(max_steps=500, record=rec, record_every=7, backend=backend)
        run = jax.vmap(lambda o, s, g, e, v, cfg=cfg: apf.rollout(o, s, g, p, e, v, config=cfg))
        out[rec] = jax.jit(run)(occ, st, gl, me, ms)
    full, every, none = out["full"], out["every_k"], out["none"]
    for f in full._fields:
        if f not in ("traj", "n_points"):
            np.testing.assert_array_equal(np.asarray(getattr(full, f)), np.asarray(getattr(none, f)))
            np.testing.assert_array_equal(np.asarray(getattr(full, f)), np.asarray(getattr(every, f)))
    assert (
        full.traj.shape == (24, 501, 2) and every.traj.shape == (24, 73, 2) and none.traj.shape == (24, 1, 2)
    )
    np.testing.assert_array_equal(np.asarray(none.traj[:, 0]), np.asarray(full.final))
    for i in range(24):
        n = int(full.steps[i])
        tr = np.asarray(full.traj[i])
        assert int(full.n_points[i]) == n + 1
        np.testing.assert_array_equal(tr[n], np.asarray(full.final[i]))
        np.testing.assert_array_equal(tr[n:], np.broadcast_to(tr[n], tr[n:].shape))  # tail repeats
        rows = list(range(0, n + 1, 7)) + ([n] if n % 7 else [])
        assert int(every.n_points[i]) == len(rows)
        np.testing.assert_array_equal(np.asarray(every.traj[i, : len(rows)]), tr[rows])
        e = np.asarray(every.traj[i])
        np.testing.assert_array_equal(
            e[len(rows) :], np.broadcast_to(tr[n], e[len(rows) :].shape)
        )  # its tail
        # border="wall" (default): the cells outside the map are obstacles, so the reference
        # clearance is taken on the map framed by 3 obstacle cells (more than rho0_max = 2)
        framed = jnp.pad(occ[i], 3, constant_values=True)
        m = metrics.path_metrics(framed, full.traj[i] + 3.0, full.n_points[i], 1e-3, clear_cap=2.0)
        np.testing.assert_allclose(float(full.length[i]), float(m.length), rtol=1e-4, atol=1e-4)
        np.testing.assert_allclose(float(full.turn_angle[i]), float(m.total_turn), rtol=1e-3, atol=1e-3)
        assert abs(int(full.n_turns[i]) - int(m.n_turns)) <= max(2, 0.02 * int(m.n_turns))
        np.testing.assert_allclose(float(full.max_curvature[i]), float(m.max_curvature), rtol=1e-3, atol=1e-3)
        np.testing.assert_allclose(float(full.min_clear_static[i]), float(m.min_clearance), atol=1e-5)
        pos = jax.vmap(apf.moving_positions, (None, None, 0))(me[i], ms[i], jnp.arange(n + 1) * 0.05)
        gap = np.maximum(np.abs(tr[: n + 1, None] - np.asarray(pos)) - 0.5, 0.0)
        clr_m = np.sqrt((gap**2).sum(-1)).min()
        np.testing.assert_allclose(float(full.min_clear_moving[i]), clr_m, atol=1e-4)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.slow
def test_stall_rule_is_the_displacement_over_the_window(backend):
    occ, st, gl, _, _ = _problems(48, moving=False)
    win = 40
    cfg = apf.APFConfig(max_steps=400, stall_window=win, backend=backend)
    p = apf.default_params()
    r = jax.jit(jax.vmap(lambda o, s, g: apf.rollout(o, s, g, p, config=cfg)))(occ, st, gl)
    thr = 0.1 * win * 0.05
    n_stalled = 0
    for i in range(48):
        n = int(r.steps[i])
        if n < win:
            assert int(r.status[i]) != Status.STALLED
            continue
        tr = np.asarray(r.traj[i])
        disp = np.linalg.norm(tr[win : n + 1] - tr[: n + 1 - win], axis=-1)  # steps win..n
        if int(r.status[i]) == Status.STALLED:
            n_stalled += 1
            assert disp[-1] < thr and np.all(disp[:-1] >= thr)
        elif int(r.status[i]) == Status.OUT_OF_STEPS:
            assert np.all(disp >= thr)
    assert n_stalled >= 3


def _loop_copies(hlo: str, min_elems: int) -> list[str]:
    """Copy instructions of at least ``min_elems`` elements inside while-loop bodies of an
    optimized HLO text (a copy there runs at every step)."""
    bodies = set(re.findall(r"body=%([\w.\-]+)", hlo))
    assert bodies, "no while loop found"
    out = []
    for block in re.split(r"\n(?=%|ENTRY)", hlo):
        name = block.split(" ", 1)[0].lstrip("%")
        if name not in bodies:
            continue
        for m in re.finditer(r"= (\w+)\[([\d,]*)\][^ ]* copy\(", block):
            dims = [int(d) for d in m.group(2).split(",") if d]
            if dims and int(np.prod(dims)) >= min_elems:
                out.append(m.group(0))
    return out


@pytest.mark.slow
@pytest.mark.parametrize("use_traj", [False, True])
def test_loop_updates_its_buffers_in_place(use_traj):
    occ, st, gl, _, _ = _problems(64, moving=False)
    cfg = apf.APFConfig(max_steps=300, record="full", lanes=32, stall_window=100, backend="jax")
    p = apf.default_params()
    traj = jnp.broadcast_to(jnp.linspace(0.0, 10.0, 20)[:, None], (64, 20, 2)) if use_traj else None

    def run(o, s, g, tr):
        return apf.rollout(o, s, g, p, traj=tr, n_traj=20 if use_traj else None, config=cfg)

    hlo = jax.jit(jax.vmap(run)).lower(occ, st, gl, traj).compile().as_text()
    # the ring buffers hold 32 lanes x 100 steps, the record buffer 64 x 301 rows x 2
    assert _loop_copies(hlo, 32 * 100) == []


def engine_problems(st, gl):
    """:class:`engine.Problems` of plain APF runs with Table 3 gains, problem ``i`` on map ``i``."""
    n = len(st)
    p = jax.tree.map(lambda x: jnp.broadcast_to(x, (n,)), apf.default_params())
    zeros = jnp.zeros(n, jnp.int32)
    return engine.Problems(
        jnp.arange(n), zeros, zeros, st.astype(jnp.float32), gl.astype(jnp.float32), p,
        jnp.zeros((n, 0, 2, 2)), jnp.zeros((n, 0)),
    )  # fmt: skip


@pytest.mark.slow
def test_refill_keeps_lanes_busy():
    occ, st, gl, _, _ = _problems(256, moving=False)
    pb = engine_problems(st, gl)
    cfg = apf.APFConfig(max_steps=800, record="none", lanes=16, backend="jax")
    ro, stats = engine.run_batch(occ, jnp.zeros((1, 1, 2)), pb, config=cfg, use_traj=False)
    slots = int(stats.slots)
    assert stats.lanes == 16
    assert int(stats.useful) == int(np.sum(np.asarray(ro.steps) + 1))
    assert int(stats.useful) / slots > 0.8  # a fixed batch of 256 would be near mean / max steps
    assert int(stats.useful) / (256 * (int(ro.steps.max()) + 1)) < 0.7


@pytest.mark.parametrize(
    "field, value, match",
    [
        ("k_rep", float("nan"), "k_rep"),
        ("k_att", float("nan"), "k_att"),
        ("k_rep", -20.0, "k_rep"),
        ("step_apf", 0.0, "step_apf"),
        ("rho0", 3.5, "rho0_max"),
        ("eps", 0.0, "eps"),
    ],
)
@pytest.mark.slow
def test_bad_parameters_are_refused_or_flagged(field, value, match):
    sc = paper_scenario()
    p = hybrid.default_params()
    bad = p._replace(apf=p.apf._replace(**{field: jnp.float32(value)}))
    cfg = hybrid.HybridConfig(apf=apf.APFConfig(max_steps=1500, record="none"), max_pocket=4)
    with pytest.raises(ValueError, match=match):
        hybrid.hybrid_plan(sc.occ, sc.start, sc.goal, bad, config=cfg)
    with pytest.raises(ValueError, match=match):
        hybrid.apf_plan(sc.occ, sc.start, sc.goal, bad, config=cfg)
    # inside jit the lane says INVALID_INPUT at step 0; a good lane next to it is untouched
    both = jax.tree.map(lambda a, b: jnp.stack([a, b]), p, bad)
    run = jax.jit(jax.vmap(lambda q: hybrid.hybrid_plan(sc.occ, sc.start, sc.goal, q, config=cfg)))
    r = run(both)
    assert r.status.tolist()[1] == Status.INVALID_INPUT and int(r.rollout.steps[1]) == 0
    assert r.status.tolist()[0] == Status.OK


@pytest.mark.slow
def test_bad_points_and_hybrid_params():
    sc = paper_scenario()
    p = hybrid.default_params()
    for start, match in (((-1, 3), "start"), ((3, 40), "start"), ((float("nan"), 1.0), "start")):
        with pytest.raises(ValueError, match=match):
            hybrid.apf_plan(sc.occ, np.array(start, np.float32), sc.goal, p)
    obstacle = np.argwhere(sc.occ)[0]
    with pytest.raises(ValueError, match="goal"):
        hybrid.hybrid_plan(sc.occ, sc.start, obstacle, p)
    for field, value in (("w", 2.0), ("spacing", 0.0), ("clearance", -1.0), ("clearance", 5.0)):
        with pytest.raises(ValueError, match=field):
            hybrid.hybrid_plan(sc.occ, sc.start, sc.goal, p._replace(**{field: jnp.float32(value)}))
    r = jax.jit(lambda q: hybrid.hybrid_plan(sc.occ, sc.start, sc.goal, q))(
        p._replace(spacing=jnp.float32(0.0))
    )
    assert int(r.status) == Status.INVALID_INPUT


@pytest.mark.slow
def test_raising_rho0_max_covers_larger_radii():
    """rho0 = 3.5 runs with rho0_max = 4 and its force equals the field's gradient."""
    rng = np.random.default_rng(3)
    occ = rng.random((14, 14)) < 0.2
    cfg = apf.APFConfig(rho0_max=4.0)
    p = apf.default_params(rho0=3.5)
    for _ in range(8):
        q = rng.uniform(0, 13, 2).astype(np.float32)
        want = np.asarray(potentials.potential_force(occ, q, np.array([1.0, 1.0]), p, config=cfg))
        got = np.asarray(apf.apf_force(occ, q, np.array([1.0, 1.0]), p, config=cfg))
        assert np.linalg.norm(got - want) <= 1e-4 * np.linalg.norm(want) + 1e-4
    # and the smaller window would not: cells beyond 2 + 1 are out of its reach
    assert len(engine.window_cells(4.0)) > len(engine.window_cells(2.0))


@pytest.mark.slow
def test_run_metrics_of_a_hybrid_batch():
    occ, st, gl, _, _ = _problems(8, moving=False)
    cfg = hybrid.HybridConfig(apf=apf.APFConfig(max_steps=500, record="none"), max_pocket=4)
    res = jax.jit(jax.vmap(lambda o, s, g: hybrid.hybrid_plan(o, s, g, hybrid.default_params(), config=cfg)))(
        occ, st, gl
    )
    m = jax.jit(metrics.batch_run_metrics)(occ, res)
    assert m["status"].tolist() == res.status.tolist()
    np.testing.assert_array_equal(np.asarray(m["length"]), np.asarray(res.rollout.length))
    assert set(m) >= {"search_cost", "traj_length", "turn_angle", "min_clear_moving"}


@pytest.mark.slow
def test_the_border_repels_as_a_wall_unless_open():
    """With strong, wide repulsion the open border lets the robot be pushed off the map
    (a collision); the default wall border keeps every robot on the map."""
    occ, st, gl = random_problems(0, 512, (20, 20), 0.15)
    p = hybrid.default_params(k_rep=40.0, rho0=3.0)
    off = {}
    for border in ("open", "wall"):
        cfg = hybrid.HybridConfig(
            apf=apf.APFConfig(max_steps=1200, rho0_max=3.0, record="none", border=border)
        )
        ro = jax.jit(jax.vmap(lambda o, s, g, cfg=cfg: hybrid.apf_plan(o, s, g, p, config=cfg)))(occ, st, gl)
        cell = np.floor(np.asarray(ro.final) + 0.5)
        outside = ((cell < 0) | (cell >= 20)).any(axis=1)
        assert np.all(np.asarray(ro.status)[outside] == Status.COLLISION)
        off[border] = int(outside.sum())
    assert off["open"] >= 3 and off["wall"] == 0
