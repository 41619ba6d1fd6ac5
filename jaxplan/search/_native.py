"""Exact weighted A* on CPU through the native kernel, inside ``jit`` and ``vmap`` (jax.ffi).

The kernel (``jaxplan/native/astar.cc``, loaded by :mod:`jaxplan.native`) runs the same
search as :func:`jaxplan.search.search_core`, bit for bit: float32 priorities
``fl(fl(w * g) + fl((1 - w) * h))``, the ``(priority, h, flat index)`` tie-break, no
reopening, the three diagonal rules, the four heuristics, the same status codes, and the
same result fields (``found, status, cost, path, path_len, expanded, generated, steps`` and
the ``closed`` / ``opened`` masks). Where the JAX search replaces the heap by a dense
priority array and per-row minima (about 0.4 us of gathers and scatters per expansion), the
kernel pops a 4-ary heap (55-85 ns per expansion on one thread, docs/benchmarks/2026-12-17-astar-scratch.md).

JAX adaptation. :func:`native_search_core` is one :func:`jax.ffi.ffi_call` with
``vmap_method="expand_dims"``: under ``vmap`` (nested too) every argument gets a leading
axis, of size 1 where it is not mapped, and the kernel broadcasts those axes itself, so a
weight sweep on one shared map passes the map once instead of once per lane. The batch is
one custom call; the kernel spreads its lanes over the CPU cores (``std::thread``, one
scratch buffer per thread), so there is no Python per query and no lock-step: a lane that
finishes early frees its core for the next lane, and nothing is masked or padded.

Backends: :func:`jaxplan.backend.resolve` decides for this kernel and the rollout kernel
alike (``"auto"``, the default everywhere, is the kernel on a CPU with the library
installed, else the JAX search; ``"native"`` insists; ``"jax"`` is the portable search).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from jaxplan import backend as _backend
from jaxplan import grid
from jaxplan import native as _native
from jaxplan.search._common import BACKENDS, AStarResult, default_max_path, query_batch


@functools.cache
def _call(batch: tuple[int, ...], shape: tuple[int, int], max_path: int, masks: bool):
    """The ``ffi_call`` for a batch shape (``()`` for one map); results in AStarResult order
    (``found`` .. ``closed``, ``opened``), the masks ``(0, 0)`` per lane without ``masks``."""
    b = tuple(batch)
    s = jax.ShapeDtypeStruct
    out = (
        s(b, jnp.bool_),  # found
        s(b, jnp.int32),  # status
        s(b, jnp.float32),  # cost
        s(b + (max_path, 2), jnp.int32),  # path
        s(b, jnp.int32),  # path_len
        s(b, jnp.int32),  # expanded
        s(b, jnp.int32),  # generated
        s(b, jnp.int32),  # steps
        s(b + (shape if masks else (0, 0)), jnp.bool_),  # closed
        s(b + (shape if masks else (0, 0)), jnp.bool_),  # opened
    )
    return jax.ffi.ffi_call(_native.target("astar"), out, vmap_method="expand_dims")


def _binary(lead: tuple[int, ...]):
    """The kernel's cost inputs on a binary map: empty (not read with ``cost_rule="none"``)."""
    return jnp.zeros(lead + (0, 0), jnp.float32), jnp.zeros(lead, jnp.float32)


def _statics(
    shape,
    heuristic="euclidean",
    diagonal="no_corner_cutting",
    max_expansions=None,
    max_path=None,
    cost_rule=None,
):
    """The kernel's static attributes from the search options (the keywords of
    :func:`native_search_batched` but ``masks``), checked; returns ``(path rows, attrs)``;
    ``cost_rule`` only on cost maps (``None``: a binary map)."""
    grid.check_choice(heuristic, grid.HEURISTICS, "heuristic")
    grid.check_choice(diagonal, grid.DIAGONAL_RULES, "diagonal")
    if cost_rule is not None:
        grid.check_choice(cost_rule, grid.COST_RULES, "cost_rule")
    pcap = default_max_path(shape) if max_path is None else int(max_path)
    if pcap < 1:
        raise ValueError(f"max_path must be >= 1, got {max_path!r}")
    cap = -1 if max_expansions is None else max(0, int(max_expansions))
    return pcap, dict(
        heuristic=heuristic,
        diagonal=diagonal,
        cost_rule="none" if cost_rule is None else cost_rule,
        max_steps=np.int64(cap),
        max_path=np.int64(pcap),
    )


def _cost_inputs(occ, cost):
    """``(occ, cost, h_scale)`` of the cost-map kernel from :func:`jaxplan.grid.cost_inputs`
    (the reading the JAX search makes): the lethal cells added to the occupancy, the costs,
    and each map's heuristic factor, ``-1`` where the map is invalid (the kernel's
    ``INVALID_INPUT``); the kernel costs each move with the float32 operations of
    :func:`jaxplan.grid.edge_costs`."""
    c = grid.cost_inputs(occ, jnp.asarray(cost, jnp.float32))  # leading axes broadcast (one map shared)
    return c.obstacles, c.cost, jnp.where(c.valid, c.scale, jnp.float32(-1.0))


def _check_shapes(occ, start, goal, w, lead: int):
    """Shapes the kernel accepts (``lead`` batch axes), as a ``ValueError`` before the call."""
    if occ.ndim != lead + 2 or 0 in occ.shape[lead:]:
        raise ValueError(f"occ must be {'(B, ' if lead else '('}H, W) with H, W >= 1, got shape {occ.shape}")
    for name, a in (("start", start), ("goal", goal)):
        if a.shape[-1:] != (2,) or a.ndim != lead + 1:
            raise ValueError(f"{name} must be a (row, col) pair per map, got shape {a.shape}")
    if w.ndim != lead:
        raise ValueError(f"w must be {'one weight per map' if lead else 'a scalar'}, got shape {w.shape}")
    if occ.shape[-2] * occ.shape[-1] >= 2**31 - 1:
        raise ValueError(f"maps of more than 2**31 - 2 cells are not supported, got {occ.shape[-2:]}")


def _result(outputs) -> AStarResult:
    """The kernel's outputs as an :class:`AStarResult`."""
    return AStarResult(*outputs)


def native_search_core(occ, start, goal, w, *, cost=None, cost_rule="mean", **options) -> AStarResult:
    """:func:`jaxplan.search.search_core` on the native kernel (one map; ``vmap`` it).

    Same arguments, same :class:`~jaxplan.search.AStarResult`, bit for bit; ``cost`` an
    ``(H, W)`` cost map or ``None``; ``options`` are the static keywords of
    :func:`native_search_batched` but ``masks`` (``heuristic``, ``diagonal``,
    ``max_expansions``, ``max_path``). Invalid cells, weights and costs give
    ``INVALID_INPUT`` per lane; wrong shapes a ``ValueError``.
    """
    _native.ensure_loaded()
    occ = jnp.asarray(occ, bool)
    start = jnp.asarray(start, jnp.int32)
    goal = jnp.asarray(goal, jnp.int32)
    w = jnp.asarray(w, jnp.float32)
    _check_shapes(occ, start, goal, w, 0)
    shape = tuple(occ.shape)
    if cost is None:
        pcap, attrs = _statics(shape, **options)
        return _result(_call((), shape, pcap, True)(occ, start, goal, w, *_binary(()), **attrs))
    if np.shape(cost) != shape:
        raise ValueError(f"cost must have the map's shape {shape}, got {np.shape(cost)}")
    pcap, attrs = _statics(shape, cost_rule=cost_rule, **options)
    occ, cost, scale = _cost_inputs(occ, cost)
    return _result(_call((), shape, pcap, True)(occ, start, goal, w, cost, scale, **attrs))


def native_search_batched(
    occ,
    start,
    goal,
    w,
    *,
    heuristic: str = "euclidean",
    diagonal: str = "no_corner_cutting",
    max_expansions: int | None = None,
    max_path: int | None = None,
    masks: bool = True,
    cost=None,
    cost_rule: str = "mean",
) -> AStarResult:
    """:func:`native_search_core` on an explicit leading batch axis ``B``; ``occ`` is ``(B, H, W)``
    or one shared ``(H, W)`` map (passed once, not copied per lane), ``w`` a scalar or
    ``(B,)``, ``cost`` ``None``, one ``(H, W)`` cost map or ``(B, H, W)``. ``masks=False``
    skips the ``(B, H, W)`` closed / opened masks (returned as ``(B, 0, 0)``: no per-lane
    map-sized output)."""
    _native.ensure_loaded()
    occ = jnp.asarray(occ, bool)
    b = query_batch(occ, start, goal, w)
    start = jnp.asarray(start, jnp.int32).reshape(b, 2)
    goal = jnp.asarray(goal, jnp.int32).reshape(b, 2)
    w = jnp.broadcast_to(jnp.asarray(w, jnp.float32), (b,))
    if occ.ndim == 2:
        occ = occ[None]  # broadcast by the kernel
    _check_shapes(occ, start, goal, w, 1)
    shape = tuple(occ.shape[-2:])
    if cost is None:
        pcap, attrs = _statics(shape, heuristic, diagonal, max_expansions, max_path)
        return _result(_call((b,), shape, pcap, masks)(occ, start, goal, w, *_binary((1,)), **attrs))
    cost = jnp.asarray(cost, jnp.float32)
    if cost.ndim == 2:
        cost = cost[None]
    if cost.ndim != 3 or cost.shape[1:] != shape or cost.shape[0] not in (1, b):
        raise ValueError(
            f"cost must be (H, W) or (B, H, W) with (H, W) = {shape} and B = {b}, got {cost.shape}"
        )
    pcap, attrs = _statics(shape, heuristic, diagonal, max_expansions, max_path, cost_rule)
    occ, cost, scale = _cost_inputs(occ, cost)
    return _result(_call((b,), shape, pcap, masks)(occ, start, goal, w, cost, scale, **attrs))


def supports(mode: str) -> _backend.Support:
    """Whether the kernel runs :func:`jaxplan.search.plan_batch`'s ``mode``: ``"exact"`` only."""
    return (
        _backend.SUPPORTED
        if mode == "exact"
        else _backend.Support(False, f"mode {mode!r} (it runs mode 'exact')")
    )


#: Bytes of per-query buffers (path output, per-query maps) one native call of plan_batch holds.
PLAN_CALL_BYTES = 1 << 26


def queries_per_call(q: int, shape, max_path: int, shared: bool, cost_per_query: bool = False) -> int:
    """Queries per kernel call of :func:`plan_queries`: :data:`PLAN_CALL_BYTES` of per-query
    buffers (the path output, the map when each query has its own, and with
    ``cost_per_query`` its float32 cost map and its map of obstacles), at most ``q``."""
    cells = int(shape[0]) * int(shape[1])
    per_query = 8 * int(max_path) + (0 if shared else cells) + (5 * cells if cost_per_query else 0)
    return max(1, min(int(q), PLAN_CALL_BYTES // per_query))


@functools.cache
def plan_fn(heuristic, diagonal, max_steps, max_path, cost_rule=None):
    """The jitted batched call :func:`plan_queries` makes (cached per static options):
    ``fn(occ, starts, goals, w)`` (with a ``cost_rule``: ``fn(occ, starts, goals, w, cost)``)
    returns the result fields as a tuple."""

    def run(o, s, g, w, c=None):
        r = native_search_batched(
            o,
            s,
            g,
            w,
            heuristic=heuristic,
            diagonal=diagonal,
            max_expansions=max_steps,
            max_path=max_path,
            masks=False,
            cost=c,
            cost_rule=cost_rule or "mean",
        )
        return r.found, r.status, r.cost, r.path, r.path_len, r.expanded, r.generated, r.steps

    return jax.jit(run)


def plan_queries(
    occ,
    starts,
    goals,
    w,
    *,
    heuristic,
    diagonal,
    max_steps,
    max_path,
    chunk=None,
    progress=False,
    device=None,
    cost=None,
    cost_rule="mean",
):
    """All queries of :func:`~jaxplan.search.plan_batch` on the kernel, in input order.

    ``occ`` is a NumPy ``(H, W)`` (shared: passed once per call) or ``(Q, H, W)``; ``w`` is
    ``(Q,)``. No screening and no grouping: the kernel's lanes are independent (no lock-step,
    so no stragglers to avoid), every query is searched, and an unreachable goal reports the
    counts of the search that proved it (the JAX driver reports 0 for a screened query);
    invalid queries get ``INVALID_INPUT`` from the kernel. Queries go in calls of ``chunk``
    (default: :data:`PLAN_CALL_BYTES` of per-query buffers), the last one padded so that one
    compilation serves all; ``cost`` (NumPy ``(H, W)`` or ``(Q, H, W)``, or ``None``) goes
    likewise. Returns ``(fields, n_calls)``, ``fields`` a dict of NumPy arrays.
    """
    from jaxplan._progress import bar as tqdm

    occ = np.asarray(occ, bool)
    q = len(starts)
    shared = occ.ndim == 2
    h, wd = occ.shape[-2:]
    b = max(1, min(int(chunk), q)) if chunk is not None else queries_per_call(q, (h, wd), max_path, shared)
    fn = plan_fn(heuristic, diagonal, max_steps, max_path, None if cost is None else cost_rule)
    cost_shared = cost is not None and np.ndim(cost) == 2
    if cost is not None and not cost_shared and chunk is None:
        b = queries_per_call(q, (h, wd), max_path, shared, cost_per_query=True)
    names = ("found", "status", "cost", "path", "path_len", "expanded", "generated", "steps")
    out = {}
    n_calls = 0
    o_dev = jax.device_put(occ, device) if shared else None
    c_dev = jax.device_put(np.asarray(cost, np.float32), device) if cost_shared else None
    bar = tqdm(total=q, disable=not progress, desc="plan_batch exact (native)", unit="query")

    def part(a, lo, hi):
        """Queries lo..hi of ``a`` (a view), a last short call padded with its last query."""
        a = a[lo:hi]
        return a if len(a) == b else np.concatenate([a, np.repeat(a[-1:], b - len(a), axis=0)])

    for lo in range(0, q, b):
        hi = min(q, lo + b)
        o = o_dev if shared else part(occ, lo, hi)
        args = [o, *(part(a, lo, hi) for a in (starts, goals, w))]
        if cost is not None:
            args.append(c_dev if cost_shared else part(cost, lo, hi))
        args = jax.device_put(tuple(args), device)
        for name, val in zip(names, fn(*args)):
            val = np.asarray(val)
            if name not in out:
                out[name] = np.empty((q,) + val.shape[1:], val.dtype)
            out[name][lo:hi] = val[: hi - lo]  # one copy into writable arrays
        n_calls += 1
        bar.update(hi - lo)
    bar.close()
    if q == 0:
        out = dict(
            found=np.zeros(0, bool),
            status=np.zeros(0, np.int32),
            cost=np.zeros(0, np.float32),
            path=np.zeros((0, max_path, 2), np.int32),
            path_len=np.zeros(0, np.int32),
            expanded=np.zeros(0, np.int32),
            generated=np.zeros(0, np.int32),
            steps=np.zeros(0, np.int32),
        )
    return out, n_calls


__all__ = [
    "BACKENDS",
    "supports",
    "plan_fn",
    "plan_queries",
    "native_search_batched",
    "native_search_core",
]
