"""The sweep's executor: chunk sizing from the compiled chunk's memory estimate, the chunked,
resumable run over the local devices and processes, and the failure records of chunks that
raised or crashed. How a sweep runs, is stored and is sized: :mod:`jaxplan.sweep`."""

from __future__ import annotations

import os
import sys
import time
import traceback
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array

from jaxplan.memory import named_oom
from jaxplan.sweep import _store
from jaxplan.sweep._kinds import get_kind
from jaxplan.sweep._records import (
    FAILED,
    chunk_record,
    crash_log,
    describe,
    failed_path,
    failed_records,
    read_json,
    record_failure,
    recover,
    remove,
    running_path,
    this_process,
    write_json,
)
from jaxplan.sweep._spec import SweepSpec, _param_arrays, _problems, check
from jaxplan.sweep._store import chunk_path, load_results

if TYPE_CHECKING:
    pass


CHUNK_QUANTUM = 8
"""Maps per chunk are a multiple of this (and at most the sweep's map count)."""
MAX_RUNS_PER_CHUNK = 2**16
"""Runs (maps x combinations) per chunk unless the memory budget asks for fewer."""


def chunk_fn(spec: SweepSpec) -> Callable[..., dict[str, Array]]:
    """The jitted function that runs one chunk of a sweep.

    Args:
        spec: the sweep.

    Returns:
        ``f(occ, start, goal, outer, inner) -> {metric: (c, C)}`` for ``c`` maps ``(c, S, S)``
        and the ``C`` parameter combinations (``outer`` and ``inner``: ``{name: (C_out,)}``
        and ``{name: (C_in,)}``, ``C = C_out * C_in``).
    """
    kind = get_kind(spec.kind)
    fn = kind.build(dict(spec.static), spec.params)

    def per_map(occ, start, goal, outer, inner):
        if outer:
            out = jax.vmap(lambda o: fn(occ, start, goal, o, inner))(outer)  # (C_out, C_in)
        else:
            out = jax.tree.map(lambda x: x[None], fn(occ, start, goal, {}, inner))
        return jax.tree.map(lambda x: x.reshape(-1), out)

    return jax.jit(jax.vmap(per_map, in_axes=(0, 0, 0, None, None)))


def _compile(spec: SweepSpec, chunk: int):
    fn = chunk_fn(spec)
    outer, inner = _param_arrays(spec)
    occ = jax.ShapeDtypeStruct((chunk, spec.size, spec.size), jnp.bool_)
    cell = jax.ShapeDtypeStruct((chunk, 2), jnp.int32)
    return fn.lower(occ, cell, cell, outer, inner).compile()


def compiled_bytes(compiled) -> int:
    """XLA's estimate of the memory a compiled call needs (arguments + outputs + temporaries)."""
    m = compiled.memory_analysis()
    if m is None:
        return 0
    return int(m.argument_size_in_bytes + m.output_size_in_bytes + m.temp_size_in_bytes)


def plan_chunk(spec: SweepSpec) -> tuple[int, object]:
    """Maps per chunk and the compiled chunk function.

    A given ``spec.chunk`` is used as is. Otherwise the chunk holds at most
    ``MAX_RUNS_PER_CHUNK`` runs (a few seconds of work: a progress bar that moves, little
    lost to an interruption, and still enough problems per engine lane for refill); if
    XLA's memory estimate of that compiled chunk exceeds half of ``memory_gib``, the chunk is
    scaled down to fit and compiled again. Sizes are multiples of ``CHUNK_QUANTUM``.
    """
    if spec.chunk is not None:
        c = min(spec.chunk, spec.n_maps)
        return c, _compile(spec, c)
    n_combo = len(spec.combos())
    c = _quantize(MAX_RUNS_PER_CHUNK // n_combo, spec.n_maps)
    compiled = _compile(spec, c)
    budget = 0.5 * spec.memory_gib * 2**30
    used = compiled_bytes(compiled)
    if used <= budget:
        return c, compiled
    c2 = _quantize(int(c * budget / used), spec.n_maps)
    if c2 >= c:
        return c, compiled
    return c2, _compile(spec, c2)


def _quantize(c: int, n_maps: int) -> int:
    """``c`` rounded down to a multiple of CHUNK_QUANTUM, within [CHUNK_QUANTUM, n_maps]."""
    return max(min(c // CHUNK_QUANTUM * CHUNK_QUANTUM, n_maps), min(CHUNK_QUANTUM, n_maps))


def my_chunks(n_chunks: int, process_index: int, process_count: int) -> list[int]:
    """The chunks a process runs: ``i % process_count == process_index``."""
    return [i for i in range(n_chunks) if i % process_count == process_index]


def run_sweep(
    spec: SweepSpec,
    out_dir: str,
    *,
    progress: bool = True,
    max_chunks: int | None = None,
    load: bool = True,
    process_index: int | None = None,
    process_count: int | None = None,
    devices: Sequence[jax.Device] | None = None,
    wait: float = 300.0,
    retry_failed: bool = False,
) -> dict:
    """Run (or resume) a sweep into ``out_dir``.

    A chunk that fails (an exception from its computation, or the process dying of a signal
    such as SIGSEGV while it runs) is recorded in ``failed_XXXXX.json`` (the chunk, its map
    indices, the process, the error or the crash log; see :func:`failed_chunks`). The other
    chunks go on; a run in which a chunk failed ends with :class:`ChunkFailedError`, and later
    runs skip the recorded chunks (with a note on stderr) until the record is deleted or
    ``retry_failed`` is given. A crash is recognised by the next run (or by process 0 of a
    sweep on several processes) from the ``running_XXXXX.json`` marker the dead process left
    and its crash log (``crash_<host>_<pid>_<start>.log``, :mod:`faulthandler`'s traceback).

    Args:
      spec: the sweep (validated whole before anything is written).
      out_dir: output folder (created; reused to resume).
      progress: a progress bar with runs (maps x combinations) per second.
      max_chunks: stop after that many new chunks (tests of interruption).
      load: return :func:`load_results` of the folder (else a small summary dict: chunk
        size, chunk counts, runs done now, compile and run seconds; keep it False for sweeps
        too large to hold in memory).
      process_index: this process's share of the chunks, ``i % process_count ==
        process_index`` (default: from ``jax.distributed``, i.e. 0 of 1 in a single process).
      process_count: the number of processes sharing the folder.
      devices: devices that take chunks side by side (default ``jax.local_devices()``).
      wait: seconds a process other than 0 waits for process 0's manifest, whose chunk size
        it then uses (only process 0 plans one); ``TimeoutError`` after that.
      retry_failed: run the chunks recorded as failed again (their records go once they
        succeed) instead of skipping them.

    Returns:
      :func:`load_results` of the folder, or with ``load=False`` a summary dict.

    Raises:
      ValueError: a bad spec, or a folder that holds a different sweep.
      jaxplan.memory.MemoryBudgetError: an allocation failed (the message names the chunk
        and how to make it smaller); the finished chunks stay on disk.
      KeyboardInterrupt: after Ctrl-C; the finished chunks stay on disk and a one-line
        resume hint is printed.
      ChunkFailedError: a chunk failed in this run (after all the others ran); the message
        names each, its maps and its record.
    """
    from jaxplan._progress import bar as tqdm

    check(spec)
    pi = jax.process_index() if process_index is None else process_index
    pc = jax.process_count() if process_count is None else process_count
    old = _store._open_folder(spec, out_dir)
    if old is None and pi != 0:
        old = _store._await_manifest(spec, out_dir, wait)
    t_compile = time.perf_counter()

    def compiling():
        return named_oom(
            f"compiling a sweep chunk on {spec.size} x {spec.size} maps", "set a smaller chunk (--chunk)"
        )

    if old is not None:
        chunk, compiled = old["chunk_maps"], None
    else:
        with compiling():
            chunk, compiled = plan_chunk(spec)
    n_chunks = -(-spec.n_maps // chunk)
    mine = my_chunks(n_chunks, pi, pc)
    done = {i for i in mine if os.path.exists(chunk_path(out_dir, i))}
    busy, notes = recover(out_dir, set(mine), done)
    for line in notes:
        print(f"jaxplan sweep: {line}", file=sys.stderr)
    earlier = {ci: r for ci, r in failed_records(out_dir).items() if ci in mine and ci not in done}
    skipped = [] if retry_failed else sorted(earlier)
    if skipped:
        print(_skip_note(out_dir, [earlier[ci] for ci in skipped]), file=sys.stderr)
    todo = [i for i in mine if i not in done and i not in busy and i not in skipped]
    if max_chunks is not None:
        todo = todo[:max_chunks]
    os.makedirs(out_dir, exist_ok=True)
    if old is None and pi == 0:
        _store._write_atomic_json(os.path.join(out_dir, "manifest.json"), _store._manifest(spec, chunk))
    devs = list(jax.local_devices() if devices is None else devices)
    if todo and compiled is None and len(devs) == 1:
        with compiling():
            compiled = _compile(spec, chunk)

    def chunk_maps(ci):  # every chunk has the compiled shape
        return _problems(spec, np.arange(ci * chunk, (ci + 1) * chunk) % spec.n_maps)

    # the maps' program compiles here (drawing the first chunk's maps), not in run_s
    drawn = {todo[0]: jax.block_until_ready(chunk_maps(todo[0]))} if todo else {}
    compile_s = time.perf_counter() - t_compile
    t_run = time.perf_counter()
    per_device = chunk_fn(spec) if len(devs) > 1 else None  # one jit: compiles once per device
    outer, inner = _param_arrays(spec)
    n_combo = len(spec.combos())
    done_runs = sum(min(chunk, spec.n_maps - i * chunk) for i in done) * n_combo
    left = set(skipped) | busy  # not this run's: failed before, or another process's now
    total_runs = sum(min(chunk, spec.n_maps - i * chunk) for i in mine if i not in left) * n_combo
    bar = tqdm(
        total=total_runs,
        initial=done_runs,
        disable=not progress,
        desc=f"sweep {spec.kind}",
        unit="run",
        unit_scale=True,
        smoothing=0.1,
    )

    proc = dict(this_process(), index=pi, count=pc)
    failures: list[dict] = []
    marked: set[int] = set()  # chunks whose running marker is on disk

    def failed(ci, error: BaseException):
        """Record chunk ``ci``'s failure (unless it is one of memory: named_oom's) and go on."""
        if isinstance(error, MemoryError) or "RESOURCE_EXHAUSTED" in str(error):
            raise error
        rec = _chunk_record(ci)
        path = record_failure(
            out_dir, rec, f"{type(error).__name__}: {error}", "".join(traceback.format_exception(error))
        )
        remove(running_path(out_dir, ci))
        marked.discard(ci)
        failures.append(read_json(path) or rec)
        bar.write(
            f"jaxplan sweep: {describe(rec)} failed ({type(error).__name__}): recorded in {path}",
            file=sys.stderr,
        )

    def _chunk_record(ci):
        lo = ci * chunk
        return chunk_record(
            ci, lo, min(lo + chunk, spec.n_maps), (lo, lo + chunk), spec.n_maps, n_chunks, proc
        )

    def launch(ci, dev):
        lo = ci * chunk
        hi = min(lo + chunk, spec.n_maps)
        write_json(running_path(out_dir, ci), _chunk_record(ci))
        marked.add(ci)
        try:
            occ, start, goal, ok = drawn.pop(ci) if ci in drawn else chunk_maps(ci)
            args = (occ, start, goal, outer, inner)
            if per_device is not None:  # the one-device path reuses `compiled`
                out = per_device(*jax.device_put(args, dev))
            else:
                out = compiled(*args)
        except Exception as e:  # noqa: BLE001 (the chunk's failure is recorded, the sweep goes on)
            failed(ci, e)
            return None
        return ci, lo, hi, time.perf_counter(), start, goal, ok, out

    def finish(item):
        if item is None:
            return
        ci, lo, hi, t0, start, goal, ok, out = item
        try:
            arrays = {k: np.asarray(v)[: hi - lo] for k, v in out.items()}
        except Exception as e:  # noqa: BLE001 (an error of the computation surfaces here)
            failed(ci, e)
            return
        arrays["map_index"] = np.arange(lo, hi)
        arrays["start"] = np.asarray(start)[: hi - lo]
        arrays["goal"] = np.asarray(goal)[: hi - lo]
        arrays["placed"] = np.asarray(ok)[: hi - lo]
        arrays["wall_s"] = np.float64(time.perf_counter() - t0)
        _store._write_atomic(chunk_path(out_dir, ci), arrays)
        remove(running_path(out_dir, ci))
        marked.discard(ci)
        if ci in earlier:  # retried: it worked this time
            remove(failed_path(out_dir, ci))
        bar.update((hi - lo) * n_combo)

    in_flight = []
    what = f"a sweep chunk of {chunk} maps x {n_combo} combinations on {spec.size} x {spec.size}"
    hint = "lower --chunk (SweepSpec.chunk) or --memory (memory_gib), which sets it; finished chunks are kept"
    try:
        with named_oom(what, hint), crash_log(out_dir, proc):
            for k, ci in enumerate(todo):
                in_flight.append(launch(ci, devs[k % len(devs)]))
                if len(in_flight) >= len(devs):
                    finish(in_flight.pop(0))
            while in_flight:
                finish(in_flight.pop(0))
    except KeyboardInterrupt:
        bar.close()
        print(f"\ninterrupted: finished chunks are kept in {out_dir}; rerun the same command to resume")
        raise
    finally:  # stopped by an exception, not by a crash: the chunks in flight simply run again
        for ci in marked:
            remove(running_path(out_dir, ci))
    bar.close()
    if failures:
        raise ChunkFailedError(out_dir, failures)
    run_s = time.perf_counter() - t_run
    if load:
        return load_results(out_dir)
    present = sum(os.path.exists(chunk_path(out_dir, i)) for i in range(n_chunks))
    return {
        "out_dir": out_dir,
        "chunk_maps": chunk,
        "n_chunks": n_chunks,
        "chunks_done": present,
        "runs": total_runs - done_runs,
        "compile_s": compile_s,
        "run_s": run_s,
        "failed": sorted(failed_records(out_dir)),
    }


class ChunkFailedError(RuntimeError):
    """Chunks of a sweep failed in this run; each is recorded in ``failed_XXXXX.json``.

    ``records``: the records (:func:`failed_chunks`); the message names each chunk, its maps,
    the error and how to skip, retry or rebuild them."""

    def __init__(self, out_dir: str, records: list[dict]):
        self.out_dir, self.records = out_dir, records
        lines = [f"{len(records)} sweep chunk{'s' * (len(records) > 1)} failed in {out_dir}:"]
        for rec in records[:12]:
            lines.append(f"  {describe(rec)}: {rec['error']} ({FAILED.format(rec['chunk'])})")
        if len(records) > 12:
            lines.append(f"  ... ({len(records) - 12} more)")
        lines.append(_HOW)
        super().__init__("\n".join(lines))


_HOW = (
    "The other chunks ran and are kept. A rerun of the same command skips the failed chunks (their "
    "maps are then absent from the results); delete a failed_XXXXX.json (or pass "
    "run_sweep(..., retry_failed=True), jaxplan sweep --retry-failed) to run that chunk again. Rebuild a chunk's maps with "
    "jaxplan.sweep.problems_for(spec, range(lo, hi)), 'maps' in its record."
)


def _skip_note(out_dir: str, records: list[dict]) -> str:
    shown = ", ".join(describe(r) for r in records[:12]) + (
        f", ... ({len(records) - 12} more)" if len(records) > 12 else ""
    )
    return (
        f"jaxplan sweep: skipping {len(records)} chunk{'s' * (len(records) > 1)} that failed before: {shown}; "
        f"the records are {os.path.join(out_dir, 'failed_XXXXX.json')}: delete one to run its chunk again"
    )


def failed_chunks(out_dir: str) -> list[dict]:
    """The failure records of a sweep folder, by chunk (``failed_XXXXX.json``).

    Each holds ``chunk``, ``maps`` (``[lo, hi)``: the map indices it computes, for
    :func:`problems_for`), ``lanes`` (``[a, b)``: the compiled call's lanes, indices modulo
    ``n_maps``), ``process`` (host, pid), ``error`` (one line: the exception, or ``the
    process died: Fatal Python error: Segmentation fault``), ``detail`` (the traceback or the
    crash log), ``started`` and ``failed`` (UTC times).

    Args:
        out_dir: the sweep folder.

    Returns:
        The records, by chunk index.
    """
    return [rec for _, rec in sorted(failed_records(out_dir).items())]


__all__ = [
    "CHUNK_QUANTUM",
    "MAX_RUNS_PER_CHUNK",
    "ChunkFailedError",
    "chunk_fn",
    "compiled_bytes",
    "failed_chunks",
    "my_chunks",
    "plan_chunk",
    "run_sweep",
]
