"""A whole tuning run (:func:`run`): problems, the tuning method, the baselines, the
held-out test and the files, written as it goes.
"""

from __future__ import annotations

import os
import time

from jaxplan import apf
from jaxplan.tune._evaluation import compare, evaluate, summarize
from jaxplan.tune._methods import (
    TuneResult,
    grid_baseline,
    grid_rollouts,
    new_history,
    record_validation,
    tune,
)
from jaxplan.tune._problems import Problems, problem_sets, resolve_max_steps
from jaxplan.tune._report import save_curve, write_outputs
from jaxplan.tune._search import evolution_strategy, random_search
from jaxplan.tune._settings import TuneSettings, check_settings, hybrid_config

METHODS = ("surrogate", "grid", "random", "es", "surrogate+es")
"""The tuning methods of :func:`run` (``jaxplan tune --method``)."""


def default_budget(settings: TuneSettings, n_val: int) -> int:
    """The rollouts the surrogate may spend at most (``steps`` minibatches of ``batch`` maps and
    a validation every ``eval_every`` steps, the first included): the default budget of the
    gradient-free methods, so that they compete at the surrogate's cost.

    >>> default_budget(TuneSettings(), 128)
    4448
    """
    evals = settings.steps // settings.eval_every + 1 + (settings.steps % settings.eval_every > 0)
    return settings.steps * settings.batch + evals * n_val


def run_method(
    method: str,
    key,
    train: Problems,
    val: Problems,
    settings: TuneSettings,
    *,
    budget: int,
    progress: bool = True,
) -> TuneResult:
    """Tune with ``method`` ("surrogate", "random", "es" or "surrogate+es"; the grid needs the
    sweep folder, see :func:`run`) on ``train``, validated on ``val``; the gradient-free methods
    (and the evolution strategy after the surrogate) stop before ``budget`` rollouts in all."""
    import jax

    if method == "surrogate":
        return tune(key, train, val, settings, progress=progress)
    if method == "random":
        return random_search(key, train, val, settings, budget=budget, progress=progress)
    if method == "es":
        return evolution_strategy(key, train, val, settings, budget=budget, progress=progress)
    if method != "surrogate+es":
        raise ValueError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    first = tune(key, train, val, settings, progress=progress)
    left = budget - first.rollouts["total"]
    if left < 2 * int(val.occ.shape[0]):  # nothing left to refine with
        return first
    second = evolution_strategy(
        jax.random.fold_in(key, 1), train, val, settings, budget=left, base=first.params, progress=progress
    )
    rollouts = {
        "surrogate": first.rollouts["surrogate"],
        "search": second.rollouts["search"],
        "validation": first.rollouts["validation"] + second.rollouts["validation"],
    }
    rollouts["total"] = sum(rollouts.values())
    hist = dict(second.history, surrogate=first.history)
    return second._replace(
        initial=first.initial, history=hist, rollouts=rollouts, wall_s=first.wall_s + second.wall_s
    )


def grid_result(g: dict, val: Problems, settings: TuneSettings) -> TuneResult:
    """The grid baseline's best cell (:func:`grid_baseline`) as a tuning result: validated
    once on ``val`` (its rollouts: the sweep's and the validation's)."""
    t0 = time.perf_counter()
    s = summarize(evaluate(val, g["params"], planner=settings.planner, config=hybrid_config(settings)))
    names = settings.names()
    hist = new_history(names, val.has_costs)
    record_validation(hist, names, 0, g["params"], s)
    n_val = int(val.occ.shape[0])
    rollouts = {"search": g["rollouts"], "validation": n_val, "total": g["rollouts"] + n_val}
    return TuneResult(
        params=g["params"],
        initial=apf.default_params(),
        best_step=0,
        steps_run=g["combos"],
        stopped_early=False,
        history=hist,
        rollouts=rollouts,
        skipped=0,
        wall_s=g["wall_s"] + time.perf_counter() - t0,
        n_train=int(g["n_maps"]),
        n_val=n_val,
        interrupted=False,
    )


def run(
    settings: TuneSettings,
    out_dir: str,
    *,
    n_test: int = 512,
    grid_maps: int = 128,
    grid: dict | None = None,
    progress: bool = True,
    command: str | None = None,
    method: str = "surrogate",
    budget: int | None = None,
) -> dict:
    """A whole tuning run, writing under ``out_dir`` as it goes.

    1. the train / validation / test problems (:func:`problem_sets`);
    2. :func:`tune`, then ``params.json``, ``summary.md`` and ``learning_curve.png/.pdf``;
    3. (``grid_maps > 0``) the grid baseline (:func:`grid_baseline`, sweep folder
       ``out_dir/grid_sweep``; with moving obstacles or cost maps :func:`grid_rollouts`, the
       tuner's own rollouts, not resumable);
    4. (``n_test > 0``) :func:`compare` on the held-out test maps: tuned, Table 3 and the
       best grid cell; ``params.json`` and ``summary.md`` are rewritten after 3 and 4.

    Ctrl-C (``KeyboardInterrupt``) during 2 keeps the best iterate validated so far and
    writes the files (marked ``"interrupted"``); during 3 or 4 the files of 2 stay. In both
    cases ``KeyboardInterrupt`` then propagates, with ``.partial`` set to the returned dict.

    ``command`` (the command line, if any) is kept in ``params.json`` with the date.

    Returns ``{"result": TuneResult, "doc": params.json content, "files": [...]}``.
    """
    check_settings(settings)
    if method not in METHODS:
        raise ValueError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    if method == "grid" and not grid_maps:
        raise ValueError("method grid needs grid_maps > 0 (the maps of its sweep)")
    if budget is not None and (not isinstance(budget, int) or budget < 1):
        raise ValueError(f"budget must be an integer >= 1, got {budget!r}")
    for name, v in (("n_test", n_test), ("grid_maps", grid_maps)):
        if not isinstance(v, int) or v < 0:
            raise ValueError(f"{name} must be an integer >= 0, got {v!r}")
    if grid is not None:
        from jaxplan.sweep import check_spec

        check_spec(settings.planner, grid, {"max_steps": settings.max_steps or 1})
    os.makedirs(out_dir, exist_ok=True)
    t0 = time.perf_counter()
    train, val, test, key = problem_sets(settings, n_test)
    derived = settings.max_steps == 0
    settings = resolve_max_steps(settings, train, val, test)  # a derived cap: one for the run
    extra: dict = {"timing": {"problems_s": time.perf_counter() - t0}}
    if derived:
        extra["max_steps"] = {"derived": True, "cap": settings.max_steps}
    if command is not None:
        extra["command"] = command
    budget = default_budget(settings, int(val.occ.shape[0])) if budget is None else budget
    extra["method"] = {
        "name": method,
        "budget": budget if method in ("random", "es", "surrogate+es") else None,
    }

    def run_grid():
        if settings.moving or settings.costs:  # the tuner's own rollouts (the sweep rows lack them)
            return grid_rollouts(settings, train, grid=grid, n_maps=grid_maps)
        folder = os.path.join(out_dir, "grid_sweep")
        return grid_baseline(settings, train, folder, grid=grid, n_maps=grid_maps, progress=progress)

    g = None
    if method == "grid":
        g = run_grid()
        result = grid_result(g, val, settings)
    else:
        result = run_method(method, key, train, val, settings, budget=budget, progress=progress)
    extra["timing"]["tune_s"] = result.wall_s
    figs = save_curve(out_dir, result.history, result.best_step)
    if result.interrupted:
        extra["interrupted"] = "tuning"
    doc, files = write_outputs(out_dir, settings, result, extra)
    out = {"result": result, "doc": doc, "files": [*files, *figs]}
    if result.interrupted:
        err = KeyboardInterrupt()
        err.partial = out
        raise err
    try:
        methods = {"tuned": result.params, "table3": apf.default_params()}
        rollouts = {"tuned": result.rollouts["total"], "table3": 0}
        if grid_maps:
            if g is None:
                g = run_grid()
            extra["grid"] = {k: v for k, v in g.items() if k != "params"}
            extra["timing"]["grid_s"] = g["wall_s"]
            methods["grid_best"] = g["params"]
            rollouts["grid_best"] = g["rollouts"]
            doc, files = write_outputs(out_dir, settings, result, extra)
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
            doc, files = write_outputs(out_dir, settings, result, extra)
    except KeyboardInterrupt as err:
        extra["interrupted"] = "the evaluation (grid sweep or test maps)"
        doc, files = write_outputs(out_dir, settings, result, extra)
        err.partial = {"result": result, "doc": doc, "files": [*files, *figs]}
        raise
    return {"result": result, "doc": doc, "files": [*files, *figs]}


__all__ = [
    "METHODS",
    "default_budget",
    "grid_result",
    "run_method",
    "run",
]
