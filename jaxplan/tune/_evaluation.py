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

#: metrics of :func:`evaluate`, each ``(N,)`` (on cost maps also ``"cost"``)
EVAL_FIELDS = ("status", "steps", "length", "turn_angle", "n_turns", "min_clear_static", "traj_length")


def real_rollout(o, s, g, pl, me, ms, p, *, planner: str, config: hybrid.HybridConfig, cost=None):
    """One problem through the real planner: ``(rollout, status)`` (the fusion follows the
    prepared trajectory points ``pl``; APF alone ignores them). ``cost``: the map's cell
    costs (their lethal cells are obstacles), or ``None``."""
    if planner == "hybrid":
        ro = hybrid.follow(o, s, g, pl, p, me, ms, config=config, cost=cost)
        return ro, hybrid.plan_status(pl, ro.status)
    ro = hybrid.apf_plan(o, s, g, p, me, ms, config=config, cost=cost)
    return ro, ro.status


def cost_config(config: hybrid.HybridConfig, on_costs: bool) -> hybrid.HybridConfig:
    """The rollouts' configuration on cost maps: the trajectory recorded (``record="full"``),
    since its integrated cost is measured from it (:func:`jaxplan.metrics.trajectory_cost`;
    the rollouts accumulate length, turns and clearance while they run, not costs)."""
    return config._replace(apf=config.apf._replace(record="full")) if on_costs else config


def executed_cost(cost, ro):
    """The integrated cost of a rollout's executed trajectory (its recorded points)."""
    return metrics.trajectory_cost(cost, ro.traj, ro.n_points)


def evaluate(
    problems: Problems, params: APFParams, *, planner: str = "hybrid", config=None
) -> dict[str, np.ndarray]:
    """The real planner on every problem: ``jax.jit(jax.vmap(follow))`` on the stored plans
    (the rollout of :func:`jaxplan.hybrid.hybrid_plan`, bit for bit) or ``apf_plan``.

    Moving obstacles of the problems (``Problems.moving_ends``) move in the real rollout; a
    collision with one ends it with ``COLLISION`` (a failure).

    On cost maps (``problems.has_costs``) the rollouts run on the costs (lethal cells are
    obstacles) with their trajectory recorded (:func:`cost_config`), and ``cost`` is the
    executed trajectory's integrated cost (:func:`jaxplan.metrics.trajectory_cost`).

    Returns NumPy arrays ``(N,)``: ``status`` (:class:`jaxplan.Status`), ``steps``,
    ``length``, ``turn_angle`` (radians), ``n_turns``, ``min_clear_static``, the plan's
    ``traj_length`` and, on cost maps, ``cost``. Problems run in chunks of ``CHUNK`` (one
    compilation for any N).
    """
    import jax

    if planner not in PLANNERS:
        raise ValueError(f"planner must be one of {', '.join(PLANNERS)}, got {planner!r}")
    config = hybrid.HybridConfig(apf=APFConfig(record="none")) if config is None else config
    apf.check_params(params, config.apf)
    on_costs = problems.has_costs
    config = cost_config(config, on_costs)

    def build():
        def one(o, s, g, pl, me, ms, c, p):
            cost = c if on_costs else None
            ro, status = real_rollout(o, s, g, pl, me, ms, p, planner=planner, config=config, cost=cost)
            out = dict(
                status=status,
                steps=ro.steps,
                length=ro.length,
                turn_angle=ro.turn_angle,
                n_turns=ro.n_turns,
                min_clear_static=ro.min_clear_static,
                traj_length=pl.traj_length,
            )
            return out | (dict(cost=executed_cost(c, ro)) if on_costs else {})

        return jax.jit(jax.vmap(one, in_axes=(0,) * 7 + (None,)))

    fn = cached(f"eval-{planner}", config, build)
    p = apf.as_f32(params)
    n = problems.occ.shape[0]
    parts = []
    for lo, hi, idx in chunks(n):
        pb = take(problems, idx)
        out = fn(pb.occ, pb.start, pb.goal, pb.plan, pb.moving_ends, pb.moving_speed, pb.cost, p)
        parts.append({k: np.asarray(v)[: hi - lo] for k, v in out.items()})
    fields = EVAL_FIELDS + (("cost",) if on_costs else ())
    return {k: np.concatenate([q[k] for q in parts]) for k in fields}


def summarize(ev: dict, among=None) -> dict:
    """Success rate (with its Wilson 95 % interval), outcome counts and the mean length,
    turning angle, turns, clearance (and on cost maps integrated ``cost``) of the successful
    runs (``among``: a boolean mask of the problems to average over, e.g. those every compared
    method solved)."""
    st = np.asarray(ev["status"])
    ok = st == Status.OK
    n, k = int(st.size), int(ok.sum())
    lo, hi = metrics.wilson_interval(k, n)
    sel = ok if among is None else ok & np.asarray(among)

    def mean(name):
        v = np.asarray(ev[name], np.float64)[sel]
        return float(v.mean()) if v.size else float("nan")

    ratio = np.asarray(ev["length"], np.float64)[sel] / np.maximum(np.asarray(ev["traj_length"])[sel], 1e-9)
    extra = dict(cost=mean("cost")) if "cost" in ev else {}
    return extra | dict(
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


def successes_mean(ev: dict, objective: str) -> float:
    """The mean objective (``TuneSettings.objective``, ``"length"`` or ``"cost"``: the name of
    the metric it ranks by) of an :func:`evaluate` result's successful runs (``inf`` if none)."""
    ok = np.asarray(ev["status"]) == Status.OK
    v = np.asarray(ev[objective], np.float64)[ok]
    return float(v.mean()) if v.size else float("inf")


__all__ = [
    "compare",
    "evaluate",
    "summarize",
]
