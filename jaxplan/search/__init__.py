"""Search engines: exact weighted A* (:func:`astar`, on the native kernel or in JAX), Band A*
and Bellman-Ford (:func:`band_astar`, :func:`bellman_ford`), lane-refill exact A*
(:func:`search_refill`), the batch driver (:func:`plan_batch`), and what they share: the
static configuration :class:`SearchConfig`, the result fields :class:`SearchResult` and the
reported path cost (:func:`path_cost`).

The public face of the package; its modules (``_astar``, ``_common``, ...) are private."""

from jaxplan.search._astar import AStarResult, astar, search_batched, search_core
from jaxplan.search._batched import BatchResult, default_chunk, plan_batch
from jaxplan.search._common import (
    SearchConfig,
    SearchResult,
    default_max_path,
    extract_path,
    path_cost,
    path_cost64,
    search_config,
)
from jaxplan.search._refill import RefillResult, search_refill
from jaxplan.search._wavefront import BandResult, BFResult, band_astar, bellman_ford

__all__ = [
    "astar",
    "AStarResult",
    "band_astar",
    "BandResult",
    "BatchResult",
    "bellman_ford",
    "BFResult",
    "default_chunk",
    "default_max_path",
    "extract_path",
    "path_cost",
    "path_cost64",
    "plan_batch",
    "RefillResult",
    "search_batched",
    "search_config",
    "search_core",
    "search_refill",
    "SearchConfig",
    "SearchResult",
]
