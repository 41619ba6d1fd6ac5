"""jaxplan: batched grid path planning in JAX (weighted A*, APF, and their fusion).

Modules: :mod:`jaxplan.grid` (coordinates, moves, preprocessing), :mod:`jaxplan.search`
(weighted A*, wavefront, Bellman-Ford), :mod:`jaxplan.path` (pruning, Bezier, resampling),
:mod:`jaxplan.apf` (potential fields and rollouts), :mod:`jaxplan.hybrid` (the fusion
planner), :mod:`jaxplan.metrics` (symmetry, Frechet, per-run metrics), :mod:`jaxplan.maps`
(generators, the paper scenario, MovingAI IO), :mod:`jaxplan.sweep` (chunked resumable
sweeps), :mod:`jaxplan.plot` (figures; imports matplotlib, so not imported here).
"""

from jaxplan import apf, grid, hybrid, maps, metrics, path, search
from jaxplan.apf import APFConfig, APFParams, Rollout
from jaxplan.hybrid import HybridConfig, HybridParams, HybridResult, apf_plan, hybrid_plan
from jaxplan.metrics import discrete_frechet, run_metrics
from jaxplan.search import AStarResult, astar
from jaxplan.status import Status, status_counts, status_name

__version__ = "0.1.0"

__all__ = [
    "APFConfig",
    "APFParams",
    "AStarResult",
    "HybridConfig",
    "HybridParams",
    "HybridResult",
    "Rollout",
    "Status",
    "apf",
    "apf_plan",
    "astar",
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
