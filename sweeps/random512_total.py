"""All 1780 queries of MovingAI random512-10-0: jaxplan's batched exact A* against peers run
on *every* query, in one process (the issue-4 target "total below pathfinding's total").

For each jaxplan mode (``exact``: chunks, ``refill``: lane refill) the compile is timed apart,
then one timed ``plan_batch`` call over all queries (``--repeats`` calls, median). Each peer
runs one pass over all queries (its grid structure built once, outside the timed loop), with
a progress bar; every path is validated against the published optimal length (jaxplan) or
the optimum of the peer's own movement rule (peers). Prints a markdown table and, with
``--out``, writes JSON. Usage::

    python sweeps/random512_total.py [--peers pathfinding] [--modes exact refill]
        [--chunk 256] [--repeats 1] [--out r512.json] [--json r512.pyperf.json]

A pathfinding pass takes about 4-5 minutes on a 2-core CPU; ``--limit N`` runs the first N
queries of a spread sample instead (for a quick check).
"""

from __future__ import annotations

import argparse
import json
import os
import platform

import numpy as np
from tqdm.auto import tqdm

from jaxplan.search import path_cost64
from jaxplan_experiments import bench, timing


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--modes", nargs="*", default=["exact", "refill"])
    ap.add_argument("--peers", nargs="*", default=["pathfinding"])
    ap.add_argument("--chunk", type=int, default=256)
    timing.add_options(ap, repeats=1)
    ap.add_argument("--limit", type=int, default=None, help="spread sample of N queries")
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)

    occ, sc = bench.movingai_set("random512-10-0")
    s, g = sc.start_rc, sc.goal_rc
    idx = np.arange(len(s))
    if args.limit:
        idx = np.linspace(0, len(s) - 1, args.limit).round().astype(int)
    s, g = s[idx], g[idx]
    opt, tol = sc.optimal[idx], sc.tolerance[idx]
    env = bench.environment()
    print(f"# random512-10-0, {len(idx)} queries; {env['cpu']} x {env['cores']}", flush=True)
    with timing.Suite.from_args(args, "random512_total"):
        rows = _run(args, occ, s, g, opt, tol, idx)
    print(f"\n# {platform.node()} load {os.getloadavg()}")
    _print_table(rows, idx)
    if args.out:
        with open(args.out, "w") as f:
            json.dump(dict(env=env, queries=len(idx), rows=rows), f, indent=1)
    return 0


def _run(args, occ, s, g, opt, tol, idx) -> list[dict]:
    rows = []
    for mode in args.modes:
        rec = bench.run_jaxplan(
            occ,
            s,
            g,
            mode,
            chunk=min(args.chunk, len(idx)),
            repeats=args.repeats,
            delta=2.0,
            light_warmup=True,
        )
        res = rec.pop("result")
        c64 = path_cost64(res.path, res.path_len)
        ok = int((np.abs(c64 - opt) <= tol + 1e-9).sum())
        row = dict(
            planner=f"jaxplan {mode}",
            total_s=rec["run_s"],
            runs_s=rec["runs_s"],
            compile_s=rec["compile_s"],
            per_query_ms=rec["per_map_ms"],
            useful=rec["useful_fraction"],
            valid=f"{ok}/{len(idx)} vs .scen",
        )
        rows.append(row)
        print(row, flush=True)

    for peer in args.peers:
        prep, query = bench.PEER_FACTORY[peer]()
        ctx = prep(occ)

        def one_pass(query=query, ctx=ctx, peer=peer):
            return [query(ctx, s[i], g[i]) for i in tqdm(range(len(idx)), desc=peer, mininterval=5)]

        m = timing.measure(one_pass, name=peer, repeats=1, warmups=0)  # one pass over all queries
        paths, total = m.result, m.median
        ok, n = bench.validate_peer(peer, occ, s, g, paths)
        row = dict(
            planner=peer,
            total_s=total,
            runs_s=[total],
            compile_s=None,
            per_query_ms=total / len(idx) * 1e3,
            useful=None,
            valid=f"{ok}/{n} own-rule optimum",
        )
        rows.append(row)
        print(row, flush=True)
    return rows


def _print_table(rows, idx):
    print("| planner | queries | total (s) | per query (ms) | compile (s) | useful slots | valid |")
    print("|---|---:|---:|---:|---:|---:|---|")
    for r in rows:
        comp = "-" if r["compile_s"] is None else f"{r['compile_s']:.2f}"
        use = "-" if r["useful"] is None else f"{r['useful']:.2f}"
        print(
            f"| {r['planner']} | {len(idx)} | {r['total_s']:.1f} | {r['per_query_ms']:.2f} | {comp} | {use} | {r['valid']} |"
        )


if __name__ == "__main__":
    raise SystemExit(main())
