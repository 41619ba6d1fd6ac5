"""Path post-processing: redundant-node removal, Bezier smoothing (eq. 13-14), trajectory points.

What it implements. The paper's step 4-5 (section 2, "Bezier curve optimization" and
"Algorithm combination process"): the A* grid path loses its redundant nodes, is smoothed
with Bezier curves and is discretised into trajectory points for the APF.

* :func:`prune_path`: drop collinear nodes, then greedy line-of-sight shortcutting (drop
  node ``i`` when the last kept node sees node ``i + 1``). Line of sight is exact and
  conservative: a segment is free when it does not touch the closed square of any obstacle
  cell grown by ``clearance`` on every side (an axis-aligned box, a superset of the rounded
  Minkowski sum, so it never accepts a segment closer than ``clearance``). With
  ``clearance = 0`` touching a corner already blocks, so shortcuts never cut obstacle
  corners, and every edge of a ``no_corner_cutting`` A* path passes the test: the pruned path
  is collision free and never longer than the grid path.
* :func:`bezier`: the n-order Bezier curve of eq. (13) in Bernstein form with binomial
  coefficients, evaluated in the log domain (``lgamma`` and ``xlogy``) so padded control
  polygons and ``t in {0, 1}`` are exact; fine up to a few dozen control points in float32.
* :func:`smooth_path`: one global curve can cut closer to obstacles than the polygon of its
  key nodes, so the default is *segmented* smoothing: at every turn a quadratic Bezier
  (eq. 14) from a point ``A`` on the incoming segment through the control point at the node
  to a point ``C`` on the outgoing segment, ``A`` and ``C`` trimmed to
  ``min(trim, half the segment)`` from the node (``trim >= any segment`` gives the
  midpoints). Each turn curve is checked at ``samples`` points: every sample must have
  clearance ``> clearance + h / 2`` (``h`` the largest gap between samples); a turn that
  fails keeps its straight polyline ``A -> node -> C``. The global n-order curve is
  offered (``mode="global"``) and is verified the same way; if it fails, the segmented
  curve is used and ``global_ok`` says so.
* :func:`resample`: trajectory points at a fixed arc-length spacing, the last point exactly
  at the goal, with a discrete (Menger, three-point) curvature per point.
* :func:`min_clearance`: the least distance from a path's points to the obstacle squares
  (:func:`jaxplan.metrics.path_metrics` measures a path with it).
* :func:`capped_table` / :func:`table_clearance`: the capped clearance of many points of one
  map (the dynamic window's samples, :mod:`jaxplan.baselines`), from a table of the nearest
  obstacle column of each window row made once per map: ``2m + 1`` distances a point, the
  same bits as :func:`point_clearance`.

JAX adaptation. Everything is a fixed-capacity buffer with a count: pruned nodes keep the
A* path capacity ``P`` (``-1`` padded like :class:`jaxplan.AStarResult`), the dense curve has
``2 + (P - 2) * samples`` points (the tail repeats the last point, so it has zero length and
needs no mask), the trajectory has a static capacity ``T`` and an overflow flag. The
shortcut pass and the turn checks of the smoothing are ``lax.while_loop`` s over the
``n_nodes`` valid nodes, not over the capacity (under ``vmap`` the batch runs until its
longest path is done). On maps of up to ``64 * 64`` cells a shortcut test is one
vectorised slab test against all ``H * W`` cells and an exact clearance a min over every
cell; on larger maps the shortcut test (given the static bound ``clear_cap`` of the
clearance, as the fusion planner gives it) visits only windows along the segment, and the
exact clearance searches ``16 x 16`` blocks in rings around the points until no unvisited
block can be nearer: the same answers, in memory independent of the map's size. With a
static cap (``clear_cap``, as the fusion planner's smoothing uses) a clearance is read
from the ``(2m+1)^2`` cells around each point. Sums over a path run in a sequential scan and products that
feed them are rounded on their own, so a path gets the same bits alone and in a batch. All
functions are written for one path; ``jax.vmap`` them over maps, paths and parameters.

One model for every backend. Every product that feeds an add is rounded on its own
(:func:`jaxplan.grid.rounded`), a division by a value that a batch may share is written as a
product with its reciprocal (what XLA makes of it), the arc lengths of :func:`resample` are
:func:`prefix_sums` (a fixed order of additions, not whatever ``jnp.cumsum`` lowers to) and
its lookup is :func:`search_right` (a fixed binary search). So the stage has the same bits on
every device, and its native twin (``_native``) computes them on the CPU from pruning to
the trajectory, at a cost that grows with each path rather than with the capacities.

Geometry convention (from :mod:`jaxplan.grid`): points are ``(row, col)`` floats, cell
``(r, c)`` is the unit square centred on ``(r, c)``; distances to obstacle squares are
:func:`jaxplan.grid.square_distance` (also importable from here).

The public face of the package; its modules (``_clearance``, ``_prune``, ``_smooth`` and the
native path stage ``_native``) are private.
"""

from __future__ import annotations

from jaxplan._f32 import PREFIX_BLOCK, block_sum, prefix_sums, square_distance
from jaxplan.path._clearance import (
    CappedTable,
    capped_clearance,
    capped_table,
    capped_window,
    fill_tail,
    min_clearance,
    point_clearance,
    segment_free,
    table_clearance,
    table_entry,
)
from jaxplan.path._costs import move_costs, polyline_cost, segment_cost
from jaxplan.path._native import PathStage, path_stage, trajectory_clearance
from jaxplan.path._prune import PrunedPath, prune_path, remove_collinear, shortcut
from jaxplan.path._smooth import (
    SmoothPath,
    Trajectory,
    bernstein,
    bezier,
    default_traj_capacity,
    menger_curvature,
    quadratic_bezier,
    resample,
    search_right,
    smooth_path,
)

__all__ = [
    "CappedTable",
    "PREFIX_BLOCK",
    "PathStage",
    "PrunedPath",
    "SmoothPath",
    "Trajectory",
    "bernstein",
    "block_sum",
    "capped_clearance",
    "capped_table",
    "capped_window",
    "bezier",
    "default_traj_capacity",
    "fill_tail",
    "menger_curvature",
    "move_costs",
    "path_stage",
    "min_clearance",
    "point_clearance",
    "polyline_cost",
    "prefix_sums",
    "prune_path",
    "quadratic_bezier",
    "remove_collinear",
    "resample",
    "search_right",
    "segment_cost",
    "segment_free",
    "shortcut",
    "smooth_path",
    "table_clearance",
    "table_entry",
    "square_distance",
    "trajectory_clearance",
]
