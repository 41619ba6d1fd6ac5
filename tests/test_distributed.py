"""Sweeps as several processes: two processes on localhost (jax.distributed, two simulated CPU
devices each) give the rows of one process, none lost or duplicated; a process killed mid-run
leaves its finished chunks, process 0 names the missing ones, a one-process rerun completes
them without recomputing the others; the process options are validated before any work."""

from __future__ import annotations

import argparse
import os
import signal
import socket
import subprocess
import sys
import time

import numpy as np
import pytest

from jaxplan.sweep import SweepSpec, load_results, main, run_sweep
from jaxplan.sweep import _distributed as distributed
from jaxplan.sweep import _runner as runner
from jaxplan.sweep import _store as store

ARGS = ["--kind", "astar", "--maps", "48", "--size", "10", "--chunk", "4", "--param", "w=0.5,1"]
ARGS += ["--no-progress"]
#: the spec ARGS describe (the CLI's defaults: density 0.25, seed 0, memory 2 GiB)
SPEC = SweepSpec("astar", 48, 10, 0.25, 0, {"w": [0.5, 1.0]}, 4, {}, 2.0)
N_CHUNKS = 12
LAUNCHER_VARS = sorted({v for names in distributed.ENV.values() for v in names})
#: every subprocess wait is bounded (seconds)
TIMEOUT = 180

# A slow process 1 (it sleeps after each chunk it writes), so the test can kill it mid-run.
# It joins the group before JAX starts, as `jaxplan sweep` does, then patches the writer.
SLOW = """
import sys, time
from jaxplan.sweep import _distributed as distributed
distributed.join_from_argv(sys.argv[1:])
from jaxplan.sweep import _command as command, _runner as runner, _store as store
real = store._write_atomic
def slow(path, arrays):
    real(path, arrays)
    time.sleep(1.0)
store._write_atomic = slow
sys.exit(command.main(sys.argv[1:]))
"""


@pytest.fixture(autouse=True)
def no_launcher(monkeypatch):
    """No SLURM / MPI / JAXPLAN variable of the machine running the tests leaks in."""
    for var in LAUNCHER_VARS:
        monkeypatch.delenv(var, raising=False)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The same sweep as one plain process (this one, one device)."""
    out = tmp_path_factory.mktemp("one")
    res = run_sweep(SPEC, str(out), progress=False)
    assert res["complete"]
    return res


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _env() -> dict:
    env = {k: v for k, v in os.environ.items() if k not in LAUNCHER_VARS}
    env.update(XLA_FLAGS="--xla_force_host_platform_device_count=2", JAX_PLATFORMS="cpu")
    env["PYTHONUNBUFFERED"] = "1"
    return env


def _launch(tmp_path, argv, pid, port, code=None):
    """Process ``pid`` of 2 as a subprocess; its output goes to files (no pipe can fill)."""
    cmd = [sys.executable, "-c", code] if code else [sys.executable, "-m", "jaxplan.cli", "sweep"]
    cmd += [*argv, "--coordinator", f"127.0.0.1:{port}", "--num-processes", "2", "--process-id", str(pid)]
    out = open(tmp_path / f"p{pid}.out", "w")
    err = open(tmp_path / f"p{pid}.err", "w")
    proc = subprocess.Popen(cmd, stdout=out, stderr=err, env=_env(), cwd=tmp_path)
    out.close()
    err.close()
    return proc


def _output(tmp_path, pid) -> tuple[str, str]:
    return (tmp_path / f"p{pid}.out").read_text(), (tmp_path / f"p{pid}.err").read_text()


def _stop(procs) -> None:
    for p in procs:
        if p.poll() is None:
            p.kill()
        p.wait(timeout=TIMEOUT)


def _assert_same_rows(res, ref) -> None:
    assert res["complete"] and res["spec"] == ref["spec"] and res["combos"] == ref["combos"]
    np.testing.assert_array_equal(res["map_index"], np.arange(SPEC.n_maps))  # unique, complete
    keys = {k for k, v in ref.items() if isinstance(v, np.ndarray) and k != "wall_s"}
    assert keys == {k for k, v in res.items() if isinstance(v, np.ndarray) and k != "wall_s"}
    for k in sorted(keys):
        np.testing.assert_array_equal(res[k], ref[k], err_msg=k)


@pytest.mark.slow
def test_two_processes_give_the_rows_of_one(tmp_path, reference):
    out = tmp_path / "two"
    argv = [*ARGS, "--out", str(out)]
    port = _free_port()
    procs = [_launch(tmp_path, argv, pid, port) for pid in (0, 1)]
    try:
        codes = [p.wait(timeout=TIMEOUT) for p in procs]
    finally:
        _stop(procs)
    (out0, err0), (out1, err1) = _output(tmp_path, 0), _output(tmp_path, 1)
    assert codes == [0, 0], (err0[-2000:], err1[-2000:])
    assert out0.startswith("48 maps x 2 combinations") and f"-> {out / 'results.csv'} (96 rows)" in out0
    assert "process 1 of 2: its 6 of the 12 chunks" in out1
    _assert_same_rows(load_results(str(out)), reference)
    store.write_csv(reference, str(tmp_path / "one.csv"))
    assert (out / "results.csv").read_text() == (tmp_path / "one.csv").read_text()


@pytest.mark.slow
def test_killed_process_is_reported_and_a_rerun_completes_the_sweep(tmp_path, reference, capsys):
    out = tmp_path / "run"
    argv = [*ARGS, "--out", str(out)]
    # process 0 gives up 15 s after the last new chunk: long enough that process 1 (compiling
    # on a loaded machine) has written its first chunk before then, so the report below lists
    # the chunks missing after the kill
    port = _free_port()
    procs = [_launch(tmp_path, [*argv, "--wait", "15"], 0, port), _launch(tmp_path, argv, 1, port, code=SLOW)]
    try:
        deadline = time.monotonic() + TIMEOUT
        while not (out.is_dir() and any(f"chunk_{i:05d}.npz" in os.listdir(out) for i in (1, 3, 5))):
            assert time.monotonic() < deadline and procs[1].poll() is None, _output(tmp_path, 1)
            time.sleep(0.05)
        procs[1].send_signal(signal.SIGKILL)  # mid-run: one chunk (or two) of its six written
        assert procs[1].wait(timeout=TIMEOUT) == -signal.SIGKILL
        code0 = procs[0].wait(timeout=TIMEOUT)  # finishes its own, waits 15 s, gives up
    finally:
        _stop(procs)
    out0, err0 = _output(tmp_path, 0)
    missing = distributed.missing_chunks(str(out), N_CHUNKS)
    assert code0 == 1, err0[-3000:]  # not killed by JAX's health check: it reports
    assert missing and all(i % 2 == 1 for i in missing) and len(missing) < N_CHUNKS // 2
    assert f"{len(missing)} of {N_CHUNKS} chunks are missing" in err0
    assert "  process 1 of 2: chunk " + ", ".join(map(str, missing)) + "\n" in err0
    assert "rerun the same command" in err0 and "--num-processes 1" in err0
    assert not (out / "results.csv").exists() and "rows" not in out0
    kept = {f: os.stat(out / f) for f in os.listdir(out) if f.startswith("chunk_")}

    assert main([*ARGS, "--out", str(out)]) == 0  # one process, this one: the missing chunks only
    assert "48 maps x 2 combinations" in capsys.readouterr().out
    for f, st in kept.items():
        now = os.stat(out / f)
        assert (now.st_ino, now.st_mtime_ns) == (st.st_ino, st.st_mtime_ns), f  # not recomputed
    _assert_same_rows(load_results(str(out)), reference)


@pytest.mark.slow
def test_other_processes_use_process_0s_chunk_size(tmp_path, monkeypatch):
    """Process 0 decides the chunk size (here 8 where a fresh plan says 24); process 1 reads it
    from the manifest and never plans one of its own."""
    spec = SPEC._replace(n_maps=24, chunk=None)
    real = runner.plan_chunk
    assert real(spec)[0] == 24
    monkeypatch.setattr(runner, "plan_chunk", lambda s: (8, runner._compile(s, 8)))
    run_sweep(spec, str(tmp_path), progress=False, process_index=0, process_count=2, load=False)
    assert sorted(os.listdir(tmp_path)) == ["chunk_00000.npz", "chunk_00002.npz", "manifest.json"]

    def no_plan(s):
        raise AssertionError("process 1 planned a chunk size")

    monkeypatch.setattr(runner, "plan_chunk", no_plan)
    res = run_sweep(spec, str(tmp_path), progress=False, process_index=1, process_count=2)
    assert res["complete"] and res["status"].shape == (24, 2)
    np.testing.assert_array_equal(res["map_index"], np.arange(24))
    for i in range(3):
        assert len(np.load(tmp_path / f"chunk_{i:05d}.npz")["map_index"]) == 8


@pytest.mark.slow
def test_other_process_gives_up_without_process_0(tmp_path, capsys):
    out = tmp_path / "run"
    t0 = time.monotonic()
    with pytest.raises(TimeoutError, match="manifest"):
        run_sweep(SPEC, str(out), progress=False, process_index=1, process_count=2, wait=0.3)
    # the CLI without --coordinator: the processes share the folder only (e.g. a SLURM array)
    argv = [*ARGS, "--out", str(out), "--num-processes", "2", "--process-id", "1", "--wait", "0.3"]
    assert main(argv) == 1
    assert "is process 0 running" in capsys.readouterr().err
    assert time.monotonic() - t0 < 30 and not out.exists()  # nothing written


def _ns(**kw):
    return argparse.Namespace(
        **{"coordinator": None, "num_processes": None, "process_id": None, "wait": None, **kw}
    )


def test_resolve_options_then_variables_in_order():
    r = distributed.resolve
    assert r(_ns(), {}) == (0, 1, None, distributed.DEFAULT_WAIT, "options")
    slurm = {"SLURM_PROCID": "2", "SLURM_NTASKS": "4", "PMI_RANK": "1", "PMI_SIZE": "3"}
    assert r(_ns(), slurm)[:2] == (2, 4) and r(_ns(), slurm).source == "SLURM_PROCID, SLURM_NTASKS"
    assert r(_ns(), {"OMPI_COMM_WORLD_RANK": "1", "OMPI_COMM_WORLD_SIZE": "2"})[:2] == (1, 2)
    assert r(_ns(), {"PMI_RANK": "1", "PMI_SIZE": "3"})[:2] == (1, 3)
    mine = {**slurm, "JAXPLAN_PROCESS_ID": "0", "JAXPLAN_NUM_PROCESSES": "2", "JAXPLAN_COORDINATOR": "h:1"}
    assert r(_ns(), mine)[:3] == (0, 2, "h:1")
    assert r(_ns(process_id="3", num_processes="5", coordinator="a:2", wait="7"), mine)[:4] == (
        3,
        5,
        "a:2",
        7.0,
    )
    # one process: a launcher's rank is not ours, and a coordinator is not needed
    assert r(_ns(num_processes="1", coordinator="a:2"), slurm)[:3] == (0, 1, None)


@pytest.mark.parametrize(
    "argv, env, match",
    [
        (["--num-processes", "0"], {}, "--num-processes must be an integer >= 1, got '0'"),
        (["--num-processes", "two"], {}, "--num-processes must be an integer"),
        (["--num-processes", "2"], {}, "--process-id is needed"),
        (["--num-processes", "2", "--process-id", "2"], {}, "--process-id must be < --num-processes 2"),
        (["--num-processes", "2", "--process-id", "-1"], {}, "--process-id must be an integer >= 0"),
        (["--process-id", "1"], {}, "--process-id 1 needs --num-processes"),
        (["--num-processes", "2", "--process-id", "0", "--coordinator", "localhost"], {}, "--coordinator"),
        (["--num-processes", "2", "--process-id", "0", "--coordinator", "h:99999"], {}, "HOST:PORT"),
        (["--wait", "-1"], {}, "--wait must be a number of seconds >= 0"),
        (["--wait", "soon"], {}, "--wait"),
        ([], {"JAXPLAN_NUM_PROCESSES": "x"}, "--num-processes (from $JAXPLAN_NUM_PROCESSES)"),
        ([], {"SLURM_NTASKS": "2", "SLURM_PROCID": "5"}, "--process-id (from $SLURM_PROCID) must be <"),
        ([], {"JAXPLAN_PROCESS_ID": "1"}, "needs --num-processes (or $JAXPLAN_NUM_PROCESSES)"),
        # valid, but JAX has started in this process: jax.distributed cannot come first
        (["--coordinator", "127.0.0.1:1", "--num-processes", "2", "--process-id", "1"], {}, "fresh process"),
    ],
)
def test_cli_refuses_bad_process_options_before_writing(tmp_path, capsys, monkeypatch, argv, env, match):
    if match == "fresh process":  # the case needs JAX started here, whatever ran before in this worker
        import jax

        jax.devices()
    for k, v in env.items():
        monkeypatch.setenv(k, v)
    out = tmp_path / "run"
    with pytest.raises(SystemExit) as e:
        main([*ARGS, *argv, "--out", str(out)])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and match in err, err
    assert not out.exists()


def test_missing_report_names_chunks_and_processes():
    group = distributed.ProcessGroup(0, 3, "h:1", 5.0, "SLURM_PROCID, SLURM_NTASKS")
    missing = sorted({2, *range(1, 64, 3)})  # process 1: 21 chunks, process 2: one
    text = distributed.missing_report("runs/x", missing, 100, group)
    assert text.startswith("jaxplan sweep: 22 of 100 chunks are missing in runs/x after 5 s")
    assert "  process 1 of 3: chunk 1, 4, 7, 10, 13, 16, 19, 22, 25, 28, 31, 34, ... (9 more)\n" in text
    assert "  process 2 of 3: chunk 2\n" in text and "process 0 of 3" not in text
    assert "SLURM_PROCID, SLURM_NTASKS" in text and "rerun the same command" in text


def test_importing_starts_no_jax_backend(tmp_path):
    """jax.distributed.initialize must come before JAX's backend: `import jaxplan`, the CLI and
    the sweep package must not start it (some planner modules hold JAX constants)."""
    code = (
        "import jaxplan, jaxplan.cli, jaxplan.sweep, jaxplan.sweep._distributed\n"
        "from jax._src import xla_bridge\n"
        "assert not xla_bridge.backends_are_initialized()\n"
        "assert jaxplan.astar.__name__ == 'astar' and jaxplan.sweep.SweepSpec._fields[0] == 'kind'\n"
        "print('ok')\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=TIMEOUT)
    assert res.returncode == 0 and "ok" in res.stdout, res.stderr


@pytest.mark.slow
def test_resume_with_another_number_of_processes(tmp_path, reference):
    """Half of a 2-process sweep (process 1 never ran), then 3 processes: each computes only
    the missing chunks of its share; the finished ones are not touched."""
    run_sweep(SPEC, str(tmp_path), progress=False, process_index=0, process_count=2, load=False)
    kept = {f: os.stat(tmp_path / f).st_mtime_ns for f in os.listdir(tmp_path) if f.startswith("chunk_")}
    assert len(kept) == N_CHUNKS // 2
    for pid in (1, 2, 0):
        run_sweep(SPEC, str(tmp_path), progress=False, process_index=pid, process_count=3, load=False)
    assert {f: os.stat(tmp_path / f).st_mtime_ns for f in kept} == kept
    _assert_same_rows(load_results(str(tmp_path)), reference)
