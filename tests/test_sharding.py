"""A sweep sharded over two simulated CPU devices gives the same results as one device."""

import os
import subprocess
import sys

import numpy as np

from jaxplan.sweep import SweepSpec, run_sweep

SPEC = SweepSpec("astar", n_maps=6, size=10, density=0.2, seed=7, params={"w": [0.5, 1.0]}, chunk=3)

SCRIPT = """
import sys, jax
assert jax.local_device_count() == 2, jax.devices()
from jaxplan.sweep import SweepSpec, run_sweep
spec = SweepSpec("astar", n_maps=6, size=10, density=0.2, seed=7, params={"w": [0.5, 1.0]}, chunk=3)
run_sweep(spec, sys.argv[1], progress=False)
"""


def test_two_device_sweep_matches_one_device(tmp_path):
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2", JAX_PLATFORMS="cpu")
    subprocess.run([sys.executable, "-c", SCRIPT, str(tmp_path / "two")], check=True, env=env, timeout=300)
    one = run_sweep(SPEC, str(tmp_path / "one"), progress=False)
    from jaxplan.sweep import load_results

    two = load_results(str(tmp_path / "two"))
    assert two["complete"]
    for k in ("cost", "expanded", "generated", "status"):
        np.testing.assert_array_equal(one[k], two[k])
