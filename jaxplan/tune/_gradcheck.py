"""The surrogate's gradient against central differences of the smoothed *real* objective.

What is compared (:func:`gradient_check`). The tuner descends the surrogate loss
(:mod:`jaxplan.tune`) in the unconstrained coordinates ``u`` of the tuned gains
(:class:`jaxplan.tune.Space`: logarithms, the ``rho0`` logit). The quantity it
should improve is the real planner's outcome, which is piecewise constant in the gains
(a success, a stall, a collision). Its gradient is zero almost everywhere, so it is smoothed
first: for a real objective ``J`` (per problem, averaged over the problem set)

    J_sigma(u) = E_eps J(u + sigma * eps),   eps ~ N(0, I)

estimated with ``n_smooth`` fixed draws of ``eps`` (common random numbers: the same draws at
every point, so a difference measures the move, not the sampling noise). Its gradient is
taken by central differences along each tuned coordinate, ``(J_sigma(u + h e_i) -
J_sigma(u - h e_i)) / 2h``. Two real objectives:

* ``"failure"``: ``1 - success`` of the real rollout (:class:`jaxplan.Status` ``OK``);
* ``"distance"``: the real rollout's final distance to the goal over the start's
  ``max(d(start, goal), 1)`` (0 on arrival up to ``goal_tol``; a stall or a collision keeps
  the distance where it stopped).

The report: both gradients per gain, their cosine, the gains where the signs agree, and
a descent test: the smoothed real objectives after a step of length ``h`` along minus each
normalised gradient (does following the surrogate's direction improve the real outcome as
much as following the finite-difference one?).

JAX adaptation: every displaced point (``2k + 1`` points for ``k`` tuned gains, plus the two
descent points) times every smoothing draw is one :class:`APFParams` batch; the real rollouts
of all of them on all problems are one ``jax.jit(jax.vmap(jax.vmap(follow)))`` call (maps x
gain sets fold into one batch of the rollout engine); the surrogate gradient is one
``jax.grad`` of the training loss (:func:`jaxplan.tune.surrogate_batch`).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from jaxtyping import Array

from jaxplan import apf
from jaxplan.apf import APFParams
from jaxplan.status import Status
from jaxplan.tune._evaluation import real_rollout
from jaxplan.tune._problems import Problems
from jaxplan.tune._settings import TuneSettings, from_raw, hybrid_config, space_of, to_raw
from jaxplan.tune._surrogate import surrogate_batch

OBJECTIVES = ("failure", "distance")
"""The real objectives of :func:`gradient_check` (see the module docstring)."""


def real_objectives(problems: Problems, params: APFParams, settings: TuneSettings) -> dict:
    """The real planner on every problem with each of ``P`` gain sets (``params``: every field
    ``(P,)``): ``{"failure": (P, N), "distance": (P, N)}`` as NumPy arrays (one compiled call)."""
    import jax
    import jax.numpy as jnp

    config = hybrid_config(settings)
    planner = settings.planner

    def one(o, s, g, pl, me, ms, p):
        ro, status = real_rollout(o, s, g, pl, me, ms, p, planner=planner, config=config)
        gf = g.astype(jnp.float32)
        l0 = jnp.maximum(jnp.linalg.norm(s.astype(jnp.float32) - gf), 1.0)
        d = jnp.linalg.norm(ro.final - gf) / l0
        return (status != Status.OK).astype(jnp.float32), jnp.where(status == Status.OK, 0.0, d)

    over_params = jax.vmap(one, in_axes=(None, None, None, None, None, None, 0))
    fn = jax.jit(jax.vmap(over_params, in_axes=(0, 0, 0, 0, 0, 0, None)))
    pb = problems
    fail, dist = fn(pb.occ, pb.start, pb.goal, pb.plan, pb.moving_ends, pb.moving_speed, params)
    return {"failure": np.asarray(fail).T, "distance": np.asarray(dist).T}


def surrogate_gradient(
    problems: Problems, settings: TuneSettings, base: APFParams
) -> tuple[float, np.ndarray]:
    """The mean surrogate loss over ``problems`` and its gradient with respect to the
    unconstrained coordinates of the tuned gains (``(k,)``, in ``settings.names()`` order)."""
    import jax
    import jax.numpy as jnp

    acfg = hybrid_config(settings).apf
    space = space_of(settings, acfg)
    raw = to_raw(base, space)
    use_traj = settings.planner == "hybrid"

    def loss(r):
        out = surrogate_batch(
            from_raw(r, base, space),
            problems.occ,
            problems.start,
            problems.goal,
            problems.traj if use_traj else None,
            problems.plan.n_traj if use_traj else None,
            moving_ends=problems.moving_ends if settings.surrogate.moving else None,
            moving_speed=problems.moving_speed if settings.surrogate.moving else None,
            config=acfg,
            surrogate=settings.surrogate,
        )
        return jnp.mean(out.loss)

    val, g = jax.jit(jax.value_and_grad(loss))(raw)
    return float(val), np.asarray([float(g[n]) for n in space.names])


def _cosine(a: np.ndarray, b: np.ndarray) -> float:
    na, nb = float(np.linalg.norm(a)), float(np.linalg.norm(b))
    return float(a @ b / (na * nb)) if na > 0 and nb > 0 else float("nan")


def smoothed_differences(
    objective: Callable[[np.ndarray], dict], u0: np.ndarray, eps: np.ndarray, h: float, direction: np.ndarray
) -> dict:
    """Central differences of ``J_sigma(u) = mean_s J(u + eps_s)`` at ``u0`` and the descent test.

    Args:
      objective: ``f(points (Q, k)) -> {name: (Q,)}``, the real objectives (one batch).
      u0: ``(k,)`` the point.
      eps: ``(S, k)`` the smoothing draws (already scaled by sigma), common to every point.
      h: the difference step, and the descent step.
      direction: ``(k,)`` the gradient to compare (the surrogate's).

    Returns:
      Per objective ``value``, ``fd``, ``cosine``, ``sign_agree``, ``descent_surrogate`` and
      ``descent_fd`` (see :func:`gradient_check`).

    Example (a quadratic: the smoothed central difference is its gradient averaged over the
    draws, exactly):
      >>> import numpy as np
      >>> f = lambda p: {"q": (p**2).sum(1)}
      >>> eps = np.array([[0.1, 0.0], [-0.3, 0.2]])
      >>> r = smoothed_differences(f, np.array([1.0, -2.0]), eps, 0.5, np.array([1.0, -1.0]))
      >>> [round(x, 6) for x in r["q"]["fd"]], round(r["q"]["cosine"], 4)
      ([1.8, -3.8], 0.9417)
    """
    k = u0.shape[0]
    s = eps.shape[0]

    def smoothed(points: np.ndarray) -> dict:
        q = points.shape[0]
        us = (points[:, None, :] + eps[None]).reshape(-1, k)  # (Q * S, k)
        return {o: np.asarray(v, np.float64).reshape(q, s).mean(axis=1) for o, v in objective(us).items()}

    def unit(v):
        n = float(np.linalg.norm(v))
        return v / n if n > 0 else v

    eye = np.eye(k)
    js = smoothed(np.concatenate([u0[None], u0 + h * eye, u0 - h * eye]))
    fds = {o: (v[1 : 1 + k] - v[1 + k :]) / (2 * h) for o, v in js.items()}
    jd = smoothed(np.stack([u0 - h * unit(direction)] + [u0 - h * unit(fd) for fd in fds.values()]))
    out = {}
    for j, (o, fd) in enumerate(fds.items()):
        out[o] = {
            "value": float(js[o][0]),
            "fd": fd.tolist(),
            "cosine": _cosine(direction, fd),
            "sign_agree": [bool(a * b > 0) for a, b in zip(direction, fd)],
            "descent_surrogate": float(jd[o][0]),
            "descent_fd": float(jd[o][1 + j]),
        }
    return out


def gradient_check(
    key: Array,
    problems: Problems,
    settings: TuneSettings,
    base: APFParams | None = None,
    *,
    h: float = 0.2,
    sigma: float = 0.2,
    n_smooth: int = 16,
) -> dict:
    """Compare the surrogate's gradient with central differences of the smoothed real
    objectives at ``base`` (default Table 3), over the gains ``settings.names()``.

    Args:
      key: PRNG key of the smoothing draws.
      problems: the problem set (:func:`jaxplan.tune.make_problems`).
      settings: the run's settings (planner, tuned gains, rollout cap, surrogate).
      base: the gains where the gradients are taken.
      h: the central-difference step, and the descent step, in unconstrained units.
      sigma: the smoothing scale in unconstrained units (0: no smoothing, ``n_smooth`` 1).
      n_smooth: smoothing draws (common to every displaced point).

    Returns:
      A dict: ``names``; ``surrogate`` (``loss`` and ``grad``, ``(k,)``); per objective of
      :data:`OBJECTIVES` ``value`` (``J_sigma(u)``), ``fd`` (``(k,)``), ``cosine`` (with the
      surrogate gradient), ``sign_agree`` (per gain; False where either is 0),
      ``descent_surrogate`` and ``descent_fd`` (``J_sigma`` after a step ``h`` along minus
      the normalised surrogate / finite-difference gradient); ``rollouts`` (real ones run);
      the settings ``h``, ``sigma``, ``n_smooth`` and ``n`` (problems).

    Example:
      >>> import jax  # doctest: +SLOW
      >>> from jaxplan import tune
      >>> s = tune.TuneSettings(size=10, max_steps=300, surrogate=tune.SurrogateConfig(horizon=30))
      >>> pb = tune.make_problems(s, "val", 4)
      >>> r = gradient_check(jax.random.key(0), pb, s, n_smooth=2)
      >>> r["names"], len(r["failure"]["fd"])
      (['k_att', 'k_rep', 'rho0', 'k_att_tra'], 4)
    """
    import jax
    import jax.numpy as jnp

    if not (h > 0 and sigma >= 0 and isinstance(n_smooth, int) and n_smooth >= 1):
        raise ValueError(f"need h > 0, sigma >= 0 and an integer n_smooth >= 1, got {h}, {sigma}, {n_smooth}")
    base = apf.default_params() if base is None else apf.as_f32(base)
    acfg = hybrid_config(settings).apf
    space = space_of(settings, acfg)
    names = list(space.names)
    k = len(names)
    u0 = np.asarray([float(v) for v in to_raw(base, space).values()], np.float64)
    loss, g_sur = surrogate_gradient(problems, settings, base)
    eps = np.asarray(jax.random.normal(key, (n_smooth, k)), np.float64) * sigma
    if sigma == 0:
        eps = eps[:1]

    def smoothed(points: np.ndarray) -> dict:
        """``J_sigma`` of each point ``(Q, k)`` -> ``{objective: (Q,)}``."""
        q = points.shape[0]
        us = (points[:, None, :] + eps[None]).reshape(-1, k)  # (Q * S, k)
        raw = {n: jnp.asarray(us[:, i], jnp.float32) for i, n in enumerate(names)}
        p = jax.vmap(lambda r: from_raw(r, base, space))(raw)
        out = real_objectives(problems, p, settings)
        return {o: v.mean(axis=1).reshape(q, -1).mean(axis=1) for o, v in out.items()}

    def objective(us: np.ndarray) -> dict:
        raw = {n: jnp.asarray(us[:, i], jnp.float32) for i, n in enumerate(names)}
        p = jax.vmap(lambda r: from_raw(r, base, space))(raw)
        return {o: v.mean(axis=1) for o, v in real_objectives(problems, p, settings).items()}

    res = {"names": names, "surrogate": {"loss": loss, "grad": g_sur.tolist()}}
    res |= smoothed_differences(objective, u0, eps, h, g_sur)
    n = int(problems.occ.shape[0])
    res |= {"h": h, "sigma": sigma, "n_smooth": int(eps.shape[0]), "n": n}
    res["rollouts"] = n * eps.shape[0] * (2 * k + 1 + 1 + len(OBJECTIVES))
    return res


__all__ = ["OBJECTIVES", "gradient_check", "real_objectives", "smoothed_differences", "surrogate_gradient"]
