"""The APF and fusion half of ``jaxplan demo`` (Figs. 14-16, Table 4, symmetry, APF failures).

Called by :func:`jaxplan.demo.run`; every figure is drawn from results computed here with
the Table 3 parameters on the built-in scenario (or the built-in failure cases).
"""

from __future__ import annotations

import functools
import time

import jax
import jax.numpy as jnp
import numpy as np

from jaxplan import apf, hybrid, metrics, plot
from jaxplan.maps import goal_near_obstacle, paper_scenario, u_trap
from jaxplan.search import search_core
from jaxplan.status import status_name
from jaxplan_experiments.common import LEGEND, PAPER_TABLE4, clock, timed

#: Where unused moving obstacles are parked (far off the map) so that the static and the
#: dynamic runs share one compiled function.
_PARK = np.array([[[-1e4, -1e4], [-1e4, -1e4]]] * 2, np.float32)


def _median(fn, *args, repeats: int = 3) -> float:
    return timed(fn, *args, repeats=repeats)[1]


@functools.cache
def _hybrid_fn(cfg: hybrid.HybridConfig):
    return jax.jit(lambda o, s, g, p, me, ms: hybrid.hybrid_plan(o, s, g, p, me, ms, config=cfg))


@functools.cache
def _apf_fn(cfg: apf.APFConfig):
    return jax.jit(lambda o, s, g, p, me, ms: apf.rollout(o, s, g, p, me, ms, config=cfg))


@functools.cache
def _follow_fn(cfg: apf.APFConfig):
    """Plain A* + APF: the raw A* cells as trajectory points, no preprocessing or smoothing."""

    def fn(o, s, g, p, me, ms):
        res = search_core(o, s, g, jnp.float32(0.5))
        pts = res.path.astype(jnp.float32)
        n = jnp.maximum(res.path_len, 1)
        pts = jnp.where((jnp.arange(pts.shape[0]) < n)[:, None], pts, pts[n - 1])
        return res, apf.rollout(o, s, g, p, me, ms, pts, n, config=cfg)

    return jax.jit(fn)


_LEGEND = dict(LEGEND, ncol=2)
_search = jax.jit(search_core)


def _rollout_metrics(status, ro: apf.Rollout) -> dict:
    """The run's status and :func:`jaxplan.metrics.rollout_metrics` of its rollout."""
    return dict(status=status, **metrics.rollout_metrics(ro))


def _draw_rollout(ax, ro, color, label, lw=1.4, **kw):
    plot.draw_path(ax, ro.traj, int(ro.n_points), color=color, label=label, lw=lw, **kw)


def _times_panel(ax, occ, ro, ends, speed, dt, n_stamps=5):
    """Robot and moving obstacles at a few time stamps (fading from light to solid)."""
    n = int(ro.n_points)
    steps = np.linspace(0, n - 1, n_stamps).astype(int)
    traj = np.asarray(ro.traj)
    for i, k in enumerate(steps):
        alpha = 0.25 + 0.75 * i / max(n_stamps - 1, 1)
        pos = np.asarray(apf.moving_positions(ends, speed, jnp.float32(k * dt)))
        plot.draw_moving(
            ax, pos, alpha=alpha, label=f"moving obstacles (t = {k * dt:.1f})" if i == n_stamps - 1 else None
        )
        ax.scatter([traj[k, 1]], [traj[k, 0]], s=18, color="black", alpha=alpha, zorder=7)
        ax.annotate(f"t{i}", (traj[k, 1], traj[k, 0]), fontsize=6, xytext=(3, 3), textcoords="offset points")


def _figures(out_dir, occ, s, g, ends, speed, dt, h_static, h_dyn, a_fwd, f_res, f_ro, m, m_follow):
    """Figs. 14-16 from the runs of :func:`run`."""
    files: list[str] = []
    # ---- Fig. 14: APF alone vs A*
    fig, axes = plot.new_figure(2)
    plot.draw_map(axes[0], occ)
    _draw_rollout(axes[0], a_fwd, plot.COLORS["traj"], "APF alone")
    plot.draw_endpoints(axes[0], s, g)
    axes[0].set_title(
        f"(a) improved APF alone: {status_name(a_fwd.status)} after {int(a_fwd.steps)} steps", fontsize=8
    )
    plot.draw_map(axes[1], occ, virtual=h_static.search_occ)
    plot.draw_path(axes[1], h_static.search_path, int(h_static.search_path_len), label="A* path")
    plot.draw_path(
        axes[1], h_static.traj_points, int(h_static.n_traj), color="#7b2cbf", lw=1.2, label="smoothed"
    )
    plot.draw_endpoints(axes[1], s, g)
    axes[1].set_title(f"(b) A* (+ pruning, Bezier): cost {float(h_static.search_cost):.2f}", fontsize=8)
    axes[1].legend(**_LEGEND)
    files += plot.save(fig, out_dir, "fig14_apf_vs_astar")

    # ---- Fig. 15: hybrid, static and dynamic
    fig, axes = plot.new_figure(2)
    for ax, res, title in [
        (axes[0], h_static, "(a) static map"),
        (axes[1], h_dyn, "(b) with two moving obstacles"),
    ]:
        plot.draw_map(ax, occ, virtual=res.search_occ)
        plot.draw_path(
            ax, res.traj_points, int(res.n_traj), color="#7b2cbf", lw=1.0, label="trajectory points", ls="--"
        )
        _draw_rollout(ax, res.rollout, plot.COLORS["traj"], "robot")
        plot.draw_endpoints(ax, s, g)
        ax.set_title(f"{title}: {status_name(res.status)}, {int(res.rollout.steps)} steps", fontsize=8)
    for seg in np.asarray(ends):
        axes[1].plot(seg[:, 1], seg[:, 0], color=plot.COLORS["moving"], lw=4, alpha=0.25)
    _times_panel(axes[1], occ, h_dyn.rollout, ends, speed, dt)
    axes[1].legend(**_LEGEND)
    files += plot.save(fig, out_dir, "fig15_hybrid")

    # ---- Fig. 16: hybrid vs plain A* + APF
    fig, axes = plot.new_figure(2)
    plot.draw_map(axes[0], occ, virtual=h_static.search_occ)
    plot.draw_search(axes[0], None, None)
    _draw_rollout(axes[0], h_static.rollout, plot.COLORS["traj"], "hybrid")
    plot.draw_endpoints(axes[0], s, g)
    axes[0].set_title(
        f"(a) hybrid: {status_name(h_static.status)}\n{int(h_static.expanded)} expanded, "
        f"length {float(m['hyb']['length']):.2f}",
        fontsize=8,
    )
    plot.draw_map(axes[1], occ)
    _draw_rollout(axes[1], f_ro, "#f77f00", "plain A* + classic APF")
    plot.draw_endpoints(axes[1], s, g)
    axes[1].set_title(
        f"(b) plain A* + classic APF: {status_name(f_ro.status)}\n{int(f_res.expanded)} expanded, "
        f"length {float(m_follow['length']):.2f}",
        fontsize=8,
    )
    files += plot.save(fig, out_dir, "fig16_comparison")

    return files


def run(out_dir: str | None, lines: list[str], quick: bool = False) -> list[str]:
    """Run the APF and fusion experiments, append their tables to ``lines`` and, with
    ``out_dir``, draw Figs. 14-16 and the APF failures there; returns the figure files."""
    sc = paper_scenario()
    occ, s, g = jnp.asarray(sc.occ), jnp.asarray(sc.start), jnp.asarray(sc.goal)
    ends, speed = jnp.asarray(sc.moving_ends), jnp.asarray(sc.moving_speed)
    park = jnp.asarray(_PARK)
    params = hybrid.default_params()
    acfg = apf.APFConfig(max_steps=1500 if quick else 2000)
    cfg = hybrid.HybridConfig(apf=acfg)
    dt = float(params.apf.step_apf / params.apf.robot_speed)
    hyb = _hybrid_fn(cfg)
    files: list[str] = []

    # ---- runs: hybrid static / dynamic, forward / backward; APF alone; plain A* + APF
    t0 = time.perf_counter()
    h_static = hyb(occ, s, g, params, park, speed)
    jax.block_until_ready(h_static)
    t_first = time.perf_counter() - t0
    t_hyb = _median(hyb, occ, s, g, params, park, speed)
    h_dyn = hyb(occ, s, g, params, ends, speed)
    h_static_b = hyb(occ, g, s, params, park, speed)
    h_dyn_b = hyb(occ, g, s, params, ends, speed)
    ap = _apf_fn(acfg)
    a_fwd = ap(occ, s, g, params.apf, park, speed)
    a_bwd = ap(occ, g, s, params.apf, park, speed)
    t_apf = _median(ap, occ, s, g, params.apf, park, speed)
    classic = acfg._replace(improved=False)
    follow = _follow_fn(classic)
    f_res, f_ro = follow(occ, s, g, params.apf, park, speed)
    t_follow = _median(follow, occ, s, g, params.apf, park, speed)
    astar_b = _search(occ, g, s, jnp.float32(0.5))
    astar_f = _search(occ, s, g, jnp.float32(0.5))

    # the executed runs' metrics (the tables show the rollouts', which the rollout computes as
    # it runs: metrics.rollout_metrics; run_metrics would add the trajectory points' geometry)
    m = {name: _rollout_metrics(r.status, r.rollout) for name, r in [("hyb", h_static), ("dyn", h_dyn)]}
    m_apf = _rollout_metrics(a_fwd.status, a_fwd)
    m_follow = _rollout_metrics(f_ro.status, f_ro)

    if out_dir is not None:
        files += _figures(
            out_dir, occ, s, g, ends, speed, dt, h_static, h_dyn, a_fwd, f_res, f_ro, m, m_follow
        )

    # ---- APF failures and their fixes (built-in cases)
    files += _failure_cases(out_dir, lines, acfg)

    # ---- tables
    def row(name, mm, t, expanded):
        return (
            f"| {name} | {status_name(mm['status'])} | {expanded} | {int(mm['steps'])} | {float(mm['length']):.4f} "
            f"| {int(mm['turns'])} | {float(mm['turn_angle']):.3f} | {float(mm['max_curvature']):.3f} "
            f"| {float(mm['min_clear_static']):.3f} | {clock(t, 1e3, 1)} |"
        )

    lines += [
        "## Table 4: the hybrid vs plain A* + APF, and APF alone (Figs. 14-16)",
        "",
        "Table 3 parameters; lengths are of the executed robot trajectory (steps of step_apf);",
        "turning angle in radians; planning time is the median wall time of the whole compiled",
        f"planner (search + smoothing + rollout), this machine (first call with compile: {clock(t_first, 1, 1)} s).",
        "The map border repels like a wall of obstacles (`APFConfig.border`, default `wall`); the",
        "goal (19, 19) lies next to it, which is the goal-near-obstacle case of the paper: the",
        "classic repulsion (eq. 17) of the plain A* + APF can stall there, the improved one (eq. 21)",
        'does not (with `border="open"` the plain A* + APF reaches the goal too).',
        "",
        "| planner | status | expanded | steps | length | turns | turning angle | max curvature | min clearance | time (ms) |",
        "|---|---|---|---|---|---|---|---|---|---|",
        row("hybrid (this library)", m["hyb"], t_hyb, int(h_static.expanded)),
        row("hybrid, moving obstacles", m["dyn"], float("nan"), int(h_dyn.expanded)),
        row("plain A* + classic APF", m_follow, t_follow, int(f_res.expanded)),
        row("improved APF alone", m_apf, t_apf, 0),
        "",
        f"Hybrid planned trajectory: {int(h_static.n_nodes)} key nodes after pruning, {int(h_static.n_traj)} "
        f"trajectory points, {int(h_static.n_sharp)} turns kept sharp (their curve failed the clearance check).",
        f"Moving obstacles: minimum clearance {float(m['dyn']['min_clear_moving']):.3f} cells.",
        "",
        "Paper, Table 4 (its own scenario and machine):",
        "",
        "| algorithm | search time (s) | trajectory length |",
        "|---|---|---|",
    ]
    lines += [f"| {a} | {t} | {ln} |" for a, t, ln in PAPER_TABLE4]

    sym_astar = bool(metrics.path_symmetric(astar_f.path, astar_f.path_len, astar_b.path, astar_b.path_len))
    fr_astar = float(
        metrics.trajectory_symmetry(
            astar_f.path.astype(jnp.float32),
            astar_f.path_len,
            astar_b.path.astype(jnp.float32),
            astar_b.path_len,
        )
    )
    fr_apf = float(metrics.trajectory_symmetry(a_fwd.traj, a_fwd.n_points, a_bwd.traj, a_bwd.n_points))
    fr_hyb = float(
        metrics.trajectory_symmetry(
            h_static.rollout.traj,
            h_static.rollout.n_points,
            h_static_b.rollout.traj,
            h_static_b.rollout.n_points,
        )
    )
    fr_dyn = float(
        metrics.trajectory_symmetry(
            h_dyn.rollout.traj, h_dyn.rollout.n_points, h_dyn_b.rollout.traj, h_dyn_b.rollout.n_points
        )
    )
    lines += [
        "",
        "## Symmetry (paper section 3): plan start -> goal and goal -> start",
        "",
        "| planner | forward status | backward status | reversed grid path equal | discrete Frechet distance (cells) |",
        "|---|---|---|---|---|",
        f"| A* (raw map) | {status_name(astar_f.status)} | {status_name(astar_b.status)} | {sym_astar} | {fr_astar:.3f} |",
        f"| improved APF alone | {status_name(a_fwd.status)} | {status_name(a_bwd.status)} | - | {fr_apf:.3f} |",
        f"| hybrid, static | {status_name(h_static.status)} | {status_name(h_static_b.status)} | "
        f"{bool(metrics.path_symmetric(h_static.search_path, h_static.search_path_len, h_static_b.search_path, h_static_b.search_path_len))} | {fr_hyb:.3f} |",
        f"| hybrid, moving obstacles | {status_name(h_dyn.status)} | {status_name(h_dyn_b.status)} | - | {fr_dyn:.3f} |",
        "",
        "The paper claims the hybrid's trajectory is symmetric. Here the forward and backward A* paths",
        "have the same cost but not the same cells (ties between equal-cost paths are broken by the",
        "documented (key, h, index) rule, which is direction dependent), so the Frechet distance is the",
        "honest measure: how far apart the two trajectories ever get.",
        "",
    ]
    return files


def _failure_cases(out_dir, lines, acfg) -> list[str]:
    near = goal_near_obstacle()
    trap = u_trap()
    far = jnp.zeros((0, 2, 2), jnp.float32)
    nospeed = jnp.zeros((0,), jnp.float32)
    p_near = apf.default_params(**{k: v for k, v in near.params.items() if k != "w"})
    improved = jax.jit(lambda o, s, g, p: apf.rollout(o, s, g, p, far, nospeed, config=acfg))
    classic = jax.jit(
        lambda o, s, g, p: apf.rollout(o, s, g, p, far, nospeed, config=acfg._replace(improved=False))
    )
    c_ro = classic(jnp.asarray(near.occ), jnp.asarray(near.start), jnp.asarray(near.goal), p_near)
    i_ro = improved(jnp.asarray(near.occ), jnp.asarray(near.start), jnp.asarray(near.goal), p_near)
    p_trap = hybrid.default_params()
    a_trap = improved(jnp.asarray(trap.occ), jnp.asarray(trap.start), jnp.asarray(trap.goal), p_trap.apf)
    h_trap = jax.jit(lambda o, s, g, p: hybrid.hybrid_plan(o, s, g, p, config=hybrid.HybridConfig(apf=acfg)))(
        jnp.asarray(trap.occ), jnp.asarray(trap.start), jnp.asarray(trap.goal), p_trap
    )

    def gap(ro, goal):
        last = np.asarray(ro.traj)[int(ro.n_points) - 1]
        return float(np.linalg.norm(last - np.asarray(goal, np.float32)))

    files = [] if out_dir is None else _failure_figure(out_dir, near, trap, c_ro, i_ro, a_trap, h_trap, gap)
    lines += [
        "## The two APF failures and their fixes (built-in cases, `jaxplan.maps`)",
        "",
        "| case | planner | status | steps | final distance to goal |",
        "|---|---|---|---|---|",
        f"| goal next to an obstacle (k_rep = 5) | classic APF (eq. 17) | {status_name(c_ro.status)} | {int(c_ro.steps)} | {gap(c_ro, near.goal):.3f} |",
        f"| goal next to an obstacle (k_rep = 5) | improved APF (eq. 21) | {status_name(i_ro.status)} | {int(i_ro.steps)} | {gap(i_ro, near.goal):.3f} |",
        f"| U-shaped trap | improved APF alone | {status_name(a_trap.status)} | {int(a_trap.steps)} | {gap(a_trap, trap.goal):.3f} |",
        f"| U-shaped trap | hybrid | {status_name(h_trap.status)} | {int(h_trap.rollout.steps)} | {gap(h_trap.rollout, trap.goal):.3f} |",
        "",
        "With the Table 3 gain k_rep = 20 the improved potential also keeps a local minimum about",
        "0.35 cells short of a goal half a cell from an obstacle (its sqrt(d_goal) factor does not",
        "cancel the 1/d^3 growth of the repulsion there); with k_rep = 5 the improved field reaches",
        "the goal and the classic one does not. The tests record both facts (`tests/test_apf.py`).",
        "",
    ]
    return files


def animate(out_dir: str, frames: int = 120) -> list[str]:
    """GIF (and MP4 with ffmpeg) of the hybrid on the built-in scenario with the two moving
    obstacles: the robot's track, the obstacles, the trajectory points and the sub-goal."""
    sc = paper_scenario()
    params = hybrid.default_params()
    cfg = hybrid.HybridConfig(apf=apf.APFConfig(max_steps=2000, record="full"))
    res = _hybrid_fn(cfg)(
        jnp.asarray(sc.occ),
        jnp.asarray(sc.start),
        jnp.asarray(sc.goal),
        params,
        jnp.asarray(sc.moving_ends),
        jnp.asarray(sc.moving_speed),
    )
    ro = res.rollout
    return plot.animate_rollout(
        f"{out_dir}/hybrid_moving.gif",
        sc.occ,
        ro.traj,
        ro.n_points,
        start=sc.start,
        goal=sc.goal,
        traj_points=res.traj_points,
        n_traj=res.n_traj,
        moving_ends=sc.moving_ends,
        moving_speed=sc.moving_speed,
        dt=float(params.apf.step_apf / params.apf.robot_speed),
        frames=frames,
        title=f"hybrid with moving obstacles: {status_name(res.status)}",
        virtual=res.search_occ,
        rho0_tra=float(params.apf.rho0_tra),
    )


def _failure_figure(out_dir, near, trap, c_ro, i_ro, a_trap, h_trap, gap) -> list[str]:
    """The APF failures' figure from the runs of :func:`_failure_cases`."""
    fig, axes = plot.new_figure(2)
    plot.draw_map(axes[0], near.occ)
    _draw_rollout(
        axes[0],
        c_ro,
        "#f77f00",
        lw=3.0,
        label=f"classic: {status_name(c_ro.status)}, {gap(c_ro, near.goal):.2f} from goal",
    )
    _draw_rollout(
        axes[0],
        i_ro,
        plot.COLORS["traj"],
        f"improved: {status_name(i_ro.status)}, {gap(i_ro, near.goal):.2f} from goal",
        lw=1.0,
        ls="--",
    )
    plot.draw_endpoints(axes[0], near.start, near.goal)
    axes[0].set_title("(a) goal next to an obstacle (k_rep = 5)", fontsize=8)
    zoom = axes[0].inset_axes([0.52, 0.52, 0.45, 0.45])  # where the two end points differ
    plot.draw_map(zoom, near.occ, paper_ticks=False, grid_lines=False)
    _draw_rollout(zoom, c_ro, "#f77f00", None, lw=3.0)
    _draw_rollout(zoom, i_ro, plot.COLORS["traj"], None, lw=1.0, ls="--")
    plot.draw_endpoints(zoom, near.start, near.goal, size=30)
    gr, gc = (float(v) for v in near.goal)
    zoom.set_xlim(gc - 0.7, gc + 0.7)
    zoom.set_ylim(gr + 0.7, gr - 0.7)
    zoom.set_xticks([])
    zoom.set_yticks([])
    axes[0].legend(**_LEGEND)
    plot.draw_map(axes[1], trap.occ, virtual=h_trap.search_occ)
    _draw_rollout(axes[1], a_trap, "#f77f00", f"APF alone: {status_name(a_trap.status)}")
    _draw_rollout(axes[1], h_trap.rollout, plot.COLORS["traj"], f"hybrid: {status_name(h_trap.status)}")
    plot.draw_endpoints(axes[1], trap.start, trap.goal)
    axes[1].set_title("(b) U-shaped trap", fontsize=8)
    axes[1].legend(**_LEGEND)
    return plot.save(fig, out_dir, "fig_apf_failures")
