"""The installed wheel against the editable install, on the sweep benchmark (docs/benchmarks/2026-12-17-wheel.md).

    python tests/package/check_wheel.py --keep build/wheel-check       # builds the wheel, venvs
    .venv/bin/python sweeps/wheel_bench.py --wheel-python build/wheel-check/venv-newest/bin/python

Both interpreters run the same work in fresh processes, alternating (editable, wheel, wheel,
editable, ...) so that drift of the machine falls on both alike: ``run_sweep`` of the hybrid over
4 w x 4 k_att x 4 k_rep x 4 rho0 on 1,000 random 20 x 20 maps (sweeps/sweep_bench.py's first
sweep) with the rollout and search backends ``auto`` (native on a CPU). Reported per
interpreter: the median sweep time after compilation, the median compile time, and the ratio
wheel / editable. ``--json PATH`` writes the sweep times as one pyperf file
(jaxplan_experiments.timing), the machine and versions as its metadata. Each child runs from a temporary folder, so it imports the jaxplan its own
interpreter has installed; the kernels each one loaded are printed.
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys

from sweep_bench import FULL_GRID, bench_sweep, machine, save_json

from jaxplan_experiments import timing

WHICH = "import jaxplan, jaxplan.native as n; print(jaxplan.__file__); print(n.availability()[1])"


def where(python: str) -> list[str]:
    out = subprocess.run([python, "-c", WHICH], capture_output=True, text=True, check=True, cwd="/")
    return out.stdout.split("\n")[:2]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--wheel-python", required=True, help="interpreter of a venv holding the installed wheel")
    ap.add_argument("--editable-python", default=sys.executable, help="default: this interpreter")
    timing.add_options(ap, repeats=3, aliases=("--rounds",))
    ap.add_argument("--maps", type=int, default=1000)
    ap.add_argument("--out", default=None, help="write the results as JSON here")
    args = ap.parse_args(argv)
    pythons = {"editable": os.path.abspath(args.editable_python), "wheel": os.path.abspath(args.wheel_python)}
    res = {
        "machine": machine(),
        "command": " ".join(sys.argv),
        "python": platform.python_version(),
        "installs": {k: where(v) for k, v in pythons.items()},
        "runs": {k: [] for k in pythons},
    }
    for k, (pkg, lib) in res["installs"].items():
        print(f"{k}: {pkg} with {lib}", flush=True)
    suite = timing.Suite.from_args(args, "wheel_bench").__enter__()
    for r in range(args.repeats):
        order = ("editable", "wheel") if r % 2 == 0 else ("wheel", "editable")
        for k in order:
            s = bench_sweep(args.maps, 20, FULL_GRID, backend="auto", python=pythons[k])
            res["runs"][k].append({"run_s": s["run_s"], "compile_s": s.get("compile_s")})
            print(f"round {r + 1} {k:9s} sweep {s['run_s']:.2f} s  compile {s.get('compile_s')}", flush=True)
    # the sweeps' own run_s (after compilation, one fresh process each)
    med = {k: timing.record(f"sweep {k}", [x["run_s"] for x in v]).median for k, v in res["runs"].items()}
    res["median_run_s"] = med
    res["ratio_wheel_over_editable"] = med["wheel"] / med["editable"]
    res["load_average_end"] = os.getloadavg()
    print(
        f"median sweep: editable {med['editable']:.2f} s, wheel {med['wheel']:.2f} s, "
        f"wheel / editable {res['ratio_wheel_over_editable']:.3f}"
    )
    suite.__exit__(None, None, None)
    if args.out:
        save_json(args.out, res)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
