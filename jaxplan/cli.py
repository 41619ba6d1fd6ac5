"""Command line: ``jaxplan demo | plan | scen | sweep | replay | tune | bench | figures``.

* ``jaxplan scen MAP.map SCEN.scen --out OUT.csv`` plans every query of a MovingAI scenario
  on its map with :func:`jaxplan.search.plan_batch` (unreachable goals screened, exact A*
  in fixed-size chunks, or with lane refill when there are more queries than lanes),
  writes one CSV row per query, in file order, and prints a summary. A query
  is a *mismatch* when it was not solved (status other than OK) or when the exact float64
  length of the returned path differs from the printed optimal length by more than half
  its last printed digit plus ``1e-5`` of the length (the files print float32 sums:
  :attr:`jaxplan.maps.ScenQueries.tolerance`). The ``cost`` column is that
  float64 path length. Exit code 1 if there are mismatches. With ``--costs`` the map file is
  read as a cost layer (:func:`jaxplan.maps.read_costmap`, as ``plan --costs``; a ``.map``
  gives costs of 1), the queries are planned on its costs (no lane refill), the ``cost``
  column holds each path's summed move costs, and a mismatch is a query not solved (the
  printed optima, binary lengths, are kept in the ``optimal`` column but not compared).
* ``jaxplan plan MAP --start A B --goal A B [--planner astar|apf|hybrid|replan|dwa]`` plans one query
  on a map file of any supported format (:func:`jaxplan.maps.load_map`; ``(row, col)``
  cells, or metres with ``--world`` for ROS maps) with :func:`jaxplan.planner.plan_one` and
  prints a one-line result with the metrics; ``--print-path`` adds the path as ``row,col``
  lines, ``--save-path FILE`` writes it as CSV or JSON (by the extension), ``--out FIG``
  draws it. Exit codes (:data:`PLAN_EXIT_CODES`): 0 goal reached, 1 no path exists,
  2 invalid input or usage, 3 search incomplete, 4 the robot did not reach the goal.
  Invalid input is refused before any planning by the API's own checks, the message naming
  the option (``--w must be in [0, 1], got 2.0``); ``astar`` and ``hybrid`` take integer cells
  (``--start 1.5 2`` is refused, not rounded), ``apf`` any point of the map.
* A map or scenario argument ``sample:NAME`` is a file shipped with jaxplan in every command
  (:func:`input_path`: ``jaxplan scen sample:arena sample:arena --out arena.csv``).
* ``jaxplan replay RUN_DIR ROW [--backend B] [--out FIG.png | FIG.pdf | ANIM.gif]`` rebuilds
  row ``ROW`` of a sweep (``results.csv`` order, from 0) from the folder's manifest, reruns it
  alone (on the sweep's backend, or ``B``), checks that it reproduces the row's stored
  metrics bit for bit, prints one line, and draws or animates the run
  (:mod:`jaxplan.sweep`). Exit codes: 0 reproduced, 1 not reproduced, 2 invalid input.
* ``demo``, ``sweep``, ``bench``, ``figures`` and ``tune`` forward the rest of the command
  line to the ``main(argv)`` of the module in :data:`FORWARDED_MODULES`.

``python -m jaxplan`` runs the same command line as the ``jaxplan`` script.
"""

from __future__ import annotations

import argparse
import csv
import importlib
import json
import math
import os
import shlex
import sys
import time

import numpy as np

from jaxplan import presets
from jaxplan._optional import MissingExtraError
from jaxplan.backend import BACKENDS
from jaxplan.memory import MemoryBudgetError, parse_size

#: modules that run the forwarded commands (the experiments live beside the library, in the
#: repository's jaxplan_experiments, which the library itself never imports and the wheel does
#: not hold: see :data:`REPOSITORY_COMMANDS`)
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
#: Commands that run the repository's experiments: available where ``jaxplan_experiments`` is
#: importable (from a checkout's root, or an editable install), refused elsewhere (an installed
#: wheel holds only the library) with one line that names the command to run instead (exit 2).
REPOSITORY_COMMANDS = ("demo", "bench", "figures")
#: ``jaxplan plan`` exit status by outcome (also in ``jaxplan plan --help``).
PLAN_EXIT_CODES = {
    0: "a path was found (status OK)",
    1: "no path exists (status NO_PATH)",
    2: "invalid input or usage (unreadable map, start / goal off the map or on an obstacle, bad option)",
    3: "the search stopped without a complete path (OUT_OF_STEPS, or PATH_OVERFLOW: raise --max-path)",
    4: "apf / hybrid: the robot did not reach the goal (COLLISION, STALLED or OUT_OF_STEPS)",
    5: "out of memory: the run's estimate is above --memory, or an allocation failed (the size is named)",
}
#: The exit status of every command on :class:`jaxplan.memory.MemoryBudgetError`.
MEMORY_EXIT = 5
PATH_FORMATS = (".csv", ".json")
CSV_COLUMNS = ("start_x", "start_y", "goal_x", "goal_y", "found", "cost", "optimal", "expanded", "generated")


def _add_cost_options(p) -> None:
    """``--unknown-free`` and the cost-map options of ``plan`` and ``scen``."""
    p.add_argument(
        "--unknown-free", action="store_true", help="ROS maps: unknown cells are free (default obstacle)"
    )
    p.add_argument(
        "--costs",
        action="store_true",
        help="read the map file's values as costs (jaxplan.maps.read_costmap: nav2 costmaps with mode raw,"
        " map_server scale / trinary, images, float .npy layers, MovingAI .map) and plan on them (every"
        " planner; apf reads only the lethal cells)",
    )
    p.add_argument(
        "--cost-scale",
        type=float,
        default=4.0,
        help="with --costs: a cell costs 1 + SCALE * layer per unit of length (layer 0 free .. 1 most"
        " costly); default 4",
    )
    p.add_argument(
        "--cost-rule",
        default="mean",
        choices=("mean", "entered"),
        help="with --costs: a move costs its length times the mean of its two cells' costs (default) or"
        " the cost of the cell entered",
    )


def _add_search_options(p: argparse.ArgumentParser, heuristic: str) -> None:
    from jaxplan import grid

    p.add_argument("--w", type=float, default=0.5, help="weight of eq. (8), in [0, 1] (default 0.5: A*)")
    p.add_argument("--heuristic", default=heuristic, choices=grid.HEURISTICS)
    p.add_argument("--diagonal", default="no_corner_cutting", choices=grid.DIAGONAL_RULES)
    p.add_argument(
        "--max-path",
        type=int,
        default=None,
        help="path buffer length (default min(H * W, 4 * (H + W)), jaxplan.search.default_max_path)",
    )


def build_parser() -> argparse.ArgumentParser:
    """The parser of the ``jaxplan`` command: ``plan`` and ``scen`` here, the other
    commands forwarded to their own parsers."""
    parser = argparse.ArgumentParser(prog="jaxplan", description="Batched grid path planning in JAX.")
    parser.add_argument(
        "--no-cache",
        action="store_true",
        help="compile everything afresh: no persistent compilation cache (default: a cache in"
        f" ~/.cache/jaxplan/jax, or ${CACHE_ENV}; set it to 'off' to disable)",
    )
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
        help="map file, by extension: MovingAI .map; NumPy .npy (bool, True = obstacle, or integers 0/1,"
        " 1 = obstacle); .png / .pgm image (dark = obstacle); ROS map_server .yaml (with its image)",
    )
    p.add_argument(
        "--start",
        type=float,
        nargs=2,
        required=True,
        metavar=("A", "B"),
        help="start: ROW COL cells (or X Y metres with --world)",
    )
    p.add_argument(
        "--goal",
        type=float,
        nargs=2,
        required=True,
        metavar=("A", "B"),
        help="goal: ROW COL cells (or X Y metres with --world)",
    )
    p.add_argument(
        "--planner",
        default="astar",
        choices=("astar", "apf", "hybrid", "replan", "dwa"),
        help="default astar",
    )
    p.add_argument("--world", action="store_true", help="--start / --goal in metres (ROS .yaml maps)")
    p.add_argument("--robot-radius", type=float, default=0.0, help="inflate obstacles by this radius (cells)")
    p.add_argument(
        "--moving",
        metavar="FILE",
        help='moving obstacles (apf, hybrid): JSON {"ends": [[[r0, c0], [r1, c1]], ...], "speed": [v, ...]}',
    )
    p.add_argument(
        "--max-steps",
        type=int,
        default=None,
        help="rollout cap (apf, hybrid; default: from the length to travel, jaxplan.planner.step_cap)",
    )
    p.add_argument(
        "--memory",
        metavar="SIZE",
        default=None,
        help="memory budget, e.g. 2G: a run estimated above it stops before any work with exit status 5"
        " (default: the memory the system has available)",
    )
    p.add_argument("--threshold", type=float, default=0.5, help="images: gray level below it is an obstacle")
    p.add_argument("--invert", action="store_true", help="images: light cells are obstacles")
    _add_cost_options(p)
    p.add_argument(
        "--out",
        metavar="FIG",
        help="draw the result to FIG (.png or .pdf); about 10 bytes per map cell more at the peak",
    )
    p.add_argument(
        "--save-path",
        metavar="FILE",
        help="write the path (astar) or the executed trajectory (apf, hybrid) to FILE: .csv (header"
        " row,col[,x,y]) or .json ({status, cost, start, goal, path}); written whenever the planner ran,"
        " with an empty path unless the goal was reached",
    )
    p.add_argument(
        "--print-path", action="store_true", help="print the path as row,col lines after the result"
    )
    _add_search_options(p, "euclidean")
    presets.add_options(p)  # --params, --set (apf, hybrid)

    p = sub.add_parser(
        "scen",
        help="plan every query of a MovingAI .scen file",
        description="Plan every query of a MovingAI .scen file and compare with the printed optima.",
        epilog="exit status:\n  0  every query optimal\n  1  mismatches\n  2  invalid input or usage",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "map", help="MovingAI .map file (with --costs: any costmap of its size, e.g. a nav2 .yaml)"
    )
    p.add_argument("scen", help="MovingAI .scen file for that map")
    p.add_argument("--out", required=True, help="output CSV, one row per query")
    p.add_argument(
        "--batch",
        type=int,
        default=None,
        help="queries per compiled call, or lanes with refill (default 256, jaxplan.search.default_chunk)",
    )
    p.add_argument(
        "--refill",
        default="auto",
        choices=("auto", "on", "off"),
        help="lane refill (plan_batch(refill=True)); auto: on when there are more queries than --batch",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    _add_cost_options(p)
    _add_search_options(p, "octile")

    p = sub.add_parser(
        "replay",
        help="rerun one row of a sweep alone, check it, draw it",
        description="Rebuild one sweep row's problem from the manifest, rerun it alone, check that it "
        "reproduces the row bit for bit, and draw (.png / .pdf) or animate (.gif) the run.",
        epilog="exit status:\n  0  the row is reproduced\n  1  it is not (the differing metrics are named)\n"
        "  2  invalid input or usage",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("run_dir", help="the sweep's output folder (its manifest.json and chunks)")
    p.add_argument("row", type=int, help="the row, from 0, in results.csv order")
    p.add_argument("--backend", choices=BACKENDS, default=None, help="default: the sweep's")
    p.add_argument("--out", metavar="FIG", help="draw the run to FIG (.png, .pdf) or animate it (.gif)")
    p.add_argument("--frames", type=int, default=120, help="frames of a .gif (default 120)")
    return parser


def input_path(name: str, kind: str = "map") -> str:
    """The file a command's map or scenario argument names: ``sample:NAME`` is a file shipped
    with jaxplan (:func:`jaxplan.maps.sample_path`; ``sample:arena`` is
    ``arena.map`` for a map, ``arena.map.scen`` for a scenario), anything else the path as
    given. Every command reads its file arguments through it.

    Args:
        name: the argument.
        kind: ``"map"`` or ``"scen"``.

    Returns:
        The path to open.

    Raises:
        ValueError: a ``sample:`` name that jaxplan does not ship (the message lists the samples).

    >>> os.path.basename(input_path("sample:arena", "scen"))
    'arena.map.scen'
    """
    from jaxplan import maps

    if not name.startswith(maps.SAMPLE_PREFIX):
        return name
    base = name[len(maps.SAMPLE_PREFIX) :]
    if kind == "scen" and not base.endswith(".scen"):
        base = (base if base.endswith(".map") else base + ".map") + ".scen"
    return maps.sample_path(base)


#: The names the API's checks give in their messages -> the options of the commands that set
#: them, so that an error names what the user typed (``--w must be in [0, 1], got 2.0``).
API_OPTIONS = {
    "HybridParams.w": "--w",
    "w": "--w",
    "max_path": "--max-path",
    "max_steps": "--max-steps",
    "robot_radius": "--robot-radius",
    "threshold": "--threshold",
    "start": "--start",
    "goal": "--goal",
    "frames": "--frames",
}


def named_option(e: ValueError) -> ValueError:
    """``e`` with the API name its message starts with (``API_OPTIONS``) replaced by the
    option's; other messages unchanged.

    Args:
        e: an error of the API's checks.

    Returns:
        The error to print.

    >>> str(named_option(ValueError("max_path must be an integer >= 1, got 0")))
    '--max-path must be an integer >= 1, got 0'
    """
    text = str(e)
    for name, option in API_OPTIONS.items():
        if text.startswith(name + " "):
            return ValueError(option + text[len(name) :])
        if text.startswith(name + "="):  # start=(2, 2) is on an obstacle
            return ValueError(f"{option} {text[len(name) + 1 :]}")
    return e


def _check_plan_numbers(args) -> None:
    """The numeric options of ``jaxplan plan`` / ``scen`` that no later check covers before any
    work, through the API's own checks: ``--w`` (:func:`jaxplan.grid.check_unit_interval`,
    which ``astar`` applies) and ``--max-path`` (:func:`jaxplan.search.search_config`).
    ``--robot-radius``, ``--max-steps``, ``--set`` and the cells are checked by
    :func:`jaxplan.planner.plan_one` and :mod:`jaxplan.presets` before they plan."""
    from jaxplan import grid
    from jaxplan.search import search_config

    grid.check_unit_interval(args.w, "--w")
    search_config(max_path=args.max_path)


def _check_save_path(path: str) -> None:
    """Refuse an unknown format or a missing folder before any work."""
    ext = os.path.splitext(path)[1].lower()
    if ext not in PATH_FORMATS:
        raise ValueError(f"--save-path {path!r}: the extension must be one of {', '.join(PATH_FORMATS)}")
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise ValueError(f"--save-path {path!r}: folder {folder} does not exist")


def write_path(path: str, cells, *, status: str, cost: float, start, goal, world=None) -> None:
    """Write ``cells`` (``(n, 2)`` ``(row, col)``: int cells, or float positions of a
    trajectory) as CSV (``row,col`` header, ``,x,y`` added when ``world = (origin,
    resolution, height)`` is given) or JSON (``status``, ``cost`` (null without a path),
    ``start``, ``goal``, ``path``)."""
    from jaxplan import grid

    pts = np.asarray(cells).reshape(-1, 2)
    as_int = pts.dtype.kind in "iu"

    def cell(v):
        return int(v) if as_int else round(float(v), 6)

    rows = [[cell(r), cell(c)] for r, c in pts]
    if world is not None:
        origin, res, h = world
        rows = [
            row + [round(float(v), 6) for v in grid.rc_to_world(row[0], row[1], origin, res, h)]
            for row in rows
        ]
    if path.lower().endswith(".json"):
        doc = {
            "status": status,
            "cost": cost if np.isfinite(cost) else None,
            "start": [float(v) for v in start],
            "goal": [float(v) for v in goal],
            "path": rows,
        }
        with open(path, "w") as f:
            json.dump(doc, f)
            f.write("\n")
        return
    with open(path, "w", newline="") as f:
        wr = csv.writer(f)
        wr.writerow(["row", "col"] + (["x", "y"] if world is not None else []))
        wr.writerows(rows)


def _cmd_plan(args) -> int:
    from jaxplan import grid, maps
    from jaxplan.planner import draw_report, plan_one, read_moving
    from jaxplan.status import Status, status_name

    memory = None if args.memory is None else parse_size(args.memory)
    _check_plan_numbers(args)
    if args.save_path is not None:
        _check_save_path(args.save_path)
    if args.out is not None and os.path.splitext(args.out)[1].lower() not in (".png", ".pdf"):
        raise ValueError(f"--out {args.out!r}: the figure must be .png or .pdf")
    if args.out is not None:  # before any work: the figure needs the plot extra
        from jaxplan._optional import require

        require("matplotlib", "figures (--out)")
    map_path = input_path(args.map)
    ext = os.path.splitext(map_path)[1].lower()
    world = None
    cost = None
    if args.costs:
        cm, cost = _read_costs(args, map_path, memory)
        occ = np.isinf(cost)
        if ext in (".yaml", ".yml"):
            world = (cm.origin, cm.resolution, occ.shape[0])
        elif args.world:
            raise ValueError("--world needs a ROS .yaml map (it carries the resolution and the origin)")
    elif ext in (".yaml", ".yml"):
        ros = maps.read_ros(map_path, unknown_free=args.unknown_free, memory=memory)
        occ = ros.occ
        world = (ros.origin, ros.resolution, occ.shape[0])
    else:
        if args.world:
            raise ValueError("--world needs a ROS .yaml map (it carries the resolution and the origin)")
        occ = maps.load_map(map_path, threshold=args.threshold, invert=args.invert, memory=memory)
    start, goal = np.asarray(args.start, np.float64), np.asarray(args.goal, np.float64)
    if args.world:  # metres: the cell that holds the point (the grid planners take cells)
        start = np.asarray(grid.world_to_rc(start[0], start[1], *world))
        goal = np.asarray(grid.world_to_rc(goal[0], goal[1], *world))
        if args.planner != "apf":
            start, goal = np.floor(start + 0.5).astype(np.int32), np.floor(goal + 0.5).astype(np.int32)
    elif args.planner != "apf":  # cells, refused unless whole numbers (as astar / hybrid_plan do)
        start = grid.check_cell(occ, tuple(args.start), "start")
        goal = grid.check_cell(occ, tuple(args.goal), "goal")
    me = ms = None
    if args.moving is not None:
        if args.planner == "astar":
            raise ValueError("--moving needs --planner apf or hybrid")
        me, ms = read_moving(args.moving)
    t0 = time.perf_counter()
    rep = plan_one(
        occ,
        start,
        goal,
        planner=args.planner,
        params=presets.from_args(args, w=args.w),
        w=args.w,
        heuristic=args.heuristic,
        diagonal=args.diagonal,
        robot_radius=args.robot_radius,
        moving_ends=me,
        moving_speed=ms,
        max_steps=args.max_steps,
        max_path=args.max_path,
        memory=memory,
        cost=cost,
        cost_rule=args.cost_rule,
    )
    dt = time.perf_counter() - t0
    name = status_name(rep.status)
    shown = " ".join(
        f"{k}={v:.4f}" if isinstance(v, float) else f"{k}={v}"
        for k, v in rep.metrics.items()
        if k != "status"
    )
    print(f"status={name} planner={args.planner} cost={rep.cost:.6f} {shown} time={dt:.3f}s")
    ok = rep.status == Status.OK
    cells = rep.points if ok else np.zeros((0, 2), np.int32)
    if args.print_path and ok:
        print("row,col")
        for r, c in cells.tolist():
            print(f"{r},{c}")
    if args.save_path is not None:
        cost = rep.cost if ok else float("inf")
        write_path(
            args.save_path,
            cells,
            status=name,
            cost=cost,
            start=args.start,
            goal=args.goal,
            world=world if args.world else None,
        )
    if args.out is not None:
        draw_report(rep, args.out, start=start, goal=goal, moving_ends=me)
    if ok:
        return 0
    if rep.status == Status.NO_PATH:
        print(f"jaxplan plan: no path from {tuple(args.start)} to {tuple(args.goal)}", file=sys.stderr)
        return 1
    if rep.status == Status.INVALID_INPUT:  # the checks above refuse what the planner would
        print(f"jaxplan plan: error: the planner refused the input ({name})", file=sys.stderr)
        return 2
    if args.planner == "astar" or rep.status == Status.PATH_OVERFLOW:
        print(f"jaxplan plan: search incomplete ({name}); see --max-path", file=sys.stderr)
        return 3
    why = (
        f"{name} after {rep.max_steps} steps; see --max-steps" if rep.status == Status.OUT_OF_STEPS else name
    )
    print(f"jaxplan plan: the robot did not reach the goal ({why})", file=sys.stderr)
    return 4


def _read_costs(args, map_path: str, memory=None):
    """``(costmap, cell costs)`` of ``--costs``: the map file read as a cost layer
    (:func:`jaxplan.maps.read_costmap`) and ``1 + --cost-scale * layer``."""
    from jaxplan import maps

    if not (math.isfinite(args.cost_scale) and args.cost_scale >= 0):
        raise ValueError(f"--cost-scale must be a number >= 0, got {args.cost_scale!r}")
    cm = maps.read_costmap(map_path, unknown="free" if args.unknown_free else "lethal", memory=memory)
    return cm, np.asarray(maps.cell_costs(cm.layer, args.cost_scale))


def _cmd_scen(args) -> int:
    from jaxplan import maps, status_counts
    from jaxplan.search import default_chunk, path_cost64, plan_batch, search_config

    _check_plan_numbers(args)
    if args.batch is not None and args.batch < 1:
        raise ValueError(f"--batch must be an integer >= 1, got {args.batch}")
    cost = None
    if args.costs:
        _, cost = _read_costs(args, input_path(args.map))
        occ = np.isinf(cost)
        if args.refill == "on":
            raise ValueError("--refill on does not plan on cost maps (--costs): use --refill off or auto")
    else:
        occ = maps.read_map(input_path(args.map))
    scen_path = input_path(args.scen, "scen")
    scen = maps.read_scen(scen_path)
    maps.check_scen_map(scen, occ, scen_path)
    q = len(scen.bucket)
    config = search_config(
        heuristic=args.heuristic, diagonal=args.diagonal, max_path=args.max_path, cost_rule=args.cost_rule
    )
    chunk = args.batch or default_chunk("exact", occ.shape)
    refill = cost is None and {"auto": q > chunk, "on": True, "off": False}[args.refill]
    t0 = time.perf_counter()
    res = plan_batch(
        occ,
        scen.start_rc,
        scen.goal_rc,
        w=args.w,
        chunk=chunk,
        refill=refill,
        progress=not args.quiet,
        config=config,
        cost=cost,
    )
    ok = res.status == 0
    if cost is None:
        length = path_cost64(res.path, res.path_len)  # float64: compared with the printed optima
        mismatch = ~ok | (np.abs(length - scen.optimal) > scen.tolerance)
    else:  # the summed move costs; the printed optima are the binary map's lengths
        length = np.asarray(res.cost, np.float64)
        mismatch = ~ok
    wall = time.perf_counter() - t0
    with open(args.out, "w", newline="") as f:
        wr = csv.writer(f)
        wr.writerow(CSV_COLUMNS)
        for i in range(q):
            cost = f"{length[i]:.8f}" if ok[i] else "inf"
            wr.writerow(
                [
                    scen.start_x[i],
                    scen.start_y[i],
                    scen.goal_x[i],
                    scen.goal_y[i],
                    int(res.found[i]),
                    cost,
                    scen.optimal_text[i],
                    int(res.expanded[i]),
                    int(res.generated[i]),
                ]
            )
    n_bad = int(mismatch.sum())
    timing = f"wall={wall:.3f}s per_query={wall / q * 1e3:.3f}ms (compile included)" if q else "no queries"
    print(
        f"queries={q} mismatches={n_bad} status={status_counts(res.status) if q else {}} {timing} out={args.out}"
    )
    if n_bad:
        first = np.nonzero(mismatch)[0][:5].tolist()
        print(f"first mismatching queries (0-based): {first}", file=sys.stderr)
    return 1 if n_bad else 0


def _cmd_replay(args) -> int:
    from jaxplan import sweep

    ext = os.path.splitext(args.out)[1].lower() if args.out else None
    if ext not in (None, ".png", ".pdf", ".gif"):
        raise ValueError(f"--out {args.out!r}: a figure (.png, .pdf) or an animation (.gif)")
    if args.out is not None:
        from jaxplan._optional import require

        require("matplotlib", "replay figures (--out)")
    if ext == ".gif":
        from jaxplan.plot import check_frames

        check_frames(args.frames)
    if not os.path.exists(os.path.join(args.run_dir, "manifest.json")):
        raise ValueError(f"{args.run_dir}: no manifest.json (not a sweep folder)")
    result = sweep.replay(args.run_dir, args.row, backend=args.backend, trajectory=args.out is not None)
    print(sweep.summary(result))
    for name in result.mismatched:
        print(f"  {name}: stored {result.stored[name]!r}, rerun {result.rerun.get(name)!r}", file=sys.stderr)
    if args.out is not None:
        files = (
            sweep.animate(result, args.out, frames=args.frames)
            if ext == ".gif"
            else sweep.draw(result, args.out)
        )
        print("wrote " + " ".join(files))
    return 0 if result.reproduced else 1


def _forwarded_module(command: str):
    """The module that runs ``command``, or ``None`` for a repository command whose package
    (``jaxplan_experiments``) is not importable.

    The experiments are importable where the checkout's root is on the path: ``python -m``
    from the root (``python -m jaxplan demo``, ``python -m jaxplan_experiments.demo``, ``make
    demo``), ``PYTHONPATH``, or an editable install (which puts the root on the path). The
    command never adds the checkout to ``sys.path`` itself."""
    name = FORWARDED_MODULES[command]
    if command not in REPOSITORY_COMMANDS:
        return importlib.import_module(name)
    try:
        return importlib.import_module(name)
    except ModuleNotFoundError as e:
        if e.name != name.split(".")[0]:
            raise
    return None


CACHE_ENV = "JAXPLAN_CACHE_DIR"
"""Environment variable naming the command's compilation cache folder (``off`` turns it off)."""


def cache_dir() -> str | None:
    """The folder of the ``jaxplan`` command's persistent compilation cache.

    ``$JAXPLAN_CACHE_DIR`` if set (``off`` or empty: no cache), else ``jaxplan/jax`` under
    ``$XDG_CACHE_HOME`` (default ``~/.cache``). JAX keys its entries by the program, the
    compile options and the jax / jaxlib versions, so one folder serves every version; not
    by the CPU, so the command keeps one subfolder per kind of host CPU
    (``cpu-<arch>-<hash of the CPU model and feature flags>``) and a program compiled on
    another CPU is never loaded. The folders it creates are private (mode 0700), and a
    folder that another user owns or that others can write is not used (one warning).

    Returns:
        The folder, or None when the cache is off.
    """
    value = os.environ.get(CACHE_ENV)
    if value is not None:
        return None if value.strip().lower() in ("", "off", "0", "none") else value
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "jaxplan", "jax")


def _use_cache(enabled: bool) -> None:
    """Turn on JAX's persistent compilation cache for this command (unless the environment
    already chose a folder with ``JAX_COMPILATION_CACHE_DIR``) and keep ``jaxplan plan``'s
    compiled stages in its ``executables`` subfolder
    (:func:`jaxplan.planner.set_executable_cache`), both in this host's CPU subfolder.

    Nothing is turned on where every load would log false warnings (jaxlib before 0.10.2 on
    a CPU with AVX-512, jaxlib 0.9.1 and 0.9.2 on any CPU), and JAX's cache is not pointed at
    a folder that another user owns or that others can write (one warning)."""
    if not enabled:
        return
    from jaxplan._cache import host_folder, make_private, noisy_here, unsafe_message, unsafe_reason, warn_once

    chosen = os.environ.get("JAX_COMPILATION_CACHE_DIR")
    root = chosen or cache_dir()
    if root is None or noisy_here():
        return
    from jaxplan import planner

    folder = host_folder(root)
    if not chosen:
        try:
            make_private(folder)
        except OSError:  # a read-only or missing place: compile afresh
            return
        reason = unsafe_reason(folder, root)
        if reason is not None:
            warn_once(
                folder,
                unsafe_message(folder, reason, "compiled programs are"),
                planner.UnsafeCacheWarning,
            )
            return
    planner.set_executable_cache(os.path.join(folder, "executables"), root=root)
    if chosen:
        return
    import jax

    jax.config.update("jax_compilation_cache_dir", folder)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``jaxplan`` console script and of ``python -m jaxplan``.

    Args:
        argv: the arguments (default ``sys.argv[1:]``).

    Returns:
        The exit code (``jaxplan plan``: 0 path found, 1 none exists, 2 invalid input, 3 the
        search stopped short).
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    cache = "--no-cache" not in argv[:1]
    if not cache:
        argv = argv[1:]
    _use_cache(cache and argv[:1] != ["--help"] and argv[:1] != ["-h"])
    if argv and argv[0] in FORWARDED:
        mod = _forwarded_module(argv[0])
        if mod is None:
            instead = " ".join(["python -m", FORWARDED_MODULES[argv[0]], *map(shlex.quote, argv[1:])])
            print(
                f"jaxplan {argv[0]} ({FORWARDED[argv[0]]}) runs the experiments of a checkout of the"
                f" jaxplan repository (jaxplan_experiments), which are not importable here; from the"
                f" checkout's root run: make {argv[0]}, or {instead}",
                file=sys.stderr,
            )
            return 2
        try:
            rc = mod.main(argv[1:])
        except MemoryBudgetError as e:
            print(f"jaxplan {argv[0]}: {e}", file=sys.stderr)
            return MEMORY_EXIT
        return 0 if rc is None else int(rc)
    args = build_parser().parse_args(argv)
    try:
        if args.command == "plan":
            return _cmd_plan(args)
        if args.command == "replay":
            return _cmd_replay(args)
        return _cmd_scen(args)
    except MemoryBudgetError as e:
        print(f"jaxplan {args.command}: {e}", file=sys.stderr)
        return MEMORY_EXIT
    except ValueError as e:
        print(f"jaxplan {args.command}: error: {named_option(e)}", file=sys.stderr)
        return 2
    except (OSError, MissingExtraError) as e:
        print(f"jaxplan {args.command}: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
