"""The native (C++) kernels: where their library lives, and loading it into XLA.

``astar.cc`` (exact A*), ``apf.cc`` (APF / hybrid rollouts), ``close.cc`` (the concave
closing of :func:`jaxplan.grid.close_concave`) and ``trajectory.cc`` (the fusion's pruning,
smoothing and trajectory points, :mod:`jaxplan.path`) are XLA FFI handlers
(``XLA_FFI_DEFINE_HANDLER_SYMBOL``) on one lane pool (``pool.h``). The build backend
(scikit-build-core running ``CMakeLists.txt``, so ``pip install jaxplan``, ``pip install .``
and ``python -m build`` alike) compiles them into ``libjaxplan_native.so`` inside this package;
nothing is compiled or written at run time. ``$JAXPLAN_NATIVE_LIB`` names another copy to load
instead. :func:`availability` loads the library with ``ctypes`` and registers every handler of
:data:`jaxplan.native.layout.HANDLERS` as the CPU custom-call target :func:`target` names, on
first use; importing this module does neither (no side effects on
import). The JAX-facing wrappers, which call them with
:func:`jax.ffi.ffi_call` inside ``jit`` / ``vmap``, are :mod:`jaxplan.search`,
:mod:`jaxplan.apf`, :func:`jaxplan.grid.closed_map` and :func:`jaxplan.path.path_stage`.

The two sides share one layout (:mod:`jaxplan.native.layout`: the header the kernels include
is generated from it), and a library built from another layout is refused at load.

An install built with ``JAXPLAN_PURE_JAX=1`` has no library on purpose (:func:`pure_install`):
``backend="auto"`` then runs the JAX search and engine without a warning.
"""

from __future__ import annotations

import ctypes
import functools
import os
from pathlib import Path

from jaxplan.native import layout

LIB_ENV = "JAXPLAN_NATIVE_LIB"
"""Environment variable naming the library to load instead of the built-in one."""
TARGET_PREFIX = "jaxplan_"
"""The custom-call targets are ``TARGET_PREFIX + kernel`` for every kernel of
:data:`jaxplan.native.layout.HANDLERS` (platform ``"cpu"``)."""
_HANDLERS = tuple((TARGET_PREFIX + kernel, symbol) for kernel, symbol, _ in layout.HANDLERS)


def target(kernel: str) -> str:
    """The custom-call target of ``kernel`` (a name of :data:`jaxplan.native.layout.HANDLERS`:
    ``"astar"``, ``"apf"``, ``"apf_force"``, ``"close"``, ``"trajectory"``, ``"min_clearance"``),
    registered by :func:`availability`.

    >>> target("astar")
    'jaxplan_astar'
    """
    if kernel not in {k for k, _, _ in layout.HANDLERS}:
        raise ValueError(f"no native kernel {kernel!r}: the library has {[k for k, _, _ in layout.HANDLERS]}")
    return TARGET_PREFIX + kernel


_HERE = Path(__file__).resolve().parent
_REGISTERED: list[str] = []  # the library whose handlers are registered (at most one per process)


class NativeUnavailableError(RuntimeError):
    """``backend="native"`` was asked for, but the kernel library cannot be used."""


LIB_NAMES = ("libjaxplan_native.so", "libjaxplan_native.dylib", "jaxplan_native.dll")
"""File names the build gives the library (Linux, macOS, Windows)."""
PURE_ENV = "JAXPLAN_PURE_JAX"
"""Environment variable that builds a deliberate pure-JAX install (see :func:`pure_install`)."""


def library_path() -> Path:
    """The library to load: ``$JAXPLAN_NATIVE_LIB`` if set, else the one the build installed in
    this package (looked up on the package's ``__path__``, which an editable install extends
    with its build tree), else where a wheel would hold it."""
    env = os.environ.get(LIB_ENV)
    if env:
        return Path(env)
    for folder in [*__path__, str(_HERE)]:
        for name in LIB_NAMES:
            candidate = Path(folder, name)
            if candidate.exists():
                return candidate
    return _HERE / LIB_NAMES[0]


@functools.cache
def pure_install() -> bool:
    """True if this jaxplan was installed without the native kernels on purpose
    (``JAXPLAN_PURE_JAX=1 pip install ...``: a pure-Python wheel, ``Root-Is-Purelib: true``).

    A checkout used without installing it, or an install whose library went missing, is not
    one: there ``backend="auto"`` warns that the kernels are missing.
    """
    from importlib import metadata

    try:
        dist = metadata.distribution("jaxplan")
        wheel = dist.read_text("WHEEL") or ""
        installed = Path(str(dist.locate_file("jaxplan/native/__init__.py"))).resolve()
    except Exception:  # no installed distribution, or an unreadable one
        return False
    return "root-is-purelib: true" in wheel.lower() and installed == (_HERE / "__init__.py")


@functools.cache
def _load(path: str) -> str | None:
    """Load and register ``path``; ``None`` on success, else the reason (cached per path)."""
    if not os.path.exists(path):
        if pure_install():
            return f"this is a pure-JAX install (built with {PURE_ENV}=1): it has no native kernels"
        return (
            f"{path} not found: reinstall jaxplan from a wheel, or from source with a C++ compiler "
            "(`pip install --force-reinstall jaxplan`; in a checkout `make install`)"
        )
    if _REGISTERED:
        # one target per process: the library registered first keeps serving it
        return None
    try:
        lib = ctypes.cdll.LoadLibrary(path)
        fns = {target: getattr(lib, symbol) for target, symbol in _HANDLERS}
        built = library_layout(lib)
    except (OSError, AttributeError) as e:
        return f"cannot load {path} (reinstall jaxplan to rebuild it): {e}"
    if built != layout.fingerprint():
        return (
            f"{path} was built from another layout ({built}, this jaxplan has {layout.fingerprint()}): "
            "reinstall jaxplan to rebuild it (in a checkout: make install)"
        )
    import jax

    try:
        for target, fn in fns.items():
            jax.ffi.register_ffi_target(target, jax.ffi.pycapsule(fn), platform="cpu")
    except Exception as e:  # pragma: no cover - an XLA that refuses the target
        return f"cannot register {path} with XLA: {e}"
    _REGISTERED.append(path)
    return None


def library_layout(lib: ctypes.CDLL) -> str:
    """The layout digest a loaded kernel library was built with (``JaxplanLayoutFingerprint``;
    :func:`jaxplan.native.layout.fingerprint` is this package's)."""
    fn = lib.JaxplanLayoutFingerprint
    fn.restype = ctypes.c_char_p
    fn.argtypes = []
    return fn().decode()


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


SIMD_ENV = "JAXPLAN_NATIVE_SIMD"
"""Environment variable: the widest form of the rollout kernel a process may use, read at the
kernel's first call (:func:`rollout_lanes` changes it later): ``0`` steps one problem at a time
(the scalar form) even where the CPU has vector units, ``8`` at most eight (AVX2), ``16`` or
unset (or any other value) the widest form the CPU has. All forms give the same bits."""

ROLLOUT_FORMS = (1, 8, 16)
"""The rollout kernel's forms, by the problems each steps at once per thread: the scalar form,
eight AVX2 lanes, sixteen AVX-512 lanes (F, DQ, BW and VL)."""


def _simd_fn(name: str):
    fn = getattr(ctypes.cdll.LoadLibrary(ensure_loaded()), name)
    fn.restype = ctypes.c_int
    fn.argtypes = [ctypes.c_int] if name == "JaxplanApfSimd" else []
    return fn


def rollout_lanes(simd: bool | int | None = None) -> int:
    """Problems the native rollout kernel steps at once per thread: 16 where the CPU has
    AVX-512 (F, DQ, BW, VL), 8 where it has AVX2, else 1 (chosen at run time; the wheel assumes
    no more than its baseline). Every form gives the same bits; choosing a narrower one is for
    comparisons and benchmarks.

    Args:
        simd: ``False`` forces the scalar kernel for the next calls of this process, ``True``
            allows the widest form again, an integer ``n >= 1`` the widest form of at most ``n``
            lanes (``1``: scalar, ``8``: AVX2 even where AVX-512 is there), ``None`` (default)
            only asks.

    Returns:
        16, 8 or 1, what the next rollout call uses (narrower than asked where the CPU or the
        build lacks the form; :func:`rollout_forms` lists those it has).
    """
    if simd is None:
        want = -1
    elif isinstance(simd, bool):
        want = int(simd)  # the library's codes: 0 scalar, 1 the widest form
    elif isinstance(simd, int) and simd >= 1:
        want = 0 if simd == 1 else simd
    else:
        raise ValueError(f"simd must be None, a bool or an integer >= 1, got {simd!r}")
    return int(_simd_fn("JaxplanApfSimd")(want))


def rollout_forms() -> tuple[int, ...]:
    """The forms of the native rollout kernel this CPU and build can run, by their lanes (a
    subset of :data:`ROLLOUT_FORMS`, the scalar form always): e.g. ``(1, 8, 16)`` on a CPU with
    AVX-512, ``(1, 8)`` on one with AVX2 only."""
    mask = int(_simd_fn("JaxplanApfForms")())
    return tuple(k for k in ROLLOUT_FORMS if mask & k)


__all__ = [
    "LIB_ENV",
    "LIB_NAMES",
    "PURE_ENV",
    "ROLLOUT_FORMS",
    "SIMD_ENV",
    "NativeUnavailableError",
    "availability",
    "ensure_loaded",
    "library_layout",
    "library_path",
    "pure_install",
    "rollout_forms",
    "rollout_lanes",
    "target",
    "TARGET_PREFIX",
]
