"""``jaxplan figures``: regenerate every figure of the docs.

Runs the demo (the paper's experiments on the built-in scenario), the w sweep over 4096
random maps, the APF gain sweep and the paper's claims at scale on 10,000 maps per claim
(``--quick``: small versions; ``--skip-claims`` leaves the claims out, they take the longest).
Thin: all the work is in :mod:`jaxplan_experiments.demo`, ``sweeps/w_sweep.py``,
``sweeps/apf_sweep.py`` and ``sweeps/claims.py``; sweep results stay under ``--runs``
(resumable).

Where the figures go (:func:`output_dir`): ``--out DIR``; without it, ``./figures`` of the
current directory, except inside the repository checkout, where the command refuses to run:
the checkout's ``figures/`` holds the committed figures, rewritten only when asked
(``--out figures``, ``make figures`` or ``python figures/make_figures.py``). ``jaxplan demo``
follows the same rule.
"""

from __future__ import annotations

import argparse
import os
import pathlib
import runpy
import shutil
import sys

from jaxplan_experiments.common import OUT_HELP, checkout_root, output_dir


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="jaxplan figures", description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=None, help=OUT_HELP)
    ap.add_argument("--quick", action="store_true", help="small sweep (64 maps) instead of 4096")
    ap.add_argument("--runs", default="runs", help="where sweep results are kept (resumable)")
    ap.add_argument("--skip-claims", action="store_true", help="do not run sweeps/claims.py")
    args = ap.parse_args(argv)
    try:
        args.out = output_dir(args.out, ap.prog)
    except ValueError as e:
        ap.error(str(e))
    from jaxplan_experiments import demo

    demo.run(args.out, quick=args.quick)
    root = checkout_root()
    sweeps = (root or pathlib.Path(__file__).resolve().parent.parent) / "sweeps"
    scripts = ("w_sweep", "apf_sweep") + (() if args.skip_claims else ("claims",))
    for name in scripts:
        script = sweeps / f"{name}.py"
        if not script.exists():  # an installed package without the repository's scripts
            continue
        sweep_out = os.path.join(args.runs, f"{name}_quick" if args.quick else name)
        old = sys.argv
        try:
            sys.argv = [script.name, "--out", sweep_out] + (["--quick"] if args.quick else [])
            runpy.run_path(str(script), run_name="__main__")
        except SystemExit as e:
            if e.code:
                raise
        finally:
            sys.argv = old
        for src in sorted(pathlib.Path(sweep_out).glob(f"{name}*.p[nd][gf]")):
            shutil.copy(src, os.path.join(args.out, src.name))
        for summary, dest in (("summary.md", f"{name}_summary.md"), ("findings.md", f"{name}_findings.md")):
            if os.path.exists(os.path.join(sweep_out, summary)):
                shutil.copy(os.path.join(sweep_out, summary), os.path.join(args.out, dest))
    print(f"figures written to {args.out}/")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
