"""Per-expansion time of the exact A* core versus map size (one lane, empty map).

For each size: compile ``search_batched`` for one lane (w = 1, octile, expansions capped at
``min(H * W, --cap)``), time ``--repeats`` warm calls (``block_until_ready``), print the median
divided by the steps, and count the copies of a whole per-cell ``float32`` buffer in the
optimised HLO (a copy inside the loop body would make each expansion O(H * W)). Usage::

    python sweeps/profile_step.py [--sizes 64 256 512] [--cap 20000] [--w 1.0] [--json PATH]

Run it under ``taskset -c 0`` to see the cost without XLA:CPU's thread-pool task split.

``--lanes B`` instead times ``B`` lanes on random maps of each size (25 % obstacles, one map
per lane, at most ``--cap`` steps; timed minus a one-step run, so setup and path read-back
drop out) and prints the time per lane-slot (a finished lane keeps its slot and does masked
no-op work), the fraction of busy slots and the number of fused ops in the loop body, e.g.
``--sizes 20 --lanes 64 256 1024 4096 --cap 30``.
"""

from __future__ import annotations

import argparse
import functools
import re

import jax
import jax.numpy as jnp

from jaxplan.search import search_batched
from jaxplan_experiments import timing


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", type=int, nargs="*", default=[64, 256, 512])
    ap.add_argument("--cap", type=int, default=20000)
    ap.add_argument("--w", type=float, default=1.0)
    ap.add_argument("--lanes", type=int, nargs="*", default=None, help="random maps, B lanes each")
    timing.add_options(ap, repeats=3)
    args = ap.parse_args(argv)
    with timing.Suite.from_args(args, "profile_step"):
        return _lanes(args) if args.lanes else _one_lane(args)


def _one_lane(args) -> int:
    print("| map | steps | us per expansion | f32[H*W] copies in the HLO (whole program) |")
    print("|---|---:|---:|---:|")
    for n in args.sizes:
        occ = jnp.zeros((1, n, n), bool)
        start = jnp.array([[0, 0]], jnp.int32)
        goal = jnp.array([[n - 1, n - 1]], jnp.int32)
        w = jnp.array([args.w], jnp.float32)
        cap = min(n * n, args.cap)
        fn = jax.jit(functools.partial(search_batched, heuristic="octile", max_steps=cap, backend="jax"))
        compiled = fn.lower(occ, start, goal, w).compile()
        copies = len(re.findall(rf"= f32\[{n * n}\]\{{0\}} copy\(", compiled.as_text()))
        call = functools.partial(compiled, occ, start, goal, w)
        m = timing.measure(lambda c=call: jax.block_until_ready(c()), name=f"{n}x{n}", repeats=args.repeats)
        steps = int(m.result.steps[0])
        print(f"| {n} x {n} | {steps} | {m.median / steps * 1e6:.2f} | {copies} |", flush=True)
    return 0


def _lanes(args) -> int:
    from jaxplan.maps import random_problems

    def timed(occ, start, goal, w, cap, name):
        fn = jax.jit(functools.partial(search_batched, heuristic="octile", max_steps=cap, backend="jax"))
        compiled = fn.lower(occ, start, goal, w).compile()
        call = lambda: jax.block_until_ready(compiled(occ, start, goal, w))  # noqa: E731
        m = timing.measure(call, name=name, repeats=args.repeats)
        return m.median, m.result, compiled.as_text()

    print("| map | lanes | steps | busy slots | us per step | ns per lane-slot | fusions in the loop body |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for n in args.sizes:
        for b in args.lanes:
            occ, start, goal = random_problems(jax.random.key(0), b, (n, n), 0.25)
            w = jnp.full((b,), 0.5, jnp.float32)
            t1, _, _ = timed(occ, start, goal, w, 1, f"{n}x{n} B={b} one step")  # setup, path read-back
            tc, res, hlo = timed(occ, start, goal, w, args.cap, f"{n}x{n} B={b} cap {args.cap}")
            bodies = [c for c in re.split(r"\n(?=%)", hlo) if c.startswith("%wide.region")]
            fusions = len(re.findall(r" fusion\(", max(bodies, key=len))) if bodies else 0
            steps = int(res.steps.max())
            busy = float(res.steps.sum()) / (steps * b)  # finished lanes still take their slot
            t = (tc - t1) / max(1, steps - 1)  # the difference removes the per-call fixed cost
            row = [f"{n} x {n}", b, steps, f"{busy:.2f}", f"{t * 1e6:.1f}", f"{t / b * 1e9:.0f}", fusions]
            print("| " + " | ".join(map(str, row)) + " |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
