"""The native exact A* per expansion against pyastar2d, interleaved rounds (docs/benchmarks).

    python sweeps/astar_expansion_bench.py --out runs/astar_expansion.json [--json PATH]

The A* speed comparisons, each timed in interleaved rounds (every round runs every contender on
the same queries, so load drift hits all of them; ratios are medians of per-round ratios):

* corner-to-corner queries, (0, 0) -> (H - 1, W - 1), on the harness's seeded random maps at
  25 % (4096 of 20 x 20, 1024 of 64 x 64; the two corners cleared), through
  ``jax.jit(jax.vmap(jaxplan.astar))`` (the user's call: the masks and the path included), the
  kernel alone (``search_batched(..., masks=False)``: no map-sized outputs), and pyastar2d in a
  Python loop (its weight array built per query, as in the harness);
* all 1780 random512-10-0 queries through ``plan_batch(..., backend="native")`` against
  pyastar2d, per wall and per CPU second (process CPU time of all threads).

Octile, w = 0.5, no corner cutting (pyastar2d cuts corners and charges 1 per diagonal: an
easier problem). Expansions per query and CPU ns per expansion come from the kernel's counts.
``--dump DIR`` writes the query sets for ``sweeps/astar_kernel_timing.cc`` (the kernel on one
thread without Python, two versions interleaved) instead of timing.
"""

from __future__ import annotations

import argparse
import os

import jax
import numpy as np

from jaxplan_experiments import timing
from jaxplan_experiments.bench import PEER_FACTORY, environment, finish, movingai_set, random_set


def corner_set(size: int, n: int):
    """``n`` seeded random ``size`` x ``size`` maps at 25 % with the corners cleared, and the
    corner-to-corner queries."""
    occ, _, _ = random_set(size, n, 0)
    occ = occ.copy()
    occ[:, 0, 0] = occ[:, -1, -1] = False
    s = np.zeros((n, 2), np.int32)
    g = np.full((n, 2), size - 1, np.int32)
    return occ, s, g


def dump(path: str, occ, s, g) -> None:
    """One query set as the binary ``astar_kernel_timing.cc`` reads: int64 (maps, H, W,
    queries), the uint8 maps (one when shared), int32 starts and goals."""
    occ = np.asarray(occ, np.uint8)
    occ = occ[None] if occ.ndim == 2 else occ
    with open(path, "wb") as f:
        f.write(np.array([occ.shape[0], occ.shape[1], occ.shape[2], len(s)], np.int64).tobytes())
        f.write(occ.tobytes())
        f.write(np.asarray(s, np.int32).tobytes())
        f.write(np.asarray(g, np.int32).tobytes())


def contenders(occ, s, g, peer: bool = True) -> dict:
    """Name -> a call returning the per-query expansion counts (or None), for one query set."""
    import jaxplan
    from jaxplan.search import _native as native
    from jaxplan.search import plan_batch

    opts = dict(heuristic="octile", diagonal="no_corner_cutting")
    w = np.full(len(s), 0.5, np.float32)
    fns = {}
    if occ.ndim == 3:
        user = jax.jit(jax.vmap(lambda o, a, b, x: jaxplan.astar(o, a, b, x, backend="native", **opts)))
        kern = jax.jit(lambda o, a, b, x: native.native_search_batched(o, a, b, x, masks=False, **opts))
        args = jax.device_put((occ, s, g, w))

        def run(fn):
            r = jax.block_until_ready(fn(*args))
            return np.asarray(r.expanded)

        fns["vmap(astar)"] = lambda: run(user)
        fns["kernel"] = lambda: run(kern)
    else:
        fns["plan_batch"] = lambda: plan_batch(occ, s, g, w=0.5, backend="native", **opts).expanded
    if peer:
        prep, query = PEER_FACTORY["pyastar2d"]()
        ctx = prep(occ) if occ.ndim == 2 else None

        def pyastar():
            for i in range(len(s)):
                query(ctx if ctx is not None else prep(occ[i]), s[i], g[i])

        fns["pyastar2d"] = pyastar
    return fns


def compare(name, occ, s, g, rounds: int, peer: bool = True) -> dict:
    fns = contenders(occ, s, g, peer)
    # one warm-up round (compile, caches), then interleaved rounds: wall and process CPU time
    m = timing.interleave({f"{name} {k}": f for k, f in fns.items()}, repeats=rounds, cpu=True)
    m = {k: m[f"{name} {k}"] for k in fns}
    expanded = next(x.result for x in m.values() if x.result is not None)
    wall = {k: x.values for k, x in m.items()}
    cpu = {k: x.cpu for k, x in m.items()}
    q = len(s)
    n_exp = float(np.sum(expanded))
    out = {
        "set": name,
        "queries": q,
        "expanded_mean": n_exp / q,
        "ms": {},
        "cpu_ms": {},
        "ns_per_expansion": {},
    }
    for k in fns:
        out["ms"][k] = m[k].median / q * 1e3
        out["cpu_ms"][k] = m[k].cpu_median / q * 1e3
        if k != "pyastar2d":
            out["ns_per_expansion"][k] = m[k].cpu_median / n_exp * 1e9
    if peer:
        pw, pc = wall["pyastar2d"], cpu["pyastar2d"]
        out["vs_pyastar2d_wall"] = {k: timing.ratio(pw, wall[k]) for k in fns if k != "pyastar2d"}
        out["vs_pyastar2d_cpu"] = {k: timing.ratio(pc, cpu[k]) for k in fns if k != "pyastar2d"}
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=None)
    timing.add_options(ap, repeats=7, aliases=("--rounds",))
    ap.add_argument("--only", default="corner20,corner64,movingai")
    ap.add_argument("--small", action="store_true", help="tiny sets, one round (a smoke test)")
    ap.add_argument("--no-peer", action="store_true", help="skip pyastar2d (kernel timing only)")
    ap.add_argument("--dump", default=None, help="write the query sets to DIR/<set>.bin and exit")
    args = ap.parse_args(argv)
    parts = set(args.only.split(","))
    env = environment()
    res = {"env": env, "load_start": os.getloadavg(), "compare": []}
    print(f"# {env['cpu']} x {env['cores']}, load {res['load_start']}", flush=True)
    sets = []
    n20, n64 = (64, 16) if args.small else (4096, 1024)
    if "corner20" in parts:
        sets.append((f"corner 20x20 B={n20}", *corner_set(20, n20)))
    if "corner64" in parts:
        sets.append((f"corner 64x64 B={n64}", *corner_set(64, n64)))
    if "movingai" in parts:
        occ, sc = movingai_set("random512-10-0")
        k = 16 if args.small else len(sc.start_rc)
        sets.append((f"random512-10-0 {k}", occ, sc.start_rc[:k], sc.goal_rc[:k]))
    if args.dump:
        os.makedirs(args.dump, exist_ok=True)
        for name, occ, s, g in sets:
            key = {"corner": "corner", "random512-10-0": "random512"}[name.split()[0]]
            dump(
                os.path.join(
                    args.dump, key + (name.split()[1].split("x")[0] if key == "corner" else "") + ".bin"
                ),
                occ,
                s,
                g,
            )
        print(f"# wrote {len(sets)} query sets to {args.dump}")
        return 0
    rounds = 1 if args.small else args.repeats
    with timing.Suite.from_args(args, "astar_expansion_bench"):
        _run(sets, rounds, not args.no_peer, res)
    finish(res, args.out)
    return 0


def _run(sets: list, rounds: int, peer: bool, res: dict) -> None:
    for name, occ, s, g in sets:
        r = compare(name, occ, s, g, rounds if len(s) < 1780 else max(3, rounds // 2), peer=peer)
        res["compare"].append(r)
        ms = ", ".join(f"{k} {v:.4f} (cpu {r['cpu_ms'][k]:.4f})" for k, v in r["ms"].items())
        ns = ", ".join(f"{k} {v:.0f}" for k, v in r["ns_per_expansion"].items())
        ratio = ""
        if "vs_pyastar2d_wall" in r:
            ratio = "; vs pyastar2d wall " + ", ".join(
                f"{k} {v:.2f}x" for k, v in r["vs_pyastar2d_wall"].items()
            )
            ratio += ", cpu " + ", ".join(f"{k} {v:.2f}x" for k, v in r["vs_pyastar2d_cpu"].items())
        print(
            f"{name}: ms/query {ms}; expanded {r['expanded_mean']:.0f}, cpu ns/expansion {ns}{ratio}",
            flush=True,
        )


if __name__ == "__main__":
    raise SystemExit(main())
