"""Sweep the APF gains (k_rep x rho0) for the hybrid and for APF alone on random maps.

    python sweeps/apf_sweep.py --out runs/apf_sweep            # 4096 maps of 20 x 20
    python sweeps/apf_sweep.py --quick --out /tmp/apf_quick    # 32 maps, for CI

Resumable (rerun the same command). Writes, per planner, results.csv and a success-rate
heatmap (apf_sweep.png / .pdf) over the grid, plus summary.md.
"""

from __future__ import annotations

import argparse
import os

import numpy as np

from jaxplan import plot
from jaxplan.status import Status
from jaxplan.sweep import SweepSpec, run_sweep, write_csv

K_REP = [5.0, 10.0, 20.0, 40.0]
RHO0 = [1.0, 1.5, 2.0, 3.0]


def success_grid(res, solvable, k_rep, rho0) -> np.ndarray:
    """Fraction of the solvable problems whose rollout reaches the goal, ``[rho0, k_rep]``."""
    out = np.full((len(rho0), len(k_rep)), np.nan)
    for j, c in enumerate(res["combos"]):
        ok = res["rollout_status"][solvable, j] == Status.OK
        out[rho0.index(c["rho0"]), k_rep.index(c["k_rep"])] = ok.mean() if ok.size else np.nan
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="runs/apf_sweep")
    ap.add_argument("--maps", type=int, default=4096)
    ap.add_argument("--size", type=int, default=20)
    ap.add_argument("--density", type=float, default=0.15)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--max-steps", type=int, default=1200)
    ap.add_argument("--quick", action="store_true", help="32 maps, 2 x 2 grid, 600 steps")
    args = ap.parse_args(argv)
    k_rep, rho0 = K_REP, RHO0
    if args.quick:
        args.maps, args.max_steps = 32, 600
        k_rep, rho0 = [5.0, 20.0], [1.0, 2.0]
    grids, lines = (
        {},
        [f"# APF gain sweep: {args.maps} maps {args.size}x{args.size}, density {args.density}", ""],
    )
    for kind in ("hybrid", "apf"):
        spec = SweepSpec(
            kind,
            args.maps,
            args.size,
            args.density,
            args.seed,
            {"k_rep": k_rep, "rho0": rho0},
            static={"max_steps": args.max_steps},
        )
        out = os.path.join(args.out, kind)
        res = run_sweep(spec, out)
        write_csv(res, os.path.join(out, "results.csv"))
        if kind == "hybrid":  # APF alone is judged on the problems the hybrid's search solved
            solvable = res["search_status"].all(axis=1) == 0
        grids[kind] = success_grid(res, solvable, k_rep, rho0)
        statuses = {
            Status(s).name: int((res["rollout_status"][solvable] == s).sum())
            for s in np.unique(res["rollout_status"])
        }
        lines += [
            f"## {kind}: outcomes over {int(solvable.sum())} solvable problems x {len(res['combos'])} settings",
            "",
            str(statuses),
            "",
        ]
    fig, axes = plot.new_figure(2, size=3.8)
    fig.get_layout_engine().set(wspace=0.12)  # room between the left colorbar and the right panel's label
    for ax, kind in zip(axes, ("hybrid", "apf")):
        plot.sweep_heatmap(
            ax,
            grids[kind],
            k_rep,
            rho0,
            xlabel="k_rep",
            ylabel="rho0",
            title=f"{kind}: goal reached (fraction)",
            cmap="magma",
            vmin=0.0,
            vmax=1.0,
        )
    for f in plot.save(fig, args.out, "apf_sweep"):
        print(f)
    lines += [
        "| planner | rho0 \\ k_rep | " + " | ".join(f"{k:g}" for k in k_rep) + " |",
        "|---|---|" + "---|" * len(k_rep),
    ]
    for kind in ("hybrid", "apf"):
        for i, r in enumerate(rho0):
            lines.append(f"| {kind} | {r:g} | " + " | ".join(f"{v:.2f}" for v in grids[kind][i]) + " |")
    with open(os.path.join(args.out, "summary.md"), "w") as fh:
        fh.write("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
