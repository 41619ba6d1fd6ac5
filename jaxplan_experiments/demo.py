"""``jaxplan demo``: the paper's experiments on the built-in 20 x 20 scenario.

Writes to ``--out`` (PNG and PDF; without it ``./figures``, refused inside the repository
checkout so the committed figures change only when asked:
:func:`jaxplan_experiments.common.output_dir`):

* ``fig11_preprocessing``: A* with and without closing the concave obstacle, expanded nodes
  drawn (paper Fig. 11, Table 1);
* ``fig12_diagonal``: the diagonal corner case with obstacle (15, 11) deleted, corner
  cutting allowed vs the default rule (Fig. 12);
* ``fig13_weights``: ``w = 0, 0.5, 0.75, 1`` (Fig. 13, Table 2);
* ``fig14_apf_vs_astar``, ``fig15_hybrid``, ``fig16_comparison``: APF alone vs A*, the hybrid on
  the static map and with the two moving obstacles, and the hybrid vs plain A* + APF
  (Figs. 14-16, Table 4), drawn by :mod:`jaxplan_experiments.demo_hybrid`;
* ``fig_apf_failures``: the two APF failure cases and their fixes;
* ``tables.md``: the analogues of Tables 1, 2 and 4 beside the paper's own numbers.

Times are medians of repeated calls of the already-compiled function on this machine
(compile time excluded and reported apart).
"""

from __future__ import annotations

import argparse
import functools
import os
import time

import jax
import jax.numpy as jnp
import numpy as np

from jaxplan import grid, plot
from jaxplan.maps import paper_scenario
from jaxplan.search import search_core
from jaxplan.status import status_name
from jaxplan_experiments import common, demo_hybrid
from jaxplan_experiments.common import LEGEND, OUT_HELP, PAPER_TABLE1, PAPER_TABLE2, clock, output_dir, timed


@functools.cache
def _astar_fn(heuristic="euclidean", diagonal="no_corner_cutting", batched_w=False):
    def fn(occ, start, goal, w):
        return search_core(occ, start, goal, w, heuristic=heuristic, diagonal=diagonal)

    if batched_w:
        fn = jax.vmap(fn, in_axes=(None, None, None, 0))
    return jax.jit(fn)


_close = jax.jit(grid.close_concave)


def _astar_panel(ax, occ, res, start, goal, title, virtual=None):
    plot.draw_map(ax, occ, virtual=virtual)
    plot.draw_search(ax, res.closed, res.opened)
    plot.draw_path(ax, res.path, int(res.path_len))
    plot.draw_endpoints(ax, start, goal)
    ax.set_title(title, fontsize=8)


def experiment_preprocessing(out_dir, lines):
    """Fig. 11 and Table 1: A* with and without closing the concave obstacle."""
    sc = paper_scenario()
    occ, s, g = jnp.asarray(sc.occ), jnp.asarray(sc.start), jnp.asarray(sc.goal)
    w = jnp.float32(sc.params["w"])
    closed_map, t_pre, _ = timed(_close, occ, s, g)
    fn = _astar_fn()
    raw, t_raw, c_raw = timed(fn, occ, s, g, w)
    pre, t_prep, _ = timed(fn, closed_map, s, g, w)
    files = []
    if out_dir is not None:
        fig, axes = plot.new_figure(2)
        _astar_panel(
            axes[0],
            occ,
            raw,
            s,
            g,
            f"(a) raw map: {int(raw.expanded)} expanded, {int(raw.generated)} generated",
        )
        _astar_panel(
            axes[1],
            occ,
            pre,
            s,
            g,
            f"(b) preprocessed: {int(pre.expanded)} expanded, {int(pre.generated)} generated",
            virtual=closed_map,
        )
        axes[0].legend(**LEGEND)
        files = plot.save(fig, out_dir, "fig11_preprocessing")
    lines += [
        "## Table 1: map preprocessing (Fig. 11)",
        "",
        "Search nodes are reported both as expanded (closed list, start and goal included) and",
        "generated (ever opened). Times: median of 7 calls of the compiled search, this machine;",
        f"the closing itself takes {clock(t_pre)} ms (compiled); first call of the search (compile) {clock(c_raw, 1, 2)} s.",
        "",
        "| preprocessing | expanded | generated | path cells | cost | search time (ms) | paper: nodes | paper: time (s) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for (name, res, t), (_, pn, pt) in zip([("no", raw, t_raw), ("yes", pre, t_prep)], PAPER_TABLE1):
        lines.append(
            f"| {name} | {int(res.expanded)} | {int(res.generated)} | {int(res.path_len)} | {float(res.cost):.4f} "
            f"| {clock(t)} | {pn} | {pt} |"
        )
    red = 1 - int(pre.expanded) / int(raw.expanded)
    lines += [
        "",
        f"Expanded nodes drop by {int(raw.expanded) - int(pre.expanded)} ({red:.1%}); paper: 11 (11.6 %). "
        f"Virtual obstacles added: {int(np.sum(np.asarray(closed_map) & ~sc.occ))}. Same cost: "
        f"{bool(np.isclose(float(raw.cost), float(pre.cost)))}.",
        "",
    ]
    return files, dict(raw=raw, pre=pre, closed_map=closed_map)


def experiment_diagonal(out_dir, lines):
    """Fig. 12: obstacle (15, 11) deleted; corner cutting vs the no-corner-cutting rule."""
    sc = paper_scenario(fig12=True)
    occ, s, g = jnp.asarray(sc.occ), jnp.asarray(sc.start), jnp.asarray(sc.goal)
    w = jnp.float32(sc.params["w"])
    cut, _, _ = timed(_astar_fn(diagonal="allow"), occ, s, g, w, repeats=1)
    safe, _, _ = timed(_astar_fn(diagonal="no_corner_cutting"), occ, s, g, w, repeats=1)
    a = grid.paper_to_rc(14, 10, 20)
    b = grid.paper_to_rc(15, 11, 20)
    files = []
    if out_dir is not None:
        fig, axes = plot.new_figure(2)
        _astar_panel(axes[0], occ, cut, s, g, f"(a) diagonal='allow': cost {float(cut.cost):.3f}")
        _astar_panel(axes[1], occ, safe, s, g, f"(b) 'no_corner_cutting': cost {float(safe.cost):.3f}")
        for ax in axes:
            ax.annotate(
                "", xy=(b[1], b[0]), xytext=(a[1], a[0]), arrowprops=dict(arrowstyle="->", color="red", lw=1)
            )
        files = plot.save(fig, out_dir, "fig12_diagonal")
    p = np.asarray(cut.path[: int(cut.path_len)]).tolist()
    squeezes = any(
        p[i] == list(a) and p[i + 1] == list(b) or p[i] == list(b) and p[i + 1] == list(a)
        for i in range(len(p) - 1)
    )
    lines += [
        "## Fig. 12: the diagonal corner case",
        "",
        "With obstacle (15, 11) deleted, the cells (14, 11) and (15, 10) touch only at a corner.",
        f"Corner cutting allowed: cost {float(cut.cost):.4f}, the path squeezes (14, 10) -> (15, 11): {squeezes}.",
        f"Default rule (no corner cutting): cost {float(safe.cost):.4f}, a path a robot of one cell can drive.",
        "",
    ]
    return files


def experiment_weights(out_dir, lines):
    """Fig. 13 and Table 2: w = 0, 0.5, 0.75, 1 on the preprocessed map."""
    sc = paper_scenario()
    occ, s, g = jnp.asarray(sc.occ), jnp.asarray(sc.start), jnp.asarray(sc.goal)
    closed_map = _close(occ, s, g)
    fn = _astar_fn()
    ws = [0.0, 0.5, 0.75, 1.0]
    results = []
    for wv in ws:
        res, t, _ = timed(fn, closed_map, s, g, jnp.float32(wv))
        results.append((wv, res, t))
    _, t_batch, c_batch = timed(_astar_fn(batched_w=True), closed_map, s, g, jnp.asarray(ws, jnp.float32))
    files = []
    if out_dir is not None:
        fig, axes = plot.new_figure(4, size=3.2)
        for ax, (wv, res, _) in zip(axes, results):
            _astar_panel(
                ax,
                occ,
                res,
                s,
                g,
                f"w = {wv}: {int(res.expanded)} expanded, cost {float(res.cost):.2f}",
                virtual=closed_map,
            )
        axes[0].legend(**LEGEND)
        files = plot.save(fig, out_dir, "fig13_weights")
    lines += [
        "## Table 2: weight coefficient w (Fig. 13), preprocessed map, Euclidean heuristic",
        "",
        "| w | expanded | generated | path cells | cost | status | search time (ms) | paper: nodes | paper: trajectory nodes | paper: time (s) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for (wv, res, t), (_, pn, ptn, pt) in zip(results, PAPER_TABLE2):
        lines.append(
            f"| {wv} | {int(res.expanded)} | {int(res.generated)} | {int(res.path_len)} | {float(res.cost):.4f} "
            f"| {status_name(res.status)} | {clock(t)} | {pn} | {ptn} | {pt} |"
        )
    lines += [
        "",
        f"All four w values in one vmapped call: {clock(t_batch)} ms (first call, with compile, {clock(c_batch, 1, 2)} s).",
        "As in the paper, a larger w (more weight on g) expands more nodes; w >= 0.5 gives the optimal",
        "cost, w < 0.5 trades optimality (bounded by (1-w)/w) for fewer expansions.",
        "",
    ]
    return files, results


def tables(out_dir: str | None = None, quick: bool = False) -> tuple[str, list[str]]:
    """Run every experiment: the text of ``tables.md`` and, with ``out_dir``, the figures
    written there (``None``: no figures, only the numbers, as the committed tables' test does).

    Args:
        out_dir: the folder of the figures, or ``None``.
        quick: shorter rollouts (1,500 steps at most instead of 2,000).

    Returns:
        ``(text, figure files)``.
    """
    t0 = time.perf_counter()
    lines = [
        "# jaxplan demo: the paper's experiments on the built-in scenario",
        "",
        f"Generated by `jaxplan demo` with jax {jax.__version__} on {jax.devices()[0].platform}. "
        "The map is a reconstruction (the paper prints none); see `jaxplan/maps/scenario.py`.",
        "Timings (`-` here) are this machine's: `jaxplan demo --times` writes them in; without it",
        "the file is the same on every run.",
        "",
    ]
    files = []
    f, _ = experiment_preprocessing(out_dir, lines)
    files += f
    files += experiment_diagonal(out_dir, lines)
    f, _ = experiment_weights(out_dir, lines)
    files += f
    files += demo_hybrid.run(out_dir, lines, quick=quick)
    lines += [f"Total demo wall time: {clock(time.perf_counter() - t0, 1, 1)} s.", ""]
    return "\n".join(lines), files


def run(out_dir: str = "figures", quick: bool = False) -> list[str]:
    """Run every experiment, write the figures and ``tables.md`` into ``out_dir``; returns
    the files written."""
    os.makedirs(out_dir, exist_ok=True)
    text, files = tables(out_dir, quick=quick)
    path = os.path.join(out_dir, "tables.md")
    with open(path, "w") as fh:
        fh.write(text)
    files.append(path)
    return files


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="jaxplan demo", description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=None, help=OUT_HELP)
    ap.add_argument("--quick", action="store_true", help="fewer repeats and shorter rollouts")
    ap.add_argument("--times", action="store_true", help="write this machine's timings into tables.md")
    ap.add_argument(
        "--animate",
        action="store_true",
        help="only the animation of the hybrid with moving obstacles (hybrid_moving.gif, .mp4 with ffmpeg)",
    )
    args = ap.parse_args(argv)
    common.SHOW_TIMES[0] = args.times
    try:
        out = output_dir(args.out, ap.prog)
    except ValueError as e:
        ap.error(str(e))
    files = (
        demo_hybrid.animate(out, frames=40 if args.quick else 120)
        if args.animate
        else run(out, quick=args.quick)
    )
    for f in files:
        print(f)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
