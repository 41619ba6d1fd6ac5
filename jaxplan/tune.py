"""Gradient-based tuning of the APF and fusion gains with optax (``jaxplan tune``).

What it does. A grid sweep of five gains at four values costs ``4^5 = 1024`` rollouts per
map; here the gains (by default ``k_att``, ``k_rep``, ``rho0``, ``k_att_tra`` for the fusion,
the first three for APF alone; ``rho0_tra`` and ``step_apf`` on request, see
:data:`DEFAULT_TUNED`) are tuned by gradient descent on a *differentiable surrogate* of the
rollout's outcome, averaged over minibatches of random maps, and the best iterate is picked
by the *real* planner's success rate on held-out validation maps.

The surrogate (:func:`surrogate_rollout`, one map; ``vmap`` over maps). The real rollout
(:mod:`jaxplan.apf.engine`) is a ``while_loop`` with data-dependent termination, an integer
sub-goal index and closed-form forces; none of that has a useful derivative. The surrogate
runs the same dynamics (eq. 15, 21, 25 as read in :mod:`jaxplan.hybrid`) for a fixed
horizon in a ``lax.scan``:

* **differentiated**: the force ``F = -jax.grad(total_potential)`` of
  :mod:`jaxplan.apf.potentials` (the potentials written once, with their ``eps`` clamps, so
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
* **held fixed** (not differentiated): the map, the start and the goal; the trajectory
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
reached (weighted by ``1 - r``). In full::

    loss = w_final * final + w_mean * mean + r_T * (w_excess * excess + w_turn * turn)
           + w_clear * clearance            (r_T: the arrival gate, held fixed)

The gradient is finite everywhere, including rollouts that collide (inside an obstacle
the clamped distances are constant, the force and its derivatives finite) or stall (the
smoothed norm never divides by less than ``delta``); ``tests/test_tune.py`` checks it, and
checks the derivative of every term against central finite differences of this same
surrogate run in float64 (``SurrogateConfig.dtype``; relative error below ``1e-2`` where the
differences at two step sizes agree, i.e. no kink of a ``min`` / ``max`` / ``clip`` lies
within the step; in practice the errors there are ``1e-6`` or less). The surrogate is
piecewise smooth, not smooth: the square distances' ``clip``, the running maxima and the
clearance ``min`` have kinks, where the gradient is one of the one-sided ones.

Parametrisation (:class:`Space`). Positive gains are optimised as logarithms; ``rho0`` as
``rho0 = rho0_min + (rho0_max - rho0_min) * sigmoid(u)``, so it stays in ``(rho0_min,
APFConfig.rho0_max)``, inside the repulsion window (``rho0 = rho0_max`` itself, Table 3's
2.0, is not reachable: the start moves to 98 % of the range, 1.965).

The loop (:func:`tune`): Adam (optax) with a warm-up + cosine learning-rate schedule and
global-norm gradient clipping, minibatches drawn from the training maps, every
``eval_every`` steps the real planner (``jax.jit(jax.vmap(follow))`` on the stored plans, i.e.
exactly :func:`jaxplan.hybrid.hybrid_plan`'s rollout) on the validation maps; the best
validation iterate (success rate, then shorter mean length) is kept and the loop stops after
``patience`` evaluations without improvement. Every rollout is counted: one surrogate
rollout per map of a minibatch, one real rollout per validation map and evaluation.

Maps. Train, validation and test maps are disjoint index ranges (:data:`SPLIT_OFFSETS`) of
the sweep runner's draw (:func:`jaxplan.sweep.problems_for`: map ``i`` from
``fold_in(key(seed), i)``, any of its generators), so the grid baseline
(:func:`grid_baseline`, :func:`jaxplan.sweep.run_sweep` over the first training maps) and
the tuner see the same maps, and the test maps are never seen by either.

JAX adaptation: one compiled training step (fixed minibatch size, trajectory points trimmed
to the longest of the training set), one compiled evaluation (problems in fixed-size chunks,
the last padded), one compiled preparation (same), and the grid sweep's compiled chunk.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time
from typing import NamedTuple

import numpy as np
from jaxtyping import Array, Bool, Float, Int

from jaxplan import apf, hybrid, metrics
from jaxplan.apf.params import APFConfig, APFParams
from jaxplan.status import Status

TUNABLE = ("k_att", "k_rep", "rho0", "k_att_tra", "rho0_tra", "step_apf")
"""Gains the surrogate can tune (all are APFParams fields)."""
DEFAULT_TUNED = {
    "hybrid": ("k_att", "k_rep", "rho0", "k_att_tra"),
    "apf": ("k_att", "k_rep", "rho0"),
}
"""What is tuned by default, per planner (APF alone has no trajectory points). ``rho0_tra`` is
held at Table 3's 1.0 unless asked (``--tune``): its gradient exists only through the
order-free soft sub-goal switch, which rewards a longer look-ahead than the real index rule
tolerates; tuning it sent it to 1.6-2.9 and the held-out success to 0.52 (25 % density) and
0.95 (traps), against 1.00 and 1.00 with it held (the gain tuning benchmark page)."""
PLANNERS = tuple(DEFAULT_TUNED)
"""The planners ``jaxplan tune`` tunes."""
GENERATORS = ("clutter", "traps", "rectangles", "rooms", "maze", "mixture")
"""Map generators (the sweep runner's: "clutter" is uniform at ``density``, the others are
:data:`jaxplan.maps.structured.GENERATORS`, e.g. "traps" for concave traps)."""
SPLIT_OFFSETS = {"train": 0, "val": 1_000_000, "test": 2_000_000}
"""Map ``i`` of a split is map ``offset + i`` of the sweep runner's draw
``fold_in(key(seed), .)``; train maps start at 0, so a sweep of ``n`` maps with the same seed
runs the first ``n`` of them."""
GRID = {
    "hybrid": {
        "k_att": [10.0, 20.0, 40.0, 80.0],
        "k_rep": [2.5, 5.0, 10.0, 20.0],
        "rho0": [0.5, 1.0, 1.5, 2.0],
        "k_att_tra": [1.5, 3.0, 6.0, 12.0],
        "rho0_tra": [0.5, 1.0, 1.5, 2.0],
    },
    "apf": {
        "k_att": [10.0, 20.0, 40.0, 80.0],
        "k_rep": [2.5, 5.0, 10.0, 20.0],
        "rho0": [0.5, 1.0, 1.5, 2.0],
    },
}
"""The default grid of the baseline sweep, per planner: 4 values per tuned gain (4^5 = 1024
cells for the fusion, 4^3 = 64 for APF), factor-2 steps around Table 3 (k_rep toward the
smaller values that the project's earlier sweep, figures/apf_sweep_summary.md, found best;
rho0 within the window rho0_max = 2)."""
#: HybridParams fields of the search and smoothing stage (held at Table 3's values)
PLAN_FIELDS = ("w", "clearance", "corner_trim", "spacing")
#: problems per compiled call of the preparation and of the real evaluation
CHUNK = 128


# --------------------------------------------------------------------------------------
# Configuration
# --------------------------------------------------------------------------------------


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
    dtype: str = "float32"  # arithmetic of the rollout ("float64" under jax.enable_x64: the tests'
    #   finite differences)


DEFAULT_SURROGATE = SurrogateConfig()


class Space(NamedTuple):
    """Which gains are tuned and how they map to unconstrained numbers (static)."""

    names: tuple[str, ...] = DEFAULT_TUNED["hybrid"]  # tuned APFParams fields
    rho0_min: float = 0.25  # lower end of rho0 (the upper one is APFConfig.rho0_max)
    rho0_max: float = 2.0  # = APFConfig.rho0_max of the runs


#: fraction of the rho0 range where a start at the upper bound (Table 3's rho0 = rho0_max) begins
RHO0_START_FRACTION = 0.98


class TuneSettings(NamedTuple):
    """Everything a tuning run depends on (plain Python values, saved in ``params.json``)."""

    planner: str = "hybrid"  # "hybrid" or "apf"
    generator: str = "clutter"  # map generator (GENERATORS)
    generator_params: dict = {}  # its keyword arguments (as the sweep's --generator-params)
    size: int = 20  # maps are size x size
    density: float = 0.15  # obstacle probability per cell
    seed: int = 0  # root seed: train, validation and test maps and the minibatches derive from it
    n_train: int = 256  # training maps drawn (the unsolvable ones are dropped)
    n_val: int = 128  # validation maps drawn (real planner, early stopping)
    batch: int = 16  # maps per gradient step
    steps: int = 150  # gradient steps at most
    lr: float = 0.1  # peak learning rate (in log-gain units)
    warmup: int = 10  # linear warm-up steps
    end_lr: float = 0.05  # final learning rate as a fraction of lr (cosine decay)
    clip: float = 1.0  # global gradient-norm clip
    eval_every: int = 10  # gradient steps between two validation evaluations
    patience: int = 5  # evaluations without improvement before stopping
    tuned: tuple[str, ...] = ()  # tuned gains (empty: DEFAULT_TUNED[planner])
    rho0_min: float = 0.25  # Space.rho0_min
    max_steps: int = 1500  # step cap of the real rollouts (the sweep runner's default)
    surrogate: SurrogateConfig = DEFAULT_SURROGATE

    def names(self) -> tuple[str, ...]:
        return tuple(self.tuned) if self.tuned else DEFAULT_TUNED[self.planner]

    def to_json(self) -> dict:
        d = self._asdict()
        d["tuned"] = list(self.names())
        d["surrogate"] = self.surrogate._asdict()
        d["generator_params"] = dict(self.generator_params)
        return d


DEFAULT_SETTINGS = TuneSettings()


def check_settings(s: TuneSettings) -> None:
    """Raise ``ValueError`` naming the first unusable setting."""

    def integer(name, lo):
        v = getattr(s, name)
        if not isinstance(v, int) or isinstance(v, bool) or v < lo:
            raise ValueError(f"{name} must be an integer >= {lo}, got {v!r}")

    def number(name, lo, hi=math.inf, lo_ok=False):
        v = getattr(s, name)
        ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
        ok = ok and (v >= lo if lo_ok else v > lo) and v <= hi
        if not ok:
            rng = f"{'>=' if lo_ok else '>'} {lo:g}" + (f" and <= {hi:g}" if hi < math.inf else "")
            raise ValueError(f"{name} must be a finite number {rng}, got {v!r}")

    if s.planner not in PLANNERS:
        raise ValueError(f"planner must be one of {', '.join(PLANNERS)}, got {s.planner!r}")
    if s.generator not in GENERATORS:
        raise ValueError(f"generator must be one of {', '.join(GENERATORS)}, got {s.generator!r}")
    integer("size", 4)
    number("density", 0.0, 0.6, lo_ok=True)
    from jaxplan.sweep.runner import check_generator

    check_generator(sweep_spec(s, 1))  # names and values of generator_params, as the sweep does
    integer("seed", 0)
    integer("n_train", 1)
    integer("n_val", 1)
    integer("batch", 1)
    integer("steps", 0)
    number("lr", 0.0)
    integer("warmup", 0)
    number("end_lr", 0.0, 1.0, lo_ok=True)
    number("clip", 0.0)
    integer("eval_every", 1)
    integer("patience", 1)
    number("rho0_min", 0.0, 2.0)
    integer("max_steps", 1)
    names = s.names()
    if not names or len(set(names)) != len(names):
        raise ValueError(f"tuned must name distinct gains of {', '.join(TUNABLE)}, got {list(names)}")
    for n in names:
        if n not in TUNABLE:
            raise ValueError(f"tuned gain {n!r} is not one of {', '.join(TUNABLE)}")
        if s.planner == "apf" and n in ("k_att_tra", "rho0_tra"):
            raise ValueError(f"{n} has no effect on the apf planner (no trajectory points)")
    if s.batch > s.n_train:
        raise ValueError(f"batch ({s.batch}) must not exceed the training maps ({s.n_train})")
    sc = s.surrogate
    if not (isinstance(sc.horizon, int) and sc.horizon >= 1):
        raise ValueError(f"horizon must be an integer >= 1, got {sc.horizon!r}")
    if sc.dtype not in ("float32", "float64"):
        raise ValueError(f"surrogate dtype must be float32 or float64, got {sc.dtype!r}")
    for name in ("delta", "tau_sub", "tau_goal", "margin"):
        v = getattr(sc, name)
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise ValueError(f"surrogate {name} must be a finite number > 0, got {v!r}")
    for name in ("w_final", "w_mean", "w_excess", "w_turn", "w_clear"):
        v = getattr(sc, name)
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
            raise ValueError(f"surrogate weight {name} must be a finite number >= 0, got {v!r}")


def hybrid_config(settings: TuneSettings) -> hybrid.HybridConfig:
    """The planner configuration of the real rollouts (the sweep runner's: no recorded
    trajectory, ``max_steps`` cap, default window ``rho0_max = 2``)."""
    return hybrid.HybridConfig(apf=APFConfig(max_steps=settings.max_steps, record="none"))


def space_of(settings: TuneSettings, config: APFConfig) -> Space:
    return Space(settings.names(), float(settings.rho0_min), float(config.rho0_max))


# --------------------------------------------------------------------------------------
# Parametrisation
# --------------------------------------------------------------------------------------


def to_raw(params: APFParams, space: Space) -> dict:
    """Unconstrained values of the tuned gains (log, or the rho0 logit); the inverse of
    :func:`from_raw`. A ``rho0`` at or beyond the range's ends starts at 98 % / 2 % of it.

    >>> raw = to_raw(apf.default_params(), Space(("k_rep", "rho0")))
    >>> round(float(from_raw(raw, apf.default_params(), Space(("k_rep", "rho0"))).rho0), 3)
    1.965
    """
    import jax.numpy as jnp

    raw = {}
    for n in space.names:
        v = float(np.asarray(getattr(params, n)))
        if n == "rho0":
            f = (v - space.rho0_min) / (space.rho0_max - space.rho0_min)
            f = min(max(f, 1.0 - RHO0_START_FRACTION), RHO0_START_FRACTION)
            raw[n] = jnp.float32(math.log(f / (1.0 - f)))
        else:
            if not v > 0:
                raise ValueError(f"{n} must be > 0 to be tuned in log space, got {v!r}")
            raw[n] = jnp.float32(math.log(v))
    return raw


def from_raw(raw: dict, base: APFParams, space: Space) -> APFParams:
    """``base`` with the tuned gains replaced by their values from ``raw`` (traceable)."""
    import jax
    import jax.numpy as jnp

    vals = {}
    for n in space.names:
        if n == "rho0":
            vals[n] = space.rho0_min + (space.rho0_max - space.rho0_min) * jax.nn.sigmoid(raw[n])
        else:
            vals[n] = jnp.exp(raw[n])
    return apf.params.as_f32(base)._replace(**vals)


# --------------------------------------------------------------------------------------
# The surrogate
# --------------------------------------------------------------------------------------


class SurrogateRollout(NamedTuple):
    """One surrogate rollout (add a leading axis under ``vmap``)."""

    loss: Float[Array, ""]  # (), float32: weighted sum of the terms below
    final_dist: Float[Array, ""]  # (), float32: d(q_T, goal) / L0
    mean_dist: Float[Array, ""]  # (), float32: mean over steps of d(q_n, goal) / L0
    excess_length: Float[Array, ""]  # (), float32: (length - progress) / L0
    turn: Float[Array, ""]  # (), float32: mean 0.5 |u_n - u_(n-1)|^2 before the goal
    clearance: Float[Array, ""]  # (), float32: mean relu(margin - clearance)^2 / margin^2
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
    from jaxplan.apf.potentials import obstacle_distance

    h, w = shape
    c0 = jnp.clip(grid.cell_of(lax.stop_gradient(q)), 0, jnp.array([h - 1, w - 1]))
    sub = lax.dynamic_slice(occ_pad, (c0[0], c0[1]), (2 * k + 1, 2 * k + 1)).reshape(-1)
    off = jnp.arange(-k, k + 1)
    rr, cc = jnp.meshgrid(c0[0] + off, c0[1] + off, indexing="ij")
    centres = jnp.stack([rr, cc], axis=-1).reshape(-1, 2).astype(jnp.float32)
    d = obstacle_distance(q, centres, eps)
    return jnp.min(jnp.where(sub, d, jnp.float32(cap)))


def surrogate_rollout(
    occ: Bool[Array, "H W"],
    start: Float[Array, "2"],
    goal: Float[Array, "2"],
    params: APFParams,
    traj: Float[Array, "T 2"] | None = None,
    n_traj: Int[Array, ""] | None = None,
    *,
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
      config: :class:`APFConfig` (static: window, border, repulsion, the eq. 25 options).
      surrogate: :class:`SurrogateConfig` (static: horizon, temperatures, weights).

    Returns:
      :class:`SurrogateRollout` (see the module docstring for what it relaxes).

    Example:
      >>> import jax, jax.numpy as jnp
      >>> occ = jnp.zeros((9, 9), bool)
      >>> f = lambda k: surrogate_rollout(occ, jnp.array([4.0, 2.0]), jnp.array([4.0, 6.0]),
      ...     apf.default_params(k_att=k), surrogate=SurrogateConfig(horizon=100)).loss
      >>> bool(jnp.isfinite(jax.grad(f)(20.0)))
      True
    """
    import jax
    import jax.numpy as jnp
    from jax import lax

    from jaxplan.apf import potentials as pot
    from jaxplan.apf.params import window_half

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
    env = pot.make_env(occ, g, traj=traj, n_traj=n_traj, config=config)
    k = window_half(config)
    # the smoothing scale follows the gains: F is linear in (k_att, k_rep[, k_att_tra]), so
    # the real unit step depends on their ratios only, and so does the surrogate
    gains = (par.k_att, par.k_rep, par.k_att_tra) if use_traj else (par.k_att, par.k_rep)
    delta = sc.delta * jnp.exp(jnp.mean(jnp.log(jnp.maximum(jnp.stack(gains), 1e-6))))
    d_start = pot.goal_distance(q0, g, par.eps)
    l0 = jnp.maximum(d_start, 1.0)
    final_gated = use_traj and config.goal_attraction == "final"
    if use_traj:
        j = jnp.arange(traj.shape[0])
        inner = j < n_traj - 1  # the last point is never passed
        last = traj[jnp.clip(n_traj - 1, 0, traj.shape[0] - 1)]

    def force(q, target, p_last):
        if use_traj:
            e = env._replace(traj=target[None], n_traj=jnp.int32(1))  # index 0 is "the last"
            p = par._replace(k_att=par.k_att * p_last) if final_gated else par
        else:
            e, p = env, par
        return -jax.grad(pot.total_potential)(
            q, jnp.zeros((), dt), jnp.int32(0), e, p, config, shape, use_traj
        )

    def step(carry, i):
        q, passed, reached, u_prev, acc = carry
        if use_traj:
            d_pts = pot.clamped_norm(q[None] - traj, par.eps)
            near = jax.nn.sigmoid((par.rho0_tra - d_pts) / sc.tau_sub)
            passed = jnp.maximum(passed, jnp.where(inner, near, 1.0))
            incl = jnp.cumprod(passed)
            excl = jnp.concatenate([jnp.ones((1,), dt), incl[:-1]])
            weight = jnp.where(inner, (1.0 - passed) * excl, 0.0)
            p_last = incl[-1]
            target = weight @ traj + p_last * last
        else:
            target, p_last = g, jnp.ones((), dt)
        d_goal = pot.goal_distance(q, g, par.eps)
        reached = jnp.maximum(reached, jax.nn.sigmoid((par.goal_tol - d_goal) / sc.tau_goal))
        live = 1.0 - reached
        u = smooth_unit(force(q, target, p_last), delta)
        move = live * par.step_apf * u
        clear = _clearance(q, env.occ_pad, k, shape, par.eps, sc.margin)
        gap = jnp.maximum(sc.margin - clear, 0.0) / sc.margin
        terms = jnp.stack(
            [
                pot.clamped_norm(move, 1e-6 * par.step_apf),  # step length
                jnp.where(i > 0, live * 0.5 * jnp.sum((u - u_prev) ** 2), 0.0),  # turning
                live * gap * gap,  # clearance
            ]
        )
        q1 = q + move
        d1 = pot.goal_distance(q1, g, par.eps)
        acc = acc + jnp.concatenate([d1[None], terms])
        return (q1, passed, reached, u, acc), q1

    n_pts = traj.shape[0] if use_traj else 1
    u0 = jnp.zeros((2,), dt)
    carry = (q0, jnp.zeros((n_pts,), dt), jnp.zeros((), dt), u0, jnp.zeros((4,), dt))
    (q_t, _, reached, _, acc), qs = lax.scan(step, carry, jnp.arange(sc.horizon))
    n = jnp.asarray(sc.horizon, dt)
    d_final = pot.goal_distance(q_t, g, par.eps)
    final = d_final / l0
    mean = acc[0] / n / l0
    excess = (acc[1] - (d_start - d_final)) / l0
    turn = acc[2] / n
    clear = acc[3] / n
    done = lax.stop_gradient(reached)  # length and turning count for runs that arrive
    loss = (
        sc.w_final * final
        + sc.w_mean * mean
        + done * (sc.w_excess * excess + sc.w_turn * turn)
        + sc.w_clear * clear
    )
    path = jnp.concatenate([q0[None], qs], axis=0)
    return SurrogateRollout(loss, final, mean, excess, turn, clear, reached, path)


def surrogate_batch(
    params: APFParams,
    occ: Bool[Array, "N H W"],
    start: Float[Array, "N 2"],
    goal: Float[Array, "N 2"],
    traj: Float[Array, "N T 2"] | None = None,
    n_traj: Int[Array, "N"] | None = None,
    *,
    config: APFConfig = apf.DEFAULT_CONFIG,
    surrogate: SurrogateConfig = DEFAULT_SURROGATE,
) -> SurrogateRollout:
    """:func:`surrogate_rollout` of N problems with one set of gains (fields ``(N,)``);
    ``traj=None``: plain APF."""
    import jax

    kw = dict(config=config, surrogate=surrogate)
    if traj is None:
        return jax.vmap(lambda o, s, g: surrogate_rollout(o, s, g, params, **kw))(occ, start, goal)
    return jax.vmap(lambda o, s, g, t, n: surrogate_rollout(o, s, g, params, t, n, **kw))(
        occ, start, goal, traj, n_traj
    )


# --------------------------------------------------------------------------------------
# Problems: random maps with their (fixed) trajectory points
# --------------------------------------------------------------------------------------


class Problems(NamedTuple):
    """Solvable random problems and their search / smoothing stage (leading axis N)."""

    occ: Bool[Array, "N H W"]  # (N, H, W), bool: obstacles
    start: Int[Array, "N 2"]  # (N, 2), int32: (row, col)
    goal: Int[Array, "N 2"]  # (N, 2), int32
    plan: hybrid.HybridPlan  # every field with a leading N: A*, pruning, smoothing, trajectory
    traj: Float[Array, "N T 2"]  # (N, T, 2), float32: trajectory points trimmed to the longest
    index: Int[Array, "N"]  # (N,), int32: map index in the sweep runner's draw (SPLIT_OFFSETS)


def _take(problems: Problems, idx) -> Problems:
    import jax

    return jax.tree.map(lambda x: x[idx], problems)


def _chunks(n: int):
    """``(lo, hi, idx)`` per chunk of ``c`` problems (``CHUNK``, or the power of two >= ``n``
    if fewer: one compilation for every ``n >= CHUNK``); ``idx`` pads the last chunk with its
    last row."""
    c = min(CHUNK, max(8, 1 << max(n - 1, 0).bit_length()))
    for lo in range(0, n, c):
        hi = min(lo + c, n)
        yield lo, hi, np.minimum(np.arange(lo, lo + c), hi - 1)


_JIT_CACHE: dict = {}


def _cached(name, config, build):
    """One jitted function per (name, static config): a run compiles each once."""
    key = (name, config)
    if key not in _JIT_CACHE:
        _JIT_CACHE[key] = build()
    return _JIT_CACHE[key]


def sweep_spec(settings: TuneSettings, n_maps: int, params: dict | None = None):
    """The :class:`jaxplan.sweep.SweepSpec` whose maps are the run's (same seed, generator,
    size and density; the fusion / APF kind of the planner, its rollout cap): with ``params``
    the grid of the baseline sweep, whose ``n_maps`` maps are the first training maps."""
    from jaxplan.sweep.runner import SweepSpec

    return SweepSpec(
        kind=settings.planner,
        n_maps=int(n_maps),
        size=settings.size,
        density=float(settings.density),
        seed=settings.seed,
        params=params if params is not None else {"k_att": [20.0]},
        static={"max_steps": settings.max_steps},
        generator=settings.generator,
        generator_params=settings.generator_params,
    )


def make_problems(settings: TuneSettings, split: str, n: int, *, config=None) -> Problems:
    """Draw the ``n`` maps of ``split`` ("train", "val" or "test": maps ``SPLIT_OFFSETS[split]
    + i`` of the sweep runner's draw, :func:`jaxplan.sweep.problems_for`), run
    :func:`jaxplan.hybrid.prepare` (Table 3 search and smoothing) on each, and keep those
    whose search found a path and whose start is not the goal (the others cannot be reached
    by any gain; success rates are over the kept ones).

    >>> s = TuneSettings(size=10, density=0.15)
    >>> pb = make_problems(s, "val", 8)
    >>> pb.occ.shape[1:], bool((pb.plan.search_status == 0).all()), int(pb.index[0]) >= 10**6
    ((10, 10), True, True)
    """
    import jax
    import jax.numpy as jnp

    from jaxplan.sweep.runner import problems_for

    if split not in SPLIT_OFFSETS:
        raise ValueError(f"split must be one of {', '.join(SPLIT_OFFSETS)}, got {split!r}")
    size, density = settings.size, settings.density
    drawn = SPLIT_OFFSETS[split] + np.arange(n)
    config = hybrid_config(settings) if config is None else config
    occ, start, goal = problems_for(sweep_spec(settings, n), drawn)
    base = hybrid.default_params()
    prep = _cached(
        "prepare",
        (config, size),
        lambda: jax.jit(
            jax.vmap(lambda o, s, g, p: hybrid.prepare(o, s, g, p, config=config), (0, 0, 0, None))
        ),
    )
    parts = []
    for lo, hi, idx in _chunks(n):
        out = prep(occ[idx], start[idx], goal[idx], base)
        parts.append(jax.tree.map(lambda x, m=hi - lo: x[:m], out))
    plan = jax.tree.map(lambda *xs: jnp.concatenate(xs), *parts)
    keep = (plan.search_status == Status.OK) & ~plan.traj_overflow & (plan.n_traj >= 2)
    keep = np.nonzero(np.asarray(keep & jnp.any(start != goal, axis=-1)))[0]
    if keep.size == 0:
        raise ValueError(
            f"none of the {n} {split} problems drawn is solvable ({settings.generator}, size {size}, "
            f"density {density})"
        )
    n_pts = int(np.asarray(plan.n_traj)[keep].max())
    t_cap = min(-(-n_pts // 8) * 8, plan.traj_points.shape[1])
    plan = jax.tree.map(lambda x: x[keep], plan)
    return Problems(
        occ=occ[keep],
        start=start[keep],
        goal=goal[keep],
        plan=plan,
        traj=plan.traj_points[:, :t_cap],
        index=jnp.asarray(drawn[keep], jnp.int32),
    )


# --------------------------------------------------------------------------------------
# The real planner: evaluation with the non-smooth metrics
# --------------------------------------------------------------------------------------

#: metrics of :func:`evaluate`, each ``(N,)``
EVAL_FIELDS = ("status", "steps", "length", "turn_angle", "n_turns", "min_clear_static", "traj_length")


def evaluate(
    problems: Problems, params: APFParams, *, planner: str = "hybrid", config=None
) -> dict[str, np.ndarray]:
    """The real planner on every problem: ``jax.jit(jax.vmap(follow))`` on the stored plans
    (the rollout of :func:`jaxplan.hybrid.hybrid_plan`, bit for bit) or ``apf_plan``.

    Returns NumPy arrays ``(N,)``: ``status`` (:class:`jaxplan.Status`), ``steps``,
    ``length``, ``turn_angle`` (radians), ``n_turns``, ``min_clear_static`` and the plan's
    ``traj_length``. Problems run in chunks of ``CHUNK`` (one compilation for any N).
    """
    import jax

    if planner not in PLANNERS:
        raise ValueError(f"planner must be one of {', '.join(PLANNERS)}, got {planner!r}")
    config = hybrid.HybridConfig(apf=APFConfig(record="none")) if config is None else config
    apf.params.check_params(params, config.apf)

    def build():
        def one(o, s, g, pl, p):
            if planner == "hybrid":
                ro = hybrid.follow(o, s, g, pl, p, config=config)
                status = hybrid.plan_status(pl, ro.status)
            else:
                ro = hybrid.apf_plan(o, s, g, p, config=config)
                status = ro.status
            return dict(
                status=status,
                steps=ro.steps,
                length=ro.length,
                turn_angle=ro.turn_angle,
                n_turns=ro.n_turns,
                min_clear_static=ro.min_clear_static,
                traj_length=pl.traj_length,
            )

        return jax.jit(jax.vmap(one, in_axes=(0, 0, 0, 0, None)))

    fn = _cached(f"eval-{planner}", config, build)
    p = apf.params.as_f32(params)
    n = problems.occ.shape[0]
    parts = []
    for lo, hi, idx in _chunks(n):
        pb = _take(problems, idx)
        out = fn(pb.occ, pb.start, pb.goal, pb.plan, p)
        parts.append({k: np.asarray(v)[: hi - lo] for k, v in out.items()})
    return {k: np.concatenate([q[k] for q in parts]) for k in EVAL_FIELDS}


def summarize(ev: dict, among=None) -> dict:
    """Success rate (with its Wilson 95 % interval), outcome counts and the mean length,
    turning angle, turns and clearance of the successful runs (``among``: a boolean mask of
    the problems to average over, e.g. those every compared method solved)."""
    st = np.asarray(ev["status"])
    ok = st == Status.OK
    n, k = int(st.size), int(ok.sum())
    lo, hi = metrics.wilson_interval(k, n)
    sel = ok if among is None else ok & np.asarray(among)

    def mean(name):
        v = np.asarray(ev[name], np.float64)[sel]
        return float(v.mean()) if v.size else float("nan")

    ratio = np.asarray(ev["length"], np.float64)[sel] / np.maximum(np.asarray(ev["traj_length"])[sel], 1e-9)
    return dict(
        n=n,
        success=k,
        rate=k / n if n else float("nan"),
        ci95=[lo, hi],
        collisions=int((st == Status.COLLISION).sum()),
        stalled=int((st == Status.STALLED).sum()),
        out_of_steps=int((st == Status.OUT_OF_STEPS).sum()),
        averaged_over=int(sel.sum()),
        length=mean("length"),
        length_ratio=float(ratio.mean()) if ratio.size else float("nan"),
        turn_angle=mean("turn_angle"),
        n_turns=mean("n_turns"),
        min_clear_static=mean("min_clear_static"),
        steps=mean("steps"),
    )


# --------------------------------------------------------------------------------------
# The optax loop
# --------------------------------------------------------------------------------------


class TuneResult(NamedTuple):
    """What :func:`tune` returns."""

    params: APFParams  # best validation iterate, every field a float32 scalar
    initial: APFParams  # the start (Table 3 unless given)
    best_step: int  # gradient steps taken before the best iterate
    steps_run: int  # gradient steps taken
    stopped_early: bool  # patience ran out before settings.steps
    history: dict  # "loss" (per step), "grad_norm", "lr"; per evaluation "eval_step",
    #   "val_rate", "val_length" and the gains
    rollouts: dict  # "surrogate" (minibatch rollouts), "validation" (real), "total"
    skipped: int  # steps whose gradient was not finite (update skipped; expected 0)
    wall_s: float  # seconds, compilation included
    n_train: int  # training problems (solvable ones)
    n_val: int  # validation problems (solvable ones)
    interrupted: bool  # stopped by Ctrl-C (KeyboardInterrupt): the best iterate validated so far


def make_optimizer(settings: TuneSettings):
    """Adam under a warm-up + cosine schedule, after global-norm clipping; returns
    ``(optimizer, schedule)``."""
    import optax

    total = max(settings.steps, settings.warmup + 1)
    schedule = optax.warmup_cosine_decay_schedule(
        init_value=settings.lr * 0.1,
        peak_value=settings.lr,
        warmup_steps=settings.warmup,
        decay_steps=total,
        end_value=settings.lr * settings.end_lr,
    )
    opt = optax.chain(optax.clip_by_global_norm(settings.clip), optax.adam(schedule))
    return opt, schedule


def _better(rate, length, best) -> bool:
    """Higher validation success, or the same and a mean length shorter by 0.1 %."""
    if best is None:
        return True
    b_rate, b_len = best
    if rate > b_rate + 1e-12:
        return True
    return abs(rate - b_rate) <= 1e-12 and np.isfinite(length) and length < b_len * (1 - 1e-3)


def tune(
    key: Array,
    train: Problems,
    val: Problems,
    settings: TuneSettings = DEFAULT_SETTINGS,
    *,
    base: APFParams | None = None,
    progress: bool = True,
) -> TuneResult:
    """Tune the gains of ``settings.names()`` on ``train``, early-stopped on ``val``.

    Args:
      key: PRNG key of the minibatches (step ``i`` draws from ``fold_in(key, i)``).
      train: the training problems (:func:`make_problems`).
      val: the validation problems, a disjoint draw.
      settings: :class:`TuneSettings` (validated first).
      base: starting gains (default: Table 3, :func:`jaxplan.apf.default_params`).
      progress: a tqdm bar with the loss and the validation success.

    Returns:
      :class:`TuneResult`; ``params`` is the iterate with the best validation success.
    """
    import jax
    import jax.numpy as jnp
    import optax

    from jaxplan._progress import bar as tqdm

    check_settings(settings)
    t0 = time.perf_counter()
    config = hybrid_config(settings)
    acfg = config.apf
    space = space_of(settings, acfg)
    base = apf.default_params() if base is None else apf.params.as_f32(base)
    raw = to_raw(base, space)
    initial = from_raw(raw, base, space)
    opt, schedule = make_optimizer(settings)
    opt_state = opt.init(raw)
    n_train = int(train.occ.shape[0])
    if settings.batch > n_train:
        raise ValueError(f"batch ({settings.batch}) exceeds the {n_train} solvable training problems")
    data = (train.occ, train.start, train.goal, train.traj, train.plan.n_traj)
    use_traj = settings.planner == "hybrid"

    def loss_fn(raw, occ, start, goal, traj, n_traj):
        p = from_raw(raw, base, space)
        out = surrogate_batch(
            p,
            occ,
            start,
            goal,
            traj if use_traj else None,
            n_traj if use_traj else None,
            config=acfg,
            surrogate=settings.surrogate,
        )
        return jnp.mean(out.loss)

    @jax.jit
    def train_step(raw, opt_state, k, occ, start, goal, traj, n_traj):
        idx = jax.random.choice(k, occ.shape[0], (settings.batch,), replace=False)
        batch = (occ[idx], start[idx], goal[idx], traj[idx], n_traj[idx])
        loss, grads = jax.value_and_grad(loss_fn)(raw, *batch)
        norm = optax.tree.norm(grads)
        finite = jnp.isfinite(norm) & jnp.isfinite(loss)
        updates, new_state = opt.update(grads, opt_state, raw)
        new_raw = optax.apply_updates(raw, updates)
        keep = lambda new, old: jax.tree.map(lambda a, b: jnp.where(finite, a, b), new, old)  # noqa: E731
        return keep(new_raw, raw), keep(new_state, opt_state), loss, norm, finite

    hist: dict = {"loss": [], "grad_norm": [], "lr": [], "eval_step": [], "val_rate": [], "val_length": []}
    for n in space.names:
        hist[n] = []
    best, best_raw, best_step, since, skipped, evals = None, raw, 0, 0, 0, 0
    stopped = False
    bar = tqdm(total=settings.steps, disable=not progress, desc=f"tune {settings.planner}", unit="step")

    def validate(raw, step):
        nonlocal best, best_raw, best_step, since, evals
        p = from_raw(raw, base, space)
        ev = evaluate(val, p, planner=settings.planner, config=config)
        s = summarize(ev)
        evals += 1
        hist["eval_step"].append(step)
        hist["val_rate"].append(s["rate"])
        hist["val_length"].append(s["length"])
        for n in space.names:
            hist[n].append(float(getattr(p, n)))
        if _better(s["rate"], s["length"], best):
            best, best_raw, best_step, since = (s["rate"], s["length"]), raw, step, 0
        else:
            since += 1
        bar.set_postfix(val=f"{s['rate']:.3f}", best=f"{best[0]:.3f}@{best_step}")

    step, interrupted = 0, False
    try:
        validate(raw, 0)
        while step < settings.steps:
            k = jax.random.fold_in(key, step)
            new_raw, new_state, loss, norm, finite = train_step(raw, opt_state, k, *data)
            raw, opt_state = new_raw, new_state  # both or neither (an interrupt in between)
            hist["loss"].append(float(loss))
            hist["grad_norm"].append(float(norm))
            hist["lr"].append(float(schedule(step)))
            skipped += int(not bool(finite))
            step += 1
            bar.update(1)
            bar.set_postfix(loss=f"{float(loss):.4f}", best=f"{best[0]:.3f}@{best_step}", refresh=False)
            if step % settings.eval_every == 0 or step == settings.steps:
                validate(raw, step)
                if since >= settings.patience:
                    stopped = step < settings.steps
                    break
    except KeyboardInterrupt:
        if best is None:  # nothing validated yet: nothing usable to return
            bar.close()
            raise
        interrupted = True
        hist["loss"] = hist["loss"][:step]  # a step interrupted after its loss was kept
        hist["grad_norm"], hist["lr"] = hist["grad_norm"][:step], hist["lr"][:step]
    bar.close()
    n_val = int(val.occ.shape[0])
    rollouts = {"surrogate": step * settings.batch, "validation": evals * n_val}
    rollouts["total"] = rollouts["surrogate"] + rollouts["validation"]
    final = jax.tree.map(lambda x: jnp.asarray(x, jnp.float32), from_raw(best_raw, base, space))
    return TuneResult(
        params=final,
        initial=initial,
        best_step=best_step,
        steps_run=step,
        stopped_early=stopped,
        history=hist,
        rollouts=rollouts,
        skipped=skipped,
        wall_s=time.perf_counter() - t0,
        n_train=n_train,
        n_val=n_val,
        interrupted=interrupted,
    )


# --------------------------------------------------------------------------------------
# Saving, the learning curve, a whole run
# --------------------------------------------------------------------------------------


def versions() -> dict:
    """Versions of the packages a result depends on."""
    from importlib import metadata

    import jax
    import optax

    import jaxplan

    return {
        "jaxplan": jaxplan.__version__,
        "jax": jax.__version__,
        "jaxlib": metadata.version("jaxlib"),
        "optax": optax.__version__,
        "numpy": np.__version__,
        "python": platform.python_version(),
        "backend": jax.default_backend(),
    }


def params_doc(result: TuneResult, settings: TuneSettings, extra: dict | None = None) -> dict:
    """The content of ``params.json``: the tuned values keyed by the ``APFParams`` field
    names (every field: the tuned ones and those held fixed), the fixed ``HybridParams``
    search and smoothing values, the configuration, the run's numbers and the versions."""
    p = result.params
    opt_name = "adam"
    doc = {
        "planner": settings.planner,
        "params": {n: float(getattr(p, n)) for n in APFParams._fields},
        "tuned": list(settings.names()),
        "initial": {n: float(getattr(result.initial, n)) for n in settings.names()},
        "hybrid": {n: float(getattr(hybrid.default_params(), n)) for n in PLAN_FIELDS},
        "config": {
            **settings.to_json(),
            "optimizer": {
                "name": opt_name,
                "schedule": "warmup_cosine_decay",
                "lr": settings.lr,
                "warmup": settings.warmup,
                "end_lr": settings.lr * settings.end_lr,
                "clip_global_norm": settings.clip,
            },
            "apf_config": {k: v for k, v in hybrid_config(settings).apf._asdict().items()},
            "rho0_range": [settings.rho0_min, hybrid_config(settings).apf.rho0_max],
            "map_seeds": {
                split: f"maps {off} + i of the sweep runner's draw, fold_in(key({settings.seed}), {off} + i)"
                for split, off in SPLIT_OFFSETS.items()
            }
            | {"minibatches": f"fold_in(fold_in(key({settings.seed}), 2**31), step)"},
        },
        "result": {
            "best_step": result.best_step,
            "steps_run": result.steps_run,
            "stopped_early": result.stopped_early,
            "val_rate": result.history["val_rate"][result.history["eval_step"].index(result.best_step)],
            "n_train": result.n_train,
            "n_val": result.n_val,
            "rollouts": result.rollouts,
            "skipped_steps": result.skipped,
            "wall_s": result.wall_s,
            "interrupted": result.interrupted,
        },
        "history": result.history,  # the learning curve's data
        "versions": versions(),
    }
    if extra:
        doc.update(extra)
    return doc


def save_params(path: str, doc: dict) -> None:
    """Write ``doc`` (from :func:`params_doc`) as JSON (atomic rename)."""
    tmp = path + ".tmp"
    with open(tmp, "w") as fh:
        json.dump(doc, fh, indent=1, default=_json_default)
        fh.write("\n")
    os.replace(tmp, path)


def _json_default(x):
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.floating,)):
        return float(x)
    if isinstance(x, np.ndarray):
        return x.tolist()
    if hasattr(x, "_asdict"):
        return x._asdict()
    raise TypeError(f"not JSON serialisable: {type(x).__name__}")


def load_params(path: str) -> tuple[hybrid.HybridParams, dict]:
    """Read ``params.json``: the :class:`jaxplan.hybrid.HybridParams` it describes (its
    ``apf`` field holds the tuned gains) and the whole document."""
    with open(path) as fh:
        doc = json.load(fh)
    values = doc["params"]
    unknown = sorted(set(values) - set(APFParams._fields))
    if unknown:
        raise ValueError(f"{path}: unknown APFParams fields {unknown}")
    p = hybrid.default_params()
    top = {k: v for k, v in doc.get("hybrid", {}).items() if k in hybrid.HybridParams._fields}
    import jax.numpy as jnp

    return p._replace(apf=apf.default_params(**values), **{k: jnp.float32(v) for k, v in top.items()}), doc


def plot_curve(ax, history: dict, best_step: int | None = None):
    """Draw the learning curve on ``ax``: surrogate training loss per step (and its running
    mean) on the left axis, validation success rate of the real planner on the right."""
    loss = np.asarray(history["loss"], np.float64)
    steps = np.arange(1, loss.size + 1)
    ax.plot(steps, loss, color="#9ca3af", lw=0.8, label="train loss (minibatch)")
    if loss.size:
        w = max(1, min(10, loss.size // 5))
        smooth = np.convolve(loss, np.ones(w) / w, mode="valid")
        ax.plot(steps[w - 1 :], smooth, color="#1d4ed8", lw=1.6, label=f"train loss ({w}-step mean)")
    ax.set_xlabel("gradient step")
    ax.set_ylabel("surrogate loss")
    ax2 = ax.twinx()
    ax2.plot(
        history["eval_step"], history["val_rate"], "o-", color="#d62828", ms=3.5, label="validation success"
    )
    if best_step is not None:
        ax2.axvline(best_step, color="#d62828", ls=":", lw=1.0, label=f"best (step {best_step})")
    ax2.set_ylabel("validation success rate (real planner)")
    ax2.set_ylim(0.0, 1.02)
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, fontsize=7, loc="center right")
    return ax2


def save_curve(out_dir: str, history: dict, best_step: int | None = None, name: str = "learning_curve"):
    """The learning curve as ``name.png`` and ``name.pdf`` under ``out_dir``."""
    from jaxplan import plot

    fig, (ax,) = plot.new_figure(1, size=4.2)
    fig.set_size_inches(6.4, 4.0)
    plot_curve(ax, history, best_step)
    ax.set_title("gain tuning: surrogate loss and real validation success", fontsize=9)
    return plot.save(fig, out_dir, name)


def problem_sets(settings: TuneSettings, n_test: int = 0):
    """Train, validation (and test, if ``n_test``) problems of a run and the minibatch key.

    The three splits are disjoint ranges of the sweep runner's map draw (``SPLIT_OFFSETS``:
    train maps ``0 ..``, validation ``10^6 ..``, test ``2 * 10^6 ..``, map ``i`` from
    ``fold_in(key(seed), i)``); the minibatches come from ``fold_in(key(seed), 2^31)``.
    """
    import jax

    config = hybrid_config(settings)
    train = make_problems(settings, "train", settings.n_train, config=config)
    val = make_problems(settings, "val", settings.n_val, config=config)
    test = make_problems(settings, "test", n_test, config=config) if n_test else None
    return train, val, test, jax.random.fold_in(jax.random.key(settings.seed), 2**31)


def fmt_rate(s: dict) -> str:
    lo, hi = s["ci95"]
    return f"{s['rate']:.3f} [{lo:.3f}, {hi:.3f}] ({s['success']}/{s['n']})"


def grid_baseline(
    settings: TuneSettings,
    train: Problems,
    out_dir: str,
    *,
    grid: dict | None = None,
    n_maps: int = 128,
    progress: bool = True,
) -> dict:
    """The best cell of a grid sweep of the tuned gains on the first ``n_maps`` training maps.

    Runs :func:`jaxplan.sweep.run_sweep` (the project's sweep runner: same maps, planner,
    rollout cap and configuration as the tuning run; resumable in ``out_dir``) over ``grid``
    (default :data:`GRID` of the planner) and picks the cell with the most successes on the
    solvable maps among them (ties: the shorter mean length of its successes).

    Returns a dict: ``params`` (the best cell as :class:`APFParams`), ``cell`` (its values),
    ``rate`` (its in-sample success rate), ``n_maps`` (solvable grid maps), ``combos``,
    ``rollouts`` (solvable maps x combinations), ``runs`` (all the sweep ran, unsolvable
    maps included: those end at step 0), ``wall_s`` (compilation included).
    """
    from jaxplan.sweep.runner import run_sweep

    grid = GRID[settings.planner] if grid is None else grid
    spec = sweep_spec(settings, n_maps, {k: [float(v) for v in vs] for k, vs in grid.items()})
    t0 = time.perf_counter()
    res = run_sweep(spec, out_dir, progress=progress)
    wall = time.perf_counter() - t0
    if not res["complete"]:
        raise RuntimeError(f"grid sweep in {out_dir} is incomplete (missing chunks {res['missing']})")
    combos = res["combos"]
    solvable = np.isin(res["map_index"], np.asarray(train.index))
    ok = (res["status"] == Status.OK)[solvable]  # (maps, combos)
    length = np.where(ok, res["length"][solvable], 0.0).sum(0) / np.maximum(ok.sum(0), 1)
    order = sorted(range(len(combos)), key=lambda c: (-int(ok[:, c].sum()), float(length[c])))
    best = order[0]
    cell = {k: float(v) for k, v in combos[best].items()}
    n_ok = int(solvable.sum())
    return dict(
        params=apf.default_params(**cell),
        cell=cell,
        rate=float(ok[:, best].mean()) if n_ok else float("nan"),
        n_maps=n_ok,
        combos=len(combos),
        grid=grid,
        rollouts=n_ok * len(combos),
        runs=int(res["status"].size),
        wall_s=wall,
    )


def compare(test: Problems, methods: dict, settings: TuneSettings) -> dict:
    """The real planner on the held-out ``test`` problems with each method's gains
    (``methods``: name -> :class:`APFParams`): :func:`summarize` per method, over all the
    problems and (``common``) the means over the problems every method solved."""
    config = hybrid_config(settings)
    evs = {k: evaluate(test, p, planner=settings.planner, config=config) for k, p in methods.items()}
    both = np.ones(test.occ.shape[0], bool)
    for ev in evs.values():
        both &= ev["status"] == Status.OK
    out = {
        "summary": {k: summarize(v) for k, v in evs.items()},
        "common": {k: summarize(v, among=both) for k, v in evs.items()},
        "n_common": int(both.sum()),
        "status": {k: v["status"] for k, v in evs.items()},
    }
    if "tuned" in evs and "grid_best" in evs:  # the two tuned methods, head to head
        pair = (evs["tuned"]["status"] == Status.OK) & (evs["grid_best"]["status"] == Status.OK)
        out["pair"] = {k: summarize(evs[k], among=pair) for k in ("tuned", "grid_best")}
        out["n_pair"] = int(pair.sum())
    return out


def _summary_lines(settings, result, doc) -> list[str]:
    """``summary.md`` of a run (what :func:`run` knows so far)."""
    gen = settings.generator + (
        f" {json.dumps(settings.generator_params)}" if settings.generator_params else ""
    )
    dens = f", density {settings.density}" if settings.generator in ("clutter", "mixture") else ""
    r = doc["result"]
    lines = [
        f"# jaxplan tune: {settings.planner} on {settings.size} x {settings.size} {gen} maps{dens}",
        "",
        f"- training problems {result.n_train}, validation {result.n_val}; {result.steps_run} gradient "
        f"steps of {settings.batch} maps (best at {result.best_step}"
        f"{', stopped early' if result.stopped_early else ''}"
        f"{', interrupted' if result.interrupted else ''}), {result.wall_s:.1f} s",
        f"- rollouts spent: {result.rollouts['surrogate']} surrogate + {result.rollouts['validation']} "
        f"real (validation) = {result.rollouts['total']}",
        "- tuned: " + ", ".join(f"{n} {float(getattr(result.params, n)):.4g}" for n in settings.names()),
        f"- validation success of the tuned gains: {r['val_rate']:.3f}",
    ]
    if "grid" in doc:
        g = doc["grid"]
        lines += [
            f"- grid sweep: {g['combos']} cells x {g['n_maps']} solvable training maps = {g['rollouts']} "
            f"rollouts ({g['wall_s']:.1f} s); best cell "
            + ", ".join(f"{k} {v:g}" for k, v in g["cell"].items())
            + f" (in-sample success {g['rate']:.3f})",
        ]
    if "test" in doc:
        t = doc["test"]
        lines += [
            "",
            f"Held-out test maps (never used in training, validation or the grid): {t['n']} solvable of "
            f"{t['n_drawn']} drawn; real planner, max_steps {settings.max_steps}. Success rate with its "
            f"Wilson 95 % interval; length, length / trajectory length, turning angle and clearance "
            f"averaged over the {t['n_common']} problems every method solved.",
            "",
            "| gains | success [95 % CI] | collisions | stalled | out of steps | length | length / traj "
            "| turning (rad) | min clearance | rollouts spent |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        for k, s in t["summary"].items():
            c = t["common"][k]
            lines.append(
                f"| {k} | {fmt_rate(s)} | {s['collisions']} | {s['stalled']} | {s['out_of_steps']} | "
                f"{c['length']:.2f} | {c['length_ratio']:.3f} | {c['turn_angle']:.2f} | "
                f"{c['min_clear_static']:.2f} | {t['rollouts'][k]} |"
            )
        if "pair" in t:
            lines += [
                "",
                f"Tuned against the best grid cell on the {t['n_pair']} problems both solved:",
                "",
                "| gains | length | length / traj | turning (rad) | turns | min clearance | steps |",
                "|---|---|---|---|---|---|---|",
            ]
            for k, c in t["pair"].items():
                lines.append(
                    f"| {k} | {c['length']:.2f} | {c['length_ratio']:.3f} | {c['turn_angle']:.2f} | "
                    f"{c['n_turns']:.1f} | {c['min_clear_static']:.2f} | {c['steps']:.0f} |"
                )
    if "interrupted" in doc:
        lines += ["", f"Interrupted (Ctrl-C) during {doc['interrupted']}: the results above are partial."]
    return lines


def _write_outputs(out_dir, settings, result, extra) -> tuple[dict, list[str]]:
    doc = params_doc(result, settings, extra)
    path = os.path.join(out_dir, "params.json")
    save_params(path, doc)
    summary = os.path.join(out_dir, "summary.md")
    with open(summary + ".tmp", "w") as fh:
        fh.write("\n".join(_summary_lines(settings, result, doc)) + "\n")
    os.replace(summary + ".tmp", summary)
    return doc, [path, summary]


def run(
    settings: TuneSettings,
    out_dir: str,
    *,
    n_test: int = 512,
    grid_maps: int = 128,
    grid: dict | None = None,
    progress: bool = True,
) -> dict:
    """A whole tuning run, writing under ``out_dir`` as it goes.

    1. the train / validation / test problems (:func:`problem_sets`);
    2. :func:`tune`, then ``params.json``, ``summary.md`` and ``learning_curve.png/.pdf``;
    3. (``grid_maps > 0``) the grid baseline (:func:`grid_baseline`, sweep folder
       ``out_dir/grid_sweep``);
    4. (``n_test > 0``) :func:`compare` on the held-out test maps: tuned, Table 3 and the
       best grid cell; ``params.json`` and ``summary.md`` are rewritten after 3 and 4.

    Ctrl-C (``KeyboardInterrupt``) during 2 keeps the best iterate validated so far and
    writes the files (marked ``"interrupted"``); during 3 or 4 the files of 2 stay. In both
    cases ``KeyboardInterrupt`` then propagates, with ``.partial`` set to the returned dict.

    Returns ``{"result": TuneResult, "doc": params.json content, "files": [...]}``.
    """
    check_settings(settings)
    for name, v in (("n_test", n_test), ("grid_maps", grid_maps)):
        if not isinstance(v, int) or v < 0:
            raise ValueError(f"{name} must be an integer >= 0, got {v!r}")
    if grid is not None:
        from jaxplan.sweep.kinds import check_spec

        check_spec(settings.planner, grid, {"max_steps": settings.max_steps})
    os.makedirs(out_dir, exist_ok=True)
    t0 = time.perf_counter()
    train, val, test, key = problem_sets(settings, n_test)
    extra: dict = {"timing": {"problems_s": time.perf_counter() - t0}}
    result = tune(key, train, val, settings, progress=progress)
    extra["timing"]["tune_s"] = result.wall_s
    figs = save_curve(out_dir, result.history, result.best_step)
    if result.interrupted:
        extra["interrupted"] = "tuning"
    doc, files = _write_outputs(out_dir, settings, result, extra)
    out = {"result": result, "doc": doc, "files": [*files, *figs]}
    if result.interrupted:
        err = KeyboardInterrupt()
        err.partial = out
        raise err
    try:
        methods = {"tuned": result.params, "table3": apf.default_params()}
        rollouts = {"tuned": result.rollouts["total"], "table3": 0}
        if grid_maps:
            g = grid_baseline(
                settings,
                train,
                os.path.join(out_dir, "grid_sweep"),
                grid=grid,
                n_maps=grid_maps,
                progress=progress,
            )
            extra["grid"] = {k: v for k, v in g.items() if k != "params"}
            extra["timing"]["grid_s"] = g["wall_s"]
            methods["grid_best"] = g["params"]
            rollouts["grid_best"] = g["rollouts"]
            doc, files = _write_outputs(out_dir, settings, result, extra)
        if test is not None:
            t1 = time.perf_counter()
            cmp = compare(test, methods, settings)
            extra["test"] = {
                "n_drawn": n_test,
                "n": int(test.occ.shape[0]),
                "n_common": cmp["n_common"],
                "summary": cmp["summary"],
                "common": cmp["common"],
                **({"pair": cmp["pair"], "n_pair": cmp["n_pair"]} if "pair" in cmp else {}),
                "rollouts": rollouts,
                "gains": {k: {n: float(getattr(p, n)) for n in settings.names()} for k, p in methods.items()},
            }
            extra["timing"]["test_s"] = time.perf_counter() - t1
            doc, files = _write_outputs(out_dir, settings, result, extra)
    except KeyboardInterrupt as err:
        extra["interrupted"] = "the evaluation (grid sweep or test maps)"
        doc, files = _write_outputs(out_dir, settings, result, extra)
        err.partial = {"result": result, "doc": doc, "files": [*files, *figs]}
        raise
    return {"result": result, "doc": doc, "files": [*files, *figs]}


# --------------------------------------------------------------------------------------
# Command line: jaxplan tune
# --------------------------------------------------------------------------------------


class _Parser(argparse.ArgumentParser):
    """argparse that reports one line and exits 2 (no usage dump)."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    d = DEFAULT_SETTINGS
    ap = _Parser(
        prog="jaxplan tune",
        description="Tune the APF / fusion gains by gradient descent on a differentiable surrogate "
        "(optax), early-stopped on the real planner's success on validation maps.",
    )
    ap.add_argument(
        "--out", required=True, help="output folder: params.json, learning_curve.png/.pdf, summary.md"
    )
    ap.add_argument("--planner", default=d.planner, help="hybrid (default) or apf")
    ap.add_argument(
        "--generator",
        default=d.generator,
        help="map generator (the sweep's): clutter (uniform at --density, default) or traps (concave "
        "U / C / L traps), rectangles, rooms, maze, mixture",
    )
    ap.add_argument(
        "--generator-params",
        default=None,
        help='JSON keyword arguments of the generator, e.g. {"n": 4, "min_sep": 8}',
    )
    ap.add_argument("--size", type=int, default=d.size, help="maps are SIZE x SIZE (default 20)")
    ap.add_argument("--density", type=float, default=d.density, help="obstacle probability (default 0.15)")
    ap.add_argument("--maps", type=int, default=d.n_train, help="training maps drawn (default 256)")
    ap.add_argument("--val-maps", type=int, default=d.n_val, help="validation maps drawn (default 128)")
    ap.add_argument("--test-maps", type=int, default=512, help="held-out test maps drawn (0: no test)")
    ap.add_argument(
        "--grid-maps",
        type=int,
        default=128,
        help="training maps of the grid-sweep baseline (4 values per tuned gain; 0: no grid)",
    )
    ap.add_argument("--steps", type=int, default=d.steps, help="gradient steps at most (default 150)")
    ap.add_argument("--batch", type=int, default=d.batch, help="maps per gradient step (default 16)")
    ap.add_argument("--lr", type=float, default=d.lr, help="peak Adam learning rate (default 0.1)")
    ap.add_argument("--warmup", type=int, default=d.warmup, help="warm-up steps (default 10)")
    ap.add_argument("--clip", type=float, default=d.clip, help="global gradient-norm clip (default 1)")
    ap.add_argument("--eval-every", type=int, default=d.eval_every, help="steps between validations")
    ap.add_argument("--patience", type=int, default=d.patience, help="validations without improvement")
    ap.add_argument("--horizon", type=int, default=d.surrogate.horizon, help="surrogate steps (default 400)")
    ap.add_argument("--max-steps", type=int, default=d.max_steps, help="real rollout cap (default 1500)")
    ap.add_argument("--tune", default=None, help="comma-separated gains to tune (default: the planner's)")
    ap.add_argument(
        "--grid-param",
        action="append",
        default=None,
        metavar="NAME=V1,V2,...",
        help="values of one gain in the grid baseline (repeatable; replaces the default grid, "
        "4 values per tuned gain)",
    )
    ap.add_argument("--seed", type=int, default=d.seed, help="root seed (default 0)")
    ap.add_argument("--no-progress", action="store_true")
    return ap


#: settings fields -> the options that set them (for error messages)
_OPTIONS = {
    "planner": "--planner",
    "generator_params": "--generator-params",
    "generator": "--generator",
    "size": "--size",
    "density": "--density",
    "n_train": "--maps",
    "n_val": "--val-maps",
    "steps": "--steps",
    "batch": "--batch",
    "lr": "--lr",
    "warmup": "--warmup",
    "clip": "--clip",
    "eval_every": "--eval-every",
    "patience": "--patience",
    "horizon": "--horizon",
    "max_steps": "--max-steps",
    "tuned": "--tune",
    "tuned gain": "--tune: gain",
    "seed": "--seed",
}


def settings_from_args(ap: argparse.ArgumentParser, args) -> TuneSettings:
    tuned = () if args.tune is None else tuple(t.strip() for t in args.tune.split(",") if t.strip())
    if args.tune is not None and not tuned:
        ap.error("--tune needs at least one gain")
    gen_params = {}
    if args.generator_params is not None:
        try:
            gen_params = json.loads(args.generator_params)
        except json.JSONDecodeError as e:
            ap.error(f"--generator-params is not valid JSON: {e}")
    s = TuneSettings(
        planner=args.planner,
        generator=args.generator,
        generator_params=gen_params,
        size=args.size,
        density=args.density,
        seed=args.seed,
        n_train=args.maps,
        n_val=args.val_maps,
        batch=args.batch,
        steps=args.steps,
        lr=args.lr,
        warmup=args.warmup,
        clip=args.clip,
        eval_every=args.eval_every,
        patience=args.patience,
        tuned=tuned,
        max_steps=args.max_steps,
        surrogate=DEFAULT_SURROGATE._replace(horizon=args.horizon),
    )
    try:
        check_settings(s)
    except ValueError as e:
        text = str(e)
        for field in sorted(_OPTIONS, key=len, reverse=True):
            if text.startswith(field + " "):
                text = _OPTIONS[field] + text[len(field) :]
                break
        ap.error(text)
    if args.test_maps < 0:
        ap.error(f"--test-maps must be an integer >= 0, got {args.test_maps}")
    if args.grid_maps < 0:
        ap.error(f"--grid-maps must be an integer >= 0, got {args.grid_maps}")
    if os.path.exists(args.out) and not os.path.isdir(args.out):
        ap.error(f"--out {args.out!r} exists and is not a folder")
    return s


def grid_from_args(ap: argparse.ArgumentParser, args, settings: TuneSettings) -> dict | None:
    """The grid of ``--grid-param NAME=V1,V2`` options (None: the default :data:`GRID`)."""
    if not args.grid_param:
        return None
    grid = {}
    for item in args.grid_param:
        name, sep, values = item.partition("=")
        name = name.strip()
        if not sep or not name:
            ap.error(f"--grid-param {item!r}: expected NAME=V1,V2,...")
        try:
            grid[name] = [float(v) for v in values.split(",") if v.strip()]
        except ValueError:
            ap.error(f"--grid-param {item!r}: values must be numbers")
    from jaxplan.sweep.kinds import check_spec

    try:
        check_spec(settings.planner, grid, {"max_steps": settings.max_steps})
    except ValueError as e:
        ap.error(f"--grid-param: {e}")
    return grid


def main(argv=None) -> int:
    """``jaxplan tune``: returns the exit status (0 done, 2 bad option, 130 interrupted)."""
    ap = build_parser()
    args = ap.parse_args(argv)
    settings = settings_from_args(ap, args)
    grid = grid_from_args(ap, args, settings)
    try:
        out = run(
            settings,
            args.out,
            n_test=args.test_maps,
            grid_maps=args.grid_maps,
            grid=grid,
            progress=not args.no_progress,
        )
    except KeyboardInterrupt as e:
        part = getattr(e, "partial", None)
        if part is None:
            print("\ninterrupted before the first validation: nothing written", file=sys.stderr)
        else:
            r = part["doc"]["result"]
            print(
                f"\ninterrupted: wrote the best gains validated so far (step {r['best_step']}, validation "
                f"success {r['val_rate']:.3f}) to " + ", ".join(part["files"]),
                file=sys.stderr,
            )
        return 130
    except ValueError as e:
        ap.error(str(e))
    doc = out["doc"]
    tuned = ", ".join(f"{n}={doc['params'][n]:.4g}" for n in doc["tuned"])
    r = doc["result"]
    print(
        f"tuned {tuned} (step {r['best_step']} of {r['steps_run']}, validation success "
        f"{r['val_rate']:.3f}, {r['rollouts']['total']} rollouts, {r['wall_s']:.1f} s)"
    )
    if "grid" in doc:
        g = doc["grid"]
        print(
            f"grid: best of {g['combos']} cells on {g['n_maps']} maps, {g['rollouts']} rollouts, {g['wall_s']:.1f} s"
        )
    if "test" in doc:
        t = doc["test"]
        for k, s in t["summary"].items():
            print(f"test {k}: success {fmt_rate(s)}, {t['rollouts'][k]} rollouts")
    print("wrote " + ", ".join(out["files"]))
    return 0


__all__ = [
    "DEFAULT_TUNED",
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
    "from_raw",
    "load_params",
    "main",
    "make_optimizer",
    "make_problems",
    "params_doc",
    "plot_curve",
    "problem_sets",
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
]
