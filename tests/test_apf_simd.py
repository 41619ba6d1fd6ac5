"""The native rollout kernel's 8-lane AVX2 form against its scalar form, bit for bit.

Both forms step the same model (jaxplan/native/apf_model.h); the 8-lane one steps eight
problems at once, masked where a lane's problem has ended and refilled from the call's
queue. One compiled program serves both (the form is chosen per call, by
jaxplan.native.rollout_lanes), and every field of every row, recorded positions included,
must be the same to the last bit. test_apf_native.py holds the kernel against the JAX engine.
"""

import os
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from backends import needs_native
from test_apf_reference import random_gains
from test_engine import FUSION_VARIANTS

import jaxplan.native as jn
from jaxplan import apf
from jaxplan.apf import _engine as engine
from jaxplan.status import Status

pytestmark = needs_native


@pytest.fixture(scope="module")
def lanes8():
    if not jn.rollout_lanes(True) == 8:
        pytest.skip("the 8-lane rollout form needs a CPU with AVX2 (and a library built with it)")
    yield
    jn.rollout_lanes(True)


def _batch(n, n_moving, use_traj, seed, size=16):
    """``n`` problems on 16 x 16 maps with random gains, trajectories of 1-12 points, some
    invalid problems and some that end at once; their lengths differ widely (refills)."""
    rng = np.random.default_rng(seed)
    occ = rng.random((n, size, size)) < rng.uniform(0.1, 0.3, (n, 1, 1))
    st = rng.integers(1, size - 1, (n, 2))
    gl = rng.integers(1, size - 1, (n, 2))
    occ[np.arange(n), st[:, 0], st[:, 1]] = False
    occ[np.arange(n), gl[:, 0], gl[:, 1]] = False
    gl[::5] = st[::5]  # already there: these end at step 0
    p = random_gains(rng, n)
    if n > 2:
        p.k_rep[1] = np.nan  # invalid
        p.rho0[2] = 5.0  # beyond rho0_max: invalid
    t = np.linspace(0.0, 1.0, 12)[None, :, None]
    traj = st[:, None, :] + t * (gl - st)[:, None, :] + rng.normal(0, 0.7, (n, 12, 2))
    me = rng.uniform(0, size - 1, (n, n_moving, 2, 2)).astype(np.float32)
    ms = rng.uniform(0.2, 2.0, (n, n_moving)).astype(np.float32)
    pb = engine.Problems(
        jnp.arange(n), jnp.arange(n), jnp.asarray(rng.integers(1, 13, n) if use_traj else np.zeros(n), jnp.int32),
        jnp.asarray(st, jnp.float32), jnp.asarray(gl, jnp.float32), p, jnp.asarray(me), jnp.asarray(ms),
    )  # fmt: skip
    return jnp.asarray(occ), jnp.asarray(traj, jnp.float32), pb


CASES = [
    # (n, moving obstacles, fusion, record, APFConfig options)
    (33, 0, False, "none", {}),
    (9, 2, False, "every_k", dict(repulsion="nearest")),
    (7, 1, False, "full", dict(improved=False)),
    (33, 2, True, "every_k", {}),
    (1, 0, True, "full", dict(traj_gain="constant", goal_attraction="always")),
    (33, 3, True, "none", dict(rep_goal="subgoal", repulsion="nearest")),
    (9, 1, True, "every_k", dict(improved=False, traj_gain="constant")),
    (33, 2, True, "full", dict(repulsion="nearest", improved=False, goal_attraction="always")),
]


def _run_both(n, n_moving, use_traj, record, options, seed=0, max_steps=160, size=16):
    occ, traj, pb = _batch(n, n_moving, use_traj, seed, size)
    cfg = apf.APFConfig(max_steps=max_steps, record=record, record_every=3, backend="native", **options)
    fn = jax.jit(lambda o, t, p: engine.run_batch(o, t, p, config=cfg, use_traj=use_traj)[0])
    out = {}
    for lanes, simd in ((1, False), (8, True)):
        assert jn.rollout_lanes(simd) == lanes
        out[lanes] = jax.tree.map(np.asarray, fn(occ, traj, pb))
    return out[1], out[8]


def _assert_bits_equal(a, b):
    for f in a._fields:
        x, y = getattr(a, f), getattr(b, f)
        if x.dtype == np.float32:
            x, y = x.view(np.int32), y.view(np.int32)
        np.testing.assert_array_equal(x, y, err_msg=f)


@pytest.mark.parametrize("case", CASES, ids=lambda c: f"n{c[0]}-m{c[1]}-{'fusion' if c[2] else 'apf'}-{c[3]}")
@pytest.mark.slow_ids("n33-m0-apf-none", "n1-m0-fusion-full", "n9-m1-fusion-every_k", "n33-m2-fusion-full")
def test_eight_lanes_are_the_scalar_kernel_bit_for_bit(lanes8, case):
    scalar, simd = _run_both(*case)
    _assert_bits_equal(scalar, simd)
    assert scalar.traj.shape[0] == case[0]


def _variant_id(v: dict) -> str:
    return "-".join(f"{k}={x}" for k, x in v.items()) or "default"


@pytest.mark.parametrize("variant", FUSION_VARIANTS + [dict(border="open")], ids=_variant_id)
@pytest.mark.slow
def test_every_fusion_variant_on_a_wide_window(lanes8, variant):
    """The heavier check (slow suite): 257 fusion problems on 24 x 24 maps with three moving
    obstacles, a window of rho0_max = 3 (two words of flags), every row recorded."""
    scalar, simd = _run_both(
        257, 3, True, "full", dict(variant, rho0_max=3.0), seed=9, max_steps=600, size=24
    )
    _assert_bits_equal(scalar, simd)


def test_every_outcome_and_widely_different_lengths(lanes8):
    scalar, simd = _run_both(64, 2, True, "every_k", {}, seed=5, max_steps=200)
    _assert_bits_equal(scalar, simd)
    seen = set(scalar.status.tolist())
    want = {Status.OK, Status.COLLISION, Status.STALLED, Status.OUT_OF_STEPS, Status.INVALID_INPUT}
    assert want <= seen, seen
    steps = scalar.steps[scalar.status != Status.INVALID_INPUT]
    assert steps.min() == 0 and steps.max() == 200 and np.sum(steps < 20) >= 8  # lanes refilled often


def test_a_changed_bit_is_seen(lanes8):
    """The comparison can fail: the same batch with one gain nudged by an ulp differs."""
    occ, traj, pb = _batch(9, 1, True, 1)
    cfg = apf.APFConfig(max_steps=160, record="full", backend="native")
    fn = jax.jit(lambda o, t, p: engine.run_batch(o, t, p, config=cfg, use_traj=True)[0])
    a = jax.tree.map(np.asarray, fn(occ, traj, pb))
    k = np.asarray(pb.params.k_rep).copy()
    k[3] = np.nextafter(k[3], np.float32(np.inf))
    b = jax.tree.map(np.asarray, fn(occ, traj, pb._replace(params=pb.params._replace(k_rep=jnp.asarray(k)))))
    with pytest.raises(AssertionError):
        _assert_bits_equal(a, b)


def test_the_environment_variable_forces_the_scalar_form():
    code = "import jaxplan.native as jn; print(jn.rollout_lanes())"
    env = dict(os.environ, **{jn.SIMD_ENV: "0"})
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "1"
