"""Independent references for the search tests: a plain-Python heapq weighted A* and a
scipy Dijkstra.

Nothing here imports jaxplan: the move rules, heuristics and key arithmetic are written out
again from the documented semantics (``jaxplan.search`` module docstring), so a bug in
``jaxplan.grid`` or ``jaxplan.search`` shows up as a disagreement.

* :func:`astar_ref`: weighted A* with ``key = fl32(fl32(w * g) + fl32((1 - w) * h))``, every
  arithmetic step on ``np.float32`` scalars (NumPy never fuses a multiply and an add), heap
  entries ``(key, h, flat)`` with lazy deletion, so the expansion order is the smallest
  ``(key, h, flat index)``; a neighbour is updated only when its new ``g`` is strictly
  smaller; closed nodes are never reopened; goal test on pop.
* :func:`dijkstra_ref`: optimal costs on the same move graph, in float64, with
  ``scipy.sparse.csgraph.dijkstra``.
* :func:`path_length_f32`: the documented ``cost`` of a returned path, ``n_straight +
  n_diag * float32(sqrt 2)`` summed exactly in float64 and rounded once to float32;
  :func:`f32_sum_tolerance` bounds how far a float32 running sum (the search's ``g``) may be
  from it.
* :func:`legal_moves`: the move graph itself (cells, neighbours, costs) per diagonal rule.

Cost maps (``cost=``, documented in ``jaxplan/grid/_costs.py``): cells of infinite cost are
obstacles; a move from ``a`` to ``b`` of length ``len`` (1 or ``float32(sqrt 2)``) costs
``fl32(len * fl32(fl32(cost[a] + cost[b]) * 0.5))`` (rule ``"mean"``) or
``fl32(len * cost[b])`` (``"entered"``); the heuristic is multiplied by the least free-cell
cost. :func:`dijkstra_ref` takes the same costs in float64.
"""

from __future__ import annotations

import functools
import heapq
import math
from typing import NamedTuple

import numpy as np
import scipy.sparse
import scipy.sparse.csgraph

F32 = np.float32
SQRT2_F32 = F32(math.sqrt(2.0))
# (d_row, d_col), straight first; the order does not matter for the reference.
MOVES = [(-1, 0), (0, 1), (1, 0), (0, -1), (-1, 1), (1, 1), (1, -1), (-1, -1)]
DIAGONAL_RULES = ("no_corner_cutting", "no_squeeze", "allow")
HEURISTICS = ("euclidean", "manhattan", "chebyshev", "octile")


class RefResult(NamedTuple):
    found: bool
    cost: float  # float32 g of the goal (running sum) as a Python float, inf if not found
    path: list  # [(row, col), ...] start -> goal, [] if not found
    expanded: int  # nodes moved to the closed list (start and goal included)
    generated: int  # distinct nodes ever put on the open list (start included)
    length: float  # path_length_f32(path): the path's length rounded once, inf if not found


def path_length_f32(path) -> float:
    """``float32(n_straight + n_diag * float32(sqrt 2))`` of a ``[(row, col), ...]`` path,
    the sum exact in float64 (a 24-bit constant times a count below 2**28, plus a count), so
    one rounding; ``inf`` for an empty path."""
    if len(path) == 0:
        return math.inf
    n_diag = sum(1 for a, b in zip(path[:-1], path[1:]) if a[0] != b[0] and a[1] != b[1])
    n_straight = len(path) - 1 - n_diag
    return float(F32(n_straight + n_diag * float(SQRT2_F32)))


def f32_sum_tolerance(n_moves: int, cost: float) -> float:
    """Bound on ``|float32 running sum of n_moves move costs - path_length_f32|``: each
    addition rounds by at most ``2**-24`` of the running sum, the single rounding once more."""
    return (n_moves + 1) * 2.0**-24 * max(abs(cost), 1.0)


def _free(occ: np.ndarray, r: int, c: int) -> bool:
    h, w = occ.shape
    return 0 <= r < h and 0 <= c < w and not occ[r, c]


def legal_moves(occ: np.ndarray, r: int, c: int, diagonal: str = "no_corner_cutting"):
    """Legal moves from free cell ``(r, c)``: list of ``(row, col, is_diagonal)``."""
    if diagonal not in DIAGONAL_RULES:
        raise ValueError(diagonal)
    out = []
    if not _free(occ, r, c):
        return out
    for dr, dc in MOVES:
        nr, nc = r + dr, c + dc
        if not _free(occ, nr, nc):
            continue
        diag = dr != 0 and dc != 0
        if diag:
            a = _free(occ, r + dr, c)
            b = _free(occ, r, c + dc)
            if diagonal == "no_corner_cutting" and not (a and b):
                continue
            if diagonal == "no_squeeze" and not (a or b):
                continue
        out.append((nr, nc, diag))
    return out


@functools.lru_cache(maxsize=4)
def _move_table(occ_bytes: bytes, shape: tuple, diagonal: str) -> dict:
    """The legal moves of a map's cells, filled by :func:`astar_ref` as it expands them and
    kept for the next searches on the same map (every ``w`` and heuristic of a test)."""
    return {}


def heuristic_grid(goal, shape, kind: str) -> np.ndarray:
    """float32 ``h[row, col]`` to ``goal`` (vectorised NumPy, one rounding per operation)."""
    h, w = shape
    dr = np.abs(np.arange(h, dtype=np.int64)[:, None] - int(goal[0])).astype(F32)
    dc = np.abs(np.arange(w, dtype=np.int64)[None, :] - int(goal[1])).astype(F32)
    dr, dc = np.broadcast_arrays(dr, dc)
    if kind == "euclidean":
        return np.sqrt(dr * dr + dc * dc).astype(F32)
    if kind == "manhattan":
        return (dr + dc).astype(F32)
    if kind == "chebyshev":
        return np.maximum(dr, dc).astype(F32)
    if kind == "octile":
        k = F32(SQRT2_F32 - F32(1.0))
        return (np.maximum(dr, dc) + (k * np.minimum(dr, dc)).astype(F32)).astype(F32)
    raise ValueError(kind)


def with_lethal(occ, cost):
    """The obstacles of a cost map: ``occ`` or infinite cost."""
    occ = np.asarray(occ, bool)
    return occ if cost is None else occ | np.isinf(np.asarray(cost, np.float32))


def least_free_cost(occ, cost) -> np.float32:
    """The least cost of a free cell (1 if none is free)."""
    free = np.asarray(cost, np.float32)[~with_lethal(occ, cost)]
    return F32(free.min()) if free.size else F32(1.0)


def move_cost_f32(length, c_from, c_to, rule: str) -> np.float32:
    """The float32 cost of one move on a cost map (module docstring)."""
    if rule == "mean":
        return F32(F32(length) * F32(F32(F32(c_from) + F32(c_to)) * F32(0.5)))
    if rule == "entered":
        return F32(F32(length) * F32(c_to))
    raise ValueError(rule)


def astar_ref(
    occ, start, goal, w=0.5, heuristic="euclidean", diagonal="no_corner_cutting", cost=None, cost_rule="mean"
) -> RefResult:
    """Plain heapq weighted A* with jaxplan's documented semantics (see module docstring);
    ``cost`` a cost map (``RefResult.cost`` is then the goal's float32 g)."""
    occ = with_lethal(occ, cost)
    hgt, wid = occ.shape
    sr, sc = int(start[0]), int(start[1])
    gr, gc = int(goal[0]), int(goal[1])
    w = F32(w)
    one_minus_w = F32(F32(1.0) - w)
    hmap = heuristic_grid((gr, gc), (hgt, wid), heuristic)
    if cost is not None:
        cells = np.asarray(cost, np.float32)
        hmap = (hmap * least_free_cost(occ, cost)).astype(F32)
    zero = F32(0.0)
    cost_of = {False: F32(1.0), True: SQRT2_F32}

    def step_cost(r, c, nr, nc, diag):
        if cost is None:
            return cost_of[diag]
        return move_cost_f32(cost_of[diag], cells[r, c], cells[nr, nc], cost_rule)

    def key_of(g, h):
        return F32(F32(w * g) + F32(one_minus_w * h))

    s_flat, g_flat = sr * wid + sc, gr * wid + gc
    table = _move_table(occ.tobytes(), occ.shape, diagonal)  # filled as cells are expanded
    g = {s_flat: zero}
    parent = {}
    closed = set()
    seen = {s_flat}
    h0 = hmap[sr, sc]
    heap = [(key_of(zero, h0), h0, s_flat)]
    expanded = 0
    found = False
    while heap:
        k, hh, cur = heapq.heappop(heap)
        if cur in closed:
            continue  # a stale entry (lazy deletion)
        closed.add(cur)
        expanded += 1
        if cur == g_flat:
            found = True
            break
        r, c = divmod(cur, wid)
        g_cur = g[cur]
        moves = table.get(cur)
        if moves is None:
            moves = table[cur] = legal_moves(occ, r, c, diagonal)
        for nr, nc, diag in moves:
            nf = nr * wid + nc
            if nf in closed:
                continue
            g_new = F32(g_cur + step_cost(r, c, nr, nc, diag))
            old = g.get(nf)
            if old is not None and not (g_new < old):
                continue
            g[nf] = g_new
            parent[nf] = cur
            seen.add(nf)
            hn = hmap[nr, nc]
            heapq.heappush(heap, (key_of(g_new, hn), hn, nf))
    if not found:
        return RefResult(False, math.inf, [], expanded, len(seen), math.inf)
    path = [g_flat]
    while path[-1] != s_flat:
        path.append(parent[path[-1]])
    path = [divmod(f, wid) for f in reversed(path)]
    return RefResult(True, float(g[g_flat]), path, expanded, len(seen), path_length_f32(path))


def move_graph(
    occ, diagonal: str = "no_corner_cutting", cost=None, cost_rule="mean"
) -> scipy.sparse.csr_matrix:
    """Sparse ``(H*W, H*W)`` float64 adjacency of the legal moves (cost 1 / sqrt 2, times the
    cell-cost rule in float64 on a cost map).

    Vectorised with NumPy slicing of a padded free mask (a second, independent encoding of
    the rules in :func:`legal_moves`; ``tests/test_grid.py`` checks that they agree).
    """
    if diagonal not in DIAGONAL_RULES:
        raise ValueError(diagonal)
    occ = with_lethal(occ, cost)
    hgt, wid = occ.shape
    free = np.pad(~occ, 1, constant_values=False)
    cells = None if cost is None else np.asarray(cost, np.float64)

    def view(dr, dc):
        return free[1 + dr : 1 + dr + hgt, 1 + dc : 1 + dc + wid]

    rows, cols, vals = [], [], []
    for dr, dc in MOVES:
        ok = view(0, 0) & view(dr, dc)
        if dr != 0 and dc != 0:
            a, b = view(dr, 0), view(0, dc)
            if diagonal == "no_corner_cutting":
                ok &= a & b
            elif diagonal == "no_squeeze":
                ok &= a | b
        r, c = np.nonzero(ok)
        rows.append(r * wid + c)
        cols.append((r + dr) * wid + (c + dc))
        length = np.full(r.size, math.sqrt(2.0) if dr and dc else 1.0)
        if cells is not None:
            to = cells[r + dr, c + dc]
            length = length * ((cells[r, c] + to) / 2.0 if cost_rule == "mean" else to)
        vals.append(length)
    n = hgt * wid
    return scipy.sparse.csr_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n)
    )


def dijkstra_ref(
    occ, start, diagonal: str = "no_corner_cutting", graph=None, cost=None, cost_rule="mean"
) -> np.ndarray:
    """float64 optimal costs ``d[row, col]`` from ``start`` (inf where unreachable)."""
    occ = np.asarray(occ, bool)
    hgt, wid = occ.shape
    graph = move_graph(occ, diagonal, cost, cost_rule) if graph is None else graph
    d = scipy.sparse.csgraph.dijkstra(graph, directed=True, indices=int(start[0]) * wid + int(start[1]))
    return d.reshape(hgt, wid)


def bfs_labels(occ, diagonal: str = "no_corner_cutting") -> np.ndarray:
    """Connected components by breadth-first search: smallest flat index per component, -1
    on obstacles."""
    occ = np.asarray(occ, bool)
    hgt, wid = occ.shape
    lab = np.full((hgt, wid), -1, np.int64)
    for r0 in range(hgt):
        for c0 in range(wid):
            if occ[r0, c0] or lab[r0, c0] >= 0:
                continue
            root = r0 * wid + c0
            lab[r0, c0] = root
            todo = [(r0, c0)]
            while todo:
                r, c = todo.pop()
                for nr, nc, _ in legal_moves(occ, r, c, diagonal):
                    if lab[nr, nc] < 0:
                        lab[nr, nc] = root
                        todo.append((nr, nc))
    return lab
