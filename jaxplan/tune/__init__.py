"""Gradient-based tuning of the APF and fusion gains with optax (``jaxplan tune``).

What it does. A grid sweep of five gains at four values costs ``4^5 = 1024`` rollouts per
map; here the gains (by default ``k_att``, ``k_rep``, ``rho0``, ``k_att_tra`` for the fusion,
the first three for APF alone; ``rho0_tra`` and ``step_apf`` on request, see
:data:`DEFAULT_TUNED`) are tuned by gradient descent on a *differentiable surrogate* of the
rollout's outcome, averaged over minibatches of random maps, and the best iterate is picked
by the *real* planner's success rate on held-out validation maps.

One job per module:

* :mod:`jaxplan.tune.surrogate`: the differentiable, fixed-horizon surrogate of the rollout
  (what it differentiates, relaxes and holds fixed; the loss);
* :mod:`jaxplan.tune.settings`: the settings of a run, the default grid, the map splits and
  the parametrisation of the tuned gains;
* :mod:`jaxplan.tune.problems`: train, validation and test problems (maps of the sweep
  runner's draw with their fixed search and smoothing stage);
* :mod:`jaxplan.tune.evaluation`: the real planner on a problem set, its summary and the
  comparison of gain sets;
* :mod:`jaxplan.tune.methods`: the optax loop and the grid baseline;
* :mod:`jaxplan.tune.search`: random search and an evolution strategy on the real planner;
* :mod:`jaxplan.tune.gradcheck`: the surrogate's gradient against central differences of the
  smoothed real objective;
* :mod:`jaxplan.tune.io`: ``params.json`` (gains, settings, versions), written and read;
* :mod:`jaxplan.tune.report`: the learning curve and ``summary.md``;
* :mod:`jaxplan.tune.pipeline`: a whole run with one of the methods (``--method``), writing
  its files as it goes;
* :mod:`jaxplan.tune.cli`: the ``jaxplan tune`` command.

JAX adaptation: one compiled training step (fixed minibatch size, trajectory points trimmed
to the longest of the training set), one compiled evaluation (problems in fixed-size chunks,
the last padded), one compiled preparation (same), and the grid sweep's compiled chunk.
"""

from __future__ import annotations

from jaxplan.tune.cli import main
from jaxplan.tune.evaluation import EVAL_FIELDS as EVAL_FIELDS
from jaxplan.tune.evaluation import compare, evaluate, summarize
from jaxplan.tune.io import load_params, params_doc, preset_doc, save_params
from jaxplan.tune.io import versions as versions
from jaxplan.tune.methods import TuneResult, grid_baseline, grid_rollouts, make_optimizer, tune
from jaxplan.tune.pipeline import METHODS, default_budget, run
from jaxplan.tune.problems import CHUNK as CHUNK
from jaxplan.tune.problems import (
    Problems,
    concat_problems,
    make_problems,
    problem_sets,
    resolve_max_steps,
    sweep_spec,
)
from jaxplan.tune.report import fmt_rate as fmt_rate
from jaxplan.tune.report import plot_curve, save_curve
from jaxplan.tune.search import BOX, evolution_strategy, random_search
from jaxplan.tune.settings import (
    DEFAULT_SETTINGS as DEFAULT_SETTINGS,
)
from jaxplan.tune.settings import (
    DEFAULT_TUNED,
    FAMILIES,
    GENERATORS,
    GRID,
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
from jaxplan.tune.settings import PLAN_FIELDS as PLAN_FIELDS
from jaxplan.tune.settings import RHO0_START_FRACTION as RHO0_START_FRACTION
from jaxplan.tune.settings import hybrid_config as hybrid_config
from jaxplan.tune.settings import space_of as space_of
from jaxplan.tune.surrogate import DEFAULT_SURROGATE as DEFAULT_SURROGATE
from jaxplan.tune.surrogate import (
    SurrogateConfig,
    SurrogateRollout,
    smooth_unit,
    surrogate_batch,
    surrogate_rollout,
)

__all__ = [
    "DEFAULT_TUNED",
    "FAMILIES",
    "family_settings",
    "GENERATORS",
    "PLANNERS",
    "TUNABLE",
    "Problems",
    "Space",
    "SurrogateConfig",
    "SurrogateRollout",
    "TuneResult",
    "TuneSettings",
    "GRID",
    "SPLIT_OFFSETS",
    "check_settings",
    "compare",
    "evaluate",
    "grid_baseline",
    "grid_rollouts",
    "from_raw",
    "load_params",
    "main",
    "make_optimizer",
    "make_problems",
    "params_doc",
    "plot_curve",
    "problem_sets",
    "resolve_max_steps",
    "run",
    "save_curve",
    "save_params",
    "smooth_unit",
    "summarize",
    "surrogate_batch",
    "surrogate_rollout",
    "sweep_spec",
    "to_raw",
    "tune",
    "BOX",
    "METHODS",
    "concat_problems",
    "default_budget",
    "evolution_strategy",
    "families",
    "preset_doc",
    "random_search",
]
