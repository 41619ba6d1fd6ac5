"""Both rollout backends against the NumPy reference of the model (tests/apf_reference.py),
field by field and bit for bit, at random gains (``k_att != k_rep``, random ``rho0``,
``k_att_tra``, ``rho0_tra``, ``step_apf``), for plain APF and the fusion, with and without
moving obstacles; every fusion variant and record mode in the slow suite. Also the shared
turning-angle arctan2 against ``numpy.arctan2``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from apf_reference import rollout as reference_rollout
from apf_reference import turn_atan2 as reference_atan2
from backends import BACKENDS
from draws import random_problems
from test_engine import FUSION_VARIANTS

from jaxplan import _f32, apf

VARIANTS = FUSION_VARIANTS + [dict(border="open")]
N, SIZE, T = 10, 14, 12


def random_gains(rng, n) -> apf.APFParams:
    u = lambda lo, hi: rng.uniform(lo, hi, n).astype(np.float32)  # noqa: E731
    full = lambda v: np.full(n, v, np.float32)  # noqa: E731
    return apf.APFParams(
        k_att=u(5, 40),
        k_rep=u(2, 40),
        rho0=u(0.8, 2.0),
        k_att_tra=u(1, 15),
        rho0_tra=u(0.6, 2.0),
        step_apf=u(0.05, 0.15),
        goal_tol=full(0.1),
        stall_ratio=full(0.1),
        robot_speed=full(1.0),
        eps=full(1e-3),
    )


def problems(seed: int, n_moving: int):
    """Random maps, gains, moving obstacles and trajectory points (a jittered line from the
    start to the goal: the fusion's attraction needs no feasible path)."""
    rng = np.random.default_rng(seed)
    occ, st, gl = random_problems(seed, N, (SIZE, SIZE), 0.15)
    me = rng.uniform(0, SIZE - 1, (N, n_moving, 2, 2)).astype(np.float32)
    ms = rng.uniform(0.1, 1.0, (N, n_moving)).astype(np.float32)
    line = np.linspace(0, 1, T)[None, :, None]
    traj = st[:, None] + (gl - st)[:, None] * line + rng.normal(0, 0.3, (N, T, 2))
    return (
        occ,
        st.astype(np.float32),
        gl.astype(np.float32),
        random_gains(rng, N),
        me,
        ms,
        traj.astype(np.float32),
    )


def check(config: apf.APFConfig, backend: str, use_traj: bool, n_moving: int, seed: int = 0) -> None:
    occ, st, gl, p, me, ms, traj = problems(seed, n_moving)
    cfg = config._replace(backend=backend)
    n_traj = np.full(N, T if use_traj else 0, np.int32)

    def one(o, tr, s, g, q, e, v, nt):
        return apf.rollout_one(o, tr, s, g, q, e, v, nt, config=cfg, use_traj=use_traj)

    out = jax.tree.map(np.asarray, jax.jit(jax.vmap(one))(occ, traj, st, gl, p, me, ms, n_traj))
    for i in range(N):
        want = reference_rollout(
            occ[i], st[i], gl[i], jax.tree.map(lambda x, i=i: x[i], p), me[i], ms[i], cfg,
            traj[i] if use_traj else None, T if use_traj else 0,
        )  # fmt: skip
        for field in out._fields:
            got = np.asarray(getattr(out, field)[i])
            ref = np.asarray(want[field], got.dtype)
            if got.dtype == np.float32:
                got, ref = got.view(np.int32), ref.view(np.int32)
            np.testing.assert_array_equal(got, ref, err_msg=f"problem {i}, {field}, {backend}, {config}")
    assert len(set(out.status.tolist())) >= 2, "the sample must mix outcomes"


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("use_traj, n_moving", [(False, 0), (True, 2)])
@pytest.mark.slow_ids("True-2-jax")
def test_both_backends_are_the_reference_bit_for_bit(backend, use_traj, n_moving):
    check(apf.APFConfig(max_steps=300, record="every_k", record_every=7), backend, use_traj, n_moving)


@pytest.mark.slow
@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("record", ["full", "none"])
@pytest.mark.parametrize(
    "variant", VARIANTS, ids=lambda v: "-".join(f"{k}={x}" for k, x in v.items()) or "default"
)
def test_every_variant_and_record_mode_is_the_reference(variant, record, backend):
    for use_traj, n_moving, seed in ((False, 2, 1), (True, 0, 2), (True, 2, 3)):
        check(apf.APFConfig(max_steps=250, record=record, **variant), backend, use_traj, n_moving, seed)


def test_turn_atan2_is_arctan2_within_3_ulps_and_the_reference():
    rng = np.random.default_rng(5)
    scale = rng.choice([1e-3, 1.0, 1e3], 40000).astype(np.float32)
    y = (np.abs(rng.normal(size=40000)) * scale).astype(np.float32)
    x = (rng.normal(size=40000) * rng.permutation(scale)).astype(np.float32)
    x[:4], y[:4] = [0, -1, 0, 1], [0, 0, 1, 1]
    got = np.asarray(jax.jit(_f32.turn_atan2)(jnp.asarray(y), jnp.asarray(x)))
    want = np.arctan2(y.astype(np.float64), x.astype(np.float64))
    assert np.all(np.abs(got - want) <= 3 * np.spacing(want.astype(np.float32)))
    assert got[0] == 0.0 and got[1] == np.float32(np.pi) and got[2] == np.float32(np.pi / 2)
    ref = np.array([reference_atan2(a, b) for a, b in zip(y[:2000], x[:2000])], np.float32)
    np.testing.assert_array_equal(got[:2000].view(np.int32), ref.view(np.int32))
