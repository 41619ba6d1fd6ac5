"""Wavefront search: Band A* (many expansions per step) and a goal-bounded Bellman-Ford.

Both are written for one map as whole-grid stencils (``jit(vmap(...))`` at the caller). They
trade the exact expansion order of :mod:`jaxplan.search` for parallelism: one loop
step touches every cell with a handful of shifted array operations (O(8 H W) vector work,
no gathers or scatters, nothing data-dependent), and the number of *steps* is what drops.

**Band A*** (:func:`band_astar`). Keys are the paper's eq. (8), ``f = w g + (1 - w) h``.
Each step expands *every* open node (the goal excepted) whose priority is within ``delta``
of the smallest open priority, relaxing all their moves at once (a min-plus stencil over the 8
moves); a node whose ``g`` strictly improves is (re)opened, closed ones included, so this
is weighted A* with reopening. ``delta = 0`` expands exact ties together. The search stops
when the goal's priority ``w g(goal)`` is no larger than every other open priority (or the
open list is empty). Guarantee, for an admissible heuristic (``euclidean``, ``octile``,
``chebyshev``; ``manhattan`` is *not* admissible with sqrt(2) diagonals): some open node
``n`` on an optimal path always has its optimal ``g``, and ``f(n) <= max(w, 1 - w) C*``, so at
termination ``g(goal) <= C*`` when ``w >= 0.5`` (optimal, for every ``delta``) and
``g(goal) <= eps C*`` with ``eps = (1 - w) / w`` below it (``w = 0`` stops as soon as the goal
is generated: no bound). Counts: ``steps`` loop iterations, ``expanded`` node expansions
summed over steps (reexpansions counted again), ``generated`` distinct nodes ever opened;
``cost`` is the returned path's length from its move counts (:mod:`jaxplan.search`).

**Bellman-Ford** (:func:`bellman_ford`). A synchronous min-plus relaxation of the cost-to-go
field ``d`` from the goal (moves are symmetric, so ``d`` is also the cost from each cell *to*
the goal). Goal-bounded: a cell is relaxed only while ``d + h_start < d(start)`` (``h_start``
the octile distance to the start, admissible), and the loop stops when every cell that
changed in the last sweep has ``d + h_start >= d(start)``: values propagated from a change
only grow, so ``d(start)`` is then final and exact (the optimum, up to float32 rounding of
the sums). With ``bounded=False`` it runs until nothing changes and returns the full exact
cost-to-go field. The path is read by descending the field from the start; ``cost`` is that
path's length from its move counts (one float32 rounding, :mod:`jaxplan.search`, as
for Band A*), while ``field`` keeps the float32 sums of the sweeps. Counts: ``steps``
sweeps, ``expanded`` cells whose value was propagated to their neighbours (the live cells),
summed over sweeps (a cell counts again each time its value improved), ``generated`` cells
with a finite cost-to-go (reached from the goal). Batching:
``bellman_ford`` is a ``custom_vmap`` function whose batching rule runs all maps in one
sweep loop with the scalar condition "any map still has live cells" (a ``vmap``-ped
``while_loop`` would select between the old and new field of every map at every sweep); a
converged map's sweep is an exact no-op, and ``steps`` counts each map's own sweeps. Straight
moves carry no legality mask (legal iff both cells are free; obstacle cells are kept at inf
instead), diagonal moves keep theirs (corner rule); what that bought is on the search benchmark page
of 2026-12-14 in the documentation.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax
from jaxtyping import Array, Bool, Float, Int

from jaxplan import grid
from jaxplan.search._common import (
    INF,
    SearchConfig,
    batched_pair,
    extract_path,
    reported_cost,
    search_config,
    search_status,
    valid_queries,
)


class BandResult(NamedTuple):
    """Result of :func:`band_astar`: the :class:`~jaxplan.search.SearchResult` fields,
    then the final ``g`` (add a leading batch axis under ``vmap``)."""

    found: Bool[Array, ""]  # (), bool: a path to the goal was found
    status: Int[Array, ""]  # (), int32: a jaxplan.Status code
    cost: Float[Array, ""]  # (), float32: path_cost of `path` (one rounding); inf if not found
    path: Int[Array, "P 2"]  # (max_path, 2), int32: (row, col) start -> goal, -1 padded
    path_len: Int[Array, ""]  # (), int32: valid rows of `path` (0 if not found)
    expanded: Int[Array, ""]  # (), int32: expansions summed over steps (re-expansions too)
    generated: Int[Array, ""]  # (), int32: distinct nodes ever opened (start included)
    steps: Int[Array, ""]  # (), int32: loop iterations (parallel expansion rounds)
    g: Float[Array, "H W"]  # (H, W), float32: final g values (inf where never reached)


class BFResult(NamedTuple):
    """Result of :func:`bellman_ford`: the :class:`~jaxplan.search.SearchResult`
    fields, then the cost-to-go ``field`` (add a leading batch axis under ``vmap``)."""

    found: Bool[Array, ""]  # (), bool: the goal is reachable from the start
    status: Int[Array, ""]  # (), int32: a jaxplan.Status code
    cost: Float[Array, ""]  # (), float32: path_cost of `path` (one rounding); inf if unreachable
    path: Int[Array, "P 2"]  # (max_path, 2), int32: an optimal path start -> goal, -1 padded
    path_len: Int[Array, ""]  # (), int32: valid rows of `path` (0 if not found)
    expanded: Int[Array, ""]  # (), int32: live cells propagated, summed over sweeps (0 if invalid)
    generated: Int[Array, ""]  # (), int32: cells with a finite cost-to-go (0 if invalid)
    steps: Int[Array, ""]  # (), int32: relaxation sweeps
    field: Float[Array, "H W"]  # (H, W), float32: cost-to-go to the goal (exact everywhere if
    #   bounded=False; if bounded, exact where field + octile(start) <= cost, else an upper bound)


def _pad_inf(a):
    """Pad an ``(H, W)`` float array with one ring of inf (so shifted views are slices)."""
    return jnp.pad(a, 1, constant_values=jnp.inf)


def band_astar(
    occ: Bool[Array, "H W"],
    start: Int[Array, "2"],
    goal: Int[Array, "2"],
    w: Float[Array, ""] | float = 0.5,
    delta: Float[Array, ""] | float = 0.0,
    *,
    config: SearchConfig | None = None,
    **options: object,
) -> BandResult:
    """Band A* on one map (see the module docstring); ``w`` and ``delta`` may be traced.

    Args:
      occ: ``(H, W)`` bool, ``True`` = obstacle.
      start: ``(2,)`` int ``(row, col)``.
      goal: ``(2,)`` int ``(row, col)``.
      w: weight of eq. (8) in [0, 1], ``()``.
      delta: band width (>= 0) above the least open priority, ``()``.
      config: static options (:class:`~jaxplan.search.SearchConfig`).
      **options: its fields as keywords; ``max_steps`` caps the steps (default
        ``4 * H * W``; ``OUT_OF_STEPS`` if hit).

    Returns:
      A :class:`BandResult` of one search (``path`` ``(max_path, 2)``, the rest ``()``).

    Example:
      >>> import jax.numpy as jnp  # doctest: +SLOW
      >>> occ = jnp.zeros((5, 5), bool).at[1:4, 2].set(True)
      >>> res = band_astar(occ, jnp.array([2, 0]), jnp.array([2, 4]), 0.5, 1.0)
      >>> int(res.status), round(float(res.cost), 4), int(res.path_len)
      (0, 6.8284, 7)
    """
    config = search_config(config, **options)
    occ = jnp.asarray(occ, bool)
    h, wd = occ.shape
    n = h * wd
    cap = config.step_cap(4 * n)
    pcap = config.path_capacity((h, wd))
    w = jnp.asarray(w, jnp.float32)
    delta = jnp.maximum(jnp.asarray(delta, jnp.float32), 0.0)
    valid, start, goal = valid_queries(occ, start, goal, w)
    hmap = grid.heuristic_map(goal, (h, wd), config.heuristic)
    legal = grid.move_mask(occ, config.diagonal)
    flat = jnp.arange(n, dtype=jnp.int32).reshape(h, wd)
    is_goal = flat == grid.to_flat(goal, wd)
    s_flat = grid.to_flat(start, wd)
    g_flat = grid.to_flat(goal, wd)
    # incoming moves: cand[t] comes from source t - OFFSETS[k] through move k
    src_ok = [grid.shift(legal[k], -dr, -dc, fill=False) for k, (dr, dc) in enumerate(grid.OFFSETS.tolist())]
    src_idx = [flat - grid.to_flat(jnp.array([dr, dc]), wd) for dr, dc in grid.OFFSETS.tolist()]

    g0 = jnp.full((h, wd), INF).at[start[0], start[1]].set(0.0)
    open0 = (flat == s_flat) & valid

    def priorities(g, opn):
        return jnp.where(opn, grid.weighted_priority(w, g, hmap), INF)

    def cond(c):
        g, opn, parent, steps, exp, done = c
        return ~done & (steps < cap)

    def body(c):
        g, opn, parent, steps, exp, done = c
        p = priorities(g, opn)
        p_other = jnp.where(is_goal, INF, p)
        pmin = jnp.min(p_other)
        goal_p = p[goal[0], goal[1]]  # inf unless the goal is open
        stop = (goal_p <= pmin) | (pmin == INF)
        band = (p_other <= pmin + delta) & ~stop
        gb = _pad_inf(jnp.where(band, g, INF))  # one pad per step, then 8 slices
        best = jnp.full((h, wd), INF)
        bpar = parent
        for kk, (dr, dc) in enumerate(grid.OFFSETS.tolist()):
            cand = gb[1 - dr : 1 - dr + h, 1 - dc : 1 - dc + wd] + grid.MOVE_COST[kk]
            cand = jnp.where(src_ok[kk], cand, INF)
            take = cand < best
            best = jnp.where(take, cand, best)
            bpar = jnp.where(take, src_idx[kk], bpar)
        better = best < g
        g = jnp.where(better, best, g)
        parent = jnp.where(better, bpar, parent)
        opn = (opn & ~band) | better
        return g, opn, parent, steps + (~stop).astype(jnp.int32), exp + jnp.sum(band, dtype=jnp.int32), stop

    init = (g0, open0, jnp.full((h, wd), -1, jnp.int32), jnp.int32(0), jnp.int32(0), ~valid)
    g, opn, parent, steps, exp, done = lax.while_loop(cond, body, init)
    found = done & valid & (g[goal[0], goal[1]] < INF)
    path, path_len, overflow = extract_path(parent.reshape(-1), s_flat, g_flat, found, wd, pcap)
    return BandResult(
        found=found,
        status=search_status(valid, found, overflow, done),
        # parents of nodes reopened after the goal was reached may have improved since: the
        # path read back is then cheaper than g(goal); report the returned path's own cost
        # (g(goal) only when the buffer overflowed and holds part of the path)
        cost=reported_cost(found, overflow, g[goal[0], goal[1]], path, path_len),
        path=path,
        path_len=path_len,
        expanded=exp,
        generated=jnp.where(valid, jnp.sum(g < INF, dtype=jnp.int32), 0),
        steps=steps,
        g=g,
    )


def _bf_batched_impl(occ, start, goal, *, config: SearchConfig, bounded: bool) -> BFResult:
    """:func:`bellman_ford` on an explicit batch ``occ (B, H, W)``, ``start, goal (B, 2)``.

    The sweep loop runs while *any* map has live cells (a scalar condition, so no per-map
    select of the whole field per sweep, which a ``vmap``-ped ``while_loop`` would add); a
    converged map's sweep is an exact no-op (no live cell, so nothing is relaxed).
    """
    b, h, wd = occ.shape
    cap = config.step_cap(h * wd)
    pcap = config.path_capacity((h, wd))
    lane = jnp.arange(b)
    legal = jax.vmap(lambda o: grid.move_mask(o, config.diagonal))(occ)  # (B, 8, H, W)
    free = ~occ
    valid, start, goal = valid_queries(occ, start, goal)
    h_start = jax.vmap(lambda s1: grid.heuristic_map(s1, (h, wd), "octile"))(start)
    d0 = jnp.full((b, h, wd), INF).at[lane, goal[:, 0], goal[:, 1]].set(0.0)
    d0 = jnp.where(valid[:, None, None], d0, INF)

    def live_of(d, changed):
        """Cells whose value changed in the last sweep and can still improve d(start)."""
        if bounded:
            d_start = d[lane, start[:, 0], start[:, 1]]
            return changed & (d + h_start < d_start[:, None, None])
        return changed

    def cond(c):
        d, live, it, exp = c
        # it counts each map's sweeps; every iteration has a live map, so max(it) = iterations
        return jnp.any(live) & (jnp.max(it) < cap)

    def body(c):
        d, live, it, exp = c
        # one pad, then 8 slices (1.65x vs 8 shifts). Straight moves need no legality mask:
        # a straight move is legal iff both cells are free, obstacles keep d = inf (masked
        # below) and the pad is inf; diagonals keep their mask (corner rule).
        src = jnp.pad(jnp.where(live, d, INF), ((0, 0), (1, 1), (1, 1)), constant_values=jnp.inf)
        best = d
        for kk, (dr, dc) in enumerate(grid.OFFSETS.tolist()):
            cand = src[:, 1 + dr : 1 + dr + h, 1 + dc : 1 + dc + wd] + grid.MOVE_COST[kk]
            if dr != 0 and dc != 0:
                cand = jnp.where(legal[:, kk], cand, INF)
            best = jnp.minimum(best, cand)
        best = jnp.where(free, best, INF)
        n_live = jnp.sum(live, axis=(1, 2), dtype=jnp.int32)
        return best, live_of(best, best < d), it + (n_live > 0).astype(jnp.int32), exp + n_live

    zeros = jnp.zeros((b,), jnp.int32)
    d, _, it, exp = lax.while_loop(cond, body, (d0, live_of(d0, d0 < INF), zeros, zeros))
    d_start = d[lane, start[:, 0], start[:, 1]]
    found = valid & (d_start < INF)
    path, path_len, overflow = jax.vmap(lambda f, lg, s1, g1, fd: descend(f, lg, s1, g1, fd, pcap))(
        d, legal, start, goal, found
    )
    return BFResult(
        found=found,
        # no OUT_OF_STEPS: a capped field still descends to the goal where d(start) is finite
        status=search_status(valid, found, overflow, True),
        # the descended path's own length (field[start], a float32 sum, if it overflowed)
        cost=reported_cost(found, overflow, d_start, path, path_len),
        path=path,
        path_len=path_len,
        expanded=exp,
        generated=jnp.sum(d < INF, axis=(1, 2), dtype=jnp.int32),
        steps=it,
        field=d,
    )


@functools.cache
def _bf_fn(config: SearchConfig, bounded: bool):
    """One-map Bellman-Ford whose ``vmap`` (nested too) runs one batched sweep loop over every
    map (:func:`jaxplan.search._common.batched_pair`)."""
    return batched_pair(functools.partial(_bf_batched_impl, config=config, bounded=bounded))[0]


def bellman_ford(
    occ: Bool[Array, "H W"],
    start: Int[Array, "2"],
    goal: Int[Array, "2"],
    *,
    bounded: bool = True,
    config: SearchConfig | None = None,
    **options: object,
) -> BFResult:
    """Exact optimal cost and cost-to-go field by min-plus sweeps (see the module docstring).

    Args:
      occ: ``(H, W)`` bool, ``True`` = obstacle.
      start: ``(2,)`` int ``(row, col)``.
      goal: ``(2,)`` int ``(row, col)``.
      bounded: stop once ``d(start)`` is final (static).
      config: static options (:class:`~jaxplan.search.SearchConfig`).
      **options: its fields as keywords: ``diagonal``, ``max_path``, and ``max_steps``, the
        cap on sweeps (default ``H * W``, never hit: each sweep fixes at least one more edge
        of every shortest path); ``heuristic`` is not used (the bound is octile).

    Returns:
      A :class:`BFResult`: the path ``(max_path, 2)`` and its cost, the cost-to-go field
      ``(H, W)``, the status and counts ``()``.

    Under ``vmap`` (nested too) the sweeps of all maps run in one loop on a batch axis
    (``custom_vmap``), with per-map ``steps``.

    Example:
      >>> import jax.numpy as jnp  # doctest: +SLOW
      >>> occ = jnp.zeros((5, 5), bool).at[1:4, 2].set(True)
      >>> res = bellman_ford(occ, jnp.array([2, 0]), jnp.array([2, 4]), bounded=False)
      >>> round(float(res.cost), 4), int(res.path_len), round(float(res.field[0, 0]), 4)
      (6.8284, 7, 5.4142)
    """
    # the heuristic does not change the result: one compilation whatever it says
    config = search_config(config, **options)._replace(heuristic="octile")
    return _bf_fn(config, bool(bounded))(
        jnp.asarray(occ, bool), jnp.asarray(start, jnp.int32), jnp.asarray(goal, jnp.int32)
    )


def descend(field, legal, start, goal, found, max_path: int):
    """Path from ``start`` to ``goal`` down a cost-to-go ``field``: each step takes the legal
    move minimising ``cost + field[next]`` (ties: first in :data:`jaxplan.grid.OFFSETS`).
    Returns ``(path, path_len, overflow)`` like :func:`jaxplan.search.extract_path`."""
    h, wd = field.shape
    offs = jnp.asarray(grid.OFFSETS)
    mc = jnp.asarray(grid.MOVE_COST)
    hi = jnp.array([h - 1, wd - 1])

    def cond(c):
        cell, i, buf, fin = c
        return ~fin & (i < max_path)

    def body(c):
        cell, i, buf, fin = c
        buf = buf.at[i].set(cell)
        at_goal = jnp.all(cell == goal)
        nb = jnp.clip(cell[None] + offs, 0, hi)
        val = jnp.where(legal[:, cell[0], cell[1]], mc + field[nb[:, 0], nb[:, 1]], INF)
        nxt = nb[jnp.argmin(val)]
        return nxt, i + 1, buf, at_goal

    buf0 = jnp.full((max_path, 2), -1, jnp.int32)
    cell, i, buf, fin = lax.while_loop(cond, body, (start, jnp.int32(0), buf0, ~found))
    n_cells = jnp.where(found, i, 0)
    overflow = found & ~fin
    buf = jnp.where(found, buf, -1)
    return buf, n_cells.astype(jnp.int32), overflow


def eps_bound(w) -> np.ndarray:
    """Suboptimality factor of weighted A* at weight ``w``: 1 for ``w >= 0.5``, else
    ``(1 - w) / w`` (inf at 0)."""
    w = np.asarray(w, np.float64)
    with np.errstate(divide="ignore"):
        return np.where(w >= 0.5, 1.0, (1.0 - w) / w)


__all__ = ["BFResult", "BandResult", "band_astar", "bellman_ford", "descend", "eps_bound"]
