"""The argument parser of the ``jaxplan`` subcommands that parse their own options
(``jaxplan tune``, ``jaxplan sweep``): an error is one line on stderr and exit status 2."""

from __future__ import annotations

import argparse
import json


class OneLineParser(argparse.ArgumentParser):
    """argparse that reports one line and exits 2 (no usage dump)."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message}\n")


def json_object(ap: argparse.ArgumentParser, option: str, text: str) -> dict:
    """The JSON object of an option's value (``ap.error`` naming ``option`` if it is not one)."""
    try:
        value = json.loads(text)
    except json.JSONDecodeError as e:
        ap.error(f"{option} is not valid JSON: {e}")
    if not isinstance(value, dict):
        ap.error(f"{option} must be a JSON object, got {text!r}")
    return value


__all__ = ["OneLineParser", "json_object"]
