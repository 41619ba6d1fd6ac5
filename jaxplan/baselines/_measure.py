"""The numbers of a baseline's run, as the fusion's are reported (:mod:`jaxplan.metrics`)."""

from __future__ import annotations

from jaxtyping import Array

from jaxplan import metrics
from jaxplan.baselines._dwa import DWAResult
from jaxplan.baselines._replan import ReplanResult


def baseline_metrics(result: ReplanResult | DWAResult) -> dict[str, Array]:
    """Per-run metrics of a baseline (works under ``vmap``: a dict of batches).

    Args:
        result: a :class:`~jaxplan.baselines.ReplanResult` or :class:`~jaxplan.baselines.DWAResult`.

    Returns:
        ``{name: ()}``: ``status``, the reference search's ``search_status``,
        ``search_cost`` and ``expanded``; for replanning A* ``replans``,
        ``failed_replans`` and ``expanded_total``, for the dynamic window ``braked``; then
        :func:`jaxplan.metrics.rollout_metrics` of the run (length, turns, turning angle,
        curvature, clearances, steps).
    """
    out = dict(
        status=result.status,
        search_status=result.search_status,
        search_cost=result.search_cost,
        expanded=result.expanded,
    )
    if isinstance(result, ReplanResult):
        out.update(
            replans=result.replans, failed_replans=result.failed_replans, expanded_total=result.expanded_total
        )
    else:
        out.update(braked=result.braked)
    return dict(out, **metrics.rollout_metrics(result.rollout))


__all__ = ["baseline_metrics"]
