"""The start-up of `jaxplan plan`: a first run with empty caches, then runs that find them.

Each run is a fresh process (`jaxplan plan sample:arena --start 3 3 --goal 40 40`, every
planner), timed from its start to its exit; the planner's own time is the `time=` the command
prints. Also timed in fresh processes: `python -c "import jax"` and `import jaxplan.cli`, the
part of every run that no cache removes. The load average is recorded before and after: time
it on a quiet machine.

    python sweeps/startup.py --out runs/startup.json [--runs 5] [--planners hybrid ...] [--json PATH]

The walls go to the timing suite (jaxplan_experiments.timing; ``--json`` writes the pyperf file,
the first run of each planner as its warm-up value).
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile

from big_maps import measured
from sweep_bench import save_run

from jaxplan_experiments import timing

QUERY = ["sample:arena", "--start", "3", "3", "--goal", "40", "40"]


def _import_wall(code: str, runs: int) -> list[float]:
    call = lambda: subprocess.run([sys.executable, "-c", code], check=True)  # noqa: E731
    return [round(t, 3) for t in timing.measure(call, name=code, repeats=runs, warmups=0).values]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    timing.add_options(ap, repeats=5, aliases=("--runs",))
    ap.add_argument("--planners", nargs="+", default=["astar", "apf", "hybrid"])
    ap.add_argument("--out", default="runs/startup.json")
    args = ap.parse_args(argv)
    exe = os.path.join(os.path.dirname(sys.executable), "jaxplan")
    load_before = os.getloadavg()
    rows = []
    suite = timing.Suite.from_args(args, "startup").__enter__()
    with tempfile.TemporaryDirectory() as tmp:
        for planner in args.planners:
            env = dict(os.environ, JAXPLAN_CACHE_DIR=os.path.join(tmp, planner))
            env.pop("JAX_COMPILATION_CACHE_DIR", None)
            cmd = [exe, "plan", *QUERY, "--planner", planner]
            for i in range(args.repeats + 1):
                r = measured(cmd, env)
                r.update(planner=planner, run="first" if i == 0 else "later")
                rows.append(r)
                print(
                    f"{planner:6s} {r['run']:5s} wall={r['wall_s']:.2f}s plan={r['plan_s']}s {r['status']}",
                    flush=True,
                )
    imports = {
        "import jax": _import_wall("import jax", args.repeats),
        "import jaxplan.cli": _import_wall("import jaxplan.cli", args.repeats),
    }
    summary = {}
    for planner in args.planners:
        later = [r for r in rows if r["planner"] == planner and r["run"] == "later"]
        first = next(r["wall_s"] for r in rows if r["planner"] == planner and r["run"] == "first")
        wall = timing.record(
            f"jaxplan plan --planner {planner}", [r["wall_s"] for r in later], warmups=[first]
        )
        plan = timing.record(f"{planner} time=", [float(r["plan_s"]) for r in later])
        summary[planner] = {
            "first_wall_s": first,
            "later_wall_median_s": wall.median,
            "later_plan_median_s": plan.median,
            "later_peak_rss_mib": max(r["peak_rss_mib"] for r in later),
        }
    for name, walls in imports.items():
        print(f"{name}: median {statistics.median(walls):.2f}s {walls}")
    for planner, s in summary.items():
        print(planner, s)
    suite.__exit__(None, None, None)
    import ml_dtypes
    import numpy

    versions = {"numpy": numpy.__version__, "ml_dtypes": ml_dtypes.__version__}
    save_run(args.out, load_before, versions=versions, rows=rows, imports=imports, summary=summary)
    return 0


if __name__ == "__main__":
    sys.exit(main())
