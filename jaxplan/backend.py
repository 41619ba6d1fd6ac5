"""Which implementation runs: one decision, in one place, for every native kernel.

jaxplan has two implementations of its hot loops, the exact A* search, the APF / hybrid
rollouts and the fusion's concave closing and path stage: the JAX one (any device: CPU, GPU, TPU) and a
native C++ kernel (CPU only, :mod:`jaxplan.native`). Both run one model and give the same
results bit for bit (tested).
Every config names the choice the same way, a ``backend`` field with the values of
:data:`BACKENDS`:

* ``"auto"`` (the default everywhere): the native kernel when JAX's default backend is the
  CPU and the kernel library is installed, else JAX. On a CPU without the library it warns
  once per kernel and process, except in a deliberate pure-JAX install
  (:func:`jaxplan.native.pure_install`);
* ``"native"``: the kernel or an error saying why it cannot run;
* ``"jax"``: the JAX implementation.

:class:`jaxplan.SearchConfig` and :class:`jaxplan.APFConfig` each have one;
:class:`jaxplan.HybridConfig`'s ``backend`` is the fusion's, for both stages (the concave
closing, the search and the path stage of its pre-rollout stage, and the rollouts, whose ``apf`` config may
still pick another one). :func:`resolve` makes the decision, logs it once on the ``jaxplan``
logger, and :func:`resolved` says what was chosen so far in this process; sweeps record it
in their manifest.

>>> resolve("jax", kernel="APF")
'jax'
"""

from __future__ import annotations

import logging
import warnings
from typing import NamedTuple

from jaxplan import native as _native
from jaxplan._checks import check_choice

BACKENDS = ("auto", "native", "jax")
"""The values of every config's ``backend`` field: ``"auto"`` picks the native kernel when
JAX runs on the CPU and the library is built, else the JAX code."""
KERNELS = ("A*", "APF", "closing", "trajectory")
"""The kernels a backend is resolved for (the names in messages and in :func:`resolved`):
the exact A* search, the APF / hybrid rollouts, the concave closing of the fusion's search
map (:func:`jaxplan.grid.closed_map`) and the fusion's pruning, smoothing and trajectory points
(:func:`jaxplan.path.path_stage`); the last two follow ``HybridConfig.backend`` as the
search does."""

_log = logging.getLogger("jaxplan")
_said: set[tuple[str, str, str]] = set()  # (kernel, requested, chosen) already logged / warned
_chosen: dict[str, str] = {}  # kernel -> what its last resolution chose


def check(backend: str) -> str:
    """``backend`` if it is one of :data:`BACKENDS`, else ``ValueError``."""
    return check_choice(backend, BACKENDS, "backend")


def resolve(backend: str = "auto", kernel: str = "A*", platform: str | None = None) -> str:
    """``"native"`` or ``"jax"``: the implementation of ``kernel`` (one of :data:`KERNELS`) that
    ``backend`` selects on ``platform`` (default: JAX's default backend).

    Raises ``ValueError`` for an unknown backend or ``backend="native"`` off the CPU, and
    :class:`jaxplan.native.NativeUnavailableError` for ``backend="native"`` without the library.
    """
    check(backend)
    if kernel not in KERNELS:
        raise ValueError(f"kernel must be one of {KERNELS}, got {kernel!r}")
    if backend == "jax":
        return _note(kernel, backend, "jax", "asked for")
    if platform is None:
        import jax

        platform = jax.default_backend()
    if platform != "cpu":
        if backend == "native":
            raise ValueError(f"backend='native' runs on the CPU only (the default backend is {platform!r})")
        return _note(kernel, backend, "jax", f"the default backend is {platform}")
    ok, info = _native.availability()
    if ok:
        return _note(kernel, backend, "native", info)
    if backend == "native":
        raise _native.NativeUnavailableError(f"the native {kernel} kernel is not available: {info}")
    if _native.pure_install():  # no kernels on purpose: nothing to warn about
        return _note(kernel, backend, "jax", info)
    if (kernel, "auto", "jax-fallback") not in _said:
        _said.add((kernel, "auto", "jax-fallback"))
        what = {"A*": "search", "APF": "engine"}.get(kernel, kernel)
        warnings.warn(
            f"jaxplan: native {kernel} kernel unavailable ({info}); backend='auto' uses the JAX {what}",
            RuntimeWarning,
            stacklevel=3,
        )
    return _note(kernel, backend, "jax", info)


class Support(NamedTuple):
    """Whether a kernel can run one call, as its wrapper's ``supports`` says (static: from the
    call's configuration and shapes, never from array values)."""

    ok: bool = True
    why: str = ""  # what the kernel cannot take, when not ok ("9 moving obstacles (at most 8)")


SUPPORTED = Support()
"""A call every kernel runs (the default of :func:`pick`)."""


def pick(backend: str, kernel: str, support: Support = SUPPORTED, platform: str | None = None) -> str:
    """``"native"`` or ``"jax"``: the implementation one call runs, the one decision every
    public function makes. :func:`resolve` picks for ``backend`` and ``kernel``; where it
    picks the kernel but the kernel's wrapper says it cannot take this call (``support``,
    from the wrapper's ``supports``), ``"auto"`` falls back to JAX and ``"native"`` raises.

    Args:
        backend: ``"auto"``, ``"native"`` or ``"jax"`` (:data:`BACKENDS`).
        kernel: one of :data:`KERNELS`.
        support: what the kernel's ``supports`` says of this call.
        platform: the JAX platform the call runs on (default: JAX's default backend).

    Returns:
        ``"native"`` or ``"jax"``.

    Raises:
        ValueError: an unknown backend, ``backend="native"`` off the CPU, or ``"native"`` for a
            call the kernel cannot take.

    >>> pick("auto", "A*", Support(False, "mode 'band' (it runs mode 'exact')"))
    'jax'
    """
    chosen = resolve(backend, kernel, platform)
    if chosen == "native" and not support.ok:
        if backend == "native":
            raise ValueError(
                f"backend='native': the {kernel} kernel cannot run {support.why}; use backend='jax'"
            )
        return _note(kernel, backend, "jax", f"the kernel cannot run {support.why}")
    return chosen


def _note(kernel: str, requested: str, chosen: str, why: str) -> str:
    _chosen[kernel] = chosen
    if (kernel, requested, chosen) not in _said:
        _said.add((kernel, requested, chosen))
        _log.info("jaxplan %s: backend=%r -> %s (%s)", kernel, requested, chosen, why)
    return chosen


def describe(backend: str = "auto", platform: str | None = None) -> dict[str, str]:
    """What ``backend`` selects for each kernel here: ``{"search": ..., "rollouts": ...}``.

    >>> describe("jax")
    {'search': 'jax', 'rollouts': 'jax'}
    """
    return {"search": resolve(backend, "A*", platform), "rollouts": resolve(backend, "APF", platform)}


def library() -> tuple[bool, str]:
    """Whether the native kernels' library loads here, and its path or why not
    (:func:`jaxplan.native.availability`): what a cache of compiled programs keys on, since
    a program calls the library's kernels where it loaded.

    Returns:
        ``(True, path)`` or ``(False, reason)``.
    """
    return _native.availability()


def resolved() -> dict[str, str]:
    """The implementation each kernel's latest resolution in this process chose (``{}``
    before any), e.g. ``{"A*": "native", "APF": "native"}``."""
    return dict(_chosen)


__all__ = [
    "BACKENDS",
    "KERNELS",
    "SUPPORTED",
    "Support",
    "check",
    "describe",
    "library",
    "pick",
    "resolve",
    "resolved",
]
