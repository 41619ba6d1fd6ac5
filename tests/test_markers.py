"""The slow markers written beside the tests (the root conftest.py) and the default suite's
time check, on a throw-away suite run by pytest in a child process."""

from __future__ import annotations

import pathlib
import shutil
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parent.parent

INI = """[pytest]
testpaths = tests
addopts = -m 'not slow' -p no:cacheprovider
markers =
    slow: slow
    slow_ids: slow cases
    slow_unless: fast cases
"""

TESTS = '''
import time
import pytest

@pytest.mark.parametrize("n", [1, 2, 3])
@pytest.mark.slow_ids("2")
def test_ids(n):
    pass

@pytest.mark.parametrize("n", [1, 2, 3])
@pytest.mark.slow_unless("1")
def test_unless(n):
    pass

@pytest.mark.slow
def test_whole():
    pass

def add(a, b):
    """
    >>> add(1, 2)  # doctest: +SLOW
    3
    """
    return a + b

def test_sleeps():
    time.sleep(SLEEP)
'''


def _suite(tmp_path, sleep=0.0, extra=""):
    shutil.copy(ROOT / "conftest.py", tmp_path / "conftest.py")
    (tmp_path / "pytest.ini").write_text(INI)
    (tmp_path / "tests").mkdir()
    (tmp_path / "tests" / "test_it.py").write_text(TESTS.replace("SLEEP", repr(sleep)) + extra)
    return tmp_path


def _run(where, *args, **env):
    import os

    full = {**os.environ, "JAXPLAN_SUITE_BUDGET": "1", **env}
    return subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "--doctest-modules", *args],
        cwd=where, capture_output=True, text=True, env=full, timeout=120,
    )  # fmt: skip


def test_the_markers_select_the_cases_they_name(tmp_path):
    where = _suite(tmp_path)
    fast = _run(where, "--collect-only")
    ids = {ln.strip() for ln in fast.stdout.splitlines() if "::" in ln}
    assert ids == {"tests/test_it.py::test_ids[1]", "tests/test_it.py::test_ids[3]",
                   "tests/test_it.py::test_unless[1]", "tests/test_it.py::test_sleeps"}, fast.stdout  # fmt: skip
    slow = _run(where, "--collect-only", "-m", "slow")
    ids = {ln.strip() for ln in slow.stdout.splitlines() if "::" in ln}
    assert ids == {"tests/test_it.py::test_ids[2]", "tests/test_it.py::test_unless[2]",
                   "tests/test_it.py::test_unless[3]", "tests/test_it.py::test_whole",
                   "tests/test_it.py::test_it.add"}, slow.stdout  # fmt: skip


def test_an_id_that_names_no_case_is_an_error(tmp_path):
    extra = '\n@pytest.mark.parametrize("n", [1])\n@pytest.mark.slow_ids("renamed")\ndef test_gone(n):\n    pass\n'
    r = _run(_suite(tmp_path, extra=extra))
    assert r.returncode != 0 and "names no case ['renamed']" in r.stdout + r.stderr


def test_a_test_over_its_budget_fails_the_default_suite(tmp_path):
    where = _suite(tmp_path, sleep=1.5)
    r = _run(where, JAXPLAN_SUITE_TEST_BUDGET="1")
    assert r.returncode == 1, r.stdout
    assert "mark them slow" in r.stdout and "test_sleeps" in r.stdout
    # a part of the suite (one file) is not held to the budget
    assert _run(where, "tests/test_it.py", JAXPLAN_SUITE_TEST_BUDGET="1").returncode == 0
