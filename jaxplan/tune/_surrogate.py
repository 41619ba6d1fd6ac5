"""The differentiable surrogate of the rollout that :func:`jaxplan.tune.tune` descends.

The surrogate (:func:`surrogate_rollout`, one map; ``vmap`` over maps). The real rollout
(:mod:`jaxplan.apf`) is a ``while_loop`` with data-dependent termination, an integer
sub-goal index and closed-form forces; none of that has a useful derivative. The surrogate
runs the same dynamics (eq. 15, 21, 25 as read in :mod:`jaxplan.hybrid`) for a fixed
horizon in a ``lax.scan``:

* **differentiated**: the force ``F = -jax.grad(total_potential)`` of
  :mod:`jaxplan.apf` (the potentials written once, with their ``eps`` clamps, so
  every distance is ``>= eps`` and nothing divides by zero), the position after every step
  and every loss term below, with respect to the tuned gains (reverse mode through the whole
  scan, the force's own ``jax.grad`` included: second derivatives of the potential);
* **relaxed** (three temperatures, :class:`SurrogateConfig`):

  - the unit step ``q += step_apf * F / |F|`` becomes ``q += step_apf * F / sqrt(|F|^2 +
    delta^2)`` with ``delta = SurrogateConfig.delta * K`` (``delta = 0.1``, ``K`` the
    geometric mean of the force gains ``k_att, k_rep[, k_att_tra]``; ``F`` is linear in
    them, so like the real unit step the relaxed one depends on their ratios only): a unit
    step wherever ``|F| >> delta`` (almost everywhere: the Table 3 forces are tens to
    thousands, ``delta`` about 1), a gradient step of rate ``step_apf / delta`` near an
    equilibrium, where the real robot jitters;
  - the sub-goal switch ("the current trajectory point is the first one not yet passed
    that lies at least ``rho0_tra`` away") becomes a soft, order-free memory: point ``j``
    counts as passed with weight ``pi_j = max over past steps of sigmoid((rho0_tra -
    d(q, q_j)) / tau_sub)`` (``tau_sub = 0.1`` cell), and the attracting point is the
    expectation ``sum_j p_j q_j`` under ``p_j = (1 - pi_j) * prod_{i<j} pi_i`` (the first
    unpassed point), the last point taking the remaining mass ``prod_{i<last} pi_i``. That
    mass also gates the goal attraction of ``goal_attraction="final"`` (``k_att`` times it,
    instead of ``k_att`` once the index is the last). Unlike the real rule, a point the
    robot came near *before* its turn counts as passed (order-free), and the memory is a
    running max (continuous, differentiable almost everywhere). ``rho0_tra`` is tunable only
    through this relaxation: with the index held as an integer its gradient would be 0 (and
    the relaxation misleads it, so it is held fixed by default);
  - reaching the goal freezes the robot softly: the step is scaled by ``1 - r``, ``r = max
    over past steps of sigmoid((goal_tol - d(q, q_g)) / tau_goal)`` (``tau_goal = 0.025``
    cell), like the real run's stop within ``goal_tol``;
* **held fixed** (not differentiated): the map, the start and the goal, the moving
  obstacles' segments and speeds if given (they move with time as in the real run;
  :func:`jaxplan.tune.tune` gives them only with ``SurrogateConfig.moving``); the trajectory
  points, computed once per map by :func:`jaxplan.hybrid.prepare` with the Table 3 search
  and smoothing parameters (``w``, ``clearance``, ``corner_trim``, ``spacing``); the
  repulsion window (the robot's cell, under ``stop_gradient``, as in the potentials); every
  gain that is not tuned (``goal_tol``, ``eps``, ``stall_ratio``, ``robot_speed``,
  ``step_apf`` unless asked); the horizon; the arrival gate of the length and turning terms
  below (the soft ``r`` at the end of the run, under ``stop_gradient``: arriving is never
  penalised for the length it adds). Nothing stops the surrogate early: no collision or
  stall status, no step cap other than the horizon.

Loss per map (each distance divided by ``L0 = max(d(start, goal), 1)``; weights in
:class:`SurrogateConfig`): the final distance to the goal, the time-averaged distance to the
goal (progress: a stall early in the run costs the rest of the horizon), the excess length
``length - (d(q_0, q_g) - d(q_T, q_g))`` (detours and jitter), the turning
``mean(0.5 * |u_n - u_(n-1)|^2)`` of the smoothed unit steps ``u`` (``1 - cos`` of the
heading change for unit vectors), and a clearance penalty ``mean(relu(margin -
clearance)^2) / margin^2`` (the clearance to the nearest obstacle square, border wall
included, from the same ``eps``-clamped distances), the last two counted until the goal is
reached (weighted by ``1 - r``), and on cost maps (``cost`` given) the excess integrated
cost ``sum_n |q_(n+1) - q_n| * (c(q_(n+1)) - c_min)``, ``c`` the cell costs interpolated
bilinearly between the cell centres (the real metric integrates the piecewise-constant cells,
whose derivative in ``q`` is zero almost everywhere; lethal cells read as the map's largest
finite cost, ``c_min`` its least). In full::

    loss = w_final * final + w_mean * mean + r_T * (w_excess * excess + w_turn * turn
           + w_cost * excess_cost) + w_clear * clearance      (r_T: the arrival gate, held fixed)

The gradient is finite everywhere, including rollouts that collide (inside an obstacle
the clamped distances are constant, the force and its derivatives finite) or stall (the
smoothed norm never divides by less than ``delta``); ``tests/test_tune.py`` checks it, and
checks the derivative of every term against central finite differences of this same
surrogate run in float64 (``SurrogateConfig.dtype``; relative error below ``1e-2`` where the
differences at two step sizes agree, i.e. no kink of a ``min`` / ``max`` / ``clip`` lies
within the step; in practice the errors there are ``1e-6`` or less). The surrogate is
piecewise smooth, not smooth: the square distances' ``clip``, the running maxima and the
clearance ``min`` have kinks, where the gradient is one of the one-sided ones.
"""

from __future__ import annotations

from typing import NamedTuple

from jaxtyping import Array, Bool, Float, Int

from jaxplan import apf
from jaxplan.apf import APFConfig, APFParams


class SurrogateConfig(NamedTuple):
    """Static settings of the surrogate (hashable): horizon, temperatures, loss weights."""

    horizon: int = 400  # scan steps (400 x step 0.05 = 20 cells of travel)
    delta: float = 0.1  # smoothed norm sqrt(|F|^2 + (delta * K)^2), K: geometric mean of the force gains
    tau_sub: float = 0.1  # temperature of the soft sub-goal switch (cells)
    tau_goal: float = 0.025  # temperature of the soft stop at the goal (cells)
    margin: float = 0.25  # clearance below which the penalty starts (cells)
    w_final: float = 1.0  # weight of the final distance to the goal
    w_mean: float = 1.0  # weight of the time-averaged distance to the goal
    w_excess: float = 0.2  # weight of the excess length
    w_turn: float = 0.5  # weight of the turning term
    w_clear: float = 1.0  # weight of the clearance penalty
    w_cost: float = 1.0  # weight of the excess integrated cost (cost maps only)
    dtype: str = "float32"  # arithmetic of the rollout ("float64" under jax.enable_x64: the tests'
    #   finite differences)
    moving: bool = False  # whether the training loss sees the problems' moving obstacles (repulsion
    #   and clearance at each step's time). Off by default: on four 64 x 64 moving-obstacle
    #   families it led to gains that stall in the real planner (the tuning benchmark page)


DEFAULT_SURROGATE = SurrogateConfig()


class SurrogateRollout(NamedTuple):
    """One surrogate rollout (add a leading axis under ``vmap``)."""

    loss: Float[Array, ""]  # (), float32: weighted sum of the terms below
    final_dist: Float[Array, ""]  # (), float32: d(q_T, goal) / L0
    mean_dist: Float[Array, ""]  # (), float32: mean over steps of d(q_n, goal) / L0
    excess_length: Float[Array, ""]  # (), float32: (length - progress) / L0
    turn: Float[Array, ""]  # (), float32: mean 0.5 |u_n - u_(n-1)|^2 before the goal
    clearance: Float[Array, ""]  # (), float32: mean relu(margin - clearance)^2 / margin^2
    excess_cost: Float[Array, ""]  # (), float32: sum |step| * (c(q) - c_min) / L0 (0 without costs)
    reached: Float[Array, ""]  # (), float32: soft "goal reached" in [0, 1]
    path: Float[Array, "S 2"]  # (horizon + 1, 2), float32: positions q_0 .. q_T


def smooth_unit(f: Float[Array, "2"], delta) -> Float[Array, "2"]:
    """``f / sqrt(|f|^2 + delta^2)``, scaled so that huge forces do not overflow.

    >>> import jax.numpy as jnp
    >>> [round(float(x), 4) for x in smooth_unit(jnp.array([3.0, 4.0]), 1e-6)]
    [0.6, 0.8]
    """
    import jax.numpy as jnp

    m = jnp.maximum(jnp.max(jnp.abs(f)), delta)
    g = f / m
    return g / jnp.sqrt(jnp.sum(g * g) + (delta / m) ** 2)


def _clearance(q, occ_pad, k: int, shape, eps, cap: float):
    """Distance from ``q`` to the nearest obstacle square of the window (the border wall of
    ``occ_pad`` included), ``eps``-clamped, at most ``cap``."""
    import jax.numpy as jnp
    from jax import lax

    from jaxplan import grid
    from jaxplan.apf import obstacle_distance

    h, w = shape
    c0 = jnp.clip(grid.cell_of(lax.stop_gradient(q)), 0, jnp.array([h - 1, w - 1]))
    sub = lax.dynamic_slice(occ_pad, (c0[0], c0[1]), (2 * k + 1, 2 * k + 1)).reshape(-1)
    off = jnp.arange(-k, k + 1)
    rr, cc = jnp.meshgrid(c0[0] + off, c0[1] + off, indexing="ij")
    centres = jnp.stack([rr, cc], axis=-1).reshape(-1, 2).astype(jnp.float32)
    d = obstacle_distance(q, centres, eps)
    return jnp.min(jnp.where(sub, d, jnp.float32(cap)))


def smooth_costs(cost: Float[Array, "H W"]):
    """``(read, c_min)``: a cost map with its non-finite (lethal) cells at the largest finite
    cost, and its least cost, as the surrogate's cost term reads them.

    >>> import jax.numpy as jnp
    >>> read, low = smooth_costs(jnp.array([[1.0, 3.0], [jnp.inf, 2.0]]))
    >>> read.tolist(), float(low)
    ([[1.0, 3.0], [3.0, 2.0]], 1.0)
    """
    import jax.numpy as jnp

    fin = jnp.isfinite(cost)
    high = jnp.max(jnp.where(fin, cost, -jnp.inf))
    low = jnp.min(jnp.where(fin, cost, jnp.inf))
    return jnp.where(fin, cost, high), low


def bilinear(c: Float[Array, "H W"], q: Float[Array, "2"]) -> Float[Array, ""]:
    """``c`` interpolated bilinearly at ``q`` between the cell centres (``(row, col)`` integers;
    clamped to the map), differentiable in ``q`` inside each square of four centres.

    >>> import jax.numpy as jnp
    >>> float(bilinear(jnp.array([[0.0, 2.0], [4.0, 6.0]]), jnp.array([0.5, 0.25])))
    2.5
    """
    import jax.numpy as jnp
    from jax import lax

    h, w = c.shape
    qc = jnp.clip(q, 0.0, jnp.array([h - 1, w - 1], q.dtype))
    i0 = jnp.clip(
        jnp.floor(lax.stop_gradient(qc)).astype(jnp.int32), 0, jnp.array([max(h - 2, 0), max(w - 2, 0)])
    )
    i1 = jnp.minimum(i0 + 1, jnp.array([h - 1, w - 1]))
    f = qc - i0.astype(q.dtype)
    top = c[i0[0], i0[1]] * (1 - f[1]) + c[i0[0], i1[1]] * f[1]
    bottom = c[i1[0], i0[1]] * (1 - f[1]) + c[i1[0], i1[1]] * f[1]
    return top * (1 - f[0]) + bottom * f[0]


def surrogate_rollout(
    occ: Bool[Array, "H W"],
    start: Float[Array, "2"],
    goal: Float[Array, "2"],
    params: APFParams,
    traj: Float[Array, "T 2"] | None = None,
    n_traj: Int[Array, ""] | None = None,
    *,
    moving_ends: Float[Array, "M 2 2"] | None = None,
    moving_speed: Float[Array, "M"] | None = None,
    cost: Float[Array, "H W"] | None = None,
    config: APFConfig = apf.DEFAULT_CONFIG,
    surrogate: SurrogateConfig = DEFAULT_SURROGATE,
) -> SurrogateRollout:
    """Fixed-horizon differentiable rollout of the APF (``traj=None``) or the fusion.

    Args:
      occ: ``(H, W)`` bool obstacles.
      start: ``(2,)`` ``(row, col)``.
      goal: ``(2,)`` ``(row, col)``.
      params: :class:`APFParams` (traced; differentiate with respect to any field).
      traj: ``(T, 2)`` trajectory points (fixed, e.g. ``HybridPlan.traj_points``), or ``None``.
      n_traj: ``()`` their count.
      moving_ends: ``(M, 2, 2)`` moving obstacles' segments (fixed), or ``None``: none. They
        move as in the real rollout (time ``step_apf / robot_speed`` per step), repel
        through the same potential and count in the clearance penalty.
      moving_speed: ``(M,)`` their speeds (cells per time unit).
      cost: ``(H, W)`` cell costs (fixed; a cost map, whose lethal cells ``occ`` must hold as
        obstacles), or ``None``: no cost term.
      config: :class:`APFConfig` (static: window, border, repulsion, the eq. 25 options).
      surrogate: :class:`SurrogateConfig` (static: horizon, temperatures, weights).

    Returns:
      :class:`SurrogateRollout` (see the module docstring for what it relaxes).

    Example:
      >>> import jax, jax.numpy as jnp  # doctest: +SLOW
      >>> occ = jnp.zeros((9, 9), bool)
      >>> f = lambda k: surrogate_rollout(occ, jnp.array([4.0, 2.0]), jnp.array([4.0, 6.0]),
      ...     apf.default_params(k_att=k), surrogate=SurrogateConfig(horizon=100)).loss
      >>> bool(jnp.isfinite(jax.grad(f)(20.0)))
      True
    """
    import jax
    import jax.numpy as jnp
    from jax import lax

    from jaxplan.apf import window_half

    sc = surrogate
    occ = jnp.asarray(occ, bool)
    shape = occ.shape
    use_traj = traj is not None
    dt = jnp.dtype(sc.dtype)
    par = APFParams(*(jnp.asarray(v, dt) for v in params))
    q0 = jnp.asarray(start, dt)
    g = jnp.asarray(goal, dt)
    if use_traj:
        traj = jnp.asarray(traj, dt)
        n_traj = jnp.asarray(traj.shape[0] if n_traj is None else n_traj, jnp.int32)
    env = apf.make_env(occ, g, moving_ends, moving_speed, traj=traj, n_traj=n_traj, config=config)
    on_costs = cost is not None
    if on_costs:
        c_read, c_min = smooth_costs(jnp.asarray(cost, dt))
    n_moving = env.moving_ends.shape[0]
    dt_step = par.step_apf / par.robot_speed  # the real rollout's time per step
    k = window_half(config)
    # the smoothing scale follows the gains: F is linear in (k_att, k_rep[, k_att_tra]), so
    # the real unit step depends on their ratios only, and so does the surrogate
    gains = (par.k_att, par.k_rep, par.k_att_tra) if use_traj else (par.k_att, par.k_rep)
    delta = sc.delta * jnp.exp(jnp.mean(jnp.log(jnp.maximum(jnp.stack(gains), 1e-6))))
    d_start = apf.goal_distance(q0, g, par.eps)
    l0 = jnp.maximum(d_start, 1.0)
    final_gated = use_traj and config.goal_attraction == "final"
    if use_traj:
        j = jnp.arange(traj.shape[0])
        inner = j < n_traj - 1  # the last point is never passed
        last = traj[jnp.clip(n_traj - 1, 0, traj.shape[0] - 1)]

    def force(q, t, target, p_last):
        if use_traj:
            e = env._replace(traj=target[None], n_traj=jnp.int32(1))  # index 0 is "the last"
            p = par._replace(k_att=par.k_att * p_last) if final_gated else par
        else:
            e, p = env, par
        return -jax.grad(apf.total_potential)(q, t, jnp.int32(0), e, p, config, shape, use_traj)

    def step(carry, i):
        q, passed, reached, u_prev, acc = carry
        if use_traj:
            d_pts = apf.clamped_norm(q[None] - traj, par.eps)
            near = jax.nn.sigmoid((par.rho0_tra - d_pts) / sc.tau_sub)
            passed = jnp.maximum(passed, jnp.where(inner, near, 1.0))
            incl = jnp.cumprod(passed)
            excl = jnp.concatenate([jnp.ones((1,), dt), incl[:-1]])
            weight = jnp.where(inner, (1.0 - passed) * excl, 0.0)
            p_last = incl[-1]
            target = weight @ traj + p_last * last
        else:
            target, p_last = g, jnp.ones((), dt)
        d_goal = apf.goal_distance(q, g, par.eps)
        reached = jnp.maximum(reached, jax.nn.sigmoid((par.goal_tol - d_goal) / sc.tau_goal))
        live = 1.0 - reached
        t = i.astype(dt) * dt_step
        u = smooth_unit(force(q, t, target, p_last), delta)
        move = live * par.step_apf * u
        clear = _clearance(q, env.occ_pad, k, shape, par.eps, sc.margin)
        if n_moving:
            pos = apf.moving_positions(env.moving_ends, env.moving_speed, t)
            clear = jnp.minimum(clear, jnp.min(apf.obstacle_distance(q, pos, par.eps)))
        gap = jnp.maximum(sc.margin - clear, 0.0) / sc.margin
        terms = jnp.stack(
            [
                apf.clamped_norm(move, 1e-6 * par.step_apf),  # step length
                jnp.where(i > 0, live * 0.5 * jnp.sum((u - u_prev) ** 2), 0.0),  # turning
                live * gap * gap,  # clearance
            ]
        )
        q1 = q + move
        d1 = apf.goal_distance(q1, g, par.eps)
        if on_costs:  # the step's length times the cost above the least, at its end
            terms = jnp.concatenate([terms, (terms[0] * (bilinear(c_read, q1) - c_min))[None]])
        else:
            terms = jnp.concatenate([terms, jnp.zeros((1,), dt)])
        acc = acc + jnp.concatenate([d1[None], terms])
        return (q1, passed, reached, u, acc), q1

    n_pts = traj.shape[0] if use_traj else 1
    u0 = jnp.zeros((2,), dt)
    carry = (q0, jnp.zeros((n_pts,), dt), jnp.zeros((), dt), u0, jnp.zeros((5,), dt))
    (q_t, _, reached, _, acc), qs = lax.scan(step, carry, jnp.arange(sc.horizon))
    n = jnp.asarray(sc.horizon, dt)
    d_final = apf.goal_distance(q_t, g, par.eps)
    final = d_final / l0
    mean = acc[0] / n / l0
    excess = (acc[1] - (d_start - d_final)) / l0
    turn = acc[2] / n
    clear = acc[3] / n
    excess_cost = acc[4] / l0
    done = lax.stop_gradient(reached)  # length, turning and cost count for runs that arrive
    gated = sc.w_excess * excess + sc.w_turn * turn
    if on_costs:
        gated = gated + sc.w_cost * excess_cost
    loss = sc.w_final * final + sc.w_mean * mean + done * gated + sc.w_clear * clear
    path = jnp.concatenate([q0[None], qs], axis=0)
    return SurrogateRollout(loss, final, mean, excess, turn, clear, excess_cost, reached, path)


def surrogate_batch(
    params: APFParams,
    occ: Bool[Array, "N H W"],
    start: Float[Array, "N 2"],
    goal: Float[Array, "N 2"],
    traj: Float[Array, "N T 2"] | None = None,
    n_traj: Int[Array, "N"] | None = None,
    *,
    moving_ends: Float[Array, "N M 2 2"] | None = None,
    moving_speed: Float[Array, "N M"] | None = None,
    cost: Float[Array, "N H W"] | None = None,
    config: APFConfig = apf.DEFAULT_CONFIG,
    surrogate: SurrogateConfig = DEFAULT_SURROGATE,
) -> SurrogateRollout:
    """:func:`surrogate_rollout` of N problems with one set of gains (fields ``(N,)``);
    ``traj=None``: plain APF; ``moving_ends=None``: no moving obstacles; ``cost=None``: binary
    maps (else the maps' cell costs, whose lethal cells become obstacles of ``occ``)."""
    import jax
    import jax.numpy as jnp

    from jaxplan import grid

    kw = dict(config=config, surrogate=surrogate)
    n = occ.shape[0]
    plain = traj is None
    if moving_ends is None:
        moving_ends, moving_speed = jnp.zeros((n, 0, 2, 2), jnp.float32), jnp.zeros((n, 0), jnp.float32)
    on_costs = cost is not None
    if on_costs:
        occ = jax.vmap(grid.cost_obstacles)(occ, cost)
    else:
        cost = jnp.zeros((n, 0, 0), jnp.float32)
    if plain:
        traj, n_traj = jnp.zeros((n, 1, 2), jnp.float32), jnp.ones((n,), jnp.int32)

    def one(o, s, g, t, nt, me, ms, c):
        t, nt = (None, None) if plain else (t, nt)
        return surrogate_rollout(
            o, s, g, params, t, nt, moving_ends=me, moving_speed=ms, cost=c if on_costs else None, **kw
        )

    return jax.vmap(one)(occ, start, goal, traj, n_traj, moving_ends, moving_speed, cost)


__all__ = [
    "SurrogateConfig",
    "SurrogateRollout",
    "bilinear",
    "smooth_costs",
    "smooth_unit",
    "surrogate_rollout",
    "surrogate_batch",
]
