"""Eager calls as a notebook makes them: the first `apf.rollout` on concrete inputs, a second
one with other gains, the first `hybrid_plan`; wall time and the programs XLA compiled.

Each run is a fresh process (no compilation cache). `--compare DIR` also times another jaxplan
source tree (e.g. an older commit checked out with `git worktree add DIR REV`, its native
library copied or built into `DIR/jaxplan/native/`), the runs of both interleaved. The load
average is recorded before and after: time it on a quiet machine.

    python sweeps/eager_calls.py --out runs/eager_calls.json [--runs 5] [--compare DIR] [--json PATH]

The three wall times of each child (one fresh process per value) go to the timing suite
(jaxplan_experiments.timing; ``--json`` writes them as a pyperf file).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys

from sweep_bench import save_run

from jaxplan_experiments import timing

# the child: the three calls, timed, with JAX's compile log counted
CHILD = r"""
import io, json, logging, sys, time
if sys.argv[1]:  # another source tree, the working folder (first on the path of python -c)
    sys.meta_path = [m for m in sys.meta_path if "ScikitBuild" not in type(m).__name__]
import jax
import numpy as np

log = io.StringIO()
handler = logging.StreamHandler(log)
logging.getLogger("jax").addHandler(handler)
logging.getLogger("jax").setLevel(logging.WARNING)
jax.config.update("jax_log_compiles", True)
from jaxplan import apf, hybrid

def compiles():
    return log.getvalue().count("Finished XLA compilation")

occ = np.zeros((9, 9), bool)
cfg = apf.APFConfig(max_steps=200)
out = {"jaxplan": hybrid.__file__}
t0 = time.perf_counter()
int(apf.rollout(occ, np.array([4, 2]), np.array([4, 6]), apf.default_params(), config=cfg).steps)
out["first_rollout_s"], out["first_rollout_compiles"] = time.perf_counter() - t0, compiles()
t0 = time.perf_counter()
int(apf.rollout(occ, np.array([3, 2]), np.array([4, 6]), apf.default_params(k_rep=5.0), config=cfg).steps)
out["second_rollout_s"], n = time.perf_counter() - t0, compiles()
out["second_rollout_compiles"] = n - out["first_rollout_compiles"]
t0 = time.perf_counter()
int(hybrid.hybrid_plan(occ, (4, 2), (4, 6), hybrid.default_params(), config=hybrid.HybridConfig(apf=cfg)).status)
out["first_hybrid_s"], out["first_hybrid_compiles"] = time.perf_counter() - t0, compiles() - n
print(json.dumps(out))
"""

FIELDS = ("first_rollout_s", "second_rollout_s", "first_hybrid_s")
COUNTS = ("first_rollout_compiles", "second_rollout_compiles", "first_hybrid_compiles")


def run_once(src: str) -> dict:
    env = dict(os.environ)
    for name in ("JAX_COMPILATION_CACHE_DIR", "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"):
        env.pop(name, None)
    # another tree runs from its own root: python -c puts the working folder first on the path
    out = subprocess.run(
        [sys.executable, "-c", CHILD, src],
        check=True,
        capture_output=True,
        text=True,
        env=env,
        cwd=src or None,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    timing.add_options(ap, repeats=5, aliases=("--runs",))
    ap.add_argument("--compare", default=None, help="another jaxplan source tree to time beside")
    ap.add_argument("--out", default="runs/eager_calls.json")
    args = ap.parse_args(argv)
    sources = {"this": ""}
    if args.compare:
        sources["compare"] = os.path.abspath(args.compare)
    load_before = os.getloadavg()
    rows = []

    def run(name, src):
        r = run_once(src)
        r.update(source=name, run=len(rows) // len(sources))
        rows.append(r)
        print(name, {k: round(r[k], 3) for k in FIELDS}, {k: r[k] for k in COUNTS}, flush=True)

    calls = {name: (lambda name=name, src=src: run(name, src)) for name, src in sources.items()}
    summary = {}
    with timing.Suite.from_args(args, "eager_calls"):
        # interleaved: a drifting load hits both alike (the parent's clock: each whole child)
        timing.interleave({f"{n} process": c for n, c in calls.items()}, repeats=args.repeats, warmups=0)
        for name in sources:
            mine = [r for r in rows if r["source"] == name]
            med = {k: timing.record(f"{name} {k}", [r[k] for r in mine]).median for k in FIELDS}
            summary[name] = {**med, **{k: statistics.median(r[k] for r in mine) for k in COUNTS}}
            summary[name]["jaxplan"] = mine[0]["jaxplan"]
            print(name, summary[name])
    save_run(args.out, load_before, sources=sources, rows=rows, summary=summary)
    return 0


if __name__ == "__main__":
    sys.exit(main())
