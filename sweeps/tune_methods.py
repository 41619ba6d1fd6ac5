"""The tuning methods at equal budget on map families: Table 3, the grid (through the sweep
runner), random search, the evolution strategy, the optax surrogate and the surrogate
followed by the evolution strategy, each tested on the same held-out maps.

    python sweeps/tune_methods.py --out runs/tune_methods --families maze,clutter@0.35
    python sweeps/tune_methods.py --methods "" --gains general --out runs/presets  # presets only
    python sweeps/tune_methods.py --quick --out /tmp/q      # a small mode (tests)

A family is a generator of :data:`jaxplan.tune.GENERATORS`, with ``@DENSITY`` for clutter.
Every method but the grid gets the same budget of rollouts (``--budget``, default
:func:`jaxplan.tune.default_budget`: the most the surrogate may spend); the grid spends its
cells x maps. Writes ``summary.md`` (success with its Wilson 95 % interval, mean length and
clearance over the problems every method solved, rollouts, wall time) and ``results.json``.
Wall times include compilation and depend on the machine's load; the budget is the rollouts.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import jax

from jaxplan import apf, presets, tune
from jaxplan.status import Status
from jaxplan.tune.pipeline import run_method

METHODS = ("surrogate", "grid", "random", "es", "surrogate+es")


def family_settings(family: str, size: int, quick: bool) -> tune.TuneSettings:
    gen, _, dens = family.partition("@")
    kw = dict(generator=gen, size=size, density=float(dens) if dens else 0.2)
    if quick:
        kw |= dict(
            n_train=16, n_val=8, steps=4, batch=4, eval_every=2, surrogate=tune.SurrogateConfig(horizon=40)
        )
    return tune.TuneSettings(**kw)


def run_family(family: str, args, out_dir: str) -> dict:
    s = family_settings(family, args.size, args.quick)
    t0 = time.perf_counter()
    methods = [m for m in args.methods.split(",") if m]
    if methods:
        train, val, test, key = tune.problem_sets(s, args.test_maps)
        budget = args.budget or tune.default_budget(s, int(val.occ.shape[0]))
    else:  # gain sets only: the test maps alone
        test, budget = tune.make_problems(s, "test", args.test_maps), 0
    rows = {"table3": {"params": apf.default_params(), "rollouts": 0, "wall_s": 0.0}}
    for name in [g for g in args.gains.split(",") if g]:
        label = os.path.basename(os.path.dirname(name)) if os.path.isfile(name) else name
        rows[label] = {"params": presets.load(name).apf, "rollouts": 0, "wall_s": 0.0}
    grid = {"k_rep": [5.0, 20.0]} if args.quick else None
    for m in methods:
        if m == "grid":
            g = tune.grid_baseline(
                s,
                train,
                os.path.join(out_dir, f"grid_{family}"),
                grid=grid,
                n_maps=args.grid_maps,
                progress=False,
            )
            rows[m] = {"params": g["params"], "rollouts": g["rollouts"], "wall_s": g["wall_s"]}
            continue
        r = run_method(m, key, train, val, s, budget=budget, progress=False)
        rows[m] = {"params": r.params, "rollouts": r.rollouts["total"], "wall_s": r.wall_s}
    cmp = tune.compare(test, {k: v["params"] for k, v in rows.items()}, s)
    out = {"family": family, "n_test": int(test.occ.shape[0]), "n_common": cmp["n_common"], "budget": budget}
    out["methods"] = {
        k: {
            "summary": cmp["summary"][k],
            "common": cmp["common"][k],
            "rollouts": v["rollouts"],
            "wall_s": v["wall_s"],
            "gains": {n: float(getattr(v["params"], n)) for n in s.names()},
            "ok": [bool(x) for x in cmp["status"][k] == Status.OK],
        }
        for k, v in rows.items()
    }
    out["wall_s"] = time.perf_counter() - t0
    return out


def num(x: float) -> str:
    """Two decimals, or "-" for a mean over no problem."""
    return "-" if x != x else f"{x:.2f}"


def table(results: list[dict]) -> list[str]:
    lines = []
    for res in results:
        lines += [
            f"## {res['family']}: {res['n_test']} solvable test maps"
            + (f", budget {res['budget']} rollouts" if res["budget"] else ""),
            "",
            "| method | success [95 % CI] | stalled | collisions | length* | min clearance* | rollouts | wall (s) |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for k, m in res["methods"].items():
            s, c = m["summary"], m["common"]
            lines.append(
                f"| {k} | {tune.fmt_rate(s)} | {s['stalled']} | {s['collisions']} | {num(c['length'])} | "
                f"{num(c['min_clear_static'])} | {m['rollouts']} | {m['wall_s']:.1f} |"
            )
        lines += ["", f"\\* over the {res['n_common']} test maps every method solved.", ""]
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--families", default="maze,clutter@0.35")
    ap.add_argument("--size", type=int, default=32)
    ap.add_argument("--test-maps", type=int, default=256)
    ap.add_argument("--grid-maps", type=int, default=128)
    ap.add_argument("--budget", type=int, default=None)
    ap.add_argument("--methods", default=",".join(METHODS), help="comma-separated (empty: none)")
    ap.add_argument(
        "--gains", default="", help="more gain sets to test, comma-separated: presets or params.json files"
    )
    ap.add_argument("--quick", action="store_true", help="tiny maps and runs (the tests' mode)")
    args = ap.parse_args(argv)
    if args.quick:
        args.size, args.test_maps, args.grid_maps = 10, 8, 4
    os.makedirs(args.out, exist_ok=True)
    results = []
    for fam in args.families.split(","):
        results.append(run_family(fam.strip(), args, args.out))
        head = [
            "# Tuning methods at equal budget",
            "",
            f"jax {jax.__version__} on {jax.default_backend()}; size {args.size}, seed 0 (train / validation / "
            "test splits of jaxplan.tune.SPLIT_OFFSETS). Success with its Wilson 95 % interval on the held-out "
            "test maps; the grid spends its cells x training maps, every other method at most the budget "
            "(validation included). Wall times include compilation and the machine's load.",
            "",
        ]
        with open(os.path.join(args.out, "summary.md"), "w") as fh:
            fh.write("\n".join(head + table(results)) + "\n")
        with open(os.path.join(args.out, "results.json"), "w") as fh:
            json.dump(results, fh, indent=1, default=float)
    print("\n".join(table(results)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
