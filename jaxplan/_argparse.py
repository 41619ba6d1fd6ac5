"""The argument parser of the ``jaxplan`` subcommands that parse their own options
(``jaxplan tune``, ``jaxplan sweep``): an error is one line on stderr and exit status 2."""

from __future__ import annotations

import argparse


class OneLineParser(argparse.ArgumentParser):
    """argparse that reports one line and exits 2 (no usage dump)."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message}\n")


__all__ = ["OneLineParser"]
