"""Parameter sweeps over thousands of random maps: chunked, resumable, bounded memory.

A sweep is the cartesian product of a set of random problems (``n_maps`` maps of one size,
drawn from ``jax.random.fold_in(key(seed), i)`` so any map can be regenerated alone: uniform
clutter of a density with a free start and goal by default, or a structured generator of
:mod:`jaxplan.maps` with its start and goal in one free component) and a grid of parameter values. Each chunk of maps runs
as one compiled call: ``vmap`` over the maps, ``vmap`` over the combinations of the kind's
outer parameters (the shared stage, e.g. the fusion's search and smoothing for each ``w``),
and inside it every combination of the inner ones (the APF rollouts, which ``vmap`` hands to
the batch engine of :mod:`jaxplan.apf` as one queue of problems). Changing the values
never recompiles.

Storage. Results are written chunk by chunk as ``chunk_XXXXX.npz`` (atomic rename) under the
output folder, beside a ``manifest.json`` holding the spec, the chunk size, the versions and
the root seed; rerunning the same command skips finished chunks, so an interrupted run loses
at most the chunks in flight. Nothing accumulates in memory across chunks (a sweep of 10,000
maps has the peak memory of one of 1,000); :func:`load_results` reads a folder back and
:func:`write_csv` streams it to CSV chunk by chunk.

Memory. A chunk holds at most ``MAX_RUNS_PER_CHUNK`` runs, fewer if the memory budget
(``memory_gib``, default 2) asks: the compiled chunk's own estimate (XLA's
``memory_analysis``: arguments, outputs and temporaries) must fit in half the budget, the
other half being left to the process (JAX, NumPy, the compiler). Several local devices (e.g. ``--xla_force_host_platform_device_count``
on a multi-core CPU) each take whole chunks, dispatched side by side. Several processes split
the chunks (see :mod:`jaxplan.sweep`).
"""

from __future__ import annotations

import csv
import functools
import inspect
import itertools
import json
import os
import sys
import time
import traceback
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Int

from jaxplan import maps as structured
from jaxplan.maps import random_problem
from jaxplan.memory import named_oom
from jaxplan.status import Status
from jaxplan.sweep._kinds import check_spec, get_kind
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

if TYPE_CHECKING:
    import pandas

CHUNK_QUANTUM = 8
"""Maps per chunk are a multiple of this (and at most the sweep's map count)."""
MAX_RUNS_PER_CHUNK = 2**16
"""Runs (maps x combinations) per chunk unless the memory budget asks for fewer."""


class SweepSpec(NamedTuple):
    """What a sweep runs (all plain Python values, saved in the manifest)."""

    kind: str  # a key of jaxplan.sweep.KINDS ("astar", "hybrid", "apf")
    n_maps: int  # number of random problems
    size: int  # maps are size x size
    density: float  # obstacle probability per cell
    seed: int  # root seed; map i uses fold_in(key(seed), i)
    params: dict  # parameter name -> list of values (cartesian product)
    chunk: int | None = None  # maps per compiled call; None: from memory_gib
    static: dict = {}  # static options of the kind (heuristic, max_steps, rho0_max, ...)
    memory_gib: float = 2.0  # memory budget of the run (sets the chunk when chunk is None)
    generator: str = "clutter"  # map generator: "clutter" or a key of jaxplan.maps.GENERATORS
    generator_params: dict = {}  # its keyword arguments (and PLACEMENT's for the start / goal placement)

    def split(self) -> tuple[list[str], list[str]]:
        """Swept names of the kind's outer (shared) and inner stages, each sorted."""
        kind = get_kind(self.kind)
        outer = sorted(n for n in self.params if n in kind.outer)
        inner = sorted(n for n in self.params if n in kind.inner)
        return outer, inner

    def combos(self) -> list[dict]:
        """Every parameter combination, outer-major (the order of the result columns)."""
        outer, inner = self.split()
        o = list(itertools.product(*(self.params[n] for n in outer)))
        i = list(itertools.product(*(self.params[n] for n in inner)))
        return [dict(zip(outer + inner, a + b)) for a in o for b in i]

    def to_json(self) -> dict:
        return {k: (dict(v) if isinstance(v, dict) else v) for k, v in self._asdict().items()}


def check(spec: SweepSpec) -> None:
    """Validate a whole spec before anything runs or is written.

    Args:
        spec: the sweep: kind, counts, parameter names and values, static options, generator.

    Raises:
        ValueError: the first bad field, named.
    """
    if not isinstance(spec.n_maps, int) or spec.n_maps < 1:
        raise ValueError(f"n_maps must be an integer >= 1, got {spec.n_maps!r}")
    if not isinstance(spec.size, int) or spec.size < 2:
        raise ValueError(f"size must be an integer >= 2, got {spec.size!r}")
    if not (isinstance(spec.density, (int, float)) and 0.0 <= spec.density < 1.0):
        raise ValueError(f"density must be in [0, 1), got {spec.density!r}")
    if not isinstance(spec.seed, int) or spec.seed < 0:
        raise ValueError(f"seed must be an integer >= 0, got {spec.seed!r}")
    if spec.chunk is not None and (not isinstance(spec.chunk, int) or spec.chunk < 1):
        raise ValueError(f"chunk must be an integer >= 1 (or None), got {spec.chunk!r}")
    if not (isinstance(spec.memory_gib, (int, float)) and spec.memory_gib > 0):
        raise ValueError(f"memory_gib must be > 0, got {spec.memory_gib!r}")
    if not isinstance(spec.params, dict) or not isinstance(spec.static, dict):
        raise ValueError("params and static must be dicts")
    check_spec(spec.kind, spec.params, spec.static)
    check_generator(spec)


PLACEMENT = ("min_sep", "goal_at_wall")
"""``generator_params`` of the start / goal placement (``place`` of :func:`jaxplan.maps.problem`),
valid with every structured generator."""


def check_generator(spec: SweepSpec) -> None:
    """Validate ``generator`` and ``generator_params`` (names, then one traced map).

    Args:
        spec: the sweep; its ``generator``, ``generator_params`` and ``size`` are checked (a
            traced map of ``size`` x ``size`` is built with ``jax.eval_shape``, so no map is
            computed).

    Raises:
        ValueError: ``generator`` not in :data:`jaxplan.maps.GENERATORS`,
            ``generator_params`` not a dict, any ``generator_params`` for ``clutter``, an
            option the generator (for ``mixture``: also its base) and the placement
            (``min_sep``, ``goal_at_wall``) do not take, or options with which the
            generator fails (its message included).
    """
    if spec.generator not in structured.GENERATORS:
        raise ValueError(f"generator must be one of {sorted(structured.GENERATORS)}, got {spec.generator!r}")
    if not isinstance(spec.generator_params, dict):
        raise ValueError(f"generator_params must be a dict, got {spec.generator_params!r}")
    if spec.generator == "clutter" and spec.generator_params:
        raise ValueError("generator clutter takes its density from --density, no generator_params")
    names = set(inspect.signature(structured.GENERATORS[spec.generator]).parameters) - {"key", "shape"}
    if spec.generator == "mixture":
        base = spec.generator_params.get("base", "traps")
        if base in structured.GENERATORS:
            names |= set(inspect.signature(structured.GENERATORS[base]).parameters) - {"key", "shape"}
    for name in spec.generator_params:
        if name not in names | set(PLACEMENT):
            raise ValueError(
                f"generator_params: unknown option {name!r} for generator {spec.generator}; "
                f"choose from {', '.join(sorted(names | set(PLACEMENT)))}"
            )
    if spec.generator != "clutter":
        try:
            jax.eval_shape(
                lambda k: _generated(spec.size, spec.generator, spec.generator_params, k), jax.random.key(0)
            )
        except (TypeError, ValueError) as e:
            raise ValueError(f"generator_params: {spec.generator_params} fails: {e}") from e


def _generated(size: int, generator: str, generator_params: dict, key):
    """One structured problem; the PLACEMENT options go to the placement, the rest to the
    generator."""
    p = dict(generator_params)
    placement = {name: p.pop(name) for name in PLACEMENT if name in p}
    return structured.problem(key, (size, size), generator, p, **placement)


def problems_for(
    spec: SweepSpec, indices: np.ndarray
) -> tuple[Bool[Array, "n S S"], Int[Array, "n 2"], Int[Array, "n 2"]]:
    """The sweep's problems with the given map indices (a row of ``results.csv`` names its
    ``map_index``: this rebuilds its map).

    Args:
        spec: the sweep.
        indices: ``(n,)`` map indices.

    Returns:
        ``(occ, start, goal)``: ``(n, S, S)`` bool maps (``S = spec.size``) and ``(n, 2)``
        int32 cells.
    """
    return _problems(spec, indices)[:3]


def _problems(spec: SweepSpec, indices: np.ndarray):
    """``(occ, start, goal, ok)`` of the given map indices (``ok``: start and goal placed as
    asked; always True for clutter, whose goal may be unreachable: the search says so)."""
    draw = _drawer(
        spec.seed,
        spec.size,
        float(spec.density),
        spec.generator,
        json.dumps(spec.generator_params, sort_keys=True),
    )
    return draw(jnp.asarray(indices, jnp.uint32))


@functools.cache
def _drawer(seed: int, size: int, density: float, generator: str, generator_params: str):
    """The jitted draw of a sweep's maps by index (one program per map count, instead of
    one per operation: a replayed row or a chunk compiles it once)."""
    params = json.loads(generator_params)
    shape = (size, size)

    def draw(indices):
        root = jax.random.key(seed)
        keys = jax.vmap(lambda i: jax.random.fold_in(root, i))(indices)
        if generator == "clutter":
            occ, start, goal = jax.vmap(lambda k: random_problem(k, shape, density))(keys)
            return occ, start, goal, jnp.ones(indices.shape, bool)
        pb = jax.vmap(lambda k: _generated(size, generator, params, k))(keys)
        return pb.occ, pb.start, pb.goal, pb.ok

    return jax.jit(draw)


def _param_arrays(spec: SweepSpec) -> tuple[dict, dict]:
    """Outer arrays ``(C_out,)`` and inner arrays ``(C_in,)`` of the combination grid."""
    outer, inner = spec.split()
    o = list(itertools.product(*(spec.params[n] for n in outer)))
    i = list(itertools.product(*(spec.params[n] for n in inner)))
    oa = {n: jnp.asarray([c[k] for c in o], jnp.float32) for k, n in enumerate(outer)}
    ia = {n: jnp.asarray([c[k] for c in i], jnp.float32) for k, n in enumerate(inner)}
    return oa, ia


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


def _write_atomic(path: str, arrays: dict) -> None:
    tmp = path + ".tmp.npz"
    np.savez(tmp, **arrays)
    os.replace(tmp, path)


def chunk_path(out_dir: str, i: int) -> str:
    return os.path.join(out_dir, f"chunk_{i:05d}.npz")


def _manifest(spec: SweepSpec, chunk: int) -> dict:
    return {
        "spec": spec.to_json(),
        "chunk_maps": chunk,
        "n_chunks": -(-spec.n_maps // chunk),
        "combos": spec.combos(),
        "jax": jax.__version__,
        "jaxplan": _jaxplan_version(),
        "backend": jax.default_backend(),
        "devices": [str(d) for d in jax.local_devices()],
        "kernels": _kernels(spec),
    }


def _kernels(spec: SweepSpec) -> dict:
    """Which implementation ran each stage (``"native"`` or ``"jax"``): the static ``backend``
    option (default ``"auto"``) as resolved on this machine (:func:`jaxplan.backend.resolve`;
    both give the same rows bit for bit, a row still says which one computed it)."""
    from jaxplan import backend

    want = (spec.static or {}).get("backend", "auto")
    out = {"search": backend.resolve(want, "A*")}
    if spec.kind != "astar":
        out["rollouts"] = backend.resolve(want, "APF")
    return out


def _jaxplan_version() -> str:
    from jaxplan import __version__

    return __version__


PROVENANCE = ("kind", "generator", "generator_params", "size", "density", "seed", "jax", "jaxplan", "kernels")
"""Columns every CSV row carries before its parameters: where the row's map came from and what
computed it (``map_index`` i is the map of ``fold_in(key(seed), i)`` of the generator)."""


def provenance(manifest: dict) -> dict:
    """The :data:`PROVENANCE` values of a sweep folder's manifest (JSON for the generator's
    parameters; ``"unknown"`` for versions a manifest written before they were recorded lacks).

    Args:
        manifest: the manifest (:func:`jaxplan.sweep.read_manifest`): its ``spec`` and,
            where recorded, ``jax``, ``jaxplan`` and ``kernels``.

    Returns:
        Column -> value for ``kind``, ``generator`` (``"clutter"`` when absent),
        ``generator_params`` (sorted-key JSON), ``size``, ``density``, ``seed``, ``jax``,
        ``jaxplan`` and ``kernels`` (``"kernel=impl;..."`` sorted by kernel), in that order.

    Raises:
        KeyError: the manifest has no ``spec``, or its spec lacks ``kind``, ``size``,
            ``density`` or ``seed``.
    """
    spec = manifest["spec"]
    return {
        "kind": spec["kind"],
        "generator": spec.get("generator", "clutter"),
        "generator_params": json.dumps(spec.get("generator_params", {}), sort_keys=True),
        "size": spec["size"],
        "density": spec["density"],
        "seed": spec["seed"],
        "jax": manifest.get("jax", "unknown"),
        "jaxplan": manifest.get("jaxplan", "unknown"),
        "kernels": ";".join(f"{k}={v}" for k, v in sorted(manifest["kernels"].items()))
        if "kernels" in manifest
        else "unknown",
    }


def _open_folder(spec: SweepSpec, out_dir: str):
    """The manifest of ``out_dir`` if it holds this sweep (None if new); raises if another."""
    path = os.path.join(out_dir, "manifest.json")
    if not os.path.exists(path):
        return None
    with open(path) as fh:
        old = json.load(fh)
    if SweepSpec(**old["spec"]).to_json() != spec.to_json():  # fields added later take defaults
        raise ValueError(f"{out_dir} holds a different sweep ({old['spec']}); use another --out")
    return old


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
    old = _open_folder(spec, out_dir)
    if old is None and pi != 0:
        old = _await_manifest(spec, out_dir, wait)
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
        _write_atomic_json(os.path.join(out_dir, "manifest.json"), _manifest(spec, chunk))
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
        _write_atomic(chunk_path(out_dir, ci), arrays)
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


def _await_manifest(spec: SweepSpec, out_dir: str, wait: float) -> dict:
    """The manifest of ``out_dir`` once process 0 has written it (at most ``wait`` seconds)."""
    deadline = time.monotonic() + wait
    while (old := _open_folder(spec, out_dir)) is None:
        if time.monotonic() > deadline:
            raise TimeoutError(
                f"no manifest.json in {out_dir} after {wait:g} s: process 0 plans the sweep and writes "
                "it first; is process 0 running, with the same --out?"
            )
        time.sleep(0.2)
    return old


def _write_atomic_json(path: str, obj) -> None:
    tmp = path + ".tmp"
    with open(tmp, "w") as fh:
        json.dump(obj, fh, indent=1)
    os.replace(tmp, path)


def _chunk_files(out_dir: str) -> list[str]:
    return sorted(
        f for f in os.listdir(out_dir) if f.startswith("chunk_") and f.endswith(".npz") and ".tmp" not in f
    )


def read_manifest(out_dir: str) -> dict:
    """The ``manifest.json`` of a sweep folder.

    Args:
        out_dir: the sweep folder.

    Returns:
        The manifest: the spec, the parameter combinations, the chunk size and count, the
        versions and kernels.

    Raises:
        FileNotFoundError: the folder holds no manifest (not a sweep folder).
    """
    path = os.path.join(out_dir, "manifest.json")
    if not os.path.exists(path):
        raise FileNotFoundError(f"{out_dir} has no manifest.json: not a sweep folder")
    with open(path) as fh:
        return json.load(fh)


def load_results(out_dir: str) -> dict:
    """All finished chunks of a sweep folder, concatenated along the map axis.

    Args:
        out_dir: the sweep folder.

    Returns:
        A dict: every metric as ``(n, C)`` for the ``n`` maps done and ``C`` combinations,
        ``map_index`` ``(n,)``, ``combos`` (the list of parameter dicts), ``spec``,
        ``manifest``, ``complete`` (all chunks present), ``missing`` (indices of absent
        chunks) and ``failed`` (those of them recorded as failed, :func:`failed_chunks`).
    """
    manifest = read_manifest(out_dir)
    spec = SweepSpec(**manifest["spec"])
    n_chunks = manifest["n_chunks"]
    files = _chunk_files(out_dir)
    present = {int(f[6:11]) for f in files}
    missing = [i for i in range(n_chunks) if i not in present]
    parts = [dict(np.load(os.path.join(out_dir, f))) for f in files]
    out: dict = {
        "combos": manifest["combos"],
        "spec": spec,
        "manifest": manifest,
        "complete": not missing,
        "missing": missing,
        "failed": sorted(failed_records(out_dir)),
    }
    if parts:
        for k in parts[0]:
            if k == "wall_s":
                out[k] = np.array([p[k] for p in parts])
            else:
                out[k] = np.concatenate([p[k] for p in parts])
    return out


#: per-map arrays of a chunk that are not metrics (``start`` / ``goal`` are ``(maps, 2)``,
#: which a sweep of two combinations would otherwise take for a metric)
PER_MAP = ("map_index", "start", "goal", "placed", "wall_s")


def metric_names(part: dict, n_combos: int) -> list[str]:
    """The metrics of a chunk (or of :func:`load_results`): its ``(maps, combinations)`` arrays."""
    return [
        k
        for k, v in part.items()
        if k not in PER_MAP and isinstance(v, np.ndarray) and v.ndim == 2 and v.shape[1] == n_combos
    ]


def write_csv(source: str | os.PathLike | dict, path: str) -> int:
    """Long-format CSV, one row per (map, parameter combination).

    Each row holds the :data:`PROVENANCE` columns (kind, generator and its parameters, size,
    density, seed, jax and jaxplan versions, the kernels that ran: native or jax),
    ``map_index``, the combination's parameters and the metrics, so a row read alone says
    how to regenerate its map and rerun it.

    Args:
        source: a sweep folder (streamed chunk by chunk, memory bounded) or a dict from
            :func:`load_results`.
        path: the CSV file to write.

    Returns:
        The number of rows written.
    """
    if isinstance(source, (str, os.PathLike)):
        manifest = read_manifest(str(source))
        parts = (dict(np.load(os.path.join(source, f))) for f in _chunk_files(str(source)))
    else:
        manifest = source["manifest"]
        parts = iter([source])
    combos = manifest["combos"]
    const = list(provenance(manifest).values())
    names = list(combos[0]) if combos else []
    rows = 0
    with open(path, "w", newline="") as fh:
        wr = csv.writer(fh)
        header = None
        for part in parts:
            metrics = metric_names(part, len(combos))
            if header is None:
                header = metrics
                wr.writerow([*PROVENANCE, "map_index", *names, *_with_status_names(metrics)])
            for i, mi in enumerate(part.get("map_index", [])):
                for j, c in enumerate(combos):
                    values = []
                    for m in header:
                        v = part[m][i, j].item()
                        values += [v, _STATUS_NAMES[v]] if _is_status(m) else [v]
                    wr.writerow([*const, int(mi), *[c[n] for n in names], *values])
                    rows += 1
    return rows


_STATUS_NAMES = tuple(s.name for s in sorted(Status))  # by code: the codes are 0, 1, ...


def _is_status(metric: str) -> bool:
    """``status``, ``rollout_status``, ``search_status``: codes that get a name column."""
    return metric == "status" or metric.endswith("_status")


def _with_status_names(metrics: list[str]) -> list[str]:
    """The metric columns with ``<status>_name`` after each status code column."""
    out = []
    for m in metrics:
        out += [m, f"{m}_name"] if _is_status(m) else [m]
    return out


def load_frame(out_dir: str) -> pandas.DataFrame:
    """A sweep folder as a pandas DataFrame (the ``analysis`` extra:
    ``pip install "jaxplan[analysis]"``).

    Args:
        out_dir: the sweep folder.

    Returns:
        One row per (map, combination), the columns of :func:`write_csv`.
    """
    from jaxplan._optional import require

    pd = require("pandas", "sweep tables as DataFrames")
    res = load_results(str(out_dir))
    manifest, combos = res["manifest"], res["combos"]
    n = len(res.get("map_index", []))
    cols: dict = {k: np.repeat(v, n * len(combos)) for k, v in provenance(manifest).items()}
    cols["map_index"] = np.repeat(np.asarray(res.get("map_index", []), np.int64), len(combos))
    for name in combos[0] if combos else []:
        cols[name] = np.tile(np.array([c[name] for c in combos]), n)
    for k in metric_names(res, len(combos)):
        cols[k] = res[k].reshape(-1)
        if _is_status(k):  # the code's name, as a categorical of every status
            cols[f"{k}_name"] = pd.Categorical.from_codes(cols[k], categories=_STATUS_NAMES)
    return pd.DataFrame(cols)


__all__ = [
    "CHUNK_QUANTUM",
    "MAX_RUNS_PER_CHUNK",
    "ChunkFailedError",
    "SweepSpec",
    "check",
    "chunk_fn",
    "compiled_bytes",
    "failed_chunks",
    "PROVENANCE",
    "load_frame",
    "load_results",
    "metric_names",
    "provenance",
    "my_chunks",
    "plan_chunk",
    "problems_for",
    "read_manifest",
    "run_sweep",
    "write_csv",
]
