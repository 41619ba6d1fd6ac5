"""Parameter sweeps: spec, chunked resumable runner, storage, CLI (``jaxplan sweep``)."""

from __future__ import annotations

import argparse
import json
import os

from jaxplan.sweep.kinds import KINDS, astar_kind, get_kind
from jaxplan.sweep.runner import SweepSpec, load_results, problems_for, run_sweep, write_csv


def _parse_param(text: str) -> tuple[str, list[float]]:
    """``name=v1,v2,...`` or ``name=start:stop:num`` (inclusive linspace)."""
    if "=" not in text:
        raise argparse.ArgumentTypeError(f"--param expects name=v1,v2,... got {text!r}")
    name, vals = text.split("=", 1)
    try:
        if vals.count(":") == 2:
            import numpy as np

            a, b, n = vals.split(":")
            values = [float(v) for v in np.linspace(float(a), float(b), int(n))]
        else:
            values = [float(v) for v in vals.split(",") if v]
    except ValueError as e:
        raise argparse.ArgumentTypeError(f"bad values in --param {text!r}: {e}") from e
    if not values:
        raise argparse.ArgumentTypeError(f"--param {text!r} has no values")
    return name.strip(), values


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        prog="jaxplan sweep",
        description="Sweep parameters over many random maps (chunked, resumable: rerun to resume).",
    )
    ap.add_argument("--kind", default="astar", choices=sorted(KINDS))
    ap.add_argument("--maps", type=int, default=1024, help="number of random maps")
    ap.add_argument("--size", type=int, default=32)
    ap.add_argument("--density", type=float, default=0.25)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--chunk", type=int, default=256, help="maps per compiled call")
    ap.add_argument(
        "--param", action="append", type=_parse_param, default=[], help="name=v1,v2 or name=a:b:n"
    )
    ap.add_argument("--static", default="{}", help='JSON of static options, e.g. {"heuristic": "octile"}')
    ap.add_argument("--out", required=True, help="output folder (reused to resume)")
    ap.add_argument("--no-progress", action="store_true")
    args = ap.parse_args(argv)
    params = dict(args.param) or {"w": [0.5]}
    try:
        static = json.loads(args.static)
    except json.JSONDecodeError as e:
        ap.error(f"--static is not valid JSON: {e}")
    spec = SweepSpec(args.kind, args.maps, args.size, args.density, args.seed, params, args.chunk, static)
    res = run_sweep(spec, args.out, progress=not args.no_progress)
    csv_path = os.path.join(args.out, "results.csv")
    write_csv(res, csv_path)
    n = len(res.get("map_index", []))
    print(f"{n} maps x {len(res['combos'])} combinations -> {csv_path}")
    return 0


__all__ = [
    "KINDS",
    "SweepSpec",
    "astar_kind",
    "get_kind",
    "load_results",
    "main",
    "problems_for",
    "run_sweep",
    "write_csv",
]
