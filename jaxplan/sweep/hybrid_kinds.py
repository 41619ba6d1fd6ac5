"""Sweep kinds for the APF planners: ``hybrid`` (the fusion) and ``apf`` (APF alone).

Swept parameters may be any of ``w`` and the :class:`jaxplan.apf.APFParams` fields
(``k_att``, ``k_rep``, ``rho0``, ``k_att_tra``, ``rho0_tra``, ``step_apf``, ...); the others
keep the Table 3 values. Static options: ``max_steps`` (rollout cap), ``improved`` (eq. 21
vs eq. 17), ``repulsion`` (``"sum"`` / ``"nearest"``), ``robot_radius``.
"""

from __future__ import annotations

from jaxplan import apf, hybrid, metrics

_APF_FIELDS = set(apf.APFParams._fields)


def _params(params: dict) -> hybrid.HybridParams:
    unknown = set(params) - _APF_FIELDS - {"w", "clearance", "corner_trim", "spacing"}
    if unknown:
        raise ValueError(
            f"unknown swept parameters {sorted(unknown)}; choose from w and {sorted(_APF_FIELDS)}"
        )
    base = hybrid.default_params()
    a = base.apf._replace(**{k: v for k, v in params.items() if k in _APF_FIELDS})
    top = {k: v for k, v in params.items() if k in ("w", "clearance", "corner_trim", "spacing")}
    return base._replace(apf=a, **top)


def _configs(max_steps=1500, improved=True, repulsion="sum", robot_radius=0.0):
    acfg = apf.APFConfig(max_steps=int(max_steps), improved=bool(improved), repulsion=repulsion)
    return acfg, hybrid.HybridConfig(apf=acfg, robot_radius=float(robot_radius))


def hybrid_kind(occ, start, goal, params, **static):
    """The fusion planner on one random problem; returns :func:`jaxplan.metrics.run_metrics`."""
    _, cfg = _configs(**static)
    res = hybrid.hybrid_plan(occ, start, goal, _params(params), config=cfg)
    return metrics.run_metrics(occ, res)


def apf_kind(occ, start, goal, params, **static):
    """APF alone on one random problem (``w`` is ignored)."""
    acfg, cfg = _configs(**static)
    ro = hybrid.apf_plan(occ, start, goal, _params(params), config=cfg)
    return metrics.run_metrics(occ, ro)


__all__ = ["apf_kind", "hybrid_kind"]
