"""Regenerate every figure in this folder: ``python figures/make_figures.py [--quick]``.

Thin wrapper around ``jaxplan figures`` (see jaxplan/figures.py).
"""

import sys

from jaxplan.figures import main

if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
