"""Peak memory and time of `jaxplan plan` on floor plans from 256 to 4096 cells a side.

Each map is a ROS map_server map (5 cm cells): rooms an eighth of the side wide behind
one-cell walls, one door per wall segment (jaxplan.maps.structured.rooms), the border walled.
The query runs from (n/16, n/16) to (n - n/16 - 1, n - n/16 - 1), across the whole plan.
Every planner runs twice per map in a fresh process: first with an empty compilation cache,
then again with the cache the first run wrote. The peak RSS of each process is its own
(:func:`measured`: read through a small intermediary process, so it holds wherever this
script runs, a large pytest worker included).

    python sweeps/big_maps.py --out runs/big_maps.json [--sizes 256 512 ...] [--planners ...]
    python sweeps/big_maps.py --plot runs/big_maps.json docs/figures/big_maps.png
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


def write_floor_plan(n: int, path: str) -> None:
    """The floor plan of side ``n`` as a ROS map at ``path`` (run in a child process)."""
    import jax
    import numpy as np

    from jaxplan.maps import files, structured

    occ = np.array(structured.rooms(jax.random.key(3), (n, n), room=max(n // 8, 16), door=max(n // 40, 6)))
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    files.write_ros(path, occ, resolution=0.05, origin=(0.0, 0.0, 0.0))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[256, 512, 1024, 2048, 4096])
    ap.add_argument("--planners", nargs="+", default=["astar", "apf", "hybrid"])
    ap.add_argument("--out", default="runs/big_maps.json")
    ap.add_argument("--maps", default=None, help="folder for the maps (default: a temporary one)")
    ap.add_argument("--plot", nargs=2, metavar=("JSON", "PNG"), help="draw the peak memory of a results file")
    args = ap.parse_args(argv)
    if args.plot:
        plot(*args.plot)
        return 0
    exe = os.path.join(os.path.dirname(sys.executable), "jaxplan")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        maps = args.maps or tmp
        for n in args.sizes:
            path = os.path.join(maps, f"plan{n}.yaml")
            if not os.path.exists(path):
                code = f"import sys; sys.path.insert(0, {os.path.dirname(os.path.abspath(__file__))!r}); "
                code += f"import big_maps; big_maps.write_floor_plan({n}, {path!r})"
                subprocess.run([sys.executable, "-c", code], check=True)
            s, g = n // 16, n - n // 16 - 1
            for planner in args.planners:
                cache = os.path.join(tmp, f"cache-{n}-{planner}")
                env = dict(os.environ, JAXPLAN_CACHE_DIR=cache)
                cmd = [
                    exe,
                    "plan",
                    path,
                    "--start",
                    str(s),
                    str(s),
                    "--goal",
                    str(g),
                    str(g),
                    "--planner",
                    planner,
                ]
                for run in ("cold", "warm"):
                    r = measured(cmd, env)
                    r.update(size=n, planner=planner, run=run)
                    rows.append(r)
                    print(
                        f"{n:5d} {planner:6s} {run}: rc={r['rc']} peak_rss={r['peak_rss_mib']:.0f} MiB "
                        f"wall={r['wall_s']:.1f}s plan={r['plan_s']}s  {r['status']}",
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
        "rows": rows,
    }
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    with open(args.out, "w") as f:
        json.dump(doc, f, indent=1)
    return 0


def plot(results: str, out: str) -> None:
    """Peak RSS against the map's side, one line per planner (the run with the cache warm
    and the first, compiling, run), the 2 GiB mark dotted."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with open(results) as f:
        rows = json.load(f)["rows"]
    fig, ax = plt.subplots(figsize=(5.5, 3.6), layout="constrained")
    colors = {"astar": "#1f77b4", "apf": "#2ca02c", "hybrid": "#d62728"}
    for planner, color in colors.items():
        for run, style in (("warm", "-o"), ("cold", ":s")):
            pts = sorted(
                (r["size"], r["peak_rss_mib"]) for r in rows if r["planner"] == planner and r["run"] == run
            )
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
    RSS, its wall time, and the status line's fields.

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
    }


if __name__ == "__main__":
    sys.exit(main())
