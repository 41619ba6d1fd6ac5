"""One query on a map of the user's own, with any of the three planners (``jaxplan plan``).

:func:`plan_one` validates the query, runs weighted A* (``"astar"``), APF alone (``"apf"``)
or the fusion (``"hybrid"``) and returns a :class:`PlanReport`: the status, the cost of the
A* path (fusion and A*), the path or the executed trajectory, and the metrics of
:func:`jaxplan.metrics.run_metrics`. A robot radius inflates the map for every planner (the
map border always repels the APF robot like a wall, see :class:`jaxplan.apf.APFConfig`).
:func:`read_moving` reads moving obstacles from a JSON file; :func:`draw_report` draws the
result. Coordinates are ``(row, col)``; ROS maps convert from metres with
:func:`jaxplan.grid.world_to_rc` before calling.
"""

from __future__ import annotations

import json
import math
import os
from typing import NamedTuple

import numpy as np

from jaxplan import apf, grid, hybrid, metrics
from jaxplan.maps.files import read_document
from jaxplan.search.astar import astar
from jaxplan.status import Status, status_name

PLANNERS = ("astar", "apf", "hybrid")
"""The planners :func:`plan_one` runs."""


class PlanReport(NamedTuple):
    """What :func:`plan_one` found (NumPy values)."""

    planner: str
    status: int  # jaxplan.Status
    cost: float  # A* path cost (astar, hybrid), the rollout length (apf); inf if none
    points: np.ndarray  # (n, 2): the grid path (astar) or the executed trajectory (apf, hybrid)
    plan_points: np.ndarray  # (m, 2): the fusion's trajectory points (hybrid; else empty)
    metrics: dict  # name -> float / int (run_metrics for apf / hybrid, search counts for astar)
    occ: np.ndarray  # (H, W) bool: the map the planner used (inflated by the robot radius)


def read_moving(path) -> tuple[np.ndarray, np.ndarray]:
    """Moving obstacles from JSON: ``{"ends": [[[r0, c0], [r1, c1]], ...], "speed": [v, ...]}``
    (``(row, col)`` cells, speeds in cells per time unit). ``ValueError`` naming the file."""
    name, doc = read_document(path, json.load, json.JSONDecodeError, "JSON")
    if not isinstance(doc, dict) or set(doc) != {"ends", "speed"}:
        raise ValueError(f'{name}: expected an object with exactly the keys "ends" and "speed"')
    try:
        ends = np.asarray(doc["ends"], np.float64)
        speed = np.asarray(doc["speed"], np.float64)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{name}: ends and speed must be numbers ({e})") from None
    if ends.ndim != 3 or ends.shape[1:] != (2, 2) or speed.shape != ends.shape[:1]:
        raise ValueError(
            f"{name}: ends must be M x 2 x 2 and speed M long, got {ends.shape} and {speed.shape}"
        )
    if not (np.all(np.isfinite(ends)) and np.all(np.isfinite(speed)) and np.all(speed >= 0)):
        raise ValueError(f"{name}: ends and speeds must be finite, speeds >= 0")
    return ends.astype(np.float32), speed.astype(np.float32)


def plan_one(
    occ,
    start,
    goal,
    *,
    planner: str = "astar",
    w: float = 0.5,
    heuristic: str = "euclidean",
    diagonal: str = "no_corner_cutting",
    robot_radius: float = 0.0,
    moving_ends=None,
    moving_speed=None,
    max_steps: int = 2000,
    max_path: int | None = None,
    params: hybrid.HybridParams | None = None,
) -> PlanReport:
    """Plan one query (see the module docstring); ``ValueError`` on bad input.

    ``params`` (apf, hybrid; default Table 3, e.g. :func:`jaxplan.presets.load`) gives the
    gains and the search / smoothing values; ``w`` replaces its ``w``.

    >>> occ = np.zeros((14, 14), bool); occ[4:10, 7] = True
    >>> r = plan_one(occ, (7, 3), (7, 11), planner="hybrid")
    >>> status_name(r.status), r.metrics["steps"] > 0
    ('OK', True)
    """
    if planner not in PLANNERS:
        raise ValueError(f"planner must be one of {PLANNERS}, got {planner!r}")
    if not (math.isfinite(robot_radius) and robot_radius >= 0):
        raise ValueError(f"robot_radius must be >= 0, got {robot_radius!r}")
    occ = grid.as_occupancy(occ)
    used = np.asarray(grid.inflate(occ, robot_radius))
    if planner == "astar":
        if params is not None:
            raise ValueError("params (gains) apply to the apf and hybrid planners")
        if moving_ends is not None:
            raise ValueError("moving obstacles need the apf or hybrid planner")
        s = grid.check_cell(used, np.asarray(start), "start")
        g = grid.check_cell(used, np.asarray(goal), "goal")
        res = astar(used, s, g, w=w, heuristic=heuristic, diagonal=diagonal, max_path=max_path)
        n = int(res.path_len)
        ok = int(res.status) == Status.OK
        m = {
            "path_len": n,
            "expanded": int(res.expanded),
            "generated": int(res.generated),
            "length": float(res.cost) if ok else float("inf"),
        }
        pts = np.asarray(res.path)[:n] if ok else np.zeros((0, 2), np.int32)
        return PlanReport(planner, int(res.status), m["length"], pts, np.zeros((0, 2)), m, used)
    acfg = apf.APFConfig(max_steps=int(max_steps), record="full")
    cfg = hybrid.HybridConfig(
        apf=acfg, robot_radius=float(robot_radius), heuristic=heuristic, diagonal=diagonal
    )
    params = (hybrid.default_params() if params is None else params)._replace(w=np.float32(w))
    hybrid.check_params(params, cfg)
    if planner == "apf":
        ro = hybrid.apf_plan(
            occ,
            np.asarray(start, np.float32),
            np.asarray(goal, np.float32),
            params,
            moving_ends,
            moving_speed,
            config=cfg,
        )
        m = {k: _py(v) for k, v in metrics.run_metrics(used, ro).items()}
        pts = np.asarray(ro.traj)[: int(ro.n_points)]
        return PlanReport(planner, int(ro.status), m["length"], pts, np.zeros((0, 2)), m, used)
    res = hybrid.hybrid_plan(
        occ, np.asarray(start), np.asarray(goal), params, moving_ends, moving_speed, config=cfg
    )
    m = {k: _py(v) for k, v in metrics.run_metrics(used, res).items()}
    pts = np.asarray(res.rollout.traj)[: int(res.rollout.n_points)]
    plan_pts = np.asarray(res.traj_points)[: int(res.n_traj)]
    return PlanReport(planner, int(res.status), float(res.search_cost), pts, plan_pts, m, used)


def _py(v):
    a = np.asarray(v)
    return a.item() if a.dtype.kind in "iub" else float(a)


def draw_report(
    report: PlanReport, path, *, start=None, goal=None, moving_ends=None, moving_speed=None
) -> list[str]:
    """A figure of the report: the map, the path or trajectory, the fusion's trajectory
    points, the moving obstacles' segments; PNG (and PDF when ``path`` ends in .pdf)."""
    from jaxplan import plot
    from jaxplan._optional import require

    matplotlib_figure = require("matplotlib.figure", "figures")

    fig = matplotlib_figure.Figure(figsize=(5, 5))
    ax = fig.add_subplot()
    plot.draw_map(ax, report.occ, paper_ticks=False)
    if len(report.plan_points):
        plot.draw_path(ax, report.plan_points, color="#7b2cbf", label="trajectory points", lw=1.0, ls="--")
    color = plot.COLORS["path"] if report.planner == "astar" else plot.COLORS["traj"]
    plot.draw_path(ax, report.points, color=color, label="path" if report.planner == "astar" else "robot")
    if start is not None and goal is not None:
        plot.draw_endpoints(ax, start, goal)
    if moving_ends is not None:
        for seg in np.asarray(moving_ends):
            ax.plot(seg[:, 1], seg[:, 0], color=plot.COLORS["moving"], lw=3, alpha=0.5)
    ax.set_title(f"{report.planner}: {status_name(report.status)}", fontsize=9)
    ax.legend(fontsize=6, loc="upper center", bbox_to_anchor=(0.5, -0.05), ncol=3, frameon=False)
    os.makedirs(os.path.dirname(os.path.abspath(os.fspath(path))), exist_ok=True)
    fig.savefig(path, dpi=150, bbox_inches="tight")
    return [os.fspath(path)]


__all__ = ["PLANNERS", "PlanReport", "draw_report", "plan_one", "read_moving"]
