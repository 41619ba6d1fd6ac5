"""Native A* kernel vs pyastar2d, interleaved in one process, and the hybrid pre-rollout stage
on each A* backend (docs/benchmarks).

    python sweeps/native_bench.py --out runs/native_bench.json [--json runs/native_bench.pyperf.json]

The harness (``jaxplan bench --modes native``) times each planner in its own block of
repeats; on a shared machine whose load drifts, that moves the ratio by 2x between runs. Here
each round times jaxplan native (``plan_batch(..., backend="native")``, the same call as the
harness) and then pyastar2d (a Python loop, its weight array built per query as in the
harness; on random512 once, as the harness does) on the same queries, and the ratio is the
median over rounds of the per-round ratios. Process CPU time (all threads) is reported too.
Problem sets: the harness's seeded random maps (20 x 20: 4096, 64 x 64: 1024, 256 x 256: 64
maps at 25 %) and all 1780 random512-10-0 queries; octile, w = 0.5, no corner cutting
(pyastar2d cuts corners and charges 1 per diagonal: an easier problem, see docs/benchmarks).
"""

from __future__ import annotations

import argparse

import jax

from jaxplan_experiments import timing
from jaxplan_experiments.bench import PEER_FACTORY, environment, finish, movingai_set, random_set


def compare(name, occ, s, g, rounds: int) -> dict:
    from jaxplan.search import plan_batch

    prep, query = PEER_FACTORY["pyastar2d"]()
    shared = occ.ndim == 2
    ctx = prep(occ) if shared else None

    def native():
        return plan_batch(occ, s, g, w=0.5, heuristic="octile", backend="native")

    def peer():
        for i in range(len(s)):
            query(ctx if shared else prep(occ[i]), s[i], g[i])

    # one warm-up round (compile), then interleaved rounds: wall and process CPU time
    m = timing.interleave({f"{name} native": native, f"{name} pyastar2d": peer}, repeats=rounds, cpu=True)
    mn, mp = m[f"{name} native"], m[f"{name} pyastar2d"]
    ms = 1e3 / len(s)  # ms per query
    return {
        "set": name,
        "queries": len(s),
        "native_ms": mn.median * ms,
        "native_cpu_ms": mn.cpu_median * ms,
        "pyastar2d_ms": mp.median * ms,
        "pyastar2d_cpu_ms": mp.cpu_median * ms,
        "ratio_wall": timing.ratio(mp.values, mn.values),  # > 1: native faster
        "ratio_cpu": timing.ratio(mp.cpu, mn.cpu),
        "expanded_mean": float(mn.result.expanded.mean()),
    }


def prestage(n_maps: int, repeats: int) -> dict:
    from jaxplan import apf, hybrid
    from jaxplan.maps import random_problems

    occ, st, gl = random_problems(jax.random.key(1), n_maps, (20, 20), 0.15)  # sweep_bench's maps
    p = hybrid.default_params()
    fns = {}
    for backend in ("jax", "native"):
        cfg = hybrid.HybridConfig(apf=apf.APFConfig(record="none"), backend=backend)
        fns[backend] = jax.jit(jax.vmap(lambda o, s, g, c=cfg: hybrid.prepare(o, s, g, p, config=c)))
        jax.block_until_ready(fns[backend](occ, st, gl))
    calls = {f"prepare {b}": (lambda fn=fn: jax.block_until_ready(fn(occ, st, gl))) for b, fn in fns.items()}
    ts = timing.interleave(calls, repeats=repeats, warmups=0)  # alternating, so load drift hits both
    out = {b: ts[f"prepare {b}"].median / n_maps * 1e3 for b in fns}
    return {"maps": n_maps, "ms_per_problem": out, "speedup": out["jax"] / out["native"]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=None)
    timing.add_options(ap, repeats=7, aliases=("--rounds",))
    ap.add_argument("--only", default="random,movingai,hybrid")
    args = ap.parse_args(argv)
    parts = set(args.only.split(","))
    env = environment()
    res = {"env": env, "compare": []}
    print(f"# {env['cpu']} x {env['cores']}, load {env['load_avg']}", flush=True)
    with timing.Suite.from_args(args, "native_bench"):
        _run(args, parts, res)
    finish(res, args.out)
    return 0


def _run(args, parts: set, res: dict) -> None:
    sets = []
    if "random" in parts:
        for size, n in ((20, 4096), (64, 1024), (256, 64)):
            occ, s, g = random_set(size, n, 0)
            sets.append((f"{size}x{size} B={n}", occ, s, g))
    if "movingai" in parts:
        occ, sc = movingai_set("random512-10-0")
        sets.append(("random512-10-0 all", occ, sc.start_rc, sc.goal_rc))
    for name, occ, s, g in sets:
        r = compare(name, occ, s, g, args.repeats if len(s) < 1780 else max(3, args.repeats // 2))
        res["compare"].append(r)
        print(
            f"{name:>22}: native {r['native_ms']:.4f} ms/q (cpu {r['native_cpu_ms']:.4f}), pyastar2d "
            f"{r['pyastar2d_ms']:.4f} (cpu {r['pyastar2d_cpu_ms']:.4f}); native faster by {r['ratio_wall']:.2f}x "
            f"wall, {r['ratio_cpu']:.2f}x cpu; expanded {r['expanded_mean']:.0f}",
            flush=True,
        )
    if "hybrid" in parts:
        res["prestage"] = h = prestage(1024, args.repeats)
        print(
            f"hybrid pre-rollout stage, {h['maps']} maps 20x20: {h['ms_per_problem']} ms/problem, {h['speedup']:.1f}x"
        )


if __name__ == "__main__":
    raise SystemExit(main())
