"""jaxplan.tune: the surrogate's gradient against central finite differences (float64), finite
gradients at colliding and stalling rollouts, the reparametrisation, and ``jaxplan tune``
end to end (params.json round trip, the grid baseline on the sweep's maps, Ctrl-C, errors).

Small maps (10 x 10), short horizons and a handful of gradient steps keep the module fast;
every compiled function is shared through the module's cache (one size, one config).
"""

import json
import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxplan import apf, hybrid, tune
from jaxplan.status import Status

SIZE = 10
SETTINGS = tune.TuneSettings(size=SIZE, density=0.15)
FIVE = ("k_att", "k_rep", "rho0", "k_att_tra", "rho0_tra")  # every gain the issue names
TERMS = ("final_dist", "mean_dist", "excess_length", "turn", "clearance")
POINTS = {
    "table3": {},
    "tuned-like": dict(k_att=60.0, k_rep=3.0, rho0=1.9, k_att_tra=13.0, rho0_tra=1.8),
    "between": dict(k_att=35.0, k_rep=8.0, rho0=1.2, k_att_tra=6.0, rho0_tra=1.4),
}


@pytest.fixture(scope="module")
def problems():
    return tune.make_problems(SETTINGS, "train", 8)


def _terms_and_loss(pb, space, base, sc):
    """``f(raw, i) -> (terms (5,), loss, reached)`` of map ``i`` of ``pb`` at gains ``raw``."""

    def f(raw, i):
        p = tune.from_raw(raw, base, space)
        out = tune.surrogate_rollout(
            pb.occ[i], pb.start[i], pb.goal[i], p, pb.traj[i], pb.plan.n_traj[i], surrogate=sc
        )
        return jnp.stack([getattr(out, t) for t in TERMS]), out.loss, out.reached

    return f


@pytest.mark.slow
def test_gradient_matches_central_differences(problems):
    """Reverse-mode derivatives of every loss term against central differences of the same
    surrogate, in float64, at 3 gain settings x 4 maps along random directions of the 5 tuned
    gains. A (case, term) counts as smooth where the differences at h = 1e-5 and 1e-6 agree
    (no kink of a min / max / clip within h); there the relative error must be < 1e-2, and
    most pairs must be smooth. The loss gradient must be the weighted sum of the term
    gradients, the length and turning terms gated by the (held fixed) soft arrival."""
    space = tune.Space(FIVE)
    maps = np.arange(4)
    rng = np.random.default_rng(0)
    with jax.enable_x64(True):
        sc = tune.SurrogateConfig(horizon=80, dtype="float64")
        base = apf.APFParams(*(jnp.float64(v) for v in apf.APFParams()))
        f = _terms_and_loss(problems, space, base, sc)
        raws, dirs, idx = [], [], []
        for over in POINTS.values():
            r0 = tune.to_raw(apf.default_params(**over), space)
            for i in maps:
                raws.append(np.array([float(r0[n]) for n in space.names]))
                dirs.append(rng.normal(size=len(space.names)))
                idx.append(i)
        raws, dirs, idx = np.array(raws), np.array(dirs), np.array(idx)
        as_dict = lambda x: dict(zip(space.names, x))  # noqa: E731

        @jax.jit
        def derivs(x, i):
            def terms_and_loss(y):
                t, loss, _ = f(as_dict(y), i)
                return jnp.concatenate([t, loss[None]])

            both = jax.jacrev(terms_and_loss)(x)  # (5 terms + the loss, 5 gains): one reverse pass
            t, _, reached = f(as_dict(x), i)
            return both[:-1], both[-1], reached, t

        # one compiled program (batch of 12) for the derivatives and the shifted evaluations
        run = jax.jit(jax.vmap(derivs))
        jac, g_loss, reached, _ = run(jnp.asarray(raws), jnp.asarray(idx))
        ad = np.einsum("ctg,cg->ct", np.asarray(jac), dirs)
        fd = {}
        for h in (1e-5, 1e-6):
            plus, minus = (
                np.asarray(run(jnp.asarray(raws + d * h * dirs), jnp.asarray(idx))[3]) for d in (1, -1)
            )
            fd[h] = (plus - minus) / (2 * h)
        assert np.all(np.isfinite(ad)) and np.all(np.isfinite(np.asarray(g_loss)))
        smooth = np.abs(fd[1e-5] - fd[1e-6]) <= 1e-4 * np.maximum(np.abs(fd[1e-6]), 1e-6)
        rel = np.abs(ad - fd[1e-6]) / np.maximum(np.abs(fd[1e-6]), 1e-6)
        assert smooth.mean() >= 0.75, f"only {smooth.mean():.2f} of the (case, term) pairs are smooth"
        assert np.all(rel[smooth] < 1e-2), f"worst relative error {rel[smooth].max():.3g}"
        assert np.any(np.abs(fd[1e-6][smooth]) > 1e-3)  # not a comparison of zeros
        w = np.array([sc.w_final, sc.w_mean, sc.w_excess, sc.w_turn, sc.w_clear])
        gate = np.stack(
            [np.ones_like(reached), np.ones_like(reached), reached, reached, np.ones_like(reached)], 1
        )
        composed = np.einsum("ct,ctg->cg", w * np.asarray(gate), np.asarray(jac))
        np.testing.assert_allclose(np.asarray(g_loss), composed, rtol=1e-8, atol=1e-12)


@pytest.mark.slow
def test_gradient_finite_at_collisions_stalls_and_extremes(problems):
    """The float32 training gradient (APF and fusion surrogates) is finite where the real
    planner collides (repulsion switched almost off, a wall across the way), stalls (a U trap;
    random maps where the Table 3 fusion stalls), starts at the goal, and at extreme gains."""
    sc = tune.SurrogateConfig(horizon=120)
    wall = np.zeros((11, 11), bool)
    wall[1:9, 5] = True
    trap = np.zeros((11, 11), bool)
    trap[3:8, 6] = True
    trap[3, 3:7] = True
    trap[7, 3:7] = True
    t3, weak = apf.default_params(), apf.default_params(k_rep=1e-3)
    cases = [  # occ, start, goal, gains
        (wall, (4, 1), (4, 8), weak),
        (trap, (5, 4), (5, 9), t3),
        (wall, (4, 2), (4, 2), t3),  # start at the goal: zero force
        (wall, (4, 3), (4, 8), apf.default_params(k_att=1e-4, k_rep=1e4, rho0=1.99)),
        (wall, (4, 3), (4, 8), apf.default_params(k_att=1e4, k_rep=1e-4, rho0=0.26)),
    ]
    occ, start, goal = (jnp.asarray(np.array([c[i] for c in cases])) for i in range(3))
    params = jax.tree.map(lambda *v: jnp.stack(v), *[c[3] for c in cases])
    cfg = apf.APFConfig(max_steps=600, record="none")
    real = jax.jit(jax.vmap(lambda o, s, g, p: hybrid.apf_plan(o, s, g, p, config=cfg)))
    status = np.asarray(real(occ, start, goal, params).status)
    assert status[0] == Status.COLLISION and status[1] == Status.STALLED, status
    space = tune.Space(tune.DEFAULT_TUNED["apf"])

    def loss(raw, o, s, g, base):
        p = tune.from_raw(raw, base, space)
        return tune.surrogate_rollout(o, s.astype(jnp.float32), g.astype(jnp.float32), p, surrogate=sc).loss

    raws = jax.tree.map(lambda *v: jnp.stack(v), *[tune.to_raw(c[3], space) for c in cases])
    value, grad = jax.jit(jax.vmap(jax.value_and_grad(loss)))(raws, occ, start, goal, params)
    assert np.all(np.isfinite(np.asarray(value)))
    assert all(np.all(np.isfinite(np.asarray(v))) for v in grad.values()), grad
    # the fusion surrogate on the random maps where the real Table 3 fusion stalls
    ev = tune.evaluate(problems, t3, config=tune.hybrid_config(SETTINGS))
    stalled = np.nonzero(ev["status"] == Status.STALLED)[0]
    assert stalled.size >= 2
    hspace = tune.Space(FIVE)
    pb = tune._problems.take(problems, jnp.asarray(stalled))

    def hloss(raw, base):
        p = tune.from_raw(raw, base, hspace)
        out = tune.surrogate_batch(p, pb.occ, pb.start, pb.goal, pb.traj, pb.plan.n_traj, surrogate=sc)
        return jnp.mean(out.loss)

    hvg = jax.jit(jax.value_and_grad(hloss))
    for over in ({}, dict(k_att=1e4, k_rep=1e-4, k_att_tra=1e-4, rho0_tra=1e-3)):
        p = apf.default_params(**over)
        value, grad = hvg(tune.to_raw(p, hspace), p)
        assert np.isfinite(float(value)) and all(np.isfinite(float(v)) for v in grad.values()), over


def test_reparametrisation_keeps_gains_in_range():
    space = tune.Space(("k_att", "k_rep", "rho0", "k_att_tra", "rho0_tra"))
    base = apf.default_params(k_att=7.0, k_rep=3.0, rho0=1.2, k_att_tra=0.5, rho0_tra=1.7)
    back = tune.from_raw(tune.to_raw(base, space), base, space)
    for n in space.names:
        assert float(getattr(back, n)) == pytest.approx(float(getattr(base, n)), rel=1e-5)
    for big in (-30.0, 30.0):
        p = tune.from_raw({n: jnp.float32(big) for n in space.names}, base, space)
        assert space.rho0_min <= float(p.rho0) <= space.rho0_max
        assert all(float(getattr(p, n)) >= 0 for n in space.names)
    apf.check_params(tune.from_raw(tune.to_raw(apf.default_params(), space), base, space))
    with pytest.raises(ValueError, match="k_rep must be > 0"):
        tune.to_raw(apf.default_params(k_rep=0.0), space)


# --------------------------------------------------------------------------------------
# jaxplan tune end to end (one small run shared by the tests below)
# --------------------------------------------------------------------------------------

CLI = [
    "--size", str(SIZE), "--maps", "8", "--val-maps", "8", "--test-maps", "8", "--grid-maps", "8",
    "--grid-param", "k_rep=5,20", "--grid-param", "k_att_tra=3,12", "--steps", "4", "--batch", "4",
    "--eval-every", "2", "--horizon", "40", "--no-progress",
]  # fmt: skip


@pytest.fixture(scope="module")
def cli_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("tune")
    rc = tune.main(["--out", str(out), *CLI])
    return rc, out


@pytest.mark.slow
def test_cli_smoke_run_writes_everything(cli_run):
    rc, out = cli_run
    assert rc == 0
    for name in ("params.json", "summary.md", "learning_curve.png", "learning_curve.pdf"):
        assert (out / name).stat().st_size > 0, name
    doc = json.loads((out / "params.json").read_text())
    assert set(doc["params"]) == set(apf.APFParams._fields)
    assert doc["tuned"] == list(tune.DEFAULT_TUNED["hybrid"])
    assert {"jax", "jaxplan", "optax"} <= set(doc["versions"])
    assert doc["config"]["size"] == SIZE and doc["config"]["steps"] == 4
    assert doc["result"]["rollouts"]["surrogate"] == 4 * 4
    t = doc["test"]
    assert set(t["summary"]) == {"tuned", "table3", "grid_best"}
    for s in t["summary"].values():
        lo, hi = s["ci95"]
        assert 0.0 <= lo <= s["rate"] <= hi <= 1.0 and s["n"] == t["n"]
    g = doc["grid"]
    assert g["combos"] == 4 and g["rollouts"] == 4 * g["n_maps"]
    assert t["rollouts"]["grid_best"] == g["rollouts"] and t["rollouts"]["table3"] == 0
    text = (out / "summary.md").read_text()
    assert "grid_best" in text and "Wilson" in text


@pytest.mark.slow
def test_params_json_round_trip(cli_run):
    _, out = cli_run
    doc = json.loads((out / "params.json").read_text())
    hp, doc2 = tune.load_params(str(out / "params.json"))
    assert doc2 == doc
    for n, v in doc["params"].items():
        assert np.float32(getattr(hp.apf, n)) == np.float32(v), n  # float32 -> JSON -> float32 exact
    assert float(hp.w) == doc["hybrid"]["w"]
    hybrid.check_params(hp)
    bad = out / "bad.json"
    bad.write_text(json.dumps({**doc, "params": {**doc["params"], "k_nope": 1.0}}))
    with pytest.raises(ValueError, match="k_nope"):
        tune.load_params(str(bad))


@pytest.mark.slow
def test_grid_baseline_is_the_sweep_of_the_tuners_maps(cli_run):
    """The grid sweep (jaxplan.sweep) ran the first training maps of the tuning run with the
    same planner: its statuses for a cell equal tune.evaluate's on those maps."""
    from jaxplan.sweep import load_results

    _, out = cli_run
    res = load_results(str(out / "grid_sweep"))
    settings = tune.TuneSettings(size=SIZE, n_train=8)
    train = tune.make_problems(settings, "train", 8)
    col = [i for i, c in enumerate(res["combos"]) if c == {"k_att_tra": 12.0, "k_rep": 5.0}][0]
    rows = np.searchsorted(res["map_index"], np.asarray(train.index))
    ev = tune.evaluate(
        train, apf.default_params(k_rep=5.0, k_att_tra=12.0), config=tune.hybrid_config(settings)
    )
    np.testing.assert_array_equal(res["status"][rows, col], ev["status"])
    np.testing.assert_allclose(res["length"][rows, col], ev["length"], rtol=1e-6)


def test_ctrl_c_leaves_a_usable_partial_result(tmp_path, monkeypatch):
    """An interrupt in the first gradient step (after the step-0 validation) returns 130 and
    leaves params.json (the validated gains, marked interrupted) and the curve."""

    def interrupt(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(tune._methods, "surrogate_batch", interrupt)
    rc = tune.main(["--out", str(tmp_path), *CLI])
    assert rc == 130
    doc = json.loads((tmp_path / "params.json").read_text())
    assert doc["interrupted"] == "tuning" and doc["result"]["steps_run"] == 0
    assert (tmp_path / "learning_curve.png").exists() and "test" not in doc
    hp, _ = tune.load_params(str(tmp_path / "params.json"))
    assert float(hp.apf.k_att) == pytest.approx(20.0)


@pytest.mark.parametrize(
    "args, message",
    [
        (["--planner", "astar"], "--planner must be one of"),
        (["--density", "2"], "--density must be"),
        (["--generator", "nope"], "--generator must be one of"),
        (["--generator-params", "{bad"], "not valid JSON"),
        (["--generator", "traps", "--generator-params", '{"nope": 1}'], "unknown option 'nope'"),
        (["--planner", "apf", "--tune", "k_att,rho0_tra"], "no effect on the apf planner"),
        (["--steps", "-1"], "--steps must be"),
        (["--grid-param", "k_rep"], "expected NAME=V1,V2"),
        (["--grid-param", "k_zzz=1,2"], "unknown parameter"),
        (["--max-steps", "0"], "must be >= 1 or 'auto'"),
        (["--max-steps", "many"], "expected an integer or 'auto'"),
    ],
)
def test_cli_errors_are_one_line_exit_2(tmp_path, capsys, args, message):
    with pytest.raises(SystemExit) as e:
        tune.main(["--out", str(tmp_path / "o"), *args])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1, err
    assert not os.path.exists(tmp_path / "o")


def test_jaxplan_cli_forwards_tune(tmp_path, capsys):
    from jaxplan import cli

    with pytest.raises(SystemExit) as e:
        cli.main(["tune", "--out", str(tmp_path), "--size", "2"])
    assert e.value.code == 2 and "--size must be" in capsys.readouterr().err


# --------------------------------------------------------------------------------------
# Gradient-free methods at a budget of real rollouts, families
# --------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def split_sets():
    # 8 maps per set: the sets compile with the module's other problem sets (one size, one count)
    s = tune.TuneSettings(size=SIZE, n_train=8, n_val=8, batch=8, eval_every=1, patience=2)
    return s, tune.make_problems(s, "train", 8), tune.make_problems(s, "val", 8)


def test_random_search_spends_its_budget_and_keeps_its_best(split_sets):
    s, train, val = split_sets
    r = tune.random_search(
        jax.random.key(1), train, val, s, budget=8 * 6 + 8, maps_per_eval=8, progress=False
    )
    assert r.rollouts == {"search": 6 * 8, "validation": 8, "total": 56} and r.steps_run == 6
    sub = tune._problems.take(train, np.arange(8))

    def rate(p):
        return float((tune.evaluate(sub, p, config=tune.hybrid_config(s))["status"] == Status.OK).mean())

    assert 1.0 - r.history["loss"][r.best_step] == max(1.0 - v for v in r.history["loss"])
    assert rate(r.params) == 1.0 - r.history["loss"][r.best_step] >= rate(apf.default_params())
    for n in s.names():  # inside the box
        lo, hi = tune.BOX[n]
        assert lo * 0.999 <= float(getattr(r.params, n)) <= hi * 1.001, n
    with pytest.raises(ValueError, match="buys no candidate"):
        tune.random_search(jax.random.key(1), train, val, s, budget=10, maps_per_eval=8, progress=False)


def test_evolution_strategy_stays_within_its_budget(split_sets):
    s, train, val = split_sets
    budget = 2 * (4 * 8) + 3 * 8 + 5  # two generations of 4 x 8 maps, three validations, a rest
    r = tune.evolution_strategy(
        jax.random.key(2), train, val, s, budget=budget, population=4, maps_per_eval=8, progress=False
    )
    assert r.rollouts["total"] <= budget and r.steps_run == 2
    assert r.rollouts == {"search": 64, "validation": 24, "total": 88}
    assert r.history["eval_step"] == [0, 1, 2]
    best = r.history["val_rate"][r.history["eval_step"].index(r.best_step)]
    assert best == max(r.history["val_rate"])  # the best validated mean is returned
    with pytest.raises(ValueError, match="even"):
        tune.evolution_strategy(jax.random.key(2), train, val, s, budget=budget, population=3, progress=False)


def test_default_budget_is_the_surrogates_most():
    s = tune.TuneSettings(steps=7, batch=4, eval_every=3)  # validations at steps 0, 3, 6 and 7
    assert tune.default_budget(s, 10) == 7 * 4 + 4 * 10


@pytest.mark.slow
def test_families_share_the_maps_of_a_split():
    s = tune.TuneSettings(size=SIZE, generator="clutter+traps")
    tune.check_settings(s)
    pb = tune.make_problems(s, "val", 6)
    one = tune.make_problems(s._replace(generator="traps"), "val", 3)
    n = int(pb.occ.shape[0]) - int(one.occ.shape[0])
    assert np.array_equal(np.asarray(pb.occ[n:]), np.asarray(one.occ))  # the traps part is the traps draw
    with pytest.raises(ValueError, match="twice"):
        tune.check_settings(s._replace(generator="traps+traps"))
    with pytest.raises(ValueError, match="generator must be one of"):
        tune.check_settings(s._replace(generator="traps+nope"))


@pytest.mark.parametrize(
    "args, message",
    [
        (["--method", "nope"], "invalid choice"),
        (["--budget", "0"], "--budget must be"),
        (["--method", "grid", "--grid-maps", "0"], "needs --grid-maps"),
        (["--generator", "clutter+traps"], "add --grid-maps 0"),
    ],
)
def test_method_errors_are_one_line(tmp_path, capsys, args, message):
    with pytest.raises(SystemExit) as e:
        tune.main(["--out", str(tmp_path / "o"), *args])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1, err


@pytest.mark.slow
def test_the_surrogate_sees_moving_obstacles_in_time():
    """A moving obstacle far from the robot changes nothing; one that crosses its straight
    line pushes the surrogate's path away from where the obstacle is at each step's time
    (``step_apf / robot_speed`` per step), and the gradient stays finite."""
    from jaxplan.apf._potentials import moving_positions

    occ = jnp.zeros((15, 15), bool)
    s, g = jnp.array([7.0, 2.0]), jnp.array([7.0, 12.0])
    p = apf.default_params(k_rep=5.0, rho0=1.5)
    sc = tune.SurrogateConfig(horizon=220)
    plain = tune.surrogate_rollout(occ, s, g, p, surrogate=sc)
    far = tune.surrogate_rollout(
        occ,
        s,
        g,
        p,
        moving_ends=jnp.array([[[0.0, 0.0], [0.0, 4.0]]]),
        moving_speed=jnp.array([1.0]),
        surrogate=sc,
    )
    np.testing.assert_array_equal(np.asarray(far.path), np.asarray(plain.path))
    ends, speed = jnp.array([[[1.0, 7.0], [13.0, 7.0]]]), jnp.array([1.2])
    seen = tune.surrogate_rollout(occ, s, g, p, moving_ends=ends, moving_speed=speed, surrogate=sc)
    t = jnp.arange(sc.horizon + 1) * p.step_apf / p.robot_speed
    obst = jax.vmap(lambda tt: moving_positions(ends, speed, tt)[0])(t)
    gap = lambda path: float(jnp.min(jnp.linalg.norm(path - obst, axis=-1)))  # noqa: E731
    assert gap(seen.path) > gap(plain.path) + 0.2, (gap(seen.path), gap(plain.path))
    assert float(seen.clearance) > 0.0 or gap(seen.path) > 0.75

    def loss(k):
        return tune.surrogate_rollout(
            occ, s, g, p._replace(k_rep=k), moving_ends=ends, moving_speed=speed, surrogate=sc
        ).loss

    assert np.isfinite(float(jax.grad(loss)(5.0)))
