"""Exact weighted A* (paper eq. 7-12) as a pure, jittable, vmappable function of one map.

The key is the paper's eq. (8), ``f = w * g + (1 - w) * h`` with ``w`` in [0, 1]. This is
weighted A* in disguise: ``f = w * (g + eps * h)`` with ``eps = (1 - w) / w``, so
``w = 0.5`` is plain A*, ``w = 1`` is Dijkstra (``h`` ignored), ``w = 0`` is greedy
best-first (``g`` ignored). With an admissible heuristic (all four are admissible for the
8-connected grid with cost sqrt(2) diagonals) the path is optimal for ``w >= 0.5``; below
that its cost is at most ``eps`` times the optimum (closed nodes are never reopened; that is
the standard bounded-suboptimal weighted A*).

Semantics pinned down here and reproduced by the plain-Python reference in the tests:

* All arithmetic is float32. ``g`` accumulates moves of cost 1 and ``float32(sqrt 2)``; the
  key is ``fl(fl(w * g) + fl((1 - w) * h))`` (see :func:`jaxplan.grid.weighted_key`, which
  stops XLA from fusing it into an FMA so the bits match a NumPy reference).
* Tie-break: the open node with the smallest ``(key, h, flat index)`` is expanded first.
* A neighbour is (re)opened when its new ``g`` is strictly smaller; closed nodes are final.
* ``expanded`` counts nodes moved to the closed list, start and goal included; ``generated``
  counts distinct nodes ever put on the open list, the start included.

JAX adaptation. The binary heap is replaced by a dense key array plus a per-row minimum
(``row_key, row_h, row_col``, one entry per map row). Selecting the next node is an argmin
over the H row minima; after an expansion only the (at most three) rows touched by the
8-neighbourhood are re-reduced, so one expansion costs O(H + W) vector work instead of the
O(H * W) of a whole-grid argmin, with no data-dependent shapes. The loop is a
``lax.while_loop`` capped statically at ``max_expansions`` (default ``H * W``, which can
never be hit, since each node is expanded at most once). Under ``vmap`` every lane runs
until the slowest finishes; finished lanes are masked. The path is read back from the
parent array into a fixed buffer of ``max_path`` cells padded with ``-1``.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import lax
from jaxtyping import Array, Bool, Float, Int

from jaxplan import grid
from jaxplan.status import Status

_INF = jnp.float32(jnp.inf)

#: Number of times the A* core has been traced (a test checks sweeps do not retrace).
TRACE_COUNT = 0


class AStarResult(NamedTuple):
    """Result of one search (add a leading batch axis under ``vmap``)."""

    found: Bool[Array, ""]  # (), bool: a path to the goal was found
    status: Int[Array, ""]  # (), int32: a jaxplan.Status code
    cost: Float[Array, ""]  # (), float32: path cost (sum of move costs), inf if not found
    path: Int[Array, "P 2"]  # (max_path, 2), int32: (row, col) from start to goal, -1 padded
    path_len: Int[Array, ""]  # (), int32: number of valid rows of `path` (0 if not found)
    expanded: Int[Array, ""]  # (), int32: nodes moved to the closed list (start, goal included)
    generated: Int[Array, ""]  # (), int32: distinct nodes ever put on the open list
    steps: Int[Array, ""]  # (), int32: loop iterations this lane did useful work
    closed: Bool[Array, "H W"]  # (H, W), bool: the closed list (expanded nodes), for figures
    opened: Bool[Array, "H W"]  # (H, W), bool: every node ever generated


class _State(NamedTuple):
    g: Float[Array, "N"]  # (H*W,), float32, inf if unseen
    parent: Int[Array, "N"]  # (H*W,), int32, -1 if none
    key: Float[Array, "H W"]  # (H, W), float32: key of open nodes, inf elsewhere
    closed: Bool[Array, "H W"]
    seen: Bool[Array, "H W"]
    row_key: Float[Array, "H"]  # per-row minimum key (inf if the row has no open node)
    row_h: Float[Array, "H"]  # h of that row's best node
    row_col: Int[Array, "H"]  # column of that row's best node
    expanded: Int[Array, ""]
    generated: Int[Array, ""]
    steps: Int[Array, ""]
    done: Bool[Array, ""]
    found: Bool[Array, ""]


def _row_best(keys, hs):
    """Lexicographic (key, h, col) minimum of each row of ``keys`` / ``hs`` (R, W)."""
    kmin = jnp.min(keys, axis=-1)
    m = keys == kmin[..., None]
    hmin = jnp.min(jnp.where(m, hs, _INF), axis=-1)
    col = jnp.argmax(m & (hs == hmin[..., None]), axis=-1).astype(jnp.int32)
    return kmin, hmin, col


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
) -> AStarResult:
    """Weighted A* on one map; no Python-side validation (use :func:`astar` for that).

    Invalid inputs (start / goal outside the map or on an obstacle, ``w`` outside [0, 1] or
    NaN) give ``status = INVALID_INPUT`` and no search, so this is safe inside ``vmap``.
    """
    global TRACE_COUNT
    TRACE_COUNT += 1
    occ = jnp.asarray(occ, bool)
    h, wd = occ.shape
    n = h * wd
    cap = n if max_expansions is None else int(max_expansions)
    pcap = default_max_path(occ.shape) if max_path is None else int(max_path)
    start = jnp.asarray(start, jnp.int32)
    goal = jnp.asarray(goal, jnp.int32)
    w = jnp.asarray(w, jnp.float32)

    def cell_ok(c):
        cc = jnp.clip(c, 0, jnp.array([h - 1, wd - 1]))
        return grid.in_bounds(c, (h, wd)) & ~occ[cc[0], cc[1]]

    valid = cell_ok(start) & cell_ok(goal) & (w >= 0.0) & (w <= 1.0)
    start = jnp.clip(start, 0, jnp.array([h - 1, wd - 1]))
    goal = jnp.clip(goal, 0, jnp.array([h - 1, wd - 1]))
    hmap = grid.heuristic_map(goal, (h, wd), heuristic)
    s_flat = grid.to_flat(start, wd)
    g_flat = grid.to_flat(goal, wd)
    move_cost = jnp.asarray(grid.MOVE_COST)

    key0 = (
        jnp.full((h, wd), _INF)
        .at[start[0], start[1]]
        .set(grid.weighted_key(w, jnp.float32(0.0), hmap[start[0], start[1]]))
    )
    rk, rh, rc = _row_best(key0, hmap)
    state = _State(
        g=jnp.full((n,), _INF).at[s_flat].set(0.0),
        parent=jnp.full((n,), -1, jnp.int32),
        key=key0,
        closed=jnp.zeros((h, wd), bool),
        seen=jnp.zeros((h, wd), bool).at[start[0], start[1]].set(True),
        row_key=rk,
        row_h=rh,
        row_col=rc,
        expanded=jnp.int32(0),
        generated=jnp.int32(1),
        steps=jnp.int32(0),
        done=~valid,
        found=jnp.bool_(False),
    )

    def cond(s: _State):
        return ~s.done & (s.steps < cap)

    def body(s: _State) -> _State:
        kmin = jnp.min(s.row_key)
        m = s.row_key == kmin
        hmin = jnp.min(jnp.where(m, s.row_h, _INF))
        r = jnp.argmax(m & (s.row_h == hmin)).astype(jnp.int32)
        empty = kmin == _INF
        c = s.row_col[r]
        cur = jnp.stack([r, c])
        cur_flat = r * wd + c
        is_goal = ~empty & (cur_flat == g_flat)

        closed = s.closed.at[r, c].set(s.closed[r, c] | ~empty)
        key = s.key.at[r, c].set(jnp.where(empty, s.key[r, c], _INF))

        nbr, ok = grid.neighbour_moves(occ, cur, diagonal)
        nbr_flat = grid.to_flat(nbr, wd)
        g_new = s.g[cur_flat] + move_cost
        better = ok & ~closed[nbr[:, 0], nbr[:, 1]] & (g_new < s.g[nbr_flat]) & ~empty & ~is_goal
        # invalid / not-improving moves scatter out of range and are dropped (their clipped
        # cells may coincide with a real neighbour)
        tgt = jnp.where(better, nbr_flat, n)
        g = s.g.at[tgt].set(g_new, mode="drop")
        parent = s.parent.at[tgt].set(cur_flat, mode="drop")
        new_key = grid.weighted_key(w, g_new, hmap[nbr[:, 0], nbr[:, 1]])
        key = key.reshape(-1).at[tgt].set(new_key, mode="drop").reshape(h, wd)
        newly = better & ~s.seen[nbr[:, 0], nbr[:, 1]]
        seen = s.seen.reshape(-1).at[tgt].set(True, mode="drop").reshape(h, wd)

        rows = jnp.clip(r + jnp.array([-1, 0, 1], jnp.int32), 0, h - 1)
        rk, rh, rc = _row_best(key[rows], hmap[rows])
        return _State(
            g=g,
            parent=parent,
            key=key,
            closed=closed,
            seen=seen,
            row_key=s.row_key.at[rows].set(rk),
            row_h=s.row_h.at[rows].set(rh),
            row_col=s.row_col.at[rows].set(rc),
            expanded=s.expanded + (~empty).astype(jnp.int32),
            generated=s.generated + jnp.sum(newly).astype(jnp.int32),
            steps=s.steps + 1,
            done=empty | is_goal,
            found=is_goal,
        )

    s = lax.while_loop(cond, body, state)
    found = s.found
    path, path_len, overflow = extract_path(s.parent, s_flat, g_flat, found, wd, pcap)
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
        cost=jnp.where(found, s.g[g_flat], _INF),
        path=path,
        path_len=path_len,
        expanded=s.expanded,
        generated=jnp.where(valid, s.generated, 0),
        steps=s.steps,
        closed=s.closed,
        opened=s.seen & valid,
    )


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


_search_jit = jax.jit(search_core, static_argnames=("heuristic", "diagonal", "max_expansions", "max_path"))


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
    kw = dict(heuristic=heuristic, diagonal=diagonal, max_expansions=max_expansions, max_path=max_path)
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


__all__ = ["AStarResult", "astar", "default_max_path", "extract_path", "search_core"]
