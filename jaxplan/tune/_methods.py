"""Tuning methods: the optax loop on the surrogate (:func:`tune`) and the grid baseline
through the sweep runner (:func:`grid_baseline`).

The loop (:func:`tune`): Adam (optax) with a warm-up + cosine learning-rate schedule and
global-norm gradient clipping, minibatches drawn from the training maps, every
``eval_every`` steps the real planner (``jax.jit(jax.vmap(follow))`` on the stored plans, i.e.
exactly :func:`jaxplan.hybrid.hybrid_plan`'s rollout) on the validation maps; the best
validation iterate (success rate, then a shorter mean length, or with ``objective="cost"`` a
lower mean integrated cost of the successes) is kept and the loop stops after
``patience`` evaluations without improvement. Every rollout is counted: one surrogate
rollout per map of a minibatch, one real rollout per validation map and evaluation.
"""

from __future__ import annotations

import time
from typing import NamedTuple

import numpy as np
from jaxtyping import Array

from jaxplan import apf
from jaxplan.apf import APFParams
from jaxplan.status import Status
from jaxplan.tune._evaluation import (
    cost_config,
    evaluate,
    executed_cost,
    real_rollout,
    summarize,
)
from jaxplan.tune._problems import Problems, sweep_spec
from jaxplan.tune._settings import (
    DEFAULT_SETTINGS,
    GRID,
    TuneSettings,
    check_settings,
    families,
    from_raw,
    hybrid_config,
    space_of,
    to_raw,
)
from jaxplan.tune._surrogate import surrogate_batch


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


def better(rate, value, best) -> bool:
    """Higher validation success, or the same and a mean objective (length or integrated cost)
    lower by 0.1 %."""
    if best is None:
        return True
    b_rate, b_val = best
    if rate > b_rate + 1e-12:
        return True
    return abs(rate - b_rate) <= 1e-12 and np.isfinite(value) and value < b_val * (1 - 1e-3)


def new_history(names, costs: bool = False) -> dict:
    """An empty learning history: the optimiser's columns, the validations' (their mean
    integrated cost too on cost maps), one per gain."""
    h = {"loss": [], "grad_norm": [], "lr": [], "eval_step": [], "val_rate": [], "val_length": []}
    return h | ({"val_cost": []} if costs else {}) | {n: [] for n in names}


def record_validation(hist: dict, names, step: int, params: APFParams, summary: dict) -> None:
    """Append one validation to the history: its step, success rate, mean length (and cost)
    and gains."""
    hist["eval_step"].append(step)
    hist["val_rate"].append(summary["rate"])
    hist["val_length"].append(summary["length"])
    if "val_cost" in hist:
        hist["val_cost"].append(summary["cost"])
    for n in names:
        hist[n].append(float(getattr(params, n)))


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
    base = apf.default_params() if base is None else apf.as_f32(base)
    raw = to_raw(base, space)
    initial = from_raw(raw, base, space)
    opt, schedule = make_optimizer(settings)
    opt_state = opt.init(raw)
    n_train = int(train.occ.shape[0])
    if settings.batch > n_train:
        raise ValueError(f"batch ({settings.batch}) exceeds the {n_train} solvable training problems")
    data = (
        train.occ,
        train.start,
        train.goal,
        train.traj,
        train.plan.n_traj,
        train.moving_ends,
        train.moving_speed,
        train.cost,
    )
    use_traj = settings.planner == "hybrid"
    on_costs = train.has_costs

    def loss_fn(raw, occ, start, goal, traj, n_traj, moving_ends, moving_speed, cost):
        p = from_raw(raw, base, space)
        out = surrogate_batch(
            p,
            occ,
            start,
            goal,
            traj if use_traj else None,
            n_traj if use_traj else None,
            moving_ends=moving_ends if settings.surrogate.moving else None,
            moving_speed=moving_speed if settings.surrogate.moving else None,
            cost=cost if on_costs else None,
            config=acfg,
            surrogate=settings.surrogate,
        )
        return jnp.mean(out.loss)

    @jax.jit
    def train_step(raw, opt_state, k, *data):
        idx = jax.random.choice(k, data[0].shape[0], (settings.batch,), replace=False)
        batch = tuple(x[idx] for x in data)
        loss, grads = jax.value_and_grad(loss_fn)(raw, *batch)
        norm = optax.tree.norm(grads)
        finite = jnp.isfinite(norm) & jnp.isfinite(loss)
        updates, new_state = opt.update(grads, opt_state, raw)
        new_raw = optax.apply_updates(raw, updates)
        keep = lambda new, old: jax.tree.map(lambda a, b: jnp.where(finite, a, b), new, old)  # noqa: E731
        return keep(new_raw, raw), keep(new_state, opt_state), loss, norm, finite

    hist = new_history(space.names, val.has_costs)
    best, best_raw, best_step, since, skipped, evals = None, raw, 0, 0, 0, 0
    stopped = False
    bar = tqdm(total=settings.steps, disable=not progress, desc=f"tune {settings.planner}", unit="step")

    def validate(raw, step):
        nonlocal best, best_raw, best_step, since, evals
        p = from_raw(raw, base, space)
        ev = evaluate(val, p, planner=settings.planner, config=config)
        s = summarize(ev)
        evals += 1
        record_validation(hist, space.names, step, p, s)
        value = s[settings.objective]  # the mean length or integrated cost of the successes
        if better(s["rate"], value, best):
            best, best_raw, best_step, since = (s["rate"], value), raw, step, 0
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
    from jaxplan.sweep import run_sweep

    if len(families(settings)) > 1:
        raise ValueError(f"the grid baseline sweeps one generator, got {settings.generator!r} (grid_maps=0)")
    if settings.moving:
        raise ValueError("the sweep runner has no moving obstacles: use grid_rollouts for a moving family")
    if settings.costs:
        raise ValueError(
            "the sweep runner's rows have no executed trajectory's cost: use grid_rollouts on cost maps"
        )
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


def grid_rollouts(
    settings: TuneSettings,
    train: Problems,
    *,
    grid: dict | None = None,
    n_maps: int = 128,
    cells_per_call: int = 64,
) -> dict:
    """The best cell of a grid of the tuned gains on the first ``n_maps`` training problems,
    run by the tuner's own real rollouts (moving obstacles and cost maps included) instead of
    the sweep runner: ``jax.jit(jax.vmap(jax.vmap(follow)))`` over problems x
    ``cells_per_call`` cells. Same pick as :func:`grid_baseline` (most successes, ties: the
    shorter mean length, or with ``settings.objective="cost"`` the lower mean integrated cost
    of the successes) and the same returned dict (``runs`` = ``rollouts``)."""
    import itertools

    import jax

    from jaxplan.tune._problems import take

    grid = GRID[settings.planner] if grid is None else grid
    names = list(grid)
    combos = [dict(zip(names, map(float, c))) for c in itertools.product(*(grid[n] for n in names))]
    pb = take(train, np.arange(min(n_maps, int(train.occ.shape[0]))))
    on_costs = pb.has_costs
    by_cost = settings.objective == "cost"
    config = cost_config(hybrid_config(settings), by_cost)  # recorded only to measure its cost
    planner = settings.planner

    def one(o, s, g, pl, me, ms, c, p):
        cost = c if on_costs else None
        ro, status = real_rollout(o, s, g, pl, me, ms, p, planner=planner, config=config, cost=cost)
        return status, executed_cost(c, ro) if by_cost else ro.length

    fn = jax.jit(jax.vmap(jax.vmap(one, in_axes=(None,) * 7 + (0,)), in_axes=(0,) * 7 + (None,)))
    t0 = time.perf_counter()
    ok_all, len_all = [], []
    for lo in range(0, len(combos), cells_per_call):
        part = combos[lo : lo + cells_per_call]
        part = part + [part[-1]] * (cells_per_call - len(part))  # one compilation
        p = apf.default_params(**{n: np.asarray([c[n] for c in part], np.float32) for n in names})
        p = jax.tree.map(lambda x: np.broadcast_to(np.asarray(x), (cells_per_call,)), p)  # every field (C,)
        st, ln = fn(pb.occ, pb.start, pb.goal, pb.plan, pb.moving_ends, pb.moving_speed, pb.cost, p)
        m = min(cells_per_call, len(combos) - lo)
        ok_all.append(np.asarray(st)[:, :m] == Status.OK)
        len_all.append(np.asarray(ln)[:, :m])
    ok, ln = np.concatenate(ok_all, 1), np.concatenate(len_all, 1)  # (maps, combos)
    length = np.where(ok, ln, 0.0).sum(0) / np.maximum(ok.sum(0), 1)
    best = sorted(range(len(combos)), key=lambda c: (-int(ok[:, c].sum()), float(length[c])))[0]
    n_ok = int(pb.occ.shape[0])
    return dict(
        params=apf.default_params(**combos[best]),
        cell=combos[best],
        rate=float(ok[:, best].mean()),
        n_maps=n_ok,
        combos=len(combos),
        grid=grid,
        rollouts=n_ok * len(combos),
        runs=n_ok * len(combos),
        wall_s=time.perf_counter() - t0,
    )


__all__ = [
    "TuneResult",
    "grid_baseline",
    "grid_rollouts",
    "make_optimizer",
    "tune",
]
