"""A sweep sharded over two simulated CPU devices gives the same results as one device."""

import os
import subprocess
import sys

import numpy as np
import pytest

from jaxplan.sweep import SweepSpec, run_sweep

SPEC = SweepSpec("astar", n_maps=6, size=10, density=0.2, seed=7, params={"w": [0.5, 1.0]}, chunk=3)

SCRIPT = """
import sys, jax
assert jax.local_device_count() == 2, jax.devices()
from jaxplan.sweep import SweepSpec, run_sweep
spec = SweepSpec("astar", n_maps=6, size=10, density=0.2, seed=7, params={"w": [0.5, 1.0]}, chunk=3)
run_sweep(spec, sys.argv[1], progress=False)
"""


@pytest.mark.slow
def test_two_device_sweep_matches_one_device(tmp_path):
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2", JAX_PLATFORMS="cpu")
    subprocess.run([sys.executable, "-c", SCRIPT, str(tmp_path / "two")], check=True, env=env, timeout=300)
    one = run_sweep(SPEC, str(tmp_path / "one"), progress=False)
    from jaxplan.sweep import load_results

    two = load_results(str(tmp_path / "two"))
    assert two["complete"]
    for k in ("cost", "expanded", "generated", "status"):
        np.testing.assert_array_equal(one[k], two[k])


PLAN_SCRIPT = """
import sys, jax, numpy as np
assert jax.local_device_count() == 2, jax.devices()
from jaxplan.maps import random_problems
from jaxplan.search._batched import plan_batch
occ, s, g = (np.asarray(x) for x in random_problems(jax.random.key(5), 40, (12, 12), 0.3))
out = {}
for name, kw in {"exact": dict(mode="exact", chunk=8), "refill": dict(mode="exact", chunk=8, refill=True),
                 "bf": dict(mode="bf", chunk=8)}.items():
    r = plan_batch(occ, s, g, **kw)
    assert r.n_chunks >= 2, (name, r.n_chunks)
    for k in ("status", "cost", "path_len", "expanded", "steps"):
        out[f"{name}_{k}"] = getattr(r, k)
np.savez(sys.argv[1], **out)
"""


@pytest.mark.slow
def test_plan_batch_on_two_devices_matches_one(tmp_path):
    """plan_batch spreads chunks (and refill queues) over two CPU devices, same results."""
    import jax

    from jaxplan.maps import random_problems
    from jaxplan.search._batched import plan_batch

    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2", JAX_PLATFORMS="cpu")
    out = tmp_path / "two.npz"
    subprocess.run([sys.executable, "-c", PLAN_SCRIPT, str(out)], check=True, env=env, timeout=300)
    two = np.load(out)
    occ, s, g = (np.asarray(x) for x in random_problems(jax.random.key(5), 40, (12, 12), 0.3))
    for name, kw in {
        "exact": dict(mode="exact", chunk=8),
        "refill": dict(mode="exact", chunk=8, refill=True),
        "bf": dict(mode="bf", chunk=8),
    }.items():
        r = plan_batch(occ, s, g, **kw)
        for k in ("status", "cost", "path_len", "expanded", "steps"):
            np.testing.assert_array_equal(two[f"{name}_{k}"], getattr(r, k), err_msg=f"{name} {k}")
