"""What a sweep folder keeps about chunks that did not finish.

* ``running_XXXXX.json``: written (atomically) before a chunk starts, removed once its
  ``chunk_XXXXX.npz`` is written, or when the run stops by an exception (Ctrl-C, memory):
  which chunk, which maps, which process (host, pid, start time) and its crash log. A marker
  left behind by a process that is gone means that process died while running the chunk.
* ``crash_<host>_<pid>_<start>.log``: while a process runs chunks, :mod:`faulthandler` writes there the
  Python traceback of every thread if the process dies of SIGSEGV, SIGBUS, SIGILL, SIGFPE or
  SIGABRT (then the signal ends it as before); removed at the end of a run if empty.
* ``failed_XXXXX.json``: a chunk that failed: an exception from its computation, or a crash (a
  marker whose process is gone and whose crash log is not empty; the log is copied in). Runs
  skip such chunks until the file is deleted.

A marker whose process is gone with an empty crash log (killed, out of memory, the node lost)
is dropped, and the chunk runs again.
"""

from __future__ import annotations

import contextlib
import datetime
import faulthandler
import json
import os
import socket
import sys

RUNNING = "running_{:05d}.json"
FAILED = "failed_{:05d}.json"
#: the most characters of a traceback or crash log kept in a record
MAX_TEXT = 20_000


def running_path(out_dir: str, ci: int) -> str:
    return os.path.join(out_dir, RUNNING.format(ci))


def failed_path(out_dir: str, ci: int) -> str:
    return os.path.join(out_dir, FAILED.format(ci))


def _start_ticks(pid: int) -> int | None:
    """The start time of process ``pid`` in clock ticks since boot (Linux), else None."""
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return int(fh.read().rsplit(")", 1)[1].split()[19])
    except (OSError, IndexError, ValueError):
        return None


def this_process() -> dict:
    """Host, pid and start time of this process (what tells it from a later one of the same pid)."""
    pid = os.getpid()
    return {"host": socket.gethostname(), "pid": pid, "start": _start_ticks(pid)}


def crash_log_name(proc: dict) -> str:
    """``crash_<host>_<pid>_<start>.log``: one name per process, even where pids are reused."""
    host = "".join(c if c.isalnum() or c in "-." else "_" for c in proc["host"])
    return f"crash_{host}_{proc['pid']}_{proc.get('start') or 0}.log"


def alive(proc: dict) -> bool:
    """Whether the process of a record still runs (only known on its own host)."""
    if proc.get("host") != socket.gethostname():
        return False
    pid = proc.get("pid")
    if pid == os.getpid() and proc.get("start") == _start_ticks(pid):
        return False  # this very process: whatever it left is from a run that ended
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OSError, TypeError):
        pass
    start = _start_ticks(pid)
    return start is None or proc.get("start") is None or start == proc["start"]


def write_json(path: str, obj) -> None:
    tmp = f"{path}.{os.getpid()}.tmp"
    with open(tmp, "w") as fh:
        json.dump(obj, fh, indent=1)
    os.replace(tmp, path)


def read_json(path: str) -> dict | None:
    try:
        with open(path) as fh:
            return json.load(fh)
    except (OSError, ValueError):
        return None


def remove(path: str) -> None:
    with contextlib.suppress(FileNotFoundError):
        os.remove(path)


def now() -> str:
    return datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")


def chunk_record(
    ci: int, lo: int, hi: int, lanes: tuple[int, int], n_maps: int, n_chunks: int, proc: dict
) -> dict:
    """What a marker holds: chunk ``ci`` (of ``n_chunks``) computes maps ``lo .. hi - 1``; its
    compiled call has the lanes ``range(*lanes)`` modulo ``n_maps`` (the last chunk repeats
    maps from 0); ``proc``: the process (host, pid, start, its index and the count)."""
    return {
        "chunk": ci,
        "maps": [lo, hi],
        "lanes": list(lanes),
        "n_maps": n_maps,
        "n_chunks": n_chunks,
        "process": proc,
        "crash_log": crash_log_name(proc),
        "started": now(),
    }


def record_failure(out_dir: str, record: dict, error: str, detail: str) -> str:
    """Write ``failed_XXXXX.json`` for a marker's record; returns its path."""
    out = dict(record, error=error, detail=detail[-MAX_TEXT:], failed=now())
    path = failed_path(out_dir, record["chunk"])
    write_json(path, out)
    return path


def _crash_text(out_dir: str, record: dict) -> str:
    try:
        with open(os.path.join(out_dir, record.get("crash_log", "")), errors="replace") as fh:
            return fh.read()
    except OSError:
        return ""


def _listing(out_dir: str, pattern: str) -> dict[int, str]:
    prefix, suffix = pattern.split("{")[0], ".json"
    out = {}
    for name in os.listdir(out_dir) if os.path.isdir(out_dir) else []:
        if name.startswith(prefix) and name.endswith(suffix) and name[len(prefix) : -len(suffix)].isdigit():
            out[int(name[len(prefix) : -len(suffix)])] = os.path.join(out_dir, name)
    return out


def failed_records(out_dir: str) -> dict[int, dict]:
    """Chunk -> its failure record."""
    return {ci: rec for ci, path in _listing(out_dir, FAILED).items() if (rec := read_json(path))}


def running_markers(out_dir: str) -> dict[int, dict]:
    """Chunk -> its marker, with ``state``: ``"running"`` (its process is alive), ``"crashed"``
    (gone, with a crash log) or ``"stopped"`` (gone, no crash log), and ``crash`` (the log)."""
    out = {}
    for ci, path in _listing(out_dir, RUNNING).items():
        rec = read_json(path)
        if rec is None:
            continue
        text = _crash_text(out_dir, rec)
        state = "running" if alive(rec.get("process", {})) else ("crashed" if text.strip() else "stopped")
        out[ci] = dict(rec, state=state, crash=text)
    return out


def describe(rec: dict) -> str:
    """``chunk 3 (maps 24-31)``."""
    lo, hi = rec["maps"]
    return f"chunk {rec['chunk']} (maps {lo}-{hi - 1})"


def first_line(text: str) -> str:
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    return lines[0] if lines else ""


def recover(out_dir: str, chunks, done) -> tuple[set[int], list[str]]:
    """Settle the markers of ``chunks`` left by earlier runs.

    A crashed process's chunk gets its failure record (with the crash log), a stopped one is
    freed to run again; markers of chunks already written are dropped. Returns the chunks
    that another live process is running now, and the lines to tell the user."""
    busy, notes = set(), []
    used_logs = set()
    for ci, rec in running_markers(out_dir).items():
        if ci not in chunks:
            continue
        path = running_path(out_dir, ci)
        if ci in done:
            remove(path)
            continue
        proc = rec.get("process", {})
        where = f"process {proc.get('pid')} on {proc.get('host')}"
        if rec["state"] == "running":
            busy.add(ci)
            notes.append(
                f"{describe(rec)} is being run by {where} (started {rec.get('started')}): left to it"
            )
            continue
        if rec["state"] == "crashed":
            crash = rec.pop("crash")
            rec.pop("state")
            target = record_failure(out_dir, rec, f"the process died: {first_line(crash)}", crash)
            notes.append(
                f"{describe(rec)} was running when {where} died ({first_line(crash)}): recorded in {target}"
            )
            used_logs.add(rec.get("crash_log"))
        else:
            notes.append(
                f"{describe(rec)} was left unfinished by {where} (stopped without a crash: killed, out "
                "of memory or the host lost): running it again"
            )
            used_logs.add(rec.get("crash_log"))  # empty
        remove(path)
    for name in used_logs:
        if name:
            remove(os.path.join(out_dir, name))
    return busy, notes


@contextlib.contextmanager
def crash_log(out_dir: str, proc: dict):
    """Let :mod:`faulthandler` write this process's crash log in ``out_dir`` while the block
    runs (then restore it: on ``sys.__stderr__`` if it was enabled; removing the log if empty)."""
    path = os.path.join(out_dir, crash_log_name(proc))
    try:
        fh = open(path, "w")  # noqa: SIM115 (kept open for the signal handler)
    except OSError:
        yield
        return
    was = faulthandler.is_enabled()
    faulthandler.enable(file=fh, all_threads=True)
    try:
        yield
    finally:
        faulthandler.disable()
        if was:
            with contextlib.suppress(Exception):
                faulthandler.enable(file=sys.__stderr__, all_threads=True)
        fh.close()
        with contextlib.suppress(OSError):
            if os.path.getsize(path) == 0:
                os.remove(path)
