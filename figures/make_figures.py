"""Regenerate every figure in this folder: ``python figures/make_figures.py [--quick]``.

Thin wrapper around ``jaxplan figures --out <this folder>`` (see jaxplan_experiments/figures.py): running
this script is the request to rewrite the committed figures (``--out`` still overrides).
"""

import pathlib
import sys

from jaxplan_experiments.figures import main

if __name__ == "__main__":
    raise SystemExit(main(["--out", str(pathlib.Path(__file__).resolve().parent)] + sys.argv[1:]))
