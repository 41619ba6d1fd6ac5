"""A chunk that fails in a sweep is not silent: its exception, or the process dying of a signal
while it runs, leaves a record naming the chunk and its maps; the other chunks go on, reruns
skip the recorded chunk until asked to retry it, and process 0 of a sweep on several processes
names the chunk a dead process was running."""

import json
import os
import signal
import subprocess
import sys
import textwrap

import jax
import numpy as np
import pytest

from jaxplan.sweep import _distributed as distributed
from jaxplan.sweep import _records
from jaxplan.sweep import _runner as runner
from jaxplan.sweep._runner import ChunkFailedError, failed_chunks, run_sweep
from jaxplan.sweep._spec import SweepSpec

SPEC = SweepSpec("astar", n_maps=10, size=12, density=0.2, seed=3, params={"w": [0.0, 0.5]}, chunk=4)
TIMEOUT = 300


def _failing_compile(monkeypatch, fail_on: int, error):
    """``runner._compile`` whose program raises ``error`` on its ``fail_on``-th call (from 1)."""
    real = runner._compile
    calls = []

    def compile_(spec, chunk):
        program = real(spec, chunk)

        def run(*args):
            calls.append(1)
            if len(calls) == fail_on:
                raise error
            return program(*args)

        return run

    monkeypatch.setattr(runner, "_compile", compile_)


def _dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def test_a_chunk_that_raises_is_recorded_the_others_run_and_reruns_skip_it(tmp_path, monkeypatch, capsys):
    out = str(tmp_path / "run")
    _failing_compile(monkeypatch, 2, jax.errors.JaxRuntimeError("INTERNAL: a native kernel failed"))
    with pytest.raises(ChunkFailedError) as e:
        run_sweep(SPEC, out, progress=False)
    text = str(e.value)
    assert "chunk 1 (maps 4-7): JaxRuntimeError: INTERNAL: a native kernel failed" in text
    assert "failed_00001.json" in text and "retry_failed=True" in text and "problems_for" in text
    assert "chunk 1 (maps 4-7) failed (JaxRuntimeError): recorded in" in capsys.readouterr().err
    (rec,) = failed_chunks(out)
    assert rec["chunk"] == 1 and rec["maps"] == [4, 8] and rec["lanes"] == [4, 8] and rec["n_maps"] == 10
    assert rec["process"]["pid"] == os.getpid() and "a native kernel failed" in rec["detail"]
    assert e.value.records[0]["maps"] == [4, 8]
    assert sorted(os.listdir(out)) == [
        "chunk_00000.npz",
        "chunk_00002.npz",
        "failed_00001.json",
        "manifest.json",
    ]

    monkeypatch.undo()  # the kernel works again; a rerun of the same sweep skips the failed chunk
    res = run_sweep(SPEC, out, progress=False)
    assert res["missing"] == res["failed"] == [1] and not res["complete"]
    np.testing.assert_array_equal(res["map_index"], [0, 1, 2, 3, 8, 9])
    assert "skipping 1 chunk that failed before: chunk 1 (maps 4-7)" in capsys.readouterr().err

    # a process killed while running chunk 2 (its marker left, no crash log): run again
    os.remove(os.path.join(out, "chunk_00002.npz"))
    dead = {"host": _records.this_process()["host"], "pid": _dead_pid(), "start": 1, "index": 0, "count": 1}
    _records.write_json(_records.running_path(out, 2), _records.chunk_record(2, 8, 10, (8, 12), 10, 3, dead))
    res = run_sweep(SPEC, out, progress=False, retry_failed=True)
    err = capsys.readouterr().err
    assert (
        f"chunk 2 (maps 8-9) was left unfinished by process {dead['pid']}" in err
        and "running it again" in err
    )
    assert res["complete"] and res["failed"] == [] and failed_chunks(out) == []
    np.testing.assert_array_equal(res["map_index"], np.arange(10))
    assert sorted(os.listdir(out)) == [f"chunk_0000{i}.npz" for i in range(3)] + ["manifest.json"]


CRASHING = textwrap.dedent(
    """
    import os, signal, sys
    from jaxplan.sweep import _runner as runner
    real = runner._compile

    def compile_(spec, chunk):
        program = real(spec, chunk)

        def run(*args):  # a kernel that dies of SIGSEGV on this process's first chunk
            os.kill(os.getpid(), signal.SIGSEGV)
            return program(*args)

        return run

    runner._compile = compile_
    spec = runner.SweepSpec(**{spec!r})  # the runner module imports the spec class
    runner.run_sweep(spec, {out!r}, progress=False, process_index=1, process_count=2, wait=60)
    """
)


def test_a_worker_that_dies_of_sigsegv_is_named_and_its_chunk_recorded(tmp_path, capsys):
    """Process 1 of 2 dies of SIGSEGV in its chunk: its marker and crash log stay; process 0
    stops waiting for it at once and names the chunk, the process and the signal; a rerun
    records the chunk as failed (with the crash log) and skips it."""
    out = str(tmp_path / "run")
    run_sweep(SPEC, out, progress=False, process_index=0, process_count=2, load=False)  # chunks 0, 2
    code = CRASHING.format(spec=SPEC._asdict(), out=out)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=TIMEOUT)
    assert proc.returncode == -signal.SIGSEGV, proc.stderr[-3000:]
    (marker,) = [f for f in os.listdir(out) if f.startswith("running_")]
    rec = json.load(open(os.path.join(out, marker)))
    assert marker == "running_00001.json" and rec["maps"] == [4, 8] and rec["process"]["index"] == 1
    log = open(os.path.join(out, rec["crash_log"])).read()
    assert "Segmentation fault" in log and " in run\n" in log  # the traceback of the dying call

    group = distributed.ProcessGroup(0, 2, None, 60.0, "options")
    missing = distributed.wait_for_chunks(out, 3, group.wait, quiet=True)  # does not wait 60 s
    assert missing == [1] and distributed.settled_chunks(out) == {1}
    report = distributed.missing_report(out, missing, 3, group)
    assert (
        f"chunk 1 (maps 4-7): process 1 (pid {rec['process']['pid']} on {rec['process']['host']}) died"
        in report
    )
    assert "Fatal Python error: Segmentation fault" in report and rec["crash_log"] in report

    res = run_sweep(SPEC, out, progress=False)  # one process: records the crash, skips the chunk
    err = capsys.readouterr().err
    assert "chunk 1 (maps 4-7) was running when process" in err and "Segmentation fault" in err
    assert "skipping 1 chunk that failed before" in err
    assert res["failed"] == [1] and res["missing"] == [1]
    (failed,) = failed_chunks(out)
    assert failed["error"].startswith("the process died: Fatal Python error: Segmentation fault")
    assert " in run\n" in failed["detail"]
    assert not any(f.startswith(("running_", "crash_")) for f in os.listdir(out))


def test_the_report_of_missing_chunks_names_failed_and_stopped_ones(tmp_path):
    out = str(tmp_path)
    host = _records.this_process()["host"]
    gone = {"host": host, "pid": _dead_pid(), "start": 1, "index": 1, "count": 2}
    _records.write_json(
        _records.running_path(out, 3), _records.chunk_record(3, 12, 16, (12, 16), 40, 10, gone)
    )
    rec = _records.chunk_record(5, 20, 24, (20, 24), 40, 10, gone)
    _records.record_failure(out, rec, "JaxRuntimeError: INTERNAL: boom", "Traceback ...")
    group = distributed.ProcessGroup(0, 2, None, 5.0, "options")
    text = distributed.missing_report(out, [3, 5, 7], 10, group)
    assert "  process 1 of 2: chunk 3, 5, 7\n" in text
    assert "  chunk 5 (maps 20-23) failed: JaxRuntimeError: INTERNAL: boom (failed_00005.json)" in text
    assert f"  chunk 3 (maps 12-15): process 1 (pid {gone['pid']} on {host}) stopped" in text
    assert distributed.settled_chunks(out) == {5}  # a stopped process's chunks may still come


def test_the_sweep_command_reports_a_failed_chunk_and_retries_it_on_request(tmp_path, monkeypatch, capsys):
    from jaxplan.sweep import _command as command

    out = str(tmp_path / "run")
    argv = ["--kind", "astar", "--maps", "10", "--size", "12", "--density", "0.2", "--seed", "3"]
    argv += ["--param", "w=0.0,0.5", "--chunk", "4", "--out", out, "--no-progress"]
    _failing_compile(monkeypatch, 2, jax.errors.JaxRuntimeError("INTERNAL: a native kernel failed"))
    assert command.main(argv) == 1  # no traceback: the error's text, exit 1
    err = capsys.readouterr().err
    assert (
        "jaxplan sweep: 1 sweep chunk failed in" in err and "--retry-failed" in err and "Traceback" not in err
    )
    monkeypatch.undo()
    assert command.main(argv) == 0  # the rerun skips it, and says so instead of "rerun to finish"
    line = capsys.readouterr().out
    assert "recorded as failed and skipped: failed_00001.json" in line and "rerun to finish" not in line
    assert command.main([*argv, "--retry-failed"]) == 0
    line = capsys.readouterr().out
    assert "failed" not in line and failed_chunks(out) == []
