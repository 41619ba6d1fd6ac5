"""MkDocs hooks of the jaxplan site (``hooks:`` in mkdocs.yml).

The tutorials are the repository's notebooks (``docs/tutorials/*.ipynb`` link to
``notebooks/``), executed by mkdocs-jupyter at build time. They run in their small mode, the
one the tests run: the kernel inherits this process's environment, so the variable is set
here, before any notebook starts, unless the caller set it (``JAXPLAN_NOTEBOOK_SMALL=0``
builds the site with the full-size runs).
"""

from __future__ import annotations

import os


def on_startup(**kwargs) -> None:
    os.environ.setdefault("JAXPLAN_NOTEBOOK_SMALL", "1")
