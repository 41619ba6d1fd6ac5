"""What a sweep can run: one function per kind, ``(occ, start, goal, params, **static) -> dict``.

Each kind is written for one problem and one parameter combination (``params`` maps a
parameter name to a traced float32 scalar); the runner vmaps it over maps and combinations.
Every returned value is a scalar array (a metric), so results stack into
``(n_maps, n_combos)`` tables.
"""

from __future__ import annotations

import jax.numpy as jnp

from jaxplan import grid
from jaxplan.search.astar import search_core


def astar_kind(
    occ, start, goal, params, *, heuristic="euclidean", diagonal="no_corner_cutting", preprocess=True
):
    """Weighted A* (swept: ``w``), optionally on the preprocessed map (concave closing)."""
    w = params.get("w", jnp.float32(0.5))
    occ_s = grid.close_concave(occ, start, goal) if preprocess else occ
    res = search_core(occ_s, start, goal, w, heuristic=heuristic, diagonal=diagonal)
    return {
        "status": res.status,
        "found": res.found,
        "cost": res.cost,
        "expanded": res.expanded,
        "generated": res.generated,
        "steps": res.steps,
        "path_len": res.path_len,
    }


def _hybrid_kind(*args, **kw):
    from jaxplan.sweep import hybrid_kinds

    return hybrid_kinds.hybrid_kind(*args, **kw)


def _apf_kind(*args, **kw):
    from jaxplan.sweep import hybrid_kinds

    return hybrid_kinds.apf_kind(*args, **kw)


KINDS = {"astar": astar_kind, "hybrid": _hybrid_kind, "apf": _apf_kind}


def get_kind(name: str):
    if name not in KINDS:
        raise ValueError(f"kind must be one of {sorted(KINDS)}, got {name!r}")
    return KINDS[name]


__all__ = ["KINDS", "astar_kind", "get_kind"]
