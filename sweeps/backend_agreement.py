"""The native rollout kernel against the JAX engine: the same bits? (docs/benchmarks/2026-12-17-backends.md)

    python sweeps/backend_agreement.py --maps 10000 --out runs/backend_agreement.json
    python sweeps/backend_agreement.py --maps 64 --quick              # a smoke test

Both backends run the same problems: seeded random 20 x 20 maps (density 0.15) at random
gains (``k_att``, ``k_rep``, ``rho0``, ``k_att_tra``, ``rho0_tra``, ``step_apf`` drawn per
problem, so ``k_att != k_rep``), without moving obstacles and with two each
(``jaxplan.maps.moving``), cap 800 steps. Settings: the hybrid (``hybrid_plan``:
A*, smoothing, the fusion's rollout) for every fusion variant of ``APFConfig`` and
``border="open"``, with ``record="none"`` on ``--maps`` problems and ``record="full"`` on a
fifth of them; APF alone (``apf_plan``) for the variants that apply to it. Per setting it
reports, for every field of :class:`jaxplan.apf.Rollout`, the fraction of problems on which
the two backends agree to the last bit, and the status counts.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import jax
import jax.numpy as jnp
import numpy as np

from jaxplan import apf, hybrid
from jaxplan.maps import moving, random_problems

FUSION_VARIANTS = [
    {},
    {"traj_gain": "constant"},
    {"goal_attraction": "always"},
    {"rep_goal": "subgoal"},
    {"improved": False},
    {"repulsion": "nearest"},
    {"border": "open"},
]
APF_VARIANTS = [{}, {"improved": False}, {"repulsion": "nearest"}, {"border": "open"}]


def random_gains(key, n: int) -> apf.APFParams:
    ks = jax.random.split(key, 6)

    def u(k, lo, hi):
        return jax.random.uniform(k, (n,), minval=lo, maxval=hi)

    base = jax.tree.map(lambda x: jnp.broadcast_to(x, (n,)), apf.default_params())
    return base._replace(
        k_att=u(ks[0], 5, 40),
        k_rep=u(ks[1], 2, 40),
        rho0=u(ks[2], 0.8, 2.0),
        k_att_tra=u(ks[3], 1, 15),
        rho0_tra=u(ks[4], 0.6, 2.0),
        step_apf=u(ks[5], 0.03, 0.12),
    )


def problems(n: int, size: int, seed: int, n_moving: int):
    occ, st, gl = random_problems(jax.random.key(seed), n, (size, size), 0.15)
    if n_moving:
        keys = jax.random.split(jax.random.key(seed + 1), n)
        me, ms = jax.vmap(lambda k, o, s: moving(k, o, s, n=n_moving))(keys, occ, st)
    else:
        me, ms = jnp.zeros((n, 0, 2, 2)), jnp.zeros((n, 0))
    return occ, st, gl, me, ms, random_gains(jax.random.key(seed + 2), n)


def run(planner: str, variant: dict, data, max_steps: int, record: str, backend: str):
    cfg = hybrid.HybridConfig(
        apf=apf.APFConfig(max_steps=max_steps, record=record, backend=backend, **variant), backend=backend
    )
    base = hybrid.default_params()

    def one(o, s, g, e, v, q):
        p = base._replace(apf=q)
        if planner == "apf":
            return hybrid.apf_plan(o, s, g, p, e, v, config=cfg)
        return hybrid.hybrid_plan(o, s, g, p, e, v, config=cfg).rollout

    return jax.tree.map(np.asarray, jax.jit(jax.vmap(one))(*data))


def same_bits(a, b) -> np.ndarray:
    a, b = np.asarray(a), np.asarray(b)
    if a.dtype == np.float32:
        a, b = a.view(np.int32), b.view(np.int32)
    return (a == b).reshape(len(a), -1).all(axis=1)


def compare(planner: str, variant: dict, data, max_steps: int, record: str) -> dict:
    t0 = time.perf_counter()
    a = run(planner, variant, data, max_steps, record, "jax")
    b = run(planner, variant, data, max_steps, record, "native")
    fields = {f: float(same_bits(getattr(a, f), getattr(b, f)).mean()) for f in a._fields}
    all_same = np.all([same_bits(getattr(a, f), getattr(b, f)) for f in a._fields], axis=0)
    return {
        "planner": planner,
        "variant": variant,
        "record": record,
        "problems": int(len(a.status)),
        "moving": int(data[3].shape[1]),
        "every_field_bit_equal": float(all_same.mean()),
        "fields": fields,
        "status_counts": np.bincount(a.status, minlength=7).tolist(),
        "wall_s": round(time.perf_counter() - t0, 1),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--maps", type=int, default=10000, help="problems per setting with record='none'")
    ap.add_argument("--size", type=int, default=20)
    ap.add_argument("--max-steps", type=int, default=800)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--quick", action="store_true", help="the default variant only")
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    fusion = FUSION_VARIANTS[:1] if args.quick else FUSION_VARIANTS
    apf_only = APF_VARIANTS[:1] if args.quick else APF_VARIANTS
    rows = []
    for n_moving in (0, 2):
        full = problems(args.maps, args.size, args.seed + 10 * n_moving, n_moving)
        fifth = jax.tree.map(lambda x: x[: max(1, args.maps // 5)], full)
        settings = [("hybrid", v, full, "none") for v in fusion] + [
            ("hybrid", v, fifth, "full") for v in fusion
        ]
        settings += [("apf", v, full, "none") for v in apf_only]
        for planner, variant, data, record in settings:
            row = compare(planner, variant, data, args.max_steps, record)
            rows.append(row)
            print(
                f"{planner:6s} {json.dumps(variant):32s} moving={n_moving} record={record:4s} "
                f"n={row['problems']:5d} every field bit-equal {row['every_field_bit_equal']:.4f} "
                f"status {row['status_counts']} ({row['wall_s']} s)",
                flush=True,
            )
    total = sum(r["problems"] for r in rows)
    equal = sum(round(r["problems"] * r["every_field_bit_equal"]) for r in rows)
    print(f"{equal} of {total} problems bit-equal on every field ({len(rows)} settings)")
    if args.out:
        os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
        with open(args.out, "w") as fh:
            json.dump(
                {"rows": rows, "problems": total, "bit_equal": equal, "jax": jax.__version__}, fh, indent=1
            )
    return 0 if equal == total else 1


if __name__ == "__main__":
    raise SystemExit(main())
