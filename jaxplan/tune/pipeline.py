"""A whole tuning run (:func:`run`): problems, the tuning method, the baselines, the
held-out test and the files, written as it goes.
"""

from __future__ import annotations

import os
import time

from jaxplan import apf
from jaxplan.tune.evaluation import compare
from jaxplan.tune.methods import grid_baseline, tune
from jaxplan.tune.problems import problem_sets
from jaxplan.tune.report import _write_outputs, save_curve
from jaxplan.tune.settings import check_settings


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


__all__ = [
    "run",
]
