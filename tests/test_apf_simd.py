"""The native rollout kernel's vector forms (8 AVX2 lanes, 16 AVX-512 lanes) against its scalar
form, bit for bit.

Every form steps the same model (jaxplan/native/apf_model.h; the vector forms are one source,
apf_lanes.h, at two widths); a vector form steps 8 or 16 problems at once, masked where a
lane's problem has ended and refilled from the call's queue. One compiled program serves all
(the form is chosen per call, by jaxplan.native.rollout_lanes), and every field of every row,
recorded positions included, must be the same to the last bit. A form the CPU (or the build)
lacks is skipped, with the reason. test_apf_native.py holds the kernel against the JAX engine.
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

#: the vector forms by their lanes, and what a CPU needs for each
VECTOR_FORMS = {8: "AVX2", 16: "AVX-512 (F, DQ, BW, VL)"}


@pytest.fixture(scope="module", params=sorted(VECTOR_FORMS), ids=lambda k: f"{k}lanes")
def lanes(request):
    """A vector form this CPU and build run (the test is skipped for one they lack)."""
    k = request.param
    if k not in jn.rollout_forms():
        pytest.skip(
            f"the {k}-lane rollout form needs a CPU with {VECTOR_FORMS[k]} (and a library built with it)"
        )
    yield k
    jn.rollout_lanes(True)


def _cpu_flags() -> set[str]:
    try:
        with open("/proc/cpuinfo") as f:
            line = next(ln for ln in f if ln.startswith("flags"))
    except (OSError, StopIteration):
        pytest.skip("no /proc/cpuinfo flags line (not Linux)")
    return set(line.split(":", 1)[1].split())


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


def _run_both(lanes, n, n_moving, use_traj, record, options, seed=0, max_steps=160, size=16):
    """The batch on the scalar form and on the ``lanes`` form: ``(scalar, vector)`` rollouts."""
    occ, traj, pb = _batch(n, n_moving, use_traj, seed, size)
    cfg = apf.APFConfig(max_steps=max_steps, record=record, record_every=3, backend="native", **options)
    fn = jax.jit(lambda o, t, p: engine.run_batch(o, t, p, config=cfg, use_traj=use_traj)[0])
    out = {}
    for k in (1, lanes):
        assert jn.rollout_lanes(k) == k
        out[k] = jax.tree.map(np.asarray, fn(occ, traj, pb))
    jn.rollout_lanes(True)
    return out[1], out[lanes]


def _assert_bits_equal(a, b):
    for f in a._fields:
        x, y = getattr(a, f), getattr(b, f)
        if x.dtype == np.float32:
            x, y = x.view(np.int32), y.view(np.int32)
        np.testing.assert_array_equal(x, y, err_msg=f)


@pytest.mark.parametrize("case", CASES, ids=lambda c: f"n{c[0]}-m{c[1]}-{'fusion' if c[2] else 'apf'}-{c[3]}")
@pytest.mark.slow_ids(
    *(
        f"{k}lanes-{c}"
        for k in VECTOR_FORMS
        for c in ("n33-m0-apf-none", "n1-m0-fusion-full", "n9-m1-fusion-every_k", "n33-m2-fusion-full")
    )
)
def test_vector_forms_are_the_scalar_kernel_bit_for_bit(lanes, case):
    scalar, simd = _run_both(lanes, *case)
    _assert_bits_equal(scalar, simd)
    assert scalar.traj.shape[0] == case[0]


def _variant_id(v: dict) -> str:
    return "-".join(f"{k}={x}" for k, x in v.items()) or "default"


@pytest.mark.parametrize("variant", FUSION_VARIANTS + [dict(border="open")], ids=_variant_id)
@pytest.mark.slow
def test_every_fusion_variant_on_a_wide_window(lanes, variant):
    """The heavier check (slow suite): 257 fusion problems on 24 x 24 maps with three moving
    obstacles, a window of rho0_max = 3 (two words of flags), every row recorded."""
    scalar, simd = _run_both(
        lanes, 257, 3, True, "full", dict(variant, rho0_max=3.0), seed=9, max_steps=600, size=24
    )
    _assert_bits_equal(scalar, simd)


def test_every_outcome_and_widely_different_lengths(lanes):
    scalar, simd = _run_both(lanes, 64, 2, True, "every_k", {}, seed=5, max_steps=200)
    _assert_bits_equal(scalar, simd)
    seen = set(scalar.status.tolist())
    want = {Status.OK, Status.COLLISION, Status.STALLED, Status.OUT_OF_STEPS, Status.INVALID_INPUT}
    assert want <= seen, seen
    steps = scalar.steps[scalar.status != Status.INVALID_INPUT]
    assert steps.min() == 0 and steps.max() == 200 and np.sum(steps < 20) >= 8  # lanes refilled often


def test_a_changed_bit_is_seen(lanes):
    """The comparison can fail: the same batch with one gain nudged by an ulp differs."""
    occ, traj, pb = _batch(9, 1, True, 1)
    cfg = apf.APFConfig(max_steps=160, record="full", backend="native")
    fn = jax.jit(lambda o, t, p: engine.run_batch(o, t, p, config=cfg, use_traj=True)[0])
    assert jn.rollout_lanes(lanes) == lanes
    a = jax.tree.map(np.asarray, fn(occ, traj, pb))
    k = np.asarray(pb.params.k_rep).copy()
    k[3] = np.nextafter(k[3], np.float32(np.inf))
    b = jax.tree.map(np.asarray, fn(occ, traj, pb._replace(params=pb.params._replace(k_rep=jnp.asarray(k)))))
    with pytest.raises(AssertionError):
        _assert_bits_equal(a, b)


def test_the_forms_follow_the_cpu():
    """The forms the kernel offers are those the CPU reports (Linux's flags; the build here has
    both vector forms, so a form missing where its flags are there is a failed detection)."""
    flags = _cpu_flags()
    want = [1]
    if "avx2" in flags:
        want.append(8)
    if {"avx512f", "avx512dq", "avx512bw", "avx512vl"} <= flags:
        want.append(16)
    assert list(jn.rollout_forms()) == want
    assert jn.rollout_lanes(True) == want[-1]  # the widest by default
    try:
        for k in want:
            assert jn.rollout_lanes(k) == k
        assert jn.rollout_lanes(False) == 1
        assert jn.rollout_lanes(12) == max(k for k in want if k <= 12)  # at most that many lanes
    finally:
        jn.rollout_lanes(True)
    with pytest.raises(ValueError, match="simd must be"):
        jn.rollout_lanes(0)


@pytest.mark.parametrize(("value", "cap"), [("0", 1), ("8", 8), ("1", 16)])
def test_the_environment_variable_caps_the_form(value, cap):
    code = "import jaxplan.native as jn; print(jn.rollout_lanes())"
    env = dict(os.environ, **{jn.SIMD_ENV: value})
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    assert int(out.stdout.strip()) == max(k for k in jn.rollout_forms() if k <= cap)
