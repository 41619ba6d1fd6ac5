"""The tuning families (generators, placement, settings), the gradient check and the
generalisation matrix of sweeps/tune_methods.py."""

import json
import pathlib
import runpy
import sys

import jax
import numpy as np
import pytest

from jaxplan import tune
from jaxplan.maps import _structured as structured
from jaxplan.tune._gradcheck import gradient_check, smoothed_differences

ROOT = pathlib.Path(__file__).parent.parent


@pytest.mark.slow
@pytest.mark.slow
def test_passages_walls_have_one_gap_each_off_the_border():
    keys = jax.random.split(jax.random.key(3), 4)
    for vertical in (True, False):
        occ = np.asarray(
            jax.vmap(lambda k, v=vertical: structured.passages(k, (17, 23), n=3, gap=2, vertical=v))(keys)
        )
        for m in occ:
            walls = m.T if vertical else m  # one wall per row of this view
            lines = [i for i in range(walls.shape[0]) if walls[i].any()]
            assert len(lines) == 3
            for i in lines:
                free = np.nonzero(~walls[i])[0]
                assert free.size == 2 and free[1] == free[0] + 1  # one gap of 2 cells
                assert 0 < free[0] and free[1] < walls.shape[1] - 1  # never at the border


@pytest.mark.slow
@pytest.mark.slow
def test_goal_at_wall_puts_the_goal_next_to_an_obstacle():
    keys = jax.random.split(jax.random.key(0), 8)
    pb = jax.vmap(lambda k: structured.problem(k, (20, 20), "rectangles", {"n": 8}, goal_at_wall=True))(keys)
    for occ, g, ok in zip(np.asarray(pb.occ), np.asarray(pb.goal), np.asarray(pb.ok)):
        assert ok and not occ[g[0], g[1]]
        nb = [(g[0] + dr, g[1] + dc) for dr, dc in ((1, 0), (-1, 0), (0, 1), (0, -1))]
        assert any(0 <= r < 20 and 0 <= c < 20 and occ[r, c] for r, c in nb)


def test_every_family_is_a_valid_setting():
    for name in tune.FAMILIES:
        s = tune.family_settings(name)
        tune.check_settings(s)
        assert s.size == 64 and s.max_steps == 0  # derived from the run's maps
    with pytest.raises(ValueError, match="family must be one of"):
        tune.family_settings("nope")


@pytest.mark.slow
def test_a_derived_rollout_cap_is_the_plans_cap_of_the_longest_trajectory():
    from jaxplan.planner import step_cap

    s = tune.family_settings("passages-64", size=24, n_train=6, n_val=4)
    with pytest.raises(ValueError, match="resolved by tune.resolve_max_steps"):
        tune.hybrid_config(s)  # never a rollout with the placeholder
    train, val, test, _ = tune.problem_sets(s, 4)
    r = tune.resolve_max_steps(s, train, val, test)
    longest = max(float(np.asarray(p.plan.traj_length).max()) for p in (train, val, test))
    assert r.max_steps == step_cap(longest, 0.05) and r._replace(max_steps=0) == s
    assert tune.hybrid_config(r).apf.max_steps == r.max_steps
    assert tune.resolve_max_steps(s._replace(max_steps=700), train).max_steps == 700  # a set cap stays


def test_smoothed_central_differences_of_a_quadratic_are_its_mean_gradient():
    rng = np.random.default_rng(0)
    a = rng.normal(size=(3, 3))
    a = a @ a.T
    b = rng.normal(size=3)
    f = lambda p: {"q": np.einsum("qi,ij,qj->q", p, a, p) + p @ b}  # noqa: E731
    u0, eps = rng.normal(size=3), 0.3 * rng.normal(size=(5, 3))
    r = smoothed_differences(f, u0, eps, 0.25, -b)
    want = np.mean([2 * a @ (u0 + e) + b for e in eps], axis=0)  # exact for a quadratic
    np.testing.assert_allclose(r["q"]["fd"], want, rtol=1e-9, atol=1e-9)
    assert r["q"]["value"] == pytest.approx(np.mean(f(u0 + eps)["q"]))
    cos = float(-b @ want / np.linalg.norm(b) / np.linalg.norm(want))
    assert r["q"]["cosine"] == pytest.approx(cos)
    step = u0 - 0.25 * want / np.linalg.norm(want)
    assert r["q"]["descent_fd"] == pytest.approx(np.mean(f(step + eps)["q"]))


@pytest.mark.slow
@pytest.mark.slow
def test_gradient_check_unsmoothed_value_is_the_evaluated_failure_rate():
    from jaxplan import apf

    s = tune.TuneSettings(size=10, max_steps=300, surrogate=tune.SurrogateConfig(horizon=30))
    pb = tune.make_problems(s, "val", 6)
    r = gradient_check(jax.random.key(0), pb, s, sigma=0.0, n_smooth=1)
    assert r["n_smooth"] == 1 and r["n"] == pb.occ.shape[0]
    ev = tune.evaluate(pb, apf.default_params(), config=tune.hybrid_config(s))  # an independent path
    assert r["failure"]["value"] == pytest.approx(1.0 - tune.summarize(ev)["rate"])
    assert np.isfinite(r["surrogate"]["grad"]).all() and np.isfinite(r["distance"]["fd"]).all()
    for o in ("failure", "distance"):
        c = r[o]["cosine"]
        assert np.isnan(c) or -1.0 <= c <= 1.0


@pytest.mark.slow
@pytest.mark.slow
def test_tune_methods_generalisation_matrix_and_plot(tmp_path, monkeypatch):
    """Two families in the small mode: the matrix's diagonal is each family's own test result."""
    png = tmp_path / "g.png"
    argv = ["tune_methods.py", "--quick", "--out", str(tmp_path), "--families", "passages-64,goal-wall-64"]
    argv += ["--methods", "random", "--generalise", "random", "--plot", str(png)]
    monkeypatch.setattr(sys, "argv", argv)
    with pytest.raises(SystemExit) as e:
        runpy.run_path(str(ROOT / "sweeps" / "tune_methods.py"), run_name="__main__")
    assert e.value.code == 0
    res = json.loads((tmp_path / "results.json").read_text())
    gen = json.loads((tmp_path / "generalisation.json").read_text())
    assert gen["families"] == ["passages-64", "goal-wall-64"]
    for i, r in enumerate(res):
        assert gen["rate"][i][i] == pytest.approx(r["methods"]["random"]["summary"]["rate"])
        assert gen["n"][i][i] == r["n_test"]
    assert png.stat().st_size > 10_000


@pytest.mark.slow
@pytest.mark.slow
def test_moving_obstacles_of_a_map_do_not_depend_on_the_others_drawn():
    from jaxplan.tune._problems import moving_obstacles

    s = tune.family_settings("moving-64", size=16, density=0.1)
    occ = np.zeros((3, 16, 16), bool)
    start = np.array([[2, 2], [8, 8], [13, 3]], np.int32)
    ends, speed = moving_obstacles(s, np.array([5, 9, 11]), occ, start)
    one, sp1 = moving_obstacles(s, np.array([9]), occ[1:2], start[1:2])
    np.testing.assert_array_equal(np.asarray(ends)[1:2], np.asarray(one))
    np.testing.assert_array_equal(np.asarray(speed)[1:2], np.asarray(sp1))
    assert ends.shape == (3, 24, 2, 2) and bool(((speed >= 1.0) & (speed <= 2.0)).all())
    d = np.linalg.norm(np.asarray(ends)[:, :, 0] - start[:, None].astype(np.float32), axis=-1)
    assert (d >= 4.0).all()  # no obstacle starts within `clear` of the robot
    none = moving_obstacles(tune.TuneSettings(), np.array([1, 2]), occ[:2], start[:2])
    assert none[0].shape == (2, 0, 2, 2) and none[1].shape == (2, 0)
    with pytest.raises(ValueError, match="moving: unknown option"):
        tune.check_settings(s._replace(moving={"m": 3}))


@pytest.mark.slow
@pytest.mark.slow
def test_grid_on_the_tuners_rollouts_picks_the_sweep_runners_cell(tmp_path):
    """Without moving obstacles, grid_rollouts and the sweep runner's grid run the same rollouts."""
    s = tune.TuneSettings(size=12, density=0.2, n_train=12, max_steps=400)
    train = tune.make_problems(s, "train", 12)
    grid = {"k_rep": [2.5, 20.0], "k_att_tra": [3.0, 12.0], "rho0": [0.5, 2.0]}
    a = tune.grid_baseline(s, train, str(tmp_path / "g"), grid=grid, n_maps=12, progress=False)
    b = tune.grid_rollouts(s, train, grid=grid, n_maps=12, cells_per_call=3)
    assert a["cell"] == b["cell"] and a["rate"] == b["rate"] and a["rollouts"] == b["rollouts"]
    with pytest.raises(ValueError, match="no moving obstacles"):
        tune.grid_baseline(s._replace(moving={"n": 2}), train, str(tmp_path / "h"), grid=grid, n_maps=12)


@pytest.mark.slow
def test_the_training_loss_sees_moving_obstacles_only_when_asked():
    from jaxplan import apf
    from jaxplan.tune._gradcheck import surrogate_gradient

    s = tune.family_settings("moving-64", size=16, n_train=4, max_steps=400)
    s = s._replace(moving={"n": 12, "min_len": 4, "max_len": 8, "speed": (0.5, 1.0), "clear": 2.0})
    pb = tune.make_problems(s, "val", 4)
    sc = tune.SurrogateConfig(horizon=60)
    plain = tune.TuneSettings(size=16, n_train=4, max_steps=400, surrogate=sc)
    blind = surrogate_gradient(pb, s._replace(surrogate=sc), apf.default_params())
    same = surrogate_gradient(
        pb._replace(moving_ends=pb.moving_ends[:, :0], moving_speed=pb.moving_speed[:, :0]),
        plain,
        apf.default_params(),
    )
    seen = surrogate_gradient(pb, s._replace(surrogate=sc._replace(moving=True)), apf.default_params())
    assert blind[0] == same[0] and np.array_equal(blind[1], same[1])  # off: as if there were none
    assert seen[0] != blind[0] and np.all(np.isfinite(seen[1]))
