"""Where a test says it is slow: the ``slow`` marker of the default suite's selection
(``-m 'not slow'``, pyproject.toml), written beside the test it marks.

* ``@pytest.mark.slow``: every case of the test;
* ``@pytest.mark.slow_ids("a", "b")``: the parametrized cases with these ids;
* ``@pytest.mark.slow_unless("a", "b")``: every case but these;
* a doctest: ``# doctest: +SLOW`` on any of its examples.

An id that names no case of its test is an error, so renaming a parameter never moves its
slow cases into the default suite unseen. This file sits at the root so that it applies to
the doctests of ``jaxplan/`` as well as to ``tests/``.
"""

import doctest
import os
import time

import pytest

pytest_plugins = ("pytester",)  # tests/test_markers.py runs a suite with this file

SLOW = doctest.register_optionflag("SLOW")


def _doctest_is_slow(item) -> bool:
    test = getattr(item, "dtest", None)
    return test is not None and any(ex.options.get(SLOW) for ex in test.examples)


@pytest.hookimpl(tryfirst=True)  # before the -m selection of pytest's mark plugin
def pytest_collection_modifyitems(config, items):
    seen: dict[tuple[str, str], set[str]] = {}  # (test, marker) -> its ids that exist
    for item in items:
        if _doctest_is_slow(item):
            item.add_marker(pytest.mark.slow)
            continue
        callspec = getattr(item, "callspec", None)
        for name in ("slow_ids", "slow_unless"):
            mark = item.get_closest_marker(name)
            if mark is None:
                continue
            if callspec is None:
                raise pytest.UsageError(f"{item.nodeid}: @{name} needs a parametrized test")
            seen.setdefault((item.nodeid.split("[")[0], name), set()).add(callspec.id)
            if (callspec.id in mark.args) == (name == "slow_ids"):
                item.add_marker(pytest.mark.slow)
    for item in items:  # every id a marker names must be a case of its test
        for name in ("slow_ids", "slow_unless"):
            mark = item.get_closest_marker(name)
            if mark is not None:
                missing = set(mark.args) - seen[(item.nodeid.split("[")[0], name)]
                if missing:
                    raise pytest.UsageError(f"{item.nodeid}: @{name} names no case {sorted(missing)}")


# The default suite's time (`make test`): when it runs whole, a test that takes longer than
# SUITE_TEST_BUDGET seconds fails the run (it belongs behind the slow marker: a slow test whose
# marker was lost shows here), and the whole run's time is set against SUITE_BUDGET in the
# summary. $JAXPLAN_SUITE_BUDGET=0 turns both off (a machine much slower than two cores);
# $JAXPLAN_SUITE_TEST_BUDGET sets the per-test limit.
SUITE_BUDGET = 180.0
SUITE_TEST_BUDGET = float(os.environ.get("JAXPLAN_SUITE_TEST_BUDGET", 60.0))


def _whole_default_suite(config) -> bool:
    args = [a for a in config.args if not a.startswith("-")]
    whole = not args or args == list(config.getini("testpaths")) or args == [str(config.rootpath)]
    return (
        whole
        and config.getoption("markexpr") == "not slow"
        and not config.getoption("keyword")
        and os.environ.get("JAXPLAN_SUITE_BUDGET", "1") != "0"
        and not hasattr(config, "workerinput")  # the xdist controller or a plain run only
    )


_TIMES: dict[str, float] = {}  # nodeid -> setup + call + teardown seconds
_START: list[float] = []


def pytest_sessionstart(session):
    _START.append(time.perf_counter())


def pytest_runtest_logreport(report):
    _TIMES[report.nodeid] = _TIMES.get(report.nodeid, 0.0) + report.duration


def _over_test_budget() -> list[tuple[float, str]]:
    return sorted(((t, n) for n, t in _TIMES.items() if t > SUITE_TEST_BUDGET), reverse=True)


def pytest_sessionfinish(session, exitstatus):
    if _whole_default_suite(session.config) and _over_test_budget() and exitstatus == 0:
        session.exitstatus = 1


def pytest_terminal_summary(terminalreporter, exitstatus, config):
    if not _whole_default_suite(config) or not _START:
        return
    took = time.perf_counter() - _START[0]
    line = f"default suite: {took:.1f} s for {len(_TIMES)} tests (budget {SUITE_BUDGET:.0f} s)"
    if took > SUITE_BUDGET:
        slowest = sorted(((t, n) for n, t in _TIMES.items()), reverse=True)[:8]
        line += "; over budget, slowest: " + ", ".join(f"{n} {t:.1f} s" for t, n in slowest)
    terminalreporter.write_line(line)
    over = _over_test_budget()
    if over:
        terminalreporter.write_line(
            f"FAILED: tests over {SUITE_TEST_BUDGET:.0f} s each in the default suite (mark them slow): "
            + ", ".join(f"{n} {t:.1f} s" for t, n in over),
            red=True,
        )
