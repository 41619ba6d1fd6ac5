"""Exact weighted A* (paper eq. 7-12) as a pure, jittable, vmappable function of one map.

The key is the paper's eq. (8), ``f = w * g + (1 - w) * h`` with ``w`` in [0, 1]. This is
weighted A* in disguise: ``f = w * (g + eps * h)`` with ``eps = (1 - w) / w``, so
``w = 0.5`` is plain A*, ``w = 1`` is Dijkstra (``h`` ignored), ``w = 0`` is greedy
best-first (``g`` ignored). With an admissible heuristic (``euclidean``, ``chebyshev`` and
``octile`` are admissible on the 8-connected grid with cost sqrt(2) diagonals) the path is
optimal for ``w >= 0.5``; below that its cost is at most ``eps`` times the optimum (closed
nodes are never reopened; that is the standard bounded-suboptimal weighted A*).
``manhattan`` overestimates a diagonal move (2 for a move of cost sqrt(2)), so it is *not*
admissible here: costs are then bounded by ``max(1, eps) * sqrt(2)`` times the optimum.

Semantics pinned down here and reproduced by the plain-Python reference in the tests:

* All arithmetic is float32. ``g`` accumulates moves of cost 1 and ``float32(sqrt 2)``; the
  key is ``fl(fl(w * g) + fl((1 - w) * h))`` (see :func:`jaxplan.grid.weighted_key`, which
  stops XLA from fusing it into an FMA so the bits match a NumPy reference).
* Tie-break: the open node with the smallest ``(key, h, flat index)`` is expanded first.
* A neighbour is (re)opened when its new ``g`` is strictly smaller; closed nodes are final.
* ``expanded`` counts nodes moved to the closed list, start and goal included; ``generated``
  counts distinct nodes ever put on the open list, the start included.
* ``cost`` is the length of the returned path from its move counts,
  ``n_straight + n_diag * float32(sqrt 2)`` rounded to float32 once
  (:func:`jaxplan.search.common.path_cost`), not the float32 ``g`` the search accumulated
  move by move (1777.9921 against 1777.9971 for 1440 straight and 239 diagonal moves); the
  keys stay float32 sums. ``inf`` when there is no path; with ``PATH_OVERFLOW`` (the buffer
  holds only the path's last ``max_path`` cells) it is the accumulated ``g`` of the goal.

JAX adaptation. The binary heap is replaced by a dense key array plus a per-row minimum
(``row_key, row_h, row_col``, one entry per map row). Selecting the next node is a min over
the H row minima; after an expansion the two neighbouring rows only *merge* their old
minimum with their (at most three) improved neighbours, since keys only decrease there, and
only the expanded node's own row is re-reduced in full (its minimum left it). One expansion
thus costs O(H + W) vector work instead of the O(H * W) of a whole-grid argmin, with no
data-dependent shapes. The loop is a ``lax.while_loop`` capped statically at
``max_expansions`` (default ``H * W``, which can never be hit, since each node is expanded
at most once). The path is read back from the parent array into a fixed buffer of
``max_path`` cells padded with ``-1``.

Batching. The search is written on an explicit batch axis (:func:`search_batched`), and
:func:`search_core` (one map) is a ``jax.custom_batching.custom_vmap`` function whose
batching rule calls it: a plain ``vmap`` of a ``while_loop`` with a per-lane condition makes
XLA ``select`` between the old and new value of *every* state array of every lane at every
step (O(B * H * W) per step, plus copies), which is what made the straightforward version
slower than a Python heapq A*. Here the loop condition is the scalar ``any(active)``,
finished lanes do O(1) masked no-op updates (scatters to a dropped index), and nested
``vmap`` (maps x weights) folds into the one batch axis. Per-cell state is flat over
``B * H * W`` (one 1-D gather / scatter per array per step): ``g``, ``parent`` and ``key``
only; "seen" is ``g < inf`` and "closed" is ``g < inf and key == inf``, so no mask arrays are
scattered, and the popped node's key reset shares the neighbours' scatter. The legal moves
of every cell are packed into one ``uint8`` before the loop (one gather per expansion
instead of 24 occupancy look-ups), and the tie-break reductions are plain ``min`` over an
iota (XLA:CPU vectorises them; the (value, index) reduction of ``argmax`` it does not).
Measured on the 2-core CPU (BENCHMARKS.md, same maps, batch 256 of 64 x 64): 32.7 ms per map
before, 2.0 ms after; the pieces, in order: no whole-state select 2.9x, derived masks 1.9x,
min-over-iota 1.35x, incremental neighbour rows 1.4x, packed moves within noise (kept: it
also removes 24 gathers from the compiled loop). A two-level (segment) tree over each row
was not tried: at these widths the full re-reduction of one row is already a minority of
the step, which is dominated by the ~20 small gathers / scatters of a lane-step (about
0.4 us per lane-step at 20 x 20, 0.75 us at 64 x 64).

In-place updates. XLA keeps the scatters into the loop-carried ``g`` / ``key`` / ``parent``
buffers in place only if every read of the old buffer is ordered before the scatter. A new
key computed from ``g_new`` (a gather of the old ``g``) reached the key scatter, which XLA
did not order before the ``g`` scatter, so it copied the whole ``g`` buffer twice per
iteration (O(B H W) per expansion; an ``optimization_barrier`` did not help, fusion
re-reads the old buffer behind it). The new keys and the popped node's ``g`` are therefore
read back from the *updated* ``g`` (equal values): one lane on an empty map, per expansion,
64 x 64 4.5 -> 2.5 us, 256 x 256 20.6 -> 3.6 us, 512 x 512 156 -> 18 us. What remains at
512 x 512 is XLA:CPU's cost model: gathers from a buffer of more than 512 KiB are split into
two thread-pool tasks (about 1.5 us of dispatch each; on one core the same step takes
about 2 us). The move byte is widened to int32 before its bit test: the uint8 version,
fused with the g reads, crashed LLVM's AVX-512 instruction selection (jaxlib 0.10.2).
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax
from jax.custom_batching import custom_vmap
from jaxtyping import Array, Bool, Float, Int

from jaxplan import grid
from jaxplan.search.common import path_cost
from jaxplan.status import Status

_INF = np.float32(np.inf)

#: Number of times the A* core has been traced (a test checks sweeps do not retrace).
TRACE_COUNT = 0


class AStarResult(NamedTuple):
    """Result of one search (add a leading batch axis under ``vmap``)."""

    found: Bool[Array, ""]  # (), bool: a path to the goal was found
    status: Int[Array, ""]  # (), int32: a jaxplan.Status code
    cost: Float[
        Array, ""
    ]  # (), float32: n_straight + n_diag * sqrt 2 of `path`, one rounding; inf if not found
    path: Int[Array, "P 2"]  # (max_path, 2), int32: (row, col) from start to goal, -1 padded
    path_len: Int[Array, ""]  # (), int32: number of valid rows of `path` (0 if not found)
    expanded: Int[Array, ""]  # (), int32: nodes moved to the closed list (start, goal included)
    generated: Int[Array, ""]  # (), int32: distinct nodes ever put on the open list
    steps: Int[Array, ""]  # (), int32: loop iterations this lane did useful work
    closed: Bool[Array, "H W"]  # (H, W), bool: the closed list (expanded nodes), for figures
    opened: Bool[Array, "H W"]  # (H, W), bool: every node ever generated


class _State(NamedTuple):
    """Loop state of a batch of ``B`` searches; per-cell arrays are flat over ``B * H * W``."""

    g: Float[Array, "BN"]  # (B*H*W,), float32, inf if unseen
    parent: Int[Array, "BN"]  # (B*H*W,), int32 flat index within its map, -1 if none
    key: Float[Array, "BN"]  # (B*H*W,), float32: key of open nodes, inf elsewhere
    # seen = isfinite(g), closed = isfinite(g) & (key == inf): no separate masks to scatter
    row_key: Float[Array, "B H"]  # per-row minimum key (inf if the row has no open node)
    row_h: Float[Array, "B H"]  # h of that row's best node
    row_col: Int[Array, "B H"]  # column of that row's best node
    expanded: Int[Array, "B"]
    generated: Int[Array, "B"]
    steps: Int[Array, "B"]
    done: Bool[Array, "B"]
    found: Bool[Array, "B"]


def _row_best(keys, hs):
    """Lexicographic (key, h, col) minimum of each row of ``keys`` / ``hs`` (..., W)."""
    kmin = jnp.min(keys, axis=-1)
    m = keys == kmin[..., None]
    hmin = jnp.min(jnp.where(m, hs, _INF), axis=-1)
    # a plain min over an iota, not argmax: XLA:CPU vectorises min but not the (value, index)
    # reduction of argmax; an all-inf row gives col W (never read: its key is inf)
    iota = lax.broadcasted_iota(jnp.int32, keys.shape, keys.ndim - 1)
    col = jnp.min(jnp.where(m & (hs == hmin[..., None]), iota, keys.shape[-1]), axis=-1)
    return kmin, hmin, col


#: Neighbours (indices into grid.OFFSETS) in the row above / below the expanded node.
_UP = np.array([k for k, (dr, _) in enumerate(grid.OFFSETS.tolist()) if dr == -1])
_DOWN = np.array([k for k, (dr, _) in enumerate(grid.OFFSETS.tolist()) if dr == 1])


def _lex_min(keys, hs, cols):
    """Lexicographic (key, h, col) minimum over the last axis of candidate triples."""
    kmin = jnp.min(keys, axis=-1)
    m = keys == kmin[..., None]
    hmin = jnp.min(jnp.where(m, hs, _INF), axis=-1)
    cmin = jnp.min(jnp.where(m & (hs == hmin[..., None]), cols, jnp.iinfo(jnp.int32).max), axis=-1)
    return kmin, hmin, cmin


class _Step(NamedTuple):
    """What one expansion step changes (all with a leading lane axis)."""

    g: Array  # (L*N,) float32
    parent: Array  # (L*N,) int32
    key: Array  # (L*N,) float32
    row_key: Array  # (L, H) float32
    row_h: Array  # (L, H) float32
    row_col: Array  # (L, H) int32
    pop: Array  # (L,) bool: a node was moved to the closed list
    is_goal: Array  # (L,) bool: that node is the goal
    empty: Array  # (L,) bool: the open list is empty
    newly: Array  # (L, 8) bool: neighbours opened for the first time
    g_pop: Array  # (L,) float32: g of the popped node


def _expand_step(
    g0, parent0, key0, row_key, row_h, row_col, active, g_flat, w, base, move_base, moves, h_flat, shape
):
    """One exact A* expansion for every active lane (shared by the chunked and refill loops).

    ``base`` offsets each lane's cells in the flat ``g`` / ``parent`` / ``key`` / ``h_flat``
    arrays, ``move_base`` its cells in ``moves`` (packed legal-move bytes). Inactive lanes do
    masked no-op updates (scatters to a dropped index).
    """
    n_lanes, h = row_key.shape
    wd = shape[1]
    oob = g0.shape[0]
    hi = jnp.array([h - 1, wd - 1], jnp.int32)
    lane = jnp.arange(n_lanes, dtype=jnp.int32)
    move_cost = jnp.asarray(grid.MOVE_COST)
    offs = jnp.asarray(grid.OFFSETS)
    bits = jnp.left_shift(jnp.int32(1), jnp.arange(8, dtype=jnp.int32))

    kmin = jnp.min(row_key, axis=-1)
    m = row_key == kmin[:, None]
    hmin = jnp.min(jnp.where(m, row_h, _INF), axis=-1)
    iota_h = lax.broadcasted_iota(jnp.int32, (n_lanes, h), 1)
    r = jnp.min(jnp.where(m & (row_h == hmin[:, None]), iota_h, h - 1), axis=-1)
    empty = kmin == _INF
    pop = active & ~empty
    c = jnp.clip(jnp.take_along_axis(row_col, r[:, None], axis=-1)[:, 0], 0, wd - 1)
    cur_flat = r * wd + c
    cur_glob = base + cur_flat
    is_goal = pop & (cur_flat == g_flat)

    cur = jnp.stack([r, c], axis=-1)  # (L, 2)
    nbr = jnp.clip(cur[:, None, :] + offs[None], 0, hi)  # (L, 8, 2)
    # the byte is widened before the bit test: a uint8 compare fused with the g / key reads
    # hit an LLVM instruction-selection failure on AVX-512 (XLA:CPU, jaxlib 0.10.2)
    ok = (moves[move_base + cur_flat].astype(jnp.int32)[:, None] & bits[None]) != 0  # (L, 8)
    nbr_glob = base[:, None] + nbr[..., 0] * wd + nbr[..., 1]  # (L, 8)
    g_cur = g0[cur_glob]
    g_new = g_cur[:, None] + move_cost[None]
    expand = pop & ~is_goal
    g_nbr = g0[nbr_glob]
    closed_nbr = (g_nbr < _INF) & (key0[nbr_glob] == _INF)
    better = ok & expand[:, None] & ~closed_nbr & (g_new < g_nbr)
    newly = better & (g_nbr == _INF)
    # invalid / not-improving moves scatter out of range and are dropped (their clipped
    # cells may coincide with a real neighbour); the popped node's key becomes inf in the
    # same scatter (it is never one of its own legal neighbours)
    tgt = jnp.where(better, nbr_glob, oob)
    g = g0.at[tgt.reshape(-1)].set(g_new.reshape(-1), mode="drop")
    parent = parent0.at[tgt.reshape(-1)].set(
        jnp.broadcast_to(cur_flat[:, None], (n_lanes, 8)).reshape(-1), mode="drop"
    )
    h_nbr = h_flat[nbr_glob]
    # the new keys read g back from the *updated* buffer (equal to g_new where it matters):
    # computed from g_new, they would read g0 outside the g scatter's operands, and XLA then
    # copies the whole g buffer (twice) every iteration to keep the scatter in place
    new_key = grid.weighted_key(w[:, None], g[nbr_glob], h_nbr)
    ktgt = jnp.concatenate([jnp.where(pop, cur_glob, oob)[:, None], tgt], axis=1).reshape(-1)
    kval = jnp.concatenate([jnp.full((n_lanes, 1), _INF), new_key], axis=1).reshape(-1)
    key = key0.at[ktgt].set(kval, mode="drop")

    # Row minima. Keys only decrease, except the popped node's, which leaves row r: rows
    # r - 1 and r + 1 merge their old best with their <= 3 improved neighbours (O(1));
    # only row r is re-reduced in full (O(W)).
    cand_k = jnp.where(better, new_key, _INF)  # (L, 8)
    cand_c = nbr[..., 1]
    tg, vk, vh, vc = [], [], [], []
    for dr, ks in ((-1, _UP), (1, _DOWN)):
        rr = r + dr
        inside = (rr >= 0) & (rr < h) & pop
        rrc = jnp.clip(rr, 0, h - 1)[:, None]
        mk, mh, mc = _lex_min(
            jnp.concatenate([jnp.take_along_axis(row_key, rrc, axis=1), cand_k[:, ks]], axis=1),
            jnp.concatenate([jnp.take_along_axis(row_h, rrc, axis=1), h_nbr[:, ks]], axis=1),
            jnp.concatenate([jnp.take_along_axis(row_col, rrc, axis=1), cand_c[:, ks]], axis=1),
        )
        tg.append(jnp.where(inside, lane * h + rrc[:, 0], n_lanes * h))
        vk.append(mk)
        vh.append(mh)
        vc.append(mc)
    grow = lane * h + r
    rk, rh, rc = _row_best(key.reshape(-1, wd)[grow], h_flat.reshape(-1, wd)[grow])
    # inactive lanes would rewrite their own (unchanged) rows: drop them instead
    tg.append(jnp.where(pop, grow, n_lanes * h))
    vk.append(rk)
    vh.append(rh)
    vc.append(rc)
    gtgt = jnp.concatenate(tg)

    def put(rows, vals):
        return rows.reshape(-1).at[gtgt].set(jnp.concatenate(vals), mode="drop").reshape(n_lanes, h)

    # g of the popped node read back from the updated buffer (unchanged there): a read of g0
    # that is not an operand of the g scatter would bring the per-step buffer copy back
    g_pop = g[cur_glob]
    return _Step(
        g, parent, key, put(row_key, vk), put(row_h, vh), put(row_col, vc), pop, is_goal, empty, newly, g_pop
    )


def _search_batched_impl(occ, start, goal, w, *, heuristic, diagonal, max_expansions, max_path):
    """The search on an explicit batch: ``occ (B, H, W)``, ``start, goal (B, 2)``, ``w (B,)``.

    The loop condition is the scalar ``any(active)``, so no per-step select over the whole
    state is needed (a ``vmap``-ped ``while_loop`` would add one); inactive lanes do masked,
    O(1) no-op updates.
    """
    global TRACE_COUNT
    TRACE_COUNT += 1
    occ = jnp.asarray(occ, bool)
    b, h, wd = occ.shape
    n = h * wd
    cap = n if max_expansions is None else int(max_expansions)
    pcap = default_max_path((h, wd)) if max_path is None else int(max_path)
    start = jnp.asarray(start, jnp.int32)
    goal = jnp.asarray(goal, jnp.int32)
    w = jnp.asarray(w, jnp.float32)
    hi = jnp.array([h - 1, wd - 1], jnp.int32)
    lane = jnp.arange(b, dtype=jnp.int32)
    base = lane * n  # (B,) offset of each map in the flat arrays
    occ_flat = occ.reshape(-1)

    def free_at(rc):  # rc (B, ..., 2) -> (B, ...) bool
        inside = grid.in_bounds(rc, (h, wd))
        rcc = jnp.clip(rc, 0, hi)
        idx = base.reshape((b,) + (1,) * (rc.ndim - 2)) + rcc[..., 0] * wd + rcc[..., 1]
        return inside & ~occ_flat[idx]

    valid = free_at(start[:, None])[:, 0] & free_at(goal[:, None])[:, 0] & (w >= 0.0) & (w <= 1.0)
    start = jnp.clip(start, 0, hi)
    goal = jnp.clip(goal, 0, hi)
    hmap = jax.vmap(lambda gl: grid.heuristic_map(gl, (h, wd), heuristic))(goal)  # (B, H, W)
    h_flat = hmap.reshape(-1)
    s_flat = start[:, 0] * wd + start[:, 1]
    g_flat = goal[:, 0] * wd + goal[:, 1]
    # legal moves of every cell packed into one uint8 (bit k = move OFFSETS[k]): one gather
    # per expansion instead of 24 occupancy look-ups
    legal = jax.vmap(lambda o: grid.move_mask(o, diagonal))(occ)  # (B, 8, H, W)
    bits = jnp.left_shift(jnp.uint8(1), jnp.arange(8, dtype=jnp.uint8))
    moves = jnp.sum(jnp.where(legal, bits[None, :, None, None], jnp.uint8(0)), axis=1, dtype=jnp.uint8)
    moves = moves.reshape(-1)
    s_glob = base + s_flat

    key0 = jnp.full((b * n,), _INF).at[s_glob].set(grid.weighted_key(w, jnp.float32(0.0), h_flat[s_glob]))
    rk, rh, rc = _row_best(key0.reshape(b, h, wd), hmap)
    state = _State(
        g=jnp.full((b * n,), _INF).at[s_glob].set(0.0),
        parent=jnp.full((b * n,), -1, jnp.int32),
        key=key0,
        row_key=rk,
        row_h=rh,
        row_col=rc,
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
        st = _expand_step(
            s.g,
            s.parent,
            s.key,
            s.row_key,
            s.row_h,
            s.row_col,
            active,
            g_flat,
            w,
            base,
            base,
            moves,
            h_flat,
            (h, wd),
        )
        return _State(
            g=st.g,
            parent=st.parent,
            key=st.key,
            row_key=st.row_key,
            row_h=st.row_h,
            row_col=st.row_col,
            expanded=s.expanded + st.pop.astype(jnp.int32),
            generated=s.generated + jnp.sum(st.newly, axis=-1).astype(jnp.int32),
            steps=s.steps + active.astype(jnp.int32),
            done=s.done | (active & (st.empty | st.is_goal)),
            found=s.found | st.is_goal,
        )

    s = lax.while_loop(cond, body, state)
    found = s.found
    path, path_len, overflow = _extract_paths(s.parent, s_flat, g_flat, found, n, wd, pcap)
    status = jnp.where(
        ~valid,
        Status.INVALID_INPUT,
        jnp.where(
            found,
            jnp.where(overflow, Status.PATH_OVERFLOW, Status.OK),
            jnp.where(s.done, Status.NO_PATH, Status.OUT_OF_STEPS),
        ),
    ).astype(jnp.int32)
    return AStarResult(
        found=found,
        status=status,
        cost=jnp.where(found, jnp.where(overflow, s.g[base + g_flat], path_cost(path, path_len)), _INF),
        path=path,
        path_len=path_len,
        expanded=s.expanded,
        generated=jnp.where(valid, s.generated, 0),
        steps=s.steps,
        closed=((s.g < _INF) & (s.key == _INF)).reshape(b, h, wd) & valid[:, None, None],
        opened=(s.g < _INF).reshape(b, h, wd) & valid[:, None, None],
    )


def _extract_paths(parent, s_flat, g_flat, found, n: int, width: int, max_path: int):
    """Batched :func:`extract_path` on flat ``(B * N,)`` parents (scalar loop condition)."""
    b = s_flat.shape[0]
    base = jnp.arange(b, dtype=jnp.int32) * n

    def cond(c):
        node, i, rev = c
        return jnp.any((node >= 0) & (i < max_path))

    def body(c):
        node, i, rev = c
        live = (node >= 0) & (i < max_path)
        rev = rev.at[jnp.where(live, jnp.arange(b) * max_path + i, b * max_path)].set(node, mode="drop")
        nxt = jnp.where(node == s_flat, -1, parent[base + jnp.maximum(node, 0)])
        return jnp.where(live, nxt, node), i + live.astype(jnp.int32), rev

    rev0 = jnp.full((b * max_path,), -1, jnp.int32)
    node0 = jnp.where(found, g_flat, -1).astype(jnp.int32)
    node, n_cells, rev = lax.while_loop(cond, body, (node0, jnp.zeros((b,), jnp.int32), rev0))
    rev = rev.reshape(b, max_path)
    overflow = node >= 0
    j = jnp.arange(max_path)[None]
    idx = jnp.clip(n_cells[:, None] - 1 - j, 0, max_path - 1)
    flat = jnp.where(j < n_cells[:, None], jnp.take_along_axis(rev, idx, axis=1), -1)
    path = jnp.where(flat[..., None] >= 0, grid.from_flat(jnp.maximum(flat, 0), width), -1)
    return path.astype(jnp.int32), n_cells.astype(jnp.int32), overflow


def broadcast_rule(fn):
    """``custom_vmap`` rule: broadcast the unbatched arguments to the axis, call ``fn`` on the
    batch (every output batched)."""

    def rule(axis_size, in_batched, *args):
        args = [a if bat else jnp.broadcast_to(a, (axis_size,) + a.shape) for a, bat in zip(args, in_batched)]
        out = fn(*args)
        return out, jax.tree.map(lambda _: True, out)

    return rule


def fold_batch(fn):
    """``f(x[A, B, ...], ...)`` from a batched ``fn``: the two leading axes are folded into one
    batch axis and unfolded in the outputs (nested ``vmap`` of a batched function)."""

    def folded(*args):
        a, b = args[0].shape[:2]
        out = fn(*(x.reshape((a * b,) + x.shape[2:]) for x in args))
        return jax.tree.map(lambda x: x.reshape((a, b) + x.shape[1:]), out)

    return folded


def unbatch(fn):
    """One-example version of a batched ``fn`` (adds and removes a batch axis of 1)."""

    def single(*args):
        return jax.tree.map(lambda x: x[0], fn(*(x[None] for x in args)))

    return single


def batched_pair(impl):
    """``(single, batched)`` ``custom_vmap`` functions from ``impl`` (written on a leading batch
    axis). ``vmap(single)`` runs ``batched``; ``vmap(batched)`` folds its axis into the batch
    axis, so nested ``vmap`` ends in one call of ``impl`` on every example (no ``vmap`` of its
    ``while_loop``, which would add a whole-state select per step)."""
    batched = custom_vmap(impl)
    batched.def_vmap(broadcast_rule(fold_batch(batched)))
    single = custom_vmap(unbatch(batched))
    single.def_vmap(broadcast_rule(batched))
    return single, batched


@functools.cache
def _fns(heuristic, diagonal, max_expansions, max_path):
    """``(single, batched)`` searches: ``batched(occ[B,H,W], start[B,2], goal[B,2], w[B])``
    and its one-map version (see :func:`batched_pair`)."""
    kw = dict(heuristic=heuristic, diagonal=diagonal, max_expansions=max_expansions, max_path=max_path)
    return batched_pair(functools.partial(_search_batched_impl, **kw))


def search_core(
    occ: Bool[Array, "H W"],
    start: Int[Array, "2"],
    goal: Int[Array, "2"],
    w: Float[Array, ""],
    *,
    heuristic: str = "euclidean",
    diagonal: str = "no_corner_cutting",
    max_expansions: int | None = None,
    max_path: int | None = None,
    backend: str = "auto",
) -> AStarResult:
    """Weighted A* on one map; no Python-side validation (use :func:`astar` for that).

    Invalid inputs (start / goal outside the map or on an obstacle, ``w`` outside [0, 1] or
    NaN) give ``status = INVALID_INPUT`` and no search, so this is safe inside ``vmap``.
    Under ``vmap`` (nested too) it runs :func:`search_batched` on the flattened batch.
    ``backend``: ``"auto"`` (the native CPU kernel when built and JAX runs on the CPU),
    ``"native"`` or ``"jax"`` (:mod:`jaxplan.search.native`; same results, bit for bit).
    """
    if _use_native(backend):
        from jaxplan.search import native

        kw = dict(heuristic=heuristic, diagonal=diagonal, max_expansions=max_expansions, max_path=max_path)
        return native.search_core(occ, start, goal, w, **kw)
    occ = jnp.asarray(occ, bool)
    f, _ = _fns(
        heuristic,
        diagonal,
        None if max_expansions is None else int(max_expansions),
        None if max_path is None else int(max_path),
    )
    return f(occ, jnp.asarray(start, jnp.int32), jnp.asarray(goal, jnp.int32), jnp.asarray(w, jnp.float32))


def search_batched(
    occ: Bool[Array, "B H W"],
    start: Int[Array, "B 2"],
    goal: Int[Array, "B 2"],
    w: Float[Array, "B"],
    *,
    heuristic: str = "euclidean",
    diagonal: str = "no_corner_cutting",
    max_expansions: int | None = None,
    max_path: int | None = None,
    backend: str = "auto",
) -> AStarResult:
    """:func:`search_core` on an explicit leading batch axis (every field gets it)."""
    if _use_native(backend):
        from jaxplan.search import native

        kw = dict(heuristic=heuristic, diagonal=diagonal, max_expansions=max_expansions, max_path=max_path)
        return native.search_batched(occ, start, goal, w, **kw)
    _, f = _fns(
        heuristic,
        diagonal,
        None if max_expansions is None else int(max_expansions),
        None if max_path is None else int(max_path),
    )
    occ = jnp.asarray(occ, bool)
    b = occ.shape[0]
    w = jnp.broadcast_to(jnp.asarray(w, jnp.float32), (b,))
    return f(occ, jnp.asarray(start, jnp.int32), jnp.asarray(goal, jnp.int32), w)


def default_max_path(shape: tuple[int, int]) -> int:
    """Default path capacity: ``min(H * W, 4 * (H + W))`` cells."""
    h, w = shape
    return int(min(h * w, 4 * (h + w)))


def extract_path(parent, s_flat, g_flat, found, width: int, max_path: int):
    """Follow ``parent`` pointers from the goal into a ``(max_path, 2)`` buffer.

    Returns ``(path, path_len, overflow)``; the path runs start -> goal, padded with -1.
    ``overflow`` is set when the path has more than ``max_path`` cells (the buffer then
    holds its last ``max_path`` cells, and the status says PATH_OVERFLOW).
    """

    def cond(c):
        node, i, rev = c
        return (node >= 0) & (i < max_path)

    def body(c):
        node, i, rev = c
        rev = rev.at[i].set(node)
        nxt = jnp.where(node == s_flat, -1, parent[node])
        return nxt, i + 1, rev

    rev0 = jnp.full((max_path,), -1, jnp.int32)
    node0 = jnp.where(found, g_flat, -1).astype(jnp.int32)
    node, n_cells, rev = lax.while_loop(cond, body, (node0, jnp.int32(0), rev0))
    overflow = node >= 0
    j = jnp.arange(max_path)
    idx = jnp.clip(n_cells - 1 - j, 0, max_path - 1)
    flat = jnp.where(j < n_cells, rev[idx], -1)
    path = jnp.where(flat[:, None] >= 0, grid.from_flat(jnp.maximum(flat, 0), width), -1)
    return path.astype(jnp.int32), n_cells.astype(jnp.int32), overflow


_search_jit = jax.jit(
    search_core, static_argnames=("heuristic", "diagonal", "max_expansions", "max_path", "backend")
)


def _use_native(backend: str) -> bool:
    """Whether ``backend`` selects the native kernel here (:func:`jaxplan.search.native.resolve_backend`)."""
    if backend == "jax":
        return False
    from jaxplan.search import native

    return native.resolve_backend(backend) == "native"


def _is_traced(*xs) -> bool:
    return any(isinstance(x, jax.core.Tracer) for x in xs)


def astar(
    occ,
    start,
    goal,
    *,
    w=0.5,
    heuristic: str = "euclidean",
    diagonal: str = "no_corner_cutting",
    max_expansions: int | None = None,
    max_path: int | None = None,
    backend: str = "auto",
) -> AStarResult:
    """Weighted A* with ``f = w * g + (1 - w) * h`` (paper eq. 8) on one map.

    Args:
      occ: ``bool[H, W]`` occupancy, True = obstacle, indexed ``[row, col]``.
      start, goal: ``(row, col)`` int cells.
      w: weight in [0, 1]; 0.5 is A*, 1 Dijkstra, 0 greedy best-first. A traced array under
        ``vmap``, so sweeping it never recompiles.
      heuristic: ``"euclidean"`` (paper default), ``"manhattan"``, ``"chebyshev"``,
        ``"octile"`` (static).
      diagonal: ``"no_corner_cutting"`` (default), ``"no_squeeze"`` or ``"allow"`` (static).
      max_expansions: static cap on expansions (default H * W, never hit).
      max_path: static path buffer length (default :func:`default_max_path`).
      backend: ``"auto"`` (default: the native C++ kernel when it is built and JAX runs on
        the CPU, else the JAX search), ``"native"`` or ``"jax"`` (static). Both give the same
        results, bit for bit (:mod:`jaxplan.search.native`).

    Called with concrete arrays, the inputs are validated first (``ValueError`` naming the
    argument) and a cached jitted search runs. Called on tracers (inside ``jit`` / ``vmap``),
    validation is per element through ``status``.

    Example:
      >>> import jax, jax.numpy as jnp
      >>> occ = jnp.zeros((5, 5), bool).at[1:4, 2].set(True)
      >>> res = astar(occ, (2, 0), (2, 4))
      >>> int(res.status), round(float(res.cost), 4), int(res.path_len)
      (0, 6.8284, 7)
      >>> batch = jax.vmap(lambda o, s, g, w: astar(o, s, g, w=w))
      >>> out = batch(jnp.stack([occ, occ]), jnp.array([[2, 0]] * 2), jnp.array([[2, 4]] * 2),
      ...             jnp.array([0.5, 1.0]))
      >>> out.expanded.shape
      (2,)
    """
    grid.check_choice(heuristic, grid.HEURISTICS, "heuristic")
    grid.check_choice(diagonal, grid.DIAGONAL_RULES, "diagonal")
    grid.check_choice(backend, ("auto", "native", "jax"), "backend")
    kw = dict(
        heuristic=heuristic,
        diagonal=diagonal,
        max_expansions=max_expansions,
        max_path=max_path,
        backend=backend,
    )
    if _is_traced(occ, start, goal, w):
        return search_core(occ, start, goal, w, **kw)
    occ_np = grid.as_occupancy(occ)
    s = grid.check_cell(occ_np, start, "start")
    g = grid.check_cell(occ_np, goal, "goal")
    wv = grid.check_unit_interval(w, "w")
    if max_expansions is not None and int(max_expansions) < 1:
        raise ValueError(f"max_expansions must be >= 1, got {max_expansions!r}")
    if max_path is not None and int(max_path) < 1:
        raise ValueError(f"max_path must be >= 1, got {max_path!r}")
    return _search_jit(jnp.asarray(occ_np), jnp.asarray(s), jnp.asarray(g), jnp.float32(wv), **kw)


__all__ = ["AStarResult", "astar", "default_max_path", "extract_path", "search_batched", "search_core"]
