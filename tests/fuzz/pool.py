"""The parent's side: fuzz cases run in a child process, a crash or a hang caught.

A :class:`Child` keeps one child (``tests/fuzz/child.py --serve``) for many cases: it imports
jax and compiles each program once. If the child dies by a signal, exits, or does not answer
within ``timeout`` seconds, the case it was running is saved under ``crash_dir`` with a
one-line command that replays it, the case is optionally cut down to the fewest lanes that
still crash (each try in a fresh child), and the next case gets a fresh child.
"""

from __future__ import annotations

import hashlib
import os
import select
import shlex
import signal
import struct
import subprocess
import sys
import tempfile
import time

from fuzz import case as fcase
from fuzz.child import write

CHILD = os.path.join(os.path.dirname(os.path.abspath(__file__)), "child.py")
ROOT = os.path.dirname(os.path.dirname(os.path.dirname(CHILD)))
CRASH_DIR = os.path.join(ROOT, "build", "fuzz-crashes")


def replay_command(*paths: str) -> str:
    """The one line that replays saved cases in one process, in order (with the library and
    the environment the run had)."""
    env = ""
    for name in ("JAXPLAN_NATIVE_LIB", "JAXPLAN_NATIVE_SIMD", "LD_PRELOAD"):
        if os.environ.get(name):
            env += f"{name}={shlex.quote(os.environ[name])} "
    files = " ".join(shlex.quote(os.path.relpath(p, os.getcwd())) for p in paths)
    return f"{env}{shlex.quote(os.path.relpath(sys.executable, os.getcwd()))} {shlex.quote(os.path.relpath(CHILD, os.getcwd()))} {files}"


def _digest(c: fcase.Case) -> str:
    h = hashlib.sha1(c.kernel.encode() + repr(c.config).encode())
    for k in sorted(c.arrays):
        h.update(k.encode() + c.arrays[k].tobytes())
    return h.hexdigest()[:10]


def _save(c: fcase.Case, tag: str, crash_dir: str, before: fcase.Case | None = None) -> list[str]:
    """Save ``c`` (and the case run before it, if it matters) under ``crash_dir``: the paths,
    in the order to replay them."""
    os.makedirs(crash_dir, exist_ok=True)
    name = f"{c.kernel}-{tag}-{_digest(c)}"
    paths = []
    if before is not None:
        paths.append(fcase.save(before, os.path.join(crash_dir, f"{name}.before.npz")))
    paths.append(fcase.save(c, os.path.join(crash_dir, f"{name}.npz")))
    return paths


class Child:
    """One child at a time; :meth:`run` a case, get its report (``crash`` set if it died)."""

    def __init__(self, crash_dir: str = CRASH_DIR, timeout: float = 600.0, minimise: bool = False):
        self.crash_dir = crash_dir
        self.timeout = timeout
        self.minimise = minimise
        self.proc = None
        self.starts = 0
        self.previous = None  # the case the current child ran before (state a kernel kept)

    def _start(self):
        self.log = tempfile.TemporaryFile()
        self.proc = subprocess.Popen(
            [sys.executable, CHILD, "--serve"], stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=self.log
        )
        self.starts += 1
        ready = self._recv(self.timeout)
        if not isinstance(ready, dict) or "ready" not in ready:
            raise RuntimeError(f"the fuzz child did not start: {self._death()} {self._tail()}")

    def _recv(self, timeout):
        """The next message, or None if the child died (``self.timed_out`` False) or did not
        answer in time (True)."""
        self.timed_out = False
        out = self.proc.stdout
        deadline = time.monotonic() + timeout
        buf = b""
        need = 8
        size = None
        while len(buf) < need:
            left = deadline - time.monotonic()
            if left <= 0:
                self.timed_out = True
                return None
            r, _, _ = select.select([out], [], [], min(left, 5.0))
            if not r:
                continue
            chunk = os.read(out.fileno(), max(need - len(buf), 1 << 16))
            if not chunk:
                return None
            buf += chunk
            if size is None and len(buf) >= 8:
                (size,) = struct.unpack("<Q", buf[:8])
                need = 8 + size
        import pickle

        return pickle.loads(buf[8:need])

    def _tail(self, n=3000) -> str:
        self.log.seek(0)
        return self.log.read().decode(errors="replace")[-n:]

    def _death(self) -> str:
        """Why the child is gone (it is killed if it still runs after a timeout: a hang)."""
        if not self.timed_out:
            try:
                self.proc.wait(30)  # its output closed: it is ending
            except subprocess.TimeoutExpired:
                pass
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()
            return "hang (killed after the timeout)"
        rc = self.proc.returncode
        if rc < 0:
            return signal.Signals(-rc).name
        return f"exit status {rc}"

    def close(self):
        if self.proc is not None and self.proc.poll() is None:
            self.proc.stdin.close()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self.proc = None

    def _attempt(self, c, op="run", before=None):
        if self.proc is None or self.proc.poll() is not None:
            self._start()
            if before is not None:  # the case run before, in the fresh child first
                self._attempt(before, op)
        try:
            write(self.proc.stdin, (op, c))
        except BrokenPipeError:
            pass
        rep = self._recv(self.timeout)
        if rep is None:
            why, tail = self._death(), self._tail()
            self.proc = None
            return None, why, tail
        return rep, None, None

    def run(self, c: fcase.Case, op: str = "run") -> dict:
        """The report of case ``c``; a crash or a hang saves it and sets ``crash``, ``path``
        and ``replay`` in the report."""
        previous, self.previous = self.previous, c
        fresh = self.proc is None or self.proc.poll() is not None
        rep, why, tail = self._attempt(c, op)
        if rep is not None:
            if fresh:
                previous = None
            rep["previous"] = previous  # for save_failure: the state a kernel may have kept
            return rep
        self.previous = None
        # alone in a fresh child, or after the case before it (a kernel's kept state)?
        rep, _, _ = self._attempt(c, op)
        before = None
        if rep is not None and previous is not None:
            self.close()
            rep, _, _ = self._attempt(c, op, before=previous)
            before = previous if rep is None else None
        self.close()
        small = self._minimise(c, op, before) if self.minimise and fcase.lanes(c) > 1 else c
        paths = _save(small, why.split()[0].replace("(", ""), self.crash_dir, before)
        return dict(
            kernel=c.kernel,
            lanes=fcase.lanes(c),
            diffs=[],
            crash=why,
            path=paths[-1],
            replay=replay_command(*paths),
            lanes_kept=fcase.lanes(small),
            stderr=tail[-1500:],
        )

    def _minimise(self, c, op, before=None):
        """The fewest lanes of ``c`` that still crash (halving; each try in a fresh child,
        after ``before`` if the crash needs it)."""
        while fcase.lanes(c) > 1:
            n = fcase.lanes(c)
            halves = [list(range(n // 2)), list(range(n // 2, n))]
            for idx in halves:
                part = fcase.take(c, idx)
                self.close()
                rep, _, _ = self._attempt(part, op, before=before)
                self.close()
                if rep is None:
                    c = part
                    break
            else:
                return c  # neither half alone: the lanes crash together
        return c


def failure_text(rep: dict) -> str:
    """A report's failure in a few lines (empty if it passed)."""
    if rep.get("crash"):
        return (
            f"{rep['kernel']}: the child died ({rep['crash']}); the case ({rep['lanes_kept']} of "
            f"{rep['lanes']} lanes) is saved in {rep['path']}\n  replay: {rep['replay']}\n{rep['stderr'][-800:]}"
        )
    if rep.get("error"):
        return f"{rep['kernel']}: {rep['error']}"
    if rep["diffs"]:
        lines = [f"{rep['kernel']}: the backends differ"]
        for d in rep["diffs"][:8]:
            lines.append(
                f"  {d['backend']} {d['field']} lanes {d['lanes'][:10]}: jax {d['jax']} vs {d['other']}"
            )
        if rep.get("replay"):
            lines.append(f"  saved: {rep['path']}\n  replay: {rep['replay']}")
        return "\n".join(lines)
    return ""


def save_failure(c: fcase.Case, rep: dict, crash_dir: str = CRASH_DIR) -> dict:
    """Save a case whose backends differed (or raised) with its replay command into the
    report; the case the child ran before it is saved too and replayed first (a kernel may
    keep state from one call to the next)."""
    if rep.get("crash") or not (rep.get("diffs") or rep.get("error")):
        return rep
    paths = _save(c, "error" if rep.get("error") else "diff", crash_dir, rep.get("previous"))
    return dict(rep, path=paths[-1], replay=replay_command(*paths))
