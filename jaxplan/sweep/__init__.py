"""Parameter sweeps: spec, chunked resumable runner, storage, CLI (``jaxplan sweep``)."""

from __future__ import annotations

from jaxplan.sweep.kinds import KINDS, Kind, check_spec, get_kind
from jaxplan.sweep.runner import (
    SweepSpec,
    check,
    chunk_fn,
    load_results,
    problems_for,
    read_manifest,
    run_sweep,
    write_csv,
)

__all__ = [
    "KINDS",
    "Kind",
    "SweepSpec",
    "check",
    "check_spec",
    "chunk_fn",
    "get_kind",
    "load_results",
    "main",
    "problems_for",
    "read_manifest",
    "run_sweep",
    "write_csv",
]


def main(argv=None) -> int:
    """``jaxplan sweep`` (see :mod:`jaxplan.sweep.command`)."""
    from jaxplan.sweep.command import main as _main

    return _main(argv)
