"""The slow markers written beside the tests (the root conftest.py) and the default suite's
time check, on a throw-away suite (pytest's pytester, in this process)."""

from __future__ import annotations

import pathlib

import pytest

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


@pytest.fixture
def suite(pytester, monkeypatch):
    """A throw-away suite with the project's root conftest.py, run in this process."""
    pytester.makeconftest((ROOT / "conftest.py").read_text())
    pytester.makefile(".ini", pytest=INI)
    monkeypatch.setenv("JAXPLAN_SUITE_BUDGET", "1")

    def make(sleep=0.0, extra=""):
        pytester.mkdir("tests")
        (pytester.path / "tests" / "test_it.py").write_text(TESTS.replace("SLEEP", repr(sleep)) + extra)
        return lambda *args: pytester.runpytest_inprocess("--doctest-modules", *args)

    return make


def _ids(result):
    return {ln.strip() for ln in result.outlines if "::" in ln}


def test_the_markers_select_the_cases_they_name(suite):
    run = suite()
    assert _ids(run("--collect-only", "-q")) == {
        "tests/test_it.py::test_ids[1]", "tests/test_it.py::test_ids[3]",
        "tests/test_it.py::test_unless[1]", "tests/test_it.py::test_sleeps"}  # fmt: skip
    assert _ids(run("--collect-only", "-q", "-m", "slow")) == {
        "tests/test_it.py::test_ids[2]", "tests/test_it.py::test_unless[2]",
        "tests/test_it.py::test_unless[3]", "tests/test_it.py::test_whole",
        "tests/test_it.py::test_it.add"}  # fmt: skip


def test_an_id_that_names_no_case_is_an_error(suite):
    extra = '\n@pytest.mark.parametrize("n", [1])\n@pytest.mark.slow_ids("renamed")\ndef test_gone(n):\n    pass\n'
    r = suite(extra=extra)()
    assert r.ret != 0 and "names no case ['renamed']" in "\n".join(r.outlines + r.errlines)


def test_a_test_over_its_budget_fails_the_default_suite(suite, monkeypatch):
    run = suite(sleep=0.3)
    monkeypatch.setenv("JAXPLAN_SUITE_TEST_BUDGET", "0.1")
    r = run()
    assert r.ret == 1 and "mark them slow" in r.stdout.str() and "test_sleeps" in r.stdout.str()
    assert run("tests/test_it.py").ret == 0  # a part of the suite is not held to the budget
    monkeypatch.setenv("JAXPLAN_SUITE_BUDGET", "0")
    assert run().ret == 0
