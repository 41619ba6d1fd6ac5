"""Time jaxplan's A* on the MovingAI sample (arena, den312d, random512-10-0).

w = 0.5, octile heuristic, no corner cutting. For each map: compile time of the batched and
of the one-query function (``jit(...).lower(...).compile()``), then the median over
``--repeats`` runs (``block_until_ready``) of

* batched: the map's queries in ``vmap``-ped chunks of ``--batch`` (all queries of arena and
  den312d in one call; random512 in chunks, ``--r512-queries`` of its queries, spread over
  all buckets), per query = total / queries;
* unbatched: ``--single`` queries (a spread sample), one query per call, per query = median.

Prints a markdown table after a one-line summary of the machine (the pyperf file of
``--json PATH`` records the machine and the versions in full). Usage:
``python sweeps/movingai_timing.py [--repeats 5] [--batch 64] [--single 20] [--json PATH]``.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time

import jax
import jax.numpy as jnp
import numpy as np

import jaxplan
from jaxplan.maps import find, read_map, read_scen
from jaxplan_experiments import timing


def median_time(fn, repeats, name):
    """Median seconds of ``repeats`` calls of ``fn()`` (no warm-up: the function is compiled)."""
    return timing.measure(lambda: jax.block_until_ready(fn()), name=name, repeats=repeats, warmups=0).median


def one(o, s, g, w, max_path):
    return jaxplan.astar(o, s, g, w=w, heuristic="octile", max_path=max_path, backend="jax")


def time_map(name, batch, n_queries, n_single, repeats, max_path):
    occ = jnp.asarray(read_map(find(f"{name}.map")))
    scen = read_scen(find(f"{name}.map.scen"))
    q_all = len(scen.bucket)
    idx = np.linspace(0, q_all - 1, min(n_queries or q_all, q_all)).round().astype(int)
    starts, goals = jnp.asarray(scen.start_rc[idx]), jnp.asarray(scen.goal_rc[idx])
    q = len(idx)
    b = min(batch, q)
    n_chunks = -(-q // b)
    pad = n_chunks * b - q
    s_pad = jnp.concatenate([starts, jnp.repeat(starts[-1:], pad, 0)]).reshape(n_chunks, b, 2)
    g_pad = jnp.concatenate([goals, jnp.repeat(goals[-1:], pad, 0)]).reshape(n_chunks, b, 2)
    w = jnp.float32(0.5)
    fb = jax.jit(jax.vmap(lambda o, s, g, w: one(o, s, g, w, max_path), in_axes=(None, 0, 0, None)))
    t0 = time.perf_counter()
    cb = fb.lower(occ, s_pad[0], g_pad[0], w).compile()
    compile_b = time.perf_counter() - t0
    res = [cb(occ, s_pad[k], g_pad[k], w) for k in range(n_chunks)]
    statuses = np.concatenate([np.asarray(r.status) for r in res])[:q]
    assert (statuses == 0).all(), np.unique(statuses, return_counts=True)
    t_batched = median_time(
        lambda: [cb(occ, s_pad[k], g_pad[k], w).cost for k in range(n_chunks)], repeats, f"{name} batched"
    )

    fs = jax.jit(lambda o, s, g, w: one(o, s, g, w, max_path))
    t0 = time.perf_counter()
    cs = fs.lower(occ, starts[0], goals[0], w).compile()
    compile_s = time.perf_counter() - t0
    sidx = np.linspace(0, q - 1, min(n_single, q)).round().astype(int)
    per = [
        median_time(lambda i=i: cs(occ, starts[i], goals[i], w).cost, repeats, f"{name} unbatched")
        for i in sidx
    ]
    return dict(
        name=name,
        shape=tuple(occ.shape),
        queries=q,
        of=q_all,
        batch=b,
        compile_b=compile_b,
        compile_s=compile_s,
        batched_total=t_batched,
        batched_per=t_batched / q,
        single_n=len(sidx),
        single_per=statistics.median(per),
    )


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    timing.add_options(ap, repeats=5)
    ap.add_argument("--batch", type=int, default=320, help="chunk size (arena, den312d: all in one)")
    ap.add_argument("--r512-batch", type=int, default=64)
    ap.add_argument("--r512-queries", type=int, default=256)
    ap.add_argument("--single", type=int, default=20, help="queries timed one per call")
    args = ap.parse_args(argv)
    with timing.Suite.from_args(args, "movingai_timing"):
        rows = [
            time_map("arena", args.batch, None, args.single, args.repeats, None),
            time_map("den312d", args.batch, None, args.single, args.repeats, None),
            time_map("random512-10-0", args.r512_batch, args.r512_queries, args.single, args.repeats, 2048),
        ]
    dev = jax.devices()[0]
    print(
        f"Machine: {platform.machine()}, {os.cpu_count()} CPUs; device {dev.platform}:{dev.device_kind}; "
        f"jax {jax.__version__}; w=0.5, octile, no_corner_cutting; median of {args.repeats}\n"
    )
    print(
        "| map | size (H x W) | queries timed | batch | compile batched (s) | compile single (s) "
        "| batched total (s) | batched per query (ms) | unbatched per query (ms, n) | speed-up |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for r in rows:
        print(
            f"| {r['name']} | {r['shape'][0]} x {r['shape'][1]} | {r['queries']} of {r['of']} | {r['batch']} "
            f"| {r['compile_b']:.2f} | {r['compile_s']:.2f} | {r['batched_total']:.3f} "
            f"| {r['batched_per'] * 1e3:.3f} | {r['single_per'] * 1e3:.3f} ({r['single_n']}) "
            f"| {r['single_per'] / r['batched_per']:.1f}x |"
        )


if __name__ == "__main__":
    main()
