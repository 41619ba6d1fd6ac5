"""Replay one row of a sweep: rebuild its problem, rerun it alone, check it, and draw it.

A sweep row is a (map, parameter combination) pair. Its map is regenerated from the
manifest (generator, its parameters, size, density, the root seed and the row's
``map_index``), its parameters are its combination on top of the kind's defaults, and its
static options are the sweep's. :func:`replay` reruns that one problem through the same
compiled chunk function the sweep ran (a chunk of one map and one combination), on the
sweep's backend or another one, and compares every metric of the row with the stored one,
bit for bit: both rollout backends and both searches give the same bits, and a problem alone
gives its row of a batch, so a row replays exactly on any CPU and on the JAX engine of any
device. It then runs the planner once more with the whole trajectory recorded, for
:func:`draw` (a PNG / PDF figure) or :func:`animate` (a GIF).

Rows are numbered from 0 in the order of ``results.csv`` (and of :func:`load_results`): the
maps of the finished chunks in chunk order, each map's combinations in :meth:`SweepSpec.combos`
order. ``jaxplan replay RUN_DIR ROW [--backend B] [--out FIG.png | ANIM.gif]`` is the command.
"""

from __future__ import annotations

import functools
import json
import os
from typing import TYPE_CHECKING, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxplan import apf, baselines, hybrid
from jaxplan.status import status_name
from jaxplan.sweep._kinds import (
    APF_FIELDS,
    COST_FIELDS,
    PLAN_FIELDS,
    baseline_config,
    planner_configs,
    search_options,
    sweep_costs,
)
from jaxplan.sweep._runner import chunk_fn
from jaxplan.sweep._spec import SweepSpec, problems_for
from jaxplan.sweep._store import load_results, metric_names

if TYPE_CHECKING:
    from collections.abc import Iterable


class Replay(NamedTuple):
    """One sweep row, rerun alone (NumPy values)."""

    row: int  # the row's number (results.csv order, from 0)
    map_index: int  # its map: fold_in(key(seed), map_index) of the sweep's generator
    combo: dict  # its swept parameters
    backend: str  # what the replay ran on: "native" or "jax" ("search=..., rollouts=..." if they differ)
    occ: np.ndarray  # (S, S) bool: the regenerated map
    start: np.ndarray  # (2,) int32
    goal: np.ndarray  # (2,) int32
    stored: dict  # metric -> the sweep's value
    rerun: dict  # metric -> the replay's value
    mismatched: tuple  # metrics whose bits differ (empty: the row is reproduced)
    traj: np.ndarray  # (n, 2) float32: the executed trajectory (apf / hybrid; empty for astar)
    plan_points: np.ndarray  # (m, 2) float32: the fusion's trajectory points (hybrid; else empty)
    path: np.ndarray  # (k, 2) int32: the A* path (astar, hybrid), the last or reference path (replan, dwa)
    kind: str = ""  # the sweep's kind
    costs: np.ndarray | None = None  # (S, S) float32: the row's cell costs (a cost sweep), else None

    @property
    def reproduced(self) -> bool:
        return not self.mismatched


def _bits(x) -> np.ndarray:
    a = np.asarray(x)
    return a.view(np.int32) if a.dtype == np.float32 else a


def locate(res: dict, row: int) -> tuple[int, int, int]:
    """``(map position, combination index, map_index)`` of ``row`` in :func:`load_results`."""
    n_maps = len(res.get("map_index", []))
    n_combo = len(res["combos"])
    total = n_maps * n_combo
    if not (isinstance(row, (int, np.integer)) and 0 <= row < total):
        raise ValueError(
            f"row must be in [0, {total}) for this sweep ({n_maps} maps x {n_combo} combinations)"
        )
    i, j = divmod(int(row), n_combo)
    return i, j, int(res["map_index"][i])


def _spec_on(spec: SweepSpec, backend: str | None) -> SweepSpec:
    if backend is None:
        return spec
    return spec._replace(static={**spec.static, "backend": backend})


@functools.cache
def _row_fn(spec_json: str):
    """The sweep's chunk function for one map and one combination (compiled once per spec)."""
    return chunk_fn(SweepSpec(**json.loads(spec_json)))


def _rerun(spec: SweepSpec, problem, combo: dict) -> dict:
    """Every metric of one problem ``(occ, start, goal)`` (a leading axis of 1) and one
    combination through the sweep's chunk function."""
    outer_names, inner_names = spec.split()
    outer = {n: jnp.asarray([combo[n]], jnp.float32) for n in outer_names}
    inner = {n: jnp.asarray([combo[n]], jnp.float32) for n in inner_names}
    out = _row_fn(json.dumps(spec.to_json(), sort_keys=True))(*problem, outer, inner)
    return {k: np.asarray(v)[0, 0] for k, v in out.items()}


def rerun_row(spec: SweepSpec, map_index: int, combo: dict) -> dict:
    """Every metric of one (map, combination) through the sweep's chunk function, alone.

    The map is regenerated from ``spec`` (:func:`jaxplan.sweep.problems_for`) and run as a
    chunk of one map and one combination, compiled once per spec.

    Args:
        spec: the sweep (its kind, generator, static options and backend).
        map_index: the map's index in the sweep (a row's ``map_index``).
        combo: the combination, a value for every swept parameter of ``spec`` (missing ones
            raise ``KeyError``).

    Returns:
        Metric name -> its value for this (map, combination), a NumPy scalar, as the sweep
        stores it.
    """
    return _rerun(spec, problems_for(spec, np.array([map_index])), combo)


def _mismatched(res: dict, i: int, j: int, rerun: dict, metrics) -> tuple:
    """The metrics whose rerun bits differ from the stored row ``(i, j)`` of ``res``."""
    return tuple(
        m for m in metrics if m not in rerun or not np.array_equal(_bits(res[m][i, j]), _bits(rerun[m]))
    )


def replay_rows(out_dir: str, rows: Iterable[int], *, backend: str | None = None) -> np.ndarray:
    """Whether each of ``rows`` is reproduced bit for bit when rerun alone (the sweep folder
    is read once; no trajectories): ``(len(rows),)`` bool.

    Args:
        out_dir: the sweep folder.
        rows: the row numbers (``results.csv`` order, from 0), integers.
        backend: rerun on this backend (``"native"``, ``"jax"``, ``"auto"``); ``None``: the
            sweep's.

    Returns:
        ``(len(rows),)`` bool NumPy array: True where every stored metric of the row has the
        rerun's bits.

    Raises:
        ValueError: a row outside the sweep's finished rows.
        FileNotFoundError: ``out_dir`` holds no manifest (not a sweep folder).
    """
    res = load_results(str(out_dir))
    spec = _spec_on(res["spec"], backend)
    metrics = metric_names(res, len(res["combos"]))
    ok = []
    for row in rows:
        i, j, mi = locate(res, int(row))
        ok.append(not _mismatched(res, i, j, rerun_row(spec, mi, dict(res["combos"][j])), metrics))
    return np.asarray(ok, bool)


# compiled once per configuration (the parameters are arguments: every row of a sweep reuses it)
_apf_plan = jax.jit(hybrid.apf_plan, static_argnames="config")
_hybrid_plan = jax.jit(hybrid.hybrid_plan, static_argnames="config")
_replan_rollout = jax.jit(baselines.replan_rollout, static_argnames="config")
_dwa_rollout = jax.jit(baselines.dwa_rollout, static_argnames="config")


def _row_costs(spec: SweepSpec, occ, combo: dict):
    """The row's cell costs (:func:`jaxplan.sweep.sweep_costs`), or ``None`` on binary maps."""
    outer = {k: jnp.float32(v) for k, v in combo.items() if k in COST_FIELDS}
    cost = sweep_costs(dict(spec.static), jnp.asarray(occ, bool), outer)
    return None if cost is None else np.asarray(cost)


def _trajectory(spec: SweepSpec, occ, start, goal, combo: dict, cost=None):
    """The row's run once more (on its cell costs, if any), recording its whole trajectory
    (for the figures)."""
    empty_f, empty_i = np.zeros((0, 2), np.float32), np.zeros((0, 2), np.int32)
    if spec.kind == "astar":  # the path the sweep's search found (on the closed map, by default)
        from jaxplan.grid import closed_map
        from jaxplan.search import search_core

        config = search_options(spec.static)
        pre = spec.static.get("preprocess", cost is None)
        occ_s = closed_map(occ, start, goal, backend=config.backend) if pre else occ
        res = search_core(occ_s, start, goal, w=combo.get("w", 0.5), cost=cost, config=config)
        return empty_f, empty_f, np.asarray(res.path)[: int(res.path_len)]
    if spec.kind in ("replan", "dwa"):
        return _baseline_trajectory(spec, occ, start, goal, combo)
    _, cfg = planner_configs(dict(spec.static), spec.params)
    cfg = cfg._replace(apf=cfg.apf._replace(record="full"))
    p = hybrid.default_params()
    p = p._replace(
        apf=p.apf._replace(**{k: np.float32(v) for k, v in combo.items() if k in APF_FIELDS}),
        **{k: np.float32(v) for k, v in combo.items() if k in PLAN_FIELDS},
    )
    if spec.kind == "apf":
        ro = _apf_plan(occ, start, goal, p, config=cfg)
        return np.asarray(ro.traj)[: int(ro.n_points)], empty_f, empty_i
    r = _hybrid_plan(occ, start, goal, p, config=cfg, cost=cost)
    return (
        np.asarray(r.rollout.traj)[: int(r.rollout.n_points)],
        np.asarray(r.traj_points)[: int(r.n_traj)],
        np.asarray(r.search_path)[: int(r.search_path_len)],
    )


def _baseline_trajectory(spec: SweepSpec, occ, start, goal, combo: dict):
    """A baseline's row once more with its positions recorded (and its last or reference path)."""
    cfg = baseline_config(spec.kind, dict(spec.static))._replace(record=True)
    if spec.kind == "replan":
        p, run = baselines.replan_defaults(**combo), _replan_rollout
    else:
        p, run = baselines.dwa_defaults(**combo), _dwa_rollout
    r = run(occ, start, goal, p, *apf.no_moving(), config=cfg)
    traj = np.asarray(r.rollout.traj)[: int(r.rollout.n_points)]
    return traj, np.zeros((0, 2), np.float32), np.asarray(r.path)[: int(r.path_len)]


def replay(out_dir: str, row: int, *, backend: str | None = None, trajectory: bool = True) -> Replay:
    """Rerun row ``row`` of the sweep in ``out_dir`` alone and compare it with its stored
    metrics (bit for bit); ``backend`` reruns it on another backend (``"native"``,
    ``"jax"``; default: the sweep's). ``trajectory=False`` skips the recorded run.

    Raises ``ValueError`` for a row outside the sweep and ``FileNotFoundError`` for a folder
    without a manifest.

    Args:
        out_dir: the sweep folder.
        row: the row's number (``results.csv`` order, from 0).
        backend: rerun on this backend (``"native"``, ``"jax"``, ``"auto"``); ``None``: the
            sweep's.
        trajectory: also run the planner once more with the whole trajectory recorded (for
            :func:`jaxplan.sweep.draw` and :func:`jaxplan.sweep.animate`); ``False`` leaves
            ``traj``, ``plan_points`` and ``path`` empty.

    Returns:
        The :class:`Replay`: the row's map, start, goal and combination, the stored and the
        rerun metrics, the metrics whose bits differ (``mismatched``, empty when the row is
        reproduced), the backend it ran on, and the recorded trajectory, trajectory points
        and A* path.

    Raises:
        ValueError: ``row`` outside the sweep's finished rows.
        FileNotFoundError: ``out_dir`` holds no manifest (not a sweep folder).
    """
    res = load_results(str(out_dir))
    i, j, mi = locate(res, row)
    spec = _spec_on(res["spec"], backend)
    combo = dict(res["combos"][j])
    metrics = metric_names(res, len(res["combos"]))
    problem = problems_for(spec, np.array([mi]))  # generated once: rerun and figure
    rerun = _rerun(spec, problem, combo)
    bad = _mismatched(res, i, j, rerun, metrics)
    occ, start, goal = (np.asarray(a[0]) for a in problem)
    empty_f = np.zeros((0, 2), np.float32)
    cost = _row_costs(spec, occ, combo)
    traj, points, path = (
        _trajectory(spec, occ, start, goal, combo, cost) if trajectory else (empty_f, empty_f, empty_f)
    )
    return Replay(
        row=int(row),
        map_index=mi,
        combo=combo,
        backend=_ran_on(spec),
        occ=occ,
        start=start,
        goal=goal,
        stored={m: np.asarray(res[m][i, j]).item() for m in metrics},
        rerun={k: np.asarray(v).item() for k, v in rerun.items()},
        mismatched=bad,
        traj=traj,
        plan_points=points,
        path=path,
        kind=spec.kind,
        costs=cost,
    )


def _ran_on(spec: SweepSpec) -> str:
    from jaxplan import backend

    chosen = backend.describe(spec.static.get("backend", "auto"))
    kernels = {"search": chosen["search"]} if spec.kind == "astar" else chosen
    names = set(kernels.values())
    return names.pop() if len(names) == 1 else ", ".join(f"{k}={v}" for k, v in kernels.items())


def summary(rp: Replay) -> str:
    """One line: the row, its parameters, its status and whether it was reproduced.

    Args:
        rp: the replay (:func:`jaxplan.sweep.replay`).

    Returns:
        ``"row R: map M, k=v ...: status=NAME steps=N (reproduced bit for bit, backend B)"``,
        or ``NOT reproduced: <metrics> differ`` in the parentheses; ``?`` / ``-`` stand for a
        status / step count the row does not have.
    """
    params = " ".join(f"{k}={v:g}" for k, v in rp.combo.items())
    status = rp.rerun.get("status")
    state = (
        "reproduced bit for bit" if rp.reproduced else f"NOT reproduced: {', '.join(rp.mismatched)} differ"
    )
    name = status_name(status) if status is not None else "?"
    return f"row {rp.row}: map {rp.map_index}, {params}: status={name} steps={rp.rerun.get('steps', '-')} ({state}, backend {rp.backend})"


def _title(rp: Replay) -> str:
    params = ", ".join(f"{k}={v:g}" for k, v in rp.combo.items())
    status = rp.rerun.get("status")
    outcome = f"status {status_name(status)}" if status is not None else ""
    if "steps" in rp.rerun:
        outcome += f", {rp.rerun['steps']} steps"
    return f"row {rp.row} (map {rp.map_index}): {params}\n{outcome} ({rp.backend} backend)"


def draw(rp: Replay, path: str) -> list[str]:
    """A figure of the replayed row: the map (with its cost layer on a cost sweep), the A*
    path, the trajectory points and the executed trajectory (PNG, or PDF by the extension).

    Args:
        rp: the replay (:func:`jaxplan.sweep.replay`); one replayed with
            ``trajectory=False`` shows only the map, the start and the goal.
        path: the figure file to write (``.png`` or ``.pdf``); missing folders are created.

    Returns:
        The files written: ``[path]``.

    Raises:
        ModuleNotFoundError: matplotlib is not installed (the message names the extra).
    """
    from jaxplan import plot
    from jaxplan._optional import require

    figure = require("matplotlib.figure", "replay figures")
    fig = figure.Figure(figsize=(5, 5.4))
    ax = fig.add_subplot()
    plot.draw_map(ax, rp.occ, paper_ticks=False)
    if rp.costs is not None:  # the cost layer under the paths
        plot.draw_costs(ax, rp.costs, rp.occ)
    if len(rp.path):
        plot.draw_path(ax, rp.path, color=plot.COLORS["path"], label="A* path", lw=1.0)
    if len(rp.plan_points):
        plot.draw_path(ax, rp.plan_points, color="#7b2cbf", label="trajectory points", lw=1.0, ls="--")
    if len(rp.traj):
        plot.draw_path(ax, rp.traj, color=plot.COLORS["traj"], label="robot")
    plot.draw_endpoints(ax, rp.start, rp.goal)
    ax.set_title(_title(rp), fontsize=8)
    ax.legend(fontsize=6, loc="upper center", bbox_to_anchor=(0.5, -0.05), ncol=3, frameon=False)
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    fig.savefig(path, dpi=150, bbox_inches="tight")
    return [os.fspath(path)]


def animate(rp: Replay, path: str, *, frames: int = 120, step_apf: float | None = None) -> list[str]:
    """A GIF of the replayed rollout (:func:`jaxplan.plot.animate_rollout`).

    Args:
        rp: the replay of an ``apf`` or ``hybrid`` row (:func:`jaxplan.sweep.replay` with its
            trajectory recorded).
        path: the GIF file to write (an MP4 beside it too when ``ffmpeg`` is on the PATH).
        frames: the number of frames.
        step_apf: the step length, the time of one step in the animation's time stamps
            (the animation's ``dt``), used when the row does not sweep ``step_apf``
            (a baseline's row: its own step time, ``step / robot_speed`` or ``dt``);
            ``None``: that of :func:`jaxplan.hybrid.default_params`.

    Returns:
        The files written.

    Raises:
        ValueError: the replay has no trajectory (an ``astar`` row, or one replayed with
            ``trajectory=False``).
        ModuleNotFoundError: matplotlib or Pillow is not installed (the message names the
            extra).
    """
    from jaxplan import plot

    if not len(rp.traj):
        raise ValueError("an A* row has no rollout to animate: use a .png or .pdf figure")
    defaults = hybrid.default_params().apf  # what the replayed run started from (_trajectory)
    step = rp.combo.get("step_apf", float(defaults.step_apf) if step_apf is None else step_apf)
    if rp.kind in ("replan", "dwa"):  # the time of one of their steps
        p = (baselines.replan_defaults if rp.kind == "replan" else baselines.dwa_defaults)(**rp.combo)
        step = float(p.step / p.robot_speed) if rp.kind == "replan" else float(p.dt)
    rho0_tra = rp.combo.get("rho0_tra", float(defaults.rho0_tra))
    return plot.animate_rollout(
        path,
        rp.occ,
        rp.traj,
        len(rp.traj),
        start=rp.start,
        goal=rp.goal,
        traj_points=rp.plan_points if len(rp.plan_points) else None,
        dt=step,
        frames=frames,
        title=_title(rp),
        rho0_tra=rho0_tra,
        paper_ticks=False,
    )


__all__ = ["Replay", "animate", "draw", "locate", "replay", "replay_rows", "rerun_row", "summary"]
