"""``jaxplan figures``: regenerate every figure of the docs into ``figures/``.

Runs the demo (the paper's experiments on the built-in scenario) and the w sweep over
random maps (``--quick`` for a small version). Thin: all the work is in :mod:`jaxplan.demo`
and ``sweeps/w_sweep.py``.
"""

from __future__ import annotations

import argparse
import os
import pathlib
import runpy
import sys


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="jaxplan figures", description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="figures")
    ap.add_argument("--quick", action="store_true", help="small sweep (64 maps) instead of 4096")
    ap.add_argument("--runs", default="runs", help="where sweep results are kept (resumable)")
    args = ap.parse_args(argv)
    from jaxplan import demo

    demo.run(args.out, quick=args.quick)
    script = pathlib.Path(__file__).resolve().parent.parent / "sweeps" / "w_sweep.py"
    if script.exists():
        sweep_out = os.path.join(args.runs, "w_sweep_quick" if args.quick else "w_sweep")
        argv_s = ["w_sweep.py", "--out", sweep_out] + (["--quick"] if args.quick else [])
        old = sys.argv
        try:
            sys.argv = argv_s
            runpy.run_path(str(script), run_name="__main__")
        except SystemExit as e:
            if e.code:
                raise
        finally:
            sys.argv = old
        for ext in ("png", "pdf"):
            src = os.path.join(sweep_out, f"w_sweep.{ext}")
            if os.path.exists(src):
                os.replace(src, os.path.join(args.out, f"w_sweep.{ext}"))
    print(f"figures written to {args.out}/")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
