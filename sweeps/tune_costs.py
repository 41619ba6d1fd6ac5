"""Tuning on cost maps: does ranking by the integrated cost find gains whose runs cost less?

On one family of cost maps (random clutter, every cell costing ``1 + cost_scale`` x nav2's
inflation layer around the obstacles, :data:`jaxplan.tune.COST_OPTIONS`), the same training,
validation and test problems (:func:`jaxplan.tune.problem_sets`) are tuned twice with the same
method and budget:

* ``length``: ``objective="length"`` and the surrogate without its cost term (``w_cost=0``):
  the tuning of binary maps, blind to the costs except for the plan it follows;
* ``cost``: ``objective="cost"`` (equal success rates ranked by the mean integrated cost of the
  executed trajectories) and the surrogate's excess-cost term (``w_cost``).

Both, and Table 3, then run on the held-out test maps (:func:`jaxplan.tune.evaluate`):
success with Wilson 95 % intervals, McNemar's exact test of the two tuned sets, and on the
problems all three solved the mean length and integrated cost with the paired difference
``cost - length`` tuned (mean and its 95 % interval, and the share of maps where the cost-tuned
run costs less), and how far each executed trajectory's integrated cost lies above that of the
plan it followed (what a local cost force could at most recover without leaving the plan's
corridor).

``python sweeps/tune_costs.py --out runs/tune_costs`` writes ``summary.md``,
``results.json`` and ``costs.png`` (the paired differences and one test map's two runs over
its cost layer).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time

import numpy as np


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--size", type=int, default=32)
    ap.add_argument("--density", type=float, default=0.15)
    ap.add_argument(
        "--costs", default='{"cost_scale": 8.0, "inflation_radius": 4.0}', help="TuneSettings.costs (JSON)"
    )
    ap.add_argument("--planner", default="hybrid", help="hybrid (the fusion, default) or apf")
    ap.add_argument(
        "--method", default="surrogate", help="the tuning method of both runs (jaxplan tune --method)"
    )
    ap.add_argument("--train-maps", type=int, default=256)
    ap.add_argument("--val-maps", type=int, default=64)
    ap.add_argument("--test-maps", type=int, default=512)
    ap.add_argument("--steps", type=int, default=60)
    ap.add_argument("--w-cost", type=float, default=1.0)
    ap.add_argument("--max-steps", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--quick", action="store_true", help="16 x 16 maps, a few of each (the test suite's mode)"
    )
    args = ap.parse_args(argv)

    import jax

    from jaxplan import apf, metrics, tune
    from jaxplan.status import Status

    if args.quick:
        args.size, args.train_maps, args.val_maps, args.test_maps, args.steps = 12, 16, 8, 16, 4
        args.max_steps = 600
    costs = json.loads(args.costs)
    base = tune.TuneSettings(
        planner=args.planner,
        size=args.size,
        density=args.density,
        seed=args.seed,
        n_train=args.train_maps,
        n_val=args.val_maps,
        steps=args.steps,
        eval_every=max(1, min(10, args.steps // 2)),
        batch=min(16, args.train_maps),
        max_steps=args.max_steps,
        costs=costs,
    )
    runs = {
        "length": base._replace(objective="length", surrogate=base.surrogate._replace(w_cost=0.0)),
        "cost": base._replace(objective="cost", surrogate=base.surrogate._replace(w_cost=args.w_cost)),
    }
    for s in runs.values():
        tune.check_settings(s)
    os.makedirs(args.out, exist_ok=True)
    t0 = time.perf_counter()
    train, val, test, key = tune.problem_sets(base, args.test_maps)
    t_problems = time.perf_counter() - t0
    budget = tune.default_budget(base, int(val.occ.shape[0]))
    gains, walls = {"table3": apf.default_params()}, {}
    for name, s in runs.items():
        t1 = time.perf_counter()
        res = tune.run_method(args.method, key, train, val, s, budget=budget, progress=False)
        gains[name], walls[name] = res.params, time.perf_counter() - t1
    config = tune.hybrid_config(base)
    evs = {k: tune.evaluate(test, p, planner=args.planner, config=config) for k, p in gains.items()}
    ok = {k: e["status"] == Status.OK for k, e in evs.items()}
    common = ok["table3"] & ok["length"] & ok["cost"]
    both = ok["length"] & ok["cost"]
    n = int(test.occ.shape[0])
    rows = {}
    for k, e in evs.items():
        lo, hi = metrics.wilson_interval(int(ok[k].sum()), n)
        rows[k] = dict(
            success=int(ok[k].sum()),
            rate=float(ok[k].mean()),
            ci95=[lo, hi],
            length=float(np.mean(e["length"][common])) if common.any() else math.nan,
            cost=float(np.mean(e["cost"][common])) if common.any() else math.nan,
            gains={g: float(getattr(gains[k], g)) for g in base.names()},
        )
    diff = evs["cost"]["cost"][both].astype(np.float64) - evs["length"]["cost"][both]
    rel = diff / evs["length"]["cost"][both]
    m, lo, hi = metrics.mean_interval(diff)
    rm, rlo, rhi = metrics.mean_interval(rel)
    paired = dict(
        n=int(both.sum()),
        cost_diff=[m, lo, hi],
        rel_diff=[rm, rlo, rhi],
        cheaper=float((diff < 0).mean()) if diff.size else math.nan,
        length_diff=metrics.mean_interval(
            evs["cost"]["length"][both].astype(np.float64) - evs["length"]["length"][both]
        ),
        mcnemar_p=metrics.mcnemar_p(ok["cost"], ok["length"]),
    )
    # the room a local cost force would have: the executed runs' cost above their plans'
    planned = np.asarray(
        jax.jit(jax.vmap(metrics.trajectory_cost))(test.cost, test.plan.traj_points, test.plan.n_traj),
        np.float64,
    )
    excess = {k: metrics.mean_interval(e["cost"][ok[k]] / planned[ok[k]] - 1.0) for k, e in evs.items()}
    doc = dict(
        planned_excess=excess,
        settings={k: s.to_json() for k, s in runs.items()},
        method=args.method,
        budget=budget,
        n_test=n,
        n_common=int(common.sum()),
        rows=rows,
        paired=paired,
        wall_s=dict(problems=t_problems, **walls, total=time.perf_counter() - t0),
    )
    with open(os.path.join(args.out, "results.json"), "w") as fh:
        json.dump(doc, fh, indent=1)
    opts = base.cost_options()
    lines = [
        f"# Tuning on cost maps: {args.size} x {args.size} clutter {args.density:g}, cells 1 + "
        f"{opts['cost_scale']:g} x inflation (radius {opts['inflation_radius']:g}, decay {opts['inflation_decay']:g})",
        "",
        f"Method {args.method} for both runs (budget {budget} rollouts), {int(train.occ.shape[0])} training / "
        f"{int(val.occ.shape[0])} validation / {n} test problems (solvable), rollout cap {args.max_steps}.",
        "",
        "| gains | success [95 % CI] | length | integrated cost | tuned gains | tuning wall |",
        "|---|---|---:|---:|---|---:|",
    ]
    for k, r in rows.items():
        g = ", ".join(f"{a} {v:.3g}" for a, v in r["gains"].items())
        lines.append(
            f"| {k} | {r['rate']:.3f} [{r['ci95'][0]:.3f}, {r['ci95'][1]:.3f}] | {r['length']:.2f} | "
            f"{r['cost']:.2f} | {g} | {walls.get(k, 0.0):.0f} s |"
        )
    lines += [
        "",
        f"Length and integrated cost: means over the {int(common.sum())} test problems all three solved.",
        f"Paired on the {paired['n']} problems both tuned sets solved: integrated cost, cost-tuned minus "
        f"length-tuned, {m:+.3f} [{lo:+.3f}, {hi:+.3f}] ({100 * rm:+.2f} % [{100 * rlo:+.2f}, {100 * rhi:+.2f}]); "
        f"the cost-tuned run is cheaper on {100 * paired['cheaper']:.1f} % of them; length "
        f"{paired['length_diff'][0]:+.3f} [{paired['length_diff'][1]:+.3f}, {paired['length_diff'][2]:+.3f}]. "
        f"McNemar (success, cost vs length tuned): p = {paired['mcnemar_p']:.3g}.",
        "",
        (
            "Executed integrated cost above the followed plan's"
            if args.planner == "hybrid"
            else "Executed integrated cost above the fusion's plan for the same problem"
        )
        + " (successful runs, mean and 95 % interval): "
        + "; ".join(
            f"{k} {100 * v[0]:+.2f} % [{100 * v[1]:+.2f}, {100 * v[2]:+.2f}]" for k, v in excess.items()
        )
        + ".",
    ]
    with open(os.path.join(args.out, "summary.md"), "w") as fh:
        fh.write("\n".join(lines) + "\n")
    plot(args.out, test, gains, evs, both, base)
    print("\n".join(lines))
    return 0


def plot(out, test, gains, evs, both, settings):
    """``costs.png``: the paired cost differences, and the two tuned runs on the test map where
    they differ most, over its cost layer."""
    import jax
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from jaxplan import apf, hybrid
    from jaxplan.tune import real_rollout

    diff = evs["cost"]["cost"].astype(np.float64) - evs["length"]["cost"]
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4.4))
    rel = (diff / evs["length"]["cost"])[both]
    a.hist(100 * rel, bins=40, color="tab:blue")
    a.axvline(0, color="k", lw=0.8)
    a.set_xlabel("integrated cost, cost-tuned vs length-tuned (%)")
    a.set_ylabel("test problems (both solved)")
    a.set_title(f"paired difference, mean {100 * rel.mean():+.2f} %" if rel.size else "no common success")
    idx = np.nonzero(both)[0]
    if idx.size:
        i = int(idx[np.argmax(np.abs(diff[both]))])
        c = np.asarray(test.cost[i], np.float64)
        im = b.imshow(np.where(np.isfinite(c), c, np.nan), cmap="Blues", vmin=1.0, origin="upper")
        b.imshow(np.where(np.isfinite(c), np.nan, 1.0), cmap="gray_r", vmin=0, vmax=1, origin="upper")
        fig.colorbar(im, ax=b, fraction=0.046, pad=0.02, label="cell cost (lethal: black)")
        cfg = hybrid.HybridConfig(apf=apf.APFConfig(max_steps=settings.max_steps, record="full"))
        plan = jax.tree.map(lambda x: x[i], test.plan)
        for k, color in (("length", "tab:orange"), ("cost", "tab:red")):
            args = (test.occ[i], test.start[i], test.goal[i], plan, test.moving_ends[i], test.moving_speed[i])
            ro, _ = real_rollout(*args, gains[k], planner=settings.planner, config=cfg, cost=test.cost[i])
            pts = np.asarray(ro.traj)[: int(ro.n_points)]
            b.plot(
                pts[:, 1],
                pts[:, 0],
                color=color,
                lw=1.8 if k == "length" else 1.2,
                ls="-" if k == "length" else "--",
                label=f"{k}-tuned: cost {float(evs[k]['cost'][i]):.1f}",
            )
        s, g = np.asarray(test.start[i]), np.asarray(test.goal[i])
        b.plot(s[1], s[0], "o", color="white", mec="k")
        b.plot(g[1], g[0], "*", color="white", mec="k", ms=12)
        b.legend(loc="upper center", bbox_to_anchor=(0.5, -0.02), fontsize=8, ncol=2, frameon=False)
        b.set_title(f"test problem {i}: the largest difference")
        b.set_xticks([])
        b.set_yticks([])
    fig.tight_layout()
    fig.savefig(os.path.join(out, "costs.png"), dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    raise SystemExit(main())
