"""The tuning methods at equal budget on map families: Table 3, the grid (through the sweep
runner), random search, the evolution strategy, the optax surrogate and the surrogate
followed by the evolution strategy, each tested on the same held-out maps.

    python sweeps/tune_methods.py --out runs/tune_methods --families maze,clutter@0.35
    python sweeps/tune_methods.py --methods "" --gains general --out runs/presets  # presets only
    python sweeps/tune_methods.py --quick --out /tmp/q      # a small mode (tests)
    python sweeps/tune_methods.py --out runs/families --families passages-64,maze-64 \
        --train-maps 128 --val-maps 64 --test-maps 128 --generalise random --plot figures/g.png

A family is a name of :data:`jaxplan.tune.FAMILIES` (64 x 64 generator settings) or a generator
of :data:`jaxplan.tune.GENERATORS`, with ``@DENSITY`` for clutter (at ``--size``).
``--generalise METHOD`` tests the gains METHOD found on each family on the test maps of every
family (a generalisation matrix in ``results.json`` and ``summary.md``); ``--plot PNG`` draws
it as a heatmap (``--plot`` alone, with ``--from-results``, redraws it from ``results.json``).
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
import numpy as np

from jaxplan import apf, presets, tune
from jaxplan.status import Status
from jaxplan.tune import max_steps_arg, run_method

METHODS = ("surrogate", "grid", "random", "es", "surrogate+es")


def family_settings(family: str, args) -> tune.TuneSettings:
    kw = {}
    if args.train_maps:
        kw["n_train"] = args.train_maps
    if args.val_maps:
        kw["n_val"] = args.val_maps
    if args.horizon or args.surrogate_moving:
        horizon = {"horizon": args.horizon} if args.horizon else {}
        kw["surrogate"] = tune.DEFAULT_SURROGATE._replace(**horizon, moving=args.surrogate_moving)
    if args.max_steps is not None:
        kw["max_steps"] = args.max_steps
    if args.quick:
        kw |= dict(
            n_train=16, n_val=8, steps=4, batch=4, eval_every=2, surrogate=tune.SurrogateConfig(horizon=40)
        )
    if family in tune.FAMILIES:
        kw = {"size": 16} | kw if args.quick else kw
        return tune.family_settings(family, **kw)
    gen, _, dens = family.partition("@")
    return tune.TuneSettings(generator=gen, size=args.size, density=float(dens) if dens else 0.2, **kw)


def run_family(family: str, args, out_dir: str) -> dict:
    s = family_settings(family, args)
    t0 = time.perf_counter()
    methods = [m for m in args.methods.split(",") if m]
    if methods:
        train, val, test, key = tune.problem_sets(s, args.test_maps)
        s = tune.resolve_max_steps(s, train, val, test)
        budget = args.budget or tune.default_budget(s, int(val.occ.shape[0]))
    else:  # gain sets only: the test maps alone
        test, budget = tune.make_problems(s, "test", args.test_maps), 0
        s = tune.resolve_max_steps(s, test)
    rows = {"table3": {"params": apf.default_params(), "rollouts": 0, "wall_s": 0.0}}
    for name in [g for g in args.gains.split(",") if g]:
        label = os.path.basename(os.path.dirname(name)) if os.path.isfile(name) else name
        rows[label] = {"params": presets.load(name).apf, "rollouts": 0, "wall_s": 0.0}
    grid = {"k_rep": [5.0, 20.0]} if args.quick else None
    for m in methods:
        if m == "grid" and s.moving:  # the sweep runner has no moving obstacles
            g = tune.grid_rollouts(s, train, grid=grid, n_maps=args.grid_maps)
            rows[m] = {"params": g["params"], "rollouts": g["rollouts"], "wall_s": g["wall_s"]}
            continue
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
    params_of[family] = {k: v["params"] for k, v in rows.items()}
    tests_of[family] = (test, s)
    cmp = tune.compare(test, {k: v["params"] for k, v in rows.items()}, s)
    out = {"family": family, "n_test": int(test.occ.shape[0]), "n_common": cmp["n_common"], "budget": budget}
    out["settings"] = {k: v for k, v in s.to_json().items() if k != "surrogate"}
    # the step cap's ceiling: test maps whose trajectory points fit in max_steps steps of step_apf
    reach = float(s.max_steps) * float(apf.default_params().step_apf)
    out["cap_cells"] = reach
    out["within_cap"] = int((np.asarray(test.plan.traj_length) <= reach).sum())
    out["n_train"], out["n_val"] = (int(train.occ.shape[0]), int(val.occ.shape[0])) if methods else (0, 0)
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


params_of: dict = {}  # family -> method -> APFParams (this run's)
tests_of: dict = {}  # family -> (test problems, settings)


def generalise(method: str, fams: list[str]) -> dict:
    """The gains ``method`` found on each family, on the test maps of every family: ``rate[i][j]``
    (tuned on ``fams[i]``, tested on ``fams[j]``), its Wilson interval and ``n``."""
    rate, ci, n = [], [], []
    for f in fams:
        p = params_of[f][method]
        row_r, row_c, row_n = [], [], []
        for g in fams:
            test, s = tests_of[g]
            ev = tune.evaluate(test, p, planner=s.planner, config=tune.hybrid_config(s))
            sm = tune.summarize(ev)
            row_r.append(sm["rate"])
            row_c.append(sm["ci95"])
            row_n.append(sm["n"])
        rate.append(row_r)
        ci.append(row_c)
        n.append(row_n)
    return {"method": method, "families": fams, "rate": rate, "ci95": ci, "n": n}


def plot_generalisation(gen: dict, path: str) -> None:
    """A heatmap of :func:`generalise`'s matrix, every cell labelled with its success."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fams, r = gen["families"], np.asarray(gen["rate"], float)
    k = len(fams)
    fig, ax = plt.subplots(figsize=(1.3 * k + 3.2, 1.0 * k + 2.0), dpi=150)
    im = ax.imshow(r, vmin=0.0, vmax=1.0, cmap="viridis")
    for i in range(k):
        for j in range(k):
            lo, hi = gen["ci95"][i][j]
            ax.text(
                j,
                i,
                f"{r[i, j]:.2f}\n[{lo:.2f}, {hi:.2f}]",
                ha="center",
                va="center",
                fontsize=8,
                color="black" if r[i, j] > 0.6 else "white",
                fontweight="bold" if i == j else "normal",
            )
    ax.set_xticks(range(k), fams, rotation=30, ha="right")
    ax.set_yticks(range(k), fams)
    ax.set_xlabel("tested on (held-out test maps)")
    ax.set_ylabel(f"tuned on ({gen['method']})")
    ax.set_title(
        "Success of gains tuned on one family, tested on each\n(95 % Wilson interval; diagonal bold)"
    )
    fig.colorbar(im, ax=ax, fraction=0.046, pad=0.04, label="success rate")
    fig.tight_layout()
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    fig.savefig(path)
    plt.close(fig)


def gen_table(gen: dict) -> list[str]:
    fams = gen["families"]
    lines = [
        f"## Generalisation: gains of {gen['method']} tuned on each family (rows), tested on each (columns)",
        "",
        "| tuned on \\ tested on | " + " | ".join(fams) + " |",
        "|---" * (len(fams) + 1) + "|",
    ]
    for i, f in enumerate(fams):
        cells = [
            f"{gen['rate'][i][j]:.3f} [{gen['ci95'][i][j][0]:.3f}, {gen['ci95'][i][j][1]:.3f}]"
            for j in range(len(fams))
        ]
        lines.append(f"| {f} | " + " | ".join(cells) + " |")
    return lines + [""]


def num(x: float) -> str:
    """Two decimals, or "-" for a mean over no problem."""
    return "-" if x != x else f"{x:.2f}"


def table(results: list[dict]) -> list[str]:
    lines = []
    for res in results:
        lines += [
            f"## {res['family']}: {res['n_test']} solvable test maps"
            + (f", budget {res['budget']} rollouts" if res["budget"] else "")
            + (
                f"; {res['within_cap']} with a trajectory within the step cap ({res['cap_cells']:g} cells)"
                if "within_cap" in res
                else ""
            ),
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
    ap.add_argument("--train-maps", type=int, default=0, help="training maps drawn (0: the settings' 256)")
    ap.add_argument("--val-maps", type=int, default=0, help="validation maps drawn (0: the settings' 128)")
    ap.add_argument("--horizon", type=int, default=0, help="surrogate steps (0: the settings' 400)")
    ap.add_argument(
        "--surrogate-moving",
        action="store_true",
        help="the surrogate sees the moving obstacles (SurrogateConfig.moving)",
    )
    ap.add_argument(
        "--max-steps",
        type=max_steps_arg,
        default=None,
        help="rollout cap: N, or auto (derived from the maps; the FAMILIES' default; others: 1500)",
    )
    ap.add_argument("--generalise", default="", help="a method whose gains are tested on every family")
    ap.add_argument("--plot", default="", help="PNG of the generalisation heatmap")
    ap.add_argument(
        "--from-results", action="store_true", help="only redraw --plot from OUT/results.json's matrix"
    )
    ap.add_argument("--quick", action="store_true", help="tiny maps and runs (the tests' mode)")
    args = ap.parse_args(argv)
    if args.from_results:
        with open(os.path.join(args.out, "generalisation.json")) as fh:
            plot_generalisation(json.load(fh), args.plot)
        return 0
    if args.quick:
        args.size, args.test_maps, args.grid_maps = 10, 8, 4
    os.makedirs(args.out, exist_ok=True)
    results, gen = [], None
    fams = [f.strip() for f in args.families.split(",")]
    if args.generalise and args.generalise not in [m for m in args.methods.split(",") if m]:
        ap.error(f"--generalise {args.generalise} is not among --methods")
    for fam in fams:
        results.append(run_family(fam, args, args.out))
        head = [
            "# Tuning methods at equal budget",
            "",
            f"jax {jax.__version__} on {jax.default_backend()}; size {args.size} (the FAMILIES: 64), seed 0 (train / validation / "
            "test splits of jaxplan.tune.SPLIT_OFFSETS). Success with its Wilson 95 % interval on the held-out "
            "test maps; the grid spends its cells x training maps, every other method at most the budget "
            "(validation included). Wall times include compilation and the machine's load.",
            "",
        ]
        if fam == fams[-1] and args.generalise:
            t0 = time.perf_counter()
            gen = generalise(args.generalise, fams)
            gen["wall_s"] = time.perf_counter() - t0
            with open(os.path.join(args.out, "generalisation.json"), "w") as fh:
                json.dump(gen, fh, indent=1)
            if args.plot:
                plot_generalisation(gen, args.plot)
        with open(os.path.join(args.out, "summary.md"), "w") as fh:
            fh.write("\n".join(head + table(results) + (gen_table(gen) if gen else [])) + "\n")
        with open(os.path.join(args.out, "results.json"), "w") as fh:
            json.dump(results, fh, indent=1, default=float)
    print("\n".join(table(results) + (gen_table(gen) if gen else [])))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
