"""How closely the native rollout kernel and the JAX engine agree (BENCHMARKS.md, first section).

    python sweeps/backend_agreement.py --maps 256 --out runs/backend_agreement.json

Both backends run the same problems: seeded random maps (density 0.15) with two moving
obstacles each (``jaxplan.maps.structured.moving``), APF alone and the hybrid, every fusion
variant of ``APFConfig`` and ``border="open"``, Table 3 gains, cap 800 steps. Per setting it
reports the fraction of problems whose status and step count are equal, whose final
position is equal to the last bit, and the largest final-position difference where the step
counts agree.
"""

from __future__ import annotations

import argparse
import json
import os

import jax
import numpy as np

from jaxplan import apf, hybrid
from jaxplan.maps import random_problems
from jaxplan.maps.structured import moving

VARIANTS = [
    {},
    {"traj_gain": "constant"},
    {"goal_attraction": "always"},
    {"rep_goal": "subgoal"},
    {"improved": False},
    {"repulsion": "nearest"},
    {"border": "open"},
]


def problems(n: int, size: int, seed: int):
    occ, st, gl = random_problems(jax.random.key(seed), n, (size, size), 0.15)
    keys = jax.random.split(jax.random.key(seed + 1), n)
    me, ms = jax.vmap(lambda k, o, s: moving(k, o, s, n=2))(keys, occ, st)
    return occ, st, gl, me, ms


def compare(planner: str, variant: dict, data, max_steps: int) -> dict:
    p = hybrid.default_params()
    out = {}
    for backend in ("jax", "native"):
        cfg = hybrid.HybridConfig(
            apf=apf.APFConfig(max_steps=max_steps, record="none", backend=backend, **variant)
        )
        if planner == "apf":
            fn = lambda o, s, g, e, v, cfg=cfg: hybrid.apf_plan(o, s, g, p, e, v, config=cfg)  # noqa: E731
        else:
            fn = lambda o, s, g, e, v, cfg=cfg: hybrid.hybrid_plan(o, s, g, p, e, v, config=cfg).rollout  # noqa: E731
        out[backend] = jax.tree.map(np.asarray, jax.jit(jax.vmap(fn))(*data))
    a, b = out["jax"], out["native"]
    same = (a.status == b.status) & (a.steps == b.steps)
    d = np.abs(a.final - b.final).max(axis=1)
    return {
        "planner": planner,
        "variant": variant,
        "status_and_steps_equal": float(same.mean()),
        "status_equal": float((a.status == b.status).mean()),
        "final_bit_equal": float((d == 0).mean()),
        "max_final_diff_where_steps_equal": float(d[same].max()) if same.any() else None,
        "max_length_rel_diff_where_steps_equal": float(
            (np.abs(a.length - b.length) / np.maximum(a.length, 1e-6))[same].max()
        )
        if same.any()
        else None,
        "status_counts_jax": np.bincount(a.status, minlength=7).tolist(),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--maps", type=int, default=256)
    ap.add_argument("--size", type=int, default=20)
    ap.add_argument("--max-steps", type=int, default=800)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    data = problems(args.maps, args.size, args.seed)
    rows = []
    for planner in ("apf", "hybrid"):
        for variant in VARIANTS:
            r = compare(planner, variant, data, args.max_steps)
            rows.append(r)
            print(
                f"{planner:6s} {json.dumps(variant):32s} status+steps equal {r['status_and_steps_equal']:.3f}, "
                f"final bit-equal {r['final_bit_equal']:.3f}, max |final diff| {r['max_final_diff_where_steps_equal']:.2g}"
                f" (status counts {r['status_counts_jax']})",
                flush=True,
            )
    if args.out:
        os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
        with open(args.out, "w") as fh:
            json.dump({"args": vars(args), "rows": rows}, fh, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
