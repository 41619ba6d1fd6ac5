"""Peak memory, time and outcome of `jaxplan plan` on floor plans from 256 to 4096 cells a side.

Each map is a ROS map_server map (5 cm cells), its border walled, in one of two layouts
(:func:`floor_plan`): ``rooms``, rooms an eighth of the side wide behind one-cell walls with one
door per wall segment (jaxplan.maps.rooms), queried diagonally from (n/16, n/16) to
(n - n/16 - 1, n - n/16 - 1); ``walls``, three one-cell walls across the map, each with one
door (jaxplan.maps.passages), queried from (n/2, n/16) to (n/2, n - n/16). Random
clutter of a given fraction of the cells may be added (the start and goal cells kept free).
Every planner runs twice per map in a fresh process: first with an empty compilation cache,
then again with the cache the first run wrote. Each run records its exit status and the
signal that ended it, if any, its status line, its wall time, its own peak RSS
(:func:`measured`: read through a small intermediary process, so it holds wherever this
script runs, a large pytest worker included) and how many compiled stages it stored. The exit status is 1 when a run ended by a
signal or went above 2 GiB, else 0.

    python sweeps/big_maps.py --out runs/big_maps.json [--sizes 256 512 ...] [--planners ...]
    python sweeps/big_maps.py --sizes 512 1024 2048 4096 --layouts rooms walls --clutter 0 3 10 \\
        --out runs/floor_plans.json
    python sweeps/big_maps.py --plot runs/big_maps.json docs/figures/big_maps.png
    python sweeps/big_maps.py --table runs/floor_plans.json

``--json PATH`` also writes the runs' wall times as one pyperf file (jaxplan_experiments.timing:
one benchmark per map, planner and run, the machine and versions as its metadata).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import signal
import subprocess
import sys
import tempfile
import time

from jaxplan_experiments.timing import Suite, add_options, record

LAYOUTS = ("rooms", "walls")
"""The floor plans of :func:`floor_plan`."""
LIMIT_MIB = 2048
"""The peak RSS a run may reach (2 GiB)."""


def query(n: int, layout: str = "rooms") -> tuple[tuple[int, int], tuple[int, int]]:
    """The start and goal cells ``(row, col)`` of the plan of side ``n``: across the whole plan."""
    if layout == "rooms":
        return (n // 16, n // 16), (n - n // 16 - 1, n - n // 16 - 1)
    if layout == "walls":
        return (n // 2, n // 16), (n // 2, n - n // 16)
    raise ValueError(f"layout must be one of {LAYOUTS}, got {layout!r}")


def floor_plan(n: int, layout: str = "rooms", clutter: float = 0.0, seed: int = 3):
    """The floor plan of side ``n``, ``(n, n)`` bool NumPy (True = obstacle).

    ``rooms``: :func:`jaxplan.maps.rooms` with rooms of side ``max(n // 8, 16)`` and
    doors of ``max(n // 40, 6)`` cells; ``walls``: three vertical one-cell walls at a quarter,
    half and three quarters of the side (:func:`jaxplan.maps.passages`), each with
    a door of ``max(n // 40, 6)`` cells. Then, with ``clutter > 0``, every cell becomes an
    obstacle with that probability (:func:`jaxplan.maps.random_map`); the border is walled and
    the cells of :func:`query` are kept free. The same ``seed`` gives the same walls and doors
    at every clutter fraction.
    """
    import jax
    import numpy as np

    from jaxplan import maps
    from jaxplan.maps import random_map

    k_walls, k_clutter = jax.random.split(jax.random.key(seed))
    door = max(n // 40, 6)
    if layout == "rooms":
        occ = maps.rooms(k_walls, (n, n), room=max(n // 8, 16), door=door)
    elif layout == "walls":
        occ = maps.passages(k_walls, (n, n), n=3, gap=door, vertical=True)
    else:
        raise ValueError(f"layout must be one of {LAYOUTS}, got {layout!r}")
    occ = np.array(occ)
    if clutter > 0:
        occ |= np.asarray(random_map(k_clutter, (n, n), clutter))
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    for r, c in query(n, layout):
        occ[r, c] = False
    return occ


def write_floor_plan(n: int, path: str, layout: str = "rooms", clutter: float = 0.0) -> None:
    """:func:`floor_plan` as a ROS map at ``path`` (5 cm cells; run in a child process)."""
    from jaxplan import maps

    maps.write_ros(path, floor_plan(n, layout, clutter), resolution=0.05, origin=(0.0, 0.0, 0.0))


def plan_command(path: str, n: int, layout: str, planner: str, *extra: str) -> list[str]:
    """The ``jaxplan plan`` command line of the :func:`query` on the map at ``path``."""
    (sr, sc), (gr, gc) = query(n, layout)
    exe = os.path.join(os.path.dirname(sys.executable), "jaxplan")
    return [
        exe,
        "plan",
        path,
        "--start",
        str(sr),
        str(sc),
        "--goal",
        str(gr),
        str(gc),
        "--planner",
        planner,
        *extra,
    ]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[256, 512, 1024, 2048, 4096])
    ap.add_argument("--planners", nargs="+", default=["astar", "apf", "hybrid"])
    ap.add_argument("--layouts", nargs="+", default=["rooms"], choices=LAYOUTS)
    ap.add_argument(
        "--clutter", type=float, nargs="+", default=[0.0], help="percent of the cells (default 0)"
    )
    ap.add_argument("--runs", nargs="+", default=["cold", "warm"], choices=("cold", "warm"))
    ap.add_argument("--out", default="runs/big_maps.json")
    ap.add_argument("--maps", default=None, help="folder for the maps (default: a temporary one)")
    ap.add_argument("--plot", nargs=2, metavar=("JSON", "PNG"), help="draw the peak memory of a results file")
    ap.add_argument("--table", metavar="JSON", help="print a results file as a Markdown table")
    add_options(ap, repeats=None)
    args = ap.parse_args(argv)
    if args.plot:
        plot(*args.plot)
        return 0
    if args.table:
        print(table(args.table))
        return 0
    rows = []
    started = checkout()
    here = os.path.dirname(os.path.abspath(__file__))
    # the floor plans are written in a child that imports this script as a module: this folder
    # first on its PYTHONPATH (the working folder stays, for a relative --maps)
    importable = dict(
        os.environ, PYTHONPATH=os.pathsep.join(filter(None, [here, os.environ.get("PYTHONPATH")]))
    )
    with tempfile.TemporaryDirectory() as tmp, Suite.from_args(args, "big_maps"):
        maps = args.maps or tmp
        for n in args.sizes:
            for layout in args.layouts:
                for pct in args.clutter:
                    name = f"plan{n}" if (layout, pct) == ("rooms", 0) else f"{layout}{n}-clutter{pct:g}"
                    path = os.path.join(maps, name + ".yaml")
                    if not os.path.exists(path):
                        code = f"import big_maps; big_maps.write_floor_plan({n}, {path!r}, {layout!r}, {pct / 100!r})"
                        subprocess.run([sys.executable, "-c", code], check=True, env=importable)
                    for planner in args.planners:
                        cache = os.path.join(tmp, f"cache-{name}-{planner}")
                        env = dict(os.environ, JAXPLAN_CACHE_DIR=cache)
                        env.pop("JAX_COMPILATION_CACHE_DIR", None)  # a test run's shared cache: not cold
                        for run in args.runs:
                            before = stored(cache)
                            r = measured(plan_command(path, n, layout, planner), env)
                            r.update(size=n, layout=layout, clutter_pct=pct, planner=planner, run=run)
                            r["stages_compiled"] = len(stored(cache) - before)
                            rows.append(r)
                            record(f"{name} {planner} {run}", [r["wall_s"]])  # the intermediary's clock
                            print(
                                f"{n:5d} {layout:5s} {pct:4g}% {planner:6s} {run}: rc={r['rc']}"
                                f" peak_rss={r['peak_rss_mib']:.0f} MiB wall={r['wall_s']:.1f}s"
                                f" plan={r['plan_s']}s compiled={r['stages_compiled']}"
                                f"  {r['signal'] or r['status']}",
                                flush=True,
                            )
    doc = {
        "machine": {
            "cpu": platform.processor() or platform.machine(),
            "cores": os.cpu_count(),
            "python": platform.python_version(),
        },
        "versions": json.loads(
            subprocess.run(
                [
                    sys.executable,
                    "-c",
                    "import json, jax, numpy; print(json.dumps({'jax': jax.__version__, 'numpy': numpy.__version__}))",
                ],
                capture_output=True,
                text=True,
                check=True,
            ).stdout
        ),
        "date": time.strftime("%Y-%m-%d %H:%M"),
        "checkout": {"start": started, "end": checkout()},  # others may commit while it runs
        "command": "python sweeps/big_maps.py " + " ".join(sys.argv[1:] if argv is None else argv),
        "rows": rows,
    }
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    with open(args.out, "w") as f:
        json.dump(doc, f, indent=1)
    bad = [r for r in rows if r["signal"] or r["peak_rss_mib"] > LIMIT_MIB]
    for r in bad:
        ended = r["signal"] or f"exit {r['rc']}"
        print(
            f"FAILED: {r['size']} {r['layout']} {r['clutter_pct']:g}% {r['planner']} {r['run']}:"
            f" {ended}, {r['peak_rss_mib']:.0f} MiB",
            file=sys.stderr,
        )
    return 1 if bad else 0


def checkout() -> dict | None:
    """The commit of the checkout that ran, and its files changed since (None outside git)."""
    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))  # the repository's root
    try:
        head = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True, check=True
        )
        dirty = subprocess.run(
            ["git", "status", "--short", "--untracked-files=no"],
            cwd=here,
            capture_output=True,
            text=True,
            check=True,
        )
    except (OSError, subprocess.CalledProcessError):
        return None
    return {"commit": head.stdout.strip(), "changed": dirty.stdout.split("\n")[:-1]}


def stored(cache: str) -> set[str]:
    """The compiled stages ``jaxplan plan`` keeps under its cache folder (``.bin`` files in an
    ``executables`` folder at any depth): a run that adds some compiled them (a warm run adds
    none unless jaxplan's files changed in between, which changes every stage's key)."""
    found = set()
    for here, _, names in os.walk(cache):
        if os.path.basename(here) == "executables":
            found.update(os.path.join(here, name) for name in names if name.endswith(".bin"))
    return found


def table(results: str) -> str:
    """The rows of a results file as a Markdown table: per map and planner, each run's exit
    status (or signal), status and peak RSS, and the wall times."""
    with open(results) as f:
        rows = json.load(f)["rows"]
    groups: dict = {}
    for r in rows:
        key = (r["size"], r.get("layout", "rooms"), r.get("clutter_pct", 0.0), r["planner"])
        groups.setdefault(key, {})[r["run"]] = r
    out = [
        "| side | layout | clutter | planner | exit | status | peak RSS, first / warm (MiB) |"
        " wall, first / warm (s) | stages compiled, first / warm |",
        "|---:|---|---:|---|---|---|---:|---:|---:|",
    ]
    for (n, layout, pct, planner), runs in groups.items():
        seq = [runs[k] for k in ("cold", "warm") if k in runs]
        exits = sorted({r["signal"] or str(r["rc"]) for r in seq})
        status = sorted({r["status"] if not r["signal"] else "-" for r in seq})
        out.append(
            f"| {n} | {layout} | {pct:g} % | {planner} | {', '.join(exits)} | {', '.join(status)} | "
            + " / ".join(f"{r['peak_rss_mib']:,.0f}" for r in seq)
            + " | "
            + " / ".join(f"{r['wall_s']:.1f}" for r in seq)
            + " | "
            + " / ".join(str(r.get("stages_compiled", "")) for r in seq)
            + " |"
        )
    return "\n".join(out)


def plot(results: str, out: str) -> None:
    """Peak RSS against the map's side, one line per planner (the run with the cache warm
    and the first, compiling, run; the largest over the maps of a side), the 2 GiB mark dotted."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with open(results) as f:
        rows = json.load(f)["rows"]
    fig, ax = plt.subplots(figsize=(5.5, 3.6), layout="constrained")
    colors = {"astar": "#1f77b4", "apf": "#2ca02c", "hybrid": "#d62728"}
    for planner, color in colors.items():
        for run, style in (("warm", "-o"), ("cold", ":s")):
            peak: dict[int, float] = {}  # the largest over the maps of a size
            for r in rows:
                if r["planner"] == planner and r["run"] == run:
                    peak[r["size"]] = max(peak.get(r["size"], 0.0), r["peak_rss_mib"])
            pts = sorted(peak.items())
            if pts:
                x, y = zip(*pts)
                label = f"{planner}" + (" (first run, compiling)" if run == "cold" else "")
                ax.plot(
                    x, y, style, color=color, label=label, ms=4, lw=1.2, alpha=1.0 if run == "warm" else 0.6
                )
    ax.axhline(2048, color="0.4", ls="--", lw=0.8)
    ax.text(256, 2048 * 1.05, "2 GiB", fontsize=7, color="0.3")
    ax.set_xscale("log", base=2)
    ax.set_xlabel("map side (cells); floor plan, query across it")
    ax.set_ylabel("peak RSS of jaxplan plan (MiB)")
    sizes = sorted({r["size"] for r in rows})
    ax.set_xticks(sizes, [str(s) for s in sizes])
    ax.set_ylim(0, max(2300, 1.1 * max(r["peak_rss_mib"] for r in rows)))
    ax.legend(fontsize=7, frameon=False, ncol=2)
    fig.savefig(out, dpi=150)


#: The intermediary of :func:`measured`: forks, execs the command in the child, waits for it
#: and writes its wait status, peak RSS (KiB) and wall time to the file ``argv[1]``. It runs
#: as ``python -I -S`` (about 5 MiB), and the child it forks starts from that small process.
_MEASURE = r"""
import os, sys, time
t0 = time.perf_counter()
pid = os.fork()
if pid == 0:
    try:
        os.execvp(sys.argv[2], sys.argv[2:])
    finally:
        os._exit(127)
_, status, usage = os.wait4(pid, 0)
with open(sys.argv[1], "w") as f:
    f.write(f"{status} {usage.ru_maxrss} {time.perf_counter() - t0}")
"""


def measured(cmd: list[str], env: dict) -> dict:
    """Run ``cmd`` once; its exit status (negative: the signal that ended it), its own peak
    RSS, its wall time, its first line of output and that status line's fields.

    The peak is not the ``ru_maxrss`` of a child of this process: on Linux a process keeps,
    across ``exec``, the high-water mark of the memory it was started from, so a child spawned
    from a large process (a pytest worker of 4 GiB) reports at least that (``python -c pass``
    spawned from a process holding 500 MiB: 525 MiB). The command runs under the small
    intermediary :data:`_MEASURE` instead, whose child starts from about 5 MiB: its peak is
    the larger of that and its own.
    """
    with tempfile.TemporaryFile() as fo, tempfile.TemporaryFile() as fe, tempfile.TemporaryDirectory() as tmp:
        report = os.path.join(tmp, "usage")
        subprocess.run(
            [sys.executable, "-I", "-S", "-c", _MEASURE, report, *cmd],
            stdout=fo,
            stderr=fe,
            env=env,
            check=True,
        )
        with open(report) as f:
            status, maxrss_kib, wall = f.read().split()
        fo.seek(0)
        fe.seek(0)
        out, err = fo.read().decode(), fe.read().decode()
    rc = os.waitstatus_to_exitcode(int(status))
    line = out.strip().splitlines()[0] if out.strip() else ""
    fields = dict(kv.split("=", 1) for kv in line.split() if "=" in kv)
    return {
        "rc": rc,
        "signal": signal.Signals(-rc).name if rc < 0 else None,
        "peak_rss_mib": int(maxrss_kib) / 1024,
        "wall_s": round(float(wall), 2),
        "plan_s": fields.get("time", "").rstrip("s"),
        "status": fields.get("status", err.strip().splitlines()[-1] if err.strip() else ""),
        "steps": fields.get("steps"),
        "line": line,
    }


if __name__ == "__main__":
    sys.exit(main())
