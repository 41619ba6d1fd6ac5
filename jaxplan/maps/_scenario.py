"""The built-in paper-like scenario: a 20 x 20 map with a concave obstacle (paper section 3).

The paper prints no obstacle list, so this map is a reconstruction with the features its
experiments rely on, all given in the paper's Cartesian 1-based ``(x, y)`` coordinates and
converted once with :func:`jaxplan.grid.paper_to_rc`:

* a C-shaped concave obstacle whose pocket opens toward the start (Fig. 11, Table 1);
* the block around ``(14, 10)``-``(15, 11)``: with ``(15, 11)`` deleted (``fig12=True``) the
  cells ``(14, 11)`` and ``(15, 10)`` leave a diagonal gap that only a corner-cutting rule
  would squeeze through (Fig. 12);
* moving obstacle 1 going up and down over ``(6, 3..5)`` and moving obstacle 2 going left and
  right over ``(13..17, 14)`` (section 3.3), on free cells;
* the Table 3 parameters.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from jaxtyping import ArrayLike

from jaxplan import grid

SIZE = 20

TABLE3 = {
    "w": 0.5,
    "k_att": 20.0,
    "k_rep": 20.0,
    "k_att_tra": 3.0,
    "rho0": 2.0,
    "rho0_tra": 1.0,
    "step_apf": 0.05,
}
"""Table 3 of the paper."""

# Static obstacles, paper (x, y) cells.
_C_SHAPE = (
    [(x, 13) for x in range(7, 12)]  # top arm
    + [(11, y) for y in range(8, 13)]  # back wall (pocket opens to the left, toward the start)
    + [(x, 8) for x in range(7, 11)]  # bottom arm
)
_FIG12_BLOCK = [(14, 11), (15, 10), (15, 11), (16, 10), (16, 9)]
_OTHER = (
    [(x, 16) for x in range(3, 7)]  # a wall in the upper left
    + [(4, y) for y in range(8, 11)]  # a post on the left
    + [(y, 4) for y in range(10, 13)]  # a low wall, paper (10..12, 4)
    + [(18, y) for y in range(3, 7)]  # a wall on the right
    + [(x, 18) for x in range(13, 16)]  # near the goal
    + [(9, 17), (9, 18)]
)
START_XY = (2, 2)
"""Paper ``(x, y)`` of the start."""
GOAL_XY = (19, 19)
"""Paper ``(x, y)`` of the goal."""
MOVING_XY = (((6, 3), (6, 5)), ((13, 14), (17, 14)))
"""The two moving obstacles' segment endpoints, paper ``(x, y)``."""
MOVING_SPEED = (0.5, 0.8)
"""The two moving obstacles' speeds, cells per time unit."""


class Scenario(NamedTuple):
    """A planning problem with its moving obstacles, all in ``(row, col)``."""

    occ: np.ndarray  # (H, W), bool: static obstacles
    start: np.ndarray  # (2,), int32: (row, col)
    goal: np.ndarray  # (2,), int32: (row, col)
    moving_ends: np.ndarray  # (M, 2, 2), float32: back-and-forth segment endpoints (row, col)
    moving_speed: np.ndarray  # (M,), float32: cells per time unit
    params: dict  # Table 3 parameters


def _cells_rc(cells_xy):
    return [grid.paper_to_rc(x, y, SIZE) for x, y in cells_xy]


def paper_scenario(fig12: bool = False) -> Scenario:
    """The paper's built-in 20 x 20 scenario (its Fig. 11-16 and Table 3).

    Args:
        fig12: delete the obstacle at paper cell ``(15, 11)``, the map of the paper's
            Fig. 12 (the diagonal rule).

    Returns:
        A :class:`Scenario` of NumPy arrays: ``occ`` ``(20, 20)`` bool, ``start`` and ``goal``
        ``(2,)`` int32 ``(row, col)``, the two moving obstacles' segment ends ``(2, 2, 2)`` and
        speeds ``(2,)``, and Table 3's parameters.

    >>> sc = paper_scenario()
    >>> sc.occ.shape, sc.start.tolist(), sc.goal.tolist()
    ((20, 20), [18, 1], [1, 18])
    """
    occ = np.zeros((SIZE, SIZE), dtype=bool)
    cells = _C_SHAPE + _FIG12_BLOCK + _OTHER
    if fig12:
        cells = [c for c in cells if c != (15, 11)]
    for r, c in _cells_rc(cells):
        occ[r, c] = True
    start = np.array(grid.paper_to_rc(*START_XY, SIZE), dtype=np.int32)
    goal = np.array(grid.paper_to_rc(*GOAL_XY, SIZE), dtype=np.int32)
    ends = np.array([[grid.paper_to_rc(x, y, SIZE) for x, y in seg] for seg in MOVING_XY], dtype=np.float32)
    for seg in MOVING_XY:
        (x0, y0), (x1, y1) = seg
        for x in range(min(x0, x1), max(x0, x1) + 1):
            for y in range(min(y0, y1), max(y0, y1) + 1):
                r, c = grid.paper_to_rc(x, y, SIZE)
                assert not occ[r, c], "moving obstacles run on free cells"
    return Scenario(occ, start, goal, ends, np.array(MOVING_SPEED, np.float32), dict(TABLE3))


def ascii_map(occ: ArrayLike, marks: dict[tuple[int, int], str] | None = None) -> str:
    """Text drawing of a map, row 0 on top.

    Args:
        occ: the map, ``(H, W)``, truthy = obstacle.
        marks: characters to draw over cells, ``{(row, col): char}``.

    Returns:
        ``H`` lines of ``W`` characters: ``#`` obstacle, ``.`` free, or the cell's mark.

    >>> print(ascii_map([[0, 1], [0, 0]], {(1, 0): "S"}))
    .#
    S.
    """
    occ = np.asarray(occ)
    marks = marks or {}
    lines = []
    for r in range(occ.shape[0]):
        lines.append("".join(marks.get((r, c), "#" if occ[r, c] else ".") for c in range(occ.shape[1])))
    return "\n".join(lines)


__all__ = [
    "GOAL_XY",
    "MOVING_SPEED",
    "MOVING_XY",
    "START_XY",
    "Scenario",
    "TABLE3",
    "ascii_map",
    "paper_scenario",
]
