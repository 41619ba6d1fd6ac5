"""The Python examples of the front pages run as written: every ``python`` code block of
README.md, the site's home page and Getting started, in order, one namespace per page (a
later block may use what an earlier one defined). Behind the slow marker (make test-all):
they plan on thousands of maps."""

from __future__ import annotations

import pathlib
import re

import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent
PAGES = ["README.md", "docs/index.md", "docs/getting-started.md"]
BLOCK = re.compile(r"^```python\n(.*?)^```", re.M | re.S)


@pytest.mark.slow
@pytest.mark.parametrize("page", PAGES)
def test_the_examples_of_a_page_run(page, capsys):
    blocks = BLOCK.findall((ROOT / page).read_text())
    assert blocks, f"{page} has no python example"
    namespace: dict = {"__name__": "__docs__"}
    for code in blocks:
        exec(compile(code, page, "exec"), namespace)
    printed = capsys.readouterr().out
    assert "OK" in printed, printed  # every page's examples plan something that succeeds
