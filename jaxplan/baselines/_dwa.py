"""The dynamic window approach (Fox, Burgard and Thrun 1997) following the A* path.

The robot is a unicycle: a point ``(row, col)`` with heading ``theta`` (its direction is
``(cos theta, sin theta)`` in ``(row, col)``), forward speed ``v`` in ``[0, v_max]`` cells per
time unit and turn rate ``omega`` in ``[-omega_max, omega_max]`` radians per time unit, whose
changes per control period ``dt`` are limited by the accelerations ``acc_v`` and ``acc_omega``.
Its size enters only through ``config.robot_radius``, which inflates the map (as for the
fusion). It starts at rest (``v = omega = 0``) facing its first sub-goal. One step of the model is
Euler's: ``theta += omega * dt``, then the position moves ``v * dt`` along the new heading.

Every control period (one step of the run, time ``t_n = n * dt``):

1. the reference: an exact A* path on the static map inflated by ``config.robot_radius``
   (:func:`jaxplan.search.search_core`, weight ``w``, searched once); the sub-goal is the
   first path cell not yet passed that lies at least ``lookahead`` from the robot (the goal
   cell last; the index never goes back), the fusion's sub-goal rule;
2. the dynamic window: ``config.n_v`` speeds evenly from ``max(0, v - acc_v dt)`` to
   ``min(v_max, v + acc_v dt)`` and ``config.n_omega`` turn rates likewise around
   ``omega``; each pair is simulated for ``config.sim_steps`` periods of ``dt`` (the
   horizon), the moving obstacles moved on at their current velocity (a constant-velocity
   prediction from their last two positions, ``dt`` apart; zero at ``t = 0``);
3. each sample's clearance is the least distance over its simulated positions to a static
   obstacle square (capped at ``config.clear_cap``, the cells outside the map counting as
   obstacles) and to the predicted moving squares; a sample is admissible when that
   clearance exceeds ``safety`` and ``v <= sqrt(2 * clearance * acc_v)`` (it can brake in
   time);
4. the score of an admissible sample is ``heading * H + clearance * C + velocity * V`` (the three gains):
   ``H = 1 - angle / pi`` for the angle between its final heading and the direction from its
   final position to the sub-goal, ``C = min(clearance, clear_cap) / clear_cap``,
   ``V = v / v_max``; the best one is applied for one period (the first of equal scores, in
   the order speeds then turn rates). If none is admissible the robot brakes
   (``v`` down by ``acc_v dt``, ``omega = 0``);
5. the checks before the robot moves on are the rollouts' (:mod:`jaxplan.apf`): collision
   (static cell, outside the map, inside a moving square), the goal within ``goal_tol``, a
   stall (less than ``stall_ratio * stall_window * v_max * dt`` travelled over the last
   ``stall_window`` periods), the step cap.

JAX adaptation. A run is one ``lax.while_loop`` over control periods, the samples a static
``(n_v * n_omega,)`` axis simulated together. A sample's headings depend on its turn rate
only, so a period takes the sine and cosine of ``sim_steps * n_omega`` headings (one short
``lax.scan``) and moves the ``n_v * n_omega`` positions ``sim_steps`` times (a second one).
Its ``n_v * n_omega * sim_steps`` clearance look-ups read a table made once per run
(:func:`jaxplan.path.capped_table`): for each cell and half-cell split of a point's column,
the nearest obstacle column of each row of the ``(2m + 1)^2`` window (``m = ceil(clear_cap)``),
so a look-up is one gather and ``2m + 1`` square distances instead of ``(2m + 1)^2``, the same
value bit for bit as :func:`jaxplan.path.point_clearance`. Under ``vmap`` a batch runs until
its longest run ends (finished lanes masked). Every product
that feeds an add is rounded on its own (:func:`jaxplan.grid.rounded`), so a problem alone
gives its row of a batch bit for bit; every gain and limit is a traced value (a sweep never
recompiles). The run is measured while it goes, its positions kept only with ``record=True``,
like the replanning baseline's (:mod:`jaxplan.baselines`).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import lax
from jaxtyping import Array, ArrayLike, Bool, Float, Int, Real, Shaped

from jaxplan import apf, grid
from jaxplan import path as jpath
from jaxplan._checks import Range, check_ranges
from jaxplan._f32 import mul, norm, turn_atan2
from jaxplan.baselines import _world
from jaxplan.search import SearchConfig
from jaxplan.status import Status

_SEARCH = SearchConfig()


class DWAParams(NamedTuple):
    """Traced parameters of the dynamic window follower (a pytree; ``vmap`` over any leaf)."""

    w: Float[Array, ""] | float = 0.5  # (), float32: A* weight of the reference path, in [0, 1]
    v_max: Float[Array, ""] | float = 1.0  # (), float32: top speed, cells per time unit (the fusion's)
    omega_max: Float[Array, ""] | float = 3.0  # (), float32: top turn rate, rad per time unit
    acc_v: Float[Array, ""] | float = 3.0  # (), float32: speed change per time unit
    acc_omega: Float[Array, ""] | float = 8.0  # (), float32: turn rate change per time unit
    dt: Float[Array, ""] | float = 0.1  # (), float32: control period (time units)
    heading: Float[Array, ""] | float = 1.0  # (), float32: gain of the heading score
    clearance: Float[Array, ""] | float = 0.2  # (), float32: gain of the clearance score
    velocity: Float[Array, ""] | float = 0.3  # (), float32: gain of the speed score
    safety: Float[Array, ""] | float = 0.1  # (), float32: least admissible predicted clearance
    lookahead: Float[Array, ""] | float = 1.0  # (), float32: sub-goal distance (cells)
    goal_tol: Float[Array, ""] | float = 0.25  # (), float32: reached within this of the goal
    stall_ratio: Float[Array, ""] | float = 0.1  # (), float32: the rollouts' stall rule


class DWAConfig(NamedTuple):
    """Static configuration of the dynamic window follower (hashable)."""

    max_steps: int = 1000  # control periods (the record has max_steps + 1 rows)
    n_v: int = 5  # speed samples of the window
    n_omega: int = 9  # turn rate samples of the window
    sim_steps: int = 10  # periods each sample is simulated (the horizon is sim_steps * dt)
    stall_window: int = 80  # periods over which net progress is measured
    robot_radius: float = 0.0  # grid.inflate radius (cells)
    heuristic: str = _SEARCH.heuristic  # SearchConfig.heuristic
    diagonal: str = _SEARCH.diagonal  # SearchConfig.diagonal
    max_path: int | None = _SEARCH.max_path  # A* path capacity (None: search.default_max_path)
    backend: str = _SEARCH.backend  # the search's backend
    turn_tol: float = 1e-3  # heading changes above this (radians) count as turns
    clear_cap: float = 2.0  # clearance cap of the scores and of the metric
    record: bool = True  # keep the positions in the result (else the final one only)

    @property
    def search(self) -> SearchConfig:
        """The A* options as a checked :class:`~jaxplan.search.SearchConfig`."""
        return _world.search_of(self)


DWA_CONFIG = DWAConfig()
"""``DWAConfig()``: the defaults."""


class DWAResult(NamedTuple):
    """Result of :func:`dwa_plan` (add a leading batch axis under ``vmap``)."""

    status: Int[Array, ""]  # (), int32: the search's status if not OK, else the run's
    search_status: Int[Array, ""]  # (), int32: the reference A*
    search_cost: Float[Array, ""]  # (), float32: its path cost, inf if none
    expanded: Int[Array, ""]  # (), int32: its closed-list count
    path: Int[Array, "P 2"]  # (P, 2), int32: the reference path, -1 padded
    path_len: Int[Array, ""]  # (), int32: its cells
    braked: Int[Array, ""]  # (), int32: periods without an admissible sample
    heading: Float[Array, ""]  # (), float32: final heading (radians)
    rollout: apf.Rollout  # the run (subgoal: the final sub-goal's path index)


def dwa_defaults(**overrides: float | Array) -> DWAParams:
    """The defaults of :class:`DWAParams` as float32 arrays.

    Args:
        **overrides: fields to set instead (``heading=2.0``).

    Returns:
        The :class:`DWAParams`, every field a float32 array.

    >>> float(dwa_defaults(dt=0.25).dt)
    0.25
    """
    return _world.as_params(DWAParams, **overrides)


DWA_RANGES = {
    "w": Range(0.0, 1.0),
    "v_max": Range(1e-6, 1e6),
    "omega_max": Range(0.0, 1e6),
    "acc_v": Range(1e-6, 1e6),
    "acc_omega": Range(0.0, 1e6),
    "dt": Range(1e-6, 1e6),
    "heading": Range(0.0, 1e6),
    "clearance": Range(0.0, 1e6),
    "velocity": Range(0.0, 1e6),
    "safety": Range(0.0, 1e6),
    "lookahead": Range(0.0, 1e6),
    "goal_tol": Range(0.0, 1e6),
    "stall_ratio": Range(0.0, 1e6),
}
"""Field of :class:`DWAParams` -> its range (:func:`check_dwa_params`; traced lanes out of range
end at step 0 with ``INVALID_INPUT``)."""


def check_dwa_params(params: DWAParams) -> None:
    """Raise ``ValueError`` naming the first field of ``params`` out of range (concrete only).

    Args:
        params: the parameters.

    Raises:
        ValueError: naming the field.

    >>> check_dwa_params(DWAParams(dt=0.0))
    Traceback (most recent call last):
    ...
    ValueError: DWAParams.dt must be a finite number in [1e-6, 1e6] (got 0.0)
    """
    check_ranges("DWAParams", DWA_RANGES, params)


def check_dwa_config(config: DWAConfig) -> None:
    """Raise ``ValueError`` for an unusable static configuration.

    Args:
        config: the configuration.

    Raises:
        ValueError: a bad search option, a count below its least value (``max_steps`` 0,
            the others 1) or ``clear_cap`` not > 0.
    """
    _world.check_config(config, {"max_steps": 0, "n_v": 1, "n_omega": 1, "sim_steps": 1, "stall_window": 1})


def check_dwa_problem(
    occ: Shaped[ArrayLike, "H W"],
    start: Int[ArrayLike, "2"] | tuple[int, int],
    goal: Int[ArrayLike, "2"] | tuple[int, int],
    params: DWAParams,
    moving_ends: Real[ArrayLike, "M 2 2"] | None = None,
    moving_speed: Real[ArrayLike, "M"] | None = None,
    config: DWAConfig = DWA_CONFIG,
    cost: Real[ArrayLike, "H W"] | None = None,
) -> None:
    """Validate the concrete inputs of :func:`dwa_plan` (traced ones are left to the status).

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
    check_dwa_config(config)
    check_dwa_params(params)
    _world.check_cells(occ, start, goal, moving_ends, moving_speed, config.robot_radius, cost)


def _unit(theta):
    return jnp.cos(theta), jnp.sin(theta)


def _advance(path, n_path, j, q, lookahead):
    """The sub-goal rule: from index ``j``, past every cell nearer than ``lookahead``."""
    last = jnp.maximum(n_path - 1, 0)

    def near(i):
        p = path[i].astype(jnp.float32) - q
        return (i < last) & (norm(p[0], p[1]) < lookahead)

    return lax.while_loop(near, lambda i: i + 1, j)


class _State(NamedTuple):
    q: Array  # (2,)
    theta: Array  # ()
    v: Array  # ()
    omega: Array  # ()
    j: Array  # () sub-goal index
    steps: Array  # ()
    braked: Array  # ()
    status: Array  # ()
    done: Array  # ()
    traj: Array  # (R, 2)
    ring: Array  # (stall_window + 1, 2): the last positions (_world.ring_of)
    track: _world.Track  # the metrics so far


def dwa_rollout(
    occ: Bool[Array, "H W"],
    start: Int[Array, "2"],
    goal: Int[Array, "2"],
    params: DWAParams,
    moving_ends: Float[Array, "M 2 2"],
    moving_speed: Float[Array, "M"],
    *,
    config: DWAConfig = DWA_CONFIG,
    cost: Float[Array, "H W"] | None = None,
) -> DWAResult:
    """The run of the module docstring on one problem; traced inputs, no validation (use
    :func:`dwa_plan` for concrete ones). ``jax.vmap`` it for batches.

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
        The :class:`DWAResult`.
    """
    su = _world.setup(occ, start, goal, params, moving_ends, moving_speed, DWA_RANGES, config, cost)
    occ, start, goal, me, ms, par, scfg, valid = su[:8]
    res = su.first
    status0 = su.status
    go = status0 == Status.OK
    path, n_path = res.path, jnp.where(go, res.path_len, 1)
    goal_f = goal.astype(jnp.float32)
    cap, win, cap_c = int(config.max_steps), int(config.stall_window), float(config.clear_cap)
    wall = _world.wall_of(occ, cap_c)
    table = jpath.capped_table(wall.walled, cap_c)
    track = dict(turn_tol=config.turn_tol, clear_cap=cap_c)
    q0 = start.astype(jnp.float32)
    j0 = _advance(path, n_path, jnp.int32(0), q0, par.lookahead)
    s0 = path[j0].astype(jnp.float32) - q0
    theta0 = jnp.where(norm(s0[0], s0[1]) > 0, jnp.arctan2(s0[1], s0[0]), 0.0)
    n_v, n_w, n_sim = int(config.n_v), int(config.n_omega), int(config.sim_steps)
    frac_v = jnp.linspace(0.0, 1.0, n_v) if n_v > 1 else jnp.zeros((1,))
    frac_w = jnp.linspace(0.0, 1.0, n_w) if n_w > 1 else jnp.full((1,), 0.5)

    def window(s: _State):
        """The ``(n_v,)`` speeds and ``(n_omega,)`` turn rates of the window."""
        dv, dw = mul(par.acc_v, par.dt), mul(par.acc_omega, par.dt)
        v_lo, v_hi = jnp.maximum(s.v - dv, 0.0), jnp.minimum(s.v + dv, par.v_max)
        v_hi = jnp.maximum(v_hi, v_lo)
        w_lo = jnp.maximum(s.omega - dw, -par.omega_max)
        w_hi = jnp.maximum(jnp.minimum(s.omega + dw, par.omega_max), w_lo)
        return v_lo + mul(frac_v, v_hi - v_lo), w_lo + mul(frac_w, w_hi - w_lo)

    def unicycle(q_r, q_c, theta, v, omega):
        theta = theta + mul(omega, par.dt)
        c, s = _unit(theta)
        step = mul(v, par.dt)
        return q_r + mul(step, c), q_c + mul(step, s), theta

    def clearance_of(p_r, p_c, entry, mov_pos):
        """Least distance of the points to static squares (capped) and moving ones."""
        pts = jnp.stack([p_r, p_c], -1)
        d = jpath.table_clearance(table, pts + jnp.float32(wall.pad), cap_c, entry)
        if me.shape[0]:
            dm = grid.square_distance(pts[..., None, :], mov_pos[:, None])
            d = jnp.minimum(d, jnp.min(dm, axis=-1))
        return d

    def choose(s: _State, t, sub):
        v_s, w_s = window(s)
        if me.shape[0]:
            now = apf.moving_positions(me, ms, t)
            before = apf.moving_positions(me, ms, jnp.maximum(t - par.dt, 0.0))
            vel = jnp.where(t > 0, 1.0, 0.0) * (now - before) / par.dt

        # a sample's headings depend on its turn rate only: the sine and cosine of the
        # (sim_steps, n_omega) headings once, then the (n_v, n_omega) positions period by
        # period; two loops, so that XLA computes neither again in each fusion that reads it
        def turned(th, _):
            th = th + mul(w_s, par.dt)
            return th, _unit(th)

        cos, sin = lax.scan(turned, jnp.broadcast_to(s.theta, w_s.shape), length=n_sim)[1]
        step = mul(v_s, par.dt)[:, None]

        def moved(p, unit):  # the positions and the clearance table entries they read
            p = (p[0] + mul(step, unit[0]), p[1] + mul(step, unit[1]))
            return p, (*p, jpath.table_entry(table, jnp.stack(p, -1) + jnp.float32(wall.pad)))

        p0 = (jnp.broadcast_to(s.q[0], (n_v, n_w)), jnp.broadcast_to(s.q[1], (n_v, n_w)))
        rows, cols, entry = (x.reshape(n_sim, n_v * n_w, -1) for x in lax.scan(moved, p0, (cos, sin))[1])
        rows, cols = rows[..., 0], cols[..., 0]  # (sim_steps, S)
        p_r, p_c = rows[-1], cols[-1]  # (S,): speeds major, turn rates minor
        vs, ws = jnp.repeat(v_s, n_w), jnp.tile(w_s, n_v)
        ahead = jnp.arange(1, n_sim + 1, dtype=jnp.float32)[:, None, None] * par.dt
        pos = now + mul(ahead, vel) if me.shape[0] else None  # (sim_steps, M, 2)
        low = jnp.min(clearance_of(rows, cols, entry, pos), axis=0)
        h_r, h_c = jnp.tile(cos[-1], n_v), jnp.tile(sin[-1], n_v)
        g_r, g_c = sub[0] - p_r, sub[1] - p_c
        ang = turn_atan2(jnp.abs(mul(h_r, g_c) - mul(h_c, g_r)), mul(h_r, g_r) + mul(h_c, g_c))
        head = 1.0 - ang / jnp.float32(math.pi)
        clear = jnp.minimum(low, cap_c) / jnp.float32(cap_c)
        speed = vs / par.v_max
        score = mul(par.heading, head) + mul(par.clearance, clear) + mul(par.velocity, speed)
        ok = (low > par.safety) & (mul(vs, vs) <= mul(2.0 * jnp.minimum(low, cap_c), par.acc_v))
        best = jnp.argmax(jnp.where(ok, score, -jnp.inf))
        any_ok = jnp.any(ok)
        v = jnp.where(any_ok, vs[best], jnp.maximum(s.v - mul(par.acc_v, par.dt), 0.0))
        omega = jnp.where(any_ok, ws[best], 0.0)
        return v, omega, ~any_ok

    def body(s: _State) -> _State:
        t = _world.clock(s.steps, par.dt)
        hit = _world.hits(occ, s.q, t, me, ms)
        e = s.q - goal_f
        reached = norm(e[0], e[1]) <= par.goal_tol
        stall = _world.stalled(s.ring, s.q, s.steps, win, par.stall_ratio, mul(par.v_max, par.dt))
        end = hit | reached | stall | (s.steps >= cap)
        j = _advance(path, n_path, s.j, s.q, par.lookahead)
        sub = path[j].astype(jnp.float32)
        v, omega, braked = choose(s, t, sub)
        q_r, q_c, theta = unicycle(s.q[0], s.q[1], s.theta, v, omega)
        q1 = jnp.stack([q_r, q_c])
        move = ~end
        steps1 = s.steps + 1
        q = jnp.where(move, q1, s.q)
        return _State(
            q=q,
            theta=jnp.where(move, theta, s.theta),
            v=jnp.where(move, v, s.v),
            omega=jnp.where(move, omega, s.omega),
            j=j,
            steps=jnp.where(move, steps1, s.steps),
            braked=s.braked + (move & braked).astype(jnp.int32),
            status=jnp.where(end, _world.end_status(hit, reached, stall), s.status),
            done=end,
            traj=_world.recorded(s.traj, steps1, q),
            ring=_world.ring_moved(s.ring, steps1, q1, move),
            track=_world.track_move(s.track, wall, s.q, q1, move, s.steps, par.dt, me, ms, **track),
        )

    z = jnp.int32(0)
    s0 = _State(
        q=q0, theta=jnp.asarray(theta0, jnp.float32), v=jnp.float32(0), omega=jnp.float32(0), j=j0,
        steps=z, braked=z, status=jnp.where(go, Status.OUT_OF_STEPS, status0).astype(jnp.int32),
        done=~go, traj=jnp.broadcast_to(q0, (cap + 1 if config.record else 1, 2)), ring=_world.ring_of(q0, win),
        track=_world.track_start(wall, q0, par.dt, me, ms, clear_cap=cap_c),
    )  # fmt: skip
    s = lax.while_loop(lambda s: ~s.done, body, s0)
    ro = _world.tracked(s.track, s.traj, s.q, s.steps, s.status, s.j, record=config.record)
    return DWAResult(
        status=s.status,
        search_status=status0,
        search_cost=res.cost,
        expanded=res.expanded,
        path=path,
        path_len=jnp.where(go, res.path_len, 0),
        braked=s.braked,
        heading=s.theta,
        rollout=ro,
    )


def dwa_plan(
    occ: Shaped[ArrayLike, "H W"],
    start: Int[ArrayLike, "2"] | tuple[int, int],
    goal: Int[ArrayLike, "2"] | tuple[int, int],
    params: DWAParams | None = None,
    moving_ends: Real[ArrayLike, "M 2 2"] | None = None,
    moving_speed: Real[ArrayLike, "M"] | None = None,
    *,
    config: DWAConfig = DWA_CONFIG,
    cost: Real[ArrayLike, "H W"] | None = None,
) -> DWAResult:
    """The dynamic window follower on one map (the model of this module).

    Args:
        occ: the static obstacles, ``(H, W)`` bool (``True`` = obstacle) or 0/1 integers.
        start: the start cell, ``(2,)`` int ``(row, col)``.
        goal: the goal cell, ``(2,)`` int ``(row, col)``.
        params: :class:`DWAParams` (traced), ``None`` for :func:`dwa_defaults`.
        moving_ends: ``(M, 2, 2)`` segment endpoints of the moving obstacles, or ``None``.
        moving_speed: ``(M,)`` their speeds in cells per time unit.
        config: :class:`DWAConfig` (static).
        cost: a cost map, ``(H, W)`` float32 cell costs (``+inf`` lethal; the searches run
            on the costs with the ``"mean"`` rule, lethal cells are obstacles), or ``None``.

    Returns:
        A :class:`DWAResult`. Concrete inputs are validated first; inside ``jit`` / ``vmap``
        a bad lane gets ``Status.INVALID_INPUT``.

    Raises:
        ValueError: concrete inputs out of range, naming the argument.

    Example:
        >>> import jax.numpy as jnp
        >>> occ = jnp.zeros((10, 10), bool).at[2:8, 5].set(True)
        >>> r = dwa_plan(occ, (5, 2), (5, 8), config=DWAConfig(max_steps=300))
        >>> int(r.status)
        0
    """
    params = dwa_defaults() if params is None else params
    check_dwa_problem(occ, start, goal, params, moving_ends, moving_speed, config, cost)
    return _world.door(
        dwa_rollout, _dwa_jit, occ, start, goal, params, moving_ends, moving_speed, config, cost
    )


_dwa_jit = jax.jit(dwa_rollout, static_argnames="config")

__all__ = [
    "DWA_CONFIG",
    "DWA_RANGES",
    "DWAConfig",
    "DWAParams",
    "DWAResult",
    "check_dwa_config",
    "check_dwa_params",
    "check_dwa_problem",
    "dwa_defaults",
    "dwa_plan",
    "dwa_rollout",
]
