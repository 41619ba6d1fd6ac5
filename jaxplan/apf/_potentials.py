"""The potentials of the paper (eq. 15, 17, 21, 25), written once, and their gradient force.

The potentials are functions of the robot position ``q`` (``(row, col)`` float):

* attractive, eq. (15): ``U_att = 0.5 * k_att * d(q, q_g)^2``;
* classic repulsive, eq. (17): ``U_rep = 0.5 * k_rep * (1/d - 1/rho0)^2`` for ``d <= rho0``;
* improved repulsive, eq. (21): ``U*_rep = U_rep * sqrt(d(q, q_g))``;
* the fusion's trajectory-point attraction (our reading of eq. 25, see :mod:`jaxplan.hybrid`).

``d(q, q_r)`` is the distance from ``q`` to the closed unit *square* of an obstacle cell (not
its centre) and ``d(q, q_g)`` the distance to the goal; both are ``sqrt(max(|v|^2, eps^2))``,
i.e. clamped at ``eps``, so the potentials and their gradients are finite everywhere: at the
goal, on an obstacle boundary and inside an obstacle (where the clamped distance has zero
gradient, hence no force).

The map border (static ``config.border``): ``"wall"`` (default) makes every cell outside
the map an obstacle cell, so the border repels like a wall of obstacles; ``"open"`` leaves
the outside free (the robot is only stopped, with a collision, once it leaves the map).

Repulsion (static ``config.repulsion``): ``"sum"`` (default) adds the potential of every
obstacle cell of a static ``(2k+1) x (2k+1)`` window around the robot's cell,
``k = ceil(config.rho0_max) + 1``, with ``rho0`` itself traced (cells beyond ``rho0``
contribute exactly 0, and every cell within ``rho0 <= rho0_max`` lies in the window);
``"nearest"`` uses only the nearest obstacle square of the window (the classic
distance-field APF). Moving obstacles are one-cell squares going back and forth along a
segment at constant speed (a triangle wave, :func:`moving_positions`); each one repels with
the same potential (in both modes; ``"nearest"`` takes the nearest static and the nearest
moving square). Why ``"sum"`` is the default: it is the literal reading of the paper's sum
over obstacles, it is smooth where the nearest cell changes (the nearest mode's force jumps
there), and it is what makes the Table 3 parameters work on the paper scenario.

:func:`total_potential` is the definition; :func:`potential_force` is ``-jax.grad`` of it.
The rollout engine (:mod:`jaxplan.apf`) evaluates the same gradient in closed form,
and the tests hold the two together.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import lax
from jaxtyping import Array, ArrayLike, Bool, Float, Int, Real, Shaped

from jaxplan import grid
from jaxplan.apf._params import DEFAULT_CONFIG, APFConfig, APFParams, as_f32, window_half
from jaxplan.grid import rounded, square_gap


def clamped_norm(v: Float[Array, "... 2"], eps: Float[ArrayLike, ""] | float) -> Float[Array, "..."]:
    """``sqrt(max(|v|^2, eps^2))``: finite with a finite gradient everywhere.

    Args:
        v: ``(..., 2)`` vectors.
        eps: the clamp, ``()``.

    Returns:
        ``(...)`` the clamped norms.
    """
    return jnp.sqrt(jnp.maximum(jnp.sum(v * v, axis=-1), jnp.asarray(eps, jnp.float32) ** 2))


def goal_distance(
    q: Float[Array, "2"], goal: Float[Array, "2"], eps: Float[ArrayLike, ""] | float
) -> Float[Array, ""]:
    """``d(q, q_g)`` clamped at ``eps``.

    Args:
        q: the robot's position, ``(2,)``.
        goal: the goal, ``(2,)``.
        eps: the clamp, ``()``.

    Returns:
        ``()`` the distance.
    """
    return clamped_norm(q - goal, eps)


def obstacle_distance(
    q: Float[Array, "2"], centres: Float[Array, "... 2"], eps: Float[ArrayLike, ""] | float
) -> Float[Array, "..."]:
    """``d(q, q_r)``: distance to obstacle cells, each the closed unit square on its centre.

    Args:
        q: the robot's position, ``(2,)``.
        centres: ``(..., 2)`` obstacle cell centres.
        eps: the clamp, ``()``.

    Returns:
        ``(...)`` the distances, clamped at ``eps``.
    """
    return clamped_norm(square_gap(q, centres), eps)


def attractive_potential(
    q: Float[Array, "2"], target: Float[Array, "2"], k_att: Float[ArrayLike, ""] | float
) -> Float[Array, ""]:
    """Eq. (15): ``0.5 * k_att * d(q, q_g)^2``.

    Args:
        q: the robot's position, ``(2,)``.
        target: the attracting point (the goal or a trajectory point), ``(2,)``.
        k_att: the gain, ``()``.

    Returns:
        ``()`` the potential.
    """
    diff = q - target
    return 0.5 * k_att * jnp.sum(diff * diff)


def classic_repulsive(
    d: Float[Array, "..."], k_rep: Float[ArrayLike, ""] | float, rho0: Float[ArrayLike, ""] | float
) -> Float[Array, "..."]:
    """Eq. (17) as a function of the (clamped) obstacle distance ``d``; 0 beyond ``rho0``.

    Args:
        d: ``(...)`` obstacle distances.
        k_rep: the gain, ``()``.
        rho0: the influence radius, ``()``.

    Returns:
        ``(...)`` the potentials.
    """
    inv = 1.0 / d - 1.0 / rho0
    return jnp.where(d <= rho0, 0.5 * k_rep * inv * inv, 0.0)


def improved_repulsive(
    d: Float[Array, "..."],
    d_goal: Float[Array, ""],
    k_rep: Float[ArrayLike, ""] | float,
    rho0: Float[ArrayLike, ""] | float,
) -> Float[Array, "..."]:
    """Eq. (21): the classic potential times ``sqrt(d(q, q_g))``.

    Args:
        d: ``(...)`` obstacle distances.
        d_goal: the (clamped) distance to the goal, ``()``.
        k_rep: the gain, ``()``.
        rho0: the influence radius, ``()``.

    Returns:
        ``(...)`` the potentials.
    """
    return classic_repulsive(d, k_rep, rho0) * jnp.sqrt(d_goal)


def repulsive_from_distances(
    d: Float[Array, "N"],
    active: Bool[Array, "N"],
    d_goal: Float[Array, ""],
    params: APFParams,
    *,
    improved: bool,
    mode: str,
) -> Float[Array, ""]:
    """Total repulsive potential from obstacle distances.

    Args:
        d: ``(N,)`` obstacle distances.
        active: ``(N,)`` bool, which entries count.
        d_goal: the (clamped) distance to the goal, ``()`` (for the improved potential).
        params: the gains (``k_rep``, ``rho0``).
        improved: eq. (21) if true, else eq. (17) (static).
        mode: ``"sum"`` over the active entries or ``"nearest"`` only (static).

    Returns:
        ``()`` the potential.
    """
    if mode == "nearest":
        dmin = jnp.min(jnp.where(active, d, jnp.inf))
        any_active = jnp.any(active)
        d = jnp.where(any_active, dmin, 1.0)[None]
        active = any_active[None]
    if improved:
        u = improved_repulsive(d, d_goal, params.k_rep, params.rho0)
    else:
        u = classic_repulsive(d, params.k_rep, params.rho0)
    return jnp.sum(jnp.where(active, u, 0.0))


def triangle_wave(a, b, speed, t):
    """Point at time ``t`` going back and forth from ``a`` to ``b`` at ``speed`` (broadcasts).

    ``a, b``: ``(..., 2)`` endpoints; ``speed`` and ``t``: broadcastable to ``a[..., 0]``.
    A zero-length segment stays at ``a``.
    """
    d = b - a
    # rounded: a division by a square root would otherwise become a multiply by rsqrt
    length = rounded(jnp.sqrt(rounded(d[..., 0] * d[..., 0]) + rounded(d[..., 1] * d[..., 1])))
    safe = jnp.where(length > 0, length, 1.0)
    s = jnp.mod(speed * t, 2.0 * safe)
    tri = jnp.where(s <= safe, s, 2.0 * safe - s)
    frac = jnp.where(length > 0, tri / safe, 0.0)
    return a + rounded(frac[..., None] * (b - a))  # no fused multiply-add (jaxplan._f32.mul)


@jax.jit
def moving_positions(
    moving_ends: Float[Array, "M 2 2"], moving_speed: Float[Array, "M"], t: Float[Array, ""]
) -> Float[Array, "M 2"]:
    """Positions at time ``t`` of obstacles going back and forth along their segments.

    Args:
        moving_ends: ``(M, 2, 2)`` segment endpoints ``(row, col)``.
        moving_speed: ``(M,)`` speeds, cells per time unit.
        t: the time, ``()``.

    Returns:
        ``(M, 2)`` positions.

    Obstacle ``m`` starts at ``moving_ends[m, 0]`` at ``t = 0`` and moves at
    ``moving_speed[m]`` cells per time unit to ``moving_ends[m, 1]`` and back (a triangle
    wave of period ``2 * length / speed``). A zero-length segment is a fixed obstacle.

    >>> import jax.numpy as jnp
    >>> ends = jnp.array([[[0.0, 0.0], [0.0, 2.0]]])
    >>> [moving_positions(ends, jnp.array([1.0]), t)[0, 1].item() for t in (0.5, 2.0, 3.5)]
    [0.5, 2.0, 0.5]
    """
    ends = jnp.asarray(moving_ends, jnp.float32)
    speed = jnp.asarray(moving_speed, jnp.float32)
    return triangle_wave(ends[:, 0], ends[:, 1], speed, jnp.asarray(t, jnp.float32))


class Env(NamedTuple):
    """The environment of one rollout, as :func:`total_potential` reads it."""

    occ_pad: Bool[Array, "Hp Wp"]  # map zero-padded by k on every side
    goal: Float[Array, "2"]
    moving_ends: Float[Array, "M 2 2"]
    moving_speed: Float[Array, "M"]
    traj: Float[Array, "T 2"]  # trajectory points (fusion); a dummy row for plain APF
    n_traj: Int[Array, ""]


def make_env(
    occ: Shaped[ArrayLike, "H W"],
    goal: Real[ArrayLike, "2"],
    moving_ends: Real[ArrayLike, "M 2 2"] | None = None,
    moving_speed: Real[ArrayLike, "M"] | None = None,
    traj: Real[ArrayLike, "T 2"] | None = None,
    n_traj: Int[ArrayLike, ""] | int | None = None,
    config: APFConfig = DEFAULT_CONFIG,
) -> Env:
    """An :class:`Env` from plain arrays (``None``: no moving obstacles / no trajectory).

    Args:
        occ: the static obstacles, ``(H, W)`` bool or 0/1 integers.
        goal: the goal, ``(2,)`` ``(row, col)``.
        moving_ends: ``(M, 2, 2)`` segment endpoints of the moving obstacles, or ``None``
            for none (then ``moving_speed`` is ignored and ``M = 0``).
        moving_speed: ``(M,)`` their speeds in cells per time unit (needed with
            ``moving_ends``).
        traj: ``(T, 2)`` trajectory points (the fusion), or ``None`` for plain APF (one
            dummy row, ``n_traj = 0``; ``n_traj`` is then ignored).
        n_traj: valid rows of ``traj``, ``()`` (needed with ``traj``).
        config: the static configuration: ``rho0_max`` sets the padding
            ``k = ceil(rho0_max) + 1`` (:func:`jaxplan.apf.window_half`) and ``border``
            whether the padding is obstacle (``"wall"``) or free (``"open"``).

    Returns:
        The :class:`Env`: the map padded by ``k`` cells on every side, the goal, moving
        obstacles and trajectory points as float32 and ``n_traj`` as int32.
    """
    occ = jnp.asarray(occ, bool)
    if moving_ends is None:
        moving_ends = jnp.zeros((0, 2, 2), jnp.float32)
        moving_speed = jnp.zeros((0,), jnp.float32)
    if traj is None:
        traj = jnp.zeros((1, 2), jnp.float32)
        n_traj = jnp.int32(0)
    return Env(
        occ_pad=jnp.pad(occ, window_half(config), constant_values=config.border == "wall"),
        goal=jnp.asarray(goal, jnp.float32),
        moving_ends=jnp.asarray(moving_ends, jnp.float32),
        moving_speed=jnp.asarray(moving_speed, jnp.float32),
        traj=jnp.asarray(traj, jnp.float32),
        n_traj=jnp.asarray(n_traj, jnp.int32),
    )


def _window(env: Env, q: Float[Array, "2"], k: int, shape):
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
    env: Env,
    params: APFParams,
    config: APFConfig,
    shape: tuple[int, int],
    use_traj: bool,
) -> Float[Array, ""]:
    """Attraction (goal, and the current trajectory point when ``use_traj``) + repulsion.

    Args:
        q: the robot's position, ``(2,)``.
        t: the time, ``()`` (places the moving obstacles).
        subgoal: index of the current trajectory point, ``()``.
        env: the problem (:func:`make_env`).
        params: the gains.
        config: the static configuration.
        shape: the map's ``(H, W)``.
        use_traj: the fusion (trajectory points attract) or plain APF (static).

    Returns:
        ``()`` the total potential at ``q``.
    """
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
    return u + attractive_potential(q, env.goal, goal_gain)


@functools.partial(jax.jit, static_argnames=("config",))
def potential_force(
    occ: Bool[Array, "H W"],
    q: Float[Array, "2"],
    goal: Float[Array, "2"],
    params: APFParams,
    moving_ends: Float[Array, "M 2 2"] | None = None,
    moving_speed: Float[Array, "M"] | None = None,
    t: Float[ArrayLike, ""] | float = 0.0,
    traj: Float[Array, "T 2"] | None = None,
    n_traj: Int[ArrayLike, ""] | int | None = None,
    subgoal: Int[ArrayLike, ""] | int = 0,
    *,
    config: APFConfig = DEFAULT_CONFIG,
) -> Float[Array, "2"]:
    """``-jax.grad`` of :func:`total_potential` at ``q``: the force by definition.

    Args:
        occ: the map, ``(H, W)`` bool.
        q: the robot's position, ``(2,)``.
        goal: the goal, ``(2,)``.
        params: the gains.
        moving_ends: ``(M, 2, 2)`` segment endpoints of moving obstacles, or ``None``.
        moving_speed: ``(M,)`` their speeds, or ``None``.
        t: the time, ``()``.
        traj: ``(T, 2)`` trajectory points (the fusion), or ``None`` (plain APF).
        n_traj: valid rows of ``traj``, ``()``.
        subgoal: index of the current trajectory point, ``()``.
        config: the static configuration.

    Returns:
        The force, ``(2,)`` float32.

    >>> import jax.numpy as jnp
    >>> from jaxplan.apf import default_params
    >>> occ = jnp.zeros((9, 9), bool)
    >>> potential_force(occ, jnp.array([4.0, 4.0]), jnp.array([4.0, 5.0]), default_params())[1].item()
    20.0
    """
    occ = jnp.asarray(occ, bool)
    env = make_env(occ, goal, moving_ends, moving_speed, traj, n_traj, config)
    q = jnp.asarray(q, jnp.float32)
    args = (jnp.float32(t), jnp.int32(subgoal), env, as_f32(params), config, occ.shape, traj is not None)
    return -jax.grad(total_potential)(q, *args)


__all__ = [
    "Env",
    "attractive_potential",
    "clamped_norm",
    "classic_repulsive",
    "goal_distance",
    "improved_repulsive",
    "make_env",
    "moving_positions",
    "obstacle_distance",
    "potential_force",
    "repulsive_from_distances",
    "square_gap",
    "total_potential",
    "triangle_wave",
]
