"""The paper's map preprocessing: inflation by the robot radius, the closing of concave
pockets, and reachability (connected components)."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax
from jaxtyping import Array, ArrayLike, Bool, Int

from jaxplan.grid._moves import OFFSETS, DiagonalRule, move_mask, shift

# --------------------------------------------------------------------------------------
# Preprocessing: robot size
# --------------------------------------------------------------------------------------


def _in_disc(d_row: int, d_col: int, radius: float) -> bool:
    """The disc rule, written once: offset ``(d_row, d_col)`` is within ``radius`` (with
    ``|d_row|, |d_col| <= floor(radius)``, which callers enforce)."""
    return d_row * d_row + d_col * d_col <= radius * radius + 1e-9


def _disc_radius(radius: float) -> int | None:
    """``floor(radius)`` (the disc's bounding box), ``None`` for an infinite radius; a NaN
    is a ``ValueError``."""
    if math.isnan(radius):
        raise ValueError(f"radius must be a number, got {radius!r}")
    return None if math.isinf(radius) else math.floor(radius)


def disc_offsets(radius: float) -> list[tuple[int, int]]:
    """Cell offsets within Euclidean distance ``radius`` of the origin (static).

    The disc of :func:`inflate`: ``(d_row, d_col)`` with ``|d_row|, |d_col| <= floor(radius)``
    and ``d_row**2 + d_col**2 <= radius**2 + 1e-9``.

    Args:
        radius: the radius in cells (finite).

    Returns:
        ``(d_row, d_col)`` offsets, the origin included (empty for ``radius < 0``).

    >>> len(disc_offsets(1.0)), len(disc_offsets(1.5)), len(disc_offsets(2.0))
    (5, 9, 13)
    """
    r = _disc_radius(radius)
    if r is None:
        raise ValueError("disc_offsets needs a finite radius")
    return [(i, j) for i in range(-r, r + 1) for j in range(-r, r + 1) if _in_disc(i, j, radius)]


def disc_profile(radius: float, n: int, cap: int) -> np.ndarray:
    """The disc of :func:`disc_offsets` as half-widths: ``out[k]`` is the largest ``j`` (at
    most ``cap``) with ``(k, j)`` in the disc (the disc is symmetric: ``(j, k)`` too), ``-1``
    if none, for ``k = 0 .. n - 1``; ``out[n]`` is ``-1`` (the entry of "no obstacle").

    Args:
        radius: the radius in cells (``inf``: every offset).
        n: the number of offsets ``k`` (a map's side: larger ones reach no cell).
        cap: the largest half-width wanted (the other side minus one: it reaches every
            cell).

    Returns:
        ``(n + 1,)`` int32.

    >>> disc_profile(2.3, 4, 8).tolist()
    [2, 2, 1, -1, -1]
    """
    r = _disc_radius(radius)
    out = np.full(n + 1, -1, np.int32)
    if r is not None and r < 0:
        return out
    top = cap if r is None else min(r, cap)
    for k in range(n if r is None else min(r + 1, n)):
        if r is None:
            out[k] = top
            continue
        # a first guess from the integer square root, then the rule itself decides (it is
        # monotone in j), so the table holds exactly the cells of disc_offsets
        bound = radius * radius + 1e-9 - k * k
        j = min(top, math.isqrt(max(0, math.floor(bound)))) if math.isfinite(bound) else top
        while j < top and _in_disc(k, j + 1, radius):
            j += 1
        while j >= 0 and not _in_disc(k, j, radius):
            j -= 1
        out[k] = j
    return out


def inflate(occ: Bool[Array, "H W"], radius: float) -> Bool[Array, "H W"]:
    """Grow obstacles by the robot radius (in cells, static): a cell becomes an obstacle if
    the centre of an obstacle cell lies within ``radius`` of its centre (the offsets of
    :func:`disc_offsets`). ``radius < 1`` is the identity. The map border is not treated as
    an obstacle.

    JAX adaptation: no loop over the disc's offsets (``O(radius**2)`` shifted copies of the
    map); a separable distance transform, the same cost for any radius. Down each column, a
    running max and a running min (one loop over the rows, both directions at once) give
    the row distance ``k`` from every cell to the nearest obstacle of its column (only the
    nearest matters: it reaches the farthest along the row). The disc covers a row interval
    of half-width :func:`disc_profile` ``[k]`` around that cell (a table built in Python
    from the disc rule, so the cells are exactly the disc's). A cell is covered if one of
    these intervals in its row contains it: one centred to its left reaches it (a running
    max of ``col + half`` along the row) or one centred to its right does (a running min of
    ``col - half``): a second loop, over the columns, both directions at once, on the
    transposed distances. ``O(H W)`` work in two loops of ``H`` and ``W`` steps whatever the
    radius. The table is an argument of the compiled program, so concrete calls compile
    once per map shape for every radius; under an outer ``jit`` it is a constant of that
    program.

    Args:
        occ: the map, ``(H, W)`` bool.
        radius: the robot's radius in cells, a Python number (static under ``jit``; any
            size: ``inf`` covers every cell of a map with an obstacle; NaN is a
            ``ValueError``).

    Returns:
        ``(H, W)`` bool, the inflated map.

    >>> import jax.numpy as jnp
    >>> occ = jnp.zeros((5, 5), bool).at[2, 2].set(True)
    >>> int(inflate(occ, 1.0).sum()), int(inflate(occ, 2.0).sum())
    (5, 13)
    """
    occ = jnp.asarray(occ, bool)
    r = _disc_radius(radius)
    if r is not None and r < 1:
        return occ
    h, w = occ.shape
    return _inflate_by_profile(occ, jnp.asarray(disc_profile(radius, h, w - 1)))


def inflate_checked(
    occ: ArrayLike, radius: float, name: str = "robot_radius", inflated: ArrayLike | None = None
) -> np.ndarray:
    """:func:`inflate` of a concrete map for a planner, refusing a radius that leaves no
    free cell (a search there could only report ``NO_PATH`` or a start "on an obstacle").

    Args:
        occ: the map, ``(H, W)`` bool (concrete).
        radius: the robot's radius in cells.
        name: the radius's name in the caller, for the message.
        inflated: ``inflate(occ, radius)`` when the caller has it already (from a compiled
            program of its own): then it is only checked.

    Returns:
        ``(H, W)`` bool NumPy array, the inflated map.

    Raises:
        ValueError: the inflated map has no free cell while ``occ`` had one, naming
            ``name`` and the map's size.

    >>> int(inflate_checked(np.zeros((3, 3), bool), 5.0).sum())
    0
    >>> inflate_checked(np.eye(3, dtype=bool), 1.5)
    Traceback (most recent call last):
    ...
    ValueError: robot_radius=1.5 leaves no free cell on the 3 x 3 map: every cell is within 1.5 cells of an obstacle
    """
    occ = np.asarray(occ, bool)
    out = np.asarray(inflate(occ, radius) if inflated is None else inflated, bool)
    if out.all() and not occ.all():
        h, w = occ.shape
        raise ValueError(
            f"{name}={radius!r} leaves no free cell on the {h} x {w} map: every cell is within"
            f" {radius!r} cells of an obstacle"
        )
    return out


def _running_both_ways(fwd: Array, bwd: Array, start_f: Array, start_b: Array, step):
    """One loop over the leading axis of ``fwd`` and ``bwd`` (``n`` rows), forward through
    one and backward through the other: at ``i`` (and ``j = n - 1 - i``),
    ``step(i, j, carry_f, carry_b, fwd[i], bwd[j])`` returns the new carries and the rows to
    write at ``i`` (forward output) and ``j`` (backward output). Returns the two outputs."""
    n = fwd.shape[0]
    _, _, row_f, row_b = jax.eval_shape(step, 0, 0, start_f, start_b, fwd[0], bwd[0])

    def body(i, c):
        cf, cb, out_f, out_b = c
        j = n - 1 - i
        cf, cb, rf, rb = step(i, j, cf, cb, fwd[i], bwd[j])
        return cf, cb, out_f.at[i].set(rf), out_b.at[j].set(rb)

    out = (jnp.zeros((n,) + row_f.shape, row_f.dtype), jnp.zeros((n,) + row_b.shape, row_b.dtype))
    return lax.fori_loop(0, n, body, (start_f, start_b, *out))[2:]


@jax.jit
def _inflate_by_profile(occ: Bool[Array, "H W"], half: Int[Array, "H1"]) -> Bool[Array, "H W"]:
    """:func:`inflate` with the disc given as :func:`disc_profile` (``(H + 1,)``: indexed by
    the row distance to an obstacle, ``H`` for none; half-widths at most ``W - 1``)."""
    h, w = occ.shape
    rows = jnp.arange(h, dtype=jnp.int32)[:, None]

    def nearest(i, j, above, below, row_i, row_j):  # the nearest obstacle row above / below
        above, below = jnp.maximum(above, row_i), jnp.minimum(below, row_j)
        return above, below, above, below

    none_above, none_below = jnp.full((w,), -(h + 1), jnp.int32), jnp.full((w,), 2 * h + 1, jnp.int32)
    above, below = _running_both_ways(
        jnp.where(occ, rows, -(h + 1)), jnp.where(occ, rows, 2 * h + 1), none_above, none_below, nearest
    )
    k_t = jnp.minimum(jnp.minimum(rows - above, below - rows), h).T  # (W, H)

    def reach(i, j, left, right, k_i, k_j):  # the farthest interval ends from the left / right
        left = jnp.maximum(left, i + half[k_i])
        right = jnp.minimum(right, j - half[k_j])
        return left, right, left >= i, right <= j

    none_left, none_right = jnp.full((h,), -(w + 1), jnp.int32), jnp.full((h,), 2 * w + 1, jnp.int32)
    from_left, from_right = _running_both_ways(k_t, k_t, none_left, none_right, reach)
    return (from_left | from_right).T


# --------------------------------------------------------------------------------------
# Preprocessing: closing concave obstacles
# --------------------------------------------------------------------------------------


_BAND = 256  # close_concave peels maps taller than this in bands of rows (memory ~ band x W)


def _peel(occ: Array, protected: Array, max_pocket) -> Array:
    """:func:`_peel_rows` of the whole map, in bands of ``_BAND`` rows on taller maps (each
    band with the row above and below it; a row's result depends only on its neighbours)."""
    h, w = occ.shape
    if h <= _BAND:
        return _peel_rows(occ, protected, max_pocket)
    nb = -(-h // _BAND)
    rows = ((1, nb * _BAND - h + 1), (0, 0))  # one row outside the map above, the rest below
    occ_p = jnp.pad(occ, rows, constant_values=True)
    prot_p = jnp.pad(protected, rows)
    inside_p = jnp.pad(jnp.ones((h,), bool), rows[0])

    def band(i):
        r0 = i * _BAND
        o = lax.dynamic_slice_in_dim(occ_p, r0, _BAND + 2, 0)
        p = lax.dynamic_slice_in_dim(prot_p, r0, _BAND + 2, 0)
        ins = lax.dynamic_slice_in_dim(inside_p, r0, _BAND + 2, 0)
        return _peel_rows(o, p, max_pocket, ins)[1:-1]

    return lax.map(band, jnp.arange(nb)).reshape(nb * _BAND, w)[:h]


def _peel_rows(occ: Array, protected: Array, max_pocket, inside: Array | None = None) -> Array:
    """One peeling step for pockets closed *below*: the cells of every qualifying horizontal
    run (see :func:`close_concave`), as a bool mask. Other orientations are handled by the
    caller by flipping / transposing the map. Row prefix sums and running max / min of
    obstacle columns give every cell its run's ends, so the cost is a few whole-array
    scans, independent of ``max_pocket``. ``inside``: ``(H,)`` which rows are in the map
    (default all; rows outside are obstacles and never a closed side)."""
    h, w = occ.shape
    free = ~occ
    cols = jnp.broadcast_to(jnp.arange(w, dtype=jnp.int32), (h, w))
    # end obstacles of each cell's run: -1 / w mean the map border
    left = lax.cummax(jnp.where(occ, cols, -1), axis=1)
    right = lax.cummin(jnp.where(occ, cols, w), axis=1, reverse=True)
    ends_real = (left >= 0) & (right <= w - 1)
    length = right - left - 1
    lo = jnp.clip(left, 0, w - 1)  # window [left, right] (the run plus its two end cells)
    hi = jnp.clip(right, 0, w - 1)

    def window_sum(x):  # sum of x[r, lo..hi] per cell, x int32 (H, W)
        cs = jnp.cumsum(x, axis=1)
        upto_hi = jnp.take_along_axis(cs, hi, axis=1)
        before_lo = jnp.where(lo > 0, jnp.take_along_axis(cs, jnp.maximum(lo - 1, 0), axis=1), 0)
        return upto_hi - before_lo

    below_free = shift(free, 1, 0, False).astype(jnp.int32)  # the closed side: real obstacles,
    inside = jnp.ones_like(occ) if inside is None else jnp.broadcast_to(inside[:, None], (h, w))
    below_inside = shift(inside, 1, 0, False).astype(jnp.int32)  # not the border
    above = shift(free, -1, 0, False)
    rising = (above & ~shift(above, 0, -1, False)).astype(jnp.int32)
    first_above = jnp.take_along_axis(above, lo, axis=1).astype(jnp.int32)
    first_rising = jnp.take_along_axis(rising, lo, axis=1)
    n_runs_above = window_sum(rising) - first_rising + first_above
    closed_below = (window_sum(below_free) == 0) & (window_sum(below_inside) == hi - lo + 1)
    no_prot = window_sum(protected.astype(jnp.int32)) == 0
    return free & ends_real & (length <= max_pocket) & closed_below & (n_runs_above <= 1) & no_prot


def close_concave(
    occ: Bool[Array, "H W"],
    start: Int[Array, "2"],
    goal: Int[Array, "2"],
    *,
    max_pocket: int = 8,
    max_sweeps: int | None = None,
) -> Bool[Array, "H W"]:
    """Fill the free cells of concave obstacle pockets with virtual obstacles (Fig. 4).

    Algorithm (jittable, vmappable over maps, starts and goals): *peel pockets one row at a
    time from their closed end*. A horizontal *run* is a maximal row segment of free cells
    of length at most ``max_pocket`` (static) whose two ends are real obstacles (not the map
    border). The run is filled when

    * the whole row on its closed side (below, say), from one end obstacle to the other,
      is obstacle,
    * the free cells of the row on its open side (same span) form one contiguous segment,
    * it contains neither the start nor the goal.

    Then the only free cells next to the run lie in one straight free segment, so any path
    that entered the run can be replaced by the straight segment, which is never longer:
    every shortest distance between the remaining cells is unchanged (for every diagonal
    rule). Runs closed below, above, left and right (the last two on the transposed map) are
    peeled in turn; sweeps repeat until nothing changes (static cap ``max_sweeps``, default
    ``H + W``). U- and C-shaped pockets up to ``max_pocket`` wide are filled from the bottom
    to the line of their arm tips; open space, corridors with two exits, L corners (no
    closed side) and the map border are left alone. Run it after :func:`inflate` and use
    the result for the search only (the APF keeps repelling from the real obstacles).

    Per sweep: 4 orientations x a few row scans (prefix sums, running max / min); no heap,
    no labelling, no data-dependent shapes. ``max_pocket`` may be traced.

    Args:
        occ: the map, ``(H, W)`` bool.
        start: ``(2,)`` int start cell (never filled).
        goal: ``(2,)`` int goal cell (never filled).
        max_pocket: widest run that is filled, in cells.
        max_sweeps: cap on the sweeps (static; default ``H + W``).

    Returns:
        ``(H, W)`` bool: the map with its pockets filled.

    >>> import jax.numpy as jnp  # doctest: +SLOW
    >>> occ = jnp.zeros((7, 7), bool)
    >>> occ = occ.at[1:6, 1].set(True).at[1:6, 5].set(True).at[5, 1:6].set(True)  # a U
    >>> closed = close_concave(occ, jnp.array([0, 3]), jnp.array([6, 3]))
    >>> int(closed.sum() - occ.sum())  # the 4 x 3 pocket is filled
    12
    """
    occ = jnp.asarray(occ, bool)
    h, w = occ.shape
    start = jnp.asarray(start, jnp.int32)
    goal = jnp.asarray(goal, jnp.int32)
    rows = jnp.arange(h)[:, None]
    cols = jnp.arange(w)[None, :]
    protected = ((rows == start[0]) & (cols == start[1])) | ((rows == goal[0]) & (cols == goal[1]))
    cap = (h + w) if max_sweeps is None else max_sweeps
    views = [
        (lambda a: a, lambda a: a),  # runs closed below
        (lambda a: a[::-1], lambda a: a[::-1]),  # closed above
        (lambda a: a.T, lambda a: a.T),  # closed right (columns of the transposed map)
        (lambda a: a.T[::-1], lambda a: a[::-1].T),  # closed left
    ]

    def sweep(o):
        for fwd, back in views:
            o = o | back(_peel(fwd(o), fwd(protected), max_pocket))
        return o

    # the first sweep runs inside the loop too (i == 0): one copy of the sweep in the program
    def cond(state):
        o, prev, i = state
        return (i == 0) | (jnp.any(o != prev) & (i < cap))

    def body(state):
        o, _, i = state
        return sweep(o), o, i + 1

    out, _, _ = lax.while_loop(cond, body, (occ, occ, jnp.int32(0)))
    return out


# --------------------------------------------------------------------------------------
# Reachability
# --------------------------------------------------------------------------------------


def component_labels(
    occ: Bool[Array, "H W"], diagonal: DiagonalRule = "no_corner_cutting", max_iters: int | None = None
) -> Int[Array, "H W"]:
    """Connected components of the free cells under the 8-move graph: each free cell gets
    the smallest flat index of its component, obstacles ``-1``.

    Min-label propagation with pointer jumping (``label = label[label]``) until stable;
    a few dozen whole-array sweeps on typical maps, capped by ``max_iters`` (default H*W).
    Two cells are mutually reachable iff their labels are equal (all moves are symmetric).

    Args:
        occ: the map, ``(H, W)`` bool.
        diagonal: the diagonal rule (static).
        max_iters: cap on the propagation sweeps (static; default ``H * W``).

    Returns:
        ``(H, W)`` int32 labels.
    """
    occ = jnp.asarray(occ, bool)
    h, w = occ.shape
    n = h * w
    moves = move_mask(occ, diagonal)
    big = jnp.int32(n)
    init = jnp.where(occ, big, jnp.arange(n, dtype=jnp.int32).reshape(h, w))
    cap = n if max_iters is None else max_iters

    def step(lab):
        best = lab
        for k, (dr, dc) in enumerate(OFFSETS.tolist()):
            best = jnp.minimum(best, jnp.where(moves[k], shift(lab, dr, dc, fill=n), big))
        flat = best.reshape(-1)
        jumped = flat[jnp.clip(flat, 0, n - 1)]
        flat = jnp.where(flat < n, jnp.minimum(flat, jumped), flat)
        return flat.reshape(h, w)

    def cond(s):  # the first step runs inside the loop too (i == 0): one copy in the program
        lab, prev, i = s
        return (i == 0) | (jnp.any(lab != prev) & (i < cap))

    def body(s):
        lab, _, i = s
        return step(lab), lab, i + 1

    lab, _, _ = lax.while_loop(cond, body, (init, init, jnp.int32(0)))
    return jnp.where(occ, -1, lab)
