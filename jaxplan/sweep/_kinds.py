"""What a sweep can run: one :class:`Kind` per planner (``astar``, ``hybrid``, ``apf``, and the
baselines ``replan`` and ``dwa`` of :mod:`jaxplan.baselines`).

A kind splits its swept parameters into two stages. The *outer* parameters drive the
stage that is shared (for the fusion: preprocessing, A*, pruning, smoothing and the
trajectory points, which depend on ``w``, ``clearance``, ``corner_trim`` and ``spacing``);
the *inner* ones drive the stage run on top of it (the APF rollout: ``k_att``, ``k_rep``,
``rho0``, ``k_att_tra``, ``rho0_tra``, ``step_apf``, ...). The runner evaluates the outer
stage once per (map, outer combination) and every inner combination on its result, so a
sweep of 4 ``w`` x 64 APF settings runs 4 searches per map, not 256.

The ``astar`` and ``hybrid`` kinds also sweep cost maps: with the static option ``"costs": "inflation"`` each
map gets nav2's inflation layer around its obstacles (:func:`jaxplan.maps.inflation`, static
bound ``"max_inflation"`` cells, default 10) and the search runs on the cell costs ``1 +
cost_scale * layer`` (:func:`jaxplan.maps.cell_costs`); ``cost_scale``, ``inflation_radius``,
``inflation_decay`` and ``inscribed_radius`` are outer parameters (traced: new values never
recompile). The concave closing is off on cost maps (it keeps shortest distances on binary
maps, not costs); the ``astar`` rows add the path's ``length`` beside its summed move ``cost``,
the ``hybrid`` rows the trajectory's integrated cost ``traj_cost`` (the fusion's shortcuts and
turn curves held to ``1 + cost_tolerance`` of what they replace, a static option).

``kind.build(static)`` returns ``fn(occ, start, goal, outer, inner) -> dict``: one map, one
outer combination (``outer`` maps names to scalars), every inner combination (``inner``
maps names to ``(C_in,)`` arrays); each value of the dict is a ``(C_in,)`` metric.
:func:`check_spec` validates names, values and static options before any work starts.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float

from jaxplan import apf, baselines, hybrid, metrics
from jaxplan.grid import closed_map
from jaxplan.maps import cell_costs, inflation
from jaxplan.search import path_cost, search_config, search_core

APF_FIELDS = tuple(apf.APFParams._fields)
"""The rollout parameters a sweep can vary: every :class:`jaxplan.apf.APFParams` field."""
PLAN_FIELDS = ("w", "clearance", "corner_trim", "spacing")
"""The parameters of the search and smoothing stage a hybrid sweep can vary."""
#: APFConfig options a sweep may set (``record`` is always "none": metrics are online)
APF_STATIC = tuple(f for f in apf.APFConfig._fields if f != "record" and f != "record_every")
HYBRID_STATIC = tuple(f for f in hybrid.HybridConfig._fields if f != "apf")
#: the rollout cap of a sweep unless --static sets max_steps
SWEEP_MAX_STEPS = 1500


class Kind(NamedTuple):
    """A planner a sweep can run (see the module docstring)."""

    name: str
    outer: tuple[str, ...]  # parameters of the shared first stage
    inner: tuple[str, ...]  # parameters of the stage run on top of it
    static: tuple[str, ...]  # static option names (compile-time)
    defaults: Callable[[], dict]  # name -> default value of every sweepable parameter
    build: Callable  # (static: dict, params: dict of value lists) -> fn(occ, start, goal, outer, inner)
    check: Callable  # (params: dict of value lists, static: dict) -> None, raises ValueError


# --------------------------------------------------------------------------------------
# astar
# --------------------------------------------------------------------------------------

_ASTAR_STATIC = ("heuristic", "diagonal", "preprocess", "backend", "costs", "max_inflation", "cost_rule")
COST_FIELDS = ("cost_scale", "inflation_radius", "inflation_decay", "inscribed_radius")
"""The cost-map parameters an ``astar`` sweep with ``"costs": "inflation"`` can vary."""
COST_DEFAULTS = {"cost_scale": 4.0, "inflation_radius": 5.0, "inflation_decay": 0.5, "inscribed_radius": 0.0}
"""The values of the :data:`COST_FIELDS` a cost sweep does not vary."""
MAX_INFLATION = 10
"""The default of the static option ``max_inflation``: the inflation layer's radius bound (cells)."""
COST_LAYERS = ("inflation",)
"""The cost layers of the static option ``costs``."""


def search_options(static: dict):
    """The sweep's :class:`~jaxplan.search.SearchConfig` (ValueError on a bad option)."""
    return search_config(
        heuristic=static.get("heuristic"),
        diagonal=static.get("diagonal"),
        backend=static.get("backend"),
        cost_rule=static.get("cost_rule"),
    )


def sweep_costs(static: dict, occ: Bool[Array, "H W"], outer: dict) -> Float[Array, "H W"] | None:
    """The cell costs of a sweep's map for one outer combination: nav2's inflation layer
    around ``occ``'s obstacles (:func:`jaxplan.maps.inflation`, bound ``max_inflation``) as
    ``1 + cost_scale * layer``.

    Args:
        static: the sweep's static options (``costs``: ``"inflation"`` or absent;
            ``max_inflation``: the layer's radius bound, default 10).
        occ: ``(H, W)`` bool obstacles.
        outer: values of :data:`COST_FIELDS` (traced scalars; the missing ones at
            :data:`COST_DEFAULTS`).

    Returns:
        ``(H, W)`` float32 costs (lethal ``+inf``), or ``None`` without the option ``costs``.
    """
    if static.get("costs") is None:
        return None
    v = {k: outer.get(k, jnp.float32(d)) for k, d in COST_DEFAULTS.items()}
    layer = inflation(
        occ,
        v["inflation_radius"],
        v["inflation_decay"],
        v["inscribed_radius"],
        max_radius=int(static.get("max_inflation", MAX_INFLATION)),
    )
    return cell_costs(layer, v["cost_scale"])


def _astar_build(static: dict, params: dict):
    config = search_options(static)
    costs = static.get("costs")
    preprocess = bool(static.get("preprocess", costs is None))

    def fn(occ, start, goal, outer, inner):
        w = outer.get("w", jnp.float32(0.5))
        occ_s = closed_map(occ, start, goal, backend=config.backend) if preprocess else occ
        cost = sweep_costs(static, occ, outer)
        res = search_core(occ_s, start, goal, w=w, cost=cost, config=config)
        out = dict(
            status=res.status,
            found=res.found,
            cost=res.cost,
            expanded=res.expanded,
            generated=res.generated,
            steps=res.steps,
            path_len=res.path_len,
        )
        if costs is not None:
            out["length"] = path_cost(res.path, res.path_len)
        return {k: v[None] for k, v in out.items()}

    return fn


def _astar_check(params: dict, static: dict) -> None:
    search_options(static)
    if "preprocess" in static and not isinstance(static["preprocess"], bool):
        raise ValueError(f"static option preprocess must be true or false, got {static['preprocess']!r}")
    for v in params.get("w", []):
        if not (math.isfinite(v) and 0.0 <= v <= 1.0):
            raise ValueError(f"w must be in [0, 1], got {v!r}")
    _cost_check(params, static, "preprocess")


def _cost_check(params: dict, static: dict, closing: str) -> None:
    """The cost-map options of a sweep (``closing``: the static option of the concave closing,
    which cost maps leave off)."""
    costs = static.get("costs")
    swept = sorted(set(params) & set(COST_FIELDS))
    if costs is None:
        if swept or "max_inflation" in static:
            raise ValueError(
                f'{", ".join(swept) or "max_inflation"} need the static option costs: "inflation"'
            )
        return
    if costs not in COST_LAYERS:
        raise ValueError(f"static option costs must be one of {list(COST_LAYERS)}, got {costs!r}")
    if static.get(closing):
        raise ValueError(
            f"the concave closing ({closing}) is off on cost maps: it keeps distances, not costs"
        )
    cap = static.get("max_inflation", MAX_INFLATION)
    if isinstance(cap, bool) or not isinstance(cap, int) or not 0 <= cap <= 64:
        raise ValueError(f"static option max_inflation must be an integer in [0, 64], got {cap!r}")
    for name in swept:
        for v in params[name]:
            if v < 0 or (name == "inflation_radius" and v > cap):
                bound = f"in [0, max_inflation = {cap}]" if name == "inflation_radius" else ">= 0"
                raise ValueError(f"{name} must be {bound}, got {v!r}")


# --------------------------------------------------------------------------------------
# hybrid and apf
# --------------------------------------------------------------------------------------


def planner_configs(static: dict, params: dict) -> tuple[apf.APFConfig, hybrid.HybridConfig]:
    """The APF and hybrid configs of a sweep: static options, rollout cap 1500, no recorded
    trajectory, and a repulsion window wide enough for the largest swept rho0."""
    a = {k: v for k, v in static.items() if k in APF_STATIC}
    a.setdefault("max_steps", SWEEP_MAX_STEPS)
    rho0 = params.get("rho0", [])
    a.setdefault("rho0_max", max([apf.APFConfig().rho0_max, *rho0]))
    acfg = apf.APFConfig(record="none", **a)
    h = {k: v for k, v in static.items() if k in HYBRID_STATIC}
    return acfg, hybrid.HybridConfig(apf=acfg, **h)


def _apf_values(inner: dict) -> apf.APFParams:
    base = apf.default_params()
    return base._replace(**{k: v for k, v in inner.items() if k in APF_FIELDS})


def _hybrid_build(static: dict, params: dict):
    acfg, cfg = planner_configs(static, params)

    def fn(occ, start, goal, outer, inner):
        base = hybrid.default_params()
        p = base._replace(**{k: v for k, v in outer.items() if k in PLAN_FIELDS})
        cost = sweep_costs(static, occ, outer)
        plan = hybrid.prepare(occ, start, goal, p, config=cfg, cost=cost)
        pm = metrics.plan_metrics(occ, plan, clear_cap=acfg.rho0_max, backend=cfg.backend, cost=cost)
        n_in = next(iter(inner.values())).shape[0] if inner else 1

        def one(values):
            ro = hybrid.follow(occ, start, goal, plan, _apf_values(values), config=cfg, cost=cost)
            return dict(status=hybrid.plan_status(plan, ro.status), **metrics.rollout_metrics(ro))

        rm = jax.vmap(one)(inner) if inner else jax.tree.map(lambda x: x[None], one({}))
        return {**rm, **{k: jnp.broadcast_to(v, (n_in,)) for k, v in pm.items()}}

    return fn


def _apf_build(static: dict, params: dict):
    acfg, cfg = planner_configs(static, params)

    def fn(occ, start, goal, outer, inner):
        def one(values):
            ro = hybrid.apf_plan(occ, start, goal, _apf_values(values), config=cfg)
            return dict(status=ro.status, **metrics.rollout_metrics(ro))

        return jax.vmap(one)(inner) if inner else jax.tree.map(lambda x: x[None], one({}))

    return fn


def _planner_check(kind: str):
    def check(params: dict, static: dict) -> None:
        for name in ("improved", "close_concave"):
            if name in static and not isinstance(static[name], bool):
                raise ValueError(f"static option {name} must be true or false, got {static[name]!r}")
        try:
            acfg, cfg = planner_configs(static, params)
        except TypeError as e:
            raise ValueError(f"bad static options {static}: {e}") from e
        apf.check_config(acfg)
        _ = cfg.search  # the search options, checked (ValueError naming the bad one)
        if cfg.smoothing not in ("segmented", "global", "none"):
            raise ValueError(
                f"static option smoothing must be segmented, global or none, got {cfg.smoothing!r}"
            )
        p = hybrid.default_params()
        ap = p.apf._replace(**{k: np.asarray(v, np.float32) for k, v in params.items() if k in APF_FIELDS})
        top = {k: np.asarray(v, np.float32) for k, v in params.items() if k in PLAN_FIELDS}
        if kind == "hybrid":
            hybrid.check_params(p._replace(apf=ap, **top), cfg)
            _cost_check(params, static, "close_concave")
            if static.get("costs") is not None:
                hybrid.check_cost_options(cfg)
        else:
            apf.check_params(ap, acfg)

    return check


def _defaults(names) -> Callable[[], dict]:
    def defaults() -> dict:
        p = hybrid.HybridParams()
        base = {
            **{k: float(getattr(p.apf, k)) for k in APF_FIELDS},
            **{k: float(getattr(p, k)) for k in PLAN_FIELDS},
        }
        return {k: base[k] for k in names}

    return defaults


# --------------------------------------------------------------------------------------
# the baselines (jaxplan.baselines): every parameter inner (no stage to share: the replans
# and the dynamic window's reference search read the swept w)
# --------------------------------------------------------------------------------------

_BASELINE = {
    "replan": (
        baselines.ReplanParams,
        baselines.ReplanConfig,
        baselines.replan_defaults,
        baselines.replan_rollout,
    ),
    "dwa": (baselines.DWAParams, baselines.DWAConfig, baselines.dwa_defaults, baselines.dwa_rollout),
}


def baseline_config(kind: str, static: dict):
    """The :class:`~jaxplan.baselines.ReplanConfig` or :class:`~jaxplan.baselines.DWAConfig` of
    a sweep: its static options, the sweep's step cap unless set, no recorded positions.

    Args:
        kind: ``"replan"`` or ``"dwa"``.
        static: the sweep's static options.

    Returns:
        The configuration.
    """
    cls = _BASELINE[kind][1]
    opts = {k: v for k, v in static.items() if k in cls._fields}
    opts.setdefault("max_steps", SWEEP_MAX_STEPS)
    return cls(**{**opts, "record": False})


def _baseline_build(kind: str):
    _, _, defaults, rollout = _BASELINE[kind]

    def build(static: dict, params: dict):
        cfg = baseline_config(kind, static)
        me, ms = apf.no_moving()

        def fn(occ, start, goal, outer, inner):
            def one(values):
                p = defaults()._replace(**values)
                return baselines.baseline_metrics(rollout(occ, start, goal, p, me, ms, config=cfg))

            return jax.vmap(one)(inner) if inner else jax.tree.map(lambda x: x[None], one({}))

        return fn

    return build


def _baseline_check(kind: str):
    cls, _, defaults, _ = _BASELINE[kind]
    check_config = baselines.check_replan_config if kind == "replan" else baselines.check_dwa_config
    check_params = baselines.check_replan_params if kind == "replan" else baselines.check_dwa_params

    def check(params: dict, static: dict) -> None:
        try:
            cfg = baseline_config(kind, static)
        except TypeError as e:
            raise ValueError(f"bad static options {static}: {e}") from e
        check_config(cfg)
        check_params(defaults()._replace(**{k: np.asarray(v, np.float32) for k, v in params.items()}))

    return check


def _baseline_kind(kind: str) -> Kind:
    cls, config_cls = _BASELINE[kind][:2]
    fields = tuple(cls._fields)
    static = tuple(f for f in config_cls._fields if f != "record")
    return Kind(
        kind,
        (),
        fields,
        static,
        lambda: {k: float(v) for k, v in cls()._asdict().items()},
        _baseline_build(kind),
        _baseline_check(kind),
    )


KINDS = {
    "astar": Kind(
        "astar",
        ("w",) + COST_FIELDS,
        (),
        _ASTAR_STATIC,
        lambda: {"w": 0.5, **COST_DEFAULTS},
        _astar_build,
        _astar_check,
    ),
    "hybrid": Kind(
        "hybrid",
        PLAN_FIELDS + COST_FIELDS,
        APF_FIELDS,
        APF_STATIC + HYBRID_STATIC + ("costs", "max_inflation"),
        lambda: {**_defaults(PLAN_FIELDS + APF_FIELDS)(), **COST_DEFAULTS},
        _hybrid_build,
        _planner_check("hybrid"),
    ),
    "apf": Kind(
        "apf",
        (),
        APF_FIELDS,
        APF_STATIC + ("robot_radius",),
        _defaults(APF_FIELDS),
        _apf_build,
        _planner_check("apf"),
    ),
    "replan": _baseline_kind("replan"),
    "dwa": _baseline_kind("dwa"),
}
"""The sweep kinds by name: ``astar``, ``hybrid``, ``apf``, ``replan`` and ``dwa``."""


def get_kind(name: str) -> Kind:
    """The sweep kind of a name.

    Args:
        name: ``"astar"``, ``"hybrid"``, ``"apf"``, ``"replan"`` or ``"dwa"`` (:data:`KINDS`).

    Returns:
        The :class:`Kind`.

    Raises:
        ValueError: an unknown name.
    """
    if name not in KINDS:
        raise ValueError(f"kind must be one of {sorted(KINDS)}, got {name!r}")
    return KINDS[name]


def check_spec(kind_name: str, params: dict, static: dict) -> Kind:
    """Validate the swept parameters and static options of a sweep.

    Args:
        kind_name: the sweep kind (:data:`KINDS`).
        params: ``{name: [values]}`` of the swept parameters.
        static: ``{option: value}`` of the static options.

    Returns:
        The :class:`Kind`.

    Raises:
        ValueError: the first bad name or value, named.
    """
    kind = get_kind(kind_name)
    allowed = kind.outer + kind.inner
    if not params:
        raise ValueError(
            f"params must name at least one swept parameter of {kind.name}: {', '.join(allowed)}"
        )
    for name, values in params.items():
        if name not in allowed:
            raise ValueError(
                f"unknown parameter {name!r} for kind {kind.name}; choose from {', '.join(allowed)}"
            )
        if not isinstance(values, (list, tuple)) or not values:
            raise ValueError(f"parameter {name} needs a non-empty list of values, got {values!r}")
        for v in values:
            if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v):
                raise ValueError(f"parameter {name} has a value that is not a finite number: {v!r}")
        if len(set(values)) != len(values):
            raise ValueError(f"parameter {name} repeats a value: {values}")
    for name in static:
        if name not in kind.static:
            raise ValueError(
                f"unknown static option {name!r} for kind {kind.name}; choose from {', '.join(kind.static)}"
            )
    kind.check(params, static)
    return kind


__all__ = [
    "APF_FIELDS",
    "COST_FIELDS",
    "MAX_INFLATION",
    "COST_LAYERS",
    "KINDS",
    "PLAN_FIELDS",
    "Kind",
    "baseline_config",
    "check_spec",
    "get_kind",
    "planner_configs",
    "search_options",
    "sweep_costs",
]
