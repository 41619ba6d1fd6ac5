"""Exact weighted A* (paper eq. 7-12) as a pure, jittable, vmappable function of one map.

The priority is the paper's eq. (8), ``f = w * g + (1 - w) * h`` with ``w`` in [0, 1]. This
is weighted A* in disguise: ``f = w * (g + eps * h)`` with ``eps = (1 - w) / w``, so
``w = 0.5`` is plain A*, ``w = 1`` is Dijkstra (``h`` ignored), ``w = 0`` is greedy
best-first (``g`` ignored). With an admissible heuristic (``euclidean``, ``chebyshev`` and
``octile`` are admissible on the 8-connected grid with cost sqrt(2) diagonals) the path is
optimal for ``w >= 0.5``; below that its cost is at most ``eps`` times the optimum (closed
nodes are never reopened; that is the standard bounded-suboptimal weighted A*).
``manhattan`` overestimates a diagonal move (2 for a move of cost sqrt(2)), so it is *not*
admissible here: costs are then bounded by ``max(1, eps) * sqrt(2)`` times the optimum.

Semantics pinned down here and reproduced by the plain-Python reference in the tests:

* All arithmetic is float32. ``g`` accumulates moves of cost 1 and ``float32(sqrt 2)``; the
  priority is ``fl(fl(w * g) + fl((1 - w) * h))`` (see :func:`jaxplan.grid.weighted_priority`,
  which stops XLA from fusing it into an FMA so the bits match a NumPy reference).
* Tie-break: the open node with the smallest ``(priority, h, flat index)`` is expanded first.
* A neighbour is (re)opened when its new ``g`` is strictly smaller; closed nodes are final.
* ``expanded`` counts nodes moved to the closed list, start and goal included; ``generated``
  counts distinct nodes ever put on the open list, the start included; ``steps`` counts
  loop iterations (one per expansion, plus the one that finds the open list empty).
* ``cost`` is the length of the returned path from its move counts,
  ``n_straight + n_diag * float32(sqrt 2)`` rounded to float32 once
  (:func:`jaxplan.search.path_cost`), not the float32 ``g`` the search accumulated
  move by move (1777.9921 against 1777.9971 for 1440 straight and 239 diagonal moves); the
  priorities stay float32 sums. ``inf`` when there is no path; with ``PATH_OVERFLOW`` (the
  buffer holds only the path's last ``max_path`` cells) it is the accumulated ``g`` of the goal.

JAX adaptation. The binary heap is replaced by a dense priority array plus a per-row minimum
(``row_priority, row_h, row_col``, one entry per map row). Selecting the next node is a min
over the H row minima; after an expansion the two neighbouring rows only *merge* their old
minimum with their (at most three) improved neighbours, since priorities only decrease
there, and only the expanded node's own row is re-reduced in full (its minimum left it). One
expansion thus costs O(H + W) vector work instead of the O(H * W) of a whole-grid argmin,
with no data-dependent shapes. The loop is a ``lax.while_loop`` capped statically at
``max_steps`` (default ``H * W``, which can never be hit, since each node is expanded at
most once). The path is read back from the parent array into a fixed buffer of ``max_path``
cells padded with ``-1`` (:func:`jaxplan.search._common.read_paths`).

Batching. The search is written on an explicit batch axis (:func:`search_batched`), and
:func:`search_core` (one map) is a ``jax.custom_batching.custom_vmap`` function whose
batching rule calls it (:func:`jaxplan.search._common.batched_pair`): a plain ``vmap`` of a
``while_loop`` with a per-lane condition makes XLA ``select`` between the old and new value
of *every* state array of every lane at every step (O(B * H * W) per step, plus copies).
Here the loop condition is the scalar ``any(active)``, finished lanes do O(1) masked no-op
updates (scatters to a dropped index), and nested ``vmap`` (maps x weights) folds into the
one batch axis. Per-cell state is flat over ``B * H * W`` (one 1-D gather / scatter per
array per step): ``g``, ``parent`` and ``priority`` only; "seen" is ``g < inf`` and
"closed" is ``g < inf and priority == inf``, so no mask arrays are scattered, and the
popped node's priority reset shares the neighbours' scatter. The legal moves of every cell
are packed into one ``uint8`` before the loop (:func:`jaxplan.search._common.pack_moves`: one
gather per expansion instead of 24 occupancy look-ups), and the tie-break reductions are
plain ``min`` over an iota (XLA:CPU vectorises them; the (value, index) reduction of
``argmax`` it does not). The step (:func:`expand_step`) is the one the lane-refill engine
(:mod:`jaxplan.search`) runs too. What each of these choices bought is in
the search benchmarks of 2026-12-14 in the documentation ("The exact core, piece by piece").

In-place updates. XLA keeps the scatters into the loop-carried ``g`` / ``priority`` /
``parent`` buffers in place only if every read of the old buffer is ordered before the
scatter. New priorities computed from ``g_new`` (a gather of the old ``g``) reached the
priority scatter, which XLA did not order before the ``g`` scatter, so it copied the whole
``g`` buffer twice per iteration (an ``optimization_barrier`` did not help: fusion re-reads
the old buffer behind it). The new priorities and the popped node's ``g`` are therefore
read back from the *updated* ``g`` (equal values). At 512 x 512 what remains is XLA:CPU's
cost model: gathers from a buffer of more than 512 KiB are split into two thread-pool tasks.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax
from jaxtyping import Array, ArrayLike, Bool, Float, Int, Shaped

from jaxplan import backend as _backend
from jaxplan import grid
from jaxplan.search import _native as native
from jaxplan.search._common import (
    INF,
    AStarResult,
    SearchConfig,
    batched_pair,
    pack_moves,
    query_batch,
    read_paths,
    reported_cost,
    search_config,
    search_status,
    unpack_moves,
    valid_queries,
)


class SearchArrays(NamedTuple):
    """What one expansion reads and writes, for ``L`` lanes of ``N = H * W`` cells: per-cell
    arrays are flat over the lanes (a lane's cells start at its ``LaneQuery.cell_base``)."""

    g: Float[Array, "LN"]  # (L*N,), float32: cost from the start, inf if never reached
    parent: Int[Array, "LN"]  # (L*N,), int32: flat index of the parent in its map, -1 if none
    priority: Float[Array, "LN"]  # (L*N,), float32: eq. (8) of open nodes, inf elsewhere
    # seen = g < inf, closed = seen & (priority == inf): no separate masks to scatter
    row_priority: Float[Array, "L H"]  # (L, H), float32: least priority of each row, inf if none
    row_h: Float[Array, "L H"]  # (L, H), float32: h of that row's best node
    row_col: Int[Array, "L H"]  # (L, H), int32: column of that row's best node


class LaneQuery(NamedTuple):
    """What each of the ``L`` lanes searches in one expansion step."""

    active: Bool[Array, "L"]  # (L,), bool: the lane expands a node in this step
    goal: Int[Array, "L"]  # (L,), int32: flat index of the goal in the lane's map
    w: Float[Array, "L"]  # (L,), float32: weight of eq. (8)
    cell_base: Int[Array, "L"]  # (L,), int32: offset of the lane's cells in SearchArrays and h
    move_base: Int[Array, "L"]  # (L,), int32: offset of the lane's map in the packed moves


class Expansion(NamedTuple):
    """What one :func:`expand_step` did (leading lane axis ``L``)."""

    arrays: SearchArrays  # the updated arrays
    popped: Bool[Array, "L"]  # (L,), bool: a node was moved to the closed list
    is_goal: Bool[Array, "L"]  # (L,), bool: that node is the goal
    empty: Bool[Array, "L"]  # (L,), bool: the open list was empty
    newly: Bool[Array, "L 8"]  # (L, 8), bool: neighbours opened for the first time
    g_popped: Float[Array, "L"]  # (L,), float32: g of the popped node


def _row_best(priorities, hs):
    """Lexicographic (priority, h, col) minimum of each row of ``priorities`` / ``hs`` (..., W)."""
    pmin = jnp.min(priorities, axis=-1)
    m = priorities == pmin[..., None]
    hmin = jnp.min(jnp.where(m, hs, INF), axis=-1)
    # a plain min over an iota, not argmax: XLA:CPU vectorises min but not the (value, index)
    # reduction of argmax; an all-inf row gives col W (never read: its priority is inf)
    iota = lax.broadcasted_iota(jnp.int32, priorities.shape, priorities.ndim - 1)
    col = jnp.min(jnp.where(m & (hs == hmin[..., None]), iota, priorities.shape[-1]), axis=-1)
    return pmin, hmin, col


#: Neighbours (indices into grid.OFFSETS) in the row above / below the expanded node.
_UP = np.array([k for k, (dr, _) in enumerate(grid.OFFSETS.tolist()) if dr == -1])
_DOWN = np.array([k for k, (dr, _) in enumerate(grid.OFFSETS.tolist()) if dr == 1])


def _lex_min(priorities, hs, cols):
    """Lexicographic (priority, h, col) minimum over the last axis of candidate triples."""
    pmin = jnp.min(priorities, axis=-1)
    m = priorities == pmin[..., None]
    hmin = jnp.min(jnp.where(m, hs, INF), axis=-1)
    cmin = jnp.min(jnp.where(m & (hs == hmin[..., None]), cols, jnp.iinfo(jnp.int32).max), axis=-1)
    return pmin, hmin, cmin


def expand_step(
    arrays: SearchArrays,
    lanes: LaneQuery,
    moves: Int[Array, "MN"],
    h: Float[Array, "LN"],
    shape,
    edges: Float[Array, "MN8"] | None = None,
) -> Expansion:
    """One exact A* expansion for every active lane (the step of :func:`search_batched` and
    of :func:`jaxplan.search.search_refill`).

    ``moves`` holds the packed legal moves (:func:`jaxplan.search._common.pack_moves`) of the
    lanes' maps, ``h`` the heuristic of each lane's goal, flat like ``arrays.g``; ``shape``
    is the static map shape ``(H, W)``; ``edges``, on weighted maps, the moves' costs of the
    lanes' maps (:func:`jaxplan.grid.edge_costs`, flat like ``moves`` times 8), ``None`` for
    the costs of :data:`jaxplan.grid.MOVE_COST`. Inactive lanes do masked no-op updates
    (scatters to a dropped index).
    """
    g0, parent0, prio0, row_prio, row_h, row_col = arrays
    n_lanes, ht = row_prio.shape
    wd = shape[1]
    oob = g0.shape[0]
    hi = jnp.array([ht - 1, wd - 1], jnp.int32)
    lane = jnp.arange(n_lanes, dtype=jnp.int32)
    base = lanes.cell_base
    move_cost = jnp.asarray(grid.MOVE_COST)
    offs = jnp.asarray(grid.OFFSETS)

    pmin = jnp.min(row_prio, axis=-1)
    m = row_prio == pmin[:, None]
    hmin = jnp.min(jnp.where(m, row_h, INF), axis=-1)
    iota_h = lax.broadcasted_iota(jnp.int32, (n_lanes, ht), 1)
    r = jnp.min(jnp.where(m & (row_h == hmin[:, None]), iota_h, ht - 1), axis=-1)
    empty = pmin == INF
    popped = lanes.active & ~empty
    c = jnp.clip(jnp.take_along_axis(row_col, r[:, None], axis=-1)[:, 0], 0, wd - 1)
    cur = jnp.stack([r, c], axis=-1)  # (L, 2)
    cur_flat = grid.to_flat(cur, wd)
    cur_glob = base + cur_flat
    is_goal = popped & (cur_flat == lanes.goal)

    nbr = jnp.clip(cur[:, None, :] + offs[None], 0, hi)  # (L, 8, 2)
    ok = unpack_moves(moves, lanes.move_base + cur_flat)  # (L, 8)
    nbr_glob = grid.to_flat(nbr, wd, offset=base[:, None])  # (L, 8); see to_flat on the order
    g_cur = g0[cur_glob]
    if edges is None:
        g_new = g_cur[:, None] + move_cost[None]
    else:  # a gathered cost: nothing to contract into a fused multiply-add
        g_new = g_cur[:, None] + edges.reshape(-1, 8)[lanes.move_base + cur_flat]
    expand = popped & ~is_goal
    g_nbr = g0[nbr_glob]
    closed_nbr = (g_nbr < INF) & (prio0[nbr_glob] == INF)
    better = ok & expand[:, None] & ~closed_nbr & (g_new < g_nbr)
    newly = better & (g_nbr == INF)
    # invalid / not-improving moves scatter out of range and are dropped (their clipped
    # cells may coincide with a real neighbour); the popped node's priority becomes inf in
    # the same scatter (it is never one of its own legal neighbours)
    tgt = jnp.where(better, nbr_glob, oob)
    g = g0.at[tgt.reshape(-1)].set(g_new.reshape(-1), mode="drop")
    parent = parent0.at[tgt.reshape(-1)].set(
        jnp.broadcast_to(cur_flat[:, None], (n_lanes, 8)).reshape(-1), mode="drop"
    )
    h_nbr = h[nbr_glob]
    # the new priorities read g back from the *updated* buffer (equal to g_new where it
    # matters): computed from g_new, they would read g0 outside the g scatter's operands,
    # and XLA then copies the whole g buffer (twice) every iteration to keep it in place
    new_prio = grid.weighted_priority(lanes.w[:, None], g[nbr_glob], h_nbr)
    prio_at = jnp.concatenate([jnp.where(popped, cur_glob, oob)[:, None], tgt], axis=1).reshape(-1)
    prio_val = jnp.concatenate([jnp.full((n_lanes, 1), INF), new_prio], axis=1).reshape(-1)
    priority = prio0.at[prio_at].set(prio_val, mode="drop")

    # Row minima. Priorities only decrease, except the popped node's, which leaves row r:
    # rows r - 1 and r + 1 merge their old best with their <= 3 improved neighbours (O(1));
    # only row r is re-reduced in full (O(W)).
    cand_p = jnp.where(better, new_prio, INF)  # (L, 8)
    cand_c = nbr[..., 1]
    rows_at, rows_prio, rows_h, rows_col = [], [], [], []  # updated rows (flat (lane, row)) and minima
    for dr, ks in ((-1, _UP), (1, _DOWN)):
        rr = r + dr
        inside = (rr >= 0) & (rr < ht) & popped
        rrc = jnp.clip(rr, 0, ht - 1)[:, None]
        mp, mh, mc = _lex_min(
            jnp.concatenate([jnp.take_along_axis(row_prio, rrc, axis=1), cand_p[:, ks]], axis=1),
            jnp.concatenate([jnp.take_along_axis(row_h, rrc, axis=1), h_nbr[:, ks]], axis=1),
            jnp.concatenate([jnp.take_along_axis(row_col, rrc, axis=1), cand_c[:, ks]], axis=1),
        )
        rows_at.append(jnp.where(inside, lane * ht + rrc[:, 0], n_lanes * ht))
        rows_prio.append(mp)
        rows_h.append(mh)
        rows_col.append(mc)
    own = lane * ht + r
    rp, rh, rc = _row_best(priority.reshape(-1, wd)[own], h.reshape(-1, wd)[own])
    # inactive lanes would rewrite their own (unchanged) rows: drop them instead
    rows_at.append(jnp.where(popped, own, n_lanes * ht))
    rows_prio.append(rp)
    rows_h.append(rh)
    rows_col.append(rc)
    at = jnp.concatenate(rows_at)

    def put(rows, vals):
        return rows.reshape(-1).at[at].set(jnp.concatenate(vals), mode="drop").reshape(n_lanes, ht)

    # g of the popped node read back from the updated buffer (unchanged there): a read of g0
    # that is not an operand of the g scatter would bring the per-step buffer copy back
    g_popped = g[cur_glob]
    new = SearchArrays(
        g, parent, priority, put(row_prio, rows_prio), put(row_h, rows_h), put(row_col, rows_col)
    )
    return Expansion(new, popped, is_goal, empty, newly, g_popped)


class _State(NamedTuple):
    """Loop state of a batch of ``B`` searches."""

    arrays: SearchArrays  # per-cell arrays flat over B * H * W, rows (B, H)
    expanded: Int[Array, "B"]  # (B,), int32
    generated: Int[Array, "B"]  # (B,), int32
    steps: Int[Array, "B"]  # (B,), int32
    done: Bool[Array, "B"]  # (B,), bool: goal popped, open list empty, or invalid query
    found: Bool[Array, "B"]  # (B,), bool


def _search_batched_impl(occ, start, goal, w, cost=None, *, config: SearchConfig) -> AStarResult:
    """The search on an explicit batch: ``occ (B, H, W)``, ``start, goal (B, 2)``, ``w (B,)``,
    on weighted maps ``cost (B, H, W)`` (:mod:`jaxplan.grid`'s cost model).

    The loop condition is the scalar ``any(active)``, so no per-step select over the whole
    state is needed (a ``vmap``-ped ``while_loop`` would add one); inactive lanes do masked,
    O(1) no-op updates.
    """
    occ = jnp.asarray(occ, bool)
    b, ht, wd = occ.shape
    n = ht * wd
    cap = config.step_cap(n)
    pcap = config.path_capacity((ht, wd))
    w = jnp.asarray(w, jnp.float32)
    base = jnp.arange(b, dtype=jnp.int32) * n  # (B,) offset of each map in the flat arrays
    edges = None
    if cost is not None:
        costs = grid.cost_inputs(occ, cost)
        occ = costs.obstacles
        edges = grid.edge_costs(costs.cost, config.cost_rule).reshape(-1)
    valid, start, goal = valid_queries(occ, start, goal, w)
    hmap = jax.vmap(lambda gl: grid.heuristic_map(gl, (ht, wd), config.heuristic))(goal)  # (B, H, W)
    if cost is not None:
        valid = valid & costs.valid
        hmap = hmap * costs.scale[:, None, None]
    h_flat = hmap.reshape(-1)
    s_flat = grid.to_flat(start, wd)
    g_flat = grid.to_flat(goal, wd)
    moves = pack_moves(occ, config.diagonal)
    s_glob = base + s_flat

    prio_start = grid.weighted_priority(w, jnp.float32(0.0), h_flat[s_glob])
    prio0 = jnp.full((b * n,), INF).at[s_glob].set(prio_start)
    rp, rh, rc = _row_best(prio0.reshape(b, ht, wd), hmap)
    state = _State(
        arrays=SearchArrays(
            g=jnp.full((b * n,), INF).at[s_glob].set(0.0),
            parent=jnp.full((b * n,), -1, jnp.int32),
            priority=prio0,
            row_priority=rp,
            row_h=rh,
            row_col=rc,
        ),
        expanded=jnp.zeros((b,), jnp.int32),
        generated=jnp.ones((b,), jnp.int32),
        steps=jnp.zeros((b,), jnp.int32),
        done=~valid,
        found=jnp.zeros((b,), bool),
    )

    def cond(s: _State):
        return jnp.any(~s.done & (s.steps < cap))

    def body(s: _State) -> _State:
        active = ~s.done & (s.steps < cap)
        ex = expand_step(s.arrays, LaneQuery(active, g_flat, w, base, base), moves, h_flat, (ht, wd), edges)
        return _State(
            arrays=ex.arrays,
            expanded=s.expanded + ex.popped.astype(jnp.int32),
            generated=s.generated + jnp.sum(ex.newly, axis=-1).astype(jnp.int32),
            steps=s.steps + active.astype(jnp.int32),
            done=s.done | (active & (ex.empty | ex.is_goal)),
            found=s.found | ex.is_goal,
        )

    s = lax.while_loop(cond, body, state)
    g, _, priority = s.arrays[:3]
    path, path_len, overflow = read_paths(s.arrays.parent, base, s_flat, g_flat, s.found, wd, pcap)
    return AStarResult(
        found=s.found,
        status=search_status(valid, s.found, overflow, s.done),
        cost=reported_cost(s.found, overflow, g[base + g_flat], path, path_len, weighted=cost is not None),
        path=path,
        path_len=path_len,
        expanded=s.expanded,
        generated=jnp.where(valid, s.generated, 0),
        steps=s.steps,
        closed=((g < INF) & (priority == INF)).reshape(b, ht, wd) & valid[:, None, None],
        opened=(g < INF).reshape(b, ht, wd) & valid[:, None, None],
    )


@functools.cache
def _searches(config: SearchConfig, weighted: bool = False):
    """``(single, batched)`` searches: ``batched(occ[B,H,W], start[B,2], goal[B,2], w[B])``
    (``weighted``: and ``cost[B,H,W]``) and its one-map version (see
    :func:`jaxplan.search._common.batched_pair`)."""
    if weighted:
        return batched_pair(lambda o, s, g, w, c: _search_batched_impl(o, s, g, w, c, config=config))
    return batched_pair(functools.partial(_search_batched_impl, config=config))


def search_core(
    occ: Bool[Array, "H W"],
    start: Int[Array, "2"],
    goal: Int[Array, "2"],
    w: Float[Array, ""] | float = 0.5,
    *,
    cost: Float[Array, "H W"] | None = None,
    config: SearchConfig | None = None,
    **options: object,
) -> AStarResult:
    """Weighted A* on one map; no validation of the arrays (use :func:`astar` for that).

    Invalid inputs (start / goal outside the map or on an obstacle, ``w`` outside [0, 1] or
    NaN) give ``status = INVALID_INPUT`` and no search, so this is safe inside ``vmap``.
    Under ``vmap`` (nested too) it runs :func:`search_batched` on the flattened batch.

    Args:
        occ: the map, ``(H, W)`` bool, ``True`` = obstacle.
        start: ``(2,)`` int ``(row, col)`` cell.
        goal: ``(2,)`` int ``(row, col)`` cell.
        w: the weight of eq. (8), ``()`` float in [0, 1].
        cost: ``(H, W)`` float32 cell costs (:mod:`jaxplan.grid`'s cost model; a NaN or
            negative cost gives ``INVALID_INPUT``), or ``None`` for a binary map.
        config: the static options (:class:`~jaxplan.search.SearchConfig`).
        **options: :class:`~jaxplan.search.SearchConfig` fields as keywords
            (``heuristic=...``), replacing the config's.

    Returns:
        An :class:`AStarResult` of one search (``path`` ``(max_path, 2)``, ``closed`` and
        ``opened`` ``(H, W)``, the rest ``()``).
    """
    cfg = search_config(config, **options)
    if _backend.pick(cfg.backend, "A*") == "native":
        return native.native_search_core(occ, start, goal, w, cost=cost, **native_options(cfg))
    single, _ = _searches(cfg, cost is not None)
    args = [
        jnp.asarray(occ, bool),
        jnp.asarray(start, jnp.int32),
        jnp.asarray(goal, jnp.int32),
        jnp.asarray(w, jnp.float32),
    ]
    if cost is not None:
        args.append(jnp.broadcast_to(jnp.asarray(cost, jnp.float32), args[0].shape))
    return single(*args)


def search_batched(
    occ: Bool[Array, "B H W"] | Bool[Array, "H W"],
    start: Int[Array, "B 2"],
    goal: Int[Array, "B 2"],
    w: Float[Array, "B"] | float = 0.5,
    *,
    cost: Float[Array, "B H W"] | Float[Array, "H W"] | None = None,
    config: SearchConfig | None = None,
    **options: object,
) -> AStarResult:
    """:func:`search_core` on an explicit leading batch axis.

    Args:
        occ: ``(B, H, W)`` bool maps, ``True`` = obstacle, or one ``(H, W)`` map for all.
        start: ``(B, 2)`` int ``(row, col)`` cells.
        goal: ``(B, 2)`` int ``(row, col)`` cells.
        w: the weight, ``()`` or ``(B,)`` float in [0, 1].
        cost: ``(B, H, W)`` or one ``(H, W)`` float32 cost map for all, or ``None``
            (binary maps).
        config: the static options (:class:`~jaxplan.search.SearchConfig`).
        **options: its fields as keywords, replacing the config's.

    Returns:
        An :class:`AStarResult` whose every field has the leading ``B`` axis.

    Raises:
        ValueError: batch sizes that differ, naming the arguments and their sizes
            (:func:`~jaxplan.search._common.query_batch`).
    """
    cfg = search_config(config, **options)
    b = query_batch(occ, start, goal, w)
    if cost is not None:
        check_cost_batch(occ, cost, b)
    if _backend.pick(cfg.backend, "A*") == "native":
        return native.native_search_batched(occ, start, goal, w, cost=cost, **native_options(cfg))
    _, batched = _searches(cfg, cost is not None)
    occ = jnp.asarray(occ, bool)
    occ = jnp.broadcast_to(occ, (b,) + occ.shape[-2:])
    w = jnp.broadcast_to(jnp.asarray(w, jnp.float32), (b,))
    start = jnp.asarray(start, jnp.int32).reshape(b, 2)
    args = [occ, start, jnp.asarray(goal, jnp.int32).reshape(b, 2), w]
    if cost is not None:
        args.append(jnp.broadcast_to(jnp.asarray(cost, jnp.float32), occ.shape))
    return batched(*args)


_search_jit = jax.jit(search_core, static_argnames=("config",))


def check_cost_batch(occ, cost, b: int) -> None:
    """A batched search's ``cost`` shape: one ``(H, W)`` map for all queries or ``(B, H, W)``
    of the maps' ``(H, W)``, else ``ValueError`` (shapes only, so traced arrays too)."""
    c, o = np.shape(cost), np.shape(occ)
    if len(c) not in (2, 3) or c[-2:] != o[-2:] or (len(c) == 3 and c[0] != b):
        raise ValueError(
            f"cost must be one (H, W) cost map for all queries or (Q, H, W) with the maps' (H, W) "
            f"{tuple(o[-2:])} and Q = {b}, got shape {c}"
        )


def native_options(cfg: SearchConfig) -> dict:
    """The static options of :mod:`jaxplan.search`'s searches, from a config."""
    return dict(
        heuristic=cfg.heuristic,
        diagonal=cfg.diagonal,
        max_expansions=cfg.max_steps,
        max_path=cfg.max_path,
        cost_rule=cfg.cost_rule,
    )


def astar(
    occ: Shaped[ArrayLike, "H W"],
    start: Int[ArrayLike, "2"] | tuple[int, int],
    goal: Int[ArrayLike, "2"] | tuple[int, int],
    w: Float[ArrayLike, ""] | float = 0.5,
    *,
    cost: Float[ArrayLike, "H W"] | None = None,
    config: SearchConfig | None = None,
    **options: object,
) -> AStarResult:
    """Weighted A* with ``f = w * g + (1 - w) * h`` (paper eq. 8) on one map.

    Args:
      occ: the map, ``(H, W)``, bool (``True`` = obstacle) or 0/1 integers (1 = obstacle),
        indexed ``[row, col]``.
      start: the start cell, ``(2,)`` int ``(row, col)``.
      goal: the goal cell, ``(2,)`` int ``(row, col)``.
      w: weight in [0, 1], ``()``; 0.5 is A*, 1 Dijkstra, 0 greedy best-first. A traced
        array under ``vmap``, so sweeping it never recompiles.
      cost: a cost map, ``(H, W)`` float32 costs per unit of length (``+inf`` = obstacle,
        every other cost ``>= 0``), or ``None`` (default) for the binary map; a move costs
        its length times the mean of its two cells' costs (``cost_rule="mean"``) or the
        cost of the cell entered (``"entered"``), see :mod:`jaxplan.grid`. ``cost`` is
        then the path's summed move costs. Traced under ``vmap`` (batched like the map).
      config: static options, :class:`~jaxplan.search.SearchConfig`.
      **options: its fields as keywords, replacing the config's: ``heuristic``
        (``"euclidean"``, the paper's default, ``"manhattan"``, ``"chebyshev"``,
        ``"octile"``), ``diagonal`` (``"no_corner_cutting"``, default, ``"no_squeeze"``,
        ``"allow"``), ``max_steps`` (cap on expansions, default H * W, never hit),
        ``max_path`` (path buffer length, default
        :func:`~jaxplan.search.default_max_path`), ``cost_rule`` (``"mean"``, default, or
        ``"entered"``; read only with ``cost``), ``backend`` (``"auto"``, default:
        the native C++ kernel when it is built and JAX runs on the CPU, else the JAX search;
        ``"native"`` or ``"jax"``; both give the same results, bit for bit,
        :mod:`jaxplan.search`); ``max_expansions`` is accepted as the former name of
        ``max_steps``.

    Returns:
      An :class:`AStarResult`: ``status``, ``found``, ``cost`` (the path's length), the path
      ``(max_path, 2)`` int32 with its length ``path_len``, the counts ``expanded`` and
      ``generated``, and the ``closed`` / ``opened`` lists ``(H, W)`` bool. Under ``vmap``
      every field gets the batch axes in front.

    Raises:
      ValueError: concrete inputs that are not a map, a cell outside the map or on an
        obstacle (a cell of infinite cost included), ``w`` outside [0, 1], a cost map of
        another shape or with a NaN or negative cost, naming the argument.

    Called with concrete arrays, the inputs are validated first (``ValueError`` naming the
    argument) and a cached jitted search runs. Called on tracers (inside ``jit`` / ``vmap``),
    validation is per element through ``status``.

    Example:
      >>> import jax, jax.numpy as jnp
      >>> occ = jnp.zeros((5, 5), bool).at[1:4, 2].set(True)
      >>> res = astar(occ, (2, 0), (2, 4))
      >>> int(res.status), round(float(res.cost), 4), int(res.path_len)
      (0, 6.8284, 7)
      >>> batch = jax.vmap(lambda o, s, g, w: astar(o, s, g, w, heuristic="octile"))
      >>> out = batch(jnp.stack([occ, occ]), jnp.array([[2, 0]] * 2), jnp.array([[2, 4]] * 2),
      ...             jnp.array([0.5, 1.0]))
      >>> out.expanded.shape
      (2,)
    """
    cfg = search_config(config, **options)
    if grid.is_traced(occ, start, goal, w, cost):
        return search_core(occ, start, goal, w, cost=cost, config=cfg)
    occ_np = grid.as_occupancy(occ)
    cost_np = None
    if cost is not None:
        cost_np = grid.as_costs(cost, occ_np.shape)
        occ_check = occ_np | np.isinf(cost_np)
    else:
        occ_check = occ_np
    s = grid.check_cell(occ_check, start, "start")
    g = grid.check_cell(occ_check, goal, "goal")
    wv = grid.check_unit_interval(w, "w")
    args = (jnp.asarray(occ_np), jnp.asarray(s), jnp.asarray(g), jnp.float32(wv))
    return _search_jit(*args, cost=None if cost_np is None else jnp.asarray(cost_np), config=cfg)


__all__ = [
    "AStarResult",
    "Expansion",
    "LaneQuery",
    "SearchArrays",
    "astar",
    "expand_step",
    "search_batched",
    "search_core",
]
