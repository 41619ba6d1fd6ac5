"""Command line: ``jaxplan demo | plan | scen | sweep | bench | figures``.

* ``jaxplan scen MAP.map SCEN.scen --out OUT.csv`` plans every query of a MovingAI scenario
  on its map, batched (``jit(vmap)`` over chunks of starts / goals, the last chunk padded so
  one compilation serves all), writes one CSV row per query and prints a summary. A query
  is a *mismatch* when it was not solved (status other than OK) or when the exact float64
  length of the returned path differs from the printed optimal length by more than half
  its last printed digit plus ``1e-5`` of the length (the files print float32 sums:
  :attr:`jaxplan.maps.movingai.ScenQueries.tolerance`). The ``cost`` column is that
  float64 path length. Exit code 1 if there are mismatches.
* ``jaxplan plan MAP --start R C --goal R C`` plans one query (``.map`` or ``.npy`` map,
  ``(row, col)`` cells) and prints a one-line result; ``--print-path`` adds the path as
  ``row,col`` lines, ``--save-path FILE`` writes it as CSV (``row,col`` header) or JSON (by
  the extension). Exit codes (:data:`PLAN_EXIT_CODES`): 0 path found, 1 no path exists,
  2 invalid input or usage, 3 search incomplete (expansion cap or path buffer exceeded).
* ``demo``, ``sweep``, ``bench`` and ``figures`` forward the rest of the command line to
  the ``main(argv)`` of the module in :data:`FORWARDED_MODULES`.
"""

from __future__ import annotations

import argparse
import csv
import importlib
import json
import os
import sys
import time

import numpy as np

#: modules that run the forwarded commands (the experiments live beside the library, in
#: jaxplan_experiments, which the library itself never imports)
FORWARDED_MODULES = {
    "demo": "jaxplan_experiments.demo",
    "sweep": "jaxplan.sweep",
    "bench": "jaxplan_experiments.bench",
    "figures": "jaxplan_experiments.figures",
    "tune": "jaxplan.tune",
}
FORWARDED = {
    "demo": "the paper's scenario end to end",
    "sweep": "parameter sweeps",
    "bench": "benchmarks",
    "figures": "the paper's figures",
    "tune": "gradient tuning of the gains",
}
#: ``jaxplan plan`` exit status by outcome (also in ``jaxplan plan --help``).
PLAN_EXIT_CODES = {
    0: "a path was found (status OK)",
    1: "no path exists (status NO_PATH)",
    2: "invalid input or usage (unreadable map, start / goal off the map or on an obstacle, bad option)",
    3: "the search stopped without a complete path (OUT_OF_STEPS, or PATH_OVERFLOW: raise --max-path)",
}
PATH_FORMATS = (".csv", ".json")
CSV_COLUMNS = ("start_x", "start_y", "goal_x", "goal_y", "found", "cost", "optimal", "expanded", "generated")


def _add_search_options(p: argparse.ArgumentParser, heuristic: str) -> None:
    from jaxplan import grid

    p.add_argument("--w", type=float, default=0.5, help="weight of eq. (8), in [0, 1] (default 0.5: A*)")
    p.add_argument("--heuristic", default=heuristic, choices=grid.HEURISTICS)
    p.add_argument("--diagonal", default="no_corner_cutting", choices=grid.DIAGONAL_RULES)
    p.add_argument("--max-path", type=int, default=None, help="path buffer length (default 4 * (H + W))")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="jaxplan", description="Batched grid path planning in JAX.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, what in FORWARDED.items():
        sub.add_parser(name, help=f"{what} (options: jaxplan {name} --help)", add_help=False)

    p = sub.add_parser(
        "plan",
        help="plan one query on a map file",
        description="Plan one query on a map file and print a one-line result.",
        epilog="exit status:\n" + "\n".join(f"  {k}  {v}" for k, v in PLAN_EXIT_CODES.items()),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "map",
        help="MovingAI .map, or NumPy .npy occupancy: bool with True = obstacle, or integers 0/1 with"
        " 1 = obstacle (images, floats and mostly-1 files are refused with a hint how to convert)",
    )
    p.add_argument(
        "--start", type=int, nargs=2, required=True, metavar=("R", "C"), help="start cell (row, col)"
    )
    p.add_argument(
        "--goal", type=int, nargs=2, required=True, metavar=("R", "C"), help="goal cell (row, col)"
    )
    p.add_argument(
        "--save-path",
        metavar="FILE",
        help="write the path to FILE: .csv (header row,col, one cell per line) or .json ({status, cost,"
        " start, goal, path: [[row, col], ...]}); written whenever the search ran, with an empty path"
        " unless a complete one was found",
    )
    p.add_argument(
        "--print-path", action="store_true", help="print the path as row,col lines after the result"
    )
    _add_search_options(p, "euclidean")

    p = sub.add_parser(
        "scen",
        help="plan every query of a MovingAI .scen file",
        description="Plan every query of a MovingAI .scen file and compare with the printed optima.",
        epilog="exit status:\n  0  every query optimal\n  1  mismatches\n  2  invalid input or usage",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("map", help="MovingAI .map file")
    p.add_argument("scen", help="MovingAI .scen file for that map")
    p.add_argument("--out", required=True, help="output CSV, one row per query")
    p.add_argument("--batch", type=int, default=None, help="queries per vmapped call (default: by map size)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    _add_search_options(p, "octile")
    return parser


def _load_map(path: str) -> np.ndarray:
    from jaxplan.maps.files import load_map

    return load_map(path)


def _check_save_path(path: str) -> None:
    """Refuse an unknown format or a missing folder before any work."""
    ext = os.path.splitext(path)[1].lower()
    if ext not in PATH_FORMATS:
        raise ValueError(f"--save-path {path!r}: the extension must be one of {', '.join(PATH_FORMATS)}")
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise ValueError(f"--save-path {path!r}: folder {folder} does not exist")


def write_path(path: str, cells, *, status: str, cost: float, start, goal) -> None:
    """Write ``cells`` (``(n, 2)`` ``(row, col)``) as CSV (``row,col`` header) or JSON (an
    object with ``status``, ``cost`` (null without a path), ``start``, ``goal``, ``path``)."""
    cells = [[int(r), int(c)] for r, c in np.asarray(cells).reshape(-1, 2)]
    if path.lower().endswith(".json"):
        doc = {
            "status": status,
            "cost": cost if np.isfinite(cost) else None,
            "start": [int(v) for v in start],
            "goal": [int(v) for v in goal],
            "path": cells,
        }
        with open(path, "w") as f:
            json.dump(doc, f)
            f.write("\n")
        return
    with open(path, "w", newline="") as f:
        wr = csv.writer(f)
        wr.writerow(["row", "col"])
        wr.writerows(cells)


def _cmd_plan(args) -> int:
    import jaxplan
    from jaxplan.status import Status

    if args.save_path is not None:
        _check_save_path(args.save_path)
    occ = _load_map(args.map)
    t0 = time.perf_counter()
    res = jaxplan.astar(
        occ,
        tuple(args.start),
        tuple(args.goal),
        w=args.w,
        heuristic=args.heuristic,
        diagonal=args.diagonal,
        max_path=args.max_path,
    )
    res.cost.block_until_ready()
    dt = time.perf_counter() - t0
    status = int(res.status)
    name = jaxplan.status_name(status)
    print(
        f"status={name} found={bool(res.found)} cost={float(res.cost):.6f} "
        f"path_len={int(res.path_len)} expanded={int(res.expanded)} generated={int(res.generated)} "
        f"time={dt:.3f}s"
    )
    # only a complete path is shown or written (PATH_OVERFLOW holds a part of it)
    cells = np.asarray(res.path)[: int(res.path_len)] if status == Status.OK else np.zeros((0, 2), int)
    cost = float(res.cost) if status == Status.OK else float("inf")
    if args.print_path and status == Status.OK:
        print("row,col")
        for r, c in cells.tolist():
            print(f"{r},{c}")
    if args.save_path is not None:
        write_path(args.save_path, cells, status=name, cost=cost, start=args.start, goal=args.goal)
    if status == Status.OK:
        return 0
    if status == Status.NO_PATH:
        print(f"jaxplan plan: no path from {tuple(args.start)} to {tuple(args.goal)}", file=sys.stderr)
        return 1
    print(f"jaxplan plan: search incomplete ({name}); see --max-path", file=sys.stderr)
    return 3


def default_batch(shape: tuple[int, int]) -> int:
    """Queries per call: about 2**24 map cells per batch (the search keeps ~4 words per cell
    and lane), at least 1."""
    return max(1, (1 << 24) // (shape[0] * shape[1]))


def plan_queries(
    occ,
    starts,
    goals,
    *,
    w=0.5,
    heuristic="octile",
    diagonal="no_corner_cutting",
    max_path=None,
    batch=None,
    progress=None,
):
    """Plan many ``(row, col)`` queries on one map in padded chunks of ``batch``.

    Returns the NumPy fields ``found, status, cost, path_len, expanded, generated`` (Q,) and
    ``length`` (Q,) float64 (the exact path length, :func:`~jaxplan.search.common.path_cost64`).
    ``progress(k)`` is called after each chunk with the number of queries done in it.
    """
    import jax
    import jax.numpy as jnp

    import jaxplan
    from jaxplan.search.common import path_cost64

    occ = jnp.asarray(occ, bool)
    starts = np.asarray(starts, np.int32)
    goals = np.asarray(goals, np.int32)
    q = len(starts)
    b = min(q, batch or default_batch(occ.shape)) if q else 1
    w32 = jnp.float32(w)

    def one(o, s, g, ww):
        return jaxplan.astar(o, s, g, w=ww, heuristic=heuristic, diagonal=diagonal, max_path=max_path)

    f = jax.jit(jax.vmap(one, in_axes=(None, 0, 0, None)))
    fields = ("found", "status", "cost", "path_len", "expanded", "generated")
    out = {k: [] for k in fields + ("length",)}
    for lo in range(0, q, b):
        hi = min(q, lo + b)
        idx = np.minimum(np.arange(lo, lo + b), hi - 1)  # pad with the last query
        res = f(occ, jnp.asarray(starts[idx]), jnp.asarray(goals[idx]), w32)
        m = hi - lo
        res = jax.tree.map(lambda x, m=m: np.asarray(x)[:m], res)
        for k in fields:
            out[k].append(getattr(res, k))
        out["length"].append(path_cost64(res.path, res.path_len))
        if progress is not None:
            progress(hi - lo)
    empty = {"length": np.float64, "cost": np.float32, "found": bool}
    return {k: np.concatenate(v) if v else np.zeros(0, empty.get(k, np.int32)) for k, v in out.items()}


def _cmd_scen(args) -> int:
    from tqdm import tqdm

    from jaxplan import grid, status_counts
    from jaxplan.maps import movingai

    grid.check_unit_interval(args.w, "w")
    occ = movingai.read_map(args.map)
    scen = movingai.read_scen(args.scen)
    movingai.check_scen_map(scen, occ, args.scen)
    q = len(scen.bucket)
    t0 = time.perf_counter()
    with tqdm(total=q, file=sys.stderr, disable=args.quiet, unit="query", desc="scen") as bar:
        out = plan_queries(
            occ,
            scen.start_rc,
            scen.goal_rc,
            w=args.w,
            heuristic=args.heuristic,
            diagonal=args.diagonal,
            max_path=args.max_path,
            batch=args.batch,
            progress=bar.update,
        )
    wall = time.perf_counter() - t0
    ok = out["status"] == 0
    mismatch = ~ok | (np.abs(out["length"] - scen.optimal) > scen.tolerance)
    with open(args.out, "w", newline="") as f:
        wr = csv.writer(f)
        wr.writerow(CSV_COLUMNS)
        for i in range(q):
            cost = f"{out['length'][i]:.8f}" if ok[i] else "inf"
            wr.writerow(
                [
                    scen.start_x[i],
                    scen.start_y[i],
                    scen.goal_x[i],
                    scen.goal_y[i],
                    int(out["found"][i]),
                    cost,
                    scen.optimal_text[i],
                    int(out["expanded"][i]),
                    int(out["generated"][i]),
                ]
            )
    n_bad = int(mismatch.sum())
    print(
        f"queries={q} mismatches={n_bad} status={status_counts(out['status']) if q else {}} "
        f"wall={wall:.3f}s per_query={wall / max(q, 1) * 1e3:.3f}ms (compile included) out={args.out}"
    )
    if n_bad:
        first = np.nonzero(mismatch)[0][:5].tolist()
        print(f"first mismatching queries (0-based): {first}", file=sys.stderr)
    return 1 if n_bad else 0


def main(argv=None) -> int:
    """Entry point of the ``jaxplan`` console script; returns the exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] in FORWARDED:
        mod = importlib.import_module(FORWARDED_MODULES[argv[0]])
        rc = mod.main(argv[1:])
        return 0 if rc is None else int(rc)
    args = build_parser().parse_args(argv)
    try:
        if args.command == "plan":
            return _cmd_plan(args)
        return _cmd_scen(args)
    except (ValueError, OSError) as e:
        print(f"jaxplan {args.command}: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
