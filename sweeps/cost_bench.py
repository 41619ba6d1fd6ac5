"""Exact A* on cost maps: the native kernel against pyastar2d on the same weighted maps, and a
sweep of the cost scale under ``vmap`` (docs/benchmarks).

    python sweeps/cost_bench.py --out runs/cost_bench.json [--json runs/cost_bench.pyperf.json]

Maps: seeded random terrain with 10 % lethal clutter (``jaxplan.maps.terrain_clutter``, feature
size 8 cells), cell costs ``1 + 99 * layer`` (1-100), lethal cells ``+inf``; 1024 maps of
64 x 64 and 64 maps of 256 x 256, one query per map between two random cells of finite cost.

* jaxplan: ``plan_batch(occ, starts, goals, cost=costs, backend="native")`` (octile, w = 0.5,
  no corner cutting), rule ``"entered"`` (a move costs its length times the entered cell's
  cost) and ``"mean"`` (times the mean of its two cells' costs);
* pyastar2d: ``astar_path(weights, start, goal, allow_diagonal=True)`` per map, its weights
  (the same costs, ``inf`` lethal) built before timing. Its rule: a move costs the entered
  cell's weight, diagonal or not, and diagonal moves may cut corners, so its graph is not
  ours (the costs it finds are not compared, only the time).

Each round times every planner on all the maps, interleaved; medians of the rounds, the
ratio is the median of the per-round ratios (> 1: jaxplan faster), wall and process CPU time.
``--sweep`` adds the cost-scale sweep: 1,000 maps of 32 x 32 x 64 scales ``alpha`` in
``cost = 1 + alpha * layer``, one ``jit(vmap(vmap(astar)))`` call on the native kernel.
``--fusion-sweep`` the same sweep of the fusion (``jit(vmap(vmap(hybrid_plan)))`` with
``cost=``: A*, pruning and smoothing on the costs, the APF rollout; Table 3 gains, rollouts
capped at 1,500 steps, nothing recorded, the native kernels), with its success rate and the
trajectories' integrated cost and length per scale.
"""

from __future__ import annotations

import argparse

import jax
import jax.numpy as jnp
import numpy as np

from jaxplan_experiments import timing
from jaxplan_experiments.bench import environment, finish


def cost_set(size: int, n: int, seed: int):
    """``(occ, cost, start, goal, layer)`` NumPy: terrain with clutter, costs 1-100 (from the
    cost ``layer``), two cells of finite cost per map (``jaxplan.maps.random_free_cells`` on
    the lethal cells)."""
    from jaxplan import maps

    keys = jax.random.split(jax.random.key(seed), n)
    p = jax.jit(jax.vmap(lambda k: maps.terrain_clutter(k, (size, size), 0.1, 8)))(keys)
    cells = jax.jit(jax.vmap(lambda k, o: maps.random_free_cells(k, o, 2)))(
        jax.random.split(keys[0], n), p.occ
    )
    cost = np.asarray(maps.cell_costs(p.layer, 99.0))
    cells = np.asarray(cells)
    return np.asarray(p.occ), cost, cells[:, 0], cells[:, 1], np.asarray(p.layer)


def compare(name, occ, cost, s, g, rounds: int) -> dict:
    import pyastar2d

    from jaxplan.search import plan_batch

    weights = [np.ascontiguousarray(c, np.float32) for c in cost]  # built before timing

    def ours(rule):
        return lambda: plan_batch(
            occ, s, g, 0.5, cost=cost, heuristic="octile", cost_rule=rule, backend="native"
        )

    def peer():
        return [
            pyastar2d.astar_path(weights[i], tuple(s[i]), tuple(g[i]), allow_diagonal=True)
            for i in range(len(s))
        ]

    calls = {f"{name} entered": ours("entered"), f"{name} mean": ours("mean"), f"{name} pyastar2d": peer}
    m = timing.interleave(calls, repeats=rounds, cpu=True)
    ms = 1e3 / len(s)
    out = {"set": name, "maps": len(s)}
    for rule in ("entered", "mean"):
        mine, theirs = m[f"{name} {rule}"], m[f"{name} pyastar2d"]
        out[rule] = {
            "ms_per_map": mine.median * ms,
            "cpu_ms_per_map": mine.cpu_median * ms,
            "ratio_wall": timing.ratio(theirs.values, mine.values),
            "ratio_cpu": timing.ratio(theirs.cpu, mine.cpu),
            "found": int(mine.result.found.sum()),
            "expanded_mean": float(mine.result.expanded.mean()),
        }
    out["pyastar2d"] = {
        "ms_per_map": m[f"{name} pyastar2d"].median * ms,
        "cpu_ms_per_map": m[f"{name} pyastar2d"].cpu_median * ms,
        "found": int(sum(p is not None for p in m[f"{name} pyastar2d"].result)),
    }
    return out


def sweep(n_maps: int, n_scales: int, repeats: int) -> dict:
    """The cost-scale sweep: ``n_maps`` x ``n_scales`` searches in one call (after compiling)."""
    import jaxplan

    occ, _, s, g, layer = cost_set(32, n_maps, 7)
    alphas = jnp.linspace(0.0, 50.0, n_scales)
    from jaxplan.maps import cell_costs

    def one(o, lay, st, gl, a):
        return jaxplan.astar(o, st, gl, cost=cell_costs(lay, a), heuristic="octile", backend="native").cost

    fn = jax.jit(jax.vmap(lambda o, lay, st, gl: jax.vmap(lambda a: one(o, lay, st, gl, a))(alphas)))
    args = (occ, layer, s, g)
    jax.block_until_ready(fn(*args))  # compile
    t = timing.measure(lambda: jax.block_until_ready(fn(*args)), repeats=repeats, warmups=0)
    costs = np.asarray(fn(*args))
    return {
        "maps": n_maps,
        "scales": n_scales,
        "searches": n_maps * n_scales,
        "seconds": t.median,
        "us_per_search": t.median / (n_maps * n_scales) * 1e6,
        "monotone": bool(np.all(np.diff(costs[np.isfinite(costs[:, 0])], axis=1) >= 0)),
    }


def fusion_sweep(n_maps: int, n_scales: int, repeats: int, size: int = 32) -> dict:
    """The cost-scale sweep of the fusion: ``n_maps`` x ``n_scales`` plans in one call."""
    from jaxplan import apf, hybrid, metrics
    from jaxplan.maps import cell_costs

    occ, _, s, g, layer = cost_set(size, n_maps, 7)
    alphas = jnp.linspace(0.0, 50.0, n_scales)
    cfg = hybrid.HybridConfig(apf=apf.APFConfig(max_steps=1500, record="none"), backend="native")
    params = hybrid.default_params()

    def one(o, lay, st, gl, a):
        c = cell_costs(lay, a)
        r = hybrid.hybrid_plan(o, st, gl, params, config=cfg, cost=c)
        m = metrics.plan_metrics(o, r, backend="native", cost=c)
        return r.status, m["traj_cost"], m["traj_length"]

    fn = jax.jit(jax.vmap(lambda o, lay, st, gl: jax.vmap(lambda a: one(o, lay, st, gl, a))(alphas)))
    args = (occ, layer, s, g)
    jax.block_until_ready(fn(*args))  # compile
    t = timing.measure(lambda: jax.block_until_ready(fn(*args)), repeats=repeats, warmups=0)
    status, tcost, tlen = (np.asarray(x) for x in fn(*args))
    ok = status == 0
    pick = [0, n_scales // 2, n_scales - 1]
    return {
        "maps": n_maps,
        "size": size,
        "scales": n_scales,
        "plans": n_maps * n_scales,
        "seconds": t.median,
        "seconds_all": list(t.values),
        "ms_per_plan": t.median / (n_maps * n_scales) * 1e3,
        "success": float(ok.mean()),
        "by_scale": [
            {
                "alpha": float(alphas[i]),
                "success": float(ok[:, i].mean()),
                "traj_length_mean": float(np.mean(tlen[ok[:, i], i])) if ok[:, i].any() else None,
                "traj_cost_mean": float(np.mean(tcost[ok[:, i], i])) if ok[:, i].any() else None,
            }
            for i in pick
        ],
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=None)
    ap.add_argument("--sizes", default="64,256")
    ap.add_argument("--sweep", action="store_true", help="also time the cost-scale sweep")
    ap.add_argument(
        "--fusion-sweep", action="store_true", help="also time the cost-scale sweep of the fusion"
    )
    ap.add_argument("--small", action="store_true", help="tiny sets (a check that it runs)")
    timing.add_options(ap, repeats=7, aliases=("--rounds",))
    args = ap.parse_args(argv)
    env = environment()
    res = {"env": env, "compare": []}
    print(f"# {env['cpu']} x {env['cores']}, load {env['load_avg']}", flush=True)
    counts = {64: 1024, 256: 64}
    with timing.Suite.from_args(args, "cost_bench"):
        for size in (int(x) for x in args.sizes.split(",")):
            n = 16 if args.small else counts.get(size, 64)
            occ, cost, s, g, _ = cost_set(size, n, size)
            r = compare(f"{size}x{size} B={n}", occ, cost, s, g, args.repeats)
            res["compare"].append(r)
            p = r["pyastar2d"]
            for rule in ("entered", "mean"):
                x = r[rule]
                print(
                    f"{r['set']:>14} {rule:>7}: {x['ms_per_map']:.4f} ms/map (cpu {x['cpu_ms_per_map']:.4f}),"
                    f" pyastar2d {p['ms_per_map']:.4f} (cpu {p['cpu_ms_per_map']:.4f}): jaxplan faster by"
                    f" {x['ratio_wall']:.2f}x wall, {x['ratio_cpu']:.2f}x cpu; found {x['found']}/{r['maps']}"
                    f" (pyastar2d {p['found']}), expanded {x['expanded_mean']:.0f}",
                    flush=True,
                )
        if args.sweep:
            res["sweep"] = sw = sweep(50 if args.small else 1000, 8 if args.small else 64, args.repeats)
            print(
                f"cost-scale sweep: {sw['maps']} maps 32x32 x {sw['scales']} scales = {sw['searches']} searches"
                f" in {sw['seconds']:.3f} s ({sw['us_per_search']:.2f} us each); costs monotone in the scale:"
                f" {sw['monotone']}",
                flush=True,
            )
        if args.fusion_sweep:
            res["fusion_sweep"] = fw = fusion_sweep(
                50 if args.small else 1000, 8 if args.small else 64, args.repeats
            )
            print(
                f"fusion cost-scale sweep: {fw['maps']} maps {fw['size']}x{fw['size']} x {fw['scales']} scales ="
                f" {fw['plans']} plans in {fw['seconds']:.2f} s ({fw['ms_per_plan']:.3f} ms each), success"
                f" {fw['success']:.3f}; by scale: {fw['by_scale']}",
                flush=True,
            )
    finish(res, args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
