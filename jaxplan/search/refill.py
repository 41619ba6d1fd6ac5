"""Exact weighted A* with **lane refill**: ``L`` lanes work through a queue of ``Q`` queries.

:func:`jaxplan.search.astar.search_batched` runs a fixed batch until its slowest lane ends,
so a chunk costs ``lanes x max steps`` slots while only ``sum of steps`` do work (18 % at
20 x 20, see BENCHMARKS.md). Here a lane that finishes its query loads the next one from
the queue inside the same ``lax.while_loop``, so the loop runs for about
``total steps / lanes`` iterations plus one tail.

Per query the results are bit-identical to :func:`~jaxplan.search.astar.search_core`
(status, cost, path, path_len, expanded, generated, steps; ``cost`` from the path's move
counts, :func:`jaxplan.search.common.path_cost`): the expansion step is the same
code (same keys, same ``(key, h, flat index)`` tie-break, same strict-improvement rule, no
reopening); only the bookkeeping around it differs. A lane is in one of four phases:

* ``SEARCH``: one expansion per loop step, exactly as in ``search_core`` (``steps`` counts
  these iterations). It ends on the goal pop (-> ``TRACE``), an empty open list, the
  ``max_expansions`` cap or an invalid query (-> ``FREE``, result written).
* ``TRACE``: the path is read back from the lane's parent array, ``trace_unroll`` parent
  pointers per loop step, into a ``(Q, max_path)`` output buffer (goal -> start; reversed
  once after the loop). Then the result is written (-> ``FREE``).
* ``FREE``: waiting for a reset. At most ``resets`` lanes are reset per loop step (the
  ``k``-th free lane in lane order gets query ``next_q + k``; vectorised by a cumsum): its
  slices of ``g`` and ``key`` become inf and its heuristic map is recomputed for the new
  goal (contiguous ``dynamic_update_slice`` writes, O(H * W) per query, skipped by a
  ``lax.cond`` in steps where no lane is free). ``parent`` needs no reset: the path trace
  only reads cells the current query has seen. With an empty queue a free lane goes ``IDLE``.
* ``IDLE``: nothing left; the loop ends when every lane is idle.

Memory: ``(lanes + 1) * H * W`` cells of ``g, key, h`` (float32) and ``parent`` (int32)
(one spare lane absorbs the unused reset slots), plus the ``(Q, max_path)`` path buffer;
the legal-move bytes are ``H * W`` for a shared map, ``Q * H * W`` for per-query maps.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from jaxplan import grid
from jaxplan.search.astar import AStarResult, _expand_step, default_max_path
from jaxplan.search.common import path_cost
from jaxplan.status import Status

_INF = np.float32(np.inf)
SEARCH, TRACE, FREE, IDLE = 0, 1, 2, 3


class RefillResult(NamedTuple):
    """Per-query results of :func:`search_refill` (leading axis Q), plus loop counters."""

    found: jax.Array  # (Q,) bool
    status: jax.Array  # (Q,) int32 jaxplan.Status
    cost: jax.Array  # (Q,) float32: n_straight + n_diag * sqrt 2 of `path` (one rounding), inf if not found
    path: jax.Array  # (Q, max_path, 2) int32, -1 padded
    path_len: jax.Array  # (Q,) int32
    expanded: jax.Array  # (Q,) int32
    generated: jax.Array  # (Q,) int32
    steps: jax.Array  # (Q,) int32: search-loop iterations of this query (as search_core)
    iterations: jax.Array  # () int32: while_loop iterations (useful = sum(steps) / (it * lanes))


class _S(NamedTuple):
    g: jax.Array  # ((L+1)*N,) float32
    key: jax.Array  # ((L+1)*N,) float32
    parent: jax.Array  # ((L+1)*N,) int32
    hm: jax.Array  # ((L+1)*N,) float32 heuristic of the lane's current goal
    row_key: jax.Array  # (L, H)
    row_h: jax.Array
    row_col: jax.Array
    phase: jax.Array  # (L,) int32
    qid: jax.Array  # (L,) int32 current query (Q if none)
    expanded: jax.Array  # (L,)
    generated: jax.Array
    steps: jax.Array
    cost: jax.Array  # (L,) float32 g of the goal when popped
    node: jax.Array  # (L,) int32 path trace: current node
    pos: jax.Array  # (L,) int32 path trace: cells written
    next_q: jax.Array  # () int32
    it: jax.Array  # () int32
    lp: jax.Array  # (L, 4) int32 per-lane query registers: valid, goal, start, map offset
    lw: jax.Array  # (L,) float32 weight of the lane's query
    out: jax.Array  # (Q+1, 6) int32: status, cost bits, path_len, expanded, generated, steps
    o_rev: jax.Array  # (Q*P,) int32 reversed paths (goal first)


def _refill_impl(
    occ, starts, goals, w, *, lanes, heuristic, diagonal, max_expansions, max_path, resets, trace_unroll
):
    occ = jnp.asarray(occ, bool)
    shared = occ.ndim == 2
    h, wd = occ.shape[-2:]
    n = h * wd
    q = starts.shape[0]
    L = int(lanes)
    R = max(1, min(int(resets), L))
    T = max(1, int(trace_unroll))
    cap = n if max_expansions is None else int(max_expansions)
    pcap = default_max_path((h, wd)) if max_path is None else int(max_path)
    starts = jnp.asarray(starts, jnp.int32)
    goals = jnp.asarray(goals, jnp.int32)
    w = jnp.asarray(w, jnp.float32)
    hi = jnp.array([h - 1, wd - 1], jnp.int32)
    maps = occ[None] if shared else occ  # (M, H, W)

    # per-query validity (as search_core) and clipped flat start / goal
    def free_at(rc, mi):
        inside = grid.in_bounds(rc, (h, wd))
        rcc = jnp.clip(rc, 0, hi)
        return inside & ~maps[mi, rcc[:, 0], rcc[:, 1]]

    mi = jnp.zeros((q,), jnp.int32) if shared else jnp.arange(q, dtype=jnp.int32)
    valid_q = free_at(starts, mi) & free_at(goals, mi) & (w >= 0.0) & (w <= 1.0)
    sc, gc = jnp.clip(starts, 0, hi), jnp.clip(goals, 0, hi)
    s_q = sc[:, 0] * wd + sc[:, 1]
    g_q = gc[:, 0] * wd + gc[:, 1]

    legal = jax.vmap(lambda o: grid.move_mask(o, diagonal))(maps)  # (M, 8, H, W)
    bits = jnp.left_shift(jnp.uint8(1), jnp.arange(8, dtype=jnp.uint8))
    moves = jnp.sum(jnp.where(legal, bits[None, :, None, None], jnp.uint8(0)), axis=1, dtype=jnp.uint8)
    moves = moves.reshape(-1)  # (M * N,)
    lane = jnp.arange(L, dtype=jnp.int32)
    base = lane * n
    oob = (L + 1) * n

    def regs(qi):  # per-lane registers of queries qi
        mb = jnp.zeros_like(qi) if shared else qi * n
        return jnp.stack([valid_q[qi].astype(jnp.int32), g_q[qi], s_q[qi], mb], axis=1)

    state = _S(
        g=jnp.full(((L + 1) * n,), _INF),
        key=jnp.full(((L + 1) * n,), _INF),
        parent=jnp.full(((L + 1) * n,), -1, jnp.int32),
        hm=jnp.zeros(((L + 1) * n,), jnp.float32),
        row_key=jnp.full((L, h), _INF),
        row_h=jnp.full((L, h), _INF),
        row_col=jnp.full((L, h), wd, jnp.int32),
        phase=jnp.full((L,), FREE, jnp.int32),
        qid=jnp.full((L,), q, jnp.int32),
        expanded=jnp.zeros((L,), jnp.int32),
        generated=jnp.zeros((L,), jnp.int32),
        steps=jnp.zeros((L,), jnp.int32),
        cost=jnp.full((L,), _INF),
        node=jnp.full((L,), -1, jnp.int32),
        pos=jnp.zeros((L,), jnp.int32),
        next_q=jnp.int32(0),
        it=jnp.int32(0),
        lp=jnp.zeros((L, 4), jnp.int32),
        lw=jnp.zeros((L,), jnp.float32),
        out=jnp.zeros((q + 1, 6), jnp.int32),
        o_rev=jnp.full((q * pcap,), -1, jnp.int32),
    )
    # the first L queries go to the L lanes before the loop (vectorised); the loop refills
    q0 = jnp.arange(L, dtype=jnp.int32)
    hm0 = jax.vmap(lambda gl: grid.heuristic_map(gl, (h, wd), heuristic))(gc[:L]).reshape(L, n)
    sf0 = s_q[:L]
    h_s0 = jnp.take_along_axis(hm0, sf0[:, None], axis=1)[:, 0]
    k00 = grid.weighted_key(w[:L], jnp.float32(0.0), h_s0)
    rows0 = jnp.arange(h, dtype=jnp.int32)[None]
    srow0 = (sf0 // wd)[:, None]
    state = state._replace(
        g=state.g.at[base + sf0].set(0.0),
        key=state.key.at[base + sf0].set(k00),
        hm=jnp.concatenate([hm0.reshape(-1), jnp.zeros((n,), jnp.float32)]),
        row_key=jnp.where(rows0 == srow0, k00[:, None], _INF),
        row_h=jnp.where(rows0 == srow0, h_s0[:, None], _INF),
        row_col=jnp.where(rows0 == srow0, (sf0 % wd)[:, None], wd).astype(jnp.int32),
        phase=jnp.full((L,), SEARCH, jnp.int32),
        qid=q0,
        generated=jnp.ones((L,), jnp.int32),
        next_q=jnp.int32(L),
        lp=regs(q0),
        lw=w[:L],
    )

    def search_step(s: _S):
        """One search_core expansion for every SEARCH lane; returns the new state arrays."""
        valid = s.lp[:, 0] != 0
        w_l = s.lw
        g_flat = s.lp[:, 1]
        mbase = s.lp[:, 3]
        srch = s.phase == SEARCH
        active = srch & valid & (s.steps < cap)
        st = _expand_step(
            s.g,
            s.parent,
            s.key,
            s.row_key,
            s.row_h,
            s.row_col,
            active,
            g_flat,
            w_l,
            base,
            mbase,
            moves,
            s.hm,
            (h, wd),
        )
        is_goal, empty = st.is_goal, st.empty
        upd = dict(
            g=st.g,
            parent=st.parent,
            key=st.key,
            row_key=st.row_key,
            row_h=st.row_h,
            row_col=st.row_col,
            expanded=s.expanded + st.pop.astype(jnp.int32),
            generated=s.generated + jnp.sum(st.newly, axis=-1).astype(jnp.int32),
            steps=s.steps + active.astype(jnp.int32),
            cost=jnp.where(is_goal, st.g_pop, s.cost),
        )
        # ends: goal popped -> TRACE; invalid / empty / cap -> FREE with a status
        fail = srch & ~is_goal & (~valid | (active & empty) | (s.steps >= cap))
        fail_status = jnp.where(
            ~valid, Status.INVALID_INPUT, jnp.where(active & empty, Status.NO_PATH, Status.OUT_OF_STEPS)
        ).astype(jnp.int32)
        return upd, is_goal, fail, fail_status, g_flat

    def body(s: _S) -> _S:
        upd, is_goal, fail, fail_status, g_flat = search_step(s)
        s = s._replace(**upd)
        # path trace (lanes that reached the goal this step start at once)
        s_flat = s.lp[:, 2]
        tracing = (s.phase == TRACE) | is_goal
        node = jnp.where(is_goal, g_flat, s.node)
        pos = jnp.where(is_goal, 0, s.pos)
        rev = s.o_rev
        for _ in range(T):
            live = tracing & (node >= 0) & (pos < pcap)
            rev = rev.at[jnp.where(live, s.qid * pcap + pos, q * pcap)].set(node, mode="drop")
            nxt = jnp.where(node == s_flat, -1, s.parent[base + jnp.maximum(node, 0)])
            node = jnp.where(live, nxt, node)
            pos = pos + live.astype(jnp.int32)
        traced = tracing & ((node < 0) | (pos >= pcap))
        ok_status = jnp.where(node >= 0, Status.PATH_OVERFLOW, Status.OK).astype(jnp.int32)
        finish = fail | traced
        status = jnp.where(traced, ok_status, fail_status)
        valid = s.lp[:, 0] != 0
        oi = jnp.where(finish, s.qid, q)
        row = jnp.stack(
            [
                status,
                lax.bitcast_convert_type(jnp.where(traced, s.cost, _INF), jnp.int32),
                jnp.where(traced, pos, 0),
                s.expanded,
                jnp.where(valid, s.generated, 0),
                s.steps,
            ],
            axis=1,
        )
        s = s._replace(
            node=node,
            pos=pos,
            o_rev=rev,
            out=s.out.at[oi].set(row),
            phase=jnp.where(finish, FREE, jnp.where(tracing, TRACE, s.phase)),
        )
        # refill: the k-th free lane takes query next_q + k (at most R per step)
        free = s.phase == FREE
        rank = jnp.cumsum(free.astype(jnp.int32)) - 1
        qnew = s.next_q + rank
        gets = free & (rank < R) & (qnew < q)
        to_idle = free & (qnew >= q)
        s = s._replace(phase=jnp.where(to_idle, IDLE, s.phase), qid=jnp.where(to_idle, q, s.qid), it=s.it + 1)
        return lax.cond(jnp.any(gets), lambda s: _reset(s, gets), lambda s: s, s)

    def _reset(s: _S, gets):
        sel = jnp.nonzero(gets, size=R, fill_value=L)[0].astype(jnp.int32)  # (R,) lanes, L = spare
        k = jnp.arange(R, dtype=jnp.int32)
        qn = s.next_q + k
        use = sel < L
        qn_c = jnp.minimum(qn, q - 1)
        hmaps = jax.vmap(lambda gl: grid.heuristic_map(gl, (h, wd), heuristic))(gc[qn_c]).reshape(R, n)
        g, key, hm = s.g, s.key, s.hm
        inf_n = jnp.full((n,), _INF)
        for j in range(R):
            off = (sel[j] * n,)
            g = lax.dynamic_update_slice(g, inf_n, off)
            key = lax.dynamic_update_slice(key, inf_n, off)
            hm = lax.dynamic_update_slice(hm, hmaps[j], off)
        sf = s_q[qn_c]
        h_s = jnp.take_along_axis(hmaps, sf[:, None], axis=1)[:, 0]
        k0 = grid.weighted_key(w[qn_c], jnp.float32(0.0), h_s)
        sg = jnp.where(use, sel * n + sf, oob)
        g = g.at[sg].set(0.0, mode="drop")
        key = key.at[sg].set(k0, mode="drop")
        # row minima of the fresh lane: only the start row holds an open node
        rows = jnp.arange(h, dtype=jnp.int32)[None]
        srow = (sf // wd)[:, None]
        rk = jnp.where(rows == srow, k0[:, None], _INF)
        rh = jnp.where(rows == srow, h_s[:, None], _INF)
        rc = jnp.where(rows == srow, (sf % wd)[:, None], wd).astype(jnp.int32)
        li = jnp.where(use, sel, L)
        z = jnp.zeros((R,), jnp.int32)
        return s._replace(
            g=g,
            key=key,
            hm=hm,
            row_key=s.row_key.at[li].set(rk, mode="drop"),
            row_h=s.row_h.at[li].set(rh, mode="drop"),
            row_col=s.row_col.at[li].set(rc, mode="drop"),
            phase=s.phase.at[li].set(SEARCH, mode="drop"),
            qid=s.qid.at[li].set(qn, mode="drop"),
            expanded=s.expanded.at[li].set(z, mode="drop"),
            generated=s.generated.at[li].set(z + 1, mode="drop"),
            steps=s.steps.at[li].set(z, mode="drop"),
            cost=s.cost.at[li].set(_INF, mode="drop"),
            next_q=s.next_q + jnp.sum(use.astype(jnp.int32)),
            lp=s.lp.at[li].set(regs(qn_c), mode="drop"),
            lw=s.lw.at[li].set(w[qn_c], mode="drop"),
        )

    def cond(s: _S):
        return jnp.any(s.phase != IDLE)

    s = lax.while_loop(cond, body, state)
    plen = s.out[:q, 2]
    rev = s.o_rev.reshape(q, pcap)
    j = jnp.arange(pcap)[None]
    idx = jnp.clip(plen[:, None] - 1 - j, 0, pcap - 1)
    flat = jnp.where(j < plen[:, None], jnp.take_along_axis(rev, idx, axis=1), -1)
    path = jnp.where(flat[..., None] >= 0, grid.from_flat(jnp.maximum(flat, 0), wd), -1).astype(jnp.int32)
    status = s.out[:q, 0]
    found = (status == Status.OK) | (status == Status.PATH_OVERFLOW)
    g_goal = lax.bitcast_convert_type(s.out[:q, 1], jnp.float32)  # inf unless found
    return RefillResult(
        found=found,
        status=status,
        # as search_core: the path's own length, the accumulated g where the path overflowed
        cost=jnp.where(status == Status.OK, path_cost(path, plen), g_goal),
        path=path,
        path_len=plen,
        expanded=s.out[:q, 3],
        generated=s.out[:q, 4],
        steps=s.out[:q, 5],
        iterations=s.it,
    )


@functools.cache
def _refill_fn(lanes, heuristic, diagonal, max_expansions, max_path, resets, trace_unroll):
    return jax.jit(
        functools.partial(
            _refill_impl,
            lanes=lanes,
            heuristic=heuristic,
            diagonal=diagonal,
            max_expansions=max_expansions,
            max_path=max_path,
            resets=resets,
            trace_unroll=trace_unroll,
        )
    )


def search_refill(
    occ,
    starts,
    goals,
    w=0.5,
    *,
    lanes: int = 256,
    heuristic: str = "euclidean",
    diagonal: str = "no_corner_cutting",
    max_expansions: int | None = None,
    max_path: int | None = None,
    resets: int = 8,
    trace_unroll: int = 4,
) -> RefillResult:
    """Exact weighted A* on ``Q`` queries with ``lanes`` lanes refilled from a queue.

    Args:
      occ: ``bool[H, W]`` (one map shared by every query) or ``bool[Q, H, W]``.
      starts, goals: ``int[Q, 2]``; w: scalar or ``(Q,)``.
      lanes: lanes searched in parallel (static). resets: most lanes refilled per loop step
        (static; more free lanes wait a step). trace_unroll: parent pointers followed per
        step while reading a path back (static).
      heuristic, diagonal, max_expansions, max_path: as :func:`jaxplan.search.astar.search_core`.

    Every per-query field equals ``search_core``'s for that query (bit for bit). Queries are
    taken in the given order: put the hard ones first to shorten the tail.
    """
    occ = jnp.asarray(occ, bool)
    starts = jnp.asarray(starts, jnp.int32).reshape(-1, 2)
    goals = jnp.asarray(goals, jnp.int32).reshape(-1, 2)
    q = starts.shape[0]
    w = jnp.broadcast_to(jnp.asarray(w, jnp.float32), (q,))
    lanes = max(1, min(int(lanes), q))
    f = _refill_fn(
        lanes,
        heuristic,
        diagonal,
        None if max_expansions is None else int(max_expansions),
        None if max_path is None else int(max_path),
        int(resets),
        int(trace_unroll),
    )
    return f(occ, starts, goals, w)


def as_astar_fields(res: RefillResult) -> dict:
    """The :class:`~jaxplan.search.astar.AStarResult` fields that :func:`search_refill` returns."""
    return {k: getattr(res, k) for k in AStarResult._fields if k in RefillResult._fields}


__all__ = ["RefillResult", "as_astar_fields", "search_refill"]
