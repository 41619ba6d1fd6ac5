"""The child process that runs fuzz cases, and the replay of a saved one.

    python tests/fuzz/child.py build/fuzz-crashes/CASE.npz     # replay: run it here, print the report
    python tests/fuzz/child.py A.before.npz A.npz               # the case after the one run before it

Served by :mod:`fuzz.pool` (``--serve``): it reads cases from its standard input (a length,
then a pickled :class:`~fuzz.case.Case`) and writes each report the same way to the file
descriptor that was its standard output; everything the libraries print goes to standard
error. A crash kills only this process: the parent saves the case it had sent.

The environment is inherited as it is (``$JAXPLAN_NATIVE_LIB``, ``LD_PRELOAD`` of a sanitizer
runtime, ``$JAXPLAN_NATIVE_SIMD``, the compilation cache), so a sanitizer build runs here
unchanged.
"""

from __future__ import annotations

import json
import os
import pickle
import signal
import struct
import sys

_HERE = os.path.dirname(os.path.abspath(__file__))
TESTS = os.path.dirname(_HERE)
if TESTS not in sys.path:  # fuzz.*, and the agreement tests' helpers (backends, test_*_native)
    sys.path.insert(0, TESTS)


def _read(fh):
    head = fh.read(8)
    if len(head) < 8:
        return None
    (n,) = struct.unpack("<Q", head)
    return pickle.loads(fh.read(n))


def write(fh, obj) -> None:
    data = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    fh.write(struct.pack("<Q", len(data)) + data)
    fh.flush()


def serve() -> int:
    out = os.fdopen(os.dup(1), "wb")  # the reports' channel
    os.dup2(2, 1)  # whatever else prints goes to stderr
    inp = sys.stdin.buffer
    write(out, {"ready": os.getpid()})  # jax is imported with the first case (a crash test needs none)
    while True:
        msg = _read(inp)
        if msg is None:
            return 0
        op, payload = msg
        if op == "crash":  # the parent's self-test: die as a kernel would
            os.kill(os.getpid(), signal.SIGSEGV)
        try:
            from fuzz import kernels

            rep = kernels.run(payload, perturb=op == "perturb")
        except Exception as e:  # an error the kernel raised (an FFI error, a ValueError): reported
            rep = dict(kernel=payload.kernel, lanes=0, diffs=[], error=f"{type(e).__name__}: {e}"[:2000])
        write(out, rep)


def replay(paths: list[str]) -> int:
    """Run saved cases in this process, in order; 1 if the backends differ on any."""
    from fuzz import case, kernels

    failed = 0
    for path in paths:
        rep = kernels.run(case.load(path))
        print(path, json.dumps(rep, indent=1, default=str))
        failed |= bool(rep["diffs"])
    return int(failed)


if __name__ == "__main__":
    if sys.argv[1:] == ["--serve"]:
        raise SystemExit(serve())
    if len(sys.argv) < 2:
        raise SystemExit(f"usage: {sys.argv[0]} CASE.npz [CASE.npz ...]  (or --serve)")
    raise SystemExit(replay(sys.argv[1:]))
