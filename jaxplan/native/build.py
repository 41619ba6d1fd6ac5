"""Compile the native kernels (``astar.cc``: exact A*; ``apf.cc``: APF / hybrid rollouts; both
on the lane pool of ``pool.h``) into one shared library beside this file.

``python -m jaxplan.native.build`` (run by ``make install`` / ``make test`` / ``make demo``
after ``pip install``) calls the C++ compiler (``$CXX``, else ``c++`` / ``g++`` / ``clang++``)
with the XLA FFI headers that jaxlib ships (:func:`jax.ffi.include_dir`). It never fails the
set-up: without a compiler it prints one line and exits 0, and ``backend="auto"`` then uses
the JAX search (see :mod:`jaxplan.native`). ``--strict`` makes a failed build exit 1.

Flags: ``-O2 -std=c++17 -fPIC -shared -pthread``, and ``-ffp-contract=off`` so the compiler
never fuses ``w * g + (1 - w) * h`` into an FMA (the A* priorities must round like the JAX
search's, bit for bit; every APF product is rounded on its own too); no ``-ffast-math``, no
``-march=native`` (the library may be copied to another machine of the same architecture).
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
#: The kernel sources compiled into the library, and the header they share.
SOURCES = (HERE / "astar.cc", HERE / "apf.cc")
HEADERS = (HERE / "pool.h", HERE / "status.h")
#: The library's file name (not a Python extension module: loaded with ctypes).
LIB_NAME = "libjaxplan_native.so"
FLAGS = ("-O2", "-std=c++17", "-fPIC", "-shared", "-pthread", "-ffp-contract=off")


def default_output() -> Path:
    return HERE / LIB_NAME


def find_compiler() -> str | None:
    """``$CXX`` if set, else the first of ``c++``, ``g++``, ``clang++`` on the PATH."""
    env = os.environ.get("CXX")
    if env:
        return env
    for name in ("c++", "g++", "clang++"):
        path = shutil.which(name)
        if path:
            return path
    return None


def build(output: Path | None = None, *, force: bool = False, verbose: bool = False) -> Path:
    """Compile :data:`SOURCES` to ``output`` (default :func:`default_output`); skipped when the
    library is newer than every source and header (unless ``force``). Raises ``RuntimeError``
    with the reason when it cannot build."""
    output = default_output() if output is None else Path(output)
    for src in SOURCES + HEADERS:
        if not src.exists():
            raise RuntimeError(f"the kernel source {src} is missing")
    newest = max(src.stat().st_mtime for src in SOURCES + HEADERS)
    if not force and output.exists() and output.stat().st_mtime >= newest:
        return output
    cxx = find_compiler()
    if cxx is None:
        raise RuntimeError("no C++ compiler found (set CXX, or install g++ or clang++)")
    try:
        import jax.ffi

        include = jax.ffi.include_dir()
    except Exception as e:  # pragma: no cover - jaxlib without the FFI headers
        raise RuntimeError(f"the XLA FFI headers of jaxlib are not available: {e}") from e
    if not Path(include, "xla", "ffi", "api", "ffi.h").exists():
        raise RuntimeError(f"the XLA FFI headers are missing from {include}")
    output.parent.mkdir(parents=True, exist_ok=True)
    # compile to a temporary file and rename: a reader never sees a half-written library
    fd, tmp = tempfile.mkstemp(suffix=".so", dir=output.parent)
    os.close(fd)
    cmd = [cxx, *FLAGS, f"-I{include}", *(str(src) for src in SOURCES), "-o", tmp]
    if verbose:
        print(" ".join(cmd), flush=True)
    try:
        try:
            proc = subprocess.run(cmd, capture_output=True, text=True)
        except OSError as e:  # the compiler named by CXX does not exist / cannot run
            raise RuntimeError(f"cannot run {cxx}: {e}") from e
        if proc.returncode != 0:
            tail = (proc.stderr or proc.stdout).strip().splitlines()[-5:]
            raise RuntimeError(f"{Path(cxx).name} failed (exit {proc.returncode}): " + " | ".join(tail))
        os.replace(tmp, output)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return output


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m jaxplan.native.build", description=__doc__.split("\n")[0])
    p.add_argument("--output", default=None, help=f"library path (default: {default_output()})")
    p.add_argument("--force", action="store_true", help="rebuild even if the library is up to date")
    p.add_argument("--strict", action="store_true", help="exit 1 if the build fails")
    p.add_argument("--verbose", action="store_true", help="print the compiler command")
    args = p.parse_args(argv)
    try:
        out = build(args.output, force=args.force, verbose=args.verbose)
    except RuntimeError as e:
        print(f"jaxplan: native kernels not built ({e}); backend='auto' will use JAX", file=sys.stderr)
        return 1 if args.strict else 0
    print(f"jaxplan: native kernels (A*, APF rollouts) {out}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
