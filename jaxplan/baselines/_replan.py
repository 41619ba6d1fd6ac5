"""A* with replanning: exact A* on the static map plus the moving obstacles' current cells,
again every ``k`` steps or as soon as the current path is blocked, with a path follower.

The model, for one problem:

1. the static map is inflated by ``config.robot_radius`` (:func:`jaxplan.grid.inflate`, as
   the fusion's rollouts see it; no concave closing). A first exact A*
   (:func:`jaxplan.search.search_core`, weight ``w``) on it alone decides whether the problem
   has a path: if not, the run ends at step 0 with that search's status (``NO_PATH``,
   ``PATH_OVERFLOW``, ``INVALID_INPUT``);
2. a *replan* at step ``n`` (time ``t_n = n * dt``, ``dt = step / robot_speed``) searches the
   map whose blocked cells are the static ones and every cell whose centre lies within
   ``margin + speed_m * horizon`` of moving obstacle ``m``'s square at ``t_n``
   (``horizon`` in time units: 0 inflates by the margin alone), the robot's own cell left
   free, from the robot's cell to the goal;
3. the follower walks the path's cells in order at the fusion's speed: each step moves
   ``step`` cells straight toward the next cell centre, or lands on it when it is nearer than
   ``step`` (then the next cell is the target). It tracks the grid path exactly (neither a
   pure pursuit, which cuts corners, nor the fusion's APF tracking, whose repulsion the
   replanning replaces), so a path that is free stays free of static obstacles. After a failed replan (the goal cut off by
   the inflated obstacles) the robot waits where it is;
4. each position is checked before the robot moves on, in the rollouts' order
   (:mod:`jaxplan.apf`): a collision (static cell, outside the map, inside a moving square),
   the goal within ``goal_tol``, a stall (less than ``stall_ratio * stall_window * step``
   travelled over the last ``stall_window`` steps: a robot that keeps waiting), the step cap;
   otherwise it replans when ``k`` steps have passed since the last replan, when one of the
   next ``ahead`` cells of the path (from the target cell on; at most ``config.max_ahead``)
   is marked by the moving obstacles now (rule 2), or after a failed replan (the next step), and moves.

JAX adaptation. The run is two nested ``lax.while_loop``s: the outer one replans (one A*
call per iteration), the inner one follows until the lane needs a replan or ends. Under
``vmap`` the outer loop runs one *batched* A* per iteration (the search's own batch engine:
:func:`jaxplan.search.search_core` is a ``custom_vmap`` whose single run is a batch of one),
and a lane that needs its replan early simply idles, frozen with its clock, until the batch's
inner loop ends, so every lane computes what it computes alone, bit for bit (every product
that feeds an add rounded on its own, :func:`jaxplan.grid.rounded`). The iterations are those
of the lane with the most replans. Every parameter (``k``, ``margin``, ``horizon``, the weight,
the speed) is a traced value: a sweep over them never recompiles. The metrics are accumulated
while the run goes and the positions kept only with ``record=True`` (:mod:`jaxplan.baselines`).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import lax
from jaxtyping import Array, ArrayLike, Bool, Float, Int, Real, Shaped

from jaxplan import apf, grid
from jaxplan._checks import Range, check_ranges
from jaxplan._f32 import mul, norm
from jaxplan.baselines import _world
from jaxplan.search import SearchConfig, search_core
from jaxplan.status import Status

_SEARCH = SearchConfig()


class ReplanParams(NamedTuple):
    """Traced parameters of replanning A* (a pytree; ``vmap`` over any leaf)."""

    w: Float[Array, ""] | float = 0.5  # (), float32: A* weight of eq. (8), in [0, 1]
    k: Float[Array, ""] | float = 20.0  # (), float32: steps between two replans, in [1, 1e9]
    margin: Float[Array, ""] | float = 1.0  # (), float32: cells marked around a moving square, in [0, 1e6]
    ahead: Float[Array, ""] | float = 10.0  # (), float32: path cells ahead checked for blocking, in [1, 1e9]
    horizon: Float[Array, ""] | float = (
        0.0  # (), float32: the mark grows by speed * horizon (time), in [0, 1e6]
    )
    step: Float[Array, ""] | float = (
        0.05  # (), float32: cells per step (the fusion's step_apf), in [1e-6, 1e6]
    )
    robot_speed: Float[Array, ""] | float = 1.0  # (), float32: cells per time unit (dt = step / speed)
    goal_tol: Float[Array, ""] | float = 0.1  # (), float32: reached within this of the goal
    stall_ratio: Float[Array, ""] | float = 0.1  # (), float32: the rollouts' stall rule


class ReplanConfig(NamedTuple):
    """Static configuration of replanning A* (hashable; changing it recompiles)."""

    max_steps: int = 2000  # step cap (the record has max_steps + 1 rows)
    stall_window: int = 160  # steps over which net progress is measured (the rollouts' default)
    robot_radius: float = 0.0  # grid.inflate radius (cells)
    heuristic: str = _SEARCH.heuristic  # SearchConfig.heuristic
    diagonal: str = _SEARCH.diagonal  # SearchConfig.diagonal
    max_path: int | None = _SEARCH.max_path  # A* path capacity (None: search.default_max_path)
    backend: str = _SEARCH.backend  # the searches' backend ("auto", "native", "jax")
    turn_tol: float = 1e-3  # heading changes above this (radians) count as turns
    clear_cap: float = 2.0  # the static clearance metric is capped here (the rollouts' rho0_max)
    record: bool = True  # keep the positions in the result (else the final one only)
    max_ahead: int = 32  # most path cells a step checks for blocking (ReplanParams.ahead is capped here)

    @property
    def search(self) -> SearchConfig:
        """The A* options as a checked :class:`~jaxplan.search.SearchConfig`."""
        return _world.search_of(self)


REPLAN_CONFIG = ReplanConfig()
"""``ReplanConfig()``: the defaults."""


class ReplanResult(NamedTuple):
    """Result of :func:`replan_plan` (add a leading batch axis under ``vmap``)."""

    status: Int[Array, ""]  # (), int32: the static search's status if not OK, else the run's
    search_status: Int[Array, ""]  # (), int32: the first A* (static map only)
    search_cost: Float[Array, ""]  # (), float32: its path cost, inf if none
    expanded: Int[Array, ""]  # (), int32: closed-list count of the first A*
    replans: Int[Array, ""]  # (), int32: A* runs on the map with the moving obstacles
    failed_replans: Int[Array, ""]  # (), int32: those that found no path (the robot waited)
    expanded_total: Int[Array, ""]  # (), int32: closed-list count over every search
    path: Int[Array, "P 2"]  # (P, 2), int32: the last path followed, -1 padded
    path_len: Int[Array, ""]  # (), int32: its cells (0 after a failed replan)
    rollout: apf.Rollout  # the run: positions, status, steps and metrics (subgoal: path index)


def replan_defaults(**overrides: float | Array) -> ReplanParams:
    """The defaults of :class:`ReplanParams` as float32 arrays.

    Args:
        **overrides: fields to set instead (``k=5.0``).

    Returns:
        The :class:`ReplanParams`, every field a float32 array.

    >>> float(replan_defaults(k=5.0).k)
    5.0
    """
    return _world.as_params(ReplanParams, **overrides)


REPLAN_RANGES = {
    "w": Range(0.0, 1.0),
    "k": Range(1.0, 1e9),
    "margin": Range(0.0, 1e6),
    "ahead": Range(1.0, 1e9),
    "horizon": Range(0.0, 1e6),
    "step": Range(1e-6, 1e6),
    "robot_speed": Range(1e-6, 1e6),
    "goal_tol": Range(0.0, 1e6),
    "stall_ratio": Range(0.0, 1e6),
}
"""Field of :class:`ReplanParams` -> its range, read by :func:`check_replan_params` (concrete values:
``ValueError``) and by the run (a lane out of range ends at step 0 with ``INVALID_INPUT``)."""


def check_replan_params(params: ReplanParams) -> None:
    """Raise ``ValueError`` naming the first field of ``params`` out of range (concrete only).

    Args:
        params: the parameters.

    Raises:
        ValueError: naming the field.

    >>> check_replan_params(ReplanParams(k=0.5))
    Traceback (most recent call last):
    ...
    ValueError: ReplanParams.k must be a finite number in [1, 1e9] (got 0.5)
    """
    check_ranges("ReplanParams", REPLAN_RANGES, params)


def check_replan_config(config: ReplanConfig) -> None:
    """Raise ``ValueError`` for an unusable static configuration.

    Args:
        config: the configuration.

    Raises:
        ValueError: a bad search option, ``max_steps`` not an integer >= 0,
            ``stall_window`` or ``max_ahead`` not >= 1, or ``clear_cap`` not > 0.
    """
    _world.check_config(config, {"max_steps": 0, "max_ahead": 1, "stall_window": 1})


def check_replan_problem(
    occ: Shaped[ArrayLike, "H W"],
    start: Int[ArrayLike, "2"] | tuple[int, int],
    goal: Int[ArrayLike, "2"] | tuple[int, int],
    params: ReplanParams,
    moving_ends: Real[ArrayLike, "M 2 2"] | None = None,
    moving_speed: Real[ArrayLike, "M"] | None = None,
    config: ReplanConfig = REPLAN_CONFIG,
    cost: Real[ArrayLike, "H W"] | None = None,
) -> None:
    """Validate the concrete inputs of :func:`replan_plan` (traced ones are left to the status).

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
        ValueError: naming the argument out of range.
    """
    check_replan_config(config)
    check_replan_params(params)
    _world.check_cells(occ, start, goal, moving_ends, moving_speed, config.robot_radius, cost)


class _Run(NamedTuple):
    q: Array  # (2,) float32 position
    steps: Array  # () int32
    since: Array  # () int32: steps since the last replan
    j: Array  # () int32: index of the target cell on the path
    status: Array  # () int32
    done: Array  # () bool
    stop: Array  # () bool: the inner loop hands over to a replan
    traj: Array  # (R, 2) float32 record (R = 1 without config.record)
    ring: Array  # (stall_window + 1, 2) float32: the last positions (_world.ring_of)
    track: _world.Track  # the metrics so far


def replan_rollout(
    occ: Bool[Array, "H W"],
    start: Int[Array, "2"],
    goal: Int[Array, "2"],
    params: ReplanParams,
    moving_ends: Float[Array, "M 2 2"],
    moving_speed: Float[Array, "M"],
    *,
    config: ReplanConfig = REPLAN_CONFIG,
    cost: Float[Array, "H W"] | None = None,
) -> ReplanResult:
    """The run of the module docstring on one problem; traced inputs, no validation (use
    :func:`replan_plan` for concrete ones). ``jax.vmap`` it for batches.

    Args:
        occ: the map, ``(H, W)`` bool (inflated here by ``config.robot_radius``).
        start: ``(2,)`` int ``(row, col)`` cell.
        goal: ``(2,)`` int ``(row, col)`` cell.
        params: the parameters.
        moving_ends: ``(M, 2, 2)`` float32 segment endpoints (``M`` may be 0).
        moving_speed: ``(M,)`` float32 speeds.
        config: the static configuration.
        cost: ``(H, W)`` float32 cell costs (a cost map, :func:`jaxplan.hybrid.hybrid_plan`'s
            reading: lethal cells are obstacles, the searches run on the costs with the
            ``"mean"`` rule), or ``None``.

    Returns:
        The :class:`ReplanResult`.
    """
    su = _world.setup(occ, start, goal, params, moving_ends, moving_speed, REPLAN_RANGES, config, cost)
    occ, start, goal, me, ms, par, scfg, valid = su[:8]
    first = su.first
    status0 = su.status
    go = status0 == Status.OK
    dt = par.step / par.robot_speed
    goal_f = goal.astype(jnp.float32)
    cap, win = int(config.max_steps), int(config.stall_window)
    rows = cap + 1 if config.record else 1
    track = dict(turn_tol=config.turn_tol, clear_cap=config.clear_cap)
    wall = _world.wall_of(occ, config.clear_cap)
    q0 = start.astype(jnp.float32)
    traj0 = jnp.broadcast_to(q0, (rows, 2))

    n_check = int(config.max_ahead)

    def follow(path, n_path, run: _Run) -> _Run:
        """Steps until the lane ends or needs a replan."""
        padded = jnp.concatenate([path, jnp.full((n_check, 2), -1, path.dtype)])

        def body(r: _Run) -> _Run:
            t = _world.clock(r.steps, dt)
            hit = _world.hits(occ, r.q, t, me, ms)
            e = r.q - goal_f
            reached = norm(e[0], e[1]) <= par.goal_tol
            stall = _world.stalled(r.ring, r.q, r.steps, win, par.stall_ratio, par.step)
            end = hit | reached | stall | (r.steps >= cap)
            window = lax.dynamic_slice(padded, (r.j, 0), (n_check, 2))  # cells j, j + 1, ...
            rank = jnp.arange(n_check)
            ahead = (rank.astype(jnp.float32) < par.ahead) & (r.j + rank < n_path)
            marked = _world.cells_marked(window, me, ms, t, par.margin, par.horizon)
            blocked = jnp.any(marked & ahead)
            again = (r.since >= 1) & ((r.since.astype(jnp.float32) >= par.k) | blocked | (n_path == 0))
            move = ~end & ~again
            target = path[jnp.clip(r.j, 0, path.shape[0] - 1)].astype(jnp.float32)
            v = target - r.q
            d = norm(v[0], v[1])
            land = d <= par.step
            safe = jnp.where(land, 1.0, d)
            step_to = r.q + mul(par.step, v / safe)
            q1 = jnp.where(n_path == 0, r.q, jnp.where(land, target, step_to))
            j1 = jnp.where(land & (n_path > 0), jnp.minimum(r.j + 1, n_path - 1), r.j)
            steps1 = r.steps + 1
            q = jnp.where(move, q1, r.q)
            traj = _world.recorded(r.traj, steps1, q)
            return _Run(
                q=q,
                steps=jnp.where(move, steps1, r.steps),
                since=jnp.where(move, r.since + 1, r.since),
                j=jnp.where(move, j1, r.j),
                status=jnp.where(end, _world.end_status(hit, reached, stall), r.status),
                done=r.done | end,
                stop=again & ~end,
                traj=traj,
                ring=_world.ring_moved(r.ring, steps1, q1, move),
                track=_world.track_move(r.track, wall, r.q, q1, move, r.steps, dt, me, ms, **track),
            )

        return lax.while_loop(lambda r: ~r.done & ~r.stop, body, run._replace(stop=jnp.bool_(False)))

    def outer(c):
        run, path, n_path, replans, failed, expanded = c
        t = _world.clock(run.steps, dt)
        # from the cell the robot is heading to (it goes on along its edge), or its own cell
        h, w = occ.shape
        next_cell = path[jnp.clip(run.j, 0, path.shape[0] - 1)]
        moving_mark = _world.moving_mask(occ.shape, me, ms, t, par.margin, par.horizon)
        use_ahead = (n_path > 0) & ~moving_mark[
            jnp.clip(next_cell[0], 0, h - 1), jnp.clip(next_cell[1], 0, w - 1)
        ]
        cell = jnp.where(use_ahead, next_cell, grid.cell_of(run.q))
        # a lane that has ended (it runs this body only inside a batch) searches from its goal:
        # an empty search, which the native kernel skips
        cell = jnp.where(run.done, goal, cell)
        dyn = occ | moving_mark
        dyn = dyn.at[jnp.clip(cell[0], 0, h - 1), jnp.clip(cell[1], 0, w - 1)].set(False)
        res = search_core(dyn, cell, goal, w=par.w, cost=su.cost, config=scfg)
        ok = res.status == Status.OK
        n_new = jnp.where(ok, res.path_len, 0)
        at_first = jnp.all(res.path[0].astype(jnp.float32) == run.q)  # (the first replan)
        j0 = jnp.where(at_first & (n_new > 1), 1, 0)
        run = run._replace(since=jnp.int32(0), j=j0.astype(jnp.int32))
        run = follow(res.path, n_new, run)
        return (
            run,
            res.path,
            n_new,
            replans + 1,
            failed + (~ok).astype(jnp.int32),
            expanded + res.expanded,
        )

    run0 = _Run(
        q=q0,
        steps=jnp.int32(0),
        since=jnp.int32(0),
        j=jnp.int32(0),
        status=jnp.where(go, Status.OUT_OF_STEPS, status0).astype(jnp.int32),
        done=~go,
        stop=jnp.bool_(False),
        traj=traj0,
        ring=_world.ring_of(q0, win),
        track=_world.track_start(wall, q0, dt, me, ms, clear_cap=config.clear_cap),
    )
    z = jnp.int32(0)
    init = (run0, jnp.full_like(first.path, -1), z, z, z, first.expanded)
    run, path, n_path, replans, failed, expanded = lax.while_loop(lambda c: ~c[0].done, outer, init)
    ro = _world.tracked(run.track, run.traj, run.q, run.steps, run.status, run.j, record=config.record)
    return ReplanResult(
        status=run.status,
        search_status=status0,
        search_cost=first.cost,
        expanded=first.expanded,
        replans=replans,
        failed_replans=failed,
        expanded_total=expanded,
        path=path,
        path_len=n_path,
        rollout=ro,
    )


def replan_plan(
    occ: Shaped[ArrayLike, "H W"],
    start: Int[ArrayLike, "2"] | tuple[int, int],
    goal: Int[ArrayLike, "2"] | tuple[int, int],
    params: ReplanParams | None = None,
    moving_ends: Real[ArrayLike, "M 2 2"] | None = None,
    moving_speed: Real[ArrayLike, "M"] | None = None,
    *,
    config: ReplanConfig = REPLAN_CONFIG,
    cost: Real[ArrayLike, "H W"] | None = None,
) -> ReplanResult:
    """A* with replanning on one map (the model of :mod:`jaxplan.baselines`).

    Args:
        occ: the static obstacles, ``(H, W)`` bool (``True`` = obstacle) or 0/1 integers.
        start: the start cell, ``(2,)`` int ``(row, col)``.
        goal: the goal cell, ``(2,)`` int ``(row, col)``.
        params: :class:`ReplanParams` (traced), ``None`` for :func:`replan_defaults`.
        moving_ends: ``(M, 2, 2)`` segment endpoints of the moving obstacles, or ``None``.
        moving_speed: ``(M,)`` their speeds in cells per time unit.
        config: :class:`ReplanConfig` (static).
        cost: a cost map, ``(H, W)`` float32 cell costs (``+inf`` lethal; the searches run
            on the costs with the ``"mean"`` rule, lethal cells are obstacles), or ``None``.

    Returns:
        A :class:`ReplanResult`. Concrete inputs are validated first; inside ``jit`` /
        ``vmap`` a bad lane gets ``Status.INVALID_INPUT``.

    Raises:
        ValueError: concrete inputs out of range, naming the argument.

    Example:
        >>> import jax.numpy as jnp
        >>> occ = jnp.zeros((10, 10), bool).at[2:8, 5].set(True)
        >>> r = replan_plan(occ, (5, 2), (5, 8), config=ReplanConfig(max_steps=600))
        >>> int(r.status), int(r.replans)
        (0, 10)
    """
    params = replan_defaults() if params is None else params
    check_replan_problem(occ, start, goal, params, moving_ends, moving_speed, config, cost)
    return _world.door(
        replan_rollout, _replan_jit, occ, start, goal, params, moving_ends, moving_speed, config, cost
    )


_replan_jit = jax.jit(replan_rollout, static_argnames="config")

__all__ = [
    "REPLAN_CONFIG",
    "REPLAN_RANGES",
    "ReplanConfig",
    "ReplanParams",
    "ReplanResult",
    "check_replan_config",
    "check_replan_params",
    "check_replan_problem",
    "replan_defaults",
    "replan_plan",
    "replan_rollout",
]
