"""Gradient-based tuning of the APF and fusion gains with optax (``jaxplan tune``).

What it does. A grid sweep of five gains at four values costs ``4^5 = 1024`` rollouts per
map; here the gains (by default ``k_att``, ``k_rep``, ``rho0``, ``k_att_tra`` for the fusion,
the first three for APF alone; ``rho0_tra`` and ``step_apf`` on request, see
:data:`DEFAULT_TUNED`) are tuned by gradient descent on a *differentiable surrogate* of the
rollout's outcome, averaged over minibatches of random maps, and the best iterate is picked
by the *real* planner's success rate on held-out validation maps.

What it holds:

* the differentiable, fixed-horizon surrogate of the rollout (:func:`surrogate_rollout`,
  :func:`surrogate_batch`, :class:`SurrogateConfig`: what it differentiates, relaxes and
  holds fixed; the loss);
* the settings of a run (:class:`TuneSettings`), the default grid, the map splits and the
  parametrisation of the tuned gains (:func:`to_raw`, :func:`from_raw`);
* train, validation and test problems (:func:`make_problems`: maps of the sweep's draw with
  their fixed search and smoothing stage);
* the real planner on a problem set, its summary and the comparison of gain sets
  (:func:`evaluate`, :func:`summarize`, :func:`compare`);
* cost maps (``TuneSettings.costs``: nav2's inflation layer around every map's obstacles,
  :func:`map_costs`): the plans and rollouts on the costs, the executed trajectories'
  integrated cost in every evaluation, ``TuneSettings.objective="cost"`` ranking equal
  success rates by it (every method), and the surrogate's excess-cost term (``w_cost``);
* the optax loop and the grid baseline (:func:`tune`, :func:`grid_baseline`);
* random search and an evolution strategy on the real planner (:func:`random_search`,
  :func:`evolution_strategy`);
* the surrogate's gradient against central differences of the smoothed real objective
  (:func:`gradient_check`);
* ``params.json`` (gains, settings, versions), written and read (:func:`save_params`,
  :func:`load_params`); the learning curve and ``summary.md`` (:func:`plot_curve`,
  :func:`save_curve`);
* a whole run with one of the methods (:func:`run`, ``--method``), writing its files as it
  goes, and the ``jaxplan tune`` command (:func:`main`).

JAX adaptation: one compiled training step (fixed minibatch size, trajectory points trimmed
to the longest of the training set), one compiled evaluation (problems in fixed-size chunks,
the last padded), one compiled preparation (same), and the grid sweep's compiled chunk.
"""

from __future__ import annotations

from jaxplan.tune._cli import main, max_steps_arg
from jaxplan.tune._evaluation import EVAL_FIELDS as EVAL_FIELDS
from jaxplan.tune._evaluation import compare, evaluate, real_rollout, summarize
from jaxplan.tune._gradcheck import OBJECTIVES, gradient_check
from jaxplan.tune._io import load_params, params_doc, preset_doc, save_params
from jaxplan.tune._io import versions as versions
from jaxplan.tune._methods import TuneResult, grid_baseline, grid_rollouts, make_optimizer, tune
from jaxplan.tune._pipeline import METHODS, default_budget, run, run_method
from jaxplan.tune._problems import CHUNK as CHUNK
from jaxplan.tune._problems import (
    Problems,
    concat_problems,
    make_problems,
    map_costs,
    problem_sets,
    resolve_max_steps,
    sweep_spec,
)
from jaxplan.tune._report import fmt_rate as fmt_rate
from jaxplan.tune._report import plot_curve, save_curve
from jaxplan.tune._search import BOX, evolution_strategy, random_search
from jaxplan.tune._settings import (
    COST_OPTIONS,
    DEFAULT_TUNED,
    FAMILIES,
    GENERATORS,
    GRID,
    OBJECTIVE_VALUES,
    PLANNERS,
    SPLIT_OFFSETS,
    TUNABLE,
    Space,
    TuneSettings,
    check_settings,
    families,
    family_settings,
    from_raw,
    to_raw,
)
from jaxplan.tune._settings import (
    DEFAULT_SETTINGS as DEFAULT_SETTINGS,
)
from jaxplan.tune._settings import PLAN_FIELDS as PLAN_FIELDS
from jaxplan.tune._settings import RHO0_START_FRACTION as RHO0_START_FRACTION
from jaxplan.tune._settings import hybrid_config as hybrid_config
from jaxplan.tune._settings import space_of as space_of
from jaxplan.tune._surrogate import DEFAULT_SURROGATE as DEFAULT_SURROGATE
from jaxplan.tune._surrogate import (
    SurrogateConfig,
    SurrogateRollout,
    bilinear,
    smooth_costs,
    smooth_unit,
    surrogate_batch,
    surrogate_rollout,
)

__all__ = [
    "BOX",
    "COST_OPTIONS",
    "DEFAULT_TUNED",
    "FAMILIES",
    "GENERATORS",
    "GRID",
    "METHODS",
    "OBJECTIVES",
    "OBJECTIVE_VALUES",
    "PLANNERS",
    "SPLIT_OFFSETS",
    "TUNABLE",
    "check_settings",
    "compare",
    "concat_problems",
    "default_budget",
    "evaluate",
    "evolution_strategy",
    "families",
    "family_settings",
    "from_raw",
    "gradient_check",
    "grid_baseline",
    "grid_rollouts",
    "load_params",
    "main",
    "make_optimizer",
    "make_problems",
    "map_costs",
    "max_steps_arg",
    "params_doc",
    "plot_curve",
    "preset_doc",
    "problem_sets",
    "Problems",
    "random_search",
    "real_rollout",
    "resolve_max_steps",
    "run",
    "run_method",
    "save_curve",
    "save_params",
    "bilinear",
    "smooth_costs",
    "smooth_unit",
    "Space",
    "summarize",
    "surrogate_batch",
    "surrogate_rollout",
    "SurrogateConfig",
    "SurrogateRollout",
    "sweep_spec",
    "to_raw",
    "tune",
    "TuneResult",
    "TuneSettings",
]
