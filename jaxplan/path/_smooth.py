"""Bezier smoothing (eq. 13-14) of the key nodes, and the trajectory points at a fixed
arc-length spacing with their Menger curvature."""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import lax
from jax.scipy.special import gammaln, xlogy
from jaxtyping import Array, ArrayLike, Bool, Float, Int

from jaxplan._f32 import menger, norm, prefix_sums, rounded
from jaxplan.path._clearance import _clearances, fill_tail
from jaxplan.path._costs import polyline_cost, segment_cost


class SmoothPath(NamedTuple):
    """A smoothed path as a dense polyline (add a leading axis under ``vmap``)."""

    points: Float[Array, "Q 2"]  # (Q, 2), float32: dense curve points; tail repeats the last point
    n_points: Int[Array, ""]  # (), int32: number of meaningful points (<= Q)
    corner_ok: Bool[Array, "P"]  # (P,), bool: turn at key node i was smoothed (False: kept sharp)
    n_fallback: Int[Array, ""]  # (), int32: turns that failed the clearance check (kept sharp)
    global_ok: Bool[Array, ""]  # (), bool: mode="global" curve passed the check (False otherwise)


class Trajectory(NamedTuple):
    """Trajectory points resampled at a fixed arc-length spacing."""

    points: Float[Array, "T 2"]  # (T, 2), float32: (row, col); tail repeats the last point
    n_points: Int[Array, ""]  # (), int32: number of valid points (start and goal included)
    length: Float[Array, ""]  # (), float32: arc length of the curve that was resampled
    curvature: Float[Array, "T"]  # (T,), float32: Menger curvature per point, 0 at the ends/tail
    overflow: Bool[Array, ""]  # (), bool: needed more than T points (the curve is truncated)


# --------------------------------------------------------------------------------------
# Bezier curves (eq. 13, 14)
# --------------------------------------------------------------------------------------


def bernstein(order: Int[Array, ""], t: Float[Array, "T"], k: int) -> Float[Array, "T K"]:
    """Bernstein weights ``C(n, i) (1 - t)^(n - i) t^i`` for ``i < k`` (0 for ``i > n``).

    Args:
        order: ``()`` the curve's order ``n``.
        t: ``(T,)`` curve parameters in [0, 1].
        k: number of weights, static (the control-point capacity).

    Returns:
        ``(T, k)`` float32 weights.
    """
    nf = jnp.asarray(order, jnp.float32)
    i = jnp.arange(k, dtype=jnp.float32)
    t = jnp.asarray(t, jnp.float32)[:, None]
    valid = i <= nf
    ni = jnp.where(valid, nf - i, 0.0)
    logc = gammaln(nf + 1.0) - gammaln(i + 1.0) - gammaln(ni + 1.0)
    logw = logc + xlogy(i, t) + xlogy(ni, 1.0 - t)
    return jnp.where(valid, jnp.exp(logw), 0.0)


@jax.jit
def bezier(ctrl: Float[Array, "K 2"], n_ctrl: Int[Array, ""], t: Float[Array, "T"]) -> Float[Array, "T 2"]:
    """The n-order Bezier curve of eq. (13), ``B(t) = sum_i C(n, i) (1-t)^(n-i) t^i P_i``.

    ``n = n_ctrl - 1``; rows ``>= n_ctrl`` of ``ctrl`` are ignored (may be traced).

    Args:
        ctrl: ``(K, 2)`` control points.
        n_ctrl: ``()`` the number of valid control points.
        t: ``(T,)`` curve parameters in [0, 1].

    Returns:
        ``(T, 2)`` float32 curve points.

    >>> import jax.numpy as jnp
    >>> ctrl = jnp.array([[0.0, 0.0], [0.0, 2.0], [2.0, 2.0], [9.0, 9.0]])
    >>> bezier(ctrl, jnp.int32(3), jnp.array([0.0, 0.5, 1.0])).round(4).tolist()
    [[0.0, 0.0], [0.5, 1.5], [2.0, 2.0]]
    """
    ctrl = jnp.asarray(ctrl, jnp.float32)
    w = bernstein(jnp.asarray(n_ctrl) - 1, t, ctrl.shape[0])
    return w @ ctrl


def quadratic_bezier(
    p0: Float[Array, "2"], p1: Float[Array, "2"], p2: Float[Array, "2"], t: Float[Array, "T"]
) -> Float[Array, "T 2"]:
    """Eq. (14): ``(1-t)^2 P0 + 2 t (1-t) P1 + t^2 P2`` (``vmap`` it over curves).

    Args:
        p0: ``(2,)`` first control point.
        p1: ``(2,)`` middle control point.
        p2: ``(2,)`` last control point.
        t: ``(T,)`` curve parameters in [0, 1].

    Returns:
        ``(T, 2)`` float32 curve points.
    """
    t = jnp.asarray(t, jnp.float32)[:, None]
    u = 1 - t
    # each term rounded on its own (no fused multiply-add), so the bits do not depend on how
    # XLA fuses the batch this runs in (and the native path kernel computes the same ones)
    return rounded(u * u * p0) + rounded(2 * t * u * p1) + rounded(t * t * p2)


# --------------------------------------------------------------------------------------
# Smoothing
# --------------------------------------------------------------------------------------


def _norms(d: Float[Array, "N 2"]) -> Float[Array, "N"]:
    """:func:`jaxplan._f32.norm` per row (a reduce over the pair runs several times slower on
    XLA's CPU backend, and some XLA versions fuse a multiply-add into it)."""
    return norm(d[:, 0], d[:, 1])


def _gaps(pts: Float[Array, "N 2"]) -> Float[Array, "M"]:
    """Lengths of a polyline's segments (:func:`_norms` of its differences)."""
    return _norms(jnp.diff(pts, axis=0))


def search_right(s: Float[Array, "Q"], q: Float[Array, "T"]) -> Int[Array, "T"]:
    """``numpy.searchsorted(s, q, side="right")`` by one fixed binary search (for a sorted
    ``s`` the same index; for an ``s`` not quite sorted, as prefix sums of non-negative
    values can be by an ulp at a block edge, the same on every device and in the native path
    kernel): ``lo, hi = 0, Q``; ``ceil(log2(Q + 1))`` times ``mid = (lo + hi) // 2`` and
    ``hi = mid`` where ``q < s[mid]`` (``s[min(mid, Q - 1)]``), else ``lo = mid``; ``hi``.

    Args:
        s: ``(Q,)`` float32, non-decreasing.
        q: ``(T,)`` float32 queries.

    Returns:
        ``(T,)`` int32 insertion indices in ``[0, Q]``.

    >>> import jax.numpy as jnp
    >>> search_right(jnp.array([0.0, 1.0, 1.0, 2.0]), jnp.array([-1.0, 1.0, 5.0])).tolist()
    [0, 3, 4]
    """
    n = s.shape[0]
    lo = jnp.zeros(q.shape, jnp.int32)
    hi = jnp.full(q.shape, n, jnp.int32)
    for _ in range(max(1, math.ceil(math.log2(n + 1)))):
        mid = (lo + hi) // 2
        left = q < s[jnp.minimum(mid, n - 1)]
        lo, hi = jnp.where(left, lo, mid), jnp.where(left, mid, hi)
    return hi


def _curve_clear(occ, pts, clearance, cap):
    """All points of a sampled curve have clearance > clearance + half the largest gap."""
    gaps = _gaps(pts)
    margin = 0.5 * jnp.max(gaps, initial=0.0)
    return jnp.all(_clearances(occ, pts, cap) > clearance + margin)


def _curve_cheap(cost, curve, pa, node, pc, factor):
    """The sampled turn curve costs at most ``factor`` times the straight A -> node -> C."""
    straight = segment_cost(cost, pa, node) + segment_cost(cost, node, pc)
    return polyline_cost(cost, curve, curve.shape[0]) <= rounded(factor * straight)


def _segmented(occ, key, n, clearance, trim, samples, cap, cost=None, tolerance=0.0):
    p = key.shape[0]
    i = jnp.arange(p)
    prev = key[jnp.clip(i - 1, 0, p - 1)]
    nxt = key[jnp.clip(i + 1, 0, p - 1)]
    l_in = _norms(key - prev)
    l_out = _norms(nxt - key)
    a_in = jnp.minimum(trim, 0.5 * l_in) / jnp.maximum(l_in, 1e-9)
    a_out = jnp.minimum(trim, 0.5 * l_out) / jnp.maximum(l_out, 1e-9)
    pa = key + rounded(a_in[:, None] * (prev - key))
    pc = key + rounded(a_out[:, None] * (nxt - key))
    t = jnp.linspace(0.0, 1.0, samples)
    curve = jax.vmap(lambda a, b, c: quadratic_bezier(a, b, c, t))(pa, key, pc)  # (P, S, 2)
    # the straight fallback A -> node -> C, sampled with the same number of points
    s2 = 2.0 * t[:, None]
    poly = jnp.where(
        (t < 0.5)[None, :, None],
        pa[:, None] + rounded(s2[None] * (key - pa)[:, None]),
        key[:, None] + rounded((s2[None] - 1.0) * (pc - key)[:, None]),
    )
    interior = (i > 0) & (i < n - 1)

    # only the n - 2 real turns are checked (under vmap: until the longest path is done)
    factor = jnp.float32(1.0) + jnp.asarray(tolerance, jnp.float32)

    def check(c):
        j, ok = c
        ok_j = _curve_clear(occ, curve[j], clearance, cap)
        if cost is not None:
            ok_j = ok_j & _curve_cheap(cost, curve[j], pa[j], key[j], pc[j], factor)
        return j + 1, ok.at[j].set(ok_j)

    _, ok = lax.while_loop(lambda c: c[0] < n - 1, check, (jnp.int32(1), jnp.zeros((p,), bool)))
    ok = ok & interior
    body = jnp.where(ok[:, None, None], curve, poly)
    body = jnp.where(interior[:, None, None], body, key[:, None, :])  # ends / padding: a point
    dense = jnp.concatenate([key[:1], body[1:-1].reshape(-1, 2), key[-1:]], axis=0)
    n_dense = 2 + jnp.maximum(n - 2, 0) * samples
    n_fail = jnp.sum(interior & ~ok).astype(jnp.int32)
    return dense, n_dense.astype(jnp.int32), ok, n_fail


def smooth_path(
    occ: Bool[Array, "H W"],
    nodes: Int[Array, "P 2"],
    n_nodes: Int[Array, ""],
    clearance: Float[ArrayLike, ""] | float = 0.0,
    trim: Float[ArrayLike, ""] | float = 2.0,
    *,
    mode: str = "segmented",
    samples: int = 16,
    clear_cap: float | None = None,
    cost: Float[Array, "H W"] | None = None,
    tolerance: Float[ArrayLike, ""] | float = 0.0,
) -> SmoothPath:
    """Smooth key nodes into a dense polyline (see the module docstring for the checks).

    On a cost map (``cost``) a turn's curve must also cost no more than ``1 + tolerance``
    times the straight ``A -> node -> C`` it replaces: the integrated cost of the polyline
    through its samples (:func:`polyline_cost`, which measures steps up to a cell in each
    axis: a turn whose samples lie further apart stays sharp) against that of the two
    straight legs (:func:`segment_cost`).

    Args:
      occ: ``bool[H, W]`` map whose obstacle squares the curve must keep clear of.
      nodes: ``(P, 2)`` key nodes (e.g. :func:`prune_path`), ``-1`` padded.
      n_nodes: ``()`` the number of valid nodes.
      clearance: required distance from every obstacle square (traced).
      trim: turn curves start and end ``min(trim, half the segment)`` from the node (traced).
      mode: ``"segmented"`` (default), ``"global"`` (one n-order curve, eq. 13; falls back to
        segmented if it fails the check) or ``"none"`` (the polyline itself), static.
      samples: points per turn curve (static), also the clearance sampling density; the
        global curve uses ``samples * P`` points.
      clear_cap: static bound of the clearance checks (:func:`point_clearance` ``cap``):
        ``None`` checks against every cell of the map; a number only within that distance,
        which gives the same answer whenever ``clearance + trim / (samples - 1)`` (the
        threshold plus the largest half gap between samples) is below it, and otherwise
        keeps the turn sharp (never accepts a curve the exact check would refuse).
      cost: ``(H, W)`` float32 cell costs (``inf`` lethal, which ``occ`` must hold as
        obstacles), or ``None`` for a binary map; modes ``"segmented"`` and ``"none"``.
      tolerance: ``()`` the cost a turn's curve may add, as a fraction of what it replaces.

    Returns:
      :class:`SmoothPath` with ``Q = 2 + (P - 2) * samples`` points.

    Example:
      >>> import jax.numpy as jnp  # doctest: +SLOW
      >>> occ = jnp.zeros((5, 5), bool)
      >>> nodes = jnp.array([[0, 0], [0, 4], [4, 4]])
      >>> sp = smooth_path(occ, nodes, jnp.int32(3), samples=5)
      >>> sp.points.shape, int(sp.n_points), int(sp.n_fallback)
      ((7, 2), 7, 0)
    """
    if mode not in ("segmented", "global", "none"):
        raise ValueError(f"mode must be 'segmented', 'global' or 'none', got {mode!r}")
    if cost is not None and mode == "global":
        raise ValueError("the global curve is not checked against costs: use mode 'segmented' on cost maps")
    occ = jnp.asarray(occ, bool)
    n = jnp.asarray(n_nodes, jnp.int32)
    key = fill_tail(nodes, n)
    p = key.shape[0]
    clearance = jnp.asarray(clearance, jnp.float32)
    trim = jnp.asarray(trim, jnp.float32)
    if mode == "none":
        q = 2 + max(p - 2, 0) * samples
        dense = jnp.concatenate([key, jnp.broadcast_to(key[-1:], (q - p, 2))], axis=0)
        no = jnp.zeros((p,), bool)
        return SmoothPath(fill_tail(dense, n), n, no, jnp.int32(0), jnp.bool_(False))
    if cost is not None:
        cost = jnp.asarray(cost, jnp.float32)
    dense, n_dense, ok, n_fail = _segmented(occ, key, n, clearance, trim, samples, clear_cap, cost, tolerance)
    if mode == "segmented":
        return SmoothPath(fill_tail(dense, n_dense), n_dense, ok, n_fail, jnp.bool_(False))
    q = dense.shape[0]
    t = jnp.linspace(0.0, 1.0, q)
    g = bezier(key, n, t)
    g_ok = _curve_clear(occ, g, clearance, clear_cap) & (n >= 2)
    pts = jnp.where(g_ok, g, fill_tail(dense, n_dense))
    return SmoothPath(
        pts,
        jnp.where(g_ok, q, n_dense).astype(jnp.int32),
        jnp.where(g_ok, jnp.ones_like(ok), ok),
        jnp.where(g_ok, 0, n_fail).astype(jnp.int32),
        g_ok,
    )


# --------------------------------------------------------------------------------------
# Resampling, curvature, metrics
# --------------------------------------------------------------------------------------


def menger_curvature(points: Float[Array, "N 2"], n: Int[Array, ""]) -> Float[Array, "N"]:
    """Discrete curvature ``4 * area / (|ab| |bc| |ca|)`` at each interior point (0 elsewhere).

    Args:
        points: ``(N, 2)`` polyline, of which the first ``n`` points count.
        n: ``()`` the number of valid points.

    Returns:
        ``(N,)`` float32 curvature (1 / radius).
    """
    pts = fill_tail(points, n)
    a = jnp.roll(pts, 1, axis=0)
    c = jnp.roll(pts, -1, axis=0)
    k = menger(a[:, 0], a[:, 1], pts[:, 0], pts[:, 1], c[:, 0], c[:, 1])
    i = jnp.arange(pts.shape[0])
    return jnp.where((i > 0) & (i < n - 1), k, 0.0)


def resample(
    points: Float[Array, "Q 2"],
    n_points: Int[Array, ""],
    spacing: Float[ArrayLike, ""] | float,
    capacity: int,
) -> Trajectory:
    """Resample a polyline at arc-length ``spacing`` into ``capacity`` points (static).

    Points sit at arc lengths ``0, spacing, 2 * spacing, ...`` plus the exact end point
    (when the remainder exceeds ``1e-3 * spacing``).

    Args:
        points: ``(Q, 2)`` polyline, of which the first ``n_points`` count.
        n_points: ``()`` the number of valid points.
        spacing: ``()`` arc length between two trajectory points.
        capacity: the number of rows of the result, static.

    Returns:
        A :class:`Trajectory`: ``(capacity, 2)`` points, their count, length, curvature and
        whether they overflowed ``capacity``.

    >>> import jax.numpy as jnp  # doctest: +SLOW
    >>> tr = resample(jnp.array([[0.0, 0.0], [0.0, 2.5]]), jnp.int32(2), 1.0, 8)
    >>> int(tr.n_points), tr.points[: int(tr.n_points), 1].tolist()
    (4, [0.0, 1.0, 2.0, 2.5])
    """
    pts = fill_tail(points, n_points)
    spacing = jnp.asarray(spacing, jnp.float32)
    seg = _gaps(pts)
    # arc lengths in prefix_sums' order; from the last valid point on, its arc length
    last = jnp.maximum(jnp.asarray(n_points, jnp.int32) - 1, 0)
    s = jnp.concatenate([jnp.zeros((1,)), prefix_sums(seg)])
    s = jnp.where(jnp.arange(s.shape[0]) <= last, s, s[last])
    total = s[last]
    # times the reciprocal: what XLA makes of the division where spacing is shared by a batch
    n_full = jnp.floor(total * (1.0 / spacing) + 1e-6).astype(jnp.int32)
    extra = (total - rounded(n_full * spacing)) > 1e-3 * spacing
    need = n_full + 1 + extra.astype(jnp.int32)
    m = jnp.minimum(need, capacity)
    j = jnp.arange(capacity)
    sj = jnp.where(j == need - 1, total, j * spacing)
    sj = jnp.minimum(sj, total)
    sj = jnp.where(j < m, sj, sj[jnp.maximum(m - 1, 0)])
    idx = jnp.clip(search_right(s, sj) - 1, 0, pts.shape[0] - 2)
    seg_len = seg[idx]
    frac = jnp.where(seg_len > 0, (sj - s[idx]) / jnp.where(seg_len > 0, seg_len, 1.0), 0.0)
    out = pts[idx] + rounded(jnp.clip(frac, 0.0, 1.0)[:, None] * (pts[idx + 1] - pts[idx]))
    out = fill_tail(out, m)
    return Trajectory(out, m.astype(jnp.int32), total, menger_curvature(out, m), need > capacity)


def default_traj_capacity(shape: tuple[int, int], spacing: float) -> int:
    """A trajectory capacity large enough for a path of ``4 * (H + W)`` cells.

    Args:
        shape: the map's ``(H, W)``.
        spacing: arc length between trajectory points.

    Returns:
        The number of trajectory points to allocate.
    """
    return int(math.ceil(4 * (shape[0] + shape[1]) / spacing)) + 2
