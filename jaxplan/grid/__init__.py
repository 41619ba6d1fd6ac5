"""The grid model: coordinates, moves, heuristics and the paper's map preprocessing.

This module defines the coordinate conventions and writes their conversions (flat indices,
the paper's Cartesian cells, world metres); the search, path, APF and map modules compute
on ``(row, col)`` arrays in these conventions and convert through the functions here.
Conventions (used everywhere):

* A map is an occupancy array ``occ[row, col]`` of ``bool``, ``True`` = obstacle; row 0 is the
  top row (as in an image or a MovingAI file).
* A cell is ``(row, col)``; a flat index is ``row * width + col`` (:func:`to_flat`,
  :func:`from_flat`).
* Continuous positions (APF, Bezier curves) are ``(row, col)`` floats: cell ``(r, c)`` is the
  unit square centred on ``(r, c)``.
* The paper speaks in Cartesian ``(x, y)``, 1-based, origin at the lower-left cell:
  :func:`paper_to_rc` and :func:`rc_to_paper` convert (``row = H - y``, ``col = x - 1``).

Moves are the 8-neighbourhood with cost 1 (straight) and ``float32(sqrt(2))`` (diagonal).
The diagonal rule decides when a diagonal move is legal; it looks at the two orthogonal
cells the move passes:

* ``"no_corner_cutting"`` (default; the MovingAI rule and the paper's fix of Fig. 12):
  both must be free;
* ``"no_squeeze"``: at least one must be free (no squeezing between two diagonal blocks);
* ``"allow"``: always legal.

Preprocessing (paper section 2, Fig. 4): :func:`inflate` grows obstacles by the robot
radius; :func:`close_concave` fills the free cells of concave obstacle pockets with virtual
obstacles. The JAX adaptation of the closing is explained in its docstring: it is a local,
table-driven rule applied in nine interleaved phases, so every sweep is a handful of
whole-array shifts and one gather, and it is exact (it provably keeps every shortest
distance between the cells it keeps).

Weighted grids (cost maps, :func:`edge_costs`): a move costs its length times a cell-cost rule
(``"mean"`` of the two cells, default, or the cost of the cell ``"entered"``); cells of
infinite cost are obstacles; the heuristics are scaled by the least free-cell cost.

The public face of the package; its modules (``_coords``, ``_moves``, ``_costs``, ``_preprocess`` and the
native closing ``_native``) are private.
"""

from __future__ import annotations

from jaxplan._checks import (
    OCCUPANCY_CONVENTION,
    as_occupancy,
    batch_size,
    check_cell,
    check_choice,
    check_unit_interval,
    is_traced,
)
from jaxplan._f32 import rounded, square_distance, square_gap
from jaxplan.grid._coords import (
    cell_of,
    from_flat,
    in_bounds,
    paper_to_rc,
    rc_to_paper,
    rc_to_world,
    to_flat,
    world_to_rc,
)
from jaxplan.grid._costs import (
    COST_RULES,
    SMALLEST_COST,
    CostInputs,
    as_costs,
    cost_inputs,
    cost_obstacles,
    costs_valid,
    edge_costs,
    heuristic_scale,
    with_lethal,
)
from jaxplan.grid._moves import (
    DIAGONAL_RULES,
    HEURISTICS,
    MOVE_COST,
    OFFSETS,
    SQRT2,
    heuristic_map,
    heuristic_value,
    move_mask,
    neighbour_moves,
    shift,
    weighted_priority,
)
from jaxplan.grid._moves import DiagonalRule as DiagonalRule
from jaxplan.grid._moves import Heuristic as Heuristic
from jaxplan.grid._native import closed_map
from jaxplan.grid._preprocess import (
    close_concave,
    component_labels,
    disc_offsets,
    disc_profile,
    inflate,
    inflate_checked,
)

__all__ = [
    "COST_RULES",
    "DIAGONAL_RULES",
    "SMALLEST_COST",
    "CostInputs",
    "HEURISTICS",
    "MOVE_COST",
    "OFFSETS",
    "SQRT2",
    "OCCUPANCY_CONVENTION",
    "as_costs",
    "as_occupancy",
    "batch_size",
    "cell_of",
    "check_cell",
    "check_choice",
    "check_unit_interval",
    "close_concave",
    "closed_map",
    "component_labels",
    "cost_inputs",
    "cost_obstacles",
    "costs_valid",
    "disc_profile",
    "disc_offsets",
    "edge_costs",
    "from_flat",
    "heuristic_map",
    "heuristic_scale",
    "heuristic_value",
    "in_bounds",
    "inflate",
    "inflate_checked",
    "is_traced",
    "move_mask",
    "neighbour_moves",
    "paper_to_rc",
    "rc_to_paper",
    "rc_to_world",
    "rounded",
    "shift",
    "square_distance",
    "square_gap",
    "to_flat",
    "weighted_priority",
    "with_lethal",
    "world_to_rc",
]
