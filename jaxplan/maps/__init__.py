"""Maps: keyed random generators (uniform clutter, and structured maps in
:mod:`jaxplan.maps.structured`), the built-in paper scenario, and file IO."""

from jaxplan.maps.files import RosMap, load_map, read_image, read_npy, read_ros, write_image, write_ros
from jaxplan.maps.generators import random_free_cells, random_map, random_problem, random_problems
from jaxplan.maps.movingai import ScenQueries, printed_tolerance, read_map, read_scen, write_map
from jaxplan.maps.scenario import Scenario, ascii_map, paper_scenario
from jaxplan.maps.structured import GENERATORS, Problem, problem

__all__ = [
    "GENERATORS",
    "Problem",
    "RosMap",
    "ScenQueries",
    "Scenario",
    "ascii_map",
    "load_map",
    "paper_scenario",
    "problem",
    "printed_tolerance",
    "random_free_cells",
    "random_map",
    "random_problem",
    "random_problems",
    "read_image",
    "read_map",
    "read_npy",
    "read_ros",
    "read_scen",
    "write_image",
    "write_map",
    "write_ros",
]
