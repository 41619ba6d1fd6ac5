"""The timing harness of the benchmark scripts (jaxplan_experiments/timing.py) and the scripts'
command lines (``--help`` in a fresh process: a broken import fails here, no timing is run)."""

from __future__ import annotations

import argparse
import json
import pathlib
import subprocess
import sys

import pyperf
import pytest

from jaxplan_experiments import common, timing

ROOT = pathlib.Path(__file__).resolve().parent.parent

PORTED = [
    "astar_expansion_bench.py",
    "engine_ab.py",
    "engine_scale.py",
    "movingai_timing.py",
    "native_bench.py",
    "profile_step.py",
    "simd_bench.py",
    "sweep_bench.py",
    "eager_calls.py",
    "startup.py",
    "random512_total.py",
    "prestage_profile.py",
    "big_maps.py",
    "wheel_bench.py",
    "claims.py",
    "cost_bench.py",
]


@pytest.fixture
def clock(monkeypatch):
    """A fake clock: each reading advances by the next step of ``steps`` (set by the test);
    every timed interval is then one known step."""
    state = {"t": 0.0, "steps": []}

    def now():
        state["t"] += state["steps"].pop(0) if state["steps"] else 0.0
        return state["t"]

    monkeypatch.setattr(timing, "timer", now)
    return state


def _counter():
    calls = []
    return calls, lambda tag: lambda: calls.append(tag) or len(calls)


def test_measure_calls_warmups_then_repeats(clock):
    calls, make = _counter()
    m = timing.measure(make("call"), warmup=make("warm"), warmups=2, repeats=3, name="x")
    assert calls == ["warm", "warm", "call", "call", "call"]
    assert len(m.values) == 3 and len(m.warmups) == 2 and m.result == 5
    calls.clear()
    timing.measure(make("call"), warmups=1, repeats=4)  # no warm-up callable: call() warms
    assert calls == ["call"] * 5


def test_the_median_is_the_median_of_the_recorded_values(clock):
    # readings: (start, end) per call; intervals 9 (warm-up), then 5, 1, 7, 3, 100
    clock["steps"] = [0, 9, 0, 5, 0, 1, 0, 7, 0, 3, 0, 100]
    m = timing.measure(lambda: None, repeats=5, name="fake")
    assert m.warmups == [9] and m.first == 9
    assert m.values == [5, 1, 7, 3, 100]
    assert m.median == 5  # not the mean (23.2), not the last, not the warm-up
    assert m.benchmark.median() == 5 and list(m.benchmark.get_values()) == [5, 1, 7, 3, 100]
    clock["steps"] = [0, 4, 0, 2, 0, 6, 0, 9]
    assert common.median_time(lambda: None, 3) == (6, [2, 6, 9])  # the old face: (median, values)


def test_interleave_rounds_and_ratio(clock):
    calls, make = _counter()
    clock["steps"] = [0, 1, 0, 1] + [0, 2, 0, 1] + [0, 6, 0, 2] + [0, 4, 0, 4]
    m = timing.interleave({"a": make("a"), "b": make("b")}, repeats=3, warmups=1)
    assert calls == ["a", "b"] * 4
    assert m["a"].values == [2, 6, 4] and m["b"].values == [1, 2, 4]
    assert timing.ratio(m["a"].values, m["b"].values) == 2.0  # median of 2, 3, 1


def test_the_suite_file_holds_the_metadata_once(tmp_path, clock):
    import jax

    path = tmp_path / "run.json"
    clock["steps"] = [0, 2, 0, 3, 0, 1] * 4
    with timing.Suite("test_suite", str(path)):
        timing.measure(lambda: None, name="one", repeats=2)
        timing.measure(lambda: None, name="two", repeats=2)
        timing.record("child", [0.5, 0.25])
    suite = pyperf.BenchmarkSuite.load(str(path))
    assert sorted(suite.get_benchmark_names()) == ["child", "one", "two"]
    assert suite.get_benchmark("one").median() == 2.0
    meta = suite.get_metadata()
    assert meta["cpu_count"] >= 1 and meta["python_version"]
    assert meta["jax_version"] == jax.__version__ and meta["script"] == "test_suite"
    raw = json.loads(path.read_text())
    assert "jax_version" in raw["metadata"] and "cpu_count" in raw["metadata"]
    for bench in raw["benchmarks"]:  # once at suite level, not per benchmark or run
        assert "jax_version" not in bench.get("metadata", {})
        assert all("jax_version" not in run.get("metadata", {}) for run in bench["runs"])


def test_the_shared_options(tmp_path, clock):
    ap = timing.add_options(argparse.ArgumentParser(), repeats=7, aliases=("--rounds",))
    assert ap.parse_args([]).repeats == 7 and ap.parse_args([]).json is None
    args = ap.parse_args(["--rounds", "2", "--json", str(tmp_path / "x.json")])
    assert args.repeats == 2
    with timing.Suite.from_args(args, "opts"):
        common.median_time(lambda: None, args.repeats, name="m")
    assert pyperf.BenchmarkSuite.load(str(tmp_path / "x.json")).get_benchmark_names() == ["m"]
    assert not hasattr(timing.add_options(argparse.ArgumentParser(), repeats=None).parse_args([]), "repeats")


def test_the_scripts_help():
    """Each ported script's ``--help`` in a fresh process (all at once: about 1.5 s each), with
    the shared ``--json`` option."""
    procs = {
        script: subprocess.Popen(
            [sys.executable, str(ROOT / "sweeps" / script), "--help"],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            cwd=ROOT,
        )
        for script in PORTED
    }
    failed = {}
    for script, proc in procs.items():
        out, err = proc.communicate(timeout=60)
        if proc.returncode != 0 or "--json" not in out:
            failed[script] = err.strip().splitlines()[-1:] or out[-200:]
    assert failed == {}


def test_interleave_names_group_keys_into_one_benchmark(clock):
    suite = timing.Suite("names")
    clock["steps"] = [0, 1] * 8
    timing.interleave(
        {"q0": lambda: 0, "q1": lambda: 1}, repeats=2, names={"q0": "q", "q1": "q"}, suite=suite
    )
    (bench,) = suite.benchmark_suite().get_benchmarks()
    assert bench.get_name() == "q" and bench.get_nrun() == 2
