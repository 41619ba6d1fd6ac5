"""The dynamic window follower against another version of itself: same results, and the time.

The other version is ``jaxplan/baselines/_dwa.py`` of a git revision (``--rev``, default
``main``), loaded as a separate module beside this checkout's; everything else is this
checkout's code. Three commands:

* ``check``: every field of every :class:`jaxplan.baselines.DWAResult` of both versions,
  compared bit for bit on random problems with and without moving obstacles, single runs and
  batches, ``record`` on and off, several configurations;
* ``sweep``: one ``jaxplan sweep --kind dwa`` run of one version (``--code old`` or ``new``)
  in this process, printing its seconds (compiling apart) as one JSON line;
* ``ab``: alternating rounds of ``sweep`` for the two versions (each a fresh subprocess),
  the load average with each, the medians, and the rows of the two versions' results compared
  column by column.

Example (the sweep of docs/benchmarks/2026-12-25-baselines.md, 5 rounds)::

    python sweeps/dwa_ab.py ab --rounds 5 --maps 100 \\
        --param heading=0.5,1,1.5,2 --param clearance=0.1,0.2,0.3,0.5 --out runs/dwa_ab
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def old_module(rev: str):
    """``jaxplan/baselines/_dwa.py`` of git revision ``rev`` as the module ``_dwa_old``."""
    src = subprocess.run(
        ["git", "-C", ROOT, "show", f"{rev}:jaxplan/baselines/_dwa.py"],
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    folder = tempfile.mkdtemp(prefix="dwa_old_")
    path = os.path.join(folder, "_dwa_old.py")
    with open(path, "w") as f:
        f.write(src)
    spec = importlib.util.spec_from_file_location("_dwa_old", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules["_dwa_old"] = mod
    spec.loader.exec_module(mod)
    return mod


def loadavg() -> str:
    with open("/proc/loadavg") as f:
        return " ".join(f.read().split()[:3])


# --------------------------------------------------------------------------------------
# check: DWAResult bit for bit
# --------------------------------------------------------------------------------------


def _problems(seed, n, size, density, n_moving):
    import jax
    import numpy as np

    from jaxplan.maps import random_problems

    occ, s, g = (np.asarray(x) for x in random_problems(jax.random.key(seed), n, (size, size), density))
    rng = np.random.default_rng(seed + 1)
    a = rng.uniform(0, size - 1, (n, n_moving, 2))
    b = rng.uniform(0, size - 1, (n, n_moving, 2))
    me = np.stack([a, b], axis=2).astype(np.float32)
    ms = rng.uniform(0.2, 0.8, (n, n_moving)).astype(np.float32)
    return occ, s, g, me, ms


def check(args) -> int:
    import jax
    import jax.numpy as jnp
    import numpy as np

    import jaxplan.baselines as new
    from jaxplan.baselines import DWAConfig, dwa_defaults

    old = old_module(args.rev)
    configs = [
        DWAConfig(max_steps=250, n_v=3, n_omega=5, sim_steps=6),
        DWAConfig(max_steps=400),
        DWAConfig(max_steps=300, record=False, clear_cap=1.5),
        DWAConfig(max_steps=300, clear_cap=3.0, robot_radius=0.5),
    ]
    n_bad = n_leaves = 0
    for ci, cfg in enumerate(configs):
        for n_moving in (0, 2):
            occ, s, g, me, ms = _problems(args.seed + ci, args.n, args.size, args.density, n_moving)
            k = args.n
            p = jax.tree.map(lambda x, k=k: jnp.broadcast_to(x, (k,)), dwa_defaults())
            p = p._replace(
                heading=jnp.asarray(np.linspace(0.5, 2.0, k), jnp.float32),
                clearance=jnp.asarray(np.linspace(0.1, 0.5, k)[::-1], jnp.float32),
                v_max=jnp.asarray(np.where(np.arange(k) % 3 == 0, 2.0, 1.0), jnp.float32),
            )
            outs = []
            for mod in (old, new):
                batch = jax.jit(
                    jax.vmap(lambda o, a, b, q, e, v, m=mod, c=cfg: m.dwa_rollout(o, a, b, q, e, v, config=c))
                )
                one = jax.jit(
                    lambda o, a, b, q, e, v, m=mod, c=cfg: m.dwa_rollout(o, a, b, q, e, v, config=c)
                )
                rb = batch(occ, s, g, p, me, ms)
                r1 = [
                    one(occ[i], s[i], g[i], jax.tree.map(lambda x, i=i: x[i], p), me[i], ms[i])
                    for i in range(3)
                ]
                outs.append((rb, r1))
            (ob, o1), (nb, n1) = outs
            pairs = [(ob, nb)] + list(zip(o1, n1))
            for a, b in pairs:
                for (path, x), y in zip(jax.tree_util.tree_leaves_with_path(a), jax.tree.leaves(b)):
                    x, y = np.asarray(x), np.asarray(y)
                    n_leaves += 1
                    same = x.shape == y.shape and x.dtype == y.dtype and x.tobytes() == y.tobytes()
                    if not same:
                        n_bad += 1
                        print(f"config {ci}, {n_moving} moving: {jax.tree_util.keystr(path)} differs")
            steps = np.asarray(nb.rollout.steps)
            print(f"config {ci}, {n_moving} moving: {k} runs, steps {steps.min()}-{steps.max()}, compared")
    print(f"{n_leaves} leaves compared, {n_bad} differ")
    return int(n_bad > 0)


# --------------------------------------------------------------------------------------
# sweep / ab: the time of `jaxplan sweep --kind dwa`
# --------------------------------------------------------------------------------------


def _sweep_argv(args, out: str) -> list[str]:
    argv = [
        "--kind",
        "dwa",
        "--maps",
        str(args.maps),
        "--size",
        str(args.size),
        "--density",
        str(args.density),
    ]
    for p in args.param:
        argv += ["--param", p]
    return argv + ["--out", out, "--no-progress"]


def sweep(args) -> int:
    from jaxplan.sweep import _kinds, run_sweep, write_csv
    from jaxplan.sweep._command import build_parser, spec_from_args

    if args.code == "old":
        old = old_module(args.rev)
        _kinds._BASELINE["dwa"] = (*_kinds._BASELINE["dwa"][:3], old.dwa_rollout)
        _kinds.KINDS["dwa"] = _kinds._baseline_kind("dwa")
    ap = build_parser()
    spec = spec_from_args(ap, ap.parse_args(_sweep_argv(args, args.out)))
    before = loadavg()
    t0 = time.perf_counter()
    summary = run_sweep(spec, args.out, progress=False, load=False)
    wall = time.perf_counter() - t0
    write_csv(args.out, os.path.join(args.out, "results.csv"))
    row = {
        "code": args.code,
        "runs": summary["runs"],
        "run_s": summary["run_s"],
        "compile_s": summary["compile_s"],
        "wall_s": wall,
        "load_before": before,
        "load_after": loadavg(),
    }
    print(json.dumps(row))
    return 0


def _compare_rows(a: str, b: str) -> str:
    import numpy as np
    import pandas as pd

    x, y = pd.read_csv(a, dtype=str, keep_default_na=False), pd.read_csv(b, dtype=str, keep_default_na=False)
    if list(x.columns) != list(y.columns) or len(x) != len(y):
        return f"different shapes: {x.shape} vs {y.shape}"
    bad = [c for c in x.columns if not np.array_equal(x[c].to_numpy(), y[c].to_numpy())]
    return f"{len(x)} rows x {len(x.columns)} columns: " + (f"columns differ: {bad}" if bad else "identical")


def ab(args) -> int:
    rows = []
    outs = {}
    for r in range(args.rounds):
        for code in ("old", "new") if r % 2 == 0 else ("new", "old"):
            out = os.path.join(args.out, f"{code}_{r}")
            subprocess.run(["rm", "-rf", out], check=True)
            cmd = [sys.executable, os.path.abspath(__file__), "sweep", "--code", code, "--rev", args.rev]
            cmd += ["--maps", str(args.maps), "--size", str(args.size), "--density", str(args.density)]
            cmd += [f"--param={p}" for p in args.param] + ["--out", out]
            res = subprocess.run(cmd, capture_output=True, text=True)
            if res.returncode:
                sys.exit(f"{' '.join(cmd)} failed:\n{res.stderr}")
            row = json.loads(res.stdout.strip().splitlines()[-1])
            row["round"] = r
            rows.append(row)
            outs.setdefault(code, out)
            print(json.dumps(row), flush=True)
    for code in ("old", "new"):
        times = [x["run_s"] for x in rows if x["code"] == code]
        runs = rows[0]["runs"]
        med = statistics.median(times)
        print(
            f"{code}: median {med:.2f} s after compiling ({runs / med:.0f} runs/s), rounds {[round(t, 2) for t in times]}"
        )
    old_t = statistics.median(x["run_s"] for x in rows if x["code"] == "old")
    new_t = statistics.median(x["run_s"] for x in rows if x["code"] == "new")
    print(f"speed-up {old_t / new_t:.1f}x")
    print(
        "rows:",
        _compare_rows(os.path.join(outs["old"], "results.csv"), os.path.join(outs["new"], "results.csv")),
    )
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    c = sub.add_parser("check", help="DWAResult of both versions, bit for bit")
    c.add_argument("--rev", default="main", help="git revision of the other version")
    c.add_argument("--n", type=int, default=12, help="problems per case")
    c.add_argument("--size", type=int, default=16)
    c.add_argument("--density", type=float, default=0.2)
    c.add_argument("--seed", type=int, default=0)
    for name in ("sweep", "ab"):
        s = sub.add_parser(name, help="one sweep of one version" if name == "sweep" else "alternating rounds")
        s.add_argument("--rev", default="main", help="git revision of the other (old) version")
        s.add_argument("--maps", type=int, default=100)
        s.add_argument("--size", type=int, default=32)
        s.add_argument("--density", type=float, default=0.2)
        s.add_argument("--param", action="append", default=[], help="as jaxplan sweep's --param")
        s.add_argument("--out", required=True, help="output folder")
        if name == "sweep":
            s.add_argument("--code", choices=("old", "new"), required=True)
        else:
            s.add_argument("--rounds", type=int, default=5)
    args = ap.parse_args(argv)
    return {"check": check, "sweep": sweep, "ab": ab}[args.cmd](args)


if __name__ == "__main__":
    sys.exit(main())
