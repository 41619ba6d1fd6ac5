"""Artificial potential fields (paper eq. 15-24), moving obstacles and the rollout.

The public face of the package: :class:`APFParams` (traced), :class:`APFConfig` (static),
:class:`Rollout` and the validation rules; the potentials, written once, and ``-jax.grad`` of
them; and :func:`rollout`, the entry point for one run. ``jax.jit(jax.vmap(rollout))`` runs
the batch engine (one step function for one run and for batches, closed-form forces, online
metrics, lane refill), on the native kernel or in JAX (:mod:`jaxplan.backend`).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Float, Int, Real, Shaped

from jaxplan import grid
from jaxplan.apf._engine import force_at, rollout_one
from jaxplan.apf._params import (
    DEFAULT_CONFIG,
    GOAL_ATTRACTION,
    RANGES,
    RECORD_MODES,
    REPULSION_MODES,
    APFConfig,
    APFParams,
    Rollout,
    as_f32,
    check_config,
    check_moving,
    check_params,
    check_point,
    default_params,
    moving_valid,
    window_half,
)
from jaxplan.apf._potentials import (
    Env,
    attractive_potential,
    clamped_norm,
    classic_repulsive,
    goal_distance,
    improved_repulsive,
    make_env,
    moving_positions,
    obstacle_distance,
    potential_force,
    repulsive_from_distances,
    total_potential,
)


def no_moving(
    moving_ends: Real[ArrayLike, "M 2 2"] | None = None, moving_speed: Real[ArrayLike, "M"] | None = None
) -> tuple[Float[Array, "M 2 2"], Float[Array, "M"]]:
    """Moving obstacles as the rollout takes them, none for ``None``.

    Args:
        moving_ends: ``(M, 2, 2)`` segment endpoints ``(row, col)`` of each obstacle, or
            ``None``.
        moving_speed: ``(M,)`` speeds in cells per unit time, or ``None``.

    Returns:
        ``(ends, speeds)``: ``(M, 2, 2)`` and ``(M,)`` float32, ``M = 0`` for ``None``.
    """
    if moving_ends is None:
        return jnp.zeros((0, 2, 2), jnp.float32), jnp.zeros((0,), jnp.float32)
    return jnp.asarray(moving_ends, jnp.float32), jnp.asarray(moving_speed, jnp.float32)


def check_inputs(
    occ: Shaped[ArrayLike, "H W"],
    start: Real[ArrayLike, "2"],
    goal: Real[ArrayLike, "2"],
    params: APFParams,
    moving_ends: Real[ArrayLike, "M 2 2"] | None,
    moving_speed: Real[ArrayLike, "M"] | None,
    config: APFConfig,
) -> None:
    """Validate concrete rollout inputs; traced ones are left to the rollout's status.

    Args:
        occ: the map, ``(H, W)``.
        start: ``(2,)`` ``(row, col)`` point.
        goal: ``(2,)`` ``(row, col)`` point.
        params: the gains.
        moving_ends: ``(M, 2, 2)`` segment endpoints, or ``None``.
        moving_speed: ``(M,)`` speeds, or ``None``.
        config: the static configuration.

    Raises:
        ValueError: naming the argument that is out of range, on an obstacle or misshapen.
    """
    check_config(config)
    check_params(params, config)
    if grid.is_traced(occ, start, goal):
        return
    occ_np = grid.as_occupancy(occ)
    for name, p in (("start", start), ("goal", goal)):
        v = check_point(p, occ_np.shape, name)
        cell = np.floor(v + 0.5).astype(int)
        if occ_np[cell[0], cell[1]]:
            raise ValueError(f"{name}={tuple(v.tolist())} is on an obstacle")
    if moving_ends is not None and not grid.is_traced(moving_ends, moving_speed):
        check_moving(moving_ends, moving_speed)


def rollout(
    occ: Shaped[ArrayLike, "H W"],
    start: Real[ArrayLike, "2"] | tuple[float | int, float | int],
    goal: Real[ArrayLike, "2"] | tuple[float | int, float | int],
    params: APFParams,
    moving_ends: Real[ArrayLike, "M 2 2"] | None = None,
    moving_speed: Real[ArrayLike, "M"] | None = None,
    traj: Real[ArrayLike, "T 2"] | None = None,
    n_traj: Int[ArrayLike, ""] | None = None,
    *,
    config: APFConfig = DEFAULT_CONFIG,
) -> Rollout:
    """Fixed-step APF rollout from ``start`` to ``goal`` (plain APF, or the fusion with ``traj``).

    Args:
      occ: the static obstacles, ``(H, W)`` bool or 0/1 integers (the real map, not the
        search map).
      start: ``(2,)`` ``(row, col)`` point (int cell or floats), in the map and not on an
        obstacle.
      goal: ``(2,)`` ``(row, col)`` point, the same way.
      params: :class:`APFParams` (traced: a sweep over gains never recompiles).
      moving_ends: ``(M, 2, 2)`` segment endpoints of the moving obstacles, or ``None``
        for none.
      moving_speed: ``(M,)`` their speeds in cells per unit time, or ``None``.
      traj: ``(T, 2)`` trajectory points for the fusion (eq. 25, see :mod:`jaxplan.hybrid`):
        the current point attracts with ``k_att_tra`` and advances once the robot is
        within ``rho0_tra``. ``None``: plain APF.
      n_traj: ``()`` int, the valid rows of ``traj`` (default: all).
      config: :class:`APFConfig` (static).

    Returns:
      A :class:`Rollout`: the recorded trajectory ``(R, 2)`` (``R`` from ``config.record``)
      and ``()`` status, steps, final point ``(2,)`` and the run's metrics. Concrete inputs
      are validated first (``ValueError``); inside ``jit`` / ``vmap`` a bad problem ends at
      step 0 with ``Status.INVALID_INPUT``. ``jax.vmap`` of this function runs the batch
      engine with lane refill.

    Raises:
      ValueError: concrete inputs out of range, naming the argument.

    Example:
      >>> import jax, jax.numpy as jnp
      >>> occ = jnp.zeros((9, 9), bool)  # the border repels within rho0: keep 2.5 cells off it
      >>> r = rollout(occ, jnp.array([4, 2]), jnp.array([4, 6]), default_params(),
      ...             config=APFConfig(max_steps=200))
      >>> int(r.status), int(r.steps)
      (0, 78)
      >>> many = jax.jit(jax.vmap(lambda k: rollout(occ, jnp.array([4, 2]), jnp.array([4, 6]),
      ...                default_params(k_att=k), config=APFConfig(max_steps=200))))
      >>> many(jnp.array([10.0, 20.0])).steps.tolist()
      [78, 78]
    """
    check_inputs(occ, start, goal, params, moving_ends, moving_speed, config)
    me, ms = no_moving(moving_ends, moving_speed)
    use_traj = traj is not None
    if use_traj:
        traj = jnp.asarray(traj, jnp.float32)
        n_traj = jnp.asarray(traj.shape[0] if n_traj is None else n_traj, jnp.int32)
    else:
        traj = jnp.zeros((1, 2), jnp.float32)
        n_traj = jnp.int32(0)
    args = (
        jnp.asarray(occ, bool),
        traj,
        jnp.asarray(start, jnp.float32),
        jnp.asarray(goal, jnp.float32),
        as_f32(params),  # float32 gains: a Python float and a float32 array are one input type
        me,
        ms,
        n_traj,
    )
    # concrete inputs run one compiled program (op by op, each operation would compile its own)
    run = rollout_one if grid.is_traced(args) else _rollout_jit
    return run(*args, config=config, use_traj=use_traj)


_rollout_jit = jax.jit(rollout_one, static_argnames=("config", "use_traj"))


@functools.partial(jax.jit, static_argnames=("config",))
def apf_force(
    occ: Bool[Array, "H W"],
    q: Float[Array, "2"],
    goal: Float[Array, "2"],
    params: APFParams,
    moving_ends: Float[Array, "M 2 2"] | None = None,
    moving_speed: Float[Array, "M"] | None = None,
    t: Float[ArrayLike, ""] | float = 0.0,
    *,
    config: APFConfig = DEFAULT_CONFIG,
) -> Float[Array, "2"]:
    """The plain APF resultant force at ``q`` as the rollout computes it.

    Equal (to float rounding) to :func:`potential_force`, ``-jax.grad`` of the potentials.

    Args:
        occ: the map, ``(H, W)`` bool.
        q: the robot's position, ``(2,)`` float ``(row, col)``.
        goal: the goal, ``(2,)`` float.
        params: the gains.
        moving_ends: ``(M, 2, 2)`` segment endpoints of the moving obstacles, or ``None``.
        moving_speed: ``(M,)`` their speeds, or ``None``.
        t: the time, ``()``, at which the moving obstacles are placed.
        config: the static configuration.

    Returns:
        The resultant force, ``(2,)`` float32.

    >>> import jax.numpy as jnp
    >>> occ = jnp.zeros((9, 9), bool)
    >>> apf_force(occ, jnp.array([4.0, 4.0]), jnp.array([4.0, 5.0]), default_params())[1].item()
    20.0
    """
    me, ms = no_moving(moving_ends, moving_speed)
    return force_at(occ, q, goal, params, me, ms, t, None, None, config=config)


__all__ = [
    "DEFAULT_CONFIG",
    "GOAL_ATTRACTION",
    "RANGES",
    "RECORD_MODES",
    "REPULSION_MODES",
    "apf_force",
    "APFConfig",
    "APFParams",
    "as_f32",
    "attractive_potential",
    "check_config",
    "check_inputs",
    "check_params",
    "clamped_norm",
    "classic_repulsive",
    "default_params",
    "Env",
    "goal_distance",
    "improved_repulsive",
    "moving_valid",
    "make_env",
    "moving_positions",
    "no_moving",
    "obstacle_distance",
    "potential_force",
    "repulsive_from_distances",
    "Rollout",
    "rollout",
    "total_potential",
    "window_half",
]
