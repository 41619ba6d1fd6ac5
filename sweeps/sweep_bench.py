"""Benchmarks of the batched APF / hybrid rollouts and of parameter sweeps (BENCHMARKS.md, "Sweeps").

    python sweeps/sweep_bench.py --out runs/sweep_bench.json            # everything (~15 min)
    python sweeps/sweep_bench.py --only apf,hybrid                       # the in-process parts
    python sweeps/sweep_bench.py --quick                                 # small sizes (tests)

Parts (each on seeded random maps of density 0.15, the paper's Table 3 parameters):

* ``apf``: APF alone on 4096 maps of 20 x 20: ``jax.jit(jax.vmap(apf_plan))`` against a
  Python loop of the single jitted ``apf_plan`` (on the first 256 maps), and the engine's
  lane counters (cost per lane-step, useful fraction of the lane-steps);
* ``hybrid``: ``jax.jit(jax.vmap(hybrid_plan))`` over 1024 maps, its pre-rollout stage
  (``hybrid.prepare``) alone (also once per A* backend, ``jax`` and ``native``), and a loop
  of the single jitted ``hybrid_plan``;
* ``sweep``: ``run_sweep`` of 4 w x 4 k_att x 4 k_rep x 4 rho0 on 1,000 maps of 20 x 20, on
  100 maps of 64 x 64 and on 10,000 maps of 20 x 20; each in a fresh process whose peak RSS
  is read back (``resource.getrusage``).

Timings are medians over ``--repeats`` calls after a warm-up call (compilation excluded and
reported apart); every call blocks until its results are ready.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time

import jax
import jax.numpy as jnp
import numpy as np

from jaxplan import apf, hybrid
from jaxplan.apf import _engine as engine
from jaxplan.maps import random_problems
from jaxplan_experiments import timing

DENSITY = 0.15
FULL_GRID = {"w": [0.5, 0.6, 0.8, 1.0], "k_att": [10.0, 20.0, 30.0, 40.0], "k_rep": [5.0, 10.0, 20.0, 40.0]}
FULL_GRID["rho0"] = [1.0, 1.5, 2.0, 3.0]


def _median_time(fn, *args, repeats: int, name: str):
    m = timing.measure(lambda: jax.block_until_ready(fn(*args)), name=name, repeats=repeats)
    return m.result, m.median, [round(t, 4) for t in m.values]


def _compile_time(jitted, *args) -> float:
    t0 = time.perf_counter()
    jitted.lower(*args).compile()
    return time.perf_counter() - t0


def _interleaved(batched, single, args, n_loop: int, rounds: int, name: str):
    """Median seconds of one batched call and of a Python loop of single calls over the first
    ``n_loop`` problems (per call), measured in alternation (this machine's speed drifts by tens of
    percent between minutes; alternating keeps the ratio honest). Returns the last outputs."""
    jax.block_until_ready(batched(*args))
    jax.block_until_ready(single(*(a[0] for a in args)))
    calls = {
        f"{name} batched": lambda: jax.block_until_ready(batched(*args)),
        f"{name} loop of {n_loop}": lambda: jax.block_until_ready(
            [single(*(a[i] for a in args)) for i in range(n_loop)]
        ),
    }
    m = timing.interleave(calls, repeats=rounds, warmups=0)
    b, lp = m[f"{name} batched"], m[f"{name} loop of {n_loop}"]
    return b.result, lp.result, b.median, lp.median / n_loop, [round(t, 4) for t in b.values]


def engine_problems(st, gl, apf_params) -> engine.Problems:
    """One static problem per map (map ``i``, no trajectory, no moving obstacles), every one
    with the same gains: the engine's own input for ``apf_plan``'s batch."""
    n = st.shape[0]
    return engine.Problems(
        jnp.arange(n, dtype=jnp.int32),
        jnp.zeros(n, jnp.int32),
        jnp.zeros(n, jnp.int32),
        st.astype(jnp.float32),
        gl.astype(jnp.float32),
        jax.tree.map(lambda x: jnp.broadcast_to(x, (n,)), apf_params),
        jnp.zeros((n, 0, 2, 2)),
        jnp.zeros((n, 0)),
    )


def bench_apf(n_maps: int, n_loop: int, repeats: int, backend: str = "auto") -> dict:
    occ, st, gl = random_problems(jax.random.key(0), n_maps, (20, 20), DENSITY)
    p = hybrid.default_params()
    cfg = apf.APFConfig(record="none", backend=backend)
    batched = jax.jit(jax.vmap(lambda o, s, g: hybrid.apf_plan(o, s, g, p, config=cfg)))
    single = jax.jit(lambda o, s, g: hybrid.apf_plan(o, s, g, p, config=cfg))
    compile_s = _compile_time(batched, occ, st, gl)
    name = f"apf {backend}"
    out, res, t_batch, t_loop, times = _interleaved(batched, single, (occ, st, gl), n_loop, repeats, name)
    steps = np.asarray(out.steps)
    # the engine's own counters for the same call
    pb = engine_problems(st, gl, p.apf)
    run = jax.jit(lambda o, pb: engine.run_batch(o, jnp.zeros((1, 1, 2)), pb, config=cfg, use_traj=False))
    (_, stats), t_engine, _ = _median_time(run, occ, pb, repeats=repeats, name=f"{name} run_batch")
    lanes = int(stats.lanes)
    slots = int(stats.slots)
    loop_steps = np.asarray([int(r.steps) for r in res])
    return {
        "backend": backend,
        "maps": n_maps,
        "compile_s": round(compile_s, 2),
        "batched_ms_per_run": t_batch / n_maps * 1e3,
        "batched_times_s": times,
        "mean_steps": float(steps.mean()),
        "max_steps": int(steps.max()),
        "us_per_useful_step": t_batch / float(np.sum(steps + 1)) * 1e6,
        "engine_lanes": lanes,
        "engine_us_per_lane_slot": t_engine / slots * 1e6,
        "useful_fraction": int(stats.useful) / slots,
        "loop_maps": n_loop,
        "loop_ms_per_run": t_loop * 1e3,
        "loop_us_per_step": t_loop / float(np.mean(loop_steps + 1)) * 1e6,
        "speedup_vs_loop": t_loop / (t_batch / n_maps),
        "status_counts": np.bincount(np.asarray(out.status), minlength=7).tolist(),
    }


def bench_hybrid(n_maps: int, n_loop: int, repeats: int, backend: str = "auto") -> dict:
    occ, st, gl = random_problems(jax.random.key(1), n_maps, (20, 20), DENSITY)
    p = hybrid.default_params()
    cfg = hybrid.HybridConfig(apf=apf.APFConfig(record="none", backend=backend), backend=backend)
    full = jax.jit(jax.vmap(lambda o, s, g: hybrid.hybrid_plan(o, s, g, p, config=cfg)))
    pre = jax.jit(jax.vmap(lambda o, s, g: hybrid.prepare(o, s, g, p, config=cfg)))
    single = jax.jit(lambda o, s, g: hybrid.hybrid_plan(o, s, g, p, config=cfg))
    compile_s = _compile_time(full, occ, st, gl)
    name = f"hybrid {backend}"
    out, _, t_full, t_loop, _ = _interleaved(full, single, (occ, st, gl), n_loop, max(1, repeats // 2), name)
    _, t_pre, _ = _median_time(pre, occ, st, gl, repeats=repeats, name=f"{name} prepare")
    # the pre-rollout stage on each A* backend (same maps, same run; BENCHMARKS.md)
    from jaxplan import backend as backends

    pre_by = {}
    for search in ("jax", "native"):
        try:
            backends.resolve(search)
        except (RuntimeError, ValueError):
            continue
        c = cfg._replace(backend=search)
        fn = jax.jit(jax.vmap(lambda o, s, g, c=c: hybrid.prepare(o, s, g, p, config=c)))
        t = _median_time(fn, occ, st, gl, repeats=repeats, name=f"{name} prepare, A* {search}")[1]
        pre_by[search] = t / n_maps * 1e3
    return {
        "backend": backend,
        "maps": n_maps,
        "compile_s": round(compile_s, 2),
        "batched_ms_per_run": t_full / n_maps * 1e3,
        "prestage_ms_per_problem": t_pre / n_maps * 1e3,
        "prestage_ms_per_problem_by_backend": pre_by,
        "loop_maps": n_loop,
        "loop_ms_per_run": t_loop * 1e3,
        "speedup_vs_loop": t_loop / (t_full / n_maps),
        "mean_rollout_steps": float(np.asarray(out.rollout.steps).mean()),
        "status_counts": np.bincount(np.asarray(out.status), minlength=7).tolist(),
    }


_CHILD = """
import json, resource, sys
from jaxplan.sweep import SweepSpec, run_sweep
a = json.loads(sys.argv[1])
spec = SweepSpec("hybrid", a["maps"], a["size"], a["density"], 0, a["params"], None, a.get("static", {}), a["memory"])
s = run_sweep(spec, a["out"], progress=False, load=False)
s["maxrss_mib"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
print("RESULT " + json.dumps(s))
"""


def bench_sweep(
    maps: int, size: int, params: dict, memory: float = 2.0, backend: str = "auto", python: str | None = None
) -> dict:
    """``run_sweep`` of the hybrid over ``params`` in a fresh process of ``python`` (default this
    interpreter; sweeps/wheel_bench.py passes an installed wheel's), its summary and peak RSS."""
    with tempfile.TemporaryDirectory() as tmp:
        arg = dict(
            maps=maps,
            size=size,
            density=DENSITY,
            params=params,
            memory=memory,
            out=tmp,
            static={"backend": backend},
        )
        t0 = time.perf_counter()
        proc = subprocess.run(
            [python or sys.executable, "-c", _CHILD, json.dumps(arg)],
            capture_output=True,
            text=True,
            check=True,
            cwd=tmp,  # not the checkout: the child imports the jaxplan its interpreter has installed
        )
        wall = time.perf_counter() - t0
    line = next(ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT "))
    s = json.loads(line[7:])
    n_combo = int(np.prod([len(v) for v in params.values()]))
    s.update(
        maps=maps,
        size=size,
        combos=n_combo,
        process_wall_s=round(wall, 1),
        runs_per_s=s["runs"] / s["run_s"],
        backend=backend,
    )
    return s


def _cpu_name() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine() -> dict:
    return {
        "cpu": _cpu_name(),
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "jax": jax.__version__,
        "backend": jax.default_backend(),
        "devices": [str(d) for d in jax.devices()],
        "load_average": os.getloadavg(),
    }


def lanes_text(a: dict) -> str:
    """How the batch ran: the JAX engine's lane count, or the native kernel's threads."""
    return "one problem per thread" if a["backend"] == "native" else f"{a['engine_lanes']} lanes"


def render(res: dict) -> str:
    out = []
    m = res["machine"]
    out.append(
        f"machine: {m['cpu']}, {m['cores']} cores, jax {m['jax']} ({m['backend']}), load {m['load_average']}"
    )
    for a in res.get("apf", []):
        out += [
            "",
            f"APF alone, backend={a['backend']}, {a['maps']} maps 20x20 (mean {a['mean_steps']:.0f} steps, "
            f"max {a['max_steps']}):",
            "| | ms per run | us per lane-step |",
            "|---|---:|---:|",
            f"| jit(vmap(apf_plan)), {lanes_text(a)} | {a['batched_ms_per_run']:.4f} | "
            f"{a['engine_us_per_lane_slot']:.3f} per slot, {a['us_per_useful_step']:.3f} per useful step |",
            f"| loop of single jitted apf_plan ({a['loop_maps']} maps) | {a['loop_ms_per_run']:.3f} | "
            f"{a['loop_us_per_step']:.2f} |",
            f"speed-up {a['speedup_vs_loop']:.1f}x; useful fraction of lane-steps {a['useful_fraction']:.2f}; "
            f"compile {a['compile_s']} s",
        ]
    for h in res.get("hybrid", []):
        out += [
            "",
            f"hybrid, backend={h['backend']}, {h['maps']} maps 20x20: jit(vmap(hybrid_plan)) {h['batched_ms_per_run']:.3f} ms/run "
            f"(pre-rollout stage {h['prestage_ms_per_problem']:.3f} ms/problem); loop of single "
            f"{h['loop_ms_per_run']:.2f} ms/run ({h['speedup_vs_loop']:.1f}x); compile {h['compile_s']} s",
            "pre-rollout stage by A* backend: "
            + ", ".join(
                f"{k} {v:.4f} ms/problem" for k, v in h.get("prestage_ms_per_problem_by_backend", {}).items()
            ),
        ]
    for s in res.get("sweep", []):
        out.append(
            f"sweep (backend={s.get('backend', 'auto')}) {s['maps']} maps {s['size']}x{s['size']} x {s['combos']} combos: {s['runs']} runs in "
            f"{s['run_s']:.1f} s after {s['compile_s']:.1f} s compile = {s['runs_per_s']:.0f} runs/s; chunk "
            f"{s['chunk_maps']} maps; peak RSS {s['maxrss_mib']:.0f} MiB"
        )
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=None, help="write the results as JSON here")
    ap.add_argument("--only", default="apf,hybrid,sweep", help="comma list of apf, hybrid, sweep")
    timing.add_options(ap, repeats=5)
    ap.add_argument("--quick", action="store_true", help="small sizes (a smoke test)")
    ap.add_argument(
        "--backends", default="native,jax", help="comma list of rollout backends to time (auto, native, jax)"
    )
    args = ap.parse_args(argv)
    parts = set(args.only.split(","))
    res: dict = {"machine": machine(), "command": " ".join(sys.argv)}
    if args.quick:
        sizes = dict(apf=(128, 16), hybrid=(64, 8))
        sweeps = [(16, 12, {"w": [0.5, 1.0], "k_rep": [5.0, 20.0]})]
    else:
        sizes = dict(apf=(4096, 256), hybrid=(1024, 64))
        sweeps = [(1000, 20, FULL_GRID), (100, 64, FULL_GRID), (10000, 20, FULL_GRID)]
    backends = args.backends.split(",")
    with timing.Suite.from_args(args, "sweep_bench"):
        if "apf" in parts:
            res["apf"] = [bench_apf(*sizes["apf"], repeats=args.repeats, backend=b) for b in backends]
        if "hybrid" in parts:
            res["hybrid"] = [
                bench_hybrid(*sizes["hybrid"], repeats=args.repeats, backend=b) for b in backends
            ]
        if "sweep" in parts:
            res["sweep"] = [bench_sweep(m, s, p, backend=b) for b in backends for m, s, p in sweeps]
            for r in res["sweep"]:  # the sweep's own run_s (after compilation, a fresh process)
                timing.record(f"sweep {r['backend']} {r['maps']} maps {r['size']}x{r['size']}", [r["run_s"]])
        res["machine"]["load_average_end"] = os.getloadavg()
        res["maxrss_mib_this_process"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        print(render(res))
    if args.out:
        save_json(args.out, res)
    return 0


def save_run(path: str, load_before, **fields) -> None:
    """Write a fresh-process benchmark's results to ``path``: the machine, the load before and
    after, the date, then ``fields``."""
    doc = {"machine": machine(), "load_before": load_before, "load_after": os.getloadavg()}
    doc["date"] = time.strftime("%Y-%m-%d %H:%M")
    save_json(path, {**doc, **fields})


def save_json(path: str, res: dict) -> None:
    """Write a benchmark's results to ``path`` (its folder made if needed)."""
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    with open(path, "w") as fh:
        json.dump(res, fh, indent=1)


if __name__ == "__main__":
    raise SystemExit(main())
