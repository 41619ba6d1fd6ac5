"""Both backends of every kernel on a fuzz case, and their comparison (runs in the child).

Each runner returns, per backend, the kernel's outputs by field (NumPy) and a per-lane mask
of the lanes whose every field must agree; on the other lanes (parameters the docs put
outside the bit-for-bit promise) only the fields named by the runner are compared. The
programs are the ones the agreement tests compile (tests/backends.py,
tests/test_closing_native.py, tests/test_trajectory_native.py), cached per static option and
shape, so a run of many cases compiles each program once.
"""

from __future__ import annotations

import functools
import time

import jax
import jax.numpy as jnp
import numpy as np

KERNELS = ("astar", "astar_cost", "closing", "path_stage", "path_stage_cost", "clearance", "apf", "hybrid")
"""The kernels the suite fuzzes (the native side: astar.cc on binary and on cost maps,
close.cc, trajectory.cc's path stage on binary and on cost maps and its clearance, apf.cc
and its vector forms (apf_lanes.h at 8 and 16 lanes), and all of them through the hybrid
planner)."""


def same(a, b) -> np.ndarray:
    """Per lane (leading axis): every element the same bits; NaNs equal whatever their payload."""
    a, b = np.asarray(a), np.asarray(b)
    if a.shape != b.shape:
        return np.zeros(a.shape[:1] or (1,), bool)
    if a.dtype.kind == "f":
        nan_a, nan_b = np.isnan(a), np.isnan(b)
        view = {2: np.int16, 4: np.int32, 8: np.int64}[a.dtype.itemsize]
        eq = (a.view(view) == b.view(view)) | (nan_a & nan_b)
    else:
        eq = a == b
    if eq.ndim == 0:
        return eq.reshape(1)
    return eq.reshape(eq.shape[0], -1).all(axis=1)


def _np(tree):
    return jax.tree.map(np.asarray, tree)


def _fields(result, prefix="") -> dict:
    out = {}
    for name, v in result._asdict().items():
        if hasattr(v, "_asdict"):
            out.update(_fields(v, f"{prefix}{name}."))
        else:
            out[prefix + name] = np.asarray(v)
    return out


# ---------------------------------------------------------------------------------------
# A*
# ---------------------------------------------------------------------------------------


@functools.cache
def _shared_astar(backend, heuristic, diagonal, max_path, max_expansions):
    import jaxplan

    def one(o, s, g, w):
        return jaxplan.astar(o, s, g, w=w, heuristic=heuristic, diagonal=diagonal, max_path=max_path,
                             max_expansions=max_expansions, backend=backend)  # fmt: skip

    return jax.jit(jax.vmap(one, (None, 0, 0, 0)))


def run_astar(case):
    from backends import batched_astar

    c, a = case.config, case.arrays
    opts = (c["heuristic"], c["diagonal"], c["max_path"], c["max_expansions"])
    out = {}
    for backend in ("jax", "native"):
        if c["shared"]:
            r = _np(_shared_astar(backend, *opts)(a["table_occ"], a["start"], a["goal"], a["w"]))
        else:
            r = batched_astar(*opts, backend)(a["occ"], a["start"], a["goal"], a["w"])
        out[backend] = _fields(r)
    return out, None, (), out["jax"]["status"]


@functools.cache
def _cost_astar(backend, heuristic, diagonal, max_path, max_expansions, rule, shared):
    import jaxplan

    def one(o, c, s, g, w):
        return jaxplan.astar(o, s, g, w=w, cost=c, heuristic=heuristic, diagonal=diagonal, max_path=max_path,
                             max_expansions=max_expansions, cost_rule=rule, backend=backend)  # fmt: skip

    return jax.jit(jax.vmap(one, (None, None, 0, 0, 0) if shared else (0, 0, 0, 0, 0)))


def run_astar_cost(case):
    c, a = case.config, case.arrays
    opts = (c["heuristic"], c["diagonal"], c["max_path"], c["max_expansions"], c["cost_rule"], c["shared"])
    occ, cost = (a["table_occ"], a["table_cost"]) if c["shared"] else (a["occ"], a["cost"])
    out = {}
    for backend in ("jax", "native"):
        out[backend] = _fields(_np(_cost_astar(backend, *opts)(occ, cost, a["start"], a["goal"], a["w"])))
    return out, None, (), out["jax"]["status"]


# ---------------------------------------------------------------------------------------
# the closing
# ---------------------------------------------------------------------------------------


def run_closing(case):
    from test_closing_native import pair

    c, a = case.config, case.arrays
    jx, nat = pair(c["max_sweeps"])
    args = (a["occ"], a["start"], a["goal"], a["max_pocket"])
    out = {"jax": {"closed": np.asarray(jx(*args))}, "native": {"closed": np.asarray(nat(*args))}}
    return out, None, (), None


# ---------------------------------------------------------------------------------------
# the path stage and the clearance
# ---------------------------------------------------------------------------------------


def run_path_stage(case):
    from test_trajectory_native import FIELDS, stages

    from fuzz.draw import path_params_valid

    c, a = case.config, case.arrays
    costs = case.kernel == "path_stage_cost"
    jx, nat = stages(c["capacity"], c["samples"], c["clear_cap"], c["mode"], c["shared"], costs)
    p = (
        ("table_clearance", "table_trim", "table_spacing")
        if c["shared"]
        else ("clearance", "trim", "spacing")
    )
    occ, extra = a["occ"], ()
    if costs:  # the reading the fusion makes: lethal cells added to the map, subnormals as 0
        from jaxplan import grid

        ci = grid.cost_inputs(occ, a["cost"])
        occ, extra = (
            np.asarray(ci.obstacles),
            (np.asarray(ci.cost), a["table_tolerance" if c["shared"] else "tolerance"]),
        )
    args = (occ, a["path"], a["path_len"], *(a[k] for k in p), *extra)
    out = {name: dict(zip(FIELDS, _np(fn(*args)))) for name, fn in (("jax", jx), ("native", nat))}
    valid = np.broadcast_to(path_params_valid(*(a[k] for k in p), c["clear_cap"]), a["path_len"].shape)
    return out, valid, (), None


@functools.cache
def _clearance_fns(clear_cap):
    from jaxplan import metrics
    from jaxplan.path import _native as trajectory

    jx = jax.jit(jax.vmap(lambda o, p, n: metrics.path_metrics(o, p, n, clear_cap=clear_cap).min_clearance))
    nat = jax.jit(jax.vmap(lambda o, p, n: trajectory.native_min_clearance(o, p, n, clear_cap)))
    return jx, nat


def run_clearance(case):
    c, a = case.config, case.arrays
    jx, nat = _clearance_fns(c["clear_cap"])
    args = (a["occ"], a["points"], a["n"])
    out = {
        "jax": {"min_clearance": np.asarray(jx(*args))},
        "native": {"min_clearance": np.asarray(nat(*args))},
    }
    return out, None, (), None


# ---------------------------------------------------------------------------------------
# the rollouts: the engine's packed problems on the JAX loop and the two native forms
# ---------------------------------------------------------------------------------------


def _apf_config(c: dict, backend: str):
    from jaxplan import apf

    return apf.APFConfig(backend=backend, **c)


@functools.cache
def _engine_fn(apf_cfg, use_traj):
    from jaxplan.apf import _engine as engine

    return jax.jit(lambda o, t, pb: engine.run_batch(o, t, pb, config=apf_cfg, use_traj=use_traj)[0])


def _apf_params(a):
    from jaxplan.apf import APFParams

    return APFParams(*(jnp.asarray(a[f"p_{k}"]) for k in APFParams._fields))


def run_apf(case):
    import jaxplan.native as jn
    from jaxplan.apf import _engine as engine

    c, a = case.config, case.arrays
    pb = engine.Problems(
        *(jnp.asarray(a[k]) for k in ("map_id", "traj_id", "n_traj", "start", "goal")),
        _apf_params(a),
        jnp.asarray(a["moving_ends"]),
        jnp.asarray(a["moving_speed"]),
    )
    occ, traj = jnp.asarray(a["table_occ"]), jnp.asarray(a["table_traj"])
    out = {"jax": _fields(_np(_engine_fn(_apf_config(c["apf"], "jax"), c["use_traj"])(occ, traj, pb)))}
    fn = _engine_fn(_apf_config(c["apf"], "native"), c["use_traj"])
    try:
        for lanes in jn.rollout_forms():  # the scalar form and each vector form this CPU has
            assert jn.rollout_lanes(lanes) == lanes
            out[f"native{lanes}"] = _fields(_np(fn(occ, traj, pb)))
    finally:
        jn.rollout_lanes(True)
    return out, None, (), out["jax"]["status"]


# ---------------------------------------------------------------------------------------
# the hybrid planner end to end
# ---------------------------------------------------------------------------------------

#: on lanes whose HybridParams prepare refuses, the stage's buffers may differ: the rest must not
HYBRID_LOOSE = (
    "status",
    "search_status",
    "search_cost",
    "search_path",
    "search_path_len",
    "expanded",
    "generated",
    "search_occ",
)


@functools.cache
def _hybrid_fn(hcfg):
    from jaxplan import hybrid

    def one(o, s, g, hp, e, v):
        return hybrid.hybrid_plan(o, s, g, hp, e, v, config=hcfg)

    return jax.jit(jax.vmap(one))


def hybrid_config(c: dict, backend: str):
    from jaxplan import apf, hybrid

    rest = {k: v for k, v in c.items() if k not in ("apf", "n_moving")}
    return hybrid.HybridConfig(apf=apf.APFConfig(**c["apf"]), backend=backend, **rest)


def run_hybrid(case):
    from jaxplan import hybrid
    from jaxplan._checks import float32_ends, holds

    c, a = case.config, case.arrays
    hp = hybrid.HybridParams(
        *(jnp.asarray(a[f"hp_{k}"]) for k in ("w", "clearance", "corner_trim", "spacing")), apf=_apf_params(a)
    )
    args = (a["occ"], a["start"], a["goal"], hp, a["moving_ends"], a["moving_speed"])
    out = {b: _fields(_np(_hybrid_fn(hybrid_config(c, b))(*args))) for b in ("jax", "native")}
    valid = np.ones(len(a["start"]), bool)
    for name in ("w", "clearance", "corner_trim", "spacing"):
        r = hybrid.RANGES[name]  # the fusion's range table, as prepare reads it
        valid &= np.asarray(holds(a[f"hp_{name}"], *float32_ends(r), r.low_open, finite=True))
    valid &= a["hp_clearance"] < np.float32(c["clear_cap"])
    return out, valid, HYBRID_LOOSE, out["jax"]["status"]


RUNNERS = {
    "astar": run_astar,
    "astar_cost": run_astar_cost,
    "closing": run_closing,
    "path_stage": run_path_stage,
    "path_stage_cost": run_path_stage,
    "clearance": run_clearance,
    "apf": run_apf,
    "hybrid": run_hybrid,
}


def compare(outputs: dict, strict=None, loose_fields=()) -> list[dict]:
    """The differences of every backend from ``"jax"``: one entry per (backend, field) with the
    lanes that differ and the first differing values. ``strict``: per lane, whether every field
    must agree (else only ``loose_fields``)."""
    ref = outputs["jax"]
    diffs = []
    for backend, got in outputs.items():
        if backend == "jax":
            continue
        for name, x in ref.items():
            eq = same(x, got[name])
            if strict is not None and name not in loose_fields:
                eq = eq | ~np.broadcast_to(strict, eq.shape)
            bad = np.nonzero(~eq)[0]
            if bad.size:
                i = int(bad[0])
                diffs.append(
                    dict(
                        backend=backend,
                        field=name,
                        lanes=bad.tolist(),
                        jax=np.asarray(x)[i].tolist() if np.ndim(x) else np.asarray(x).tolist(),
                        other=np.asarray(got[name])[i].tolist()
                        if np.ndim(x)
                        else np.asarray(got[name]).tolist(),
                    )
                )
    return diffs


def _short(v, n=12):
    """A value for a report: at most ``n`` leading entries of a list."""
    if isinstance(v, list) and len(v) > n:
        return v[:n] + ["..."]
    return v


def run(case, perturb: bool = False) -> dict:
    """Run ``case`` on every backend of its kernel and compare: a JSON-able report
    (``diffs`` empty when the backends agree). ``perturb`` flips the last bit of one native
    output, to show that a difference is seen."""
    from jaxplan.status import Status

    t0 = time.perf_counter()
    outputs, strict, loose, status = RUNNERS[case.kernel](case)
    if perturb:
        other = next(b for b in outputs if b != "jax")
        name = next(k for k, v in outputs[other].items() if v.dtype == np.float32 or v.dtype == np.int32)
        v = outputs[other][name].copy()
        v.reshape(-1).view(np.int32)[0] ^= 1
        outputs[other][name] = v
    diffs = compare(outputs, strict, loose)
    for d in diffs:
        d["jax"], d["other"] = _short(d["jax"]), _short(d["other"])
    n = len(next(iter(outputs["jax"].values())))
    counts = {}
    if status is not None:
        counts = {Status(int(s)).name: int((status == s).sum()) for s in np.unique(status)}
    flags = {}
    if case.kernel == "path_stage":
        o = outputs["jax"]
        flags = dict(
            overflow=int(o["overflow"].sum()),
            full_traj=int((o["n_points"] == case.config["capacity"]).sum()),
            all_key_nodes=int((o["n_nodes"] == case.config["p"]).sum()),
        )
    occ = case.arrays.get("occ", case.arrays.get("table_occ"))
    flags["shape"] = list(occ.shape[-2:])
    return dict(
        kernel=case.kernel,
        lanes=int(n),
        backends=sorted(outputs),
        diffs=diffs,
        status=counts,
        flags=flags,
        strict_lanes=int(n if strict is None else np.sum(strict)),
        seconds=round(time.perf_counter() - t0, 3),
    )
