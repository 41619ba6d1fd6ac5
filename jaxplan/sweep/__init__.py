"""Parameter sweeps: the spec and its maps, the chunked resumable runner, the sweep folder and
its export, the command (``jaxplan sweep``), and the replay of one row (``jaxplan replay``):
over thousands of random maps, chunked, resumable, in bounded memory.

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

Memory. A chunk holds at most ``2**16`` runs, fewer if the memory budget
(``memory_gib``, default 2) asks: the compiled chunk's own estimate (XLA's
``memory_analysis``: arguments, outputs and temporaries) must fit in half the budget, the
other half being left to the process (JAX, NumPy, the compiler). Several local devices (e.g. ``--xla_force_host_platform_device_count``
on a multi-core CPU) each take whole chunks, dispatched side by side. Several processes split
the chunks (``--coordinator``, ``--num-processes``, ``--process-id``: :func:`main`).

The names below are loaded on first use (PEP 562), so that :func:`main` can join a process
group before the planners are imported: some of their modules hold JAX constants, which
start the XLA backend.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from jaxplan.sweep._distributed import ProcessGroup, join, missing_chunks, wait_for_chunks
    from jaxplan.sweep._kinds import (
        COST_DEFAULTS,
        COST_FIELDS,
        KINDS,
        Kind,
        check_spec,
        get_kind,
        sweep_costs,
    )
    from jaxplan.sweep._replay import Replay, animate, draw, replay, replay_rows, rerun_row, summary
    from jaxplan.sweep._runner import ChunkFailedError, chunk_fn, failed_chunks, run_sweep
    from jaxplan.sweep._spec import SweepSpec, check, check_generator, problems_for
    from jaxplan.sweep._store import load_frame, load_results, provenance, read_manifest, write_csv

#: exported name -> the module that defines it
_LAZY = {
    **dict.fromkeys(
        (
            "COST_DEFAULTS",
            "COST_FIELDS",
            "KINDS",
            "MAX_INFLATION",
            "Kind",
            "check_spec",
            "get_kind",
            "sweep_costs",
        ),
        "jaxplan.sweep._kinds",
    ),
    **dict.fromkeys(("ChunkFailedError", "chunk_fn", "failed_chunks", "run_sweep"), "jaxplan.sweep._runner"),
    **dict.fromkeys(("SweepSpec", "check", "check_generator", "problems_for"), "jaxplan.sweep._spec"),
    **dict.fromkeys(
        ("load_frame", "load_results", "provenance", "read_manifest", "write_csv"), "jaxplan.sweep._store"
    ),
    **dict.fromkeys(
        ("ProcessGroup", "join", "missing_chunks", "wait_for_chunks"), "jaxplan.sweep._distributed"
    ),
    **dict.fromkeys(
        ("Replay", "animate", "draw", "replay", "replay_rows", "rerun_row", "summary"),
        "jaxplan.sweep._replay",
    ),
}

__all__ = [
    "COST_DEFAULTS",
    "COST_FIELDS",
    "KINDS",
    "animate",
    "check",
    "check_generator",
    "check_spec",
    "chunk_fn",
    "ChunkFailedError",
    "draw",
    "failed_chunks",
    "get_kind",
    "join",
    "Kind",
    "load_frame",
    "load_results",
    "main",
    "MAX_INFLATION",
    "missing_chunks",
    "problems_for",
    "ProcessGroup",
    "provenance",
    "read_manifest",
    "replay",
    "Replay",
    "replay_rows",
    "rerun_row",
    "run_sweep",
    "summary",
    "SweepSpec",
    "sweep_costs",
    "wait_for_chunks",
    "write_csv",
]


def __getattr__(name: str):
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'jaxplan.sweep' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


def main(argv: list[str] | None = None) -> int:
    """``jaxplan sweep`` (see :mod:`jaxplan.sweep`).

    Joins the process group first (``--coordinator``, ``--num-processes``, ``--process-id``
    or their environment variables), before anything starts JAX's backend.

    Args:
        argv: the command's arguments (default ``sys.argv[1:]``).

    Returns:
        The exit status: 0 done, 1 chunks missing (process 0), 2 a bad option.
    """
    from jaxplan.sweep import _distributed as distributed

    distributed.join_from_argv(argv)
    from jaxplan.sweep._command import main as _main

    return _main(argv)
