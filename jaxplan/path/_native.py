"""The fusion's path stage after the search on CPU through the native kernel (jax.ffi).

The kernel (``jaxplan/native/trajectory.cc``, loaded by :mod:`jaxplan.native`) computes, from
the search map and the A* grid path, what :func:`jaxplan.path.prune_path`,
:func:`jaxplan.path.smooth_path` (modes ``"segmented"`` and ``"none"``) and
:func:`jaxplan.path.resample` compute one after the other, bit for bit: the same key nodes,
the same turns kept sharp, the same trajectory points, length, curvature and overflow flag.
The JAX functions pay for their buffers' capacities under ``vmap`` (the dense curve has
``2 + (P - 2) * samples`` rows for a path capacity ``P``, and the batch's loops run until its
longest path is done); the kernel's work per lane grows with its own path, and the lanes of a
batch are spread over the CPU cores.

:func:`native_min_clearance` gives the least clearance of a trajectory's points
(:func:`jaxplan.metrics.path_metrics`' ``min_clearance``, which :func:`jaxplan.metrics.plan_metrics`
takes from it on the native backend), the same value.

For parameters that :func:`jaxplan.hybrid.prepare` accepts (``clearance < clear_cap``, a
positive finite ``spacing``); others give an ``INVALID_INPUT`` plan whichever stage computes
it, and their buffers may differ.

JAX adaptation. :func:`trajectory` is one :func:`jax.ffi.ffi_call` with
``vmap_method="expand_dims"`` (the kernel broadcasts the unmapped arguments itself, as the
closing's does); ``clearance``, ``trim`` and ``spacing`` may be traced and mapped, the
capacities, ``samples``, ``clear_cap`` and ``mode`` are static.
:func:`path_stage` picks the kernel or the JAX functions for a backend;
:func:`jaxplan.hybrid.prepare` calls it with ``HybridConfig.backend`` (the kernel where
:func:`jaxplan.backend.pick` picks it for kernel ``"trajectory"``).
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Float, Int

from jaxplan import backend as _backend
from jaxplan import native as _native
from jaxplan.path._clearance import fill_tail
from jaxplan.path._clearance import min_clearance as _jax_min_clearance
from jaxplan.path._prune import PrunedPath, prune_path
from jaxplan.path._smooth import Trajectory, resample, smooth_path

MODES = ("segmented", "none")
"""The smoothing modes of :func:`jaxplan.path.smooth_path` the kernel computes (``"global"``
stays with the JAX code)."""


class PathStage(NamedTuple):
    """What the stage hands to the fusion's rollouts (add leading axes under ``vmap``)."""

    pruned: PrunedPath  # key nodes (P, 2), -1 padded, and their count
    n_sharp: Int[Array, ""]  # (), int32: turns whose curve failed the clearance check
    trajectory: Trajectory  # points (T, 2), count, length, curvature (T,), overflow


def _checked(occ, rows, dtype, name: str, dim: str):
    """``occ`` as a bool ``(H, W)`` map and ``rows`` as ``(dim, 2)`` of ``dtype``, or ValueError."""
    occ = jnp.asarray(occ, bool)
    rows = jnp.asarray(rows, dtype)
    if occ.ndim != 2 or 0 in occ.shape:
        raise ValueError(f"occ must be (H, W) with H, W >= 1, got shape {occ.shape}")
    if rows.ndim != 2 or rows.shape[1] != 2 or rows.shape[0] < 1:
        raise ValueError(f"{name} must be ({dim}, 2) with {dim} >= 1, got shape {rows.shape}")
    return occ, rows


@functools.cache
def _call(p: int, capacity: int):
    s = jax.ShapeDtypeStruct
    out = (
        s((p, 2), jnp.int32),  # key nodes
        s((), jnp.int32),  # n_nodes
        s((capacity, 2), jnp.float32),  # trajectory points
        s((), jnp.int32),  # n_points
        s((), jnp.float32),  # length
        s((capacity,), jnp.float32),  # curvature
        s((), jnp.bool_),  # overflow
        s((), jnp.int32),  # turns kept sharp
    )
    return jax.ffi.ffi_call(_native.target("trajectory"), out, vmap_method="expand_dims")


def trajectory(
    occ: Bool[Array, "H W"],
    path: Int[Array, "P 2"],
    path_len: Int[ArrayLike, ""],
    clearance: Float[ArrayLike, ""] | float,
    trim: Float[ArrayLike, ""] | float,
    spacing: Float[ArrayLike, ""] | float,
    *,
    capacity: int,
    samples: int = 16,
    clear_cap: float | None = None,
    mode: str = "segmented",
    cost: Float[Array, "H W"] | None = None,
    tolerance: Float[ArrayLike, ""] | float = 0.0,
) -> PathStage:
    """Pruning, smoothing and trajectory points of one grid path on the native kernel.

    The results of ``prune_path(occ, path, path_len, clearance, clear_cap)``, then
    ``smooth_path(occ, nodes, n_nodes, clearance, trim, mode=mode, samples=samples,
    clear_cap=clear_cap)`` and ``resample(points, n_points, spacing, capacity)``, bit for bit
    (``vmap`` it), with ``cost`` and ``tolerance`` passed to the first two on a cost map. Needs the kernel library
    (:class:`jaxplan.native.NativeUnavailableError` otherwise) and runs on the CPU.

    Args:
        occ: the search map, ``(H, W)`` bool.
        path: ``(P, 2)`` int grid path, ``-1`` padded (``AStarResult.path``).
        path_len: ``()`` its number of cells.
        clearance: distance shortcuts and curves keep from obstacle squares (may be traced).
        trim: the turn curves' trim (:func:`jaxplan.path.smooth_path`, may be traced).
        spacing: arc length between trajectory points (may be traced).
        capacity: trajectory rows, static.
        samples: points per turn curve, static.
        clear_cap: static bound of the clearance checks, or ``None`` (exact).
        mode: ``"segmented"`` or ``"none"``, static.
        cost: ``(H, W)`` float32 cell costs (:func:`path_stage`), or ``None``.
        tolerance: ``()`` the cost a shortcut or curve may add, as a fraction (may be traced).

    Returns:
        A :class:`PathStage`.

    Raises:
        ValueError: a shape, ``mode``, ``samples`` or ``capacity`` the stage cannot take.
    """
    _native.ensure_loaded()
    if mode not in MODES:
        raise ValueError(f"the native path stage computes modes {MODES}, got {mode!r}")
    if samples < 1 or capacity < 1:
        raise ValueError(f"samples and capacity must be >= 1, got {samples} and {capacity}")
    occ, path = _checked(occ, path, jnp.int32, "path", "P")
    f32 = functools.partial(jnp.asarray, dtype=jnp.float32)
    t = jnp.linspace(0.0, 1.0, samples)  # smooth_path's curve parameters
    if cost is None:
        cost = jnp.zeros((0, 0), jnp.float32)  # a binary map: the kernel reads no costs
    elif jnp.shape(cost) != occ.shape:
        raise ValueError(f"cost must have the map's shape {occ.shape}, got {jnp.shape(cost)}")
    out = _call(path.shape[0], int(capacity))(
        occ,
        path,
        jnp.asarray(path_len, jnp.int32),
        f32(clearance),
        f32(trim),
        f32(spacing),
        t,
        f32(cost),
        f32(tolerance),
        mode=np.int64(MODES.index(mode)),
        clear_cap=np.float32(-1.0 if clear_cap is None else clear_cap),
    )
    nodes, n_nodes, pts, n_pts, length, curv, overflow, n_sharp = out
    return PathStage(PrunedPath(nodes, n_nodes), n_sharp, Trajectory(pts, n_pts, length, curv, overflow))


@functools.cache
def _clearance_call():
    return jax.ffi.ffi_call(
        _native.target("min_clearance"), jax.ShapeDtypeStruct((), jnp.float32), vmap_method="expand_dims"
    )


def native_min_clearance(
    occ: Bool[Array, "H W"],
    points: Float[Array, "N 2"],
    n: Int[ArrayLike, ""],
    clear_cap: float | None = None,
) -> Float[Array, ""]:
    """The least clearance of the first ``n`` points on the native kernel: the
    ``min_clearance`` of :func:`jaxplan.metrics.path_metrics` (``vmap`` it), bit for bit.

    Args:
        occ: the map, ``(H, W)`` bool.
        points: ``(N, 2)`` points (a trajectory; rows past ``n`` repeat row ``n - 1``).
        n: ``()`` the number of valid rows (row 0 counts when ``n < 1``).
        clear_cap: static bound of the clearance, or ``None`` (exact).

    Returns:
        ``()`` float32 distance in cells (``inf`` on an empty map without a cap).

    Raises:
        ValueError: ``occ`` is not ``(H, W)`` or ``points`` not ``(N, 2)``.
    """
    _native.ensure_loaded()
    occ, points = _checked(occ, points, jnp.float32, "points", "N")
    cap = np.float32(-1.0 if clear_cap is None else clear_cap)
    return _clearance_call()(occ, points, jnp.asarray(n, jnp.int32), clear_cap=cap)


def path_stage(
    occ: Bool[Array, "H W"],
    path: Int[Array, "P 2"],
    path_len: Int[ArrayLike, ""],
    clearance: Float[ArrayLike, ""] | float,
    trim: Float[ArrayLike, ""] | float,
    spacing: Float[ArrayLike, ""] | float,
    *,
    capacity: int,
    samples: int = 16,
    clear_cap: float | None = None,
    mode: str = "segmented",
    backend: str = "auto",
    cost: Float[Array, "H W"] | None = None,
    tolerance: Float[ArrayLike, ""] | float = 0.0,
) -> PathStage:
    """The path stage that ``backend`` selects (:func:`jaxplan.backend.pick`): :func:`trajectory` or
    :func:`jaxplan.path.prune_path`, :func:`jaxplan.path.smooth_path` and
    :func:`jaxplan.path.resample`, the same bits either way.

    Args:
        occ: the search map, ``(H, W)`` bool.
        path: ``(P, 2)`` int grid path, ``-1`` padded.
        path_len: ``()`` its number of cells.
        clearance: distance shortcuts and curves keep from obstacle squares (may be traced).
        trim: the turn curves' trim (may be traced).
        spacing: arc length between trajectory points (may be traced).
        capacity: trajectory rows, static.
        samples: points per turn curve, static.
        clear_cap: static bound of the clearance checks, or ``None`` (exact).
        mode: ``"segmented"``, ``"global"`` (the JAX code whatever ``backend``; not on cost
            maps) or ``"none"``.
        backend: ``"auto"``, ``"native"`` or ``"jax"``.
        cost: ``(H, W)`` float32 cell costs (``inf`` lethal, which ``occ`` must hold as
            obstacles; values below ``2**-126`` as ``0``, :func:`jaxplan.grid.cost_inputs`),
            or ``None`` for a binary map: shortcuts and turn curves then cost at most
            ``1 + tolerance`` times what they replace (:func:`jaxplan.path.prune_path`,
            :func:`jaxplan.path.smooth_path`).
        tolerance: ``()`` that fraction (may be traced).

    Returns:
        A :class:`PathStage`.
    """
    kw = dict(samples=samples, clear_cap=clear_cap, mode=mode, cost=cost, tolerance=tolerance)
    if _native_runs(backend, mode):
        return trajectory(occ, path, path_len, clearance, trim, spacing, capacity=capacity, **kw)
    pr = prune_path(occ, path, path_len, clearance, clear_cap, cost=cost, tolerance=tolerance)
    sm = smooth_path(occ, pr.nodes, pr.n_nodes, clearance, trim, **kw)
    return PathStage(pr, sm.n_fallback, resample(sm.points, sm.n_points, spacing, capacity))


def _native_runs(backend: str, mode: str = "segmented") -> bool:
    """Whether the kernel runs a path stage with smoothing ``mode`` (:func:`jaxplan.backend.pick`,
    kernel ``"trajectory"``); ``"global"`` smoothing, which the kernel does not compute, runs
    the JAX code whatever ``backend`` (as documented on :func:`path_stage`)."""
    return mode in MODES and _backend.pick(backend, "trajectory") == "native"


def trajectory_clearance(
    occ: Bool[Array, "H W"],
    points: Float[Array, "N 2"],
    n: Int[ArrayLike, ""],
    clear_cap: float | None = None,
    *,
    backend: str = "auto",
) -> Float[Array, ""]:
    """The least clearance of the first ``n`` points (the ``min_clearance`` of
    :func:`jaxplan.metrics.path_metrics`) on the implementation that ``backend`` selects for
    the path stage (kernel ``"trajectory"``): the native kernel or
    :func:`jaxplan.path.min_clearance`, the same value either way (``vmap`` it).

    Args:
        occ: the map, ``(H, W)`` bool.
        points: ``(N, 2)`` points (a trajectory; rows past ``n`` count as row ``n - 1``).
        n: ``()`` the number of valid rows.
        clear_cap: static bound of the clearance, or ``None`` (exact).
        backend: ``"auto"``, ``"native"`` or ``"jax"`` (:data:`jaxplan.backend.BACKENDS`).

    Returns:
        ``()`` float32 distance in cells.
    """
    if _native_runs(backend):
        return native_min_clearance(occ, points, n, clear_cap)
    return _jax_min_clearance(occ, fill_tail(points, jnp.asarray(n, jnp.int32)), clear_cap)


__all__ = [
    "MODES",
    "PathStage",
    "native_min_clearance",
    "path_stage",
    "trajectory",
    "trajectory_clearance",
]
