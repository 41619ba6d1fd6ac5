"""Built-in cases for the paper's two APF failures (section 2, "APF and its optimization").

* :func:`goal_near_obstacle`: the goal lies inside an obstacle's influence radius ``rho0``.
  With the classic repulsion (eq. 17) the goal is not the minimum of the total potential, so
  the robot settles (and, with a fixed step, jitters) short of it; the improved repulsion
  (eq. 21) vanishes at the goal and the robot reaches it.
* :func:`u_trap`: a U-shaped obstacle opening toward the start with the goal behind it. Plain
  APF runs into the U and stalls in its local minimum; the hybrid plans around it (A* on the
  map with the pocket closed) and follows the trajectory points.

Both are 20 x 20 like :func:`jaxplan.maps.paper_scenario`, so they batch with it, and use the
Table 3 parameters. All coordinates are ``(row, col)``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from jaxplan.maps._scenario import TABLE3

SIZE = 20


class Case(NamedTuple):
    """A constructed planning problem (``(row, col)`` everywhere)."""

    name: str  # short identifier
    occ: np.ndarray  # (H, W), bool: static obstacles
    start: np.ndarray  # (2,), int32
    goal: np.ndarray  # (2,), int32
    moving_ends: np.ndarray  # (M, 2, 2), float32 (here M = 0)
    moving_speed: np.ndarray  # (M,), float32
    params: dict  # Table 3 parameters
    expect: str  # what the paper claims happens


def _case(name, occ, start, goal, expect) -> Case:
    return Case(
        name,
        occ,
        np.array(start, np.int32),
        np.array(goal, np.int32),
        np.zeros((0, 2, 2), np.float32),
        np.zeros((0,), np.float32),
        dict(TABLE3),
        expect,
    )


def goal_near_obstacle() -> Case:
    """Goal ``(10, 10)`` right next to the obstacle cell ``(10, 11)`` (``d = 0.5 < rho0 = 2``).

    Parameters: Table 3 except ``k_rep = 5``. With the Table 3 ``k_rep = 20`` the improved
    potential (eq. 21) also has a local minimum about 0.35 cells from this goal (its
    ``sqrt(d_goal)`` factor does not cancel the ``1 / d^3`` growth of the repulsion fast
    enough), so neither variant reaches it; ``tests/test_apf.py`` records both facts.

    Returns:
        A fresh :class:`Case` named ``"goal_near_obstacle"``: a 20 x 20 map with the one
        obstacle cell ``(10, 11)``, start ``(3, 3)``, goal ``(10, 10)``, no moving obstacles,
        the Table 3 parameters with ``k_rep = 5.0`` and the expected outcome.

    >>> c = goal_near_obstacle()
    >>> bool(c.occ[10, 11]), bool(c.occ[c.goal[0], c.goal[1]]), c.params["k_rep"]
    (True, False, 5.0)
    """
    occ = np.zeros((SIZE, SIZE), bool)
    occ[10, 11] = True
    c = _case(
        "goal_near_obstacle",
        occ,
        (3, 3),
        (10, 10),
        "classic APF stops short of the goal (STALLED); improved APF reaches it (OK)",
    )
    c.params["k_rep"] = 5.0
    return c


def u_trap() -> Case:
    """A U opening upward toward the start (interior rows 6-11, cols 8-11), goal below it.

    Returns:
        A fresh :class:`Case` named ``"u_trap"``: a 20 x 20 map with the U (arms on columns 7
        and 12, rows 6-12, bottom on row 12), start ``(2, 9)`` above its opening, goal
        ``(17, 10)`` below it, no moving obstacles, the Table 3 parameters and the expected
        outcome.

    >>> c = u_trap()
    >>> int(c.occ.sum())
    18
    """
    occ = np.zeros((SIZE, SIZE), bool)
    occ[6:13, 7] = True  # left arm
    occ[6:13, 12] = True  # right arm
    occ[12, 8:12] = True  # closed bottom
    return _case(
        "u_trap",
        occ,
        (2, 9),
        (17, 10),
        "plain APF stalls inside the U (STALLED); the hybrid goes around it (OK)",
    )


__all__ = ["Case", "goal_near_obstacle", "u_trap"]
