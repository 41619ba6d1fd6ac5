"""Clearance: the distance from points to the obstacle squares, and the line-of-sight test of
the shortcuts (exact, conservative, in memory independent of the map's size)."""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import lax
from jaxtyping import Array, ArrayLike, Bool, Float, Int

from jaxplan._f32 import gap_square
from jaxplan.grid import square_distance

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


def min_clearance(
    occ: Bool[Array, "H W"], points: Float[Array, "N 2"], clear_cap: float | None = None
) -> Float[Array, ""]:
    """The least clearance over the rows of ``points``: ``min`` of :func:`point_clearance`
    (the same value), in memory independent of the map's size on large maps.

    Args:
        occ: the map, ``(H, W)`` bool.
        points: ``(N, 2)`` float points (a trajectory with its tail filled counts once).
        clear_cap: static bound of the clearance, or ``None`` (exact).

    Returns:
        ``()`` float32 distance in cells (``inf`` on an empty map without a cap).
    """
    occ, pts, cap = occ, points, clear_cap
    occ = jnp.asarray(occ, bool)
    pts = jnp.asarray(pts, jnp.float32)
    h, w = occ.shape
    if cap is not None or h * w <= _FULL_CELLS:
        return jnp.min(_clearances(occ, pts, cap))
    return _searched_clearance(*_in_blocks(occ), pts)


def capped_window(occ: Bool[Array, "H W"], cap: float) -> tuple[Bool[Array, "Hp Wp"], int]:
    """``(padded, m)``: the map padded by ``m = max(ceil(cap), 1)`` free cells, what
    :func:`capped_clearance` reads (pad once, read at every step of a loop).

    Args:
        occ: the map, ``(H, W)`` bool.
        cap: the static bound of the clearances.

    Returns:
        The padded map and ``m``.
    """
    m = max(int(math.ceil(cap)), 1)
    return jnp.pad(jnp.asarray(occ, bool), m, constant_values=False), m


def capped_clearance(
    window: tuple[Bool[Array, "Hp Wp"], int], p: Float[Array, "2"], cap: float
) -> Float[Array, ""]:
    """``point_clearance(occ, p, cap)`` from the map padded once (:func:`capped_window`), the
    same value.

    Args:
        window: :func:`capped_window` of the map with this ``cap``.
        p: the point, ``(2,)`` float ``(row, col)``.
        cap: the static bound of the clearance.

    Returns:
        ``()`` float32 ``min(distance, cap)``.
    """
    padded, m = window
    return _capped_clearance(padded, p, m, cap)


class CappedTable(NamedTuple):
    """What :func:`table_clearance` reads: for every map cell and every half-cell split of the
    point's column, the nearest obstacle column of each row of the cell's window, made once
    per map (:func:`capped_table`)."""

    words: Int[Array, "H W D K"]  # (H, W, 4m + 4, K), int32: the packed column choices

    @property
    def m(self) -> int:
        """The window's half-side, ``max(ceil(cap), 1)`` (from the shape: static)."""
        return self.words.shape[-2] // 4 - 1


def _table_layout(m: int) -> tuple[int, int, int]:
    """``(n, bits, per_word)``: the window side, the bits of one choice (``0 .. n``, ``n``
    for none) and the choices one int32 word holds."""
    n = 2 * m + 1
    bits = n.bit_length()
    return n, bits, 31 // bits


def capped_table(occ: Bool[Array, "H W"], cap: float) -> CappedTable:
    """The table of :func:`table_clearance` for the map ``occ`` and the static ``cap``.

    :func:`point_clearance` with a cap reads the ``(2m+1)^2`` window of cells around the point's
    cell. Along one row of the window the distance to a square grows with the column gap on
    each side of the point, so the row's nearest square is its last obstacle column at or left
    of the point's column (``floor`` of it) or its first one right of it; of the two, the one
    fewer columns away, and at an equal count the one on the side of the half cell the point
    lies in (``floor(2 * col)``). That choice depends on the cell and on the half-cell split
    only, so it is made here for every cell and every split the window allows (``4m + 4``,
    points outside the map included), and a point then needs one distance per window row.

    Args:
        occ: the map, ``(H, W)`` bool.
        cap: the static bound of the clearances.

    Returns:
        The :class:`CappedTable`.
    """
    occ = jnp.asarray(occ, bool)
    m = max(int(math.ceil(cap)), 1)
    n, bits, per_word = _table_layout(m)
    h, w = occ.shape
    pad = jnp.pad(occ, m)  # the window of capped_window: free cells around the map
    win = jnp.stack([jnp.stack([pad[k : k + h, j : j + w] for j in range(n)], -1) for k in range(n)], -2)
    cols = jnp.arange(n)  # window column j is map column c - m + j
    choices = []
    for split in range(2 * n + 2):  # floor(2 * col) = 2 * (c - m - 1) + split
        last, half = split // 2 - 1, split % 2  # the point's column floor(col) is window column `last`
        left = jnp.max(jnp.where(win & (cols <= last), cols, -1), axis=-1)  # (H, W, n), -1: none
        right = jnp.min(jnp.where(win & (cols > last), cols, n), axis=-1)  # n: none
        a, b = last - left, right - last - 1  # columns between the point's and each
        use_left = (left >= 0) & ((right >= n) | (a < b) | ((a == b) & (half == 0)))
        choices.append(jnp.where(use_left, left, right))
    choice = jnp.stack(choices, axis=-2).astype(jnp.int32)  # (H, W, 2n + 2, n): 0 .. n
    n_words = -(-n // per_word)
    choice = jnp.pad(choice, ((0, 0),) * 3 + ((0, n_words * per_word - n),))
    choice = choice.reshape(h, w, 2 * n + 2, n_words, per_word)
    shifts = bits * jnp.arange(per_word, dtype=jnp.int32)
    return CappedTable(jnp.sum(choice << shifts, axis=-1, dtype=jnp.int32))


def table_entry(table: CappedTable, p: Float[Array, "... 2"]) -> Int[Array, "... 3"]:
    """The entry of :func:`capped_table` that each point of ``p`` reads: the window's cell
    ``(row, col)``, as :func:`point_clearance` takes it (the map cell nearest the point's
    cell), and the point's half-cell split of the column.

    A loop that makes the points can make their entries too and hand them to
    :func:`table_clearance` (XLA:CPU computes a gather's indices inside the gather's own
    loop, one point at a time, unless they come out of a loop).

    Args:
        table: :func:`capped_table` of the map.
        p: ``(..., 2)`` float ``(row, col)`` points.

    Returns:
        ``(..., 3)`` int32 ``(row, col, split)``.
    """
    m = table.m
    h, w = table.words.shape[:2]
    p = jnp.asarray(p, jnp.float32)
    c = jnp.clip(jnp.floor(p + 0.5).astype(jnp.int32), 0, jnp.array([h - 1, w - 1]))
    lo = (2 * (c[..., 1] - m - 1)).astype(jnp.float32)
    split = (jnp.clip(jnp.floor(p[..., 1] * 2.0), lo, lo + (4 * m + 3)) - lo).astype(jnp.int32)
    return jnp.concatenate([c, split[..., None]], axis=-1)


def table_clearance(
    table: CappedTable, p: Float[Array, "... 2"], cap: float, entry: Int[Array, "... 3"] | None = None
) -> Float[Array, "..."]:
    """``point_clearance(occ, q, cap)`` of every point ``q`` of ``p``, from :func:`capped_table`
    of ``occ`` and ``cap``: the same value bit for bit (the same float32 formula on the window
    cells that can be the nearest), for finite points, inside the map or not.

    Args:
        table: :func:`capped_table` of the map with this ``cap``.
        p: ``(..., 2)`` float ``(row, col)`` points.
        cap: the static bound of the clearance.
        entry: :func:`table_entry` of ``p``, or ``None`` (computed here).

    Returns:
        ``(...)`` float32 ``min(distance, cap)``.

    >>> import jax.numpy as jnp
    >>> occ = jnp.zeros((5, 5), bool).at[2, 2].set(True)
    >>> table_clearance(capped_table(occ, 2.0), jnp.array([[2.0, 0.0], [0.0, 0.0]]), 2.0).tolist()
    [1.5, 2.0]
    """
    m = table.m
    n, bits, per_word = _table_layout(m)
    p = jnp.asarray(p, jnp.float32)
    entry = table_entry(table, p) if entry is None else entry
    # in bounds by construction: no index wrapping or clamping in the gather's loop
    at = table.words.at[entry[..., 0], entry[..., 1], entry[..., 2]]
    word = at.get(mode="promise_in_bounds", wrap_negative_indices=False)  # (..., K)
    best = jnp.full(p.shape[:-1], jnp.inf, jnp.float32)
    for k in range(n):  # window row k: its chosen column j (n: none), square_gap's formula per axis
        j = (word[..., k // per_word] >> (bits * (k % per_word))) & ((1 << bits) - 1)
        g_r = p[..., 0] - (entry[..., 0] - m + k).astype(jnp.float32)
        g_c = p[..., 1] - (entry[..., 1] - m + j).astype(jnp.float32)
        d2 = gap_square(g_r) + gap_square(g_c)
        best = jnp.minimum(best, jnp.where(j < n, d2, jnp.inf))
    return jnp.minimum(jnp.sqrt(best), jnp.float32(cap))


def _clearances(occ, pts, cap):
    """:func:`point_clearance` of every row of ``pts`` (the map padded once)."""
    occ = jnp.asarray(occ, bool)
    pts = jnp.asarray(pts, jnp.float32)
    if cap is not None:
        window = capped_window(occ, cap)
        return jax.vmap(lambda q: capped_clearance(window, q, cap))(pts)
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
