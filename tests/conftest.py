"""Shared test setup: make ``tests/reference.py`` importable as ``reference`` whatever the
pytest import mode (the test folder is not a package), and put the tests listed in
``tests/slow_tests.txt`` (measured long) behind the ``slow`` marker."""

import os
import sys

import pytest

_HERE = os.path.dirname(os.path.abspath(__file__))
if _HERE not in sys.path:
    sys.path.insert(0, _HERE)


def _slow_ids() -> frozenset:
    with open(os.path.join(_HERE, "slow_tests.txt")) as fh:
        return frozenset(ln.strip() for ln in fh if ln.strip() and not ln.startswith("#"))


@pytest.hookimpl(tryfirst=True)  # before the -m selection of pytest's mark plugin
def pytest_collection_modifyitems(config, items):
    slow = _slow_ids()
    for item in items:
        if item.nodeid in slow:
            item.add_marker(pytest.mark.slow)
