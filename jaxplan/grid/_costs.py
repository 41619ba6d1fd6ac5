"""The cost model of weighted grids: what a move costs on a cost map.

A cost map is a float32 array ``cost[row, col]`` beside the occupancy: the cost per unit of
length of crossing the cell. Cells whose cost is ``+inf`` are obstacles (lethal), as are the
occupancy's; every other cost must be ``>= 0`` (a negative or NaN cost is an invalid input).
Costs below the smallest normal float32 (``2**-126``, subnormals and ``-0``) count as ``+0``
on every backend, and a map whose least free-cell cost times ``H + W`` overflows float32 is
an invalid input (its heuristic would overflow). A binary map is the cost map of ones, and
gives the unweighted search bit for bit.

A legal move from cell ``a`` to its neighbour ``b`` (the diagonal rule as on binary maps,
applied to the obstacles above) costs its length times a cell-cost rule, in float32:

* ``"mean"`` (default): ``len * ((cost[a] + cost[b]) * 0.5)``, each operation rounded to
  float32, the rule of scikit-image's ``MCP_Geometric``: half of each cell is crossed, so a
  path costs the same in both directions (the paper's path-symmetry metric stays
  meaningful) and the start and goal cells count half each;
* ``"entered"``: ``len * cost[b]``, the cost of the cell entered (pyastar2d's rule): the
  start cell is free of charge and the goal cell paid in full.

``len`` is 1 for a straight move and ``float32(sqrt 2)`` for a diagonal one
(:data:`jaxplan.grid.MOVE_COST`). The heuristics are scaled by the least cost of a free
cell (:func:`heuristic_scale`): each move costs at least ``len`` times that, so the scaled
heuristics stay admissible and consistent and ``w = 0.5`` stays exact.

JAX adaptation. :func:`edge_costs` tabulates the eight moves' costs of every cell once,
before a search, in the layout the searches gather from (eight floats per cell): the
search loop adds a gathered value to ``g`` and never multiplies, so no fused multiply-add
can change its bits, and the native kernel computes the same table entries with the same
float32 operations (``jaxplan/native/astar.cc``, built without contraction).
"""

from __future__ import annotations

from typing import Literal, NamedTuple

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Float, Shaped

from jaxplan._checks import check_choice
from jaxplan.grid._moves import MOVE_COST, OFFSETS, shift

COST_RULES = ("mean", "entered")
"""The cell-cost rules of a move (see the module docstring): ``"mean"`` (default) and ``"entered"``."""

CostRule = Literal["mean", "entered"]


def cost_obstacles(occ: Bool[Array, "*B H W"], cost: Float[Array, "*B H W"]) -> Bool[Array, "*B H W"]:
    """The obstacles of a weighted map: the occupancy's and the cells of infinite cost.

    Args:
        occ: ``(..., H, W)`` bool, ``True`` = obstacle.
        cost: ``(..., H, W)`` float32 cell costs (broadcast against ``occ``).

    Returns:
        ``(..., H, W)`` bool.

    >>> cost_obstacles(jnp.array([[False, True, False]]), jnp.array([[1.0, 1.0, jnp.inf]])).tolist()
    [[False, True, True]]
    """
    return jnp.asarray(occ, bool) | (jnp.asarray(cost, jnp.float32) == jnp.inf)


def costs_valid(cost: Float[Array, "*B H W"]) -> Bool[Array, "*B"]:
    """Whether every cell cost of each map is ``>= 0`` or ``+inf`` (``False`` for NaN or a
    negative cost).

    Args:
        cost: ``(..., H, W)`` float32 cell costs.

    Returns:
        ``(...)`` bool.
    """
    return jnp.all(jnp.asarray(cost, jnp.float32) >= 0.0, axis=(-2, -1))


SMALLEST_COST = np.float32(2.0**-126)
"""The least positive cell cost a search uses as it is; smaller ones (subnormals) count as 0."""


class CostInputs(NamedTuple):
    """What a search on cost maps reads (:func:`cost_inputs`; leading batch axes ``*B``)."""

    obstacles: Bool[Array, "*B H W"]  # the occupancy's obstacles and the lethal cells
    cost: Float[Array, "*B H W"]  # the costs, those below SMALLEST_COST (and -0) as +0
    scale: Float[Array, "*B"]  # the heuristics' factor (heuristic_scale)
    valid: Bool[Array, "*B"]  # costs_valid, and the scaled heuristic stays finite


def cost_inputs(occ: Bool[Array, "*B H W"], cost: Float[Array, "*B H W"]) -> CostInputs:
    """The one reading of a cost map that every search backend shares (module docstring).

    Args:
        occ: ``(..., H, W)`` bool, ``True`` = obstacle.
        cost: ``(..., H, W)`` float32 cell costs.

    Returns:
        A :class:`CostInputs`.

    >>> ci = cost_inputs(jnp.zeros((1, 3), bool), jnp.array([[1e-45, 2.0, jnp.inf]]))
    >>> ci.cost.tolist(), ci.obstacles.tolist(), float(ci.scale), bool(ci.valid)
    ([[0.0, 2.0, inf]], [[False, False, True]], 0.0, True)
    """
    cost = jnp.asarray(cost, jnp.float32)
    valid = costs_valid(cost)
    cost = jnp.where(cost < SMALLEST_COST, jnp.float32(0.0), cost)  # subnormals, -0 (and invalid) as +0
    obstacles = cost_obstacles(occ, cost)
    scale = heuristic_scale(obstacles, cost)
    h, w = cost.shape[-2:]
    valid = valid & (scale * jnp.float32(h + w) < jnp.inf)
    return CostInputs(obstacles, cost, scale, valid)


def heuristic_scale(obstacles: Bool[Array, "*B H W"], cost: Float[Array, "*B H W"]) -> Float[Array, "*B"]:
    """The least cost of a free cell of each map (1 where no cell is free): the factor of the
    heuristics on that map, so that they stay admissible.

    Args:
        obstacles: ``(..., H, W)`` bool, the weighted map's obstacles (:func:`cost_obstacles`).
        cost: ``(..., H, W)`` float32 cell costs.

    Returns:
        ``(...)`` float32.

    >>> float(heuristic_scale(jnp.array([[True, False, False]]), jnp.array([[0.5, 3.0, 2.0]])))
    2.0
    """
    c = jnp.where(obstacles, jnp.inf, jnp.asarray(cost, jnp.float32))
    m = jnp.min(c, axis=(-2, -1))
    return jnp.where(m == jnp.inf, jnp.float32(1.0), m)


def edge_costs(cost: Float[Array, "*B H W"], rule: str = "mean") -> Float[Array, "*B H W 8"]:
    """The cost of each of the eight moves (:data:`jaxplan.grid.OFFSETS`) out of every cell.

    Entries of moves that leave the map are ``inf``; a move's legality (obstacles, the
    diagonal rule) is not decided here but by :func:`jaxplan.grid.move_mask` on
    :func:`cost_obstacles`.

    Args:
        cost: ``(..., H, W)`` float32 cell costs.
        rule: ``"mean"`` or ``"entered"`` (:data:`COST_RULES`, static).

    Returns:
        ``(..., H, W, 8)`` float32: entry ``[r, c, k]`` is the cost of the move ``OFFSETS[k]``
        from ``(r, c)``.

    >>> e = edge_costs(jnp.array([[1.0, 3.0]]))
    >>> float(e[0, 0, 1]), float(e[0, 1, 3])  # east from (0, 0), west from (0, 1)
    (2.0, 2.0)
    >>> float(edge_costs(jnp.array([[1.0, 3.0]]), "entered")[0, 0, 1])
    3.0
    """
    check_choice(rule, COST_RULES, "cost_rule")
    c = jnp.asarray(cost, jnp.float32)
    out = []
    for k, (dr, dc) in enumerate(OFFSETS.tolist()):
        nb = shift(c, dr, dc, fill=jnp.inf)
        per_len = (c + nb) * jnp.float32(0.5) if rule == "mean" else nb
        out.append(jnp.float32(MOVE_COST[k]) * per_len)
    return jnp.stack(out, axis=-1)


def as_costs(cost: Shaped[ArrayLike, "H W"], shape: tuple[int, ...], name: str = "cost") -> np.ndarray:
    """A concrete cost map checked at a public door: float32 of the map's ``shape``, every
    cost ``>= 0`` or ``+inf``.

    Args:
        cost: the cell costs (any real dtype).
        shape: the shape the costs must have (the map's).
        name: the argument's name, for the message.

    Returns:
        The float32 NumPy array.

    Raises:
        ValueError: a shape that is not the map's, a NaN or a negative cost, naming ``name``.
    """
    a = np.asarray(cost)
    if not (np.issubdtype(a.dtype, np.floating) or np.issubdtype(a.dtype, np.integer)) or a.dtype == bool:
        raise ValueError(f"{name} must be real numbers (float32 cell costs), got dtype {a.dtype}")
    if a.shape != tuple(shape):
        raise ValueError(f"{name} must have the map's shape {tuple(shape)}, got {a.shape}")
    a = a.astype(np.float32)
    bad = ~(a >= 0.0)
    if bad.any():
        r, c = np.argwhere(bad)[0][-2:]
        raise ValueError(
            f"{name} must be >= 0 or +inf (an obstacle) in every cell, got {a[..., r, c].ravel()[0]} "
            f"at (row {r}, col {c}) ({int(bad.sum())} such cells)"
        )
    return a


def with_lethal(occ: np.ndarray, cost: Shaped[ArrayLike, "H W"], name: str = "cost") -> np.ndarray:
    """A concrete map with the lethal cells of its cost map added, at a public door: ``occ``
    (bool, NumPy) or'ed with the ``+inf`` cells of :func:`as_costs` (which checks ``cost``).

    Args:
        occ: ``(H, W)`` bool NumPy map.
        cost: its cell costs.
        name: the costs' argument name, for the messages.

    Returns:
        ``(H, W)`` bool NumPy array.

    Raises:
        ValueError: as :func:`as_costs`.

    >>> with_lethal(np.zeros((1, 2), bool), [[1.0, np.inf]]).tolist()
    [[False, True]]
    """
    return occ | np.isinf(as_costs(cost, occ.shape, name))


__all__ = [
    "COST_RULES",
    "SMALLEST_COST",
    "CostInputs",
    "CostRule",
    "as_costs",
    "cost_inputs",
    "cost_obstacles",
    "costs_valid",
    "edge_costs",
    "heuristic_scale",
    "with_lethal",
]
