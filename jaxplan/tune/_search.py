"""Gradient-free tuning on the real planner's success: random search and an evolution strategy.

Both spend *rollouts of the real planner* (:func:`jaxplan.tune.evaluate`: the
batched engine, exactly :func:`jaxplan.hybrid.hybrid_plan`'s rollout) on training maps, and
both stop before a budget given in those rollouts, validation included, so that they can be
compared with the surrogate (:func:`jaxplan.tune.tune`, whose ``rollouts["total"]``
counts its surrogate and validation rollouts the same way) and the grid at equal cost.

* :func:`random_search`: candidate 0 is the start (Table 3 unless given), the others are
  drawn uniformly in the unconstrained space of :class:`~jaxplan.tune.Space` inside
  :data:`BOX` (log-uniform for the positive gains, uniform in the ``rho0`` logit); every
  candidate runs on the same ``maps_per_eval`` training maps; the best (success, then the
  shorter mean length, or the lower mean integrated cost with ``objective="cost"``) is
  validated once.
* :func:`evolution_strategy`: an antithetic evolution strategy (the estimator of Salimans et
  al., 2017) in the same unconstrained space: each generation draws ``population / 2``
  directions ``e_i`` and runs ``mean +- sigma * e_i`` on one minibatch of training maps; the
  centred ranks of their fitness (success rate, ties broken by the objective; equal
  fitness, equal rank) give a search-gradient estimate that optax's Adam follows (ascent).
  Where no candidate of a generation reaches a goal, the ranks carry no information and the
  mean stays put: started from gains that stall everywhere (Table 3 on mazes), it does not
  move. The mean is validated every
  ``eval_every`` generations; the best validated mean is kept, with the same patience rule as
  the surrogate's loop. It can start from any gains (``base``): "surrogate+es" starts it from
  the surrogate's result.

JAX adaptation: none beyond the evaluation's (one compiled ``vmap`` of the rollout per
problem count); the candidates of a generation are evaluated one after the other, each on
the whole minibatch at once.
"""

from __future__ import annotations

import math
import time

import numpy as np
from jaxtyping import Array

from jaxplan import apf
from jaxplan.apf import APFParams
from jaxplan.status import Status
from jaxplan.tune._evaluation import evaluate, successes_mean, summarize
from jaxplan.tune._methods import TuneResult, better, new_history, record_validation
from jaxplan.tune._problems import Problems, take
from jaxplan.tune._settings import TuneSettings, check_settings, from_raw, hybrid_config, space_of, to_raw

BOX = {
    "k_att": (5.0, 160.0),
    "k_rep": (1.25, 40.0),
    "rho0": (0.25, 2.0),
    "k_att_tra": (0.75, 24.0),
    "rho0_tra": (0.25, 2.0),
    "step_apf": (0.025, 0.1),
}
"""The box random search draws from (per tunable gain: a factor 2 beyond the default grid's
ends, :data:`jaxplan.tune.GRID`; ``rho0`` the whole range of the parametrisation)."""


def _fitness(problems: Problems, p: APFParams, settings: TuneSettings, config) -> tuple[float, float]:
    """Success rate of the real planner on ``problems`` and the mean objective (length, or
    integrated cost with ``settings.objective="cost"``) of its successes."""
    ev = evaluate(problems, p, planner=settings.planner, config=config)
    ok = ev["status"] == Status.OK
    return float(ok.mean()), successes_mean(ev, settings.objective)


def _score(rate: float, value: float) -> tuple[float, float]:
    """The ranking key of a candidate: success first, a lower mean objective breaks ties (a
    candidate without successes, or a non-finite mean, last among equal rates)."""
    return rate, -(value if math.isfinite(value) else math.inf)


def _ranks(scores: list) -> np.ndarray:
    """Dense ranks of ranking keys (equal keys, equal ranks), for :func:`centred_ranks`."""
    order = sorted(set(scores))
    return np.asarray([order.index(k) for k in scores], np.float64)


def _raw_box(space, name: str) -> tuple[float, float]:
    lo, hi = BOX[name]
    if name == "rho0":
        lo, hi = max(lo, space.rho0_min), min(hi, space.rho0_max)
        f = lambda v: (v - space.rho0_min) / (space.rho0_max - space.rho0_min)  # noqa: E731
        a, b = min(max(f(lo), 0.02), 0.98), min(max(f(hi), 0.02), 0.98)
        return math.log(a / (1 - a)), math.log(b / (1 - b))
    return math.log(lo), math.log(hi)


def centred_ranks(x: np.ndarray) -> np.ndarray:
    """Ranks of ``x`` scaled to ``[-0.5, 0.5]``, ties sharing their mean rank (so equal
    fitness gives an equal weight, and a generation where every candidate ties gives a zero
    search gradient).

    >>> [round(float(v), 4) for v in centred_ranks(np.array([3.0, 1.0, 3.0, 2.0]))]
    [0.3333, -0.5, 0.3333, -0.1667]
    """
    order = np.argsort(x, kind="stable")
    ranks = np.empty(x.size)
    ranks[order] = np.arange(x.size, dtype=np.float64)
    for v in np.unique(x):
        tie = x == v
        ranks[tie] = ranks[tie].mean()
    return ranks / max(x.size - 1, 1) - 0.5


def random_search(
    key: Array,
    train: Problems,
    val: Problems,
    settings: TuneSettings,
    *,
    budget: int,
    maps_per_eval: int = 64,
    base: APFParams | None = None,
    progress: bool = True,
) -> TuneResult:
    """Random search of the gains of ``settings.names()`` within ``budget`` real rollouts.

    Args:
      key: PRNG key of the candidates.
      train: training problems (the first ``maps_per_eval`` score every candidate).
      val: validation problems (the best candidate is validated once).
      settings: :class:`TuneSettings` (planner, tuned gains, rollout cap).
      budget: real rollouts at most, validation included.
      maps_per_eval: training maps per candidate.
      base: candidate 0 (default Table 3).
      progress: a tqdm bar.

    Returns:
      :class:`~jaxplan.tune.TuneResult`: ``best_step`` is the best candidate's index,
        ``steps_run`` the candidates run, ``history["loss"]`` ``1 -`` each one's training success.
    """
    import jax

    from jaxplan._progress import bar as tqdm

    check_settings(settings)
    t0 = time.perf_counter()
    config = hybrid_config(settings)
    space = space_of(settings, config.apf)
    base = apf.default_params() if base is None else apf.as_f32(base)
    n_eval = min(int(maps_per_eval), int(train.occ.shape[0]))
    n_val = int(val.occ.shape[0])
    count = (int(budget) - n_val) // n_eval
    if count < 1:
        raise ValueError(f"budget {budget} buys no candidate ({n_eval} maps each + {n_val} to validate)")
    sub = take(train, np.arange(n_eval))
    lo, hi = zip(*(_raw_box(space, n) for n in space.names))
    u = np.asarray(jax.random.uniform(key, (count, len(space.names))))
    cands = [to_raw(base, space)] + [
        {n: np.float32(a + (b - a) * x) for n, a, b, x in zip(space.names, lo, hi, row)} for row in u[1:]
    ]
    hist = new_history(space.names, val.has_costs)
    best, best_i = None, 0
    bar = tqdm(total=len(cands), disable=not progress, desc="random search", unit="cand")
    for i, raw in enumerate(cands):
        rate, length = _fitness(sub, from_raw(raw, base, space), settings, config)
        hist["loss"].append(1.0 - rate)
        if best is None or _score(rate, length) > best:
            best, best_i = _score(rate, length), i
        bar.update(1)
    bar.close()
    p = from_raw(cands[best_i], base, space)
    s = summarize(evaluate(val, p, planner=settings.planner, config=config))
    record_validation(hist, space.names, best_i, p, s)
    rollouts = {"search": len(cands) * n_eval, "validation": n_val}
    rollouts["total"] = rollouts["search"] + rollouts["validation"]
    return TuneResult(
        params=jax.tree.map(lambda x: jax.numpy.asarray(x, jax.numpy.float32), p),
        initial=from_raw(cands[0], base, space),
        best_step=best_i,
        steps_run=len(cands),
        stopped_early=False,
        history=hist,
        rollouts=rollouts,
        skipped=0,
        wall_s=time.perf_counter() - t0,
        n_train=int(train.occ.shape[0]),
        n_val=n_val,
        interrupted=False,
    )


def evolution_strategy(
    key: Array,
    train: Problems,
    val: Problems,
    settings: TuneSettings,
    *,
    budget: int,
    population: int = 8,
    sigma: float = 0.3,
    lr: float = 0.1,
    maps_per_eval: int = 32,
    base: APFParams | None = None,
    progress: bool = True,
) -> TuneResult:
    """An antithetic evolution strategy on the real planner's success, within ``budget``.

    Args:
      key: PRNG key (generation ``g`` draws its directions and minibatch from ``fold_in(key, g)``).
      train: training problems (each generation runs on ``maps_per_eval`` of them).
      val: validation problems (the mean, every ``settings.eval_every`` generations).
      settings: :class:`TuneSettings` (planner, tuned gains, ``eval_every``, ``patience``).
      budget: real rollouts at most, validation included.
      population: candidates per generation (even: ``population / 2`` antithetic pairs).
      sigma: the perturbation scale in the unconstrained space (0.3: about a factor 1.35).
      lr: Adam's learning rate on the search-gradient estimate.
      maps_per_eval: training maps per generation (shared by its candidates).
      base: the starting mean (default Table 3).
      progress: a tqdm bar.

    Returns:
      :class:`~jaxplan.tune.TuneResult`: ``best_step`` is the generation of the best
        validated mean, ``history["loss"]`` ``1 -`` each generation's mean training success.
    """
    import jax
    import jax.numpy as jnp
    import optax

    from jaxplan._progress import bar as tqdm

    check_settings(settings)
    if population < 2 or population % 2:
        raise ValueError(f"population must be an even integer >= 2, got {population!r}")
    t0 = time.perf_counter()
    config = hybrid_config(settings)
    space = space_of(settings, config.apf)
    base = apf.default_params() if base is None else apf.as_f32(base)
    n_train, n_val = int(train.occ.shape[0]), int(val.occ.shape[0])
    n_eval = min(int(maps_per_eval), n_train)
    per_gen = population * n_eval
    raw = {n: jnp.float32(v) for n, v in to_raw(base, space).items()}
    opt = optax.adam(lr)
    state = opt.init(raw)
    hist = new_history(space.names, val.has_costs)
    spent, gen, since = 0, 0, 0
    best, best_raw, best_gen = None, raw, 0
    stopped = False

    def validate(raw, g):
        nonlocal spent, best, best_raw, best_gen, since
        p = from_raw(raw, base, space)
        s = summarize(evaluate(val, p, planner=settings.planner, config=config))
        spent += n_val
        record_validation(hist, space.names, g, p, s)
        value = s[settings.objective]  # the mean length or integrated cost of the successes
        if better(s["rate"], value, best):
            best, best_raw, best_gen, since = (s["rate"], value), raw, g, 0
        else:
            since += 1

    if budget < n_val:
        raise ValueError(f"budget {budget} cannot validate the start ({n_val} validation maps)")
    validate(raw, 0)
    bar = tqdm(total=int(budget), disable=not progress, desc="evolution strategy", unit="rollout")
    while spent + per_gen + n_val <= budget:
        k_dir, k_maps = jax.random.split(jax.random.fold_in(key, gen))
        eps = np.asarray(jax.random.normal(k_dir, (population // 2, len(space.names))))
        eps = np.concatenate([eps, -eps])
        sub = take(train, np.asarray(jax.random.choice(k_maps, n_train, (n_eval,), replace=False)))
        scores, rates = [], []
        for e in eps:
            cand = {n: raw[n] + np.float32(sigma * x) for n, x in zip(space.names, e)}
            rate, length = _fitness(sub, from_raw(cand, base, space), settings, config)
            scores.append(_score(rate, length))
            rates.append(rate)
        spent += per_gen
        shaped = centred_ranks(_ranks(scores)) if len(set(scores)) > 1 else np.zeros(population)
        grad = -(shaped @ eps) / (population * sigma)  # ascent on the fitness: optax minimises
        grads = {n: jnp.float32(g) for n, g in zip(space.names, grad)}
        updates, state = opt.update(grads, state, raw)
        raw = optax.apply_updates(raw, updates)
        gen += 1
        hist["loss"].append(1.0 - float(np.mean(rates)))
        hist["grad_norm"].append(float(np.linalg.norm(grad)))
        hist["lr"].append(float(lr))
        bar.update(per_gen)
        if gen % settings.eval_every == 0 or spent + per_gen + n_val > budget:
            validate(raw, gen)
            bar.update(n_val)
            if since >= settings.patience:
                stopped = True
                break
    bar.close()
    rollouts = {"search": gen * per_gen, "validation": len(hist["eval_step"]) * n_val}
    rollouts["total"] = rollouts["search"] + rollouts["validation"]
    p = from_raw(best_raw, base, space)
    return TuneResult(
        params=jax.tree.map(lambda x: jnp.asarray(x, jnp.float32), p),
        initial=from_raw(to_raw(base, space), base, space),
        best_step=best_gen,
        steps_run=gen,
        stopped_early=stopped,
        history=hist,
        rollouts=rollouts,
        skipped=0,
        wall_s=time.perf_counter() - t0,
        n_train=n_train,
        n_val=n_val,
        interrupted=False,
    )


__all__ = ["BOX", "centred_ranks", "evolution_strategy", "random_search"]
