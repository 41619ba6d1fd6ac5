"""Search engines: exact weighted A* (:mod:`.astar`), Band A* and Bellman-Ford
(:mod:`.wavefront`), lane-refill exact A* (:mod:`.refill`), the batch driver
(:mod:`.batched`), and what they share (:mod:`.common`: the static configuration
:class:`SearchConfig`, the result fields :class:`SearchResult`, query checks, packed moves,
path read-back, the status ladder, the ``custom_vmap`` wiring and the reported path cost)."""

from jaxplan.search.astar import AStarResult, astar, search_batched, search_core
from jaxplan.search.batched import BatchResult, plan_batch
from jaxplan.search.common import (
    SearchConfig,
    SearchResult,
    default_max_path,
    extract_path,
    path_cost,
    path_cost64,
    search_config,
)
from jaxplan.search.refill import RefillResult, search_refill
from jaxplan.search.wavefront import BandResult, BFResult, band_astar, bellman_ford

__all__ = [
    "AStarResult",
    "BFResult",
    "BandResult",
    "BatchResult",
    "RefillResult",
    "SearchConfig",
    "SearchResult",
    "astar",
    "band_astar",
    "bellman_ford",
    "default_max_path",
    "extract_path",
    "path_cost",
    "path_cost64",
    "plan_batch",
    "search_batched",
    "search_config",
    "search_core",
    "search_refill",
]
