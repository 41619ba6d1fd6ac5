"""``jaxplan sweep``: parse the command line into a :class:`SweepSpec`, validate it whole,
then run it (resumable: rerun the same command after an interruption). As one of N
processes (``--num-processes``, see :mod:`jaxplan.sweep`) it runs its share of
the chunks; process 0 then waits for the others' and writes ``results.csv``."""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np

from jaxplan import presets
from jaxplan._argparse import OneLineParser, json_object
from jaxplan.sweep import _distributed as distributed
from jaxplan.sweep._kinds import KINDS
from jaxplan.sweep._runner import ChunkFailedError, my_chunks, run_sweep
from jaxplan.sweep._spec import SweepSpec, check
from jaxplan.sweep._store import write_csv


def parse_param(text: str) -> tuple[str, list[float]]:
    """``name=v1,v2,...`` or ``name=start:stop:num`` (inclusive linspace)."""
    if "=" not in text:
        raise argparse.ArgumentTypeError(f"--param expects name=v1,v2,... or name=a:b:n, got {text!r}")
    name, vals = text.split("=", 1)
    try:
        if vals.count(":") == 2:
            a, b, n = vals.split(":")
            if int(n) < 1:
                raise ValueError(f"the count {n} must be >= 1")
            values = [float(v) for v in np.linspace(float(a), float(b), int(n))]
        else:
            values = [float(v) for v in vals.split(",") if v.strip()]
    except ValueError as e:
        raise argparse.ArgumentTypeError(f"bad values in --param {text!r}: {e}") from e
    if not values:
        raise argparse.ArgumentTypeError(f"--param {text!r} has no values")
    return name.strip(), values


def build_parser() -> argparse.ArgumentParser:
    """The parser of ``jaxplan sweep`` (``jaxplan sweep --help`` prints its options)."""
    ap = OneLineParser(
        prog="jaxplan sweep",
        description="Sweep parameters over many random maps (chunked, resumable: rerun to resume).",
    )
    ap.add_argument("--kind", default="astar", choices=sorted(KINDS))
    ap.add_argument("--maps", type=int, default=1024, help="number of random maps")
    ap.add_argument("--size", type=int, default=32, help="maps are SIZE x SIZE")
    ap.add_argument("--density", type=float, default=0.25, help="obstacle probability per cell")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--generator",
        default="clutter",
        help="map generator: clutter (uniform, --density) or traps, rectangles, rooms, maze, mixture",
    )
    ap.add_argument(
        "--generator-params",
        default="{}",
        help='JSON keyword arguments of the generator, e.g. {"n": 4, "min_size": 5, "min_sep": 8}',
    )
    ap.add_argument("--chunk", type=int, default=None, help="maps per compiled call (default: from --memory)")
    ap.add_argument("--memory", type=float, default=2.0, help="memory budget in GiB (default 2)")
    ap.add_argument(
        "--param",
        action="append",
        type=parse_param,
        default=[],
        help="swept parameter: name=v1,v2 or name=a:b:n (repeat for a grid)",
    )
    ap.add_argument("--static", default="{}", help='JSON of static options, e.g. {"max_steps": 1000}')
    ap.add_argument("--out", required=True, help="output folder (reused to resume)")
    ap.add_argument("--no-csv", action="store_true", help="keep the chunk files only (no results.csv)")
    ap.add_argument("--no-progress", action="store_true")
    ap.add_argument(
        "--retry-failed",
        action="store_true",
        help="run the chunks recorded as failed (failed_XXXXX.json) again; without it a rerun skips them",
    )
    presets.add_options(ap)  # --params, --set: one-value axes (a --param of the same name wins)
    distributed.add_options(ap)
    return ap


def spec_from_args(ap: argparse.ArgumentParser, args: argparse.Namespace) -> SweepSpec:
    """The :class:`~jaxplan.sweep.SweepSpec` of parsed options, checked whole (a bad
    one is ``ap.error``: one line, exit status 2)."""
    names = [n for n, _ in args.param]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        ap.error(f"--param {dup[0]} is given twice")
    kind = KINDS[args.kind]
    if args.params is not None and not kind.inner:
        ap.error(f"--params: the {args.kind} sweep has no gains (only {', '.join(kind.outer)}); use --set")
    try:
        fixed = presets.sweep_values(args, tuple(kind.outer) + tuple(kind.inner))
    except ValueError as e:
        ap.error(str(e))
    params = {**fixed, **dict(args.param)}
    if not params:  # a one-combination sweep of the kind's first parameter at its default
        params = {"k_rep": [20.0]} if args.kind == "apf" else {"w": [0.5]}
    static = json_object(ap, "--static", args.static)
    gen_params = json_object(ap, "--generator-params", args.generator_params)
    spec = SweepSpec(
        args.kind,
        args.maps,
        args.size,
        args.density,
        args.seed,
        params,
        args.chunk,
        static,
        args.memory,
        args.generator,
        gen_params,
    )
    try:
        check(spec)
    except ValueError as e:
        text = str(e)
        for field, option in _OPTIONS.items():
            if text.startswith(field + " ") or text.startswith(field + ":"):
                text = option + text[len(field) :]
        if "parameter" in text and not text.startswith("--"):
            text = "--param: " + text
        elif ("static" in text or "APFConfig" in text) and not text.startswith("--"):
            text = "--static: " + text
        ap.error(text)
    return spec


#: spec fields -> the options that set them (for error messages)
_OPTIONS = {
    "generator_params": "--generator-params",
    "generator": "--generator",
    "n_maps": "--maps",
    "size": "--size",
    "density": "--density",
    "seed": "--seed",
    "chunk": "--chunk",
    "memory_gib": "--memory",
}


def main(argv: list[str] | None = None) -> int:
    """``jaxplan sweep`` after the process group is joined (:func:`jaxplan.sweep.main`);
    returns the exit status."""
    ap = build_parser()
    args = ap.parse_args(argv)
    spec = spec_from_args(ap, args)
    try:
        group = distributed.resolve(args)
        distributed.join(group)  # a no-op when jaxplan.sweep.main joined before importing us
    except ValueError as e:
        ap.error(str(e))
    pid, n_proc = group.process_id, group.num_processes
    try:
        summary = run_sweep(
            spec,
            args.out,
            progress=not args.no_progress,
            load=False,
            process_index=pid,
            process_count=n_proc,
            wait=group.wait,
            retry_failed=args.retry_failed,
        )
    except KeyboardInterrupt:
        return 130
    except ChunkFailedError as e:  # the other chunks ran and are kept; the message says what to do
        print(f"jaxplan sweep: {e}", file=sys.stderr)
        return 1
    except TimeoutError as e:  # process 0's manifest did not come
        print(f"jaxplan sweep: {e}", file=sys.stderr)
        return 1
    except ValueError as e:  # e.g. the folder holds another sweep
        ap.error(str(e))
    n_chunks = summary["n_chunks"]
    if pid != 0:  # process 0 merges
        mine = my_chunks(n_chunks, pid, n_proc)
        print(f"process {pid} of {n_proc}: its {len(mine)} of the {n_chunks} chunks are in {args.out}")
        return 0
    if n_proc > 1:
        missing = distributed.wait_for_chunks(args.out, n_chunks, group.wait, quiet=args.no_progress)
        if missing:
            print(distributed.missing_report(args.out, missing, n_chunks, group), file=sys.stderr)
            return 1
        summary["chunks_done"] = n_chunks
    n_combos = len(spec.combos())
    msg = f"{spec.n_maps} maps x {n_combos} combinations"
    if summary["runs"]:
        rate = summary["runs"] / max(summary["run_s"], 1e-9)
        msg += f": {summary['runs']} runs in {summary['run_s']:.1f} s ({rate:.0f} runs/s) after {summary['compile_s']:.1f} s of compilation"
    failed = summary.get("failed", [])
    if failed:
        msg += (
            f" ({len(failed)} chunk{'s' * (len(failed) > 1)} recorded as failed and skipped: "
            f"{', '.join(f'failed_{c:05d}.json' for c in failed[:6])}{' ...' * (len(failed) > 6)}; --retry-failed runs them again)"
        )
    elif summary["chunks_done"] < summary["n_chunks"]:
        msg += f" ({summary['chunks_done']} of {summary['n_chunks']} chunks done; rerun to finish)"
    if not args.no_csv:
        csv_path = os.path.join(args.out, "results.csv")
        rows = write_csv(args.out, csv_path)
        msg += f" -> {csv_path} ({rows} rows)"
    print(msg, file=sys.stdout)
    return 0


__all__ = ["build_parser", "main", "parse_param", "spec_from_args"]
