"""The fusion planner (paper section 2, "Algorithm combination process", eq. 25).

Pipeline of :func:`hybrid_plan`, one problem, every stage a pure function:

1. map preprocessing: :func:`jaxplan.grid.inflate` by the robot radius, then
   :func:`jaxplan.grid.close_concave` (search map only; the same mask from the native kernel,
   :func:`jaxplan.grid.closed_map`, where ``config.backend`` resolves to it);
2. weighted A* (eq. 8, 10) on the search map (:func:`jaxplan.search.search_core`);
3. redundant-node removal (:func:`jaxplan.path.prune_path`, line of sight on the search map);
4. Bezier smoothing (:func:`jaxplan.path.smooth_path`, segmented eq. 14 by default, eq. 13
   on request) checked against the search map;
5. trajectory points at arc-length ``spacing`` (:func:`jaxplan.path.resample`);
6. the APF rollout (:func:`jaxplan.apf.rollout`) on the inflated map (without the virtual
   pocket obstacles), with the two moving obstacles.

Reading of eq. (25). As printed, ``F_att_tra(q) = k_att_tra * d(q, q_g) * d(q, q_r)`` mixes
the goal and obstacle distances into a force called "the gravity of each point on the
trajectory" and gives no potential. We read it as a *sub-goal* attraction, in line with the
text ("discretize the optimal trajectory into trajectory points and create the gravitational
potential energy field U_att_tra ... so that ... along the trajectory the line is used for
obstacle avoidance and tracking") and with Table 3 (a gain ``k_att_tra`` and a radius
``rho0_tra`` for the trajectory points):

* the current trajectory point ``q_t`` attracts with ``U_att_tra = 0.5 * k_att_tra *
  d(q, q_g) * d(q, q_t)^2``: the printed product ``k_att_tra * d(q, q_g) * d(q, .)`` read as
  the magnitude of the pull toward the trajectory point, the second distance taken to that
  point (``config.apf.traj_gain="goal_scaled"``, default; its gradient adds a small
  ``0.5 * k_att_tra * d(q, q_t)^2`` pull toward the goal). ``traj_gain="constant"`` drops the
  ``d(q, q_g)`` factor (eq. 15 with gain ``k_att_tra``);
* ``q_t`` is the first trajectory point not yet passed that lies at least ``rho0_tra`` from
  the robot: once the robot comes within ``rho0_tra`` of a point, the next one takes over
  (the index never goes back; the last point is the goal);
* the final goal attracts with ``k_att`` (eq. 15) only once the sub-goal is the last point
  (``config.apf.goal_attraction="final"``, default) or at all times (``"always"``);
* static and moving obstacles repel with the improved potential (eq. 21), whose
  ``sqrt(d(q, q_g))`` factor uses the final goal (``rep_goal="goal"``, default) or the
  current sub-goal (``"subgoal"``).

Why these defaults: with the Table 3 gains the goal pull ``k_att * d(q, q_g)`` (hundreds,
far from the goal) swamps a constant sub-goal pull ``k_att_tra * d(q, q_t)`` (about 3), so
with ``goal_attraction="always"`` or ``traj_gain="constant"`` the robot ignores the
trajectory and stalls like plain APF on the paper scenario; the defaults reach the goal
there, forward and backward, with and without the moving obstacles (``tests/test_hybrid.py``).

The force is ``-grad`` of the sum of these potentials (in closed form, held against
``jax.grad`` of :mod:`jaxplan.apf` by the tests), and the robot steps
``step_apf`` along the resultant's unit vector, as in plain APF (:func:`apf_plan` is the same
rollout without trajectory points).

Cost maps (``cost=``, :mod:`jaxplan.grid`'s cost model): the lethal cells are obstacles of
every stage (grown by the robot radius); the search runs on the costs
(``HybridConfig.cost_rule``) without the concave closing; pruning and smoothing take a
shortcut or a turn curve only where its integrated cost is at most ``1 +
HybridConfig.cost_tolerance`` times that of what it replaces
(:func:`jaxplan.path.path_stage`); the rollout is the same APF, repelled by the lethal cells.

JAX adaptation: every stage has static capacities (path ``P``, dense curve
``2 + (P - 2) * samples``, trajectory ``T``) and a count, so the whole pipeline is one traced
function; ``jax.jit(jax.vmap(hybrid_plan, ...))`` batches maps, starts, goals and
:class:`HybridParams` without recompiling, and the batch's rollouts run in the APF batch
engine (:mod:`jaxplan.apf`: lane refill, online metrics, the trajectory recorded only
if ``config.apf.record`` asks). The pipeline is split in two pure functions so that sweeps
share work: :func:`prepare` (stages 1-5, which depend on ``w`` and the smoothing parameters
only) and :func:`follow` (stage 6, the rollout for given APF gains); ``vmap`` of ``follow``
over APF gains with one ``prepare`` result stores that trajectory once. A failed search (or
a trajectory overflow) starts the rollout at the goal, so that lane ends at step 0;
``status`` then reports the search failure.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Float, Int, Real, Shaped

from jaxplan import apf, grid
from jaxplan import path as jpath
from jaxplan._checks import Range, check_ranges, is_traced, ranges_valid
from jaxplan.search import SearchConfig, search_config, search_core
from jaxplan.status import Status


class HybridParams(NamedTuple):
    """Traced parameters of the fusion planner (a pytree; ``vmap`` over any leaf)."""

    w: Float[Array, ""] | float = 0.5  # (), float32: A* weight of eq. (8)
    clearance: Float[Array, ""] | float = 0.5  # (), float32: shortcut / smoothing clearance (cells)
    corner_trim: Float[Array, ""] | float = 2.0  # (), float32: turn curves start <= this from the node
    spacing: Float[Array, ""] | float = 0.5  # (), float32: trajectory point spacing (arc length)
    apf: apf.APFParams = apf.APFParams()  # APF gains, radii, step (Table 3 defaults)


#: the search options' defaults, taken from the one search config (not declared again here)
_SEARCH_DEFAULTS = SearchConfig()


class HybridConfig(NamedTuple):
    """Static configuration of the fusion planner (hashable).

    ``heuristic``, ``diagonal``, ``max_path``, ``backend`` and ``cost_rule`` are the A* options of
    :class:`~jaxplan.search.SearchConfig` (same defaults); :attr:`search` is that
    config, which :func:`prepare` passes to the search. ``backend`` is the fusion's for both
    stages (:mod:`jaxplan.backend`): the search's, and the rollouts' unless ``apf.backend``
    names another one (:attr:`rollouts` is the APF config the rollouts run with).
    """

    apf: apf.APFConfig = apf.APFConfig()  # rollout cap, window, repulsion mode, improved
    robot_radius: float = 0.0  # grid.inflate radius (cells); < 1 leaves the map unchanged
    close_concave: bool = True  # fill concave pockets of the search map
    max_pocket: int = 8  # grid.close_concave max_pocket
    heuristic: str = _SEARCH_DEFAULTS.heuristic  # SearchConfig.heuristic
    diagonal: str = _SEARCH_DEFAULTS.diagonal  # SearchConfig.diagonal
    max_path: int | None = _SEARCH_DEFAULTS.max_path  # SearchConfig.max_path: A* path capacity P
    #   (None: jaxplan.search.default_max_path, min(H * W, 4 * (H + W)))
    smoothing: str = "segmented"  # "segmented", "global" or "none"
    samples: int = 16  # points per turn curve (clearance sampling density)
    max_traj: int | None = None  # trajectory capacity T (default 2 * P + 2: spacing >= 0.5)
    clear_cap: float = 2.0  # smoothing checks clearance within this distance (path.smooth_path)
    backend: str = _SEARCH_DEFAULTS.backend  # "auto" (the native CPU kernels when installed),
    #   "native" or "jax": the search's, and the rollouts' unless apf.backend is not "auto"
    cost_rule: str = _SEARCH_DEFAULTS.cost_rule  # SearchConfig.cost_rule: a move's cost on cost maps
    cost_tolerance: float = 0.0  # cost maps: shortcuts and turn curves cost at most
    #   1 + this times what they replace (jaxplan.path.path_stage)

    @property
    def search(self) -> SearchConfig:
        """The A* options as a checked :class:`~jaxplan.search.SearchConfig`.

        >>> HybridConfig(heuristic="octile").search.heuristic
        'octile'
        """
        return search_config(
            heuristic=self.heuristic,
            diagonal=self.diagonal,
            max_path=self.max_path,
            backend=self.backend,
            cost_rule=self.cost_rule,
        )

    def traj_capacity(self, shape: tuple[int, int]) -> int:
        """``max_traj``, or ``2 * P + 2`` for the search's path capacity ``P`` on the map
        ``shape`` if unset.

        >>> HybridConfig(max_path=10).traj_capacity((20, 20))
        22
        """
        return 2 * self.search.path_capacity(shape) + 2 if self.max_traj is None else int(self.max_traj)

    @property
    def rollouts(self) -> apf.APFConfig:
        """The APF config the rollouts run with: :attr:`apf`, with this config's ``backend``
        where ``apf.backend`` is ``"auto"``.

        >>> HybridConfig(backend="jax").rollouts.backend
        'jax'
        >>> HybridConfig(backend="jax", apf=apf.APFConfig(backend="native")).rollouts.backend
        'native'
        """
        return self.apf._replace(backend=self.backend) if self.apf.backend == "auto" else self.apf


DEFAULT_CONFIG = HybridConfig()


class HybridPlan(NamedTuple):
    """The stage before the rollout: search, pruning, smoothing, trajectory points.

    It depends on the map, the start, the goal, ``w`` and the smoothing parameters only, so a
    sweep computes it once and runs every APF setting on it (:func:`follow`).
    """

    search_status: Int[Array, ""]  # (), int32: A* status (INVALID_INPUT also for bad smoothing params)
    search_cost: Float[Array, ""]  # (), float32: A* path cost, inf if none
    search_path: Int[Array, "P 2"]  # (P, 2), int32: A* grid path, -1 padded
    search_path_len: Int[Array, ""]  # (), int32: cells in search_path
    expanded: Int[Array, ""]  # (), int32: A* closed-list count
    generated: Int[Array, ""]  # (), int32: A* open-list count
    nodes: Int[Array, "P 2"]  # (P, 2), int32: key nodes after pruning, -1 padded
    n_nodes: Int[Array, ""]  # (), int32: number of key nodes
    traj_points: Float[Array, "T 2"]  # (T, 2), float32: trajectory points (tail repeats the last)
    n_traj: Int[Array, ""]  # (), int32: number of trajectory points
    traj_length: Float[Array, ""]  # (), float32: arc length of the smoothed curve
    traj_curvature: Float[Array, "T"]  # (T,), float32: Menger curvature per trajectory point
    traj_overflow: Bool[Array, ""]  # (), bool: the trajectory did not fit T points
    n_sharp: Int[Array, ""]  # (), int32: turns kept sharp (smoothing failed the clearance check)
    search_occ: Bool[Array, "H W"]  # (H, W), bool: the preprocessed search map


class HybridResult(NamedTuple):
    """Result of :func:`hybrid_plan` (add a leading batch axis under ``vmap``)."""

    status: Int[Array, ""]  # (), int32: search status if not OK, PATH_OVERFLOW if the
    #   trajectory overflowed, else the rollout status
    search_status: Int[Array, ""]  # (), int32: A* status
    search_cost: Float[Array, ""]  # (), float32: A* path cost, inf if none
    search_path: Int[Array, "P 2"]  # (P, 2), int32: A* grid path, -1 padded
    search_path_len: Int[Array, ""]  # (), int32: cells in search_path
    expanded: Int[Array, ""]  # (), int32: A* closed-list count
    generated: Int[Array, ""]  # (), int32: A* open-list count
    nodes: Int[Array, "P 2"]  # (P, 2), int32: key nodes after pruning, -1 padded
    n_nodes: Int[Array, ""]  # (), int32: number of key nodes
    traj_points: Float[Array, "T 2"]  # (T, 2), float32: trajectory points (tail repeats the last)
    n_traj: Int[Array, ""]  # (), int32: number of trajectory points
    traj_length: Float[Array, ""]  # (), float32: arc length of the smoothed curve
    traj_curvature: Float[Array, "T"]  # (T,), float32: Menger curvature per trajectory point
    n_sharp: Int[Array, ""]  # (), int32: turns kept sharp (smoothing failed the clearance check)
    search_occ: Bool[Array, "H W"]  # (H, W), bool: the preprocessed search map
    rollout: apf.Rollout  # the APF rollout along the trajectory points


def default_params(**apf_overrides: float | Array) -> HybridParams:
    """Table 3 parameters (``w = 0.5`` and the APF gains) as float32 arrays.

    Args:
        **apf_overrides: :class:`jaxplan.apf.APFParams` fields to set instead
            (``step_apf=0.1``); change the search fields with ``._replace(w=...)``.

    Returns:
        The :class:`HybridParams`, every field a float32 array.

    >>> p = default_params(step_apf=0.1)
    >>> float(p.w), round(float(p.apf.step_apf), 6)
    (0.5, 0.1)
    """
    base = HybridParams()
    return HybridParams(
        w=jnp.float32(base.w),
        clearance=jnp.float32(base.clearance),
        corner_trim=jnp.float32(base.corner_trim),
        spacing=jnp.float32(base.spacing),
        apf=apf.default_params(**apf_overrides),
    )


RANGES = {
    "w": Range(0.0, 1.0),
    "clearance": Range(0.0),
    "corner_trim": Range(0.0),
    "spacing": Range(0.0, low_open=True),
}
"""The search and smoothing fields of :class:`HybridParams` -> their ranges (finite numbers;
``clearance`` also below ``HybridConfig.clear_cap``); ``params.apf`` has
:data:`jaxplan.apf.RANGES`. :func:`check_params` (concrete values) and :func:`prepare`
(the lanes' ``INVALID_INPUT``) read this one table."""


def check_params(params: HybridParams, config: HybridConfig = DEFAULT_CONFIG) -> None:
    """Raise ``ValueError`` naming the first field of ``params`` (or ``params.apf``) out of range.

    Concrete values only; tracers are skipped (their lanes get ``Status.INVALID_INPUT``).

    Args:
        params: the parameters.
        config: the configuration (``clearance`` must stay below ``config.clear_cap``,
            ``rho0`` at most ``config.apf.rho0_max``).

    Raises:
        ValueError: naming the first field out of range.

    >>> check_params(default_params()._replace(w=1.5))
    Traceback (most recent call last):
    ...
    ValueError: HybridParams.w must be a finite number in [0, 1] (got 1.5)
    """
    check_ranges("HybridParams", RANGES, params)
    if not is_traced(params.clearance) and np.any(np.asarray(params.clearance) >= config.clear_cap):
        raise ValueError(
            f"HybridParams.clearance must stay below HybridConfig.clear_cap = {config.clear_cap:g} "
            f"(got {float(np.max(np.asarray(params.clearance)))!r}); raise clear_cap"
        )
    apf.check_params(params.apf, config.apf)


def _moving(moving_ends, moving_speed):
    return apf.no_moving(moving_ends, moving_speed)


def _obstacles(occ, cost):
    """The static obstacles: the map's, and on a cost map its lethal cells."""
    occ = jnp.asarray(occ, bool)
    return occ if cost is None else grid.cost_obstacles(occ, cost)


def trajectory_stage(
    search_occ: Bool[Array, "H W"],
    path: Int[Array, "P 2"],
    path_len: Int[ArrayLike, ""],
    params: HybridParams,
    config: HybridConfig = DEFAULT_CONFIG,
    *,
    backend: str | None = None,
    cost: Float[Array, "H W"] | None = None,
) -> jpath.PathStage:
    """The part of :func:`prepare` after the search: pruning, smoothing and trajectory points
    of one grid path (:func:`jaxplan.path.path_stage` with the config's options;
    the native kernel or the :mod:`jaxplan.path` functions, the same bits).

    Args:
        search_occ: the map the path was searched on, ``(H, W)`` bool.
        path: ``(P, 2)`` int grid path, ``-1`` padded.
        path_len: ``()`` its number of cells.
        params: the parameters (``clearance``, ``corner_trim`` and ``spacing`` are read).
        config: the static configuration.
        backend: the stage's backend, or ``None`` for ``config.backend``.
        cost: ``(H, W)`` float32 cell costs as :func:`jaxplan.grid.cost_inputs` reads them
            (shortcuts and curves held to ``config.cost_tolerance``), or ``None``.

    Returns:
        A :class:`jaxplan.path.PathStage` with
        :meth:`HybridConfig.traj_capacity` trajectory rows.
    """
    return jpath.path_stage(
        search_occ,
        path,
        path_len,
        params.clearance,
        params.corner_trim,
        params.spacing,
        capacity=config.traj_capacity(search_occ.shape),
        samples=config.samples,
        clear_cap=config.clear_cap,
        mode=config.smoothing,
        backend=config.backend if backend is None else backend,
        cost=cost,
        tolerance=config.cost_tolerance,
    )


def prepare(
    occ: Bool[Array, "H W"],
    start: Int[Array, "2"],
    goal: Int[Array, "2"],
    params: HybridParams,
    *,
    config: HybridConfig = DEFAULT_CONFIG,
    cost: Float[Array, "H W"] | None = None,
) -> HybridPlan:
    """Stages 1-5 of the pipeline (preprocessing, A*, pruning, smoothing, trajectory points).

    Reads ``params.w``, ``clearance``, ``corner_trim`` and ``spacing`` (not ``params.apf``).
    Traced inputs; use :func:`hybrid_plan` for validated concrete ones.

    Args:
        occ: the map, ``(H, W)`` bool.
        start: ``(2,)`` int ``(row, col)``.
        goal: ``(2,)`` int ``(row, col)``.
        params: the parameters (its search and smoothing fields).
        config: the static configuration.
        cost: ``(H, W)`` float32 cell costs (a cost map, :func:`hybrid_plan`), or ``None``.

    Returns:
        The :class:`HybridPlan`: search status and path ``(max_path, 2)``, key nodes,
        trajectory points ``(T, 2)`` and their count, the searched map ``(H, W)``.
    """
    occ = jnp.asarray(occ, bool)
    start = jnp.asarray(start, jnp.int32)
    goal = jnp.asarray(goal, jnp.int32)
    scfg = config.search
    cap_path = scfg.path_capacity(occ.shape)
    costs = None if cost is None else grid.cost_inputs(occ, cost)
    occ_inf = grid.inflate(occ if costs is None else costs.obstacles, config.robot_radius)
    if not config.close_concave or costs is not None:  # no closing on cost maps
        search_occ = occ_inf
    else:  # the same mask from the native kernel or the JAX closing
        search_occ = grid.closed_map(
            occ_inf, start, goal, max_pocket=config.max_pocket, backend=config.backend
        )
    c = None if costs is None else costs.cost
    res = search_core(search_occ, start, goal, w=params.w, cost=c, config=scfg._replace(max_path=cap_path))
    pr, n_sharp, tr = trajectory_stage(search_occ, res.path, res.path_len, params, config, cost=c)
    valid = ranges_valid(RANGES, params, finite=True)
    valid = valid & (jnp.asarray(params.clearance, jnp.float32) < config.clear_cap)
    if costs is not None:
        valid = valid & costs.valid
    return HybridPlan(
        search_status=jnp.where(valid, res.status, Status.INVALID_INPUT).astype(jnp.int32),
        search_cost=res.cost,
        search_path=res.path,
        search_path_len=res.path_len,
        expanded=res.expanded,
        generated=res.generated,
        nodes=pr.nodes,
        n_nodes=pr.n_nodes,
        traj_points=tr.points,
        n_traj=tr.n_points,
        traj_length=tr.length,
        traj_curvature=tr.curvature,
        traj_overflow=tr.overflow,
        n_sharp=n_sharp,
        search_occ=search_occ,
    )


def plan_status(plan: HybridPlan, rollout_status: Int[Array, ""]) -> Int[Array, ""]:
    """The fusion's status: the search status if it failed, PATH_OVERFLOW, else the rollout's.

    Args:
        plan: the stage before the rollout (:func:`prepare`).
        rollout_status: the rollout's status, ``()`` (or any shape, under ``vmap``).

    Returns:
        The status code, ``()`` int32.
    """
    return jnp.where(
        plan.search_status != Status.OK,
        plan.search_status,
        jnp.where(plan.traj_overflow, Status.PATH_OVERFLOW, rollout_status),
    ).astype(jnp.int32)


def follow(
    occ: Bool[Array, "H W"],
    start: Int[Array, "2"],
    goal: Int[Array, "2"],
    plan: HybridPlan,
    params: apf.APFParams,
    moving_ends: Float[Array, "M 2 2"] | None = None,
    moving_speed: Float[Array, "M"] | None = None,
    *,
    config: HybridConfig = DEFAULT_CONFIG,
    cost: Float[Array, "H W"] | None = None,
) -> apf.Rollout:
    """Stage 6: the APF rollout along ``plan``'s trajectory points, on the inflated map
    (on a cost map, its lethal cells are obstacles too).

    A failed search (or an overflowing trajectory) starts the rollout at the goal, so the
    lane ends at step 0; :func:`plan_status` then reports the failure. ``vmap`` over the
    APF parameters with ``plan`` unbatched runs every setting on one stored trajectory.

    Args:
        occ: the map, ``(H, W)`` bool (the real one: it is inflated here, not closed).
        start: ``(2,)`` int ``(row, col)``.
        goal: ``(2,)`` int ``(row, col)``.
        plan: :func:`prepare`'s result for this problem.
        params: the APF gains.
        moving_ends: ``(M, 2, 2)`` segment endpoints of moving obstacles, or ``None``.
        moving_speed: ``(M,)`` their speeds, or ``None``.
        config: the static configuration.
        cost: ``(H, W)`` float32 cell costs (the plan's), or ``None``.

    Returns:
        The :class:`~jaxplan.apf.Rollout`.
    """
    moving_ends, moving_speed = _moving(moving_ends, moving_speed)
    occ_inf = grid.inflate(_obstacles(occ, cost), config.robot_radius)
    ok = (plan.search_status == Status.OK) & ~plan.traj_overflow
    q0 = jnp.where(ok, jnp.asarray(start, jnp.int32), jnp.asarray(goal, jnp.int32)).astype(jnp.float32)
    return apf.rollout_one(
        occ_inf,
        plan.traj_points,
        q0,
        jnp.asarray(goal, jnp.float32),
        params,
        moving_ends,
        moving_speed,
        jnp.where(ok, plan.n_traj, 1),
        config=config.rollouts,
        use_traj=True,
    )


def check_problem(
    occ: Shaped[ArrayLike, "H W"],
    start: Int[ArrayLike, "2"],
    goal: Int[ArrayLike, "2"],
    params: HybridParams,
    moving_ends: Real[ArrayLike, "M 2 2"] | None = None,
    moving_speed: Real[ArrayLike, "M"] | None = None,
    config: HybridConfig = DEFAULT_CONFIG,
    cost: Real[ArrayLike, "H W"] | None = None,
) -> None:
    """Validate the concrete inputs of :func:`hybrid_plan` (nothing is checked for traced ones).

    Args:
        occ: the map.
        start: the start cell.
        goal: the goal cell.
        params: the parameters.
        moving_ends: the moving obstacles' segments, or ``None``.
        moving_speed: their speeds, or ``None``.
        config: the static configuration.
        cost: the cell costs, or ``None``.

    Raises:
        ValueError: an input out of range, naming the argument, or a ``robot_radius`` that
            leaves no free cell (:func:`jaxplan.grid.inflate_checked`).
    """
    apf.check_config(config.apf)
    _ = config.search  # checks the search options (ValueError naming the bad one)
    check_params(params, config)
    if cost is not None:
        check_cost_options(config)
    if grid.is_traced(occ, start, goal, cost):
        return
    occ_np = grid.as_occupancy(occ)
    if cost is not None:  # the lethal cells are obstacles (the start and goal must be free)
        occ_np = grid.with_lethal(occ_np, cost)
    grid.check_cell(occ_np, start, "start")
    grid.check_cell(occ_np, goal, "goal")
    if config.robot_radius >= 1:
        grid.inflate_checked(occ_np, config.robot_radius, "robot_radius")
    apf.check_inputs(
        occ_np, np.asarray(start), np.asarray(goal), params.apf, moving_ends, moving_speed, config.apf
    )


def check_cost_options(config: HybridConfig) -> None:
    """Raise ``ValueError`` for options the fusion does not run on cost maps: a negative or
    non-finite ``cost_tolerance``, or ``smoothing="global"`` (its curve is not checked
    against costs).

    Args:
        config: the static configuration.

    Raises:
        ValueError: naming the option.
    """
    tol = config.cost_tolerance
    if isinstance(tol, bool) or not isinstance(tol, (int, float)) or not (0.0 <= float(tol) < float("inf")):
        raise ValueError(f"HybridConfig.cost_tolerance must be a finite number >= 0, got {tol!r}")
    if config.smoothing == "global":
        raise ValueError(
            "smoothing 'global' is not checked against costs: use 'segmented' or 'none' on cost maps"
        )


def hybrid_plan(
    occ: Shaped[ArrayLike, "H W"],
    start: Int[ArrayLike, "2"] | tuple[int, int],
    goal: Int[ArrayLike, "2"] | tuple[int, int],
    params: HybridParams,
    moving_ends: Real[ArrayLike, "M 2 2"] | None = None,
    moving_speed: Real[ArrayLike, "M"] | None = None,
    *,
    config: HybridConfig = DEFAULT_CONFIG,
    cost: Real[ArrayLike, "H W"] | None = None,
) -> HybridResult:
    """A* + pruning + Bezier + trajectory points + APF rollout (the paper's fusion) on one map.

    Args:
      occ: the static obstacles, ``(H, W)`` bool (``True`` = obstacle) or 0/1 integers,
        indexed ``[row, col]``.
      start: the start cell, ``(2,)`` int ``(row, col)``.
      goal: the goal cell, ``(2,)`` int ``(row, col)``.
      params: :class:`HybridParams` (traced; e.g. :func:`default_params`).
      moving_ends: ``(M, 2, 2)`` back-and-forth segments ``(row, col)`` of the moving
        obstacles (``None``: none). To batch problems with different numbers of moving
        obstacles, park the unused ones far off the map.
      moving_speed: ``(M,)`` their speeds in cells per time unit.
      config: :class:`HybridConfig` (static).
      cost: a cost map, ``(H, W)`` float32 cell costs (:mod:`jaxplan.grid`'s cost model:
        ``+inf`` lethal, every other cost ``>= 0``; batched like ``occ`` under ``vmap``), or
        ``None`` for a binary map. The lethal cells are obstacles of every stage (grown by
        ``robot_radius``); the search runs on the costs (``config.cost_rule``) without the
        concave closing; shortcuts and turn curves cost at most ``1 + config.cost_tolerance``
        times what they replace (:func:`jaxplan.path.path_stage`); the rollout is the same
        APF, repelled by the lethal cells as by obstacles. ``search_cost`` is then the A*
        path's summed move costs; :func:`jaxplan.path.polyline_cost` gives the trajectory's
        integrated cost (:func:`jaxplan.metrics.plan_metrics` reports it).

    Returns:
      A :class:`HybridResult`: the overall ``status`` and the search's, the A* path
      ``(max_path, 2)``, the key nodes, the trajectory points ``(T, 2)`` with their count,
      the map searched (``search_occ``, ``(H, W)``) and the APF :class:`~jaxplan.apf.Rollout`.
      Concrete inputs are validated first (``ValueError`` naming the argument); inside
      ``jit`` / ``vmap`` a bad problem gets ``Status.INVALID_INPUT``.
      ``jax.jit(jax.vmap(hybrid_plan))`` batches maps, starts, goals and parameters; the
      rollouts of the batch run in the APF batch engine (:mod:`jaxplan.apf`).

    Raises:
      ValueError: concrete inputs out of range, naming the argument.

    Example:
      >>> import jax, jax.numpy as jnp
      >>> occ = jnp.zeros((12, 12), bool).at[3:9, 6].set(True)
      >>> cfg = HybridConfig(apf=apf.APFConfig(max_steps=400), close_concave=False)
      >>> plan = jax.jit(lambda o, s, g, p: hybrid_plan(o, s, g, p, config=cfg))
      >>> res = plan(occ, jnp.array([6, 3]), jnp.array([6, 9]), default_params(step_apf=0.1))
      >>> int(res.status), int(res.search_status)
      (0, 0)
    """
    check_problem(occ, start, goal, params, moving_ends, moving_speed, config, cost)
    if grid.is_traced(occ, start, goal, params, moving_ends, moving_speed, cost):
        return _hybrid(occ, start, goal, params, moving_ends, moving_speed, cost, config=config)
    # concrete inputs run one compiled program (op by op, each operation would compile its
    # own), with fixed dtypes (a Python float and a float32 array are one input type)
    f32 = lambda x: jnp.asarray(x, jnp.float32)  # noqa: E731
    return _hybrid_jit(
        jnp.asarray(occ, bool),
        jnp.asarray(start, jnp.int32),
        jnp.asarray(goal, jnp.int32),
        jax.tree.map(f32, params),
        *jax.tree.map(f32, (moving_ends, moving_speed, cost)),
        config=config,
    )


def _hybrid(occ, start, goal, params, moving_ends, moving_speed, cost=None, *, config):
    pl = prepare(occ, start, goal, params, config=config, cost=cost)
    ro = follow(occ, start, goal, pl, params.apf, moving_ends, moving_speed, config=config, cost=cost)
    return combine(pl, ro)


_hybrid_jit = jax.jit(_hybrid, static_argnames="config")


def combine(pl: HybridPlan, ro: apf.Rollout) -> HybridResult:
    """The :class:`HybridResult` of a plan (:func:`prepare`) and its rollout (:func:`follow`).

    Args:
        pl: the stage before the rollout.
        ro: the rollout along it.

    Returns:
        The fusion's result, its ``status`` from :func:`plan_status`.
    """
    return HybridResult(
        status=plan_status(pl, ro.status),
        search_status=pl.search_status,
        search_cost=pl.search_cost,
        search_path=pl.search_path,
        search_path_len=pl.search_path_len,
        expanded=pl.expanded,
        generated=pl.generated,
        nodes=pl.nodes,
        n_nodes=pl.n_nodes,
        traj_points=pl.traj_points,
        n_traj=pl.n_traj,
        traj_length=pl.traj_length,
        traj_curvature=pl.traj_curvature,
        n_sharp=pl.n_sharp,
        search_occ=pl.search_occ,
        rollout=ro,
    )


def apf_plan(
    occ: Shaped[ArrayLike, "H W"],
    start: Real[ArrayLike, "2"] | tuple[float | int, float | int],
    goal: Real[ArrayLike, "2"] | tuple[float | int, float | int],
    params: HybridParams | apf.APFParams,
    moving_ends: Real[ArrayLike, "M 2 2"] | None = None,
    moving_speed: Real[ArrayLike, "M"] | None = None,
    *,
    config: HybridConfig | apf.APFConfig = DEFAULT_CONFIG,
    cost: Real[ArrayLike, "H W"] | None = None,
) -> apf.Rollout:
    """APF alone (no search, no trajectory points) on the inflated map.

    Accepts the same ``params`` / ``config`` as :func:`hybrid_plan` (or the bare APF ones),
    so one parameter pytree drives both planners in a comparison. Validated like
    :func:`jaxplan.apf.rollout`; ``jax.jit(jax.vmap(apf_plan))`` runs the batch engine.

    Args:
      occ: the static obstacles, ``(H, W)`` bool or 0/1 integers.
      start: ``(2,)`` ``(row, col)`` start point.
      goal: ``(2,)`` ``(row, col)`` goal point.
      params: :class:`HybridParams` (its ``apf`` gains are used) or bare APF gains.
      moving_ends: ``(M, 2, 2)`` segment endpoints of the moving obstacles, or ``None``.
      moving_speed: ``(M,)`` their speeds, or ``None``.
      config: :class:`HybridConfig` (its ``apf`` part and ``robot_radius``) or an APF config.
      cost: a cost map, ``(H, W)`` float32 cell costs (:func:`hybrid_plan`), or ``None``: the
        APF reads its lethal cells as obstacles and nothing else of it (it has no path cost
        to weigh; :func:`jaxplan.path.polyline_cost` measures the run's integrated cost).

    Returns:
      The :class:`~jaxplan.apf.Rollout` of the run.

    Raises:
      ValueError: concrete inputs out of range, naming the argument.

    >>> import jax.numpy as jnp
    >>> occ = jnp.zeros((10, 10), bool)
    >>> r = apf_plan(occ, jnp.array([2, 2]), jnp.array([7, 7]), default_params(),
    ...              config=apf.APFConfig(max_steps=300))
    >>> int(r.status)
    0
    """
    p = params.apf if isinstance(params, HybridParams) else params
    if isinstance(config, HybridConfig):
        acfg, radius = config.rollouts, config.robot_radius
    else:
        acfg, radius = config, 0.0
    if grid.is_traced(occ, cost):
        occ_inf = grid.inflate(_obstacles(occ, cost), radius)
    else:  # refuses ambiguous maps (e.g. an image) and a radius leaving no free cell at the door
        occ_np = grid.as_occupancy(occ)
        if cost is not None:
            occ_np = grid.with_lethal(occ_np, cost)
        occ_inf = grid.inflate_checked(occ_np, radius, "robot_radius")
    return apf.rollout(occ_inf, start, goal, p, moving_ends, moving_speed, config=acfg)


__all__ = [
    "HybridConfig",
    "HybridParams",
    "HybridPlan",
    "HybridResult",
    "apf_plan",
    "check_cost_options",
    "check_params",
    "check_problem",
    "combine",
    "default_params",
    "follow",
    "hybrid_plan",
    "plan_status",
    "prepare",
    "trajectory_stage",
]
