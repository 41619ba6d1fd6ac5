"""Artificial potential fields (paper eq. 15-24), moving obstacles and the rollout.

What it implements. The potentials are written once, as functions of the robot position
``q`` (``(row, col)`` float):

* attractive, eq. (15): ``U_att = 0.5 * k_att * d(q, q_g)^2``;
* classic repulsive, eq. (17): ``U_rep = 0.5 * k_rep * (1/d - 1/rho0)^2`` for ``d <= rho0``;
* improved repulsive, eq. (21): ``U*_rep = U_rep * sqrt(d(q, q_g))``.

Forces are ``-jax.grad`` of the total potential, never hand-written; the tests compare them
with the closed forms (16), (18), (23), (24). ``d(q, q_r)`` is the distance from ``q`` to the
closed unit *square* of an obstacle cell (not its centre) and ``d(q, q_g)`` the distance to
the goal; both are computed as ``sqrt(max(|v|^2, eps^2))``, i.e. clamped at ``eps``, so the
potentials and their gradients are finite everywhere: at the goal, on an obstacle boundary
and inside an obstacle (where the clamped distance has zero gradient, hence no force).

Repulsion (static ``config.repulsion``): ``"sum"`` (default) adds the potential of every
obstacle cell of a static ``(2k+1) x (2k+1)`` window around the robot's cell,
``k = ceil(config.rho0_max) + 1``, with ``rho0`` itself a traced parameter (cells beyond
``rho0`` contribute exactly 0, and every cell within ``rho0 <= rho0_max`` lies in the window);
``"nearest"`` uses only the nearest obstacle square of the window (the classic
distance-field APF). Moving obstacles are one-cell squares going back and forth along a
segment at constant speed (a triangle wave, :func:`moving_positions`); each one repels with
the same potential (in both modes). Why ``"sum"`` is the default: it is the literal reading
of the paper's sum over obstacles, it is smooth where the nearest cell changes (the nearest
mode's force jumps there), and it is what makes the Table 3 parameters work on the paper
scenario (see the report in :mod:`jaxplan.hybrid`).

Rollout. The robot moves a fixed step ``step_apf`` along the unit vector of the resultant
force; the clock advances ``dt = step_apf / robot_speed`` per step (robot speed 1 cell per
time unit by default, the moving obstacles' speeds are in the same unit). It ends with a
status (:class:`jaxplan.Status`):

* ``OK``: within ``goal_tol`` of the goal;
* ``COLLISION``: the robot point is in a static obstacle cell, outside the map, or inside
  (or on) the square of a moving obstacle;
* ``STALLED``: the net displacement over the last ``config.stall_window`` steps is below
  ``stall_ratio * stall_window * step_apf`` (oscillation or a local minimum; a zero force
  gives a zero step and stalls too);
* ``OUT_OF_STEPS``: ``config.max_steps`` steps without any of the above.

JAX adaptation. The rollout is a ``lax.while_loop`` capped at ``max_steps`` writing into a
fixed ``(max_steps + 1, 2)`` buffer; rows after the end repeat the last position. The stall
test reads the buffer ``stall_window`` rows back, so no ring buffer is needed. Each step
costs one ``jax.grad`` of a potential over ``(2k+1)^2`` window cells (a ``dynamic_slice`` of
the zero-padded map) plus ``M`` moving obstacles, independent of the map size. Under
``vmap`` every lane runs until the slowest one ends; ended lanes are masked.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import lax
from jaxtyping import Array, Bool, Float, Int

from jaxplan import grid
from jaxplan.path import fill_tail
from jaxplan.status import Status

#: Number of times :func:`rollout` has been traced (tests check that sweeps do not retrace).
TRACE_COUNT = 0

REPULSION_MODES = ("sum", "nearest")
GOAL_ATTRACTION = ("always", "final")


class APFParams(NamedTuple):
    """Traced APF parameters (each a scalar; ``vmap`` over any of them). Table 3 defaults."""

    k_att: Float[Array, ""] | float = 20.0  # (), float32: goal attraction gain (eq. 15)
    k_rep: Float[Array, ""] | float = 20.0  # (), float32: repulsion gain (eq. 17, 21)
    rho0: Float[Array, ""] | float = 2.0  # (), float32: repulsion radius, <= config.rho0_max
    k_att_tra: Float[Array, ""] | float = 3.0  # (), float32: trajectory-point attraction (eq. 25)
    rho0_tra: Float[Array, ""] | float = 1.0  # (), float32: sub-goal advance radius (eq. 25)
    step_apf: Float[Array, ""] | float = 0.05  # (), float32: fixed step length (cells)
    goal_tol: Float[Array, ""] | float = 0.1  # (), float32: reached when within this of the goal
    stall_ratio: Float[Array, ""] | float = 0.1  # (), float32: stall if displacement over the
    #   window < stall_ratio * stall_window * step_apf
    robot_speed: Float[Array, ""] | float = 1.0  # (), float32: cells per time unit (sets dt)
    eps: Float[Array, ""] | float = 1e-3  # (), float32: clamp of d(q, q_r) and d(q, q_g)


class APFConfig(NamedTuple):
    """Static APF configuration (hashable; changing it recompiles)."""

    max_steps: int = 2000  # rollout cap (buffer has max_steps + 1 rows)
    rho0_max: float = 2.0  # largest rho0 the window must cover
    repulsion: str = "sum"  # "sum" over window cells within rho0, or "nearest" only
    improved: bool = True  # eq. (21) improved repulsion (False: classic eq. 17)
    stall_window: int = 160  # steps over which net displacement is measured (8 cells at step 0.05)
    goal_attraction: str = "final"  # fusion only: goal attracts only at the "final" sub-goal, or "always"
    traj_gain: str = "goal_scaled"  # fusion only: k_att_tra * d(q, q_g) (eq. 25) or "constant"
    rep_goal: str = "goal"  # fusion only: sqrt factor of eq. 21 uses the final "goal" or the "subgoal"
    # (see jaxplan.hybrid for the reading of eq. 25 behind the three fusion options)


DEFAULT_CONFIG = APFConfig()


class Rollout(NamedTuple):
    """Result of one APF rollout (add a leading batch axis under ``vmap``)."""

    traj: Float[Array, "S 2"]  # (max_steps + 1, 2), float32: positions; tail repeats the last one
    n_points: Int[Array, ""]  # (), int32: valid rows of traj (steps + 1)
    steps: Int[Array, ""]  # (), int32: steps taken
    status: Int[Array, ""]  # (), int32: OK / COLLISION / STALLED / OUT_OF_STEPS
    length: Float[Array, ""]  # (), float32: travelled length (steps * step_apf)
    min_clear_static: Float[Array, ""]  # (), float32: min distance to a static square (capped at k)
    min_clear_moving: Float[Array, ""]  # (), float32: min distance to a moving square (inf if M = 0)
    subgoal: Int[Array, ""]  # (), int32: final trajectory-point index (fusion; 0 for plain APF)


def default_params(**overrides) -> APFParams:
    """Table 3 parameters as float32 arrays (override any field by keyword).

    >>> p = default_params(k_rep=5.0)
    >>> float(p.k_att), float(p.k_rep)
    (20.0, 5.0)
    """
    return APFParams(**{k: jnp.float32(v) for k, v in APFParams()._replace(**overrides)._asdict().items()})


def window_half(config: APFConfig) -> int:
    """Half width ``k = ceil(rho0_max) + 1`` of the static repulsion window."""
    return int(math.ceil(config.rho0_max)) + 1


# --------------------------------------------------------------------------------------
# Distances and potentials (written once; forces come from jax.grad)
# --------------------------------------------------------------------------------------


def clamped_norm(v: Float[Array, "... 2"], eps) -> Float[Array, "..."]:
    """``sqrt(max(|v|^2, eps^2))``: finite with a finite gradient everywhere."""
    return jnp.sqrt(jnp.maximum(jnp.sum(v * v, axis=-1), jnp.asarray(eps, jnp.float32) ** 2))


def goal_distance(q: Float[Array, "2"], goal: Float[Array, "2"], eps) -> Float[Array, ""]:
    """``d(q, q_g)`` clamped at ``eps``."""
    return clamped_norm(q - goal, eps)


def obstacle_distance(q: Float[Array, "2"], centres: Float[Array, "... 2"], eps) -> Float[Array, "..."]:
    """``d(q, q_r)``: distance to the closed unit squares centred on ``centres``, clamped at ``eps``."""
    gap = jnp.maximum(jnp.abs(q - centres) - 0.5, 0.0)
    return clamped_norm(gap, eps)


def attractive_potential(q: Float[Array, "2"], target: Float[Array, "2"], k_att) -> Float[Array, ""]:
    """Eq. (15): ``0.5 * k_att * d(q, q_g)^2``."""
    diff = q - target
    return 0.5 * k_att * jnp.sum(diff * diff)


def classic_repulsive(d: Float[Array, "..."], k_rep, rho0) -> Float[Array, "..."]:
    """Eq. (17) as a function of the (clamped) obstacle distance ``d``; 0 beyond ``rho0``."""
    inv = 1.0 / d - 1.0 / rho0
    return jnp.where(d <= rho0, 0.5 * k_rep * inv * inv, 0.0)


def improved_repulsive(d: Float[Array, "..."], d_goal: Float[Array, ""], k_rep, rho0) -> Float[Array, "..."]:
    """Eq. (21): the classic potential times ``sqrt(d(q, q_g))`` (``d_goal`` clamped)."""
    return classic_repulsive(d, k_rep, rho0) * jnp.sqrt(d_goal)


def repulsive_from_distances(
    d: Float[Array, "N"], active: Bool[Array, "N"], d_goal, params: APFParams, *, improved: bool, mode: str
) -> Float[Array, ""]:
    """Total repulsive potential from obstacle distances ``d`` (only ``active`` entries)."""
    if mode == "nearest":
        dmin = jnp.min(jnp.where(active, d, jnp.inf))
        any_active = jnp.any(active)
        d = jnp.where(any_active, dmin, 1.0)[None]
        active = any_active[None]
    elif mode != "sum":
        raise ValueError(f"repulsion must be one of {REPULSION_MODES}, got {mode!r}")
    if improved:
        u = improved_repulsive(d, d_goal, params.k_rep, params.rho0)
    else:
        u = classic_repulsive(d, params.k_rep, params.rho0)
    return jnp.sum(jnp.where(active, u, 0.0))


def moving_positions(
    moving_ends: Float[Array, "M 2 2"], moving_speed: Float[Array, "M"], t: Float[Array, ""]
) -> Float[Array, "M 2"]:
    """Positions at time ``t`` of obstacles going back and forth along their segments.

    Obstacle ``m`` starts at ``moving_ends[m, 0]`` at ``t = 0`` and moves at
    ``moving_speed[m]`` cells per time unit to ``moving_ends[m, 1]`` and back (a triangle
    wave of period ``2 * length / speed``). A zero-length segment is a fixed obstacle.

    >>> import jax.numpy as jnp
    >>> ends = jnp.array([[[0.0, 0.0], [0.0, 2.0]]])
    >>> [moving_positions(ends, jnp.array([1.0]), t)[0, 1].item() for t in (0.5, 2.0, 3.5)]
    [0.5, 2.0, 0.5]
    """
    ends = jnp.asarray(moving_ends, jnp.float32)
    a, b = ends[:, 0], ends[:, 1]
    length = jnp.sqrt(jnp.sum((b - a) ** 2, axis=-1))
    safe = jnp.where(length > 0, length, 1.0)
    s = jnp.mod(jnp.asarray(moving_speed, jnp.float32) * t, 2.0 * safe)
    tri = jnp.where(s <= safe, s, 2.0 * safe - s)
    frac = jnp.where(length > 0, tri / safe, 0.0)
    return a + frac[:, None] * (b - a)


# --------------------------------------------------------------------------------------
# The environment seen from one position: static window + moving obstacles
# --------------------------------------------------------------------------------------


class _Env(NamedTuple):
    occ_pad: Bool[Array, "Hp Wp"]  # map zero-padded by k on every side
    goal: Float[Array, "2"]
    moving_ends: Float[Array, "M 2 2"]
    moving_speed: Float[Array, "M"]
    traj: Float[Array, "T 2"]  # trajectory points (fusion); a dummy row for plain APF
    n_traj: Int[Array, ""]


def _window(env: _Env, q: Float[Array, "2"], k: int, shape):
    """Centres and obstacle flags of the ``(2k+1)^2`` cells around ``q``'s cell."""
    h, w = shape
    c0 = jnp.clip(grid.cell_of(lax.stop_gradient(q)), 0, jnp.array([h - 1, w - 1]))
    sub = lax.dynamic_slice(env.occ_pad, (c0[0], c0[1]), (2 * k + 1, 2 * k + 1))
    off = jnp.arange(-k, k + 1)
    rows = (c0[0] + off)[:, None] + jnp.zeros_like(off)[None, :]
    cols = (c0[1] + off)[None, :] + jnp.zeros_like(off)[:, None]
    centres = jnp.stack([rows, cols], axis=-1).reshape(-1, 2).astype(jnp.float32)
    return centres, sub.reshape(-1)


def total_potential(
    q: Float[Array, "2"],
    t: Float[Array, ""],
    subgoal: Int[Array, ""],
    env: _Env,
    params: APFParams,
    config: APFConfig,
    shape: tuple[int, int],
    use_traj: bool,
) -> Float[Array, ""]:
    """Attraction (goal, and the current trajectory point when ``use_traj``) + repulsion."""
    k = window_half(config)
    d_goal = goal_distance(q, env.goal, params.eps)
    d_rep = d_goal
    if use_traj and config.rep_goal == "subgoal":
        d_rep = goal_distance(q, env.traj[subgoal], params.eps)
    centres, active = _window(env, q, k, shape)
    d_static = obstacle_distance(q, centres, params.eps)
    rep_kw = dict(improved=config.improved, mode=config.repulsion)
    u = repulsive_from_distances(d_static, active, d_rep, params, **rep_kw)
    if env.moving_ends.shape[0] > 0:
        pos = moving_positions(env.moving_ends, env.moving_speed, t)
        d_mov = obstacle_distance(q, pos, params.eps)
        u = u + repulsive_from_distances(d_mov, jnp.ones(d_mov.shape, bool), d_rep, params, **rep_kw)
    goal_gain = params.k_att
    if use_traj:
        tgt = env.traj[subgoal]
        gain = params.k_att_tra
        if config.traj_gain == "goal_scaled":
            gain = gain * d_goal
        u = u + attractive_potential(q, tgt, gain)
        if config.goal_attraction == "final":
            goal_gain = jnp.where(subgoal >= env.n_traj - 1, params.k_att, 0.0)
        elif config.goal_attraction != "always":
            raise ValueError(
                f"goal_attraction must be one of {GOAL_ATTRACTION}, got {config.goal_attraction!r}"
            )
    return u + attractive_potential(q, env.goal, goal_gain)


def force(q, t, subgoal, env, params, config, shape, use_traj) -> Float[Array, "2"]:
    """Resultant force ``-grad U(q)`` (eq. 16 + 18 / 22, and the fusion term)."""
    return -jax.grad(total_potential)(q, t, subgoal, env, params, config, shape, use_traj)


def apf_force(
    occ: Bool[Array, "H W"],
    q: Float[Array, "2"],
    goal: Float[Array, "2"],
    params: APFParams,
    moving_ends: Float[Array, "M 2 2"] | None = None,
    moving_speed: Float[Array, "M"] | None = None,
    t=0.0,
    *,
    config: APFConfig = DEFAULT_CONFIG,
) -> Float[Array, "2"]:
    """The plain APF resultant force at ``q`` (goal attraction + repulsion), ``(2,)`` float32.

    >>> import jax.numpy as jnp
    >>> occ = jnp.zeros((5, 5), bool)
    >>> apf_force(occ, jnp.array([0.0, 0.0]), jnp.array([0.0, 1.0]), default_params())[1].item()
    20.0
    """
    env = _make_env(occ, goal, moving_ends, moving_speed, None, None, config)
    q = jnp.asarray(q, jnp.float32)
    return force(q, jnp.float32(t), jnp.int32(0), env, _as_f32(params), config, occ.shape, False)


def _as_f32(params: APFParams) -> APFParams:
    return APFParams(*(jnp.asarray(v, jnp.float32) for v in params))


def _make_env(occ, goal, moving_ends, moving_speed, traj, n_traj, config) -> _Env:
    occ = jnp.asarray(occ, bool)
    k = window_half(config)
    if moving_ends is None:
        moving_ends = jnp.zeros((0, 2, 2), jnp.float32)
        moving_speed = jnp.zeros((0,), jnp.float32)
    if traj is None:
        traj = jnp.zeros((1, 2), jnp.float32)
        n_traj = jnp.int32(0)
    return _Env(
        occ_pad=jnp.pad(occ, k, constant_values=False),
        goal=jnp.asarray(goal, jnp.float32),
        moving_ends=jnp.asarray(moving_ends, jnp.float32),
        moving_speed=jnp.asarray(moving_speed, jnp.float32),
        traj=jnp.asarray(traj, jnp.float32),
        n_traj=jnp.asarray(n_traj, jnp.int32),
    )


# --------------------------------------------------------------------------------------
# Rollout
# --------------------------------------------------------------------------------------


class _RState(NamedTuple):
    q: Float[Array, "2"]
    t: Float[Array, ""]
    steps: Int[Array, ""]
    done: Bool[Array, ""]
    status: Int[Array, ""]
    buf: Float[Array, "S 2"]
    subgoal: Int[Array, ""]
    clr_s: Float[Array, ""]
    clr_m: Float[Array, ""]


def _advance_subgoal(q, j, env: _Env, rho0_tra):
    """First trajectory index ``>= j`` farther than ``rho0_tra`` from ``q`` (else the last)."""
    n = env.n_traj
    idx = jnp.arange(env.traj.shape[0])
    far = jnp.sqrt(jnp.sum((env.traj - q) ** 2, axis=-1)) >= rho0_tra
    cand = (idx >= j) & (idx < n) & far
    return jnp.where(jnp.any(cand), jnp.argmax(cand), jnp.maximum(n - 1, 0)).astype(jnp.int32)


def _check(q, t, env: _Env, params: APFParams, k: int, shape):
    """(collision, static clearance capped at k, moving clearance) at position q, time t."""
    h, w = shape
    cell = grid.cell_of(q)
    inside = grid.in_bounds(cell, shape)
    cc = jnp.clip(cell, 0, jnp.array([h - 1, w - 1]))
    hit_static = ~inside | env.occ_pad[cc[0] + k, cc[1] + k]
    centres, active = _window(env, q, k, shape)
    gap = jnp.maximum(jnp.abs(q - centres) - 0.5, 0.0)
    d_s = jnp.sqrt(jnp.sum(gap * gap, axis=-1))
    clr_s = jnp.minimum(jnp.min(jnp.where(active, d_s, jnp.inf)), jnp.float32(k))
    if env.moving_ends.shape[0] > 0:
        pos = moving_positions(env.moving_ends, env.moving_speed, t)
        gap_m = jnp.maximum(jnp.abs(q - pos) - 0.5, 0.0)
        d_m = jnp.sqrt(jnp.sum(gap_m * gap_m, axis=-1))
        clr_m = jnp.min(d_m)
        hit_m = jnp.any(jnp.all(jnp.abs(q - pos) <= 0.5, axis=-1))
    else:
        clr_m = jnp.float32(jnp.inf)
        hit_m = jnp.bool_(False)
    return hit_static | hit_m, clr_s, clr_m


def rollout(
    occ: Bool[Array, "H W"],
    start: Float[Array, "2"],
    goal: Float[Array, "2"],
    params: APFParams,
    moving_ends: Float[Array, "M 2 2"] | None = None,
    moving_speed: Float[Array, "M"] | None = None,
    traj: Float[Array, "T 2"] | None = None,
    n_traj: Int[Array, ""] | None = None,
    *,
    config: APFConfig = DEFAULT_CONFIG,
) -> Rollout:
    """Fixed-step APF rollout from ``start`` to ``goal`` (plain APF, or the fusion with ``traj``).

    Args:
      occ: ``bool[H, W]`` static obstacles (the real map, not the search map).
      start, goal: ``(row, col)`` points (int cells or floats).
      params: :class:`APFParams` (traced).
      moving_ends, moving_speed: ``(M, 2, 2)`` segment endpoints and ``(M,)`` speeds, or
        ``None`` for no moving obstacles.
      traj, n_traj: trajectory points and their count for the fusion (eq. 25, see
        :mod:`jaxplan.hybrid`): the current point attracts with ``k_att_tra`` and advances
        once the robot is within ``rho0_tra``. ``None``: plain APF.
      config: :class:`APFConfig` (static).

    Returns:
      :class:`Rollout`.

    Example:
      >>> import jax.numpy as jnp
      >>> occ = jnp.zeros((6, 6), bool)
      >>> r = rollout(occ, jnp.array([0, 0]), jnp.array([0, 5]), default_params(),
      ...             config=APFConfig(max_steps=200))
      >>> int(r.status), int(r.steps)
      (0, 98)
    """
    global TRACE_COUNT
    TRACE_COUNT += 1
    if config.repulsion not in REPULSION_MODES:
        raise ValueError(f"repulsion must be one of {REPULSION_MODES}, got {config.repulsion!r}")
    occ = jnp.asarray(occ, bool)
    shape = occ.shape
    params = _as_f32(params)
    use_traj = traj is not None
    env = _make_env(occ, goal, moving_ends, moving_speed, traj, n_traj, config)
    k = window_half(config)
    q0 = jnp.asarray(start, jnp.float32)
    cap = int(config.max_steps)
    win = int(config.stall_window)
    dt = params.step_apf / params.robot_speed

    hit0, clr_s0, clr_m0 = _check(q0, jnp.float32(0.0), env, params, k, shape)
    at_goal0 = jnp.sqrt(jnp.sum((q0 - env.goal) ** 2)) <= params.goal_tol
    status0 = jnp.where(hit0, Status.COLLISION, jnp.where(at_goal0, Status.OK, Status.OUT_OF_STEPS))
    j0 = _advance_subgoal(q0, jnp.int32(0), env, params.rho0_tra) if use_traj else jnp.int32(0)
    state = _RState(
        q=q0,
        t=jnp.float32(0.0),
        steps=jnp.int32(0),
        done=hit0 | at_goal0,
        status=status0.astype(jnp.int32),
        buf=jnp.zeros((cap + 1, 2), jnp.float32).at[0].set(q0),
        subgoal=j0,
        clr_s=clr_s0,
        clr_m=clr_m0,
    )

    def cond(s: _RState):
        return ~s.done & (s.steps < cap)

    def body(s: _RState) -> _RState:
        f = force(s.q, s.t, s.subgoal, env, params, config, shape, use_traj)
        fn = jnp.sqrt(jnp.sum(f * f))
        unit = jnp.where(fn > 1e-12, f / jnp.where(fn > 1e-12, fn, 1.0), 0.0)
        q = s.q + params.step_apf * unit
        t = s.t + dt
        steps = s.steps + 1
        hit, clr_s, clr_m = _check(q, t, env, params, k, shape)
        reached = jnp.sqrt(jnp.sum((q - env.goal) ** 2)) <= params.goal_tol
        back = s.buf[jnp.maximum(steps - win, 0)]
        disp = jnp.sqrt(jnp.sum((q - back) ** 2))
        stalled = (steps >= win) & (disp < params.stall_ratio * win * params.step_apf)
        status = jnp.where(
            hit,
            Status.COLLISION,
            jnp.where(reached, Status.OK, jnp.where(stalled, Status.STALLED, Status.OUT_OF_STEPS)),
        ).astype(jnp.int32)
        j = _advance_subgoal(q, s.subgoal, env, params.rho0_tra) if use_traj else s.subgoal
        return _RState(
            q=q,
            t=t,
            steps=steps,
            done=hit | reached | stalled,
            status=status,
            buf=s.buf.at[steps].set(q),
            subgoal=j,
            clr_s=jnp.minimum(s.clr_s, clr_s),
            clr_m=jnp.minimum(s.clr_m, clr_m),
        )

    s = lax.while_loop(cond, body, state)
    n_pts = s.steps + 1
    return Rollout(
        traj=fill_tail(s.buf, n_pts),
        n_points=n_pts,
        steps=s.steps,
        status=s.status,
        length=s.steps.astype(jnp.float32) * params.step_apf,
        min_clear_static=s.clr_s,
        min_clear_moving=s.clr_m,
        subgoal=s.subgoal,
    )


__all__ = [
    "APFConfig",
    "APFParams",
    "REPULSION_MODES",
    "Rollout",
    "apf_force",
    "attractive_potential",
    "classic_repulsive",
    "clamped_norm",
    "default_params",
    "goal_distance",
    "improved_repulsive",
    "moving_positions",
    "obstacle_distance",
    "repulsive_from_distances",
    "rollout",
    "total_potential",
    "window_half",
]
