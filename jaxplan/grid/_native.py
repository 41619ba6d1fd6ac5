"""The concave closing on CPU through the native kernel, inside ``jit`` and ``vmap`` (jax.ffi).

The kernel (``jaxplan/native/close.cc``, loaded by :mod:`jaxplan.native`) computes the mask
of :func:`jaxplan.grid.close_concave`, bit for bit: the same runs peeled in the same order
(closed below, above, right, left, each pass judged on the map as it was when the pass
began), the same protected start and goal, the same sweep count (until a sweep fills
nothing, at most ``max_sweeps``, default ``H + W``). Where the JAX closing is a while loop of
whole-array scans that, under ``vmap``, runs until the slowest map of the batch converges,
the kernel walks each map's runs with plain loops and stops each map on its own; the maps
of a batch are spread over the CPU cores (the lane pool shared with the other kernels).

JAX adaptation. :func:`native_close_concave` is one :func:`jax.ffi.ffi_call` with
``vmap_method="expand_dims"``: under ``vmap`` (nested too) every argument gets a leading
axis, of size 1 where it is not mapped, and the kernel broadcasts those axes itself (one
shared map closed for many starts is passed once). ``max_pocket`` is an input array, so it
may be traced (and mapped) as in the JAX closing; ``max_sweeps`` is static (an attribute).

:func:`closed_map` runs it or the JAX closing, as :func:`jaxplan.backend.pick` decides for
kernel ``"closing"``; :func:`jaxplan.hybrid.prepare` calls it with ``HybridConfig.backend``.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Int, Real

from jaxplan import backend as _backend
from jaxplan import native as _native
from jaxplan.grid._preprocess import close_concave as _jax_close_concave

POCKET_CLIP = 2**30
"""The largest ``max_pocket`` the kernel is given (wider than any run of a map: the same mask
as any larger width)."""


@functools.cache
def _call(shape: tuple[int, ...]):
    """The ``ffi_call`` whose output is the closed map of shape ``(H, W)``."""
    return jax.ffi.ffi_call(
        _native.target("close"), jax.ShapeDtypeStruct(shape, jnp.bool_), vmap_method="expand_dims"
    )


def pocket_limit(max_pocket: Real[ArrayLike, ""] | int) -> Int[Array, ""]:
    """``max_pocket`` as the kernel's int32: the largest integer ``m`` with
    ``length <= max_pocket`` exactly when ``length <= m`` for every run length (a float is
    floored, NaN fills nothing), clipped to ``[-1, POCKET_CLIP]``.

    Args:
        max_pocket: the widest run filled, in cells (an integer or a float, possibly traced).

    Returns:
        ``()`` int32.

    >>> int(pocket_limit(8)), int(pocket_limit(2.5)), int(pocket_limit(float("nan")))
    (8, 2, -1)
    """
    m = jnp.asarray(max_pocket)
    if jnp.issubdtype(m.dtype, jnp.floating):
        m = jnp.where(jnp.isnan(m), -1.0, jnp.clip(jnp.floor(m), -1.0, float(POCKET_CLIP)))
    else:
        m = jnp.clip(m, -1, POCKET_CLIP)
    return m.astype(jnp.int32)


def native_close_concave(
    occ: Bool[Array, "H W"],
    start: Int[Array, "2"],
    goal: Int[Array, "2"],
    *,
    max_pocket: Real[ArrayLike, ""] | int = 8,
    max_sweeps: int | None = None,
) -> Bool[Array, "H W"]:
    """:func:`jaxplan.grid.close_concave` on the native kernel (one map; ``vmap`` it).

    Same arguments, same mask, bit for bit. Needs the kernel library
    (:class:`jaxplan.native.NativeUnavailableError` otherwise) and runs on the CPU.

    Args:
        occ: the map, ``(H, W)`` bool.
        start: ``(2,)`` int start cell (never filled).
        goal: ``(2,)`` int goal cell (never filled).
        max_pocket: widest run that is filled, in cells (may be traced).
        max_sweeps: cap on the sweeps (static; default ``H + W``).

    Returns:
        ``(H, W)`` bool: the map with its pockets filled.

    Raises:
        ValueError: ``occ`` is not a non-empty ``(H, W)`` map, or ``start`` / ``goal`` not
            ``(2,)``.
    """
    _native.ensure_loaded()
    occ = jnp.asarray(occ, bool)
    start = jnp.asarray(start, jnp.int32)
    goal = jnp.asarray(goal, jnp.int32)
    if occ.ndim != 2 or 0 in occ.shape:
        raise ValueError(f"occ must be (H, W) with H, W >= 1, got shape {occ.shape}")
    for name, a in (("start", start), ("goal", goal)):
        if a.shape != (2,):
            raise ValueError(f"{name} must be a (row, col) pair, got shape {a.shape}")
    cap = -1 if max_sweeps is None else int(max_sweeps)
    return _call(tuple(occ.shape))(occ, start, goal, pocket_limit(max_pocket), max_sweeps=np.int64(cap))


def closed_map(
    occ: Bool[Array, "H W"],
    start: Int[ArrayLike, "2"],
    goal: Int[ArrayLike, "2"],
    *,
    max_pocket: Real[ArrayLike, ""] | int = 8,
    backend: str = "auto",
) -> Bool[Array, "H W"]:
    """The concave closing that ``backend`` selects (:func:`jaxplan.backend.pick`, kernel
    ``"closing"``): this module's kernel
    or :func:`jaxplan.grid.close_concave`, the same mask either way.

    Args:
        occ: ``(H, W)`` bool map.
        start: ``(2,)`` start cell (never filled).
        goal: ``(2,)`` goal cell (never filled).
        max_pocket: widest run that is filled, in cells (may be traced).
        backend: ``"auto"``, ``"native"`` or ``"jax"``.

    Returns:
        ``(H, W)`` bool: the map with its pockets filled.
    """
    if _backend.pick(backend, "closing") == "native":
        return native_close_concave(occ, start, goal, max_pocket=max_pocket)
    return _jax_close_concave(occ, start, goal, max_pocket=max_pocket)


__all__ = ["POCKET_CLIP", "closed_map", "native_close_concave", "pocket_limit"]
