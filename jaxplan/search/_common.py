"""What the search engines share, written once and public to the search package.

* :class:`SearchConfig`, the static options of every search (heuristic, diagonal rule, loop
  cap, path capacity), and :func:`search_config`, the one place that merges and checks them.
* :class:`SearchResult`, the per-query fields every search reports (each engine's result
  type starts with exactly these fields, then adds its own diagnostics).
* :func:`valid_queries`: which queries of a batch can be searched (start and goal on free
  cells of the map, ``0 <= w <= 1``), with their cells clipped so gathers stay in range;
  :func:`query_batch`: the batch size of a batched search's arguments, refused when they differ.
* :func:`pack_moves` / :func:`unpack_moves`: the legal moves of every cell in one byte.
* :func:`trace_step`, :func:`read_paths`, :func:`unreverse`, :func:`extract_path`: reading a
  path back from a parent array into a fixed ``-1``-padded buffer.
* :func:`search_status` (the status ladder) and :func:`reported_cost` (the ``cost`` field).
* :func:`batched_pair` and its pieces: the ``custom_vmap`` wiring that makes a search
  written on a batch axis the batching rule of its own one-map version.
* :func:`path_cost`, the reported cost of a path from its move counts (below).

Path cost. Every engine that returns a path (:func:`jaxplan.search.search_core` and
:func:`~jaxplan.search.astar`, :func:`jaxplan.search.search_refill`,
:func:`jaxplan.search.band_astar`, :func:`jaxplan.search.bellman_ford`,
and through them :func:`jaxplan.search.plan_batch`) reports as ``cost`` the length of
that path from its move counts, :func:`path_cost`: ``n_straight + n_diag * float32(sqrt 2)``
rounded to float32 *once*. The float32 ``g`` a search accumulates move by move rounds at
every addition (1777.9921 for a path of 1440 straight and 239 diagonal moves, whose length
is 1777.99704); the priorities that order the search stay those float32 sums.

JAX adaptation. There is no float64 under JAX's default 32-bit mode, so the exact value is
formed in int32 limbs: with ``float32(sqrt 2) = 11863283 / 2**23`` exactly, the length times
``2**23`` is the integer ``M = n_straight * 2**23 + n_diag * 11863283``. Both counts are
split into 12-bit halves, so every partial product stays below ``2**24`` and every limb sum
below ``2**31``; ``M = hi * 2**24 + lo`` with ``hi, lo < 2**24`` (both exact in float32),
so the single float32 addition ``hi * 2**24 + lo`` is the one rounding, and the scale by
``2**-23`` is exact. Valid for up to :data:`MAX_MOVES` moves of each kind (a static check
on the path buffer).

:func:`path_cost64` is the float64 length with the exact ``sqrt(2)`` (NumPy), for comparing
with published optima printed to 8 decimals (MovingAI ``.scen`` files).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax
from jax.custom_batching import custom_vmap
from jaxtyping import Array, ArrayLike, Bool, Float, Int, Shaped

from jaxplan import grid
from jaxplan.backend import BACKENDS
from jaxplan.native import layout
from jaxplan.status import Status

INF = np.float32(np.inf)
"""Float32 infinity: the g / priority of cells a search has not reached."""


class AStarResult(NamedTuple):
    """Result of exact A*: the :class:`~jaxplan.search.SearchResult` fields, then the
    closed and open lists (add a leading batch axis under ``vmap``)."""

    found: Bool[Array, ""]  # (), bool: a path to the goal was found
    status: Int[Array, ""]  # (), int32: a jaxplan.Status code
    cost: Float[
        Array, ""
    ]  # (), float32: path_cost of `path` (one rounding; on cost maps the summed move costs); inf if not found
    path: Int[Array, "P 2"]  # (max_path, 2), int32: (row, col) from start to goal, -1 padded
    path_len: Int[Array, ""]  # (), int32: number of valid rows of `path` (0 if not found)
    expanded: Int[Array, ""]  # (), int32: nodes moved to the closed list (start, goal included)
    generated: Int[Array, ""]  # (), int32: distinct nodes ever put on the open list
    steps: Int[Array, ""]  # (), int32: loop iterations this lane did useful work
    closed: Bool[Array, "H W"]  # (H, W), bool: the closed list (expanded nodes), for figures
    opened: Bool[Array, "H W"]  # (H, W), bool: every node ever generated


# --------------------------------------------------------------------------------------
# Static configuration
# --------------------------------------------------------------------------------------


class SearchConfig(NamedTuple):
    """Static options of every search (hashable: a ``jit`` static argument and a cache key).

    Each search takes it as ``config=`` and also accepts its fields as keywords, which
    replace the config's (:func:`search_config`); ``w`` (and ``delta``) are traced arguments,
    not options, so sweeping them never recompiles.

    >>> SearchConfig(heuristic="octile").path_capacity((20, 30))
    200
    """

    heuristic: str = "euclidean"  # grid.HEURISTICS; Bellman-Ford ignores it (octile bound)
    diagonal: str = "no_corner_cutting"  # grid.DIAGONAL_RULES: when a diagonal move is legal
    max_steps: int | None = None  # cap on `steps` (loop iterations); None: the engine's default
    max_path: int | None = None  # path buffer length P; None: default_max_path((H, W))
    backend: str = "auto"  # exact A* only: "auto" (native CPU kernel when built), "native", "jax"
    cost_rule: str = "mean"  # grid.COST_RULES: a move's cost on a cost map (exact A* only)

    def step_cap(self, default: int) -> int:
        """``max_steps``, or ``default`` (the engine's own, e.g. ``H * W``) if unset."""
        return int(default) if self.max_steps is None else int(self.max_steps)

    def path_capacity(self, shape: tuple[int, int]) -> int:
        """``max_path``, or :func:`default_max_path` of the map ``shape`` if unset."""
        return default_max_path(shape) if self.max_path is None else int(self.max_path)


def default_max_path(shape: tuple[int, int]) -> int:
    """Default path capacity: ``min(H * W, 4 * (H + W))`` cells.

    Args:
        shape: the map's ``(H, W)``.

    Returns:
        The number of cells a path buffer holds.

    >>> default_max_path((5, 5)), default_max_path((64, 64))
    (25, 512)
    """
    h, w = shape
    return int(min(h * w, 4 * (h + w)))


def search_config(config: SearchConfig | None = None, **options: object) -> SearchConfig:
    """A search's static options, checked: the one place that reads them.

    Args:
        config: the base configuration (default ``SearchConfig()``).
        **options: fields to replace (``heuristic``, ``diagonal``, ``max_steps``,
            ``max_path``, ``backend``, ``cost_rule``); ``None`` leaves a field as it is; ``max_expansions``
            is accepted as the former name of ``max_steps``.

    Returns:
        The checked :class:`SearchConfig`, caps as ``int``.

    Raises:
        TypeError: an unknown option.
        ValueError: a bad value.

    >>> search_config(SearchConfig(max_path=64), heuristic="octile", max_steps=10.0)
    SearchConfig(heuristic='octile', diagonal='no_corner_cutting', max_steps=10, max_path=64, backend='auto', cost_rule='mean')
    """
    cfg = SearchConfig() if config is None else config
    if not isinstance(cfg, SearchConfig):
        raise TypeError(f"config must be a SearchConfig, got {type(cfg).__name__}")
    if "max_expansions" in options:  # the former name of max_steps, kept for existing callers
        former = options.pop("max_expansions")
        if former is not None:
            if options.get("max_steps") not in (None, former):
                raise ValueError("give max_steps or its former name max_expansions, not both")
            options["max_steps"] = former
    unknown = sorted(set(options) - set(SearchConfig._fields))
    if unknown:
        raise TypeError(f"unknown search option(s) {unknown}; the options are {list(SearchConfig._fields)}")
    cfg = cfg._replace(**{k: v for k, v in options.items() if v is not None})
    grid.check_choice(cfg.heuristic, grid.HEURISTICS, "heuristic")
    grid.check_choice(cfg.diagonal, grid.DIAGONAL_RULES, "diagonal")
    grid.check_choice(cfg.backend, BACKENDS, "backend")
    grid.check_choice(cfg.cost_rule, grid.COST_RULES, "cost_rule")
    caps = {}
    for name in ("max_steps", "max_path"):
        v = getattr(cfg, name)
        if v is not None:
            if isinstance(v, bool) or int(v) != v or v < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {v!r}")
            caps[name] = int(v)
    return cfg._replace(**caps)


# --------------------------------------------------------------------------------------
# Results
# --------------------------------------------------------------------------------------


class SearchResult(NamedTuple):
    """The per-query fields of every search (add leading batch axes under ``vmap``).

    :class:`~jaxplan.search.AStarResult`, :class:`~jaxplan.search.RefillResult`,
    :class:`~jaxplan.search.BandResult` and
    :class:`~jaxplan.search.BFResult` start with these fields, in this order and
    with this meaning (each engine's docstring says what it counts as an expansion), then add
    their diagnostics; :func:`search_fields` takes these fields out of any of them.
    """

    found: Bool[Array, "..."]  # (), bool: a path to the goal was found
    status: Int[Array, "..."]  # (), int32: a jaxplan.Status code
    cost: Float[
        Array, "..."
    ]  # (), float32: path_cost of `path` (one rounding; on cost maps the summed move costs); inf if not found
    path: Int[Array, "... P 2"]  # (max_path, 2), int32: (row, col) start -> goal, -1 padded
    path_len: Int[Array, "..."]  # (), int32: valid rows of `path` (0 if not found)
    expanded: Int[Array, "..."]  # (), int32: nodes expanded (engine docstring), 0 if invalid
    generated: Int[Array, "..."]  # (), int32: distinct nodes reached (start included), 0 if invalid
    steps: Int[Array, "..."]  # (), int32: loop iterations this query did work in


def search_fields(result) -> SearchResult:
    """The :class:`SearchResult` fields of any engine's result (arrays unchanged)."""
    return SearchResult(*(getattr(result, name) for name in SearchResult._fields))


def search_status(valid, found, overflow, finished) -> Int[Array, "..."]:
    """The status ladder of a search, int32: ``INVALID_INPUT`` where not ``valid``; else
    ``PATH_OVERFLOW`` / ``OK`` where ``found`` (by ``overflow``, the path did not fit the
    buffer); else ``NO_PATH`` where the search ``finished`` (nothing left to expand); else
    ``OUT_OF_STEPS`` (the loop cap ended it)."""
    return jnp.where(
        ~valid,
        Status.INVALID_INPUT,
        jnp.where(
            found,
            jnp.where(overflow, Status.PATH_OVERFLOW, Status.OK),
            jnp.where(finished, Status.NO_PATH, Status.OUT_OF_STEPS),
        ),
    ).astype(jnp.int32)


def reported_cost(found, overflow, g_goal, path, path_len, weighted: bool = False) -> Float[Array, "..."]:
    """The ``cost`` field: :func:`path_cost` of the returned path where it was ``found``,
    the search's own ``g_goal`` where the buffer ``overflow``-ed (it then holds only part of
    the path), ``inf`` where not found. On a cost map (``weighted``, static) it is ``g_goal``
    wherever found: the float32 sum of the path's move costs from the start, in path order."""
    if weighted:
        return jnp.where(found, g_goal, INF)
    return jnp.where(found, jnp.where(overflow, g_goal, path_cost(path, path_len)), INF)


# --------------------------------------------------------------------------------------
# Queries, moves, paths
# --------------------------------------------------------------------------------------


def weight_ok(w):
    """Whether ``0 <= w <= 1`` (``False`` for NaN); NumPy or JAX arrays."""
    return (w >= 0.0) & (w <= 1.0)


@jax.jit
def valid_queries(maps, start, goal, w=None):
    """``(valid, start, goal)``: which queries can be searched, and their cells clipped
    into the map (an invalid query's gathers stay in range; its lane does no search).

    ``maps`` is one ``(H, W)`` map shared by every query or ``(Q, H, W)``, one per query;
    ``start``, ``goal`` are ``(Q, 2)`` (or ``(2,)`` with one map) ``(row, col)``; ``w`` the
    weights, or ``None`` for a search without one. A query is valid when its start and goal
    lie on the map on free cells and :func:`weight_ok`. ``valid`` is bool ``(Q,)``, the
    cells int32.

    >>> occ = jnp.zeros((3, 3), bool).at[1, 1].set(True)
    >>> v, s, g = valid_queries(occ, jnp.array([[0, 0], [1, 1], [5, 0]]), jnp.array([[2, 2]] * 3))
    >>> v.tolist(), s[2].tolist()
    ([True, False, False], [2, 0])
    """
    maps = jnp.asarray(maps, bool)
    h, wd = maps.shape[-2:]
    hi = jnp.array([h - 1, wd - 1], jnp.int32)
    lane = None if maps.ndim == 2 else jnp.arange(maps.shape[0])

    def free(cell):
        cell = jnp.asarray(cell, jnp.int32)
        cc = jnp.clip(cell, 0, hi)
        occupied = maps[cc[..., 0], cc[..., 1]] if lane is None else maps[lane, cc[:, 0], cc[:, 1]]
        return grid.in_bounds(cell, (h, wd)) & ~occupied, cc

    ok_s, start = free(start)
    ok_g, goal = free(goal)
    valid = ok_s & ok_g
    if w is not None:
        valid = valid & weight_ok(jnp.asarray(w, jnp.float32))
    return valid, start, goal


def query_batch(
    occ: Shaped[ArrayLike, "..."],
    start: Int[ArrayLike, "..."],
    goal: Int[ArrayLike, "..."],
    w: Float[ArrayLike, "..."] | float | None,
    names: tuple[str, str, str, str] = ("occ", "start", "goal", "w"),
) -> int:
    """The number of queries ``Q`` of a batched search's arguments, checked before any work.

    ``occ`` is one ``(H, W)`` map shared by every query or ``(Q, H, W)``; ``start`` and
    ``goal`` are ``(Q, 2)`` (or ``(2,)``: one query); ``w`` is one weight ``()`` shared by
    every query or ``(Q,)``, or ``None`` for a search without one. Only shapes are read, so
    traced arrays are checked too.

    Args:
        occ: the map(s).
        start: the start cells.
        goal: the goal cells.
        w: the weight(s), or ``None``.
        names: the four arguments' names in the caller, for the messages.

    Returns:
        ``Q``.

    Raises:
        ValueError: an argument of the wrong rank, or batch sizes that differ
            (:func:`jaxplan.grid.batch_size`), naming the arguments and their sizes.

    >>> query_batch(np.zeros((8, 4, 4), bool), np.zeros((8, 2), int), np.zeros((8, 2), int), 0.5)
    8
    >>> query_batch(np.zeros((8, 4, 4), bool), np.zeros((5, 2), int), np.zeros((8, 2), int), 0.5)
    Traceback (most recent call last):
    ...
    ValueError: batch sizes differ: occ 8, start 5, goal 8; each needs one row per query (occ may be one (H, W) map and w one scalar for all queries)
    """
    n_occ, n_start, n_goal, n_w = names
    o = np.shape(occ)
    if len(o) not in (2, 3):
        raise ValueError(f"{n_occ} must be (H, W) (one map for all queries) or (Q, H, W), got shape {o}")
    sizes = {n_occ: o[0] if len(o) == 3 else None}
    for name, cells in ((n_start, start), (n_goal, goal)):
        c = np.shape(cells)
        if len(c) not in (1, 2) or c[-1:] != (2,):
            raise ValueError(f"{name} must be (Q, 2) (row, col) cells, got shape {c}")
        sizes[name] = c[0] if len(c) == 2 else 1
    if w is not None:
        ws = np.shape(w)
        if len(ws) > 1:
            raise ValueError(f"{n_w} must be one weight () or one per query (Q,), got shape {ws}")
        sizes[n_w] = ws[0] if ws else None
    shared = f"{n_occ} may be one (H, W) map" + (
        f" and {n_w} one scalar for all queries" if w is not None else ""
    )
    return grid.batch_size(shared, **sizes)


MOVE_BITS = (1 << np.arange(8)).astype(np.int32)
"""Bit ``k`` of a packed move byte says whether move ``grid.OFFSETS[k]`` is legal."""


def pack_moves(maps: Bool[Array, "M H W"], diagonal: str) -> Int[Array, "MN"]:
    """The legal moves of every cell of ``maps`` packed into one ``uint8``, flat
    ``(M * H * W,)``: one gather per expansion instead of 24 occupancy look-ups."""
    legal = jax.vmap(lambda o: grid.move_mask(o, diagonal))(jnp.asarray(maps, bool))  # (M, 8, H, W)
    bits = jnp.asarray(MOVE_BITS, jnp.uint8)[None, :, None, None]
    return jnp.sum(jnp.where(legal, bits, jnp.uint8(0)), axis=1, dtype=jnp.uint8).reshape(-1)


def unpack_moves(moves: Int[Array, "MN"], idx: Int[Array, "L"]) -> Bool[Array, "L 8"]:
    """Legality of the 8 moves out of the cells ``moves[idx]`` (:func:`pack_moves`)."""
    # the byte is widened before the bit test: a uint8 compare fused with the g / priority
    # reads hit an LLVM instruction-selection failure on AVX-512 (XLA:CPU, jaxlib 0.10.2)
    return (moves[idx].astype(jnp.int32)[:, None] & jnp.asarray(MOVE_BITS)[None]) != 0


def trace_step(parent, cell_base, start, node, n_cells, rev, row, max_path, active=True):
    """Follow one parent pointer for every lane: ``(node, n_cells, rev)`` after writing
    ``node`` (a flat index within the lane's map) at ``rev[row * max_path + n_cells]``.

    ``parent`` is flat over the lanes (lane ``l``'s cells from ``cell_base[l]``), ``rev`` the
    flat ``(rows * max_path,)`` buffer of reversed paths (goal first). A lane is live while
    ``active``, ``node >= 0`` and its buffer row has room; the start's parent is ``-1``.
    Dead lanes write to a dropped index and keep their values.
    """
    live = active & (node >= 0) & (n_cells < max_path)
    rev = rev.at[jnp.where(live, row * max_path + n_cells, rev.shape[0])].set(node, mode="drop")
    nxt = jnp.where(node == start, -1, parent[cell_base + jnp.maximum(node, 0)])
    return jnp.where(live, nxt, node), n_cells + live.astype(jnp.int32), rev


def unreverse(rev: Int[Array, "B P"], n_cells: Int[Array, "B"], width: int) -> Int[Array, "B P 2"]:
    """``(row, col)`` paths start -> goal from reversed flat ones (their first ``n_cells``
    entries, goal first), padded with ``-1``."""
    p = rev.shape[-1]
    j = jnp.arange(p)[None]
    idx = jnp.clip(n_cells[:, None] - 1 - j, 0, p - 1)
    flat = jnp.where(j < n_cells[:, None], jnp.take_along_axis(rev, idx, axis=1), -1)
    return jnp.where(flat[..., None] >= 0, grid.from_flat(jnp.maximum(flat, 0), width), -1).astype(jnp.int32)


def read_paths(parent, cell_base, start, goal, found, width: int, max_path: int):
    """``(path, path_len, overflow)`` of ``B`` lanes from their parent pointers.

    ``parent`` is flat over the lanes (lane ``l``'s cells from ``cell_base[l]``), ``start``,
    ``goal`` ``(B,)`` flat indices within a map. The paths run start -> goal in a
    ``(B, max_path, 2)`` buffer padded with -1; ``overflow`` is set where a path has more
    than ``max_path`` cells (the buffer then holds its last ``max_path`` cells). The loop
    condition is a scalar ``any`` over the lanes (no per-lane select under ``vmap``).
    """
    b = start.shape[0]
    row = jnp.arange(b, dtype=jnp.int32)

    def cond(c):
        node, n_cells, _ = c
        return jnp.any((node >= 0) & (n_cells < max_path))

    def body(c):
        return trace_step(parent, cell_base, start, *c, row, max_path)

    rev0 = jnp.full((b * max_path,), -1, jnp.int32)
    node0 = jnp.where(found, goal, -1).astype(jnp.int32)
    node, n_cells, rev = lax.while_loop(cond, body, (node0, jnp.zeros((b,), jnp.int32), rev0))
    path = unreverse(rev.reshape(b, max_path), n_cells, width)
    return path, n_cells.astype(jnp.int32), node >= 0


def extract_path(
    parent: Int[ArrayLike, "N"],
    start: Int[ArrayLike, ""],
    goal: Int[ArrayLike, ""],
    found: Bool[ArrayLike, ""],
    width: int,
    max_path: int,
) -> tuple[Int[Array, "P 2"], Int[Array, ""], Bool[Array, ""]]:
    """The path of one search, read back from its parent pointers (:func:`read_paths`).

    Args:
        parent: ``(H * W,)`` int flat index of each cell's parent, -1 if none.
        start: flat index of the start, ``()``.
        goal: flat index of the goal, ``()``.
        found: whether the goal was reached, ``()`` bool.
        width: the map's ``W``.
        max_path: the path buffer's length ``P``.

    Returns:
        ``(path, path_len, overflow)``: ``(P, 2)`` int32 ``(row, col)`` cells from start to
        goal, -1 padded; ``()`` the number of cells; ``()`` bool, the path did not fit.
    """
    out = read_paths(
        jnp.asarray(parent, jnp.int32),
        jnp.zeros((1,), jnp.int32),
        jnp.asarray(start, jnp.int32)[None],
        jnp.asarray(goal, jnp.int32)[None],
        jnp.asarray(found)[None],
        width,
        max_path,
    )
    return jax.tree.map(lambda x: x[0], out)


# --------------------------------------------------------------------------------------
# custom_vmap wiring
# --------------------------------------------------------------------------------------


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


# --------------------------------------------------------------------------------------
# Path cost
# --------------------------------------------------------------------------------------

SQRT2_NUMERATOR = layout.SQRT2_NUMERATOR
"""``float32(sqrt 2) == SQRT2_NUMERATOR / 2**23`` exactly (24 significant bits;
:data:`jaxplan.native.layout.SQRT2_NUMERATOR`, which the native A* kernel is built with)."""
MAX_MOVES = 1 << 22
"""Most moves of one kind that :func:`count_cost` rounds exactly (its int32 limbs' range)."""

_LO12 = (1 << 12) - 1


@jax.jit
def move_counts(
    path: Int[Array, "... P 2"], path_len: Int[Array, "..."]
) -> tuple[Int[Array, "..."], Int[Array, "..."]]:
    """``(n_straight, n_diag)``, int32 ``(...)``: the moves of ``-1``-padded ``(row, col)``
    paths whose first ``path_len`` cells are valid.

    >>> n_s, n_d = move_counts(jnp.array([[0, 0], [1, 1], [1, 2], [-1, -1]]), 3)
    >>> int(n_s), int(n_d)
    (1, 1)
    """
    path = jnp.asarray(path, jnp.int32)
    n = jnp.asarray(path_len, jnp.int32)
    step = jnp.abs(jnp.diff(path, axis=-2)) > 0  # (..., P-1, 2): row / column changes
    live = jnp.arange(path.shape[-2] - 1) < (n[..., None] - 1)
    diag = step[..., 0] & step[..., 1] & live
    straight = (step[..., 0] ^ step[..., 1]) & live
    return jnp.sum(straight, axis=-1, dtype=jnp.int32), jnp.sum(diag, axis=-1, dtype=jnp.int32)


@jax.jit
def count_cost(n_straight: Int[Array, "..."], n_diag: Int[Array, "..."]) -> Float[Array, "..."]:
    """float32 ``n_straight + n_diag * float32(sqrt 2)``, rounded once (see the module
    docstring); counts up to :data:`MAX_MOVES`.

    >>> float(count_cost(jnp.int32(1440), jnp.int32(239)))
    1777.9970703125
    """
    ns = jnp.asarray(n_straight, jnp.int32)
    nd = jnp.asarray(n_diag, jnp.int32)
    c1, c0 = SQRT2_NUMERATOR >> 12, SQRT2_NUMERATOR & _LO12
    d1, d0 = nd >> 12, nd & _LO12
    s1, s0 = ns >> 12, ns & _LO12
    # M = ns * 2**23 + nd * (c1 * 2**12 + c0) in base-2**12 limbs l2, l1, l0
    l0 = d0 * c0
    l1 = d1 * c0 + d0 * c1 + s0 * (1 << 11) + (l0 >> 12)
    l2 = d1 * c1 + s1 * (1 << 11) + (l1 >> 12)  # < 2**24 for counts < 2**22
    lo = (l1 & _LO12) * (1 << 12) + (l0 & _LO12)  # < 2**24
    total = l2.astype(jnp.float32) * jnp.float32(2.0**24) + lo.astype(jnp.float32)  # the one rounding
    return total * jnp.float32(2.0**-23)


@jax.jit
def path_cost(path: Int[Array, "... P 2"], path_len: Int[Array, "..."]) -> Float[Array, "..."]:
    """float32 length of ``-1``-padded paths from their move counts (:func:`count_cost`).

    Args:
        path: ``(..., P, 2)`` int ``(row, col)`` cells, padded with -1.
        path_len: ``(...)`` int, the valid cells of each path.

    Returns:
        ``(...)`` float32 lengths, rounded once: 0 for a single cell, ``inf`` where
        ``path_len == 0`` (no path).

    >>> float(path_cost(jnp.array([[0, 0], [1, 1], [1, 2], [-1, -1]]), 3))
    2.4142136573791504
    """
    if path.shape[-2] - 1 > MAX_MOVES:
        raise ValueError(f"path buffers of more than {MAX_MOVES + 1} cells are not supported")
    n_s, n_d = move_counts(path, path_len)
    return jnp.where(jnp.asarray(path_len) > 0, count_cost(n_s, n_d), jnp.float32(jnp.inf))


def path_cost64(path: Int[ArrayLike, "... P 2"], path_len: Int[ArrayLike, "..."]) -> np.ndarray:
    """Exact float64 length of grid paths (straight moves 1, diagonal moves ``sqrt(2)``).

    This is what to compare with a ``.scen`` optimal length printed to 8 decimals (float32
    carries about 7 digits).

    Args:
        path: ``(..., P, 2)`` int ``(row, col)`` cells, padded with -1.
        path_len: ``(...)`` int, the valid cells of each path.

    Returns:
        ``(...)`` float64 NumPy lengths, ``inf`` where ``path_len == 0``.

    >>> path_cost64(np.array([[0, 0], [1, 1], [1, 2], [-1, -1]]), 3).round(6).item()
    2.414214
    """
    n_s, n_d = (np.asarray(c, np.float64) for c in move_counts(np.asarray(path), np.asarray(path_len)))
    return np.where(np.asarray(path_len) > 0, n_s + math.sqrt(2.0) * n_d, np.inf)


__all__ = [
    "AStarResult",
    "BACKENDS",
    "INF",
    "MAX_MOVES",
    "MOVE_BITS",
    "SQRT2_NUMERATOR",
    "SearchConfig",
    "SearchResult",
    "batched_pair",
    "broadcast_rule",
    "count_cost",
    "default_max_path",
    "extract_path",
    "fold_batch",
    "move_counts",
    "pack_moves",
    "path_cost",
    "path_cost64",
    "query_batch",
    "read_paths",
    "reported_cost",
    "search_config",
    "search_fields",
    "search_status",
    "trace_step",
    "unbatch",
    "unpack_moves",
    "unreverse",
    "valid_queries",
    "weight_ok",
]
