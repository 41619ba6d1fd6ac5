"""The start-up of `jaxplan plan`: a first run with empty caches, then runs that find them.

Each run is a fresh process (`jaxplan plan sample:arena --start 3 3 --goal 40 40`, every
planner), timed from its start to its exit; the planner's own time is the `time=` the command
prints. Also timed in fresh processes: `python -c "import jax"` and `import jaxplan.cli`, the
part of every run that no cache removes. The load average is recorded before and after: time
it on a quiet machine.

    python sweeps/startup.py --out runs/startup.json [--runs 5] [--planners hybrid ...]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time

from big_maps import measured
from sweep_bench import save_run

QUERY = ["sample:arena", "--start", "3", "3", "--goal", "40", "40"]


def _import_wall(code: str, runs: int) -> list[float]:
    out = []
    for _ in range(runs):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", code], check=True)
        out.append(round(time.perf_counter() - t0, 3))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5, help="runs after the first (default 5)")
    ap.add_argument("--planners", nargs="+", default=["astar", "apf", "hybrid"])
    ap.add_argument("--out", default="runs/startup.json")
    args = ap.parse_args(argv)
    exe = os.path.join(os.path.dirname(sys.executable), "jaxplan")
    load_before = os.getloadavg()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for planner in args.planners:
            env = dict(os.environ, JAXPLAN_CACHE_DIR=os.path.join(tmp, planner))
            env.pop("JAX_COMPILATION_CACHE_DIR", None)
            cmd = [exe, "plan", *QUERY, "--planner", planner]
            for i in range(args.runs + 1):
                r = measured(cmd, env)
                r.update(planner=planner, run="first" if i == 0 else "later")
                rows.append(r)
                print(
                    f"{planner:6s} {r['run']:5s} wall={r['wall_s']:.2f}s plan={r['plan_s']}s {r['status']}",
                    flush=True,
                )
    imports = {
        "import jax": _import_wall("import jax", args.runs),
        "import jaxplan.cli": _import_wall("import jaxplan.cli", args.runs),
    }
    summary = {}
    for planner in args.planners:
        later = [r for r in rows if r["planner"] == planner and r["run"] == "later"]
        summary[planner] = {
            "first_wall_s": next(
                r["wall_s"] for r in rows if r["planner"] == planner and r["run"] == "first"
            ),
            "later_wall_median_s": statistics.median(r["wall_s"] for r in later),
            "later_plan_median_s": statistics.median(float(r["plan_s"]) for r in later),
            "later_peak_rss_mib": max(r["peak_rss_mib"] for r in later),
        }
    for name, walls in imports.items():
        print(f"{name}: median {statistics.median(walls):.2f}s {walls}")
    for planner, s in summary.items():
        print(planner, s)
    import ml_dtypes
    import numpy

    versions = {"numpy": numpy.__version__, "ml_dtypes": ml_dtypes.__version__}
    save_run(args.out, load_before, versions=versions, rows=rows, imports=imports, summary=summary)
    return 0


if __name__ == "__main__":
    sys.exit(main())
