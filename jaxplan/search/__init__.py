"""Search engines: exact weighted A* (:mod:`.astar`)."""

from jaxplan.search.astar import AStarResult, astar, default_max_path, extract_path, search_core

__all__ = ["AStarResult", "astar", "default_max_path", "extract_path", "search_core"]
