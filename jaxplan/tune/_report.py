"""What a tuning run shows: the learning curve and ``summary.md``."""

from __future__ import annotations

import json
import os

import numpy as np

from jaxplan.tune._io import params_doc, save_params
from jaxplan.tune._settings import families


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


def fmt_rate(s: dict) -> str:
    lo, hi = s["ci95"]
    return f"{s['rate']:.3f} [{lo:.3f}, {hi:.3f}] ({s['success']}/{s['n']})"


#: what one step of each method is (summary.md)
STEPS = {
    "surrogate": "gradient steps",
    "grid": "grid cells",
    "random": "random candidates",
    "es": "generations",
    "surrogate+es": "generations after the surrogate",
}
#: the kinds of rollouts a run counts (TuneResult.rollouts keys)
SPENT = {"surrogate": "surrogate", "search": "real (search)", "validation": "real (validation)"}


def num(x: float, digits: int = 2) -> str:
    """``x`` with ``digits`` decimals, or "-" for a mean over no problem (NaN)."""
    return "-" if x != x else f"{x:.{digits}f}"


def _summary_lines(settings, result, doc) -> list[str]:
    """``summary.md`` of a run (what :func:`run` knows so far)."""
    gen = settings.generator + (
        f" {json.dumps(settings.generator_params)}" if settings.generator_params else ""
    )
    dens = f", density {settings.density}" if {"clutter", "mixture"} & set(families(settings)) else ""
    r = doc["result"]
    method = doc.get("method", {}).get("name", "surrogate")

    def cost_col(header: str = "", row: dict | None = None) -> str:
        """The integrated-cost column of cost maps' tables: its header text, or a row's cell."""
        if not settings.costs:
            return ""
        return header if row is None else f"{num(row['cost'])} | "

    lines = [
        f"# jaxplan tune: {settings.planner} on {settings.size} x {settings.size} {gen} maps{dens}",
        "",
        *(
            [
                "- cost maps: 1 + cost_scale x the nav2 inflation layer, "
                + ", ".join(f"{k} {v:g}" for k, v in settings.cost_options().items())
                + f"; objective {settings.objective}"
            ]
            if settings.costs
            else []
        ),
        f"- method {method}: training problems {result.n_train}, validation {result.n_val}; "
        f"{result.steps_run} {STEPS[method]} (best at {result.best_step}"
        f"{', stopped early' if result.stopped_early else ''}"
        f"{', interrupted' if result.interrupted else ''}), {result.wall_s:.1f} s",
        "- rollouts spent: "
        + " + ".join(f"{v} {SPENT[k]}" for k, v in result.rollouts.items() if k != "total")
        + f" = {result.rollouts['total']}",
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
            + (
                f"averaged over the {t['n_common']} problems every method solved."
                if t["n_common"]
                else "not compared: no problem was solved by every method (-)."
            ),
            "",
            "| gains | success [95 % CI] | collisions | stalled | out of steps | length | length / traj "
            + cost_col("| integrated cost ")
            + "| turning (rad) | min clearance | rollouts spent |",
            "|---|---|---|---|---|---|---|---|---|---|" + cost_col("---|"),
        ]
        for k, s in t["summary"].items():
            c = t["common"][k]
            lines.append(
                f"| {k} | {fmt_rate(s)} | {s['collisions']} | {s['stalled']} | {s['out_of_steps']} | "
                f"{num(c['length'])} | {num(c['length_ratio'], 3)} | "
                + cost_col(row=c)
                + f"{num(c['turn_angle'])} | {num(c['min_clear_static'])} | {t['rollouts'][k]} |"
            )
        if "pair" in t:
            lines += [
                "",
                f"Tuned against the best grid cell on the {t['n_pair']} problems both solved:",
                "",
                "| gains | length | length / traj "
                + cost_col("| integrated cost ")
                + "| turning (rad) | turns | min clearance | steps |",
                "|---|---|---|---|---|---|---|" + cost_col("---|"),
            ]
            for k, c in t["pair"].items():
                lines.append(
                    f"| {k} | {num(c['length'])} | {num(c['length_ratio'], 3)} | "
                    + cost_col(row=c)
                    + f"{num(c['turn_angle'])} | {num(c['n_turns'], 1)} | {num(c['min_clear_static'])} | "
                    f"{num(c['steps'], 0)} |"
                )
    if "interrupted" in doc:
        lines += ["", f"Interrupted (Ctrl-C) during {doc['interrupted']}: the results above are partial."]
    return lines


def write_outputs(out_dir, settings, result, extra) -> tuple[dict, list[str]]:
    doc = params_doc(result, settings, extra)
    path = os.path.join(out_dir, "params.json")
    save_params(path, doc)
    summary = os.path.join(out_dir, "summary.md")
    with open(summary + ".tmp", "w") as fh:
        fh.write("\n".join(_summary_lines(settings, result, doc)) + "\n")
    os.replace(summary + ".tmp", summary)
    return doc, [path, summary]


__all__ = [
    "plot_curve",
    "save_curve",
]
