"""The APF inputs' finite ranges (APFParams fields, moving obstacles' speeds and coordinates):
refused at the door, INVALID_INPUT inside jit on both backends; the fuzz suite's findings (an
overflowing gain or speed, a NaN neighbour lane) refused or equal; a rollout alone reproduces
its row of a batch that holds an invalid lane."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from backends import BACKENDS

from jaxplan import apf
from jaxplan.apf import _engine as engine
from jaxplan.apf import _params as params
from jaxplan.status import Status

FREE = np.zeros((13, 17), bool)

# (field, a value just outside its range); each is finite and was accepted before the ranges
OUTSIDE = [
    ("k_att", 3.4e38),  # fuzz finding 2
    ("k_rep", 2e6),
    ("rho0", 1e-7),
    ("k_att_tra", 1e7),
    ("rho0_tra", 1e30),
    ("step_apf", 1.4e-45),
    ("step_apf", 2e6),
    ("goal_tol", 1e7),
    ("stall_ratio", 3.4e38),  # fuzz finding 3's lane
    ("robot_speed", 1e-7),
    ("eps", 1e-7),
    ("eps", 1e30),
]


@pytest.mark.parametrize("field, value", OUTSIDE)
def test_a_parameter_outside_its_range_is_refused(field, value):
    p = apf.default_params(**{field: value})
    with pytest.raises(ValueError, match=rf"APFParams\.{field} must be a finite number in \["):
        apf.rollout(FREE, (7.0, 6.0), (12.0, 11.0), p, config=apf.APFConfig(max_steps=60, backend="jax"))


def test_the_ranges_ends_are_accepted():
    lo = {k: v[0] for k, v in params.RANGES.items()}
    hi = {k: v[1] for k, v in params.RANGES.items() if v[1] is not None}
    for ends in (lo, hi):
        params.check_params(apf.default_params(**ends))
        assert bool(params.params_valid(apf.default_params(**ends), apf.DEFAULT_CONFIG))
    assert hi == dict.fromkeys(hi, 1e6) and set(hi) == set(params.APFParams._fields) - {"rho0"}


@pytest.mark.parametrize("backend", BACKENDS)
def test_outside_the_range_is_invalid_input_inside_jit(backend):
    cfg = apf.APFConfig(max_steps=60, record="none", backend=backend)
    base = apf.default_params()
    lanes = [base] + [base._replace(**{f: jnp.float32(v)}) for f, v in OUTSIDE]
    batch = jax.tree.map(lambda *xs: jnp.stack(xs), *lanes)
    run = jax.jit(jax.vmap(lambda q: apf.rollout(FREE, (7.0, 6.0), (12.0, 11.0), q, config=cfg)))
    r = run(batch)
    assert r.status.tolist() == [
        int(apf.rollout(FREE, (7.0, 6.0), (12.0, 11.0), base, config=cfg).status)
    ] + [Status.INVALID_INPUT] * len(OUTSIDE)
    assert r.steps.tolist()[1:] == [0] * len(OUTSIDE)


MOVING_OUTSIDE = [
    ("speed", 3.4e38),  # fuzz finding 4
    ("speed", 2e6),
    ("coordinate", 2e9),
    ("coordinate", -2e9),
]


def _moving(kind, value):
    ends = np.array([[[4.45, 7.14], [4.48, 9.02]]], np.float32)
    speed = np.array([1.0], np.float32)
    if kind == "speed":
        speed[0] = value
    else:
        ends[0, 1, 0] = value
    return ends, speed


@pytest.mark.parametrize("kind, value", MOVING_OUTSIDE)
def test_a_moving_obstacle_outside_its_range_is_refused(kind, value):
    ends, speed = _moving(kind, value)
    with pytest.raises(
        ValueError, match="moving_speed must be in \\[0, 1e6\\]|moving_ends must be in \\[-1e9, 1e9\\]"
    ):
        apf.rollout(
            FREE,
            (6.0, 3.0),
            (6.0, 12.0),
            apf.default_params(),
            ends,
            speed,
            config=apf.APFConfig(backend="jax"),
        )


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.slow_ids("jax")
def test_a_moving_obstacle_outside_its_range_is_invalid_input_inside_jit(backend):
    cfg = apf.APFConfig(max_steps=60, record="none", backend=backend)
    ok = _moving("speed", 1e6)  # the range's end: fine (fuzz finding 4 at 1e6: equal backends)
    lanes = [ok] + [_moving(k, v) for k, v in MOVING_OUTSIDE]
    ends = jnp.stack([jnp.asarray(e) for e, _ in lanes])
    speed = jnp.stack([jnp.asarray(s) for _, s in lanes])
    p = apf.default_params()
    run = jax.jit(jax.vmap(lambda e, s: apf.rollout(FREE, (6.0, 3.0), (6.0, 12.0), p, e, s, config=cfg)))
    r = run(ends, speed)
    assert r.status.tolist()[1:] == [Status.INVALID_INPUT] * len(MOVING_OUTSIDE)
    assert r.status.tolist()[0] == Status.OUT_OF_STEPS
    assert float(r.min_clear_moving[0]) == pytest.approx(1.3319106, abs=1e-6)


def _problems(lanes, n_moving=0):
    """engine.Problems for ``lanes`` of ``(start, goal, APFParams overrides)`` on map 0."""
    n = len(lanes)
    par = [apf.default_params(**o) for _, _, o in lanes]
    return engine.Problems(
        map_id=jnp.zeros((n,), jnp.int32),
        traj_id=jnp.zeros((n,), jnp.int32),
        n_traj=jnp.zeros((n,), jnp.int32),
        start=jnp.asarray([s for s, _, _ in lanes], jnp.float32),
        goal=jnp.asarray([g for _, g, _ in lanes], jnp.float32),
        params=jax.tree.map(lambda *xs: jnp.stack(xs), *par),
        moving_ends=jnp.zeros((n, n_moving, 2, 2), jnp.float32),
        moving_speed=jnp.zeros((n, n_moving), jnp.float32),
    )


def _run(lanes, config, occ=FREE):
    ro, _ = engine.run_batch(
        occ[None], jnp.zeros((1, 1, 2), jnp.float32), _problems(lanes), config=config, use_traj=False
    )
    return jax.tree.map(np.asarray, ro)


def _assert_same(a, b, rows_a=slice(None), rows_b=slice(None)):
    for name in apf.Rollout._fields:
        x, y = getattr(a, name)[rows_a], getattr(b, name)[rows_b]
        np.testing.assert_array_equal(x.view(np.int32) if x.dtype == np.float32 else x,
                                      y.view(np.int32) if y.dtype == np.float32 else y, err_msg=name)  # fmt: skip


FINDING_3 = apf.APFConfig(max_steps=60, record="every_k", record_every=7, stall_window=20)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.slow_ids("jax")
def test_fuzz_findings_2_and_3_inputs_are_invalid_on_both_backends(backend):
    """Finding 2 (k_att = 3.4e38) and finding 3's pair (a NaN lane beside a lane whose stall
    threshold overflows): both lanes now INVALID_INPUT at step 0."""
    cfg = FINDING_3._replace(backend=backend)
    lanes = [((7, 6), (12, 11), dict(k_att=3.4e38)), ((7, 6), (12, 11), dict(stall_ratio=3.4e38))]
    r = _run(lanes, cfg)
    assert r.status.tolist() == [Status.INVALID_INPUT] * 2 and r.steps.tolist() == [0, 0]
    np.testing.assert_array_equal(r.final, [[7, 6], [7, 6]])


def _finding_3_lanes(stall_ratio):
    """build/fuzz-repro/apf_steps_21.npz (lanes 0-5 on the free map; the other map of the
    file only served lanes whose inputs are invalid anyway), the last lane's stall ratio
    set to ``stall_ratio``."""
    inf = float("inf")
    f32 = lambda v: float(np.float32(v))  # noqa: E731
    return [
        ((7.396389, 1.64577), (4.555243, 15.540562), dict(rho0=0.0, rho0_tra=1.596377)),
        ((7.5, 5.5), (10.0, 11.0), dict(robot_speed=2.639295, eps=0.07423843)),
        (
            (inf, -inf),
            (4.5, 6.5),
            dict(
                k_att=21.675554,
                k_rep=f32(1.175494e-38),
                rho0_tra=0.710767,
                step_apf=0.2020335,
                goal_tol=0.0,
                stall_ratio=0.0,
                eps=1e30,
            ),
        ),  # fmt: skip
        (
            (12.163763, 8.205043),
            (12.204239, 8.194437),
            dict(k_att=54.81714, goal_tol=0.16903, stall_ratio=0.99999),
        ),
        (
            (inf, -inf),
            (5.776245, 3.981523),
            dict(k_rep=11.53338, rho0_tra=1e-30, step_apf=0.4321292, goal_tol=0.33856),
        ),
        (
            (inf, -inf),
            (inf, -inf),
            dict(
                k_att=57.867653,
                k_rep=22.86991,
                rho0=0.810138,
                rho0_tra=1e30,
                step_apf=1.401298e-45,
                goal_tol=0.465305,
                stall_ratio=0.8,
                eps=1e30,
            ),
        ),  # fmt: skip
        (
            (7.0, 6.0),
            (12.0, 11.0),
            dict(rho0=1.183921, rho0_tra=0.0, goal_tol=0.0, stall_ratio=stall_ratio, eps=0.08639249),
        ),
    ]


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.slow_ids("jax")
def test_fuzz_finding_3_steps_21_is_refused_or_equal(backend):
    """apf_steps_21.npz: its lane 6 (stall_ratio = 3.4e38) is refused now; with a stall ratio
    inside the range (1e6: the threshold as large as allowed) it gets its single-run result
    in the batch of seven, on both backends."""
    cfg = FINDING_3._replace(backend=backend)
    r = _run(_finding_3_lanes(3.4e38), cfg)
    assert r.status.tolist()[6] == Status.INVALID_INPUT
    lanes = _finding_3_lanes(1e6)
    alone = _run(lanes[6:], cfg)
    assert alone.status.tolist() == [Status.STALLED] and alone.steps.tolist() == [20]
    _assert_same(_run(lanes, cfg), alone, rows_a=slice(6, 7))


@pytest.mark.slow
@pytest.mark.parametrize("lanes", [1, 2])
def test_a_lane_after_an_invalid_problem_gets_its_single_run_result(lanes):
    """The JAX engine's stall ring: a problem whose start is not finite (INVALID_INPUT) left
    its start in the ring of its lane, and the next problem of that lane read it through the
    write's dependence on the old slot (``0 * inf`` is NaN): it missed every stall test at a
    multiple of stall_window (STALLED at 21, not 20, with a zero force)."""
    cfg = apf.APFConfig(
        max_steps=60, record="full", stall_window=20, lanes=lanes, refill_every=3, backend="jax"
    )
    still = ((7.0, 6.0), (12.0, 11.0), dict(k_att=0.0))  # no force: stalls at step 20
    bad = ((float("inf"), float("-inf")), (12.0, 11.0), {})
    alone = _run([still], cfg)
    assert alone.status.tolist() == [Status.STALLED] and alone.steps.tolist() == [20]
    batch = _run([bad, bad, still, still], cfg)
    assert batch.status.tolist()[:2] == [Status.INVALID_INPUT] * 2
    for row in (2, 3):
        _assert_same(batch, alone, rows_a=slice(row, row + 1))


@pytest.mark.slow
def test_fuzz_finding_4_speed_is_invalid_on_both_backends_and_equal_at_its_end():
    p = apf.default_params()
    ends = np.array([[[4.45, 7.14], [4.48, 9.02]]], np.float32)
    out = {}
    for backend in [b if isinstance(b, str) else b.values[0] for b in BACKENDS]:
        cfg = apf.APFConfig(max_steps=60, record="none", backend=backend)
        if backend == "native":
            from backends import NATIVE_OK

            if not NATIVE_OK:
                continue
        run = jax.jit(lambda s, c=cfg: apf.rollout(FREE, (6.0, 3.0), (6.0, 12.0), p, ends, s, config=c))
        out[backend] = [run(jnp.asarray([v], jnp.float32)) for v in (3.4e38, 1e6)]
        assert int(out[backend][0].status) == Status.INVALID_INPUT
        assert int(out[backend][0].steps) == 0
    if len(out) == 2:
        for a, b in zip(out["jax"], out["native"]):
            for name in apf.Rollout._fields:
                np.testing.assert_array_equal(
                    np.asarray(getattr(a, name)), np.asarray(getattr(b, name)), err_msg=name
                )
