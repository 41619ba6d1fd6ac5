"""jaxplan: batched grid path planning in JAX (weighted A*, APF, and their fusion).

Modules: :mod:`jaxplan.grid` (coordinates, moves, preprocessing), :mod:`jaxplan.backend` (JAX or
the native CPU kernels), :mod:`jaxplan.search`
(weighted A*, wavefront, Bellman-Ford), :mod:`jaxplan.path` (pruning, Bezier, resampling),
:mod:`jaxplan.apf` (potential fields and rollouts), :mod:`jaxplan.hybrid` (the fusion
planner), :mod:`jaxplan.metrics` (symmetry, Frechet, per-run metrics), :mod:`jaxplan.maps`
(generators, the paper scenario, MovingAI IO), :mod:`jaxplan.sweep` (chunked resumable
sweeps), :mod:`jaxplan.plot` (figures; imports matplotlib, so not imported here).

The submodules and the names below are loaded on first use (PEP 562): some modules hold
JAX constants, which start the XLA backend, and ``jaxplan sweep`` must be able to call
``jax.distributed.initialize`` after ``import jaxplan`` and before any backend exists.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

from jaxplan.status import Status, status_counts, status_name

if TYPE_CHECKING:
    from jaxplan import apf, backend, grid, hybrid, maps, metrics, path, search
    from jaxplan.apf import APFConfig, APFParams, Rollout
    from jaxplan.hybrid import HybridConfig, HybridParams, HybridResult, apf_plan, hybrid_plan
    from jaxplan.metrics import discrete_frechet, run_metrics
    from jaxplan.search import AStarResult, SearchConfig, astar

_SUBMODULES = ("apf", "backend", "grid", "hybrid", "maps", "metrics", "path", "search")
#: exported name -> the module that defines it
_LAZY = {
    **dict.fromkeys(("APFConfig", "APFParams", "Rollout"), "jaxplan.apf"),
    **dict.fromkeys(
        ("HybridConfig", "HybridParams", "HybridResult", "apf_plan", "hybrid_plan"), "jaxplan.hybrid"
    ),
    **dict.fromkeys(("discrete_frechet", "run_metrics"), "jaxplan.metrics"),
    **dict.fromkeys(("AStarResult", "SearchConfig", "astar"), "jaxplan.search"),
}

#: The package version: the one place it is written (pyproject.toml reads it from here).
__version__ = "0.1.0"

__all__ = [
    "APFConfig",
    "APFParams",
    "AStarResult",
    "HybridConfig",
    "HybridParams",
    "HybridResult",
    "Rollout",
    "SearchConfig",
    "Status",
    "apf",
    "apf_plan",
    "astar",
    "backend",
    "discrete_frechet",
    "grid",
    "hybrid",
    "hybrid_plan",
    "maps",
    "metrics",
    "path",
    "run_metrics",
    "search",
    "status_counts",
    "status_name",
]


def __getattr__(name: str):
    if name in _SUBMODULES:
        return importlib.import_module(f"jaxplan.{name}")
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'jaxplan' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
