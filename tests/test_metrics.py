import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxplan import apf, metrics


def _frechet_ref(p, q):
    @functools.cache
    def c(i, j):
        d = float(np.hypot(*(p[i] - q[j])))
        if i == 0 and j == 0:
            return d
        if i == 0:
            return max(c(0, j - 1), d)
        if j == 0:
            return max(c(i - 1, 0), d)
        return max(min(c(i - 1, j), c(i - 1, j - 1), c(i, j - 1)), d)

    return c(len(p) - 1, len(q) - 1)


def test_frechet_matches_recursive_reference():
    rng = np.random.default_rng(0)
    f = jax.jit(metrics.discrete_frechet)
    for _ in range(30):
        n, m = rng.integers(1, 12, size=2)
        p = rng.normal(size=(n, 2)).astype(np.float32)
        q = rng.normal(size=(m, 2)).astype(np.float32)
        pp = np.concatenate([p, rng.normal(size=(12 - n, 2))]).astype(np.float32)  # padding garbage
        qp = np.concatenate([q, rng.normal(size=(14 - m, 2))]).astype(np.float32)
        got = float(f(pp, jnp.int32(n), qp, jnp.int32(m)))
        np.testing.assert_allclose(got, _frechet_ref(p, q), rtol=1e-5, atol=1e-6)


def test_frechet_vmaps_without_retrace():
    rng = np.random.default_rng(1)
    p = jnp.asarray(rng.normal(size=(5, 8, 2)), jnp.float32)
    n = jnp.array([8, 3, 5, 1, 7])
    out = jax.jit(jax.vmap(metrics.discrete_frechet))(p, n, p, n)
    np.testing.assert_allclose(np.asarray(out), 0.0, atol=1e-6)


def test_path_symmetry_constructed():
    f = jnp.array([[0, 0], [1, 1], [2, 1], [-1, -1]])
    b = jnp.array([[2, 1], [1, 1], [0, 0], [-1, -1]])
    assert bool(metrics.path_symmetric(f, 3, b, 3))
    b2 = jnp.array([[2, 1], [1, 0], [0, 0], [-1, -1]])  # same endpoints, different middle
    assert not bool(metrics.path_symmetric(f, 3, b2, 3))
    assert not bool(metrics.path_symmetric(f, 3, b[:2], 2))  # different lengths


def test_trajectory_symmetry_constructed():
    t = jnp.stack([jnp.linspace(0, 5, 11), jnp.sin(jnp.linspace(0, 3, 11))], axis=-1)
    rev = metrics.reverse_padded(t, 11)
    assert float(metrics.trajectory_symmetry(t, 11, rev, 11)) < 1e-6
    shifted = rev + jnp.array([0.0, 0.3])
    np.testing.assert_allclose(float(metrics.trajectory_symmetry(t, 11, shifted, 11)), 0.3, atol=1e-5)


@pytest.mark.slow
def test_run_metrics_on_rollout():
    occ = jnp.zeros((8, 8), bool).at[0, 7].set(True)
    cfg = apf.APFConfig(max_steps=200, border="open")  # along the top row: no wall there
    r = apf.rollout(occ, jnp.array([0, 0]), jnp.array([0, 5]), apf.default_params(), config=cfg)
    m = metrics.run_metrics(occ, r)
    assert int(m["status"]) == 0 and int(m["steps"]) == int(r.steps)
    np.testing.assert_allclose(float(m["length"]), float(r.length), rtol=1e-4)
    assert int(m["turns"]) == 0
    last = float(r.traj[int(r.steps), 1])
    np.testing.assert_allclose(float(m["min_clear_static"]), 6.5 - last, atol=1e-4)
