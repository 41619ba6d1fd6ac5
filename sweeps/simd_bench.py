"""The native rollout kernel's forms (scalar, 8 AVX2 lanes, 16 AVX-512 lanes) and the cost of
recording, interleaved in one process.

    python sweeps/simd_bench.py --only matmul,targets --json runs/targets.pyperf.json --out runs/targets.json
    python sweeps/simd_bench.py --out runs/simd_bench.json           # everything, ~5 min
    python sweeps/simd_bench.py --quick                              # a smoke test

``targets`` measures the rows of the rollouts' targets: ``jax.jit(jax.vmap(hybrid.apf_plan))``
on 4096 random 20 x 20 maps (15 % obstacles, Table 3 gains, the native backend on all the
kernel's threads), the default ``record="full"`` and ``record="none"``, on every form this CPU
has (:func:`jaxplan.native.rollout_forms`), all in interleaved rounds: nanoseconds per
problem-step (the sum of ``steps + 1``), that rate as a share of XLA's float32 matrix product
rate at 1,000 flops a problem-step (``matmul``), and ``full`` / ``none`` (the median of the
per-round ratios). Every form's rollouts are checked bit-equal to the scalar form's.

The other parts: each round times, on one and on two threads (``$JAXPLAN_NATIVE_THREADS``, read
by the kernel at every call), every form (:func:`jaxplan.native.rollout_lanes`) on the same
batch: APF alone on 4096 random 20 x 20 maps (``record="none"``) and the fusion's rollout stage
on 1024 maps (``jax.jit(jax.vmap(hybrid.follow))`` on trajectories prepared once). The ratios
are medians of per-round ratios against the scalar form, so load drift on a shared machine
hits every form alike. The same calls capped at one step estimate the XLA work around the
kernel (map inflation, window packing), reported apart. XLA's float32 matrix product
(2048 x 2048) gives the machine's rate the rollouts are compared with (at 1,000 flops per
problem-step, the 7 x 7 window's force). Then the hybrid sweep of sweeps/sweep_bench.py
(1,000 maps x 256 combinations, each in a fresh process; ``$JAXPLAN_NATIVE_SIMD`` picks the
form), alternating the forms. The load (``os.getloadavg()``) is printed with every part.
"""

from __future__ import annotations

import argparse
import os
import runpy
from pathlib import Path

import jax
import numpy as np

from jaxplan import apf, hybrid
from jaxplan import native as jn
from jaxplan.maps import random_problems
from jaxplan_experiments import timing
from jaxplan_experiments.bench import environment, finish

#: the kernel's forms by name: the lanes each steps at once ($JAXPLAN_NATIVE_SIMD's values)
ALL_FORMS = {"scalar": 1, "8 lanes": 8, "16 lanes": 16}


def forms() -> dict[str, int]:
    """The forms this CPU and build run, by name."""
    have = jn.rollout_forms()
    return {name: k for name, k in ALL_FORMS.items() if k in have}


def _load() -> str:
    return "load " + " ".join(f"{x:.2f}" for x in os.getloadavg())


def _blocking(fn, args, lanes: int | None = None):
    """A call of ``fn(*args)`` that blocks on its results (on the kernel form of ``lanes``)."""

    def call():
        if lanes is not None:
            jn.rollout_lanes(lanes)
        return jax.block_until_ready(fn(*args))

    return call


def _bit_equal(a, b) -> bool:
    """Every field of two rollouts the same to the last bit."""
    return all(
        np.array_equal(np.asarray(getattr(a, f)).view(np.int32), np.asarray(getattr(b, f)).view(np.int32))
        if np.asarray(getattr(a, f)).dtype == np.float32
        else np.array_equal(getattr(a, f), getattr(b, f))
        for f in a._fields
    )


def _case(name: str, make, args, rounds: int) -> dict:
    """``make(max_steps)`` -> jitted batch function of ``args``; every form, 1 and 2 threads."""
    full, capped = make(None), make(1)
    fm = forms()
    outs = {}
    for form, lanes in fm.items():
        jn.rollout_lanes(lanes)
        outs[form] = jax.tree.map(np.asarray, full(*args))
        jax.block_until_ready(capped(*args))
    a = outs["scalar"]
    same = all(_bit_equal(a, b) for b in outs.values())
    steps = int(np.sum(a.steps.astype(np.int64) + 1))
    res = {"case": name, "problems": int(a.steps.shape[0]), "problem_steps": steps, "bit_equal": bool(same)}
    res["mean_steps"] = float(a.steps.mean())
    res["status_counts"] = np.bincount(a.status, minlength=7).tolist()
    old = os.environ.get("JAXPLAN_NATIVE_THREADS")
    for threads in (1, 2):
        os.environ["JAXPLAN_NATIVE_THREADS"] = str(threads)
        calls = {
            f"{name}, {threads} thread(s), {form}": _blocking(full, args, lanes) for form, lanes in fm.items()
        }
        calls[f"{name}, {threads} thread(s), one step"] = _blocking(capped, args)
        m = timing.interleave(calls, repeats=rounds, warmups=0, cpu=True)
        m = {k.rsplit(", ", 1)[1]: v for k, v in m.items()}
        med = {form: m[form].median for form in fm}
        ar = m["one step"].median
        kern = {form: max(med[form] - ar, 1e-9) for form in fm}
        res[f"threads_{threads}"] = {
            "batch_s": med,
            "around_s": ar,
            "us_per_problem_step": {form: med[form] / steps * 1e6 for form in fm},
            "kernel_us_per_problem_step": {form: kern[form] / steps * 1e6 for form in fm},
            "ratio_batch": {form: timing.ratio(m["scalar"].values, m[form].values) for form in fm},
            "ratio_kernel": {form: kern["scalar"] / kern[form] for form in fm},
            "cpu_s": {form: m[form].cpu_median for form in fm},
            "ratio_cpu": {form: timing.ratio(m["scalar"].cpu, m[form].cpu) for form in fm},
            "load": os.getloadavg(),
        }
        r = res[f"threads_{threads}"]
        per = ", ".join(
            f"{form} {r['us_per_problem_step'][form]:.4f} (x{r['ratio_batch'][form]:.2f}; kernel alone "
            f"x{r['ratio_kernel'][form]:.2f}; CPU x{r['ratio_cpu'][form]:.2f})"
            for form in fm
        )
        print(
            f"{name}, {threads} thread(s): us per problem-step, speed-up over scalar: {per}; "
            f"{ar * 1e3:.1f} ms around the kernel; {_load()}",
            flush=True,
        )
    if old is None:
        os.environ.pop("JAXPLAN_NATIVE_THREADS", None)
    else:
        os.environ["JAXPLAN_NATIVE_THREADS"] = old
    jn.rollout_lanes(True)
    return res


RECORDS = ("full", "none")


def targets_case(n: int, rounds: int) -> dict:
    """The targets' rows: ``jax.jit(jax.vmap(hybrid.apf_plan))`` on ``n`` random 20 x 20 maps,
    Table 3 gains, ``record="full"`` (the default) and ``"none"``, every form, all threads."""
    occ, st, gl = random_problems(jax.random.key(0), n, (20, 20), 0.15)  # sweep_bench's APF maps
    p = hybrid.default_params()
    fns = {}
    for rec in RECORDS:
        cfg = apf.APFConfig(record=rec, backend="native")
        fns[rec] = jax.jit(jax.vmap(lambda o, s, g, cfg=cfg: hybrid.apf_plan(o, s, g, p, config=cfg)))
    fm = forms()
    outs = {}
    for form, lanes in fm.items():
        jn.rollout_lanes(lanes)
        for rec, fn in fns.items():
            outs[form, rec] = jax.tree.map(np.asarray, fn(occ, st, gl))
    a = outs["scalar", "full"]
    same = all(_bit_equal(outs["scalar", rec], outs[form, rec]) for form in fm for rec in RECORDS)
    steps = int(np.sum(a.steps.astype(np.int64) + 1))
    calls = {f"apf_plan {n} maps, {form}, record={rec}": _blocking(fns[rec], (occ, st, gl), lanes)
             for form, lanes in fm.items() for rec in RECORDS}  # fmt: skip
    m = timing.interleave(calls, repeats=rounds, warmups=1, cpu=True)
    m = {tuple(k.split(", ")[1:]): v for k, v in m.items()}
    rows = {}
    for form in fm:
        for rec in RECORDS:
            v = m[form, f"record={rec}"]
            rows[f"{form}, record={rec}"] = {
                "ns_per_problem_step": v.median / steps * 1e9,
                "cpu_ns_per_problem_step": v.cpu_median / steps * 1e9,
                "batch_s": v.median,
            }
        full, none = m[form, "record=full"], m[form, "record=none"]
        rows[f"{form}, full / none"] = {
            "ratio": timing.ratio(full.values, none.values),
            "ratio_cpu": timing.ratio(full.cpu, none.cpu),
        }
    res = {
        "problems": n,
        "problem_steps": steps,
        "mean_steps": float(a.steps.mean()),
        "threads": int(os.environ.get("JAXPLAN_NATIVE_THREADS") or os.cpu_count() or 1),
        "bit_equal": bool(same),
        "rows": rows,
        "load": os.getloadavg(),
    }
    for form in fm:
        r = rows[f"{form}, full / none"]
        print(
            f"apf_plan {n} maps, {form}: ns per problem-step full "
            f"{rows[f'{form}, record=full']['ns_per_problem_step']:.1f}, none "
            f"{rows[f'{form}, record=none']['ns_per_problem_step']:.1f}; full / none {r['ratio']:.2f} "
            f"(CPU time {r['ratio_cpu']:.2f}); {_load()}",
            flush=True,
        )
    jn.rollout_lanes(True)
    return res


def apf_case(n: int, rounds: int) -> dict:
    occ, st, gl = random_problems(jax.random.key(0), n, (20, 20), 0.15)  # sweep_bench's APF maps
    p = hybrid.default_params()

    def make(cap):
        cfg = apf.APFConfig(record="none", backend="native", **({} if cap is None else {"max_steps": cap}))
        return jax.jit(jax.vmap(lambda o, s, g: hybrid.apf_plan(o, s, g, p, config=cfg)))

    return _case(f"APF alone, {n} maps 20x20", make, (occ, st, gl), rounds)


def fusion_case(n: int, rounds: int) -> dict:
    occ, st, gl = random_problems(jax.random.key(1), n, (20, 20), 0.15)  # sweep_bench's hybrid maps
    p = hybrid.default_params()
    base = hybrid.HybridConfig(apf=apf.APFConfig(record="none", backend="native"))
    plan = jax.jit(jax.vmap(lambda o, s, g: hybrid.prepare(o, s, g, p, config=base)))(occ, st, gl)

    def make(cap):
        a = apf.APFConfig(record="none", backend="native", **({} if cap is None else {"max_steps": cap}))
        cfg = base._replace(apf=a)
        return jax.jit(jax.vmap(lambda o, s, g, pl: hybrid.follow(o, s, g, pl, p.apf, config=cfg)))

    return _case(f"fusion rollouts, {n} maps 20x20", make, (occ, st, gl, plan), rounds)


def _capped_sweep(sb: dict, maps: int, grid: dict) -> float:
    """run_s of sweeps/sweep_bench.py's sweep child with ``max_steps=1`` (a fresh process)."""
    import json
    import subprocess
    import sys
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        arg = dict(maps=maps, size=20, density=sb["DENSITY"], params=grid, memory=2.0, out=tmp)
        arg["static"] = {"backend": "native", "max_steps": 1}
        proc = subprocess.run(
            [sys.executable, "-c", sb["_CHILD"], json.dumps(arg)],
            capture_output=True,
            text=True,
            check=True,
            cwd=tmp,
        )
    line = next(ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT "))
    return float(json.loads(line[7:])["run_s"])


def sweep_case(maps: int, rounds: int, quick: bool) -> dict:
    sb = runpy.run_path(str(Path(__file__).with_name("sweep_bench.py")))
    grid = {"w": [0.5, 1.0], "k_rep": [5.0, 20.0]} if quick else sb["FULL_GRID"]
    fm = forms()
    out = {form: [] for form in fm}
    old = os.environ.get(jn.SIMD_ENV)
    for _ in range(rounds):
        for form, lanes in fm.items():
            os.environ[jn.SIMD_ENV] = "0" if lanes == 1 else str(lanes)
            s = sb["bench_sweep"](maps, 20, grid, backend="native")
            out[form].append(s)
            print(
                f"sweep {maps} maps x {s['combos']} combos, {form}: {s['runs']} runs in {s['run_s']:.2f} s "
                f"after {s['compile_s']:.1f} s compile; {_load()}",
                flush=True,
            )
    # the same sweep with rollouts capped at one step: the work around the rollouts (maps,
    # searches, trajectories, packing, metrics, writing the results)
    os.environ.pop(jn.SIMD_ENV, None)
    capped = _capped_sweep(sb, maps, grid)
    print(f"the same sweep, rollouts capped at 1 step: {capped:.2f} s; {_load()}", flush=True)
    if old is None:
        os.environ.pop(jn.SIMD_ENV, None)
    else:
        os.environ[jn.SIMD_ENV] = old
    # the sweeps' own run_s (after compilation, one fresh process each)
    rec = {
        form: timing.record(f"sweep {maps} maps, {form}", [s["run_s"] for s in v]) for form, v in out.items()
    }
    run_s = {form: m.values for form, m in rec.items()}
    return {
        "capped_run_s": capped,
        "maps": maps,
        "combos": next(iter(out.values()))[0]["combos"],
        "run_s": run_s,
        "median_run_s": {form: m.median for form, m in rec.items()},
        "load": os.getloadavg(),
    }


def matmul_case(n: int, rounds: int) -> dict:
    """XLA's float32 matrix product on this CPU (``n x n`` by ``n x n``, all threads XLA uses):
    GFLOP/s, the rate the rollouts are compared with at 1,000 flops per lane-step."""
    import jax.numpy as jnp

    a = jax.random.normal(jax.random.key(0), (n, n), jnp.float32)
    b = jax.random.normal(jax.random.key(1), (n, n), jnp.float32)
    mm = jax.jit(jnp.matmul)
    t = timing.measure(_blocking(mm, (a, b)), name=f"matmul {n}x{n}", repeats=rounds).median
    res = {"n": n, "s": t, "gflops": 2.0 * n**3 / t / 1e9, "load": os.getloadavg()}
    print(f"matmul {n} x {n} float32: {res['gflops']:.1f} GFLOP/s; {_load()}", flush=True)
    return res


def against_matmul(res: dict) -> None:
    """The rollouts' rate at 1,000 flops per problem-step as a fraction of the matmul rate."""
    g = res["matmul"]["gflops"]

    def frac(ns: float) -> float:
        return 1e3 / (ns * 1e-9) / 1e9 / g

    for case in ("apf", "fusion"):
        if case in res:
            r = res[case]["threads_2"]["us_per_problem_step"]
            res[case]["fraction_of_matmul"] = {form: frac(us * 1e3) for form, us in r.items()}
            text = ", ".join(f"{form} {x:.3f}" for form, x in res[case]["fraction_of_matmul"].items())
            print(
                f"{case}, 2 threads, at 1,000 flops per problem-step: {text} of the matmul rate", flush=True
            )
    if "targets" in res:
        rows = res["targets"]["rows"]
        print(f"| APF rollouts ({res['targets']['problems']} maps) | ns per problem-step | share of the matmul rate "
              f"at 1,000 flops a step ({g:.0f} GFLOP/s) |")  # fmt: skip
        print("|---|---:|---:|")
        for key, r in rows.items():
            if "ns_per_problem_step" in r:
                r["fraction_of_matmul"] = frac(r["ns_per_problem_step"])
                print(f"| {key} | {r['ns_per_problem_step']:.1f} | {r['fraction_of_matmul']:.3f} |")
            else:
                print(f"| {key} | {r['ratio']:.2f}x (CPU time {r['ratio_cpu']:.2f}x) | |")
        print(flush=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=None)
    timing.add_options(ap, repeats=5, aliases=("--rounds",))
    ap.add_argument("--sweep-rounds", type=int, default=2)
    ap.add_argument("--only", default="matmul,targets,apf,fusion,sweep")
    ap.add_argument("--quick", action="store_true", help="small sizes (a smoke test)")
    args = ap.parse_args(argv)
    parts = set(args.only.split(","))
    env = environment()
    lanes = jn.rollout_lanes()
    res = {
        "env": env,
        "lanes": lanes,
        "forms": forms(),
        "command": "python sweeps/simd_bench.py " + " ".join(argv or []),
    }
    print(
        f"# {env['cpu']} x {env['cores']}, rollout forms {forms()}, default {lanes} lanes; {_load()}",
        flush=True,
    )
    with timing.Suite.from_args(args, "simd_bench"):
        _run(args, parts, res)
    finish(res, args.out)
    return 0


def _run(args, parts: set, res: dict) -> None:
    n_apf, n_fus, n_sweep = (256, 128, 16) if args.quick else (4096, 1024, 1000)
    rounds = 2 if args.quick else args.repeats
    if "matmul" in parts:
        res["matmul"] = matmul_case(256 if args.quick else 2048, rounds)
    if "targets" in parts:
        res["targets"] = targets_case(n_apf, rounds)
    if "apf" in parts:
        res["apf"] = apf_case(n_apf, rounds)
    if "fusion" in parts:
        res["fusion"] = fusion_case(n_fus, rounds)
    if "matmul" in res:
        against_matmul(res)
    if "sweep" in parts:
        res["sweep"] = sweep_case(n_sweep, 1 if args.quick else args.sweep_rounds, args.quick)


if __name__ == "__main__":
    raise SystemExit(main())
