"""Baselines beside the fusion: A* with replanning and a dynamic-window follower.

The public face of the package (its modules are private). Both planners run in the fusion's
world (:mod:`jaxplan.apf`'s moving obstacles, collision rule, status codes) and return an
:class:`jaxplan.apf.Rollout`, so :func:`jaxplan.metrics.rollout_metrics` measures them like the
fusion (:func:`baseline_metrics` adds their own counts):

* :func:`replan_plan` (``planner="replan"``): exact A* on the static map plus the moving
  obstacles' inflated cells, again every ``k`` steps or when the path is blocked, followed at
  the fusion's speed (:class:`ReplanParams`, :class:`ReplanConfig`);
* :func:`dwa_plan` (``planner="dwa"``): a unicycle robot with velocity and acceleration
  limits choosing, every control period, the best velocity sample of its dynamic window
  (:class:`DWAParams`, :class:`DWAConfig`).

Both are pure functions of one problem: ``jax.jit(jax.vmap(...))`` batches maps, starts,
goals and parameters, and a problem alone gives its row of a batch bit for bit.

What the two share with the fusion and how a run is measured:

* the moving obstacles are :func:`jaxplan.apf.moving_positions` (unit squares going back and
  forth along segments), placed at the run's clock ``t_n = n * dt``;
* a position collides as in the APF rollouts: its cell (round half up) is outside the map or
  an obstacle of the map inflated by the robot radius, or it lies inside or on a moving
  obstacle's square; each position is checked before the robot moves on, in the rollouts'
  order (collision, goal, stall, step cap);
* a run's metrics are those of the positions it checks (row 0 the start, then one per move):
  length, turns, turning angle and curvature as :func:`jaxplan.metrics.path_metrics` counts
  them, the static clearance as :func:`jaxplan.path.min_clearance` on the map walled by
  obstacle cells (capped at ``clear_cap``, like the rollouts' ``min_clear_static`` with
  ``border="wall"``), the moving clearance the least distance from each position to the moving
  squares at its time. They are accumulated while the run goes, so a run
  keeps its positions (``max_steps + 1`` rows, ``8 * (max_steps + 1)`` bytes a problem) only
  with ``record=True``: under ``vmap`` a loop whose lanes end at different iterations selects
  its whole state at every iteration, and a record in that state would be copied once a
  step.
"""

from jaxplan.baselines._dwa import (
    DWA_CONFIG,
    DWA_RANGES,
    DWAConfig,
    DWAParams,
    DWAResult,
    check_dwa_config,
    check_dwa_params,
    check_dwa_problem,
    dwa_defaults,
    dwa_plan,
    dwa_rollout,
)
from jaxplan.baselines._measure import baseline_metrics
from jaxplan.baselines._replan import (
    REPLAN_CONFIG,
    REPLAN_RANGES,
    ReplanConfig,
    ReplanParams,
    ReplanResult,
    check_replan_config,
    check_replan_params,
    check_replan_problem,
    replan_defaults,
    replan_plan,
    replan_rollout,
)

__all__ = [
    "DWA_CONFIG",
    "DWA_RANGES",
    "DWAConfig",
    "DWAParams",
    "DWAResult",
    "REPLAN_CONFIG",
    "REPLAN_RANGES",
    "ReplanConfig",
    "ReplanParams",
    "ReplanResult",
    "baseline_metrics",
    "check_dwa_config",
    "check_dwa_params",
    "check_dwa_problem",
    "check_replan_config",
    "check_replan_params",
    "check_replan_problem",
    "dwa_defaults",
    "dwa_plan",
    "dwa_rollout",
    "replan_defaults",
    "replan_plan",
    "replan_rollout",
]
