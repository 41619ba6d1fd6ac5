"""The fusion's pre-rollout stage per part: `jit(vmap(...))` of each part of `hybrid.prepare`
on the previous part's outputs, and of the whole stage, on the same maps (docs/benchmarks).

    python sweeps/prestage_profile.py --out runs/prestage_profile.json [--maps 1024] [--rounds 7] [--json PATH]

Maps: random 20 x 20 at 15 % (`jaxplan.maps.random_problems(key(1), ...)`, the sweep
benchmark's), the default `HybridConfig` (A*, the concave closing and the path stage on the
native kernels where they are built; the JAX closing and the jaxplan.path functions are timed
too, as their own rows and in a whole stage each). Each part's inputs are
computed once beforehand, so a part's time is its own; the parts run in interleaved rounds
(every round times every part), medians over rounds, in ms per problem.
"""

from __future__ import annotations

import argparse
import os
import sys

import jax
from sweep_bench import save_run

from jaxplan_experiments import timing


def parts(n_maps: int):
    """``{name: (fn, args)}``: the stage's parts, each jitted and vmapped, with its inputs."""
    from jaxplan import backend, grid, hybrid
    from jaxplan import path as jpath
    from jaxplan.grid import _native as native_closing
    from jaxplan.maps import random_problems
    from jaxplan.path import _native as native_trajectory
    from jaxplan.search import search_core

    occ, st, gl = random_problems(jax.random.key(1), n_maps, (20, 20), 0.15)
    p = hybrid.default_params()
    cfg = hybrid.HybridConfig()
    scfg = cfg.search
    cap = scfg.path_capacity(occ.shape[1:])
    scfg = scfg._replace(max_path=cap)
    cap_traj = cfg.traj_capacity(occ.shape[1:])

    def jv(f):
        return jax.jit(jax.vmap(f))

    close = jv(
        lambda o, s, g: grid.close_concave(grid.inflate(o, cfg.robot_radius), s, g, max_pocket=cfg.max_pocket)
    )
    closed = close(occ, st, gl)
    fns = {"inflate + close_concave": (close, (occ, st, gl))}
    if backend.pick(cfg.backend, "closing") == "native":
        close_native = jv(
            lambda o, s, g: native_closing.native_close_concave(
                grid.inflate(o, cfg.robot_radius), s, g, max_pocket=cfg.max_pocket
            )
        )
        fns["inflate + close_concave (native)"] = (close_native, (occ, st, gl))
    search = jv(lambda o, s, g: search_core(o, s, g, w=p.w, config=scfg))
    res = search(closed, st, gl)
    prune = jv(lambda o, path, n: jpath.prune_path(o, path, n, p.clearance, cfg.clear_cap))
    pr = prune(closed, res.path, res.path_len)
    smooth = jv(
        lambda o, nodes, n: jpath.smooth_path(
            o,
            nodes,
            n,
            p.clearance,
            p.corner_trim,
            mode=cfg.smoothing,
            samples=cfg.samples,
            clear_cap=cfg.clear_cap,
        )
    )
    sm = smooth(closed, pr.nodes, pr.n_nodes)
    resample = jv(lambda pts, n: jpath.resample(pts, n, p.spacing, cap_traj))
    native_stage = {}
    if cfg.smoothing in native_trajectory.MODES and backend.pick(cfg.backend, "trajectory") == "native":

        def path_stage(o, path, n, backend):  # prepare's stage after the search, on a backend
            return hybrid.trajectory_stage(o, path, n, p, cfg, backend=backend)

        stage = jv(lambda o, path, n: path_stage(o, path, n, "native"))
        native_stage["prune + smooth + resample (native)"] = (stage, (closed, res.path, res.path_len))

        def jax_stage(o, s, g):  # prepare's stages with the jaxplan.path functions after the search
            c = native_closing.closed_map(grid.inflate(o, cfg.robot_radius), s, g, max_pocket=cfg.max_pocket)
            r = search_core(c, s, g, w=p.w, config=scfg)
            return path_stage(c, r.path, r.path_len, "jax")

        native_stage["whole stage, JAX path stage"] = (jv(jax_stage), (occ, st, gl))
    whole = jv(lambda o, s, g: hybrid.prepare(o, s, g, p, config=cfg))
    whole_jax_closing = {}
    if backend.pick(cfg.backend, "closing") == "native":
        # the stage with the JAX closing instead (the rest unchanged): prepare on the map the
        # JAX closing made, told not to inflate or close again
        rest = cfg._replace(close_concave=False, robot_radius=0.0)

        def jax_closing(o, s, g):
            c = grid.close_concave(grid.inflate(o, cfg.robot_radius), s, g, max_pocket=cfg.max_pocket)
            return hybrid.prepare(c, s, g, p, config=rest)

        whole_jax_closing["whole prepare, JAX closing"] = (jv(jax_closing), (occ, st, gl))
    return {
        **fns,
        "A* (search_core)": (search, (closed, st, gl)),
        "prune_path": (prune, (closed, res.path, res.path_len)),
        "smooth_path": (smooth, (closed, pr.nodes, pr.n_nodes)),
        "resample": (resample, (sm.points, sm.n_points)),
        **native_stage,
        "whole prepare": (whole, (occ, st, gl)),
        **whole_jax_closing,
    }, scfg.backend


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--maps", type=int, default=1024)
    timing.add_options(ap, repeats=7, aliases=("--rounds",))
    ap.add_argument("--out", default="runs/prestage_profile.json")
    args = ap.parse_args(argv)
    load_before = os.getloadavg()
    fns, backend = parts(args.maps)
    calls = {name: (lambda fn=fn, a=a: jax.block_until_ready(fn(*a))) for name, (fn, a) in fns.items()}
    with timing.Suite.from_args(args, "prestage_profile"):
        # one untimed round compiles every part, then interleaved rounds
        times = timing.interleave(calls, repeats=args.repeats)
        ms = {name: m.median / args.maps * 1e3 for name, m in times.items()}
        total = ms["whole prepare"]
        for name, v in ms.items():
            print(f"{name:34s} {v:.4f} ms/problem ({v / total:.0%} of the whole stage)")
    save_run(
        args.out, load_before, maps=args.maps, rounds=args.repeats, search_backend=backend, ms_per_problem=ms
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
