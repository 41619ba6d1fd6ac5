"""Path post-processing: redundant-node removal, Bezier smoothing (eq. 13-14), trajectory points.

What it implements. The paper's step 4-5 (section 2, "Bezier curve optimization" and
"Algorithm combination process"): the A* grid path loses its redundant nodes, is smoothed
with Bezier curves and is discretised into trajectory points for the APF.

* :func:`prune_path`: drop collinear nodes, then greedy line-of-sight shortcutting (drop
  node ``i`` when the last kept node sees node ``i + 1``). Line of sight is exact and
  conservative: a segment is free when it does not touch the closed square of any obstacle
  cell grown by ``clearance`` on every side (an axis-aligned box, a superset of the rounded
  Minkowski sum, so it never accepts a segment closer than ``clearance``). With
  ``clearance = 0`` touching a corner already blocks, so shortcuts never cut obstacle
  corners, and every edge of a ``no_corner_cutting`` A* path passes the test: the pruned path
  is collision free and never longer than the grid path.
* :func:`bezier`: the n-order Bezier curve of eq. (13) in Bernstein form with binomial
  coefficients, evaluated in the log domain (``lgamma`` and ``xlogy``) so padded control
  polygons and ``t in {0, 1}`` are exact; fine up to a few dozen control points in float32.
* :func:`smooth_path`: one global curve can cut closer to obstacles than the polygon of its
  key nodes, so the default is *segmented* smoothing: at every turn a quadratic Bezier
  (eq. 14) from a point ``A`` on the incoming segment through the control point at the node
  to a point ``C`` on the outgoing segment, ``A`` and ``C`` trimmed to
  ``min(trim, half the segment)`` from the node (``trim >= any segment`` gives the
  midpoints). Each turn curve is checked at ``samples`` points: every sample must have
  clearance ``> clearance + h / 2`` (``h`` the largest gap between samples); a turn that
  fails keeps its straight polyline ``A -> node -> C``. The global n-order curve is
  offered (``mode="global"``) and is verified the same way; if it fails, the segmented
  curve is used and ``global_ok`` says so.
* :func:`resample`: trajectory points at a fixed arc-length spacing, the last point exactly
  at the goal, with a discrete (Menger, three-point) curvature per point.
* :func:`path_metrics`: length, nodes, turns, total turning angle, max curvature and the
  minimum clearance to the static obstacle squares.

JAX adaptation. Everything is a fixed-capacity buffer with a count: pruned nodes keep the
A* path capacity ``P`` (``-1`` padded like :class:`jaxplan.AStarResult`), the dense curve has
``2 + (P - 2) * samples`` points (the tail repeats the last point, so it has zero length and
needs no mask), the trajectory has a static capacity ``T`` and an overflow flag. The
shortcut pass and the turn checks of the smoothing are ``lax.while_loop`` s over the
``n_nodes`` valid nodes, not over the capacity (under ``vmap`` the batch runs until its
longest path is done). On maps of up to ``64 * 64`` cells a shortcut test is one
vectorised slab test against all ``H * W`` cells and an exact clearance a min over every
cell; on larger maps the shortcut test (given the static bound ``clear_cap`` of the
clearance, as the fusion planner gives it) visits only windows along the segment, and the
exact clearance searches ``16 x 16`` blocks in rings around the points until no unvisited
block can be nearer: the same answers, in memory independent of the map's size. With a
static cap (``clear_cap``, as the fusion planner's smoothing uses) a clearance is read
from the ``(2m+1)^2`` cells around each point. Sums over a path run in a sequential scan and products that
feed them are rounded on their own, so a path gets the same bits alone and in a batch. All
functions are written for one path; ``jax.vmap`` them over maps, paths and parameters.

One model for every backend. Every product that feeds an add is rounded on its own
(:func:`jaxplan.grid.rounded`), a division by a value that a batch may share is written as a
product with its reciprocal (what XLA makes of it), the arc lengths of :func:`resample` are
:func:`prefix_sums` (a fixed order of additions, not whatever ``jnp.cumsum`` lowers to) and
its lookup is :func:`search_right` (a fixed binary search). So the stage has the same bits on
every device, and :mod:`jaxplan.native.trajectory` computes them on the CPU from pruning to
the trajectory, at a cost that grows with each path rather than with the capacities.

Geometry convention (from :mod:`jaxplan.grid`): points are ``(row, col)`` floats, cell
``(r, c)`` is the unit square centred on ``(r, c)``; distances to obstacle squares are
:func:`jaxplan.grid.square_distance` (also importable from here).
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import lax
from jax.scipy.special import gammaln, xlogy
from jaxtyping import Array, ArrayLike, Bool, Float, Int

from jaxplan.grid import rounded, square_distance

_BIG = 1e9


class PrunedPath(NamedTuple):
    """Key nodes after redundant-node removal (add a leading axis under ``vmap``)."""

    nodes: Int[Array, "P 2"]  # (P, 2), int32: kept (row, col) cells, start -> goal, -1 padded
    n_nodes: Int[Array, ""]  # (), int32: number of valid rows of `nodes`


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


class PathMetrics(NamedTuple):
    """Geometric metrics of one polyline (add a leading axis under ``vmap``)."""

    length: Float[Array, ""]  # (), float32: sum of segment lengths
    n_nodes: Int[Array, ""]  # (), int32: number of points
    n_turns: Int[Array, ""]  # (), int32: interior points where the heading changes > turn_tol
    total_turn: Float[Array, ""]  # (), float32: sum of absolute heading changes (radians)
    max_curvature: Float[Array, ""]  # (), float32: max Menger curvature over interior points
    min_clearance: Float[Array, ""]  # (), float32: min distance point -> obstacle square (inf if none)


# --------------------------------------------------------------------------------------
# Geometry helpers
# --------------------------------------------------------------------------------------


def fill_tail(points: Float[Array, "N 2"], n: Int[Array, ""]) -> Float[Array, "N 2"]:
    """Replace rows ``>= n`` by row ``n - 1`` (so padded tails have zero length).

    Args:
        points: ``(N, 2)`` points, of which the first ``n`` count.
        n: ``()`` the number of valid rows.

    Returns:
        ``(N, 2)`` float32, the tail repeating row ``n - 1``.
    """
    points = jnp.asarray(points, jnp.float32)
    idx = jnp.minimum(jnp.arange(points.shape[0]), jnp.maximum(n - 1, 0))
    return points[idx]


def _cell_centres(shape: tuple[int, int]) -> Float[Array, "H W 2"]:
    rows, cols = jnp.meshgrid(jnp.arange(shape[0]), jnp.arange(shape[1]), indexing="ij")
    return jnp.stack([rows, cols], axis=-1).astype(jnp.float32)


@functools.partial(jax.jit, static_argnames=("cap",))
def point_clearance(
    occ: Bool[Array, "H W"], p: Float[Array, "2"], cap: float | None = None
) -> Float[Array, ""]:
    """Distance from ``p`` to the nearest static obstacle square.

    ``cap=None``: exact (``inf`` on an empty map). On a map of at most ``64 * 64`` cells it is
    a min over every cell; on a larger one a search over ``16 x 16`` blocks of the map in
    rings around ``p``, which stops once no unvisited block can be nearer than the best
    square found (the same value: a min over the same squares, in memory independent of the
    map's size). A static ``cap``: ``min(distance, cap)``, also exact, from the
    ``(2m+1)^2`` cells around ``p``'s cell, or the nearest map cell for a point outside the
    map (``m = ceil(cap)``: every square outside is at least ``m`` away).

    Args:
        occ: the map, ``(H, W)`` bool.
        p: the point, ``(2,)`` float ``(row, col)``.
        cap: ``None`` (exact) or a static bound of the distance.

    Returns:
        ``()`` float32 distance in cells.

    >>> import jax.numpy as jnp
    >>> occ = jnp.zeros((5, 5), bool).at[2, 2].set(True)
    >>> float(point_clearance(occ, jnp.array([2.0, 0.0]))), float(point_clearance(occ, jnp.array([0.0, 0.0]), 1.0))
    (1.5, 1.0)
    """
    return _clearances(jnp.asarray(occ, bool), jnp.asarray(p, jnp.float32)[None], cap)[0]


_FULL_CELLS = 64 * 64  # maps up to this size: clearance as a min over every cell
_BLOCK = 16  # larger maps: the ring search over blocks of this side


def _capped_clearance(occ_pad, p, m: int, cap: float):
    """``min(clearance, cap)`` of ``p`` from the map padded by ``m >= cap`` (see point_clearance)."""
    p = jnp.asarray(p, jnp.float32)
    hp, wp = occ_pad.shape
    # the map cell nearest p's cell (p's own inside the map): every square within m of p lies
    # in the window around it; its padded start c is never out of range (no clamping)
    c = jnp.clip(jnp.floor(p + 0.5).astype(jnp.int32), 0, jnp.array([hp - 2 * m - 1, wp - 2 * m - 1]))
    sub = lax.dynamic_slice(occ_pad, (c[0], c[1]), (2 * m + 1, 2 * m + 1))
    off = jnp.arange(-m, m + 1, dtype=jnp.float32)
    centres = jnp.stack(jnp.meshgrid(off, off, indexing="ij"), axis=-1) + c.astype(jnp.float32)
    d = square_distance(p, centres)
    return jnp.minimum(jnp.min(jnp.where(sub, d, jnp.inf)), jnp.float32(cap))


def _ring_offset(k):
    """Block offset ``(d_row, d_col)`` of step ``k`` of a square spiral: ``k = 0`` is the
    centre, then ring ``R = 1, 2, ...`` (the ``8 R`` blocks at Chebyshev distance ``R``)."""
    r = (jnp.floor(jnp.sqrt(k.astype(jnp.float32))).astype(jnp.int32) + 1) // 2
    r = r + ((2 * r + 1) ** 2 <= k) - ((2 * r - 1) ** 2 > k)  # exact whatever sqrt rounds to
    j = k - (2 * r - 1) ** 2
    side, t = j // jnp.maximum(2 * r, 1), j % jnp.maximum(2 * r, 1)
    d_r = jnp.select([side == 0, side == 1, side == 2], [-r, -r + t, r], r - t)
    d_c = jnp.select([side == 0, side == 1, side == 2], [-r + t, r, r - t], -r)
    zero = k == 0
    return r, jnp.where(zero, 0, d_r), jnp.where(zero, 0, d_c)


def _searched_clearance(occ_pad, n_blocks, pts):
    """Exact ``min`` clearance over the rows of ``pts`` by the ring search over blocks (see
    :func:`point_clearance`): every point visits the blocks of its own spiral, and the
    search stops once no unvisited block of any point can beat the best square found.
    ``occ_pad``: the map padded to whole blocks, ``n_blocks``: ``(rows, cols)`` of blocks."""
    b = _BLOCK
    nbr, nbc = n_blocks
    top = jnp.array([nbr - 1, nbc - 1])
    b0 = jnp.clip(jnp.floor(pts + 0.5).astype(jnp.int32) // b, 0, top)  # (N, 2)
    off = jnp.arange(b, dtype=jnp.float32)
    last_ring = max(nbr, nbc)

    def bound(r):  # nearest outside of the blocks of rings < r, over the points (<= 0: none)
        lo = (b0 - r + 1) * b - 0.5
        hi = (b0 + r) * b - 0.5
        return jnp.min(jnp.minimum(pts - lo, hi - pts))

    def cond(c):
        k, best = c
        r = _ring_offset(k)[0]
        return (r <= last_ring) & ~(best <= bound(r))

    def one(p, c0, d_r, d_c):
        blk = c0 + jnp.stack([d_r, d_c])
        inside = jnp.all((blk >= 0) & (blk <= top))
        blk = jnp.clip(blk, 0, top)
        sub = lax.dynamic_slice(occ_pad, (blk[0] * b, blk[1] * b), (b, b))
        rows = (blk[0] * b).astype(jnp.float32) + off
        cols = (blk[1] * b).astype(jnp.float32) + off
        centres = jnp.stack(jnp.meshgrid(rows, cols, indexing="ij"), axis=-1)
        return jnp.min(jnp.where(sub & inside, square_distance(p, centres), jnp.inf))

    def body(c):
        k, best = c
        _, d_r, d_c = _ring_offset(k)
        d = jax.vmap(one, in_axes=(0, 0, None, None))(pts, b0, d_r, d_c)
        return k + 1, jnp.minimum(best, jnp.min(d))

    return lax.while_loop(cond, body, (jnp.int32(0), jnp.float32(jnp.inf)))[1]


def _in_blocks(occ):
    """The map padded to whole ``_BLOCK`` blocks, and its ``(rows, cols)`` of blocks."""
    h, w = occ.shape
    nbr, nbc = -(-h // _BLOCK), -(-w // _BLOCK)
    return jnp.pad(occ, ((0, nbr * _BLOCK - h), (0, nbc * _BLOCK - w))), (nbr, nbc)


def _min_clearance(occ, pts, cap):
    """``min`` over the rows of ``pts`` of :func:`point_clearance` (the same value)."""
    occ = jnp.asarray(occ, bool)
    pts = jnp.asarray(pts, jnp.float32)
    h, w = occ.shape
    if cap is not None or h * w <= _FULL_CELLS:
        return jnp.min(_clearances(occ, pts, cap))
    return _searched_clearance(*_in_blocks(occ), pts)


def _clearances(occ, pts, cap):
    """:func:`point_clearance` of every row of ``pts`` (the map padded once)."""
    occ = jnp.asarray(occ, bool)
    pts = jnp.asarray(pts, jnp.float32)
    if cap is not None:
        m = max(int(math.ceil(cap)), 1)
        pad = jnp.pad(occ, m, constant_values=False)
        return jax.vmap(lambda q: _capped_clearance(pad, q, m, cap))(pts)
    h, w = occ.shape
    if h * w <= _FULL_CELLS:
        centres = _cell_centres(occ.shape)
        return jax.vmap(lambda q: jnp.min(jnp.where(occ, square_distance(q, centres), jnp.inf)))(pts)
    pad, n_blocks = _in_blocks(occ)
    return jax.vmap(lambda q: _searched_clearance(pad, n_blocks, q[None]))(pts)


@functools.partial(jax.jit, static_argnames=("clear_cap",))
def segment_free(
    occ: Bool[Array, "H W"],
    a: Float[Array, "2"],
    b: Float[Array, "2"],
    clearance: Float[ArrayLike, ""] | float = 0.0,
    clear_cap: float | None = None,
) -> Bool[Array, ""]:
    """Whether segment ``a -> b`` stays clear of every obstacle square grown by ``clearance``.

    Exact slab (Liang-Barsky) test of the segment against the closed box
    ``[c - 0.5 - clearance, c + 0.5 + clearance]`` of every obstacle cell: touching counts
    as blocked (no corner cutting), and the box contains the rounded clearance region, so the
    test is conservative. Without ``clear_cap`` (or on a map of at most ``64 * 64`` cells)
    every cell is tested at once, O(H * W); with a static ``clear_cap > clearance`` only the
    cells near the segment, a window around points one cell apart along it (a loop that
    stops at the first hit): the same answer in memory and time that grow with the
    segment, not with the map.

    Args:
        occ: the map, ``(H, W)`` bool.
        a: ``(2,)`` start of the segment.
        b: ``(2,)`` end of the segment.
        clearance: ``()`` distance the segment must keep from every obstacle square.
        clear_cap: static bound above ``clearance``, or ``None``.

    Returns:
        ``()`` bool.

    >>> import jax.numpy as jnp
    >>> occ = jnp.zeros((3, 3), bool).at[0, 1].set(True)
    >>> bool(segment_free(occ, jnp.array([0.0, 0.0]), jnp.array([1.0, 1.0])))  # touches the corner
    False
    >>> bool(segment_free(occ, jnp.array([1.0, 0.0]), jnp.array([1.0, 2.0])))
    True
    """
    occ = jnp.asarray(occ, bool)
    a = jnp.asarray(a, jnp.float32)
    b = jnp.asarray(b, jnp.float32)
    half = 0.5 + jnp.asarray(clearance, jnp.float32)
    h, w = occ.shape
    if clear_cap is None or h * w <= _FULL_CELLS:
        return ~jnp.any(_box_hits(_cell_centres(occ.shape), a, b, half) & occ)
    # a box the segment touches has its centre within half (per axis) of a point x of the
    # segment, x within 0.5 of the nearest sample and the sample within 0.5 of its cell:
    # the window of half-side m > half + 1 around each sample's cell holds every such box
    m = int(math.floor(float(clear_cap) + 1.5)) + 1
    pad = jnp.pad(occ, m)  # cell (r, c) at pad[r + m, c + m]; no obstacle outside the map
    n = jnp.maximum(jnp.ceil(jnp.max(jnp.abs(b - a))).astype(jnp.int32), 1)
    off = jnp.arange(-m, m + 1)
    top = jnp.array([h - 1 + m, w - 1 + m])

    def hits(j):
        q = a + (b - a) * (j.astype(jnp.float32) / n.astype(jnp.float32))
        c = jnp.clip(jnp.floor(q + 0.5).astype(jnp.int32), -m, top)
        sub = lax.dynamic_slice(pad, (c[0], c[1]), (2 * m + 1, 2 * m + 1))
        centres = jnp.stack(jnp.meshgrid(c[0] + off, c[1] + off, indexing="ij"), axis=-1)
        return jnp.any(_box_hits(centres.astype(jnp.float32), a, b, half) & sub)

    def cond(c):
        j, hit = c
        return (j <= n) & ~hit

    _, hit = lax.while_loop(cond, lambda c: (c[0] + 1, hits(c[0])), (jnp.int32(0), jnp.bool_(False)))
    return ~hit


def _box_hits(c, a, b, half):
    """Whether segment ``a -> b`` meets the closed box ``[c - half, c + half]`` of each centre."""
    lo = c - half
    hi = c + half
    d = b - a
    small = jnp.abs(d) < 1e-12
    # times the reciprocal, as XLA rewrites a division by a broadcast value (which d is, for a
    # grid of centres): written out, the same bits wherever it runs, the native kernel included
    inv = 1.0 / jnp.where(small, 1.0, d)
    t1 = (lo - a) * inv
    t2 = (hi - a) * inv
    tmin_ax = jnp.where(small, -jnp.inf, jnp.minimum(t1, t2))
    tmax_ax = jnp.where(small, jnp.inf, jnp.maximum(t1, t2))
    inside_ax = jnp.where(small, (a >= lo) & (a <= hi), True)
    tmin = jnp.maximum(jnp.max(tmin_ax, axis=-1), 0.0)
    tmax = jnp.minimum(jnp.min(tmax_ax, axis=-1), 1.0)
    return jnp.all(inside_ax, axis=-1) & (tmin <= tmax)


# --------------------------------------------------------------------------------------
# Redundant-node removal
# --------------------------------------------------------------------------------------


def _compact(points: Int[Array, "P 2"], keep: Bool[Array, "P"]):
    """Move the rows where ``keep`` to the front (stable), pad with -1; returns (out, count)."""
    p = points.shape[0]
    pos = jnp.cumsum(keep) - 1
    tgt = jnp.where(keep, pos, p)
    out = jnp.full_like(points, -1).at[tgt].set(points, mode="drop")
    return out, jnp.sum(keep).astype(jnp.int32)


@jax.jit
def remove_collinear(path: Int[Array, "P 2"], path_len: Int[Array, ""]) -> PrunedPath:
    """Drop interior nodes where the grid path goes straight on (same move in and out).

    Args:
        path: ``(P, 2)`` int grid path, -1 padded.
        path_len: ``()`` its number of cells.

    Returns:
        A :class:`PrunedPath` of capacity ``P``.

    >>> import jax.numpy as jnp
    >>> path = jnp.array([[0, 0], [0, 1], [0, 2], [1, 3], [-1, -1]])
    >>> r = remove_collinear(path, jnp.int32(4))
    >>> r.nodes[: int(r.n_nodes)].tolist()
    [[0, 0], [0, 2], [1, 3]]
    """
    path = jnp.asarray(path, jnp.int32)
    n = jnp.asarray(path_len, jnp.int32)
    p = path.shape[0]
    i = jnp.arange(p)
    prev = path[jnp.clip(i - 1, 0, p - 1)]
    nxt = path[jnp.clip(i + 1, 0, p - 1)]
    straight = jnp.all((path - prev) == (nxt - path), axis=-1)
    interior = (i > 0) & (i < n - 1)
    keep = (i < n) & ~(interior & straight)
    out, cnt = _compact(path, keep)
    return PrunedPath(out, cnt)


def shortcut(
    occ: Bool[Array, "H W"],
    nodes: Int[Array, "P 2"],
    n_nodes: Int[Array, ""],
    clearance: Float[ArrayLike, ""] | float = 0.0,
    clear_cap: float | None = None,
) -> PrunedPath:
    """Greedy line-of-sight shortcutting: drop node ``i`` when the last kept node sees ``i + 1``.

    Endpoints are always kept; one pass over the ``n_nodes`` valid nodes (a
    ``lax.while_loop``, each iteration one :func:`segment_free` test; under ``vmap`` the
    batch runs until its longest path is done, not for the whole capacity ``P``).

    Args:
        occ: the map used for line of sight, ``(H, W)`` bool.
        nodes: ``(P, 2)`` int nodes, -1 padded.
        n_nodes: ``()`` the number of valid nodes.
        clearance: ``()`` distance a shortcut keeps from every obstacle square.
        clear_cap: static bound above ``clearance`` (:func:`segment_free`), or ``None``.

    Returns:
        A :class:`PrunedPath` of capacity ``P``.
    """
    nodes = jnp.asarray(nodes, jnp.int32)
    n = jnp.asarray(n_nodes, jnp.int32)
    p = nodes.shape[0]
    pts = nodes.astype(jnp.float32)

    def body(i, carry):
        keep, last = carry
        interior = (i > 0) & (i < n - 1)
        sees = segment_free(occ, pts[last], pts[jnp.minimum(i + 1, p - 1)], clearance, clear_cap)
        drop = interior & sees
        keep = keep.at[i].set((i < n) & ~drop)
        last = jnp.where(interior & ~drop, i, last)
        return keep, last

    def cond(c):
        return c[0] < n

    def step(c):
        i, keep, last = c
        return (i + 1, *body(i, (keep, last)))

    _, keep, _ = lax.while_loop(cond, step, (jnp.int32(0), jnp.zeros((p,), bool), jnp.int32(0)))
    out, cnt = _compact(nodes, keep)
    return PrunedPath(out, cnt)


@functools.partial(jax.jit, static_argnames=("clear_cap",))
def prune_path(
    occ: Bool[Array, "H W"],
    path: Int[Array, "P 2"],
    path_len: Int[Array, ""],
    clearance: Float[ArrayLike, ""] | float = 0.0,
    clear_cap: float | None = None,
) -> PrunedPath:
    """Redundant-node removal: :func:`remove_collinear`, then :func:`shortcut`.

    Args:
      occ: ``bool[H, W]`` map used for line of sight (the preprocessed search map).
      path: ``(P, 2)`` int32 grid path, ``-1`` padded (e.g. ``AStarResult.path``).
      path_len: number of valid rows.
      clearance: shortcuts keep at least this distance from every obstacle square (may be
        traced). Edges of the original path are kept whatever their clearance.
      clear_cap: static bound above ``clearance``: line of sight is then tested near each
        segment only (:func:`segment_free`), or ``None``.

    Returns:
      :class:`PrunedPath` with the same capacity ``P``.

    Example:
      >>> import jax.numpy as jnp
      >>> occ = jnp.zeros((4, 4), bool).at[1, 1].set(True)
      >>> path = jnp.array([[0, 0], [0, 1], [0, 2], [1, 3], [2, 3], [3, 3]])
      >>> r = prune_path(occ, path, jnp.int32(6))
      >>> r.nodes[: int(r.n_nodes)].tolist()
      [[0, 0], [0, 2], [3, 3]]
    """
    r = remove_collinear(path, path_len)
    return shortcut(occ, r.nodes, r.n_nodes, clearance, clear_cap)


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
    """``sqrt(dr^2 + dc^2)`` per row, each square rounded on its own (a reduce over the pair
    runs several times slower on XLA's CPU backend, and some XLA versions fuse a
    multiply-add into it)."""
    return jnp.sqrt(rounded(d[:, 0] * d[:, 0]) + rounded(d[:, 1] * d[:, 1]))


def _gaps(pts: Float[Array, "N 2"]) -> Float[Array, "M"]:
    """Lengths of a polyline's segments (:func:`_norms` of its differences)."""
    return _norms(jnp.diff(pts, axis=0))


PREFIX_BLOCK = 16
"""Block length of :func:`prefix_sums`' summation order."""


def prefix_sums(x: Float[Array, "*B N"]) -> Float[Array, "*B N"]:
    """Inclusive prefix sums along the last axis, in one fixed order of float32 additions.

    The order: blocks of :data:`PREFIX_BLOCK` elements are summed left to right on their own;
    the blocks' totals get the same prefix sums (recursively, until at most one block is
    left); each element's sum is the sum of the blocks before its own plus its running sum in
    its block (``0 + s`` in the first block). It is written out as array operations, so every
    device and the native path kernel add in this order, whatever ``jnp.cumsum`` lowers to
    (about half its time on XLA's CPU backend).

    Args:
        x: ``(..., N)`` float32 values.

    Returns:
        ``(..., N)`` float32 prefix sums.

    >>> import jax.numpy as jnp
    >>> prefix_sums(jnp.arange(20.0))[-3:].tolist()
    [153.0, 171.0, 190.0]
    """
    x = jnp.asarray(x, jnp.float32)
    n = x.shape[-1]
    k = PREFIX_BLOCK
    if n <= k:
        out = [x[..., 0]]
        for i in range(1, n):
            out.append(out[-1] + x[..., i])
        return jnp.stack(out, axis=-1)
    nb = -(-n // k)
    pad = [(0, 0)] * (x.ndim - 1) + [(0, nb * k - n)]
    run = prefix_sums(jnp.pad(x, pad).reshape(*x.shape[:-1], nb, k))  # within each block
    before = prefix_sums(run[..., -1])
    before = jnp.concatenate([jnp.zeros_like(before[..., :1]), before[..., :-1]], axis=-1)
    return (before[..., None] + run).reshape(*x.shape[:-1], nb * k)[..., :n]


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


def _segmented(occ, key, n, clearance, trim, samples, cap):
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
    def check(c):
        j, ok = c
        return j + 1, ok.at[j].set(_curve_clear(occ, curve[j], clearance, cap))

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
) -> SmoothPath:
    """Smooth key nodes into a dense polyline (see the module docstring for the checks).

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
    dense, n_dense, ok, n_fail = _segmented(occ, key, n, clearance, trim, samples, clear_cap)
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
    ab = pts - a
    bc = c - pts
    ca = a - c
    # products rounded one by one (no fused multiply-add), so the bits do not depend on how
    # XLA fuses the batch this runs in
    cross = jnp.abs(rounded(ab[:, 0] * bc[:, 1]) - rounded(ab[:, 1] * bc[:, 0]))
    la, lb, lc = (jnp.sqrt(rounded(v[:, 0] * v[:, 0]) + rounded(v[:, 1] * v[:, 1])) for v in (ab, bc, ca))
    den = la * lb * lc
    k = jnp.where(den > 1e-12, 2.0 * cross / jnp.where(den > 1e-12, den, 1.0), 0.0)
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


def path_metrics(
    occ: Bool[Array, "H W"],
    points: Float[Array, "N 2"],
    n: Int[Array, ""],
    turn_tol: float = 1e-3,
    clear_cap: float | None = None,
    *,
    with_clearance: bool = True,
) -> PathMetrics:
    """Length, nodes, turns, total turning angle, max curvature, min static clearance.

    ``points`` may be a grid path (int, ``-1`` padded) or a trajectory; only the first ``n``
    rows count. Consecutive duplicate points are ignored for headings. ``clear_cap``: the
    clearance is ``min(clearance, clear_cap)`` from a window per point (see
    :func:`point_clearance`); ``None``: exact over the whole map.

    Args:
        occ: the map, ``(H, W)`` bool.
        points: ``(N, 2)`` grid path or trajectory.
        n: ``()`` the number of valid rows.
        turn_tol: heading changes above this (radians) count as turns.
        clear_cap: static bound of the clearance, or ``None``.
        with_clearance: static; ``False`` skips the clearance (``min_clearance`` is then NaN),
            for a caller that computes it elsewhere (:func:`jaxplan.metrics.plan_metrics` on
            the native backend).

    Returns:
        The :class:`PathMetrics` (``()`` fields).

    >>> import jax.numpy as jnp  # doctest: +SLOW
    >>> occ = jnp.zeros((4, 4), bool).at[3, 0].set(True)
    >>> m = path_metrics(occ, jnp.array([[0, 0], [0, 2], [2, 2]]), jnp.int32(3))
    >>> float(m.length), int(m.n_turns), round(float(m.total_turn), 4), round(float(m.min_clearance), 4)
    (4.0, 1, 1.5708, 1.5811)
    """
    occ = jnp.asarray(occ, bool)
    n = jnp.asarray(n, jnp.int32)
    pts = fill_tail(points, n)
    d = jnp.diff(pts, axis=0)
    seg = jnp.sqrt(jnp.sum(d * d, axis=-1))
    moving = seg > 1e-6
    ang = jnp.arctan2(d[:, 1], d[:, 0])

    # heading change between consecutive non-degenerate segments; the sums run in this
    # sequential scan (a fixed order: the same bits alone and in a batch)
    def scan_fn(prev, x):
        a, mv, sg = x
        has_prev, prev_a, length, total = prev
        dth = jnp.abs(jnp.arctan2(jnp.sin(a - prev_a), jnp.cos(a - prev_a)))
        turn = jnp.where(mv & has_prev, dth, 0.0)
        return (has_prev | mv, jnp.where(mv, a, prev_a), length + sg, total + turn), turn

    z = jnp.float32(0.0)
    (_, _, length, total_turn), turns = lax.scan(scan_fn, (jnp.bool_(False), z, z, z), (ang, moving, seg))
    curv = menger_curvature(pts, n)
    return PathMetrics(
        length=length,
        n_nodes=n,
        n_turns=jnp.sum(turns > turn_tol).astype(jnp.int32),
        total_turn=total_turn,
        max_curvature=jnp.max(curv),
        min_clearance=_min_clearance(occ, pts, clear_cap) if with_clearance else jnp.float32(jnp.nan),
    )


def default_traj_capacity(shape: tuple[int, int], spacing: float) -> int:
    """A trajectory capacity large enough for a path of ``4 * (H + W)`` cells.

    Args:
        shape: the map's ``(H, W)``.
        spacing: arc length between trajectory points.

    Returns:
        The number of trajectory points to allocate.
    """
    return int(math.ceil(4 * (shape[0] + shape[1]) / spacing)) + 2


__all__ = [
    "PathMetrics",
    "PrunedPath",
    "SmoothPath",
    "Trajectory",
    "bernstein",
    "bezier",
    "default_traj_capacity",
    "fill_tail",
    "menger_curvature",
    "PREFIX_BLOCK",
    "path_metrics",
    "point_clearance",
    "prefix_sums",
    "prune_path",
    "quadratic_bezier",
    "remove_collinear",
    "resample",
    "search_right",
    "segment_free",
    "shortcut",
    "smooth_path",
    "square_distance",
]
