"""The real planner on problem sets: its non-smooth metrics, their summary (success with a
Wilson interval) and the comparison of several gain sets on the same held-out maps.
"""

from __future__ import annotations

import numpy as np

from jaxplan import apf, hybrid, metrics
from jaxplan.apf import APFConfig, APFParams
from jaxplan.status import Status
from jaxplan.tune._problems import Problems, cached, chunks, take
from jaxplan.tune._settings import PLANNERS, TuneSettings, hybrid_config

#: metrics of :func:`evaluate`, each ``(N,)``
EVAL_FIELDS = ("status", "steps", "length", "turn_angle", "n_turns", "min_clear_static", "traj_length")


def real_rollout(o, s, g, pl, me, ms, p, *, planner: str, config: hybrid.HybridConfig):
    """One problem through the real planner: ``(rollout, status)`` (the fusion follows the
    prepared trajectory points ``pl``; APF alone ignores them)."""
    if planner == "hybrid":
        ro = hybrid.follow(o, s, g, pl, p, me, ms, config=config)
        return ro, hybrid.plan_status(pl, ro.status)
    ro = hybrid.apf_plan(o, s, g, p, me, ms, config=config)
    return ro, ro.status


def evaluate(
    problems: Problems, params: APFParams, *, planner: str = "hybrid", config=None
) -> dict[str, np.ndarray]:
    """The real planner on every problem: ``jax.jit(jax.vmap(follow))`` on the stored plans
    (the rollout of :func:`jaxplan.hybrid.hybrid_plan`, bit for bit) or ``apf_plan``.

    Moving obstacles of the problems (``Problems.moving_ends``) move in the real rollout; a
    collision with one ends it with ``COLLISION`` (a failure).

    Returns NumPy arrays ``(N,)``: ``status`` (:class:`jaxplan.Status`), ``steps``,
    ``length``, ``turn_angle`` (radians), ``n_turns``, ``min_clear_static`` and the plan's
    ``traj_length``. Problems run in chunks of ``CHUNK`` (one compilation for any N).
    """
    import jax

    if planner not in PLANNERS:
        raise ValueError(f"planner must be one of {', '.join(PLANNERS)}, got {planner!r}")
    config = hybrid.HybridConfig(apf=APFConfig(record="none")) if config is None else config
    apf.check_params(params, config.apf)

    def build():
        def one(o, s, g, pl, me, ms, p):
            ro, status = real_rollout(o, s, g, pl, me, ms, p, planner=planner, config=config)
            return dict(
                status=status,
                steps=ro.steps,
                length=ro.length,
                turn_angle=ro.turn_angle,
                n_turns=ro.n_turns,
                min_clear_static=ro.min_clear_static,
                traj_length=pl.traj_length,
            )

        return jax.jit(jax.vmap(one, in_axes=(0, 0, 0, 0, 0, 0, None)))

    fn = cached(f"eval-{planner}", config, build)
    p = apf.as_f32(params)
    n = problems.occ.shape[0]
    parts = []
    for lo, hi, idx in chunks(n):
        pb = take(problems, idx)
        out = fn(pb.occ, pb.start, pb.goal, pb.plan, pb.moving_ends, pb.moving_speed, p)
        parts.append({k: np.asarray(v)[: hi - lo] for k, v in out.items()})
    return {k: np.concatenate([q[k] for q in parts]) for k in EVAL_FIELDS}


def summarize(ev: dict, among=None) -> dict:
    """Success rate (with its Wilson 95 % interval), outcome counts and the mean length,
    turning angle, turns and clearance of the successful runs (``among``: a boolean mask of
    the problems to average over, e.g. those every compared method solved)."""
    st = np.asarray(ev["status"])
    ok = st == Status.OK
    n, k = int(st.size), int(ok.sum())
    lo, hi = metrics.wilson_interval(k, n)
    sel = ok if among is None else ok & np.asarray(among)

    def mean(name):
        v = np.asarray(ev[name], np.float64)[sel]
        return float(v.mean()) if v.size else float("nan")

    ratio = np.asarray(ev["length"], np.float64)[sel] / np.maximum(np.asarray(ev["traj_length"])[sel], 1e-9)
    return dict(
        n=n,
        success=k,
        rate=k / n if n else float("nan"),
        ci95=[lo, hi],
        collisions=int((st == Status.COLLISION).sum()),
        stalled=int((st == Status.STALLED).sum()),
        out_of_steps=int((st == Status.OUT_OF_STEPS).sum()),
        averaged_over=int(sel.sum()),
        length=mean("length"),
        length_ratio=float(ratio.mean()) if ratio.size else float("nan"),
        turn_angle=mean("turn_angle"),
        n_turns=mean("n_turns"),
        min_clear_static=mean("min_clear_static"),
        steps=mean("steps"),
    )


def compare(test: Problems, methods: dict, settings: TuneSettings) -> dict:
    """The real planner on the held-out ``test`` problems with each method's gains
    (``methods``: name -> :class:`APFParams`): :func:`summarize` per method, over all the
    problems and (``common``) the means over the problems every method solved."""
    config = hybrid_config(settings)
    evs = {k: evaluate(test, p, planner=settings.planner, config=config) for k, p in methods.items()}
    both = np.ones(test.occ.shape[0], bool)
    for ev in evs.values():
        both &= ev["status"] == Status.OK
    out = {
        "summary": {k: summarize(v) for k, v in evs.items()},
        "common": {k: summarize(v, among=both) for k, v in evs.items()},
        "n_common": int(both.sum()),
        "status": {k: v["status"] for k, v in evs.items()},
    }
    if "tuned" in evs and "grid_best" in evs:  # the two tuned methods, head to head
        pair = (evs["tuned"]["status"] == Status.OK) & (evs["grid_best"]["status"] == Status.OK)
        out["pair"] = {k: summarize(evs[k], among=pair) for k in ("tuned", "grid_best")}
        out["n_pair"] = int(pair.sum())
    return out


__all__ = [
    "compare",
    "evaluate",
    "summarize",
]
