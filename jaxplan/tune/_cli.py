"""Command line: ``jaxplan tune``."""

from __future__ import annotations

import argparse
import os
import shlex
import sys

from jaxplan._argparse import OneLineParser, json_object
from jaxplan.tune._pipeline import METHODS, run
from jaxplan.tune._report import fmt_rate
from jaxplan.tune._settings import DEFAULT_SETTINGS, TuneSettings, check_settings, families
from jaxplan.tune._surrogate import DEFAULT_SURROGATE


def build_parser() -> argparse.ArgumentParser:
    d = DEFAULT_SETTINGS
    ap = OneLineParser(
        prog="jaxplan tune",
        description="Tune the APF / fusion gains by gradient descent on a differentiable surrogate "
        "(optax), early-stopped on the real planner's success on validation maps.",
    )
    ap.add_argument(
        "--out", required=True, help="output folder: params.json, learning_curve.png/.pdf, summary.md"
    )
    ap.add_argument("--planner", default=d.planner, help="hybrid (default) or apf")
    ap.add_argument(
        "--generator",
        default=d.generator,
        help="map generator (the sweep's): clutter (uniform at --density, default) or traps (concave "
        "U / C / L traps), rectangles, rooms, maze, mixture; several joined by + (e.g. clutter+traps+rooms) "
        "share the maps of each split equally",
    )
    ap.add_argument(
        "--generator-params",
        default=None,
        help='JSON keyword arguments of the generator, e.g. {"n": 4, "min_sep": 8}',
    )
    ap.add_argument(
        "--costs",
        nargs="?",
        const="{}",
        default=None,
        metavar="JSON",
        help="tune on cost maps: every map's cells cost 1 + cost_scale x its nav2 inflation layer; the "
        "optional JSON sets cost_scale, inflation_radius, inflation_decay, inscribed_radius, max_inflation "
        '(e.g. {"cost_scale": 8}; default the sweep\'s 4, 5, 0.5, 0, 10)',
    )
    ap.add_argument(
        "--objective",
        default=d.objective,
        help="what ranks gains of equal success: length (mean length of the successes, default) or cost "
        "(their mean integrated cost; needs --costs)",
    )
    ap.add_argument(
        "--w-cost",
        type=float,
        default=d.surrogate.w_cost,
        help="weight of the surrogate's excess-cost term on cost maps (default 1; 0: the surrogate ignores "
        "the costs)",
    )
    ap.add_argument("--size", type=int, default=d.size, help="maps are SIZE x SIZE (default 20)")
    ap.add_argument("--density", type=float, default=d.density, help="obstacle probability (default 0.15)")
    ap.add_argument("--maps", type=int, default=d.n_train, help="training maps drawn (default 256)")
    ap.add_argument("--val-maps", type=int, default=d.n_val, help="validation maps drawn (default 128)")
    ap.add_argument("--test-maps", type=int, default=512, help="held-out test maps drawn (0: no test)")
    ap.add_argument(
        "--grid-maps",
        type=int,
        default=128,
        help="training maps of the grid-sweep baseline (4 values per tuned gain; 0: no grid)",
    )
    ap.add_argument("--steps", type=int, default=d.steps, help="gradient steps at most (default 150)")
    ap.add_argument("--batch", type=int, default=d.batch, help="maps per gradient step (default 16)")
    ap.add_argument("--lr", type=float, default=d.lr, help="peak Adam learning rate (default 0.1)")
    ap.add_argument("--warmup", type=int, default=d.warmup, help="warm-up steps (default 10)")
    ap.add_argument("--clip", type=float, default=d.clip, help="global gradient-norm clip (default 1)")
    ap.add_argument("--eval-every", type=int, default=d.eval_every, help="steps between validations")
    ap.add_argument("--patience", type=int, default=d.patience, help="validations without improvement")
    ap.add_argument("--horizon", type=int, default=d.surrogate.horizon, help="surrogate steps (default 400)")
    ap.add_argument(
        "--max-steps",
        type=max_steps_arg,
        default=d.max_steps,
        help="real rollout cap, or 'auto': planner.step_cap of the run's longest trajectory (default 1500)",
    )
    ap.add_argument("--tune", default=None, help="comma-separated gains to tune (default: the planner's)")
    ap.add_argument(
        "--grid-param",
        action="append",
        default=None,
        metavar="NAME=V1,V2,...",
        help="values of one gain in the grid baseline (repeatable; replaces the default grid, "
        "4 values per tuned gain)",
    )
    ap.add_argument(
        "--method",
        default="surrogate",
        choices=METHODS,
        help="surrogate (optax on the differentiable surrogate, default), grid (the best cell of the grid "
        "sweep), random (random search), es (an evolution strategy on the real planner), surrogate+es "
        "(the surrogate, then the evolution strategy from its result)",
    )
    ap.add_argument(
        "--budget",
        type=int,
        default=None,
        help="rollouts of random, es and surrogate+es in all, validation included (default: the most "
        "the surrogate may spend, --steps x --batch + its validations)",
    )
    ap.add_argument("--seed", type=int, default=d.seed, help="root seed (default 0)")
    ap.add_argument("--no-progress", action="store_true")
    return ap


#: settings fields -> the options that set them (for error messages)
_OPTIONS = {
    "planner": "--planner",
    "generator_params": "--generator-params",
    "generator": "--generator",
    "size": "--size",
    "density": "--density",
    "n_train": "--maps",
    "n_val": "--val-maps",
    "steps": "--steps",
    "batch": "--batch",
    "lr": "--lr",
    "warmup": "--warmup",
    "clip": "--clip",
    "eval_every": "--eval-every",
    "patience": "--patience",
    "horizon": "--horizon",
    "max_steps": "--max-steps",
    "tuned": "--tune",
    "tuned gain": "--tune: gain",
    "seed": "--seed",
    "costs": "--costs",
    "objective": "--objective",
    "surrogate weight w_cost": "--w-cost",
}


def max_steps_arg(text: str) -> int:
    """The value of a ``--max-steps`` option: a positive integer, or ``auto`` (0: the cap is
    derived from the run's maps, :func:`jaxplan.tune.resolve_max_steps`).

    Args:
        text: the option's text.

    Returns:
        The cap, or 0 for ``auto``.

    >>> max_steps_arg("auto"), max_steps_arg("1500")
    (0, 1500)
    """
    if text.strip().lower() == "auto":
        return 0
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer or 'auto', got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1 or 'auto', got {v}")
    return v


def settings_from_args(ap: argparse.ArgumentParser, args) -> TuneSettings:
    tuned = () if args.tune is None else tuple(t.strip() for t in args.tune.split(",") if t.strip())
    if args.tune is not None and not tuned:
        ap.error("--tune needs at least one gain")
    gen_params = {}
    if args.generator_params is not None:
        gen_params = json_object(ap, "--generator-params", args.generator_params)
    costs = {}
    if args.costs is not None:
        costs = json_object(ap, "--costs", args.costs)
        if not costs:  # the defaults: an empty dict would mean binary maps
            from jaxplan.sweep import COST_DEFAULTS

            costs = {"cost_scale": COST_DEFAULTS["cost_scale"]}
    s = TuneSettings(
        planner=args.planner,
        generator=args.generator,
        generator_params=gen_params,
        size=args.size,
        density=args.density,
        seed=args.seed,
        n_train=args.maps,
        n_val=args.val_maps,
        batch=args.batch,
        steps=args.steps,
        lr=args.lr,
        warmup=args.warmup,
        clip=args.clip,
        eval_every=args.eval_every,
        patience=args.patience,
        tuned=tuned,
        max_steps=args.max_steps,
        surrogate=DEFAULT_SURROGATE._replace(horizon=args.horizon, w_cost=args.w_cost),
        costs=costs,
        objective=args.objective,
    )
    try:
        check_settings(s)
    except ValueError as e:
        text = str(e)
        for field in sorted(_OPTIONS, key=len, reverse=True):
            if text.startswith(field + " "):
                text = _OPTIONS[field] + text[len(field) :]
                break
        ap.error(text)
    if args.test_maps < 0:
        ap.error(f"--test-maps must be an integer >= 0, got {args.test_maps}")
    if args.grid_maps < 0:
        ap.error(f"--grid-maps must be an integer >= 0, got {args.grid_maps}")
    if args.budget is not None and args.budget < 1:
        ap.error(f"--budget must be an integer >= 1, got {args.budget}")
    if args.method == "grid" and not args.grid_maps:
        ap.error("--method grid needs --grid-maps > 0")
    if args.grid_maps and len(families(s)) > 1:
        ap.error(f"--generator {s.generator}: the grid baseline sweeps one generator; add --grid-maps 0")
    if os.path.exists(args.out) and not os.path.isdir(args.out):
        ap.error(f"--out {args.out!r} exists and is not a folder")
    return s


def grid_from_args(ap: argparse.ArgumentParser, args, settings: TuneSettings) -> dict | None:
    """The grid of ``--grid-param NAME=V1,V2`` options (None: the default :data:`GRID`)."""
    if not args.grid_param:
        return None
    grid = {}
    for item in args.grid_param:
        name, sep, values = item.partition("=")
        name = name.strip()
        if not sep or not name:
            ap.error(f"--grid-param {item!r}: expected NAME=V1,V2,...")
        try:
            grid[name] = [float(v) for v in values.split(",") if v.strip()]
        except ValueError:
            ap.error(f"--grid-param {item!r}: values must be numbers")
    from jaxplan.sweep import check_spec

    try:
        check_spec(settings.planner, grid, {"max_steps": settings.max_steps or 1})
    except ValueError as e:
        ap.error(f"--grid-param: {e}")
    return grid


def main(argv=None) -> int:
    """``jaxplan tune``: returns the exit status (0 done, 2 bad option, 130 interrupted)."""
    ap = build_parser()
    args = ap.parse_args(argv)
    settings = settings_from_args(ap, args)
    grid = grid_from_args(ap, args, settings)
    try:
        out = run(
            settings,
            args.out,
            n_test=args.test_maps,
            grid_maps=args.grid_maps,
            grid=grid,
            progress=not args.no_progress,
            method=args.method,
            budget=args.budget,
            command=shlex.join(["jaxplan", "tune", *(sys.argv[2:] if argv is None else argv)]),
        )
    except KeyboardInterrupt as e:
        part = getattr(e, "partial", None)
        if part is None:
            print("\ninterrupted before the first validation: nothing written", file=sys.stderr)
        else:
            r = part["doc"]["result"]
            print(
                f"\ninterrupted: wrote the best gains validated so far (step {r['best_step']}, validation "
                f"success {r['val_rate']:.3f}) to " + ", ".join(part["files"]),
                file=sys.stderr,
            )
        return 130
    except ValueError as e:
        ap.error(str(e))
    doc = out["doc"]
    tuned = ", ".join(f"{n}={doc['params'][n]:.4g}" for n in doc["tuned"])
    r = doc["result"]
    print(
        f"tuned {tuned} ({args.method}: step {r['best_step']} of {r['steps_run']}, validation success "
        f"{r['val_rate']:.3f}, {r['rollouts']['total']} rollouts, {r['wall_s']:.1f} s)"
    )
    if "grid" in doc:
        g = doc["grid"]
        print(
            f"grid: best of {g['combos']} cells on {g['n_maps']} maps, {g['rollouts']} rollouts, {g['wall_s']:.1f} s"
        )
    if "test" in doc:
        t = doc["test"]
        for k, s in t["summary"].items():
            print(f"test {k}: success {fmt_rate(s)}, {t['rollouts'][k]} rollouts")
    print("wrote " + ", ".join(out["files"]))
    return 0


__all__ = [
    "main",
    "max_steps_arg",
]
