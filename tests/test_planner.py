"""jaxplan.planner.plan_one on problems larger than its defaults, and named memory errors."""

import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxplan import cli, planner
from jaxplan.memory import MemoryBudgetError, format_size, named_oom, parse_size, plan_bytes
from jaxplan.planner import plan_one, step_cap
from jaxplan.status import Status


def test_the_rollout_cap_comes_from_the_path():
    # a corridor 190 cells long: 3,800 steps of 0.05 cells at least, beyond the APF's own
    # default cap of 2,000; the fusion gets a cap from its trajectory points and arrives
    occ = np.zeros((7, 200), bool)
    occ[0, :] = occ[-1, :] = True
    r = plan_one(occ, (3, 5), (3, 195), planner="hybrid")
    assert r.status == Status.OK and r.metrics["steps"] > 3000
    assert r.max_steps == step_cap(r.metrics["traj_length"], 0.05) > r.metrics["steps"]


@pytest.mark.slow
def test_an_explicit_rollout_cap_is_kept():
    occ = np.zeros((7, 200), bool)
    occ[0, :] = occ[-1, :] = True
    r = plan_one(occ, (3, 5), (3, 195), planner="hybrid", max_steps=2000)
    assert r.status == Status.OUT_OF_STEPS and r.metrics["steps"] == r.max_steps == 2000


def test_a_path_longer_than_the_default_buffer_is_searched_again():
    # a serpentine: walls on every other row, a gap at alternating ends; the path (about
    # 11 x 20 cells) is longer than the default buffer min(H * W, 4 * (H + W)) = 164
    occ = np.zeros((21, 20), bool)
    for i, r in enumerate(range(1, 21, 2)):
        occ[r, :] = True
        occ[r, 19 if i % 2 == 0 else 0] = False
    r = plan_one(occ, (0, 0), (20, 19))
    assert r.status == Status.OK and len(r.points) > 164
    r = plan_one(occ, (0, 0), (20, 19), max_path=164)  # given: kept, and reported
    assert r.status == Status.PATH_OVERFLOW


def test_compiled_stages_are_kept_on_disk_and_a_bad_entry_is_replaced(tmp_path, monkeypatch):
    """A later process (here: the in-process stages dropped) loads each compiled stage from
    the store instead of tracing it, with the same result; an unreadable entry is compiled
    again and rewritten."""
    from jaxplan import _cache

    monkeypatch.setattr(_cache, "noisy_here", lambda: False)  # where the store is off (test_cache.py)
    monkeypatch.setattr(planner, "_STORE", [None])
    planner.set_executable_cache(tmp_path / "x")
    loads, load = [], planner._Stage._load
    monkeypatch.setattr(
        planner._Stage, "_load", lambda self, path: loads.append(load(self, path)) or loads[-1]
    )
    occ = np.zeros((12, 12), bool)
    occ[3:9, 6] = True

    def run():
        planner._compiled.cache_clear()
        loads.clear()
        r = plan_one(occ, (6, 2), (6, 10), planner="apf")
        return r, sum(x is not None for x in loads), len(loads)

    try:
        first, loaded, n = run()
        files = sorted(os.listdir(tmp_path / "x"))
        assert loaded == 0 and len(files) == n == 2  # inflate, the rollout
        again, loaded, _ = run()
        assert loaded == 2 and again.status == first.status
        assert again.max_steps == first.max_steps > 0
        assert np.array_equal(again.points, first.points) and again.metrics == first.metrics
        for name in files:
            (tmp_path / "x" / name).write_bytes(b"not an executable")
        third, loaded, _ = run()
        assert loaded == 0 and np.array_equal(third.points, first.points)
        assert all((tmp_path / "x" / f).stat().st_size > 1000 for f in files)  # rewritten
    finally:
        planner._compiled.cache_clear()


def test_sizes_parse_and_print():
    assert parse_size("2G") == 2 * 2**30 and parse_size("1.5MiB") == 3 * 2**19 and parse_size(77) == 77
    for bad in ("", "two", "-1G", "0"):
        with pytest.raises(ValueError):
            parse_size(bad)
    assert format_size(3 * 2**30) == "3.0 GiB" and format_size(512) == "512 B"
    assert plan_bytes((4096, 4096), "hybrid", max_path=32768) > plan_bytes(
        (256, 256), "hybrid", max_path=2048
    )


def test_a_run_above_the_budget_stops_before_any_work():
    occ = np.zeros((64, 64), bool)
    with pytest.raises(
        MemoryBudgetError, match=r"hybrid plan on a 64 x 64 map needs about .* budget of 1\.0 MiB"
    ):
        plan_one(occ, (1, 1), (60, 60), planner="hybrid", memory=2**20)


def test_an_allocation_failure_is_named():
    with pytest.raises(
        MemoryBudgetError, match=r"out of memory: a test needs about 1\.0 GiB .* change x"
    ) as e:
        with named_oom("a test", "change x"):
            raise jax.errors.JaxRuntimeError(f"RESOURCE_EXHAUSTED: Out of memory allocating {2**30} bytes.")
    assert e.value.need == 2**30 and e.value.budget is None
    with pytest.raises(MemoryBudgetError, match="the allocation failed"):
        with named_oom("a test", "change x"):
            raise MemoryError
    with pytest.raises(jax.errors.JaxRuntimeError, match="INTERNAL"):  # other errors pass through
        with named_oom("a test", "change x"):
            raise jax.errors.JaxRuntimeError("INTERNAL: something else")
    with named_oom("a test", "change x"):
        assert int(jnp.ones(3).sum()) == 3


def test_the_command_exits_5_on_memory(tmp_path, capsys):
    m = str(tmp_path / "m.npy")
    np.save(m, np.zeros((40, 40), bool))
    argv = ["plan", m, "--start", "1", "1", "--goal", "38", "38", "--planner", "hybrid"]
    assert cli.main(argv + ["--memory", "1M"]) == 5
    out = capsys.readouterr()
    assert out.out == "" and len(out.err.strip().splitlines()) == 1
    assert "out of memory" in out.err and "40 x 40" in out.err and "--memory" in out.err
    assert cli.main(argv + ["--memory", "lots"]) == 2
    assert "memory size" in capsys.readouterr().err
