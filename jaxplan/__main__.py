"""``python -m jaxplan``: the command line (:func:`jaxplan.cli.main`), as the ``jaxplan`` script runs it."""

import sys

from jaxplan.cli import main

if __name__ == "__main__":
    sys.exit(main())
