"""Benchmark: jaxplan's exact and wavefront searches against C++ / Python grid planners.

``jaxplan bench [--quick] [--out results.json]`` (or ``python -m jaxplan_experiments.bench`` from the checkout) runs, on
the same seeded maps (random maps at 25 % density, one map per query, and the MovingAI
sample maps, one map per file with all its queries):

* jaxplan ``native``: the same exact A* on the C++ kernel (:mod:`jaxplan.search`,
  ``plan_batch(..., backend="native")``: every query in one or a few kernel calls, lanes on
  all cores); the JAX modes below run with ``backend="jax"``;
* jaxplan ``exact`` (:func:`jaxplan.search.search_batched`, octile heuristic, w=0.5),
  ``band`` (Band A*, ``delta = --delta``) and ``bf`` (goal-bounded Bellman-Ford), each
  through :func:`jaxplan.search.plan_batch` (screening, difficulty grouping,
  fixed-size chunks), at several batch sizes, and ``refill``: exact A* with lane refill
  (``plan_batch(..., refill=True)``, :mod:`jaxplan.search`, 256 or ``--chunk`` lanes;
  its compile time is that of the whole padded queue, whose length is part of the shape);
  ``--modes`` picks a subset;
* the peers of the ``bench`` extra, each per query in a Python loop: pyastar2d (C++),
  pathfinding (``DiagonalMovement.only_when_no_obstacle``), networkx ``astar_path`` on a
  grid graph with no-corner-cutting diagonal edges, python-motion-planning ``AStar``,
  scikit-image ``MCP_Geometric``. A peer that is not installed is reported as missing.

Timing rules (house style): compile time is measured apart (``jit(...).lower(...).compile()``
of the chunk function), every timed call ends in ``block_until_ready`` (the driver returns
NumPy arrays), run times are medians over ``--repeats`` (>= 5) runs after one warm-up, and
ratios are taken within one invocation. A peer's time per query includes building its own
map structure from the occupancy array (each random query has its own map); on the shared
MovingAI maps the structure is built once, outside the timed loop. Peak memory per map is
XLA's buffer assignment of the compiled chunk (arguments + outputs + temporaries, from
``memory_analysis()``) divided by the chunk size; for Python peers it is the ``tracemalloc``
peak of one query.

Validation: jaxplan costs are compared with the Bellman-Ford optimum (and with the printed
MovingAI optimal lengths); every peer path is checked against the optimum for the peer's
*own* movement rule (scipy Dijkstra on that move graph): pyastar2d cuts corners and charges
1 per diagonal move, scikit-image cuts corners and charges sqrt(2), the others forbid corner
cutting and charge sqrt(2).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time
import tracemalloc
from importlib import metadata

import numpy as np

from jaxplan_experiments.common import median_time

MOVINGAI = ("arena", "den312d", "random512-10-0")
PEERS = ("pyastar2d", "pathfinding", "networkx", "python-motion-planning", "scikit-image")
#: movement rule of each peer: (diagonal rule, diagonal move cost)
PEER_RULE = {
    "pyastar2d": ("allow", 1.0),
    "pathfinding": ("no_corner_cutting", math.sqrt(2)),
    "networkx": ("no_corner_cutting", math.sqrt(2)),
    "python-motion-planning": ("no_corner_cutting", math.sqrt(2)),
    "scikit-image": ("allow", math.sqrt(2)),
}
_SQRT2 = math.sqrt(2.0)
MOVES = [(-1, 0), (0, 1), (1, 0), (0, -1), (-1, 1), (1, 1), (1, -1), (-1, -1)]


# --------------------------------------------------------------------------------------
# Reference optimum for a movement rule (scipy Dijkstra), path costs
# --------------------------------------------------------------------------------------


def move_graph(occ: np.ndarray, rule: str, diag_cost: float):
    import scipy.sparse

    occ = np.asarray(occ, bool)
    h, w = occ.shape
    free = np.pad(~occ, 1, constant_values=False)

    def view(dr, dc):
        return free[1 + dr : 1 + dr + h, 1 + dc : 1 + dc + w]

    rows, cols, vals = [], [], []
    for dr, dc in MOVES:
        ok = view(0, 0) & view(dr, dc)
        if dr and dc and rule == "no_corner_cutting":
            ok &= view(dr, 0) & view(0, dc)
        r, c = np.nonzero(ok)
        rows.append(r * w + c)
        cols.append((r + dr) * w + (c + dc))
        vals.append(np.full(r.size, diag_cost if dr and dc else 1.0))
    n = h * w
    return scipy.sparse.csr_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n)
    )


def optimum(occ, start, goal, rule="no_corner_cutting", diag_cost=_SQRT2, graph=None) -> float:
    import scipy.sparse.csgraph

    h, w = np.shape(occ)
    graph = move_graph(occ, rule, diag_cost) if graph is None else graph
    d = scipy.sparse.csgraph.dijkstra(graph, indices=int(start[0]) * w + int(start[1]))
    return float(d[int(goal[0]) * w + int(goal[1])])


def path_cost(path, occ, rule: str, diag_cost: float) -> float:
    """Cost of a ``(n, 2)`` ``(row, col)`` path under a rule; inf if a move is illegal."""
    p = np.asarray(path, np.int64).reshape(-1, 2)
    if len(p) == 0:
        return math.inf
    occ = np.asarray(occ, bool)
    h, w = occ.shape

    def free(r, c):
        return 0 <= r < h and 0 <= c < w and not occ[r, c]

    if not free(*p[0]):
        return math.inf
    total = 0.0
    for (r0, c0), (r1, c1) in zip(p[:-1].tolist(), p[1:].tolist()):
        dr, dc = r1 - r0, c1 - c0
        if max(abs(dr), abs(dc)) != 1 or not free(r1, c1):
            return math.inf
        if dr and dc:
            if rule == "no_corner_cutting" and not (free(r0 + dr, c0) and free(r0, c0 + dc)):
                return math.inf
            total += diag_cost
        else:
            total += 1.0
    return total


# --------------------------------------------------------------------------------------
# Peers: each returns (prepare(occ) -> ctx, query(ctx, start, goal) -> path (n, 2) or None)
# --------------------------------------------------------------------------------------


def _peer_pyastar2d():
    import pyastar2d

    def prep(occ):
        return np.where(occ, np.inf, 1.0).astype(np.float32)

    def query(wts, s, g):
        p = pyastar2d.astar_path(wts, (int(s[0]), int(s[1])), (int(g[0]), int(g[1])), allow_diagonal=True)
        return None if p is None else np.asarray(p)

    return prep, query


def _peer_pathfinding():
    from pathfinding.core.diagonal_movement import DiagonalMovement
    from pathfinding.core.grid import Grid
    from pathfinding.finder.a_star import AStarFinder

    finder = AStarFinder(diagonal_movement=DiagonalMovement.only_when_no_obstacle)

    def prep(occ):
        return Grid(matrix=(~np.asarray(occ, bool)).astype(np.int64).tolist())

    def query(gr, s, g):
        gr.cleanup()
        path, _ = finder.find_path(gr.node(int(s[1]), int(s[0])), gr.node(int(g[1]), int(g[0])), gr)
        return np.array([(n.y, n.x) for n in path]) if path else None

    return prep, query


def _peer_networkx():
    import networkx as nx

    def prep(occ):
        occ = np.asarray(occ, bool)
        h, w = occ.shape
        free = ~occ
        pad = np.pad(free, 1, constant_values=False)

        def view(dr, dc):
            return pad[1 + dr : 1 + dr + h, 1 + dc : 1 + dc + w]

        G = nx.Graph()
        G.add_nodes_from((int(r), int(c)) for r, c in zip(*np.nonzero(free)))
        for dr, dc in [(0, 1), (1, 0), (1, 1), (1, -1)]:
            ok = free & view(dr, dc)
            if dr and dc:  # no corner cutting: both orthogonal cells free
                ok &= view(dr, 0) & view(0, dc)
            cost = math.sqrt(2) if dr and dc else 1.0
            G.add_edges_from(
                ((int(r), int(c)), (int(r + dr), int(c + dc)), {"weight": cost})
                for r, c in zip(*np.nonzero(ok))
            )
        return G

    def octile(a, b):
        dr, dc = abs(a[0] - b[0]), abs(a[1] - b[1])
        return max(dr, dc) + (math.sqrt(2) - 1) * min(dr, dc)

    def query(G, s, g):
        try:
            p = nx.astar_path(
                G, (int(s[0]), int(s[1])), (int(g[0]), int(g[1])), heuristic=octile, weight="weight"
            )
        except nx.NetworkXNoPath:
            return None
        return np.array(p)

    return prep, query


def _peer_pmp():
    from python_motion_planning.common import Grid
    from python_motion_planning.path_planner.graph_search.a_star import AStar

    def prep(occ):
        return np.asarray(occ, bool)

    def query(occ, s, g):
        h, w = occ.shape
        m = Grid(bounds=[[0, h], [0, w]], resolution=1.0, type_map=occ.astype(np.int8))
        path, info = AStar(map_=m, start=(int(s[0]), int(s[1])), goal=(int(g[0]), int(g[1]))).plan()
        if not info["success"]:
            return None
        return (
            np.array([m.world_to_map(p) for p in path])
            if path and isinstance(path[0][0], float)
            else np.array(path)
        )

    return prep, query


def _peer_skimage():
    from skimage.graph import MCP_Geometric

    def prep(occ):
        return np.where(occ, np.inf, 1.0)

    def query(costs, s, g):
        m = MCP_Geometric(costs, fully_connected=True)
        s, g = (int(s[0]), int(s[1])), (int(g[0]), int(g[1]))
        cum, _ = m.find_costs([s], [g])
        if not np.isfinite(cum[g]):
            return None
        return np.array(m.traceback(g))

    return prep, query


PEER_FACTORY = {
    "pyastar2d": _peer_pyastar2d,
    "pathfinding": _peer_pathfinding,
    "networkx": _peer_networkx,
    "python-motion-planning": _peer_pmp,
    "scikit-image": _peer_skimage,
}


def _version(dist: str) -> str:
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return "missing"


# --------------------------------------------------------------------------------------
# Problems
# --------------------------------------------------------------------------------------


def random_set(size: int, n: int, seed: int, density: float = 0.25):
    """``n`` seeded random problems ``(occ (n, s, s), start (n, 2), goal (n, 2))`` as NumPy."""
    import jax

    from jaxplan.maps import random_problems

    occ, s, g = random_problems(jax.random.key(seed * 100003 + size), n, (size, size), density)
    return np.asarray(occ), np.asarray(s), np.asarray(g)


def movingai_set(name: str):
    from jaxplan import maps

    occ = maps.read_map(maps.find(f"{name}.map"))
    sc = maps.read_scen(maps.find(f"{name}.map.scen"))
    return occ, sc


# --------------------------------------------------------------------------------------
# Timed runs
# --------------------------------------------------------------------------------------


def run_jaxplan(occ, starts, goals, mode, *, chunk, repeats, delta, heuristic="octile", light_warmup=False):
    """Time :func:`plan_batch` on one problem set; compile measured apart."""
    import jax
    import jax.numpy as jnp

    from jaxplan.search import _batched as batched
    from jaxplan.search import default_max_path, search_config

    occ = np.asarray(occ, bool)
    q = len(starts)
    shared = occ.ndim == 2
    b = min(chunk, q)
    pcap = default_max_path(occ.shape[-2:])
    config = search_config(heuristic=heuristic, max_path=pcap)
    refill = mode == "refill"  # exact A* with lane refill (plan_batch(..., refill=True))
    native = mode == "native"  # exact A* on the native kernel (plan_batch(..., backend="native"))
    pmode = "exact" if (refill or native) else mode
    backend = "native" if native else "jax"
    if native:  # compile the call shape plan_batch will use
        from jaxplan.search import _native as search_native

        b = search_native.queries_per_call(q, occ.shape[-2:], pcap, shared)
        fn = search_native.plan_fn(heuristic, "no_corner_cutting", None, pcap)
        args = (
            jnp.asarray(occ if shared else occ[:b]),
            jnp.asarray(starts[:b]),
            jnp.asarray(goals[:b]),
            jnp.full((b,), 0.5, jnp.float32),
        )
    elif refill:  # compile the exact queue shape plan_batch will use (screening decides it)
        valid, reach = batched.screen(occ, starts, goals)
        todo = np.flatnonzero(valid & reach)
        parts, b, npad = batched.refill_split(todo, max(1, min(b, len(todo))), jax.local_device_count())
        fn, args, _ = batched.refill_call(
            occ,
            starts,
            goals,
            np.full(q, 0.5, np.float32),
            parts[0],
            b,
            config,
            npad=npad,
        )
    else:
        fn = batched.chunk_search(mode, shared, config)
        o = jnp.asarray(occ if shared else occ[:b])
        args = (
            o,
            jnp.asarray(starts[:b]),
            jnp.asarray(goals[:b]),
            jnp.full((b,), 0.5, jnp.float32),
            jnp.float32(delta),
        )
    t0 = time.perf_counter()
    compiled = fn.lower(*args).compile()
    t_compile = time.perf_counter() - t0
    mem = None
    try:
        ma = compiled.memory_analysis()
        mem = (
            ma.argument_size_in_bytes
            + ma.output_size_in_bytes
            + ma.temp_size_in_bytes
            - ma.alias_size_in_bytes
        ) / b
    except Exception:  # pragma: no cover - backend without memory analysis
        pass

    _last = {}

    def call():
        _last["res"] = batched.plan_batch(
            occ,
            starts,
            goals,
            w=0.5,
            mode=pmode,
            delta=delta,
            heuristic=heuristic,
            chunk=b,
            refill=refill,
            backend=backend,
        )
        return _last["res"]

    def warm():  # the same chunk shape, so the same compiled function
        return batched.plan_batch(
            occ,
            starts[:b],
            goals[:b],
            w=0.5,
            mode=pmode,
            delta=delta,
            heuristic=heuristic,
            chunk=b,
            backend=backend,
        )

    # refill: the queue length is part of the compiled shape, so the warm-up is a full call
    med, ts = median_time(
        call, repeats, warm if light_warmup and not refill else None, name=f"jaxplan {mode}"
    )
    res = _last["res"]
    return {
        "mode": mode,
        **({"delta": float(delta)} if mode == "band" else {}),
        "batch": q,
        "chunk": b,
        "compile_s": t_compile,
        "run_s": med,
        "runs_s": ts,
        "per_map_ms": med / q * 1e3,
        "mem_per_map_bytes": mem,
        "useful_fraction": res.useful_fraction,
        "steps_mean": float(res.steps.mean()),
        "steps_max": int(res.steps.max()),
        "expanded_mean": float(res.expanded.mean()),
        "n_screened": res.n_screened,
        "result": res,
    }


def run_peer(name, occ, starts, goals, *, repeats, shared_prep=False):
    """Per-query Python loop over a peer; returns timing and the paths of the last run."""
    prep, query = PEER_FACTORY[name]()
    occ = np.asarray(occ, bool)
    q = len(starts)
    shared = occ.ndim == 2
    ctx_shared = prep(occ) if shared else None

    def call():
        out = []
        for i in range(q):
            ctx = ctx_shared if shared else prep(occ[i])
            out.append(query(ctx, starts[i], goals[i]))
        return out

    med, ts = median_time(call, repeats)
    paths = call()
    tracemalloc.start()
    ctx = ctx_shared if shared else prep(occ[0])
    query(ctx, starts[0], goals[0])
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return {
        "peer": name,
        "batch": q,
        "run_s": med,
        "runs_s": ts,
        "per_map_ms": med / q * 1e3,
        "mem_per_map_bytes": peak,
        "paths": paths,
    }


def validate_peer(name, occ, starts, goals, paths) -> tuple[int, int]:
    """``(n_ok, n)``: paths whose own-rule cost equals the own-rule optimum (and misses
    where no path exists)."""
    rule, dc = PEER_RULE[name]
    occ = np.asarray(occ, bool)
    shared = occ.ndim == 2
    graph = move_graph(occ, rule, dc) if shared else None
    ok = 0
    for i, p in enumerate(paths):
        o = occ if shared else occ[i]
        opt = optimum(o, starts[i], goals[i], rule, dc, graph=graph if shared else None)
        if p is None or len(p) == 0:
            ok += int(not np.isfinite(opt))
            continue
        p = np.asarray(p)
        ends = tuple(p[0]) == tuple(starts[i]) and tuple(p[-1]) == tuple(goals[i])
        c = path_cost(p, o, rule, dc)
        ok += int(ends and np.isfinite(opt) and abs(c - opt) <= 1e-6 * max(1.0, opt))
    return ok, len(paths)


def validate_jaxplan(res, ref_cost, tol=1e-4) -> tuple[int, int]:
    """``(n_ok, n)``: costs equal to the reference optimum (inf where unreachable)."""
    c = np.asarray(res.cost, np.float64)
    ref = np.asarray(ref_cost, np.float64)
    both_inf = ~np.isfinite(c) & ~np.isfinite(ref)
    with np.errstate(invalid="ignore"):  # inf - inf where both are unreachable
        close = np.isfinite(c) & np.isfinite(ref) & (np.abs(c - ref) <= tol * np.maximum(1.0, ref))
    return int((both_inf | close).sum()), len(c)


# --------------------------------------------------------------------------------------
# Main
# --------------------------------------------------------------------------------------


def _fmt_bytes(b):
    if b is None:
        return "n/a"
    for unit in ("B", "KiB", "MiB", "GiB"):
        if b < 1024:
            return f"{b:.0f} {unit}"
        b /= 1024
    return f"{b:.1f} TiB"


def finish(res: dict, out: str | None) -> None:
    """Record the load at the end of a benchmark, print it, and write ``res`` to ``out`` (JSON)."""
    res["load_end"] = os.getloadavg()
    print(f"# load at the end {res['load_end']}")
    if out:
        os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
        with open(out, "w") as f:
            json.dump(res, f, indent=1)


def environment() -> dict:
    import jax

    try:
        cpu = next(
            (
                line.split(":", 1)[1].strip()
                for line in open("/proc/cpuinfo")
                if line.startswith("model name")
            ),
            platform.processor(),
        )
    except OSError:
        cpu = platform.processor()
    return {
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "cpu": cpu,
        "cores": os.cpu_count(),
        "jax": jax.__version__,
        "jaxlib": _version("jaxlib"),
        "devices": [str(d) for d in jax.devices()],
        "backend": jax.default_backend(),
        "load_avg": os.getloadavg(),
        "versions": {p: _version(p) for p in PEERS},
    }


def build_parser():
    p = argparse.ArgumentParser(prog="jaxplan bench", description=__doc__.split("\n")[0])
    p.add_argument("--quick", action="store_true", help="small sizes and batches (a few minutes)")
    p.add_argument("--out", default=None, help="write all numbers as JSON here")
    p.add_argument("--sizes", type=int, nargs="*", default=None)
    p.add_argument("--batches", type=int, nargs="*", default=None)
    p.add_argument(
        "--modes",
        nargs="*",
        default=["native", "exact", "refill", "band", "bf"],
        help="native (exact A* on the C++ kernel, backend='native'), exact, band, bf, refill (exact + lane refill)",
    )
    p.add_argument("--peers", nargs="*", default=list(PEERS))
    p.add_argument("--movingai", nargs="*", default=None, help="MovingAI maps (default: all three)")
    p.add_argument("--delta", type=float, default=2.0, help="band width of Band A* (default 2.0)")
    p.add_argument("--render", metavar="JSON", help="print the markdown tables of a saved --out run and exit")
    p.add_argument(
        "--plot", metavar="PNG", help="with --render (or after a run with --out): bar chart of the run"
    )
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--chunk",
        type=int,
        default=None,
        help="queries per compiled call (difficulty groups; refill: lanes); default plan_batch's "
        "default_chunk: 256 for exact / refill, 4 MiB of field per chunk for bf / band",
    )
    return p


_LABEL = {
    "native": "jaxplan exact, native kernel",
    "exact": "jaxplan exact",
    "refill": "jaxplan exact + lane refill",
    "bf": "jaxplan Bellman-Ford",
    "band": "jaxplan band",
    "pyastar2d": "pyastar2d (cuts corners, diag cost 1)",
    "scikit-image": "scikit-image MCP_Geometric (cuts corners)",
}


def label(record) -> str:
    """A record's name in tables and legends (Band A* with its band width)."""
    who = record.get("mode") or record.get("peer")
    text = _LABEL.get(who, who)
    return f"{text} (delta={record['delta']:g})" if "delta" in record else text


def render_markdown(records) -> str:
    """Markdown tables (one per problem set) of a run's records (``--out`` JSON)."""
    lines = []
    head = (
        "| planner | batch | chunk | per map (ms) | total (s) | compile (s) | useful slots "
        "| steps mean / max | mem per map | valid |"
    )
    for name in dict.fromkeys(r["set"] for r in records):
        lines += [f"### {name}", "", head, "|---|---:|---:|---:|---:|---:|---:|---:|---:|---|"]
        for r in (r for r in records if r["set"] == name):
            jx = "mode" in r
            valid = r.get("valid", "")
            got, of = (r.get("sampled") or "0/0").split("/")
            if got != of:
                valid += f" ({r['sampled']} sampled)"
            lines.append(
                "| "
                + " | ".join(
                    [
                        label(r),
                        str(r["batch"]),
                        str(r.get("chunk", "-")) if jx else "-",
                        f"{r['per_map_ms']:.4f}",
                        f"{r['run_s']:.3f}",
                        f"{r['compile_s']:.2f}" if jx else "-",
                        f"{r['useful_fraction']:.2f}" if jx else "-",
                        f"{r['steps_mean']:.0f} / {r['steps_max']}" if jx else "-",
                        _fmt_bytes(r.get("mem_per_map_bytes")),
                        valid,
                    ]
                )
                + " |"
            )
        lines.append("")
    return "\n".join(lines)


def plot_records(records, path: str) -> str:
    """Per-map time of every planner on every problem set, at each set's largest batch
    (log scale, one group of bars per set); jaxplan modes in blue shades, peers in grey /
    orange. Writes ``path`` (PNG) and returns it. Draws on a bare ``Figure`` (no pyplot), so
    the caller's backend (a notebook's inline one) is neither used nor changed."""
    from matplotlib.figure import Figure

    sets = list(dict.fromkeys(r["set"] for r in records))
    who = list(dict.fromkeys(r.get("mode") or r.get("peer") for r in records))
    colors = {
        "native": "#1e3a8a",
        "exact": "#1d4ed8",
        "refill": "#60a5fa",
        "bf": "#0f766e",
        "band": "#5eead4",
        "pyastar2d": "#f97316",
        "pathfinding": "#6b7280",
        "networkx": "#9ca3af",
        "python-motion-planning": "#d1d5db",
        "scikit-image": "#fdba74",
    }
    best = {}
    for r in records:
        k = (r["set"], r.get("mode") or r.get("peer"))
        if k not in best or r["batch"] > best[k]["batch"]:
            best[k] = r
    order = ["native", "exact", "refill", "bf", "band"]
    who = [w for w in order if w in who] + [w for w in who if w not in order]
    fig = Figure(figsize=(max(8.0, 1.5 * len(sets) + 3.0), 4.2))
    ax = fig.subplots()
    width = 0.8 / max(1, len(who))
    for j, name in enumerate(who):
        xs, ys = [], []
        for i, st in enumerate(sets):
            r = best.get((st, name))
            if r is not None:
                xs.append(i + (j - (len(who) - 1) / 2) * width)
                ys.append(r["per_map_ms"])
        some = next(r for r in records if (r.get("mode") or r.get("peer")) == name)
        ax.bar(xs, ys, width, label=label(some), color=colors.get(name, None))
    ax.set_yscale("log")
    ax.set_xticks(range(len(sets)))
    labels = []
    for st in sets:
        bs = [r["batch"] for r in records if r["set"] == st and "mode" in r]
        labels.append(f"{st}\n(jaxplan B = {max(bs) if bs else '-'})")
    ax.set_xticklabels(labels, fontsize=8)
    ax.set_ylabel("time per query (ms, log scale)")
    ax.set_title("per-query time at each set's largest batch (lower is better)", fontsize=10)
    ax.grid(axis="y", which="both", alpha=0.3)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    return path


def _chunk(arg, mode, shape) -> int:
    """``--chunk`` if given, else ``plan_batch``'s ``default_chunk`` (refill: its lane count)."""
    if arg is not None:
        return int(arg)
    from jaxplan.search import default_chunk

    return default_chunk("exact" if mode in ("refill", "native") else mode, tuple(shape))


def _peer_n(name, size, quick):
    """How many queries each peer runs (the slow pure-Python ones get fewer)."""
    slow = False  # every peer runs the same counts (python-motion-planning: numba, first call compiles)
    if size <= 32:
        return 4 if slow else (64 if quick else 256)
    if size <= 100:
        return 2 if slow else (16 if quick else 64)
    return 1 if slow else (4 if quick else 8)


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    if args.render:
        with open(args.render) as f:
            recs = json.load(f)["records"]
        print(render_markdown(recs))
        if args.plot:
            print(f"# wrote {plot_records(recs, args.plot)}")
        return 0
    quick = args.quick
    sizes = args.sizes or ([20, 64, 256] if not quick else [20, 64])
    batches = args.batches or ([1, 64, 1024, 4096] if not quick else [1, 64, 1024])
    mai = args.movingai if args.movingai is not None else (list(MOVINGAI) if not quick else ["arena"])
    env = environment()
    t_start = time.perf_counter()
    print(
        f"# jaxplan bench ({'quick' if quick else 'full'}): {env['backend']} {env['devices']}, jax {env['jax']}"
    )
    print(f"# cpu {env['cpu']} x {env['cores']}, python {env['python']}, load {env['load_avg']}")
    print(f"# peers: {env['versions']}")
    records = []

    def emit(rec):
        records.append({k: v for k, v in rec.items() if k not in ("result", "paths")})
        print(
            f"{rec['set']:>16} B={rec['batch']:>5} {rec.get('mode', rec.get('peer')):>22}: "
            f"{rec['per_map_ms']:10.4f} ms/map"
            + (f" compile {rec['compile_s']:.2f}s" if "compile_s" in rec else "")
            + (
                f" useful {rec['useful_fraction']:.2f} steps {rec['steps_mean']:.0f}/{rec['steps_max']}"
                if "useful_fraction" in rec
                else ""
            )
            + f" mem/map {_fmt_bytes(rec.get('mem_per_map_bytes'))} valid {rec.get('valid')}",
            flush=True,
        )

    for size in sizes:
        # 256 x 256 and up: time, not memory, bounds the batch in this session (see docs/benchmarks)
        bs = [b for b in batches if not (size >= 256 and b > (256 if not quick else 16))]
        occ, s, g = random_set(size, max(bs), args.seed)
        name = f"{size}x{size}"
        nref = min(max(bs), 64)
        ref = np.array([optimum(occ[i], s[i], g[i]) for i in range(nref)])  # scipy Dijkstra
        for b in bs:
            bf_cost = None
            for mode in sorted(args.modes, key=lambda m: m != "bf"):
                chunk = min(b, _chunk(args.chunk, mode, occ.shape[-2:]))
                rec = run_jaxplan(
                    occ[:b], s[:b], g[:b], mode, chunk=chunk, repeats=args.repeats, delta=args.delta
                )
                rec["set"] = name
                res = rec["result"]
                if mode == "bf":
                    bf_cost = res.cost
                    k = min(b, nref)
                    n_ok, n = validate_jaxplan(res._replace(cost=res.cost[:k]), ref[:k])
                    rec["valid"] = f"{n_ok}/{n} vs scipy"
                elif bf_cost is not None:
                    n_ok, n = validate_jaxplan(res, bf_cost)
                    rec["valid"] = f"{n_ok}/{n} vs bf"
                else:  # no bf run: the first queries against scipy
                    k = min(b, nref)
                    n_ok, n = validate_jaxplan(res._replace(cost=res.cost[:k]), ref[:k])
                    rec["valid"] = f"{n_ok}/{n} vs scipy"
                emit(rec)
        for peer in args.peers:
            n = min(_peer_n(peer, size, quick), max(bs))
            try:
                rec = run_peer(peer, occ[:n], s[:n], g[:n], repeats=args.repeats)
            except ImportError as e:
                print(f"{name} {peer}: not installed ({e})")
                continue
            ok, tot = validate_peer(peer, occ[:n], s[:n], g[:n], rec["paths"])
            rec.update(set=name, valid=f"{ok}/{tot}")
            emit(rec)

    for m in mai:
        occ, sc = movingai_set(m)
        s, g = sc.start_rc, sc.goal_rc
        q = len(s)
        big = occ.size > 10000
        for mode in args.modes:
            # big maps: exact (and refill) on every query, one timed run; the dense wavefront modes cost
            # O(H * W) per sweep, so they run on a spread sample of 64 queries
            idx = (
                np.arange(q)
                if (not big or mode in ("exact", "refill", "native"))
                else np.linspace(0, q - 1, 64).round().astype(int)
            )
            chunk = min(len(idx), _chunk(args.chunk, mode, occ.shape[-2:]))
            rec = run_jaxplan(
                occ,
                s[idx],
                g[idx],
                mode,
                chunk=chunk,
                repeats=args.repeats if not big else 1,
                delta=args.delta,
                light_warmup=big,
            )
            from jaxplan.search import path_cost64

            res = rec["result"]
            c64 = path_cost64(res.path, res.path_len)
            opt, tol = sc.optimal[idx], sc.tolerance[idx]
            ok = np.abs(c64 - opt) <= tol + 1e-9
            if mode == "bf":
                ok = np.abs(np.asarray(res.cost, np.float64) - opt) <= np.maximum(tol, 1e-4 * opt)
            rec.update(
                set=m,
                valid=f"{int(ok.sum())}/{len(idx)} vs .scen",
                sampled=f"{len(idx)}/{q}",
                total_s=rec["run_s"],
            )
            emit(rec)
        for peer in args.peers:
            n = q if occ.size <= 10000 else _peer_n(peer, 512, quick) * 4
            idx = np.linspace(0, q - 1, min(n, q)).round().astype(int)  # spread over the buckets
            try:
                rec = run_peer(peer, occ, s[idx], g[idx], repeats=args.repeats if occ.size <= 10000 else 1)
            except ImportError as e:
                print(f"{m} {peer}: not installed ({e})")
                continue
            ok, tot = validate_peer(peer, occ, s[idx], g[idx], rec["paths"])
            rec.update(
                set=m, valid=f"{ok}/{tot}", sampled=f"{len(idx)}/{q}", est_total_s=rec["per_map_ms"] * q / 1e3
            )
            emit(rec)

    wall = time.perf_counter() - t_start
    print(f"# wall time {wall:.0f} s, load {os.getloadavg()}")
    if args.out:
        with open(args.out, "w") as f:
            json.dump(
                {"env": env, "args": vars(args), "wall_s": wall, "records": records},
                f,
                indent=1,
                default=float,
            )
    if args.plot:
        print(f"# wrote {plot_records(records, args.plot)}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
