"""Exact weighted A* with **lane refill**: ``L`` lanes work through a queue of ``Q`` queries.

:func:`jaxplan.search.search_batched` runs a fixed batch until its slowest lane ends,
so a chunk costs ``lanes x max steps`` slots while only ``sum of steps`` do work (18 % at
20 x 20, see the search benchmarks in the documentation). Here a lane that finishes its query loads the next one from
the queue inside the same ``lax.while_loop``, so the loop runs for about
``total steps / lanes`` iterations plus one tail.

Per query the results are bit-identical to :func:`~jaxplan.search.search_core`
(status, cost, path, path_len, expanded, generated, steps; ``cost`` from the path's move
counts, :func:`jaxplan.search.path_cost`): the expansion step is the same
code (same priorities, same ``(priority, h, flat index)`` tie-break, same strict-improvement rule, no
reopening); only the bookkeeping around it differs. A lane is in one of four phases:

* ``SEARCH``: one expansion per loop step, exactly as in ``search_core``
  (:func:`jaxplan.search._astar.expand_step`; ``steps`` counts these iterations). It ends on
  the goal pop (-> ``TRACE``), an empty open list, the ``max_steps`` cap or an invalid query
  (-> ``FREE``, result written).
* ``TRACE``: the path is read back from the lane's parent array, ``trace_unroll`` parent
  pointers per loop step (:func:`jaxplan.search._common.trace_step`), into a
  ``(Q, max_path)`` output buffer (goal -> start; reversed once after the loop). Then the
  result is written (-> ``FREE``).
* ``FREE``: waiting for a reset. At most ``resets`` lanes are reset per loop step (the
  ``k``-th free lane in lane order gets query ``next_q + k``; vectorised by a cumsum): its
  slices of ``g`` and ``priority`` become inf and its heuristic map is recomputed for the new
  goal (contiguous ``dynamic_update_slice`` writes, O(H * W) per query, skipped by a
  ``lax.cond`` in steps where no lane is free). ``parent`` needs no reset: the path trace
  only reads cells the current query has seen. With an empty queue a free lane goes ``IDLE``.
* ``IDLE``: nothing left; the loop ends when every lane is idle.

Memory: ``(lanes + 1) * H * W`` cells of ``g, priority, h`` (float32) and ``parent`` (int32)
(one spare lane absorbs the unused reset slots), plus the ``(Q, max_path)`` path buffer;
the legal-move bytes are ``H * W`` for a shared map, ``Q * H * W`` for per-query maps.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import lax
from jaxtyping import Array, ArrayLike, Bool, Float, Int

from jaxplan import grid
from jaxplan.search._astar import LaneQuery, SearchArrays, expand_step
from jaxplan.search._common import (
    INF,
    SearchConfig,
    pack_moves,
    query_batch,
    reported_cost,
    search_config,
    search_status,
    trace_step,
    unreverse,
    valid_queries,
)
from jaxplan.status import Status

SEARCH, TRACE, FREE, IDLE = 0, 1, 2, 3
DEFAULT_RESETS = 8
"""Default of :func:`search_refill`'s (and :func:`jitted_refill`'s) ``resets``."""
DEFAULT_TRACE_UNROLL = 4
"""Default of :func:`search_refill`'s (and :func:`jitted_refill`'s) ``trace_unroll``."""
#: Columns of the per-lane query registers ``lane_query`` (one ``(L, 4)`` int32 array, so a
#: refill writes them in one scatter): valid (0 / 1), flat goal, flat start, map offset.
_VALID, _GOAL, _START, _MAP = range(4)
#: Columns of the per-query result rows ``results`` (``(Q + 1, 6)`` int32; row Q absorbs the
#: writes of lanes that finish nothing): status, g of the goal (float32 bits), path length,
#: expanded, generated, steps.
_STATUS, _G_GOAL, _PATH_LEN, _EXPANDED, _GENERATED, _STEPS = range(6)


class RefillResult(NamedTuple):
    """Per-query results of :func:`search_refill`: the
    :class:`~jaxplan.search.SearchResult` fields (leading axis Q), then the loop count."""

    found: Bool[Array, "Q"]  # (Q,), bool: a path to the goal was found
    status: Int[Array, "Q"]  # (Q,), int32: a jaxplan.Status code
    cost: Float[Array, "Q"]  # (Q,), float32: path_cost of `path` (one rounding); inf if not found
    path: Int[Array, "Q P 2"]  # (Q, max_path, 2), int32: (row, col) start -> goal, -1 padded
    path_len: Int[Array, "Q"]  # (Q,), int32: valid rows of `path` (0 if not found)
    expanded: Int[Array, "Q"]  # (Q,), int32: nodes moved to the closed list (as search_core)
    generated: Int[Array, "Q"]  # (Q,), int32: distinct nodes ever put on the open list
    steps: Int[Array, "Q"]  # (Q,), int32: search-loop iterations of this query (as search_core)
    iterations: Int[Array, ""]  # (), int32: while_loop iterations (useful = sum(steps) / (it * lanes))


class _RefillState(NamedTuple):
    """Loop state: ``L`` lanes (plus one spare lane of cells) working through ``Q`` queries."""

    arrays: SearchArrays  # per-cell ((L+1)*N,), rows (L, H): the lanes' searches
    heuristic: Float[Array, "LN"]  # ((L+1)*N,), float32: h of each lane's current goal
    phase: Int[Array, "L"]  # (L,), int32: SEARCH, TRACE, FREE or IDLE
    query: Int[Array, "L"]  # (L,), int32: the lane's current query (Q if none)
    expanded: Int[Array, "L"]  # (L,), int32: of the current query
    generated: Int[Array, "L"]  # (L,), int32
    steps: Int[Array, "L"]  # (L,), int32
    g_goal: Float[Array, "L"]  # (L,), float32: g of the goal when popped, inf before
    trace_node: Int[Array, "L"]  # (L,), int32: path trace: the next cell to write (-1 at the end)
    trace_len: Int[Array, "L"]  # (L,), int32: path trace: cells written
    next_query: Int[Array, ""]  # (), int32: first query not yet given to a lane
    iterations: Int[Array, ""]  # (), int32: loop iterations so far
    lane_query: Int[Array, "L 4"]  # (L, 4), int32: query registers (columns _VALID ... _MAP)
    lane_w: Float[Array, "L"]  # (L,), float32: weight of the lane's query
    results: Int[Array, "Q1 6"]  # (Q+1, 6), int32: per-query rows (columns _STATUS ... _STEPS)
    paths_rev: Int[Array, "QP"]  # (Q*P,), int32: reversed paths (goal first), -1 padded


def _refill_impl(occ, starts, goals, w, *, lanes, config: SearchConfig, resets, trace_unroll):
    occ = jnp.asarray(occ, bool)
    shared = occ.ndim == 2
    ht, wd = occ.shape[-2:]
    n = ht * wd
    q = starts.shape[0]
    L = int(lanes)
    R = max(1, min(int(resets), L))
    T = max(1, int(trace_unroll))
    cap = config.step_cap(n)
    pcap = config.path_capacity((ht, wd))
    w = jnp.asarray(w, jnp.float32)
    maps = occ[None] if shared else occ  # (M, H, W)

    # per-query validity (as search_core) and clipped flat start / goal
    valid_q, sc, gc = valid_queries(occ, starts, goals, w)
    s_q = grid.to_flat(sc, wd)
    g_q = grid.to_flat(gc, wd)
    moves = pack_moves(maps, config.diagonal)  # (M * N,)
    lane = jnp.arange(L, dtype=jnp.int32)
    base = lane * n
    oob = (L + 1) * n

    def heuristic_maps(goal_cells):  # (K, 2) -> (K, N)
        hm = jax.vmap(lambda gl: grid.heuristic_map(gl, (ht, wd), config.heuristic))(goal_cells)
        return hm.reshape(-1, n)

    def registers(qi):  # query registers of queries qi
        mb = jnp.zeros_like(qi) if shared else qi * n
        return jnp.stack([valid_q[qi].astype(jnp.int32), g_q[qi], s_q[qi], mb], axis=1)

    def fresh_rows(start_flat, prio0, h0):  # row minima of a fresh lane: only the start row is open
        rows = jnp.arange(ht, dtype=jnp.int32)[None]
        start_rc = grid.from_flat(start_flat, wd)
        at_start = rows == start_rc[:, :1]
        return (
            jnp.where(at_start, prio0[:, None], INF),
            jnp.where(at_start, h0[:, None], INF),
            jnp.where(at_start, start_rc[:, 1:], wd).astype(jnp.int32),
        )

    # the first L queries go to the L lanes before the loop (vectorised); the loop refills
    q0 = jnp.arange(L, dtype=jnp.int32)
    hm0 = heuristic_maps(gc[:L])
    sf0 = s_q[:L]
    h_s0 = jnp.take_along_axis(hm0, sf0[:, None], axis=1)[:, 0]
    p00 = grid.weighted_priority(w[:L], jnp.float32(0.0), h_s0)
    rp0, rh0, rc0 = fresh_rows(sf0, p00, h_s0)
    state = _RefillState(
        arrays=SearchArrays(
            g=jnp.full(((L + 1) * n,), INF).at[base + sf0].set(0.0),
            parent=jnp.full(((L + 1) * n,), -1, jnp.int32),
            priority=jnp.full(((L + 1) * n,), INF).at[base + sf0].set(p00),
            row_priority=rp0,
            row_h=rh0,
            row_col=rc0,
        ),
        heuristic=jnp.concatenate([hm0.reshape(-1), jnp.zeros((n,), jnp.float32)]),
        phase=jnp.full((L,), SEARCH, jnp.int32),
        query=q0,
        expanded=jnp.zeros((L,), jnp.int32),
        generated=jnp.ones((L,), jnp.int32),
        steps=jnp.zeros((L,), jnp.int32),
        g_goal=jnp.full((L,), INF),
        trace_node=jnp.full((L,), -1, jnp.int32),
        trace_len=jnp.zeros((L,), jnp.int32),
        next_query=jnp.int32(L),
        iterations=jnp.int32(0),
        lane_query=registers(q0),
        lane_w=w[:L],
        results=jnp.zeros((q + 1, 6), jnp.int32),
        paths_rev=jnp.full((q * pcap,), -1, jnp.int32),
    )

    def search_step(s: _RefillState):
        """One search_core expansion for every SEARCH lane; returns the new state fields."""
        valid = s.lane_query[:, _VALID] != 0
        goal = s.lane_query[:, _GOAL]
        srch = s.phase == SEARCH
        active = srch & valid & (s.steps < cap)
        lq = LaneQuery(active, goal, s.lane_w, base, s.lane_query[:, _MAP])
        ex = expand_step(s.arrays, lq, moves, s.heuristic, (ht, wd))
        upd = dict(
            arrays=ex.arrays,
            expanded=s.expanded + ex.popped.astype(jnp.int32),
            generated=s.generated + jnp.sum(ex.newly, axis=-1).astype(jnp.int32),
            steps=s.steps + active.astype(jnp.int32),
            g_goal=jnp.where(ex.is_goal, ex.g_popped, s.g_goal),
        )
        # ends: goal popped -> TRACE; invalid / empty / cap -> FREE with a status
        exhausted = active & ex.empty
        fail = srch & ~ex.is_goal & (~valid | exhausted | (s.steps >= cap))
        return upd, ex.is_goal, fail, exhausted, goal

    def body(s: _RefillState) -> _RefillState:
        upd, is_goal, fail, exhausted, goal = search_step(s)
        s = s._replace(**upd)
        # path trace (lanes that reached the goal this step start at once)
        start = s.lane_query[:, _START]
        tracing = (s.phase == TRACE) | is_goal
        node = jnp.where(is_goal, goal, s.trace_node)
        pos = jnp.where(is_goal, 0, s.trace_len)
        rev = s.paths_rev
        for _ in range(T):
            node, pos, rev = trace_step(s.arrays.parent, base, start, node, pos, rev, s.query, pcap, tracing)
        traced = tracing & ((node < 0) | (pos >= pcap))
        finish = fail | traced
        valid = s.lane_query[:, _VALID] != 0
        status = search_status(valid, traced, node >= 0, exhausted)
        row = jnp.stack(
            [
                status,
                lax.bitcast_convert_type(jnp.where(traced, s.g_goal, INF), jnp.int32),
                jnp.where(traced, pos, 0),
                s.expanded,
                jnp.where(valid, s.generated, 0),
                s.steps,
            ],
            axis=1,
        )
        s = s._replace(
            trace_node=node,
            trace_len=pos,
            paths_rev=rev,
            results=s.results.at[jnp.where(finish, s.query, q)].set(row),
            phase=jnp.where(finish, FREE, jnp.where(tracing, TRACE, s.phase)),
        )
        # refill: the k-th free lane takes query next_query + k (at most R per step)
        free = s.phase == FREE
        rank = jnp.cumsum(free.astype(jnp.int32)) - 1
        qnew = s.next_query + rank
        gets = free & (rank < R) & (qnew < q)
        to_idle = free & (qnew >= q)
        s = s._replace(
            phase=jnp.where(to_idle, IDLE, s.phase),
            query=jnp.where(to_idle, q, s.query),
            iterations=s.iterations + 1,
        )
        return lax.cond(jnp.any(gets), lambda s: _reset(s, gets), lambda s: s, s)

    def _reset(s: _RefillState, gets):
        sel = jnp.nonzero(gets, size=R, fill_value=L)[0].astype(jnp.int32)  # (R,) lanes, L = spare
        k = jnp.arange(R, dtype=jnp.int32)
        qn = s.next_query + k
        use = sel < L
        qn_c = jnp.minimum(qn, q - 1)
        hmaps = heuristic_maps(gc[qn_c])
        g, priority, hm = s.arrays.g, s.arrays.priority, s.heuristic
        inf_n = jnp.full((n,), INF)
        for j in range(R):
            off = (sel[j] * n,)
            g = lax.dynamic_update_slice(g, inf_n, off)
            priority = lax.dynamic_update_slice(priority, inf_n, off)
            hm = lax.dynamic_update_slice(hm, hmaps[j], off)
        sf = s_q[qn_c]
        h_s = jnp.take_along_axis(hmaps, sf[:, None], axis=1)[:, 0]
        p0 = grid.weighted_priority(w[qn_c], jnp.float32(0.0), h_s)
        sg = jnp.where(use, sel * n + sf, oob)
        rp, rh, rc = fresh_rows(sf, p0, h_s)
        li = jnp.where(use, sel, L)
        z = jnp.zeros((R,), jnp.int32)
        a = s.arrays
        return s._replace(
            arrays=a._replace(
                g=g.at[sg].set(0.0, mode="drop"),
                priority=priority.at[sg].set(p0, mode="drop"),
                row_priority=a.row_priority.at[li].set(rp, mode="drop"),
                row_h=a.row_h.at[li].set(rh, mode="drop"),
                row_col=a.row_col.at[li].set(rc, mode="drop"),
            ),
            heuristic=hm,
            phase=s.phase.at[li].set(SEARCH, mode="drop"),
            query=s.query.at[li].set(qn, mode="drop"),
            expanded=s.expanded.at[li].set(z, mode="drop"),
            generated=s.generated.at[li].set(z + 1, mode="drop"),
            steps=s.steps.at[li].set(z, mode="drop"),
            g_goal=s.g_goal.at[li].set(INF, mode="drop"),
            next_query=s.next_query + jnp.sum(use.astype(jnp.int32)),
            lane_query=s.lane_query.at[li].set(registers(qn_c), mode="drop"),
            lane_w=s.lane_w.at[li].set(w[qn_c], mode="drop"),
        )

    def cond(s: _RefillState):
        return jnp.any(s.phase != IDLE)

    s = lax.while_loop(cond, body, state)
    out = s.results[:q]
    plen = out[:, _PATH_LEN]
    path = unreverse(s.paths_rev.reshape(q, pcap), plen, wd)
    status = out[:, _STATUS]
    found = (status == Status.OK) | (status == Status.PATH_OVERFLOW)
    g_goal = lax.bitcast_convert_type(out[:, _G_GOAL], jnp.float32)  # inf unless found
    return RefillResult(
        found=found,
        status=status,
        # as search_core: the path's own length, the accumulated g where the path overflowed
        cost=reported_cost(found, status == Status.PATH_OVERFLOW, g_goal, path, plen),
        path=path,
        path_len=plen,
        expanded=out[:, _EXPANDED],
        generated=out[:, _GENERATED],
        steps=out[:, _STEPS],
        iterations=s.iterations,
    )


def jitted_refill(
    lanes: int,
    config: SearchConfig | None = None,
    resets: int = DEFAULT_RESETS,
    trace_unroll: int = DEFAULT_TRACE_UNROLL,
):
    """The jitted lane-refill search ``f(occ, starts, goals, w) -> RefillResult`` for these
    static settings (cached; arguments as in :func:`search_refill`, ``starts`` / ``goals``
    ``(Q, 2)``, ``w`` ``(Q,)``, ``Q >= lanes``), for callers that compile it ahead
    (``f.lower(...).compile()``) or place its arguments on devices."""
    return _jitted_refill(int(lanes), search_config(config), int(resets), int(trace_unroll))


@functools.cache
def _jitted_refill(lanes: int, config: SearchConfig, resets: int, trace_unroll: int):
    return jax.jit(
        functools.partial(_refill_impl, lanes=lanes, config=config, resets=resets, trace_unroll=trace_unroll)
    )


def search_refill(
    occ: Bool[ArrayLike, "H W"] | Bool[ArrayLike, "Q H W"],
    starts: Int[ArrayLike, "Q 2"],
    goals: Int[ArrayLike, "Q 2"],
    w: Float[ArrayLike, ""] | Float[ArrayLike, "Q"] | float = 0.5,
    *,
    lanes: int = 256,
    resets: int = DEFAULT_RESETS,
    trace_unroll: int = DEFAULT_TRACE_UNROLL,
    config: SearchConfig | None = None,
    **options: object,
) -> RefillResult:
    """Exact weighted A* on ``Q`` queries with ``lanes`` lanes refilled from a queue.

    Args:
      occ: ``(H, W)`` bool (one map shared by every query) or ``(Q, H, W)``.
      starts: ``(Q, 2)`` int ``(row, col)`` cells.
      goals: ``(Q, 2)`` int ``(row, col)`` cells.
      w: the weight, ``()`` or ``(Q,)``.
      lanes: lanes searched in parallel (static).
      resets: most lanes refilled per loop step (static; more free lanes wait a step).
      trace_unroll: parent pointers followed per step while reading a path back (static).
      config: the static search options, as :func:`jaxplan.search.search_core`.
      **options: its fields as keywords, replacing the config's.

    Returns:
      A :class:`RefillResult` with a leading ``Q`` axis on every per-query field.

    Every per-query field equals ``search_core``'s for that query (bit for bit). Queries are
    taken in the given order: put the hard ones first to shorten the tail.
    """
    q = query_batch(occ, starts, goals, w, names=("occ", "starts", "goals", "w"))
    occ = jnp.asarray(occ, bool)
    starts = jnp.asarray(starts, jnp.int32).reshape(q, 2)
    goals = jnp.asarray(goals, jnp.int32).reshape(q, 2)
    w = jnp.broadcast_to(jnp.asarray(w, jnp.float32), (q,))
    lanes = max(1, min(int(lanes), q))
    f = jitted_refill(lanes, search_config(config, **options), resets, trace_unroll)
    return f(occ, starts, goals, w)


__all__ = ["DEFAULT_RESETS", "DEFAULT_TRACE_UNROLL", "RefillResult", "jitted_refill", "search_refill"]
