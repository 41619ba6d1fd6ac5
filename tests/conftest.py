"""Shared test setup: make ``tests/reference.py`` importable as ``reference`` whatever the
pytest import mode (the test folder is not a package), and share compiled programs between
the workers (a persistent compilation cache). The ``slow`` marks are written beside each test
(the root ``conftest.py`` says how)."""

import os
import sys

import jax

_HERE = os.path.dirname(os.path.abspath(__file__))
if _HERE not in sys.path:
    sys.path.insert(0, _HERE)

# One persistent compilation cache for the run's workers (and later runs of this checkout):
# many tests compile the same programs (the engine, the search, JAX's eager operations), and a
# hit loads the executable the other worker compiled instead of compiling it again. The cache
# is keyed by the program, the compile options and the jax / jaxlib versions; build/ is ignored
# by git, so a fresh clone starts empty. JAXPLAN_TEST_CACHE=0 turns it off.
# The environment carries it to the subprocesses that tests start (the CLI, sweeps, scripts).
if os.environ.get("JAXPLAN_TEST_CACHE", "1") != "0":
    _CACHE = {
        "jax_compilation_cache_dir": os.path.join(os.path.dirname(_HERE), "build", "jax-cache", "tests"),
        "jax_persistent_cache_min_compile_time_secs": 0.0,
        "jax_persistent_cache_min_entry_size_bytes": 0,
    }
    for _name, _value in _CACHE.items():
        jax.config.update(_name, _value)
        os.environ.setdefault(_name.upper(), str(_value))
