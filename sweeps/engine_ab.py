"""The JAX rollout engine timed in one process (docs/benchmarks/2026-12-17-backends.md): run it
once per install to compare two versions of jaxplan on the same machine, alternating them.

    python sweeps/engine_ab.py > engine.json [--json engine.pyperf.json]

Prints one JSON line (the table of medians goes to stderr): the fastest and the median of 15 calls of ``jit(vmap(apf_plan))`` on
4096 random 20 x 20 maps (ms per rollout) and of the engine alone (``run_batch``, us per
lane-step), and of 9 calls of ``jit(vmap(hybrid_plan))`` and its pre-rollout stage on 1024
maps (ms per problem); JAX backend, Table 3 gains, ``record="none"``.
"""

import argparse
import json
import sys

import jax
import jax.numpy as jnp
import numpy as np
from sweep_bench import engine_problems

from jaxplan import apf, hybrid
from jaxplan.apf import _engine as engine
from jaxplan.maps import random_problems
from jaxplan_experiments import timing

ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
timing.add_options(ap, repeats=15)
args = ap.parse_args()
suite = timing.Suite.from_args(args, "engine_ab", stream=sys.stderr).__enter__()


def mins(fn, *a, reps, name):
    m = timing.measure(lambda: jax.block_until_ready(fn(*a)), name=name, repeats=reps)
    return min(m.values), m.median


reps, hreps = args.repeats, max(1, args.repeats * 3 // 5)
n = 4096
occ, st, gl = random_problems(jax.random.key(0), n, (20, 20), 0.15)
p = hybrid.default_params()
cfg = apf.APFConfig(record="none", backend="jax")
batched = jax.jit(jax.vmap(lambda o, s, g: hybrid.apf_plan(o, s, g, p, config=cfg)))
out = batched(occ, st, gl)
steps = np.asarray(out.steps)
t_apf = mins(batched, occ, st, gl, reps=reps, name="jit(vmap(apf_plan))")
pb = engine_problems(st, gl, p.apf)
run = jax.jit(lambda o, pb: engine.run_batch(o, jnp.zeros((1, 1, 2)), pb, config=cfg, use_traj=False))
_, stats = run(occ, pb)
t_eng = mins(run, occ, pb, reps=reps, name="run_batch")
m = 1024
occ2, st2, gl2 = random_problems(jax.random.key(1), m, (20, 20), 0.15)
hcfg = hybrid.HybridConfig(apf=apf.APFConfig(record="none", backend="jax"), backend="jax")
full = jax.jit(jax.vmap(lambda o, s, g: hybrid.hybrid_plan(o, s, g, p, config=hcfg)))
pre = jax.jit(jax.vmap(lambda o, s, g: hybrid.prepare(o, s, g, p, config=hcfg)))
t_full = mins(full, occ2, st2, gl2, reps=hreps, name="jit(vmap(hybrid_plan))")
t_pre = mins(pre, occ2, st2, gl2, reps=hreps, name="jit(vmap(prepare))")
res = dict(
    apf_ms_per_run=[t * 1e3 / n for t in t_apf],
    engine_us_per_slot=[t / int(stats.slots) * 1e6 for t in t_eng],
    slots=int(stats.slots),
    mean_steps=float(steps.mean()),
    hybrid_ms_per_run=[t * 1e3 / m for t in t_full],
    hybrid_pre_ms=[t * 1e3 / m for t in t_pre],
)
print(json.dumps(res))
suite.__exit__(None, None, None)
