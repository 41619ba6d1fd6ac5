"""jaxplan: batched grid path planning in JAX (weighted A*, APF, and their fusion)."""

from jaxplan import grid
from jaxplan.search import AStarResult, astar
from jaxplan.status import Status, status_counts, status_name

__version__ = "0.1.0"

__all__ = ["AStarResult", "Status", "astar", "grid", "status_counts", "status_name"]
