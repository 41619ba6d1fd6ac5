"""Maps: keyed random generators, the built-in paper scenario, and file IO."""

from jaxplan.maps.generators import random_free_cells, random_map, random_problem, random_problems
from jaxplan.maps.scenario import Scenario, ascii_map, paper_scenario

__all__ = [
    "Scenario",
    "ascii_map",
    "paper_scenario",
    "random_free_cells",
    "random_map",
    "random_problem",
    "random_problems",
]
