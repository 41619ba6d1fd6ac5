"""The native APF / hybrid rollout kernel (jaxplan/native/apf.cc) against the JAX engine.

Both run the same model in the same float32 operations, so every field of every run is the
same to the last bit: here on the fusion pipeline (at random gains for every variant in the
slow suite); test_apf_reference.py holds both against the NumPy reference at random gains,
and test_engine.py each backend's single runs against its batch rows.
"""

import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from backends import needs_native
from test_apf_reference import random_gains
from test_engine import FUSION_VARIANTS, _problems, engine_problems

import jaxplan.native
from jaxplan import apf, hybrid
from jaxplan.apf import _engine as engine
from jaxplan.apf import _native as apf_native
from jaxplan.status import Status

pytestmark = needs_native


def _both(planner, n=40, moving=True, gains=None, **variant):
    """Both backends on the same batch (``gains``: batched APFParams, default Table 3). The
    default problems and configuration are those of test_engine.py's alone-vs-batch test, so
    the compiled programs are shared (cache hits)."""
    occ, st, gl, me, ms = _problems(n, moving=moving)
    base = hybrid.default_params()
    out = {}
    for backend in ("jax", "native"):
        cfg = hybrid.HybridConfig(
            apf=apf.APFConfig(max_steps=600, record="every_k", lanes=1024, backend=backend, **variant),
            max_pocket=4,
        )

        def fn(o, s, g, e, v, *q, cfg=cfg):
            p = base if not q else base._replace(apf=q[0])
            if planner == "apf":
                return hybrid.apf_plan(o, s, g, p, e, v, config=cfg)
            return hybrid.hybrid_plan(o, s, g, p, e, v, config=cfg).rollout

        args = (occ, st, gl, me, ms) + (() if gains is None else (gains,))
        out[backend] = jax.tree.map(np.asarray, jax.jit(jax.vmap(fn))(*args))
    return out["jax"], out["native"]


def _assert_bits_equal(a, b):
    """Every field of every run the same to the last bit (the backends run one model in the
    same float32 operations, see jaxplan.apf)."""
    for f in a._fields:
        x, y = np.asarray(getattr(a, f)), np.asarray(getattr(b, f))
        if x.dtype == np.float32:
            x, y = x.view(np.int32), y.view(np.int32)
        np.testing.assert_array_equal(x, y, err_msg=f)
    assert len(set(a.status.tolist())) >= 2  # the batch mixes outcomes


@pytest.mark.parametrize("planner", ["apf", "hybrid"])
@pytest.mark.slow
def test_native_rollouts_are_the_jax_engine_bit_for_bit(planner):
    _assert_bits_equal(*_both(planner))


@pytest.mark.slow
@pytest.mark.parametrize("variant", FUSION_VARIANTS + [dict(border="open")])
def test_native_rollouts_are_the_jax_engine_for_every_variant_at_random_gains(variant):
    _assert_bits_equal(*_both("hybrid", n=32, gains=random_gains(np.random.default_rng(3), 32), **variant))


def test_invalid_problems_match_bit_for_bit():
    occ, st, gl, me, ms = _problems(8, moving=True)
    p = jax.tree.map(lambda x: np.full((8,), x, np.float32), apf.default_params())
    p.k_rep[1], p.rho0[2] = np.nan, 5.0
    st = st.astype(np.float32)
    st[3] = (-3.0, 2.0)
    out = {}
    for backend in ("jax", "native"):
        cfg = apf.APFConfig(max_steps=300, record="every_k", record_every=5, backend=backend)
        fn = jax.vmap(lambda o, s, g, q, e, v, cfg=cfg: apf.rollout(o, s, g, q, e, v, config=cfg))
        out[backend] = jax.jit(fn)(occ, st, gl.astype(np.float32), p, me, ms)
    bad = np.array([1, 2, 3])
    assert np.all(np.asarray(out["native"].status)[bad] == Status.INVALID_INPUT)
    for f in out["jax"]._fields:
        np.testing.assert_array_equal(
            np.asarray(getattr(out["native"], f))[bad], np.asarray(getattr(out["jax"], f))[bad]
        )


@pytest.mark.slow
def test_a_large_recorded_output_is_the_jax_engines():
    """Every row of a recorded output of 8.6 MB (1,200 problems x 901 rows, beyond which the
    kernel asks for huge pages over it), the tails the kernel fills once included, and of the
    same problems every 4th step, is the JAX engine's."""
    occ, st, gl, _, _ = _problems(1200, moving=False)
    p = apf.default_params()
    out = {}
    for rec in ("full", "every_k"):
        for backend in ("jax", "native"):
            cfg = apf.APFConfig(max_steps=900, record=rec, record_every=4, backend=backend)
            fn = jax.jit(jax.vmap(lambda o, s, g, cfg=cfg: apf.rollout(o, s, g, p, config=cfg)))
            out[rec, backend] = jax.tree.map(np.asarray, fn(occ, st, gl))
        a, b = out[rec, "jax"], out[rec, "native"]
        for f in a._fields:
            x, y = getattr(a, f), getattr(b, f)
            if x.dtype == np.float32:
                x, y = x.view(np.int32), y.view(np.int32)
            np.testing.assert_array_equal(x, y, err_msg=f)
    full = out["full", "native"]
    assert full.traj.shape == (1200, 901, 2) and np.ptp(full.steps) > 100  # tails of many lengths
    i = int(np.argmin(full.steps))
    tail = full.traj[i, full.steps[i] :]
    np.testing.assert_array_equal(tail, np.broadcast_to(full.final[i], tail.shape))


@pytest.mark.slow
def test_batch_stats_count_only_useful_steps():
    occ, st, gl, _, _ = _problems(32, moving=False)
    pb = engine_problems(st, gl)
    cfg = apf.APFConfig(max_steps=500, record="none", backend="native")
    ro, stats = engine.run_batch(occ, jnp.zeros((1, 1, 2)), pb, config=cfg, use_traj=False)
    assert stats.lanes == 1 and int(stats.slots) == int(stats.useful) == int(np.sum(np.asarray(ro.steps) + 1))


def test_kernel_refuses_bad_shapes_without_crashing():
    cfg = apf.APFConfig(max_steps=10, record="none")
    n = 2
    args = dict(shape=(4, 4), config=cfg, use_traj=False, n_moving=0, rows=1, n_f=12, n_i=7)
    bits = jnp.zeros((16, 2), jnp.uint32)
    cells = np.asarray(engine.window_cells(2.0), np.int32)
    good = (bits, cells, jnp.zeros((1, 2)), jnp.ones((n, 2)), jnp.ones((n, 12)), jnp.zeros((n, 3), jnp.int32))
    out = apf_native.run(*good, jnp.ones(n, bool), **args)
    assert np.asarray(out[1])[:, 1].tolist() == [1] * n  # every problem ran to an end
    assert set(np.asarray(out[1])[:, 2].tolist()) <= {Status.OK, Status.OUT_OF_STEPS, Status.STALLED}
    with pytest.raises(Exception, match="jaxplan native apf: pf must be"):
        jax.block_until_ready(
            apf_native.run(*good[:4], jnp.ones((n, 11)), good[5], jnp.ones(n, bool), **args)
        )
    with pytest.raises(Exception, match="jaxplan native apf: bits must be"):
        jax.block_until_ready(
            apf_native.run(jnp.zeros((16, 1), jnp.uint32), *good[1:], jnp.ones(n, bool), **args)
        )


def test_without_the_library_auto_uses_the_jax_engine(monkeypatch):
    occ, st, gl, me, ms = _problems(8, moving=True)  # the shapes and config of the test above
    p = jax.tree.map(lambda x: np.full((8,), x, np.float32), apf.default_params())
    st, gl = st.astype(np.float32), gl.astype(np.float32)

    def run(backend):
        cfg = apf.APFConfig(max_steps=300, record="every_k", record_every=5, backend=backend)
        fn = jax.vmap(lambda o, s, g, q, e, v: apf.rollout(o, s, g, q, e, v, config=cfg))
        return jax.jit(fn)(occ, st, gl, p, me, ms)

    want = run("jax")
    monkeypatch.setattr(jaxplan.native, "availability", lambda: (False, "not built (test)"))
    monkeypatch.setattr(jaxplan.backend, "_said", set())
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        got = run("auto")
    assert any("native APF kernel unavailable" in str(w.message) for w in caught)
    for f in want._fields:
        np.testing.assert_array_equal(np.asarray(getattr(got, f)), np.asarray(getattr(want, f)))
    with pytest.raises(jaxplan.native.NativeUnavailableError, match="APF"):
        run("native")


@pytest.mark.slow
def test_problems_beyond_the_kernel_limits_run_on_the_jax_engine():
    occ = jnp.zeros((10, 10), bool)
    m = apf_native.MAX_MOVING + 1
    me = jnp.full((m, 2, 2), -50.0)  # far off the map: no effect on the rollout
    ms = jnp.ones(m)
    p = apf.default_params()

    def run(backend):
        cfg = apf.APFConfig(max_steps=200, record="none", backend=backend)
        return jax.jit(
            lambda: apf.rollout(occ, jnp.array([1, 1]), jnp.array([8, 8]), p, me, ms, config=cfg)
        )()

    got, want = run("auto"), run("jax")
    assert int(got.status) == Status.OK
    for f in want._fields:
        np.testing.assert_array_equal(np.asarray(getattr(got, f)), np.asarray(getattr(want, f)))
    with pytest.raises(ValueError, match="at most 64"):
        run("native")
