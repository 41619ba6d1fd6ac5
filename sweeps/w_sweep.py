"""Sweep the A* weight w over thousands of random maps and plot cost ratio and expansions.

    python sweeps/w_sweep.py --out runs/w_sweep            # 4096 maps of 32 x 32
    python sweeps/w_sweep.py --quick --out /tmp/w_quick    # 64 maps, for CI

Resumable: rerun the same command after an interruption. Writes results.csv, summary.md and
w_sweep.png / .pdf into --out.
"""

from __future__ import annotations

import argparse
import os

import numpy as np

from jaxplan import plot
from jaxplan.sweep import SweepSpec, run_sweep, write_csv

W_VALUES = [round(float(w), 3) for w in np.linspace(0.0, 1.0, 11)]


def summarize(res) -> tuple[list[dict], np.ndarray]:
    ws = np.array([c["w"] for c in res["combos"]])
    opt = res["cost"][:, np.argmin(np.abs(ws - 1.0))]  # w = 1 is Dijkstra: the optimum
    found = res["found"].all(axis=1)
    rows = []
    for j, w in enumerate(ws):
        ratio = res["cost"][found, j] / np.maximum(opt[found], 1e-9)
        bound = (1 - w) / w if w > 0 else np.inf
        rows.append(
            dict(
                w=float(w),
                expanded_median=float(np.median(res["expanded"][found, j])),
                expanded_mean=float(np.mean(res["expanded"][found, j])),
                ratio_mean=float(ratio.mean()),
                ratio_max=float(ratio.max()),
                bound=float(max(bound, 1.0)),
                bound_holds=bool(np.all(ratio <= max(bound, 1.0) + 1e-5)),
            )
        )
    return rows, found


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="runs/w_sweep")
    ap.add_argument("--maps", type=int, default=4096)
    ap.add_argument("--size", type=int, default=32)
    ap.add_argument("--density", type=float, default=0.25)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--quick", action="store_true", help="64 maps of 16 x 16")
    args = ap.parse_args(argv)
    if args.quick:
        args.maps, args.size = 64, 16
    spec = SweepSpec(
        "astar", args.maps, args.size, args.density, args.seed, {"w": W_VALUES}, chunk=min(512, args.maps)
    )
    res = run_sweep(spec, args.out)
    write_csv(res, os.path.join(args.out, "results.csv"))
    rows, found = summarize(res)
    lines = [
        f"# w sweep: {args.maps} maps of {args.size} x {args.size}, density {args.density}, seed {args.seed}",
        "",
        f"{int(found.sum())} of {len(found)} problems solvable (the rest report NO_PATH at every w).",
        "",
        "| w | median expanded | mean expanded | mean cost / optimum | max cost / optimum | bound max(1, (1-w)/w) | bound holds |",
        "|---|---|---|---|---|---|---|",
    ]
    lines += [
        f"| {r['w']:.1f} | {r['expanded_median']:.0f} | {r['expanded_mean']:.1f} | {r['ratio_mean']:.4f} | {r['ratio_max']:.4f} | {r['bound']:.3g} | {r['bound_holds']} |"
        for r in rows
    ]
    with open(os.path.join(args.out, "summary.md"), "w") as fh:
        fh.write("\n".join(lines) + "\n")
    print("\n".join(lines))

    fig, (a1, a2) = plot.new_figure(2, size=3.6)
    ws = [r["w"] for r in rows]
    a1.plot(ws, [r["expanded_mean"] for r in rows], "o-", label="mean")
    a1.plot(ws, [r["expanded_median"] for r in rows], "s--", label="median")
    a1.set_xlabel("w")
    a1.set_ylabel("expanded nodes")
    a1.set_title(f"expansions, {int(found.sum())} maps {args.size}x{args.size}", fontsize=9)
    a1.legend(fontsize=7)
    a2.plot(ws, [r["ratio_mean"] for r in rows], "o-", label="mean cost / optimum")
    a2.plot(ws, [r["ratio_max"] for r in rows], "s--", label="max cost / optimum")
    a2.set_xlabel("w")
    a2.set_ylabel("cost ratio")
    a2.set_title("suboptimality (1 = optimal)", fontsize=9)
    a2.legend(fontsize=7)
    for ax in (a1, a2):
        ax.grid(alpha=0.3)
    for f in plot.save(fig, args.out, "w_sweep"):
        print(f)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
