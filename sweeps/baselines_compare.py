"""Fusion against the baselines on the tuning benchmark families: success with intervals,
paired tests on the same maps, time per problem.

Planners, each on the same solvable problems of a family (:func:`jaxplan.tune.make_problems`,
the test split: maps ``2 * 10^6 + i`` of the sweep runner's draw, their moving obstacles
from :func:`jaxplan.maps.moving`):

* ``fusion``: :func:`jaxplan.hybrid.follow` on the stored plans (:func:`jaxplan.tune.evaluate`);
* ``apf``: APF alone (:func:`jaxplan.hybrid.apf_plan`);
* ``astar+classic``: the raw A* cells as trajectory points (no closing, pruning or
  smoothing) followed with the classic repulsion (eq. 17);
* ``replan``: A* with replanning (:func:`jaxplan.baselines.replan_rollout`), at the
  fusion's step and speed;
* ``dwa``: the dynamic window follower (:func:`jaxplan.baselines.dwa_rollout`), top speed the
  fusion's.

The fusion, APF alone and A* + classic APF run with each preset of ``--presets`` (default
``table3,general``: the paper's Table 3 gains and the tuned ``general`` preset,
:mod:`jaxplan.presets`); the baselines with their own defaults at the fusion's speed. With
``--tune N`` every planner is also tuned the same way: the best of a grid of 36 cells
(:data:`TUNE_GRID`, most successes on ``N`` maps of the family's train split), the "(tuned)"
rows. Each family's rollout cap is the tuning's (:func:`jaxplan.tune.resolve_max_steps`,
from the longest plan at the fusion's step); the dynamic window gets the same travel time
(``cap * step_apf / dt`` periods). The paired test on the same maps is McNemar's exact test
(two-sided binomial on the discordant pairs) of each planner against the reference fusion:
the tuned one with ``--tune``, else the one with the last preset.

``python sweeps/baselines_compare.py --maps 10000 --out OUT`` writes ``OUT/summary.md``,
``OUT/results.json`` and ``OUT/success.png``; ``--quick`` runs 16 x 16 versions of two
families on a few maps (the test suite's small mode).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time

import jax
import jax.numpy as jnp
import numpy as np

from jaxplan import baselines, hybrid, metrics, presets, tune
from jaxplan import path as jpath
from jaxplan.status import Status

FAMILIES = (
    "moving-64",
    "moving-slow-64",
    "moving-clutter25-64",
    "moving-rooms-64",
    "moving-passages-64",
    "clutter25-64",
)
APF_PLANNERS = ("fusion", "apf", "astar+classic")
BASELINES = ("replan", "dwa")
CHUNK = 256


def _chunked(fn, arrays, n, *extra):
    """``fn(*arrays[chunk], *extra)`` over chunks of the leading axis, as NumPy dicts."""
    parts, size = [], min(CHUNK, n)
    for lo in range(0, n, size):
        idx = np.minimum(np.arange(lo, lo + size), n - 1)
        out = fn(*jax.tree.map(lambda a, i=idx: a[i], tuple(arrays)), *extra)
        parts.append({k: np.asarray(v)[: min(size, n - lo)] for k, v in out.items()})
    return {k: np.concatenate([q[k] for q in parts]) for k in parts[0]}


def _classic_follow(cfg: hybrid.HybridConfig):
    """A* + classic APF: the plan's A* cells as trajectory points, eq. 17 repulsion;
    ``fn(occ, start, goal, plan, moving_ends, moving_speed, params)`` batched over the problems."""
    classic = cfg._replace(apf=cfg.apf._replace(improved=False))

    def one(o, s, g, pl, me, ms, params):
        t_cap = pl.traj_points.shape[0]
        cells = jpath.fill_tail(pl.search_path.astype(jnp.float32), pl.search_path_len)
        pts = jnp.concatenate([cells, jnp.broadcast_to(cells[-1], (max(t_cap - cells.shape[0], 0), 2))])[
            :t_cap
        ]
        plain = pl._replace(traj_points=pts, n_traj=jnp.minimum(pl.search_path_len, t_cap))
        ro = hybrid.follow(o, s, g, plain, params, me, ms, config=classic)
        return dict(status=hybrid.plan_status(plain, ro.status), steps=ro.steps, length=ro.length)

    return jax.jit(jax.vmap(one, in_axes=(0,) * 6 + (None,)))


def _baseline(kind: str, cfg):
    """``fn(occ, start, goal, moving_ends, moving_speed, params)`` of a baseline, batched over
    the problems (the parameters shared: every grid point reuses the compiled program)."""
    run = baselines.replan_rollout if kind == "replan" else baselines.dwa_rollout

    def one(o, s, g, me, ms, p):
        r = run(o, s, g, p, me, ms, config=cfg)
        return dict(status=r.status, steps=r.rollout.steps, length=r.rollout.length)

    return jax.jit(jax.vmap(one, in_axes=(0, 0, 0, 0, 0, None)))


#: the grids every planner is tuned on (``--tune``), 36 cells each: every combination, the best
#: success on the train split wins (ties: the first); the APF planners' cells replace those
#: gains of Table 3
TUNE_GRID = {
    "fusion": {
        "k_att": [20.0, 40.0, 80.0],
        "k_rep": [2.5, 5.0, 10.0],
        "rho0": [1.0, 2.0],
        "k_att_tra": [3.0, 12.0],
    },
    "apf": {"k_att": [10.0, 20.0, 40.0, 80.0], "k_rep": [2.5, 5.0, 10.0], "rho0": [0.5, 1.0, 2.0]},
    "astar+classic": {
        "k_att": [20.0, 40.0, 80.0],
        "k_rep": [2.5, 5.0, 10.0],
        "rho0": [1.0, 2.0],
        "k_att_tra": [3.0, 12.0],
    },
    "replan": {
        "k": [5.0, 20.0, 80.0],
        "margin": [0.5, 1.0, 2.0],
        "horizon": [0.0, 1.0],
        "ahead": [5.0, 20.0],
    },
    "dwa": {
        "heading": [0.5, 1.0, 2.0],
        "clearance": [0.1, 0.2, 0.5],
        "velocity": [0.1, 0.3, 0.6],
        "lookahead": [1.0, 2.0],
    },
}


def tune_grid(kind: str, status_of, base) -> tuple[object, float]:
    """The best grid point of :data:`TUNE_GRID` (``status_of(params)``: the planner's statuses
    on the train problems): ``(params, rate)``."""
    import itertools

    grid = TUNE_GRID[kind]
    best, best_rate = base, -1.0
    for values in itertools.product(*grid.values()):
        p = base._replace(**{k: np.float32(v) for k, v in zip(grid, values)})
        rate = float(np.mean(status_of(p) == Status.OK))
        if rate > best_rate:
            best, best_rate = p, rate
    return best, best_rate


def _runner(planner: str, fns: dict, cfg, pb):
    """``params -> {status, steps, length}`` of ``planner`` on the problems ``pb``."""
    n = int(pb.occ.shape[0])
    if planner in ("fusion", "apf"):
        return lambda p: tune.evaluate(pb, p, planner="hybrid" if planner == "fusion" else "apf", config=cfg)
    if planner == "astar+classic":
        arrays = (pb.occ, pb.start, pb.goal, pb.plan, pb.moving_ends, pb.moving_speed)
        return lambda p: _chunked(fns[planner], arrays, n, p)
    # the baselines' chunks hold problems of similar plan length (a chunk runs until its
    # longest run ends); every run's result is its own, so only the time changes
    order = np.argsort(np.asarray(pb.plan.traj_length), kind="stable")
    back = np.argsort(order)
    arrays = tuple(
        jnp.asarray(x)[order] for x in (pb.occ, pb.start, pb.goal, pb.moving_ends, pb.moving_speed)
    )
    return lambda p: {k: v[back] for k, v in _chunked(fns[planner], arrays, n, p).items()}


def run_family(name: str, n_maps: int, presets_used: dict, quick: bool, n_tune: int = 0) -> dict:
    over = (
        dict(size=16, moving={"n": 3, "min_len": 3, "max_len": 6, "speed": (0.5, 1.0), "clear": 3.0})
        if quick
        else {}
    )
    if quick and "moving" not in name:
        over.pop("moving")
    settings = tune.family_settings(name, **over)
    pb = tune.make_problems(settings, "test", n_maps)
    settings = tune.resolve_max_steps(settings, pb)
    cfg = tune.hybrid_config(settings)
    n = int(pb.occ.shape[0])
    a = hybrid.default_params().apf  # the speed, step and goal tolerance (every preset's)
    replan_p = baselines.replan_defaults(
        step=float(a.step_apf), robot_speed=float(a.robot_speed), goal_tol=float(a.goal_tol)
    )
    dwa_p = baselines.dwa_defaults(v_max=float(a.robot_speed))
    travel = settings.max_steps * float(a.step_apf) / float(a.robot_speed)  # time units
    rcfg = baselines.ReplanConfig(max_steps=settings.max_steps, record=False)
    dcfg = baselines.DWAConfig(max_steps=int(math.ceil(travel / float(dwa_p.dt))), record=False)
    fns = {
        "replan": _baseline("replan", rcfg),
        "dwa": _baseline("dwa", dcfg),
        "astar+classic": _classic_follow(cfg),
    }
    chosen = {"replan": replan_p, "dwa": dwa_p}
    tuned = {}
    if n_tune:  # every planner's gains from a grid of 36 cells on the train split (not the test maps)
        train = tune.make_problems(settings, "train", n_tune)
        for kind in (*APF_PLANNERS, *BASELINES):
            t0 = time.perf_counter()
            run = _runner(kind, fns, cfg, train)
            chosen[kind], rate = tune_grid(kind, lambda p, r=run: r(p)["status"], chosen.get(kind, a))
            values = {k: float(getattr(chosen[kind], k)) for k in TUNE_GRID[kind]}
            tuned[kind] = dict(params=values, train_rate=rate, seconds=time.perf_counter() - t0)
    out, times = {}, {}
    runs = [(f"{pl} ({pre})", pl, p.apf) for pre, p in presets_used.items() for pl in APF_PLANNERS]
    if n_tune:
        runs += [(f"{pl} (tuned)", pl, chosen[pl]) for pl in APF_PLANNERS]
    runs += [(f"{pl} (tuned)" if n_tune else pl, pl, chosen[pl]) for pl in BASELINES]
    for label, planner, gains in runs:
        t0 = time.perf_counter()
        ev = _runner(planner, fns, cfg, pb)(gains)
        times[label] = time.perf_counter() - t0  # compile included (one program per planner)
        out[label] = {k: np.asarray(ev[k]) for k in ("status", "steps", "length")}
    reference = "fusion (tuned)" if n_tune else f"fusion ({list(presets_used)[-1]})"
    fusion_ok = out[reference]["status"] == Status.OK
    rows = {}
    for planner, ev in out.items():
        st = ev["status"]
        ok = st == Status.OK
        lo, hi = metrics.wilson_interval(int(ok.sum()), n)
        both = ok & fusion_ok
        rows[planner] = dict(
            n=n,
            success=int(ok.sum()),
            rate=float(ok.mean()),
            ci95=[lo, hi],
            collisions=int((st == Status.COLLISION).sum()),
            stalled=int((st == Status.STALLED).sum()),
            out_of_steps=int((st == Status.OUT_OF_STEPS).sum()),
            wins_vs_fusion=int((ok & ~fusion_ok).sum()),
            losses_vs_fusion=int((~ok & fusion_ok).sum()),
            p_vs_fusion=metrics.mcnemar_p(ok, fusion_ok) if planner != reference else float("nan"),
            length_both=float(ev["length"][both].mean()) if both.any() else float("nan"),
            seconds=times[planner],
            ms_per_problem=1e3 * times[planner] / n,
        )
    return dict(
        family=name,
        reference=reference,
        max_steps=settings.max_steps,
        dwa_periods=dcfg.max_steps,
        tuned=tuned,
        planners=rows,
    )


def _table(res: dict) -> list[str]:
    ref = res["reference"]
    lines = [
        f"### {res['family']} ({res['planners'][ref]['n']} solvable maps, cap {res['max_steps']} steps)",
        "",
        f"| planner | success | 95 % interval | collisions | stalls | out of steps | wins / losses vs {ref} | McNemar p | length (both solved) | ms / problem (under load, compile included) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for planner, r in res["planners"].items():
        p = "-" if planner == ref else f"{r['p_vs_fusion']:.2g}"
        wl = "-" if planner == ref else f"{r['wins_vs_fusion']} / {r['losses_vs_fusion']}"
        lines.append(
            f"| {planner} | {r['rate']:.3f} | {r['ci95'][0]:.3f}-{r['ci95'][1]:.3f} | {r['collisions']} | "
            f"{r['stalled']} | {r['out_of_steps']} | {wl} | {p} | {r['length_both']:.2f} | {r['ms_per_problem']:.2f} |"
        )
    for kind, t in res.get("tuned", {}).items():
        values = ", ".join(f"{k}={v:g}" for k, v in t["params"].items())
        lines.append(f"{kind} tuned on the train split: {values} (train success {t['train_rate']:.3f}).")
    return lines + [""]


def _figure(results: list[dict], path: str) -> None:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(2 + 1.6 * len(results), 3.2))
    ax = fig.add_subplot()
    labels = list(results[0]["planners"])
    width = 0.8 / len(labels)
    for j, planner in enumerate(labels):
        x = np.arange(len(results)) + (j - (len(labels) - 1) / 2) * width
        r = [res["planners"][planner] for res in results]
        rate = np.array([v["rate"] for v in r])
        err = np.clip(
            [[v["rate"] - v["ci95"][0] for v in r], [v["ci95"][1] - v["rate"] for v in r]], 0.0, None
        )
        ax.bar(x, rate, width, yerr=err, capsize=2, label=planner)
    ax.set_xticks(np.arange(len(results)), [res["family"] for res in results], rotation=20, fontsize=7)
    ax.set_ylabel("success (95 % interval)")
    ax.set_ylim(0, 1.05)
    ax.legend(fontsize=6, ncol=4, loc="upper center", bbox_to_anchor=(0.5, 1.15), frameon=False)
    fig.savefig(path, dpi=150, bbox_inches="tight")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--maps", type=int, default=10000, help="maps drawn per family (the unsolvable dropped)")
    ap.add_argument("--families", default=",".join(FAMILIES), help="comma-separated tune.FAMILIES names")
    ap.add_argument(
        "--presets",
        default="table3,general",
        help="comma-separated gains of the fusion and the APFs (jaxplan.presets.load); the last is the reference",
    )
    ap.add_argument("--out", required=True)
    ap.add_argument(
        "--tune",
        type=int,
        default=0,
        help="train maps per family for every planner's grid of 36 cells (0: the presets for the fusion and "
        "the APFs, the baselines' defaults)",
    )
    ap.add_argument("--quick", action="store_true", help="16 x 16 versions of two families, 12 maps")
    args = ap.parse_args(argv)
    fams = ["moving-64", "clutter25-64"] if args.quick else args.families.split(",")
    n_maps = 12 if args.quick else args.maps
    used = {name: presets.load(name) for name in args.presets.split(",")}
    os.makedirs(args.out, exist_ok=True)
    results = [run_family(f, n_maps, used, args.quick, args.tune) for f in fams]
    lines = [
        "# Fusion against the baselines",
        "",
        f"Presets {', '.join(f'`{p}`' for p in used)} for the fusion and the APFs"
        + (
            "; every planner also grid-tuned on the train split, 36 cells each (see below). "
            if args.tune
            else "; the baselines at their defaults. "
        )
        + f"Devices: {jax.devices()}; jax {jax.__version__}. Times include each planner's compilation "
        "and were taken on whatever else the machine ran.",
        "",
    ]
    for res in results:
        lines += _table(res)
    with open(os.path.join(args.out, "summary.md"), "w") as fh:
        fh.write("\n".join(lines))
    with open(os.path.join(args.out, "results.json"), "w") as fh:
        json.dump(results, fh, indent=1)
    _figure(results, os.path.join(args.out, "success.png"))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
