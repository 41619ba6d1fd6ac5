"""The native (C++) kernels: where their library lives, and loading it into XLA.

``astar.cc`` (exact A*) and ``apf.cc`` (APF / hybrid rollouts) beside this file are XLA FFI
handlers (``XLA_FFI_DEFINE_HANDLER_SYMBOL``) on one lane pool (``pool.h``), compiled by
:mod:`jaxplan.native.build` (``python -m jaxplan.native.build``; the Makefile's set-up runs
it after ``pip install``) into ``libjaxplan_native.so`` in this folder, or found
wherever ``$JAXPLAN_NATIVE_LIB`` points. :func:`availability` loads it with ``ctypes`` and
registers its handlers as the CPU custom-call targets :data:`TARGET` and :data:`APF_TARGET`
on first use; importing this module does neither (no side effects on import). The
JAX-facing wrappers, which call them with :func:`jax.ffi.ffi_call` inside ``jit`` / ``vmap``,
are :mod:`jaxplan.search.native` and :mod:`jaxplan.apf.native`.
"""

from __future__ import annotations

import ctypes
import functools
import os
from pathlib import Path

#: Environment variable naming the library to load instead of the built-in one.
LIB_ENV = "JAXPLAN_NATIVE_LIB"
#: Name of the A* custom-call target (platform "cpu").
TARGET = "jaxplan_astar"
#: The handler symbol exported by ``astar.cc``.
SYMBOL = "JaxplanAStar"
#: Name of the APF rollout custom-call target, and the symbol ``apf.cc`` exports.
APF_TARGET = "jaxplan_apf"
APF_SYMBOL = "JaxplanApf"

_HERE = Path(__file__).resolve().parent
_REGISTERED: list[str] = []  # the library registered as TARGET (at most one per process)


class NativeUnavailableError(RuntimeError):
    """``backend="native"`` was asked for, but the kernel library cannot be used."""


def library_path() -> Path:
    """The library to load: ``$JAXPLAN_NATIVE_LIB`` if set, else the one the build writes."""
    env = os.environ.get(LIB_ENV)
    if env:
        return Path(env)
    from jaxplan.native.build import default_output

    return default_output()


@functools.cache
def _load(path: str) -> str | None:
    """Load and register ``path``; ``None`` on success, else the reason (cached per path)."""
    if not os.path.exists(path):
        return f"{path} not found; build it with `python -m jaxplan.native.build`"
    if _REGISTERED:
        # one target per process: the library registered first keeps serving it
        return None
    try:
        lib = ctypes.cdll.LoadLibrary(path)
        fns = {
            target: getattr(lib, symbol) for target, symbol in ((TARGET, SYMBOL), (APF_TARGET, APF_SYMBOL))
        }
    except (OSError, AttributeError) as e:
        return f"cannot load {path} (rebuild it with `python -m jaxplan.native.build --force`): {e}"
    import jax

    try:
        for target, fn in fns.items():
            jax.ffi.register_ffi_target(target, jax.ffi.pycapsule(fn), platform="cpu")
    except Exception as e:  # pragma: no cover - an XLA that refuses the target
        return f"cannot register {path} with XLA: {e}"
    _REGISTERED.append(path)
    return None


def availability() -> tuple[bool, str]:
    """``(True, library path)`` if the kernel is loaded and registered (loading it on the
    first call), else ``(False, reason)``."""
    path = str(library_path())
    reason = _load(path)
    return (True, path) if reason is None else (False, reason)


def ensure_loaded() -> str:
    """The registered library's path; raises :class:`NativeUnavailableError` with the reason."""
    ok, info = availability()
    if not ok:
        raise NativeUnavailableError(f"the native kernels are not available: {info}")
    return info


__all__ = [
    "APF_SYMBOL",
    "APF_TARGET",
    "LIB_ENV",
    "SYMBOL",
    "TARGET",
    "NativeUnavailableError",
    "availability",
    "ensure_loaded",
    "library_path",
]
