"""Shared test setup: make ``tests/reference.py`` importable as ``reference`` whatever the
pytest import mode (the test folder is not a package), share compiled programs between the
workers (a persistent compilation cache), and put the tests listed in
``tests/slow_tests.txt`` (measured long) behind the ``slow`` marker."""

import os
import sys

import jax
import pytest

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


def _slow_ids() -> frozenset:
    with open(os.path.join(_HERE, "slow_tests.txt")) as fh:
        return frozenset(ln.strip() for ln in fh if ln.strip() and not ln.startswith("#"))


@pytest.hookimpl(tryfirst=True)  # before the -m selection of pytest's mark plugin
def pytest_collection_modifyitems(config, items):
    slow = _slow_ids()
    for item in items:
        if item.nodeid in slow:
            item.add_marker(pytest.mark.slow)
    if not config.args or list(config.args) == list(config.getini("testpaths")):  # the whole suite
        stale = sorted(slow - {item.nodeid for item in items})
        if stale:  # a renamed or re-parametrised test would silently run in the default suite
            raise pytest.UsageError(f"tests/slow_tests.txt names tests that do not exist: {stale}")
