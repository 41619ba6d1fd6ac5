"""Batch driver: many queries through one compiled search, with stragglers kept in check.

A ``vmap``-ped search loop runs until its slowest lane finishes, so the driver arranges the
work before searching:

1. **Screening.** A query whose goal is unreachable is answered ``NO_PATH`` without a
   search (otherwise A* closes the start's whole component: the worst straggler). Default
   ``"local"``: a fixed number of flood sweeps from both ends (:func:`enclosed`) proves
   unreachability whenever the start's or the goal's component is small (the usual case on
   random maps: a goal walled into a pocket); ``"labels"``: exact component labels
   (:func:`jaxplan.grid.component_labels`), measured slower than the search itself on
   4096 maps of 20 x 20 (2.5 s vs about 1 s), because its loop runs to the slowest map.
   Queries with a start / goal off the map or on an obstacle are ``INVALID_INPUT``.
2. **Grouping.** The remaining queries are sorted by a difficulty estimate (the octile
   distance from start to goal, a lower bound on the path and a good proxy for the number
   of expansions) and cut into chunks of ``chunk`` queries, so lanes of one chunk finish at
   about the same step.
3. **Chunking.** Every chunk has the same static shape (the last one is padded by repeating
   its last query), so one compilation serves all; results go back to the input order.

``BatchResult.useful_fraction`` is the fraction of loop-step slots (lane x step of every
chunk, padding lanes included) in which a lane did useful work.
With ``refill=True`` (mode ``"exact"`` only) steps 2-3 are replaced by **lane refill**
(:func:`jaxplan.search.search_refill`): all searched queries go into one queue,
hardest first (descending octile distance, so the long ones do not form the tail), and
``chunk`` lanes take the next query as soon as theirs ends; ``useful_fraction`` is then
sum of steps / (loop iterations x lanes) and ``n_chunks`` is the number of devices used.
The queue is padded to a multiple of ``chunk`` with invalid dummy queries (one step each) so
that screening does not change the compiled shape at every call.
The search itself is :func:`jaxplan.search.search_batched` (``mode="exact"``),
:func:`jaxplan.search.band_astar` (``"band"``) or
:func:`jaxplan.search.bellman_ford` (``"bf"``), jitted per chunk shape by
:func:`chunk_search`; every mode reports the
:class:`~jaxplan.search.SearchResult` fields.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import ArrayLike, Float, Int, Shaped

from jaxplan import backend as _backend
from jaxplan import grid
from jaxplan.memory import oom_named
from jaxplan.search._astar import search_batched
from jaxplan.search._common import (
    SearchConfig,
    SearchResult,
    query_batch,
    search_config,
    search_fields,
    valid_queries,
    weight_ok,
)
from jaxplan.search._refill import jitted_refill
from jaxplan.search._wavefront import band_astar, bellman_ford
from jaxplan.status import Status

MODES = ("exact", "band", "bf")
"""The search modes of :func:`plan_batch`: weighted A*, Band A*, Bellman-Ford."""


class BatchResult(NamedTuple):
    """Results of :func:`plan_batch`, NumPy arrays in the input order (Q queries): the
    :class:`~jaxplan.search.SearchResult` fields of the mode's search, then the
    driver's counters. Screened queries have 0 ``expanded``, ``generated`` and ``steps``."""

    found: np.ndarray  # (Q,), bool: a path to the goal was found
    status: np.ndarray  # (Q,), int32: jaxplan.Status codes
    cost: np.ndarray  # (Q,), float32: path_cost of `path` (one rounding); inf if not found
    path: np.ndarray  # (Q, max_path, 2), int32: (row, col) start -> goal, -1 padded
    path_len: np.ndarray  # (Q,), int32: valid rows of `path` (0 if not found)
    expanded: np.ndarray  # (Q,), int32: as the mode's search counts them (bf: live cells)
    generated: np.ndarray  # (Q,), int32: as the mode's search counts them (bf: cells reached)
    steps: np.ndarray  # (Q,), int32: loop iterations (expansions / steps / sweeps)
    useful_fraction: float  # useful lane-steps / all lane-step slots of the searched chunks
    n_chunks: int  # compiled-search calls
    n_screened: int  # queries answered without a search (NO_PATH or INVALID_INPUT)
    backend: str = "jax"  # the search that ran: "native" (C++ kernel) or "jax"


#: Cells per chunk the dense modes aim at (``chunk * H * W``): 2**20 float32 cells = 4 MiB per
#: field, about what stays in this machine's caches.
DENSE_CHUNK_CELLS = 1 << 20


def default_chunk(mode: str, shape: tuple[int, int]) -> int:
    """Default queries per compiled call: 256 for ``"exact"`` (4096 random maps, ms/map for
    chunks of 1024 / 256 / 64: 20 x 20 0.16 / 0.11 / 0.09, 64 x 64 1.31 / 0.84 / 0.87: larger
    chunks straggle more), also as the lane count of ``refill`` (128-256 lanes measured best
    on 20 x 20, den312d and random512; 1024 slower); for the whole-grid modes ``"bf"`` / ``"band"`` at most
    :data:`DENSE_CHUNK_CELLS` cells per chunk (and at most 1024 queries). Measured on the
    2-core CPU, Bellman-Ford, 64 random 256 x 256 maps: chunk 64 46-58 ms/map, 16 29 ms/map
    (useful slots 0.51 -> 0.80: smaller chunks also straggle less); at 64 x 64 (B = 1024)
    chunks of 16-256 are within 10 %.

    Args:
        mode: the search mode of :func:`jaxplan.search.plan_batch`: ``"exact"``, or a
            whole-grid mode (``"bf"``, ``"band"``; any other name is treated as one).
        shape: the map's ``(H, W)`` (unused for ``"exact"``).

    Returns:
        The number of queries per chunk: 256 for ``"exact"``, else
        ``2**20 // (H * W)`` clipped to ``[1, 1024]``.
    """
    if mode == "exact":
        return 256
    h, w = shape
    return int(max(1, min(1024, DENSE_CHUNK_CELLS // (h * w))))


@functools.cache
def _labels_fn(diagonal: str):
    return jax.jit(jax.vmap(lambda o: grid.component_labels(o, diagonal)))


@functools.cache
def chunk_search(mode: str, shared: bool, config: SearchConfig):
    """The jitted search of one chunk, ``f(occ, starts, goals, w, delta) -> SearchResult``
    (``B`` queries; ``occ`` is ``(H, W)`` if ``shared`` else ``(B, H, W)``; ``delta`` is used
    by ``"band"`` only, ``w`` by all but ``"bf"``), for callers that compile it ahead."""
    if mode == "exact":

        def one(o, s, g, w, d):
            o = jnp.broadcast_to(o, (s.shape[0],) + o.shape[-2:])
            return search_fields(search_batched(o, s, g, w, config=config))

    elif mode == "band":

        def one(o, s, g, w, d):
            f = jax.vmap(
                lambda o1, s1, g1, w1: band_astar(o1, s1, g1, w1, d, config=config),
                in_axes=(None if shared else 0, 0, 0, 0),
            )
            return search_fields(f(o, s, g, w))

    elif mode == "bf":

        def one(o, s, g, w, d):
            f = jax.vmap(
                lambda o1, s1, g1: bellman_ford(o1, s1, g1, config=config),
                in_axes=(None if shared else 0, 0, 0),
            )
            return search_fields(f(o, s, g))

    else:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    return jax.jit(one)


@functools.cache
def cost_chunk_search(config: SearchConfig):
    """The jitted exact search of one chunk on cost maps, ``f(occ, starts, goals, w, cost)
    -> SearchResult`` (``occ`` and ``cost`` each ``(H, W)`` shared or ``(B, H, W)``)."""

    def one(o, s, g, w, c):
        b = s.shape[0]
        o = jnp.broadcast_to(o, (b,) + o.shape[-2:])
        c = jnp.broadcast_to(c, (b,) + c.shape[-2:])
        return search_fields(search_batched(o, s, g, w, cost=c, config=config))

    return jax.jit(one)


def refill_split(todo, lanes: int, n_dev: int):
    """``(parts, lanes, npad)``: the queue ``todo`` split over ``n_dev`` devices (interleaved,
    so each part stays hardest-first), the lane count and one padded queue length for all
    parts (one compilation)."""
    parts = [p for p in (todo[i::n_dev] for i in range(n_dev)) if len(p)]
    lanes = max(1, min(int(lanes), min(len(p) for p in parts)))
    npad = -(-max(len(p) for p in parts) // lanes) * lanes
    return parts, lanes, npad


def refill_call(occ, starts, goals, wq, todo, lanes, config: SearchConfig, npad=None):
    """``(fn, args, n_padded)`` of the lane-refill search of queries ``todo`` (in that queue
    order), padded with invalid dummies (``w = -1``) to ``npad`` (default: the next multiple
    of ``lanes``)."""
    if npad is None:
        npad = -(-len(todo) // lanes) * lanes
    idx = np.concatenate([todo, np.full(npad - len(todo), todo[-1])])
    wv = wq[idx].copy()
    wv[len(todo) :] = -1.0
    o = jnp.asarray(occ) if occ.ndim == 2 else jnp.asarray(occ[idx])
    fn = jitted_refill(lanes, config)
    return fn, (o, jnp.asarray(starts[idx]), jnp.asarray(goals[idx]), jnp.asarray(wv)), npad


def difficulty(starts: np.ndarray, goals: np.ndarray) -> np.ndarray:
    """Octile distance start -> goal, ``(Q,)`` float64: the grouping key."""
    d = np.abs(np.asarray(starts, np.float64) - np.asarray(goals, np.float64))
    return d.max(-1) + (np.sqrt(2.0) - 1.0) * d.min(-1)


def enclosed(occ, start, goal, diagonal: str = "no_corner_cutting", sweeps: int = 16):
    """Whether ``goal`` is provably unreachable from ``start`` after ``sweeps`` (static) flood
    sweeps from both ends: a flood that stopped growing is a whole component, so if the
    start's or the goal's component is complete and lacks the other end, there is no path.
    ``False`` means "not proven" (both components are larger than the sweeps reach).
    Fixed cost ``O(sweeps * 8 * H * W)`` bit operations, no straggling under ``vmap``."""
    occ = jnp.asarray(occ, bool)
    h, w = occ.shape
    legal = grid.move_mask(occ, diagonal)
    rows = jnp.arange(h)[:, None]
    cols = jnp.arange(w)[None, :]
    a0 = (rows == start[0]) & (cols == start[1])
    b0 = (rows == goal[0]) & (cols == goal[1])
    src = [grid.shift(legal[k], -dr, -dc, fill=False) for k, (dr, dc) in enumerate(grid.OFFSETS.tolist())]

    def grow(m):
        out = m
        for k, (dr, dc) in enumerate(grid.OFFSETS.tolist()):
            out = out | (grid.shift(m, -dr, -dc, fill=False) & src[k])
        return out

    def body(_, c):
        a, b, da, db = c
        na, nb = grow(a), grow(b)
        return na, nb, jnp.any(na != a), jnp.any(nb != b)

    a, b, ga, gb = jax.lax.fori_loop(0, sweeps, body, (a0, b0, True, True))
    return (~ga & ~jnp.any(a & b0)) | (~gb & ~jnp.any(b & a0))


@functools.cache
def _enclosed_fn(diagonal: str, shared: bool, sweeps: int):
    f = jax.vmap(lambda o, s, g: enclosed(o, s, g, diagonal, sweeps), in_axes=(None if shared else 0, 0, 0))
    return jax.jit(f)


def screen(
    occ: np.ndarray,
    starts: np.ndarray,
    goals: np.ndarray,
    diagonal: str = "no_corner_cutting",
    method: str = "local",
    sweeps: int = 16,
):
    """``(valid, reachable)`` bool ``(Q,)`` arrays; ``occ`` is ``(H, W)`` or ``(Q, H, W)``.

    ``method="labels"``: exact, by component labels (:func:`jaxplan.grid.component_labels`;
    its loop runs until the slowest map's labels settle, which on 4096 small maps costs more
    than the search). ``method="local"`` (default): :func:`enclosed` with ``sweeps`` flood
    sweeps; ``reachable`` is then "not proven unreachable" (a pair of large, separate
    components still goes to the search, which reports ``NO_PATH``)."""
    occ = np.asarray(occ, bool)
    shared = occ.ndim == 2
    q = len(starts)
    ok, sc, gc = (np.asarray(a) for a in valid_queries(occ, np.asarray(starts), np.asarray(goals)))
    lane = np.zeros(q, np.int64) if shared else np.arange(q)
    maps = occ[None] if shared else occ
    if method == "labels":
        labels = np.asarray(_labels_fn(diagonal)(jnp.asarray(maps)))
        reach = ok & (labels[lane, sc[:, 0], sc[:, 1]] == labels[lane, gc[:, 0], gc[:, 1]])
    elif method == "local":
        enc = _enclosed_fn(diagonal, shared, int(sweeps))(jnp.asarray(occ), jnp.asarray(sc), jnp.asarray(gc))
        reach = ok & ~np.asarray(enc)
    else:
        raise ValueError(f"method must be 'local' or 'labels', got {method!r}")
    return ok, reach


@oom_named("plan_batch", "pass a smaller chunk= (queries per compiled call) or fewer queries per call")
def plan_batch(
    occ: Shaped[ArrayLike, "H W"] | Shaped[ArrayLike, "Q H W"],
    starts: Int[ArrayLike, "Q 2"],
    goals: Int[ArrayLike, "Q 2"],
    w: Float[ArrayLike, ""] | Float[ArrayLike, "Q"] | float = 0.5,
    *,
    mode: str = "exact",
    delta: float = 1.0,
    chunk: int | None = None,
    group: bool = True,
    screen_unreachable: bool = True,
    screen_method: str = "local",
    refill: bool = False,
    devices: Sequence[jax.Device] | None = None,
    progress: bool = False,
    cost: Float[ArrayLike, "H W"] | Float[ArrayLike, "Q H W"] | None = None,
    config: SearchConfig | None = None,
    **options: object,
) -> BatchResult:
    """Plan ``Q`` queries: screen, group by difficulty, search in fixed-size chunks.

    Args:
      occ: the map, ``(H, W)`` (one map shared by all queries) or ``(Q, H, W)``, bool
        (``True`` = obstacle) or 0/1 integers.
      starts: ``(Q, 2)`` int ``(row, col)`` start cells.
      goals: ``(Q, 2)`` int ``(row, col)`` goal cells.
      w: the weight, ``()`` or ``(Q,)`` (ignored by ``"bf"``).
      mode: ``"exact"`` (weighted A*), ``"band"`` (Band A*) or ``"bf"`` (Bellman-Ford).
      delta: band width of ``"band"``.
      chunk: queries per compiled call (static; default :func:`default_chunk`).
      group: sort by difficulty before chunking.
      screen_unreachable: screen unreachable goals first.
      screen_method: ``"local"`` (capped flood, default) or ``"labels"`` (see :func:`screen`).
      refill: mode ``"exact"`` only: lane refill with ``chunk`` lanes instead of chunks
        (same per-query results, bit for bit; see the module docstring). Measured faster for
        many queries (1024 or more random 20 x 20 or 64 x 64 maps, all queries of a large
        MovingAI map) and slower for a few hundred queries or a few large maps (the
        benchmark pages of the documentation).
      devices: devices to spread the work over (default ``jax.local_devices()``): chunks go
        round-robin, one in flight per device; with ``refill`` each device gets its own
        queue. Per-query results do not depend on it. On a multi-core CPU, start Python with
        ``XLA_FLAGS=--xla_force_host_platform_device_count=N`` to get N CPU devices.
      progress: a progress bar (stderr) over the searched queries, advanced as each chunk
        (with ``refill``: each device's queue) comes back.
      cost: cost maps (:mod:`jaxplan.grid`'s cost model), ``(H, W)`` shared by all queries or
        ``(Q, H, W)``, float32 costs ``>= 0`` or ``+inf`` (an obstacle); ``None`` (default):
        binary maps. Mode ``"exact"`` without ``refill`` only; ``cost`` is then each path's
        summed move costs.
      config: the static search options (:class:`~jaxplan.search.SearchConfig`).
      **options: its fields as keywords, replacing the config's:
        ``heuristic``, ``diagonal``, ``max_steps``, the loop cap of the mode (expansions /
        steps / sweeps), ``max_path``, the path buffer, ``backend``: ``"auto"`` (default:
        the native C++ kernel for mode ``"exact"`` when it is built and the devices are
        CPUs, else JAX), ``"native"`` or ``"jax"``; reported in ``BatchResult.backend``. The
        native search runs every query in a few kernel calls
        (:func:`jaxplan.search._native.plan_queries`): no screening, grouping, chunking or
        refill (its lanes do not run in lock-step), so unreachable queries report the counts
        of their search instead of 0; status, cost and path are the same, bit for bit).

    Returns:
      A :class:`BatchResult` of NumPy arrays in the input order: ``status``, ``cost``,
      ``expanded``, ``generated`` ``(Q,)``, ``path`` ``(Q, max_path, 2)`` with ``path_len``
      ``(Q,)``, and the run's bookkeeping (screened queries, chunks, useful fraction, backend).

    Raises:
      ValueError: a bad mode, option or input, naming it; batch sizes that differ (``occ``,
        ``starts``, ``goals``, ``w``: :func:`~jaxplan.search._common.query_batch`), naming
        each with its size.
      jaxplan.memory.MemoryBudgetError: an allocation failed (the message names the size
        and ``chunk``).

    Example:
      >>> import numpy as np  # doctest: +SLOW
      >>> occ = np.zeros((6, 6), bool); occ[:, 3] = True  # a wall: right half unreachable
      >>> res = plan_batch(occ, [[0, 0], [0, 0]], [[5, 2], [0, 5]], chunk=2, backend="jax")
      >>> [int(s) for s in res.status], res.n_screened
      ([0, 1], 1)
    """
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    if refill and mode != "exact":
        raise ValueError(f"refill=True needs mode 'exact', got {mode!r}")
    config = search_config(config, **options)
    occ = np.asarray(occ, bool)
    starts, goals, w = np.asarray(starts), np.asarray(goals), np.asarray(w, np.float32)
    q = query_batch(occ, starts, goals, w, names=("occ", "starts", "goals", "w"))
    if cost is not None:
        if mode != "exact" or refill:
            raise ValueError("cost maps need mode 'exact' without refill")
        from jaxplan.search._astar import check_cost_batch

        check_cost_batch(occ, cost, q)
        cost = grid.as_costs(cost, np.shape(cost))
    starts = starts.astype(np.int32).reshape(q, 2)
    goals = goals.astype(np.int32).reshape(q, 2)
    shared = occ.ndim == 2
    h, wd = occ.shape[-2:]
    pcap = config.path_capacity((h, wd))
    config = config._replace(max_path=pcap)  # one compiled chunk whether it was given or not
    wq = np.broadcast_to(w, (q,)).copy()
    devs = list(jax.local_devices() if devices is None else devices)
    from jaxplan.search import _native as native

    platforms = sorted({d.platform for d in devs})
    platform = "cpu" if platforms == ["cpu"] else platforms[-1]
    if _backend.pick(config.backend, "A*", native.supports(mode), platform) == "native":
        kw = dict(
            heuristic=config.heuristic, diagonal=config.diagonal, max_steps=config.max_steps, max_path=pcap
        )
        if cost is not None:
            kw.update(cost=cost, cost_rule=config.cost_rule)
        fields, n_calls = native.plan_queries(
            occ, starts, goals, wq, **kw, chunk=chunk, progress=progress, device=devs[0]
        )
        n_invalid = int((fields["status"] == Status.INVALID_INPUT).sum())
        return BatchResult(
            **fields, useful_fraction=1.0, n_chunks=n_calls, n_screened=n_invalid, backend="native"
        )
    config = config._replace(backend="jax")  # the chunks below run the JAX search
    cost_maps = cost
    if cost is not None:  # screened on the obstacles of the cost maps (lethal cells added)
        occ = occ | np.isinf(cost)
        shared = occ.ndim == 2

    if screen_unreachable:
        valid, reach = screen(occ, starts, goals, config.diagonal, method=screen_method)
    else:
        valid = np.ones(q, bool)
        reach = np.ones(q, bool)
    valid = valid & weight_ok(wq)
    todo = np.flatnonzero(valid & reach)
    if group:
        d = difficulty(starts[todo], goals[todo])
        todo = todo[np.argsort(-d if refill else d, kind="stable")]

    out = SearchResult(
        found=np.zeros(q, bool),
        status=np.where(valid, Status.NO_PATH, Status.INVALID_INPUT).astype(np.int32),
        cost=np.full(q, np.inf, np.float32),
        path=np.full((q, pcap, 2), -1, np.int32),
        path_len=np.zeros(q, np.int32),
        expanded=np.zeros(q, np.int32),
        generated=np.zeros(q, np.int32),
        steps=np.zeros(q, np.int32),
    )
    chunk = default_chunk(mode, (h, wd)) if chunk is None else int(chunk)
    b = max(1, min(chunk, len(todo))) if len(todo) else 0
    useful = slots = 0
    n_chunks = 0
    from jaxplan._progress import bar as tqdm

    bar = tqdm(total=len(todo), disable=not progress, desc=f"plan_batch {mode}", unit="query")

    def store(idx, res: SearchResult, n_slots: int):
        """Write the first ``len(idx)`` rows of a chunk's (or queue's) results to ``idx``."""
        nonlocal useful, slots, n_chunks
        for mine, theirs in zip(out, res):
            mine[idx] = np.asarray(theirs)[: len(idx)]
        useful += int(out.steps[idx].sum())
        slots += n_slots
        n_chunks += 1
        bar.update(len(idx))

    if b and refill:
        # one queue per device (interleaved, so each stays hardest-first), same padded length
        parts, lanes, npad = refill_split(todo, b, len(devs))
        runs = []
        for dev, part in zip(devs, parts):  # dispatch all first: the devices run concurrently
            fn, args, _ = refill_call(occ, starts, goals, wq, part, lanes, config, npad=npad)
            runs.append((part, fn(*jax.device_put(args, dev))))
        for part, res in runs:
            store(part, search_fields(res), int(res.iterations) * lanes)
    elif b:
        fn = chunk_search(mode, shared, config) if cost_maps is None else cost_chunk_search(config)
        occ_dev = [jax.device_put(occ, d) for d in devs] if shared else None
        cost_shared = cost_maps is not None and cost_maps.ndim == 2
        cost_dev = [jax.device_put(cost_maps, d) for d in devs] if cost_shared else None
        pending = []

        def collect():
            for idx, res in pending:
                store(idx, res, int(np.asarray(res.steps).max()) * b)
            pending.clear()

        for ci, lo in enumerate(range(0, len(todo), b)):
            k = ci % len(devs)
            idx = todo[lo : lo + b]
            pad = np.concatenate([idx, np.full(b - len(idx), idx[-1])])
            o = occ_dev[k] if shared else occ[pad]
            if cost_maps is None:
                extra = np.float32(delta)
            else:
                extra = cost_dev[k] if cost_shared else cost_maps[pad]
            args = jax.device_put((o, starts[pad], goals[pad], wq[pad], extra), devs[k])
            pending.append((idx, fn(*args)))  # asynchronous: one chunk in flight per device
            if len(pending) == len(devs):
                collect()
        collect()
    bar.close()
    return BatchResult(
        *out,
        useful_fraction=(useful / slots) if slots else 1.0,
        n_chunks=n_chunks,
        n_screened=int(q - (valid & reach).sum()),
        backend="jax",
    )


__all__ = [
    "MODES",
    "BatchResult",
    "chunk_search",
    "cost_chunk_search",
    "default_chunk",
    "difficulty",
    "enclosed",
    "plan_batch",
    "refill_call",
    "refill_split",
    "screen",
]
