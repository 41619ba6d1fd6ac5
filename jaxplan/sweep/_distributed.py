"""Sweeps on several processes and hosts: the process group, the chunk size, the merge.

``jaxplan sweep --coordinator HOST:PORT --num-processes N --process-id I`` (or the
environment variables of :data:`ENV`) runs one share of a sweep; N such processes, on one
host or many, run the whole sweep. The design:

* **What is shared: the output folder.** Every process reads and writes the same folder (a
  shared filesystem across hosts: NFS, Lustre, GPFS). The folder is the only channel that
  carries results: process ``I`` writes the chunks ``i % N == I`` (each ``chunk_XXXXX.npz``
  by an atomic rename, so a chunk is either absent or complete), sharded over *its own*
  devices (``jax.local_devices()``, see :func:`jaxplan.sweep.run_sweep`); no array
  crosses a process boundary and no collective runs.
* **Who writes the manifest, and how the chunk size is agreed.** Process 0 alone plans the
  chunk size (``plan_chunk`` of ``jaxplan/sweep/_runner.py``) and writes ``manifest.json``; every
  other process waits for that file (at most ``--wait`` seconds) and takes its
  ``chunk_maps``; if the folder already has a manifest (a resumed sweep), everyone uses it,
  process 0 included. The manifest is the agreement rather than jax.distributed's key-value
  store or :func:`jax.experimental.multihost_utils.broadcast_one_to_all` because (1) the
  manifest must exist anyway, for the merge, for :func:`~jaxplan.sweep.load_results`
  and for resuming, and one source of truth cannot disagree with itself; (2) a resumed
  sweep, a process that starts late or a rerun with another N reads the same value without
  process 0 running; (3) the broadcast is a cross-process computation (on CPU it needs the
  gloo collectives) and the key-value store is private API. A process never plans a chunk
  size itself unless it is process 0 of a folder without a manifest, so no process writes
  chunks of another size.
* **What jax.distributed does.** With ``--coordinator`` and N > 1, :func:`join` calls
  :func:`jax.distributed.initialize` before anything starts JAX's backend, creates the
  backend while all N processes are connected (so ``jax.process_index()`` and
  ``jax.process_count()`` are right, and every process sees its local devices), then calls
  :func:`jax.distributed.shutdown`, which doubles as a start barrier. It thus checks that N
  processes with distinct ids in ``[0, N)`` exist before any work starts (if they do not all
  connect within ``--wait`` seconds, JAX ends them: an abort, not an exception). It is shut
  down right away because its health checking ends every process when one dies (in JAX
  0.10.2 the survivors abort once the dead one misses its heartbeats, so process 0 could
  not report; and no process outlives process 0, which hosts the service): a sweep keeps
  its finished chunks and resumes instead. Without ``--coordinator`` the N processes
  coordinate through the folder alone (for a SLURM array, whose tasks share no coordinator
  and need not run together).
* **How the merge waits.** After its own chunks, process 0 waits for the others' chunks,
  giving up once ``--wait`` seconds pass without a new chunk appearing (so a slower host
  that keeps producing is waited for, a dead one is not waited for forever). Then it writes
  ``results.csv`` from the complete folder, or lists the missing chunks by process, says how
  to finish them (rerun the same command, with any number of processes) and exits 1. The
  other processes finish their own chunks and exit 0.
* **Resuming.** Finished chunks are never recomputed: a rerun with the same or another N
  (1 included) runs only the missing chunks of its share. The share is ``i % N`` over all
  chunks, finished or not (every process must agree on it without talking), so a rerun
  with another N can leave some processes with nothing to do.

On NFS a new file can take the attribute-cache time (``acdirmax``, up to a minute) to
appear on another host; keep ``--wait`` above it.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from collections.abc import Mapping
from typing import NamedTuple

ENV = {
    "--coordinator": ("JAXPLAN_COORDINATOR",),
    "--num-processes": ("JAXPLAN_NUM_PROCESSES", "SLURM_NTASKS", "OMPI_COMM_WORLD_SIZE", "PMI_SIZE"),
    "--process-id": ("JAXPLAN_PROCESS_ID", "SLURM_PROCID", "OMPI_COMM_WORLD_RANK", "PMI_RANK"),
}
"""Option -> environment variables read (in order) when the option is not given."""
DEFAULT_WAIT = 300.0
"""Seconds to wait for the other processes (to connect, for the manifest, between new chunks)."""
#: seconds between two looks at the folder
POLL_S = 0.25


class ProcessGroup(NamedTuple):
    """This process's place among the processes that share a sweep."""

    process_id: int  # this process, in [0, num_processes)
    num_processes: int  # processes sharing the sweep (1: a plain single-process run)
    coordinator: str | None  # "host:port" of process 0's jax.distributed service, or None
    wait: float  # seconds to wait for the others (see the module docstring)
    source: str  # where the values came from, e.g. "options" or "SLURM_PROCID, SLURM_NTASKS"


def add_options(ap: argparse.ArgumentParser) -> None:
    """The process-group options of ``jaxplan sweep`` (validated by :func:`resolve`)."""
    g = ap.add_argument_group(
        "several processes",
        "Run the sweep as N processes sharing the --out folder (see the documentation, 'Sweeps on several processes'). Unset options are "
        "read from " + "; ".join(f"{o}: {', '.join(v)}" for o, v in ENV.items()) + ".",
    )
    g.add_argument("--coordinator", metavar="HOST:PORT", help="process 0's address for jax.distributed")
    g.add_argument("--num-processes", metavar="N", help="number of processes (default 1)")
    g.add_argument("--process-id", metavar="I", help="this process, 0 .. N-1 (process 0 merges)")
    g.add_argument(
        "--wait",
        metavar="SECONDS",
        help="seconds to wait for the others: to connect, for process 0's manifest, and (process 0) "
        f"for their chunks, giving up after that long without a new one (default {DEFAULT_WAIT:g})",
    )


def _lookup(args, option: str, environ: Mapping[str, str], names=None) -> tuple[str | None, str]:
    """``option``'s value (the command line's, else the first set variable of ``names``,
    default ``ENV[option]``) and how to name it in a message (``--x`` or ``--x (from $VAR)``)."""
    value = getattr(args, option[2:].replace("-", "_"), None)
    if value is not None:
        return value, option
    for var in ENV[option] if names is None else names:
        if environ.get(var, "").strip():
            return environ[var].strip(), f"{option} (from ${var})"
    return None, option


def _int(text: str, name: str, lo: int) -> int:
    try:
        value = int(text)
    except ValueError:
        value = lo - 1
    if value < lo:
        raise ValueError(f"{name} must be an integer >= {lo}, got {text!r}")
    return value


def resolve(args, environ: Mapping[str, str] | None = None) -> ProcessGroup:
    """The process group from parsed options and the environment.

    Raises ``ValueError`` (one line, naming the option and the variable it came from) for a
    bad or inconsistent value. With one process the launchers' rank variables
    (``SLURM_PROCID``, ...) are ignored, so ``--num-processes 1`` runs alone inside a job.
    """
    environ = os.environ if environ is None else environ
    n_text, n_name = _lookup(args, "--num-processes", environ)
    n = 1 if n_text is None else _int(n_text, n_name, 1)
    pid_text, pid_name = _lookup(args, "--process-id", environ, None if n > 1 else ENV["--process-id"][:1])
    if pid_text is None and n > 1:
        raise ValueError(f"--process-id is needed with {n_name} {n} (or set ${ENV['--process-id'][0]})")
    pid = 0 if pid_text is None else _int(pid_text, pid_name, 0)
    if pid >= n:
        if n_text is None:
            raise ValueError(f"{pid_name} {pid} needs --num-processes (or ${ENV['--num-processes'][0]})")
        raise ValueError(f"{pid_name} must be < {n_name} {n}, got {pid}")
    coord, c_name = _lookup(args, "--coordinator", environ)
    if coord is not None:
        host, _, port = coord.rpartition(":")
        if not host or not port.isdigit() or not 1 <= int(port) <= 65535:
            raise ValueError(f"{c_name} must be HOST:PORT with a port in 1..65535, got {coord!r}")
    wait = DEFAULT_WAIT
    if args.wait is not None:
        try:
            wait = float(args.wait)
        except ValueError:
            wait = -1.0
        if not (math.isfinite(wait) and wait >= 0):
            raise ValueError(f"--wait must be a number of seconds >= 0, got {args.wait!r}")
    froms = [name.split("$")[1].rstrip(")") for name in (pid_name, n_name, c_name) if "$" in name]
    return ProcessGroup(pid, n, coord if n > 1 else None, wait, ", ".join(froms) or "options")


_JOINED: ProcessGroup | None = None


def join(group: ProcessGroup) -> None:
    """Initialize jax.distributed for ``group`` (nothing for one process or no coordinator).

    Connects to process 0's coordinator (waiting up to ``group.wait`` seconds for all N
    processes), creates the backend while all are connected, then shuts jax.distributed
    down again (see the module docstring). Raises ``ValueError`` if JAX's backend already
    exists in this process (jax.distributed must come first). Joining twice is a no-op.

    Args:
        group: the process group (from the options and the environment); nothing is done
            when its ``coordinator`` is ``None`` (one process, or a group that coordinates
            through the folder alone) or when this process already joined it.

    Raises:
        ValueError: JAX's backend already started in this process, or this process already
            joined another group.
    """
    global _JOINED
    if group.coordinator is None or _JOINED == group:
        return
    import jax

    fresh = (
        "--coordinator: jax.distributed must start before JAX does; run `jaxplan sweep` in a fresh process"
    )
    if _JOINED is not None:
        raise ValueError(fresh)
    try:
        jax.distributed.initialize(
            coordinator_address=group.coordinator,
            num_processes=group.num_processes,
            process_id=group.process_id,
            initialization_timeout=max(1, math.ceil(group.wait)),
            # every process uses all the devices it sees (JAX would give each SLURM / Open
            # MPI task one GPU); restrict them with CUDA_VISIBLE_DEVICES or JAX_LOCAL_DEVICE_IDS
            cluster_detection_method="deactivate",
        )
    except RuntimeError as e:  # JAX's backend exists already (checked before connecting)
        raise ValueError(fresh) from e
    jax.local_devices()  # the backend, while all processes are connected
    jax.distributed.shutdown()  # waits for all: a start barrier; then independent
    _JOINED = group


class _QuietParser(argparse.ArgumentParser):
    def error(self, message):
        raise ValueError(message)


def join_from_argv(argv) -> None:
    """Join the process group named by a ``jaxplan sweep`` command line, before JAX starts.

    Any problem is left to the full command line parser, which reports it (one line,
    exit 2) and joins again (a no-op once joined).
    """
    ap = _QuietParser(prog="jaxplan sweep", add_help=False)
    add_options(ap)
    try:
        args, _ = ap.parse_known_args(sys.argv[1:] if argv is None else list(argv))
        join(resolve(args))
    except ValueError:
        return


def missing_chunks(out_dir: str, n_chunks: int) -> list[int]:
    """Indices of the chunks not (yet) in ``out_dir`` (one directory listing).

    Args:
        out_dir: the sweep folder (a folder that does not exist has every chunk missing).
        n_chunks: the sweep's number of chunks.

    Returns:
        The indices in ``[0, n_chunks)`` without a ``chunk_XXXXX.npz`` file, ascending.
    """
    from jaxplan.sweep._store import chunk_path

    present = set(os.listdir(out_dir)) if os.path.isdir(out_dir) else set()
    return [i for i in range(n_chunks) if os.path.basename(chunk_path(out_dir, i)) not in present]


def settled_chunks(out_dir: str) -> set[int]:
    """Chunks that will not come: recorded as failed, or left by a process that crashed
    (a ``running_XXXXX.json`` marker whose process died with a crash log), with every other
    chunk of that process's share."""
    from jaxplan.sweep._records import failed_records, running_markers

    out = set(failed_records(out_dir))
    for ci, rec in running_markers(out_dir).items():
        if rec["state"] == "crashed":
            out.add(ci)
            proc = rec.get("process", {})
            if (
                isinstance(proc.get("index"), int)
                and isinstance(proc.get("count"), int)
                and proc["count"] > 0
            ):
                out.update(
                    i for i in range(rec.get("n_chunks", ci + 1)) if i % proc["count"] == proc["index"]
                )
    return out


def wait_for_chunks(
    out_dir: str, n_chunks: int, wait: float, poll: float = POLL_S, quiet: bool = False
) -> list[int]:
    """Wait until every chunk is in ``out_dir`` or ``wait`` seconds pass without a new one;
    returns the chunks still missing (empty: complete). Says so on stderr if it waits. It
    stops early once every missing chunk is one that will not come (:func:`settled_chunks`).

    Args:
        out_dir: the sweep folder.
        n_chunks: the sweep's number of chunks.
        wait: seconds without a new chunk after which it gives up (the clock restarts with
            every chunk that appears).
        poll: seconds between two looks at the folder.
        quiet: do not print the waiting message on stderr.

    Returns:
        The indices of the chunks still missing, ascending (empty: the folder is complete).
    """
    missing = missing_chunks(out_dir, n_chunks)
    if missing and not quiet:
        print(
            f"process 0: waiting for {len(missing)} chunks of the other processes "
            f"(giving up after {wait:g} s without a new one)",
            file=sys.stderr,
        )
    last = time.monotonic()
    while missing:
        if time.monotonic() - last >= wait or set(missing) <= settled_chunks(out_dir):
            break
        time.sleep(poll)
        now = missing_chunks(out_dir, n_chunks)
        if len(now) < len(missing):
            last = time.monotonic()
        missing = now
    return missing


def missing_report(out_dir: str, missing: list[int], n_chunks: int, group: ProcessGroup) -> str:
    """What process 0 prints when chunks are still missing: which, whose, how to finish."""
    lines = [
        f"jaxplan sweep: {len(missing)} of {n_chunks} chunks are missing in {out_dir} after "
        f"{group.wait:g} s without a new chunk:"
    ]
    for p in range(group.num_processes):
        mine = [i for i in missing if i % group.num_processes == p]
        if mine:
            shown = ", ".join(str(i) for i in mine[:12]) + (
                f", ... ({len(mine) - 12} more)" if len(mine) > 12 else ""
            )
            lines.append(f"  process {p} of {group.num_processes}: chunk {shown}")
    if group.source != "options":
        lines.append(f"(the process ids and count came from {group.source})")
    lines += _failure_lines(out_dir, missing)
    lines.append(
        "The finished chunks are kept. To finish the sweep, rerun the same command: with the same "
        "processes (after restarting the ones that died), or as one process (--num-processes 1, "
        "no --coordinator); only the missing chunks are computed."
    )
    return "\n".join(lines)


def _failure_lines(out_dir: str, missing: list[int]) -> list[str]:
    """What the folder says of the missing chunks that failed or whose process died."""
    from jaxplan.sweep._records import FAILED, describe, failed_records, first_line, running_markers

    failed, running = failed_records(out_dir), running_markers(out_dir)
    out = []
    for ci in missing:
        if ci in failed:
            rec = failed[ci]
            out.append(f"  {describe(rec)} failed: {rec.get('error')} ({FAILED.format(ci)})")
        elif ci in running and running[ci]["state"] != "running":
            rec = running[ci]
            proc = rec.get("process", {})
            how = (
                f"died ({first_line(rec['crash'])}; its crash log is {rec.get('crash_log')})"
                if rec["state"] == "crashed"
                else "stopped (killed, out of memory or the host lost: no crash log)"
            )
            out.append(
                f"  {describe(rec)}: process {proc.get('index')} (pid {proc.get('pid')} on "
                f"{proc.get('host')}) {how} while running it"
            )
    if out:
        out.insert(0, "Of those:")
        out.append(
            "A rerun records a crashed chunk in failed_XXXXX.json and skips it, as it skips failed "
            "ones, until that file is deleted (see 'When a chunk fails' in the sweeps guide)."
        )
    return out


__all__ = [
    "DEFAULT_WAIT",
    "ENV",
    "ProcessGroup",
    "add_options",
    "join",
    "join_from_argv",
    "missing_chunks",
    "missing_report",
    "resolve",
    "settled_chunks",
    "wait_for_chunks",
]
