"""The documentation covers the public API: every exported name is on a reference page of
the site (``docs/api/``) and has a docstring of its own; the functions exported by
``jaxplan`` and its subpackages document their arguments and results (Google style) and
annotate every argument (and so do the modules ``jaxplan`` exports: grid, path, metrics,
hybrid). ``make docs`` builds the site strictly (a broken reference fails)."""

from __future__ import annotations

import importlib
import importlib.util
import inspect
import pathlib
import re

import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent
_spec = importlib.util.spec_from_file_location("api_pages", ROOT / "docs" / "_ext" / "api_pages.py")
api_pages = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(api_pages)

#: the packages, and the modules ``jaxplan`` exports, whose exported functions carry Args /
#: Returns and full annotations
PACKAGES = (
    "jaxplan",
    "jaxplan.apf",
    "jaxplan.maps",
    "jaxplan.search",
    "jaxplan.sweep",
    "jaxplan.grid",
    "jaxplan.path",
    "jaxplan.metrics",
    "jaxplan.hybrid",
)
DIRECTIVE = re.compile(
    r"^::: ([\w.]+)\n    options:\n      members:(?: false|\n((?:        - \w+\n)+))", re.M
)


def documented() -> dict[str, set[str]]:
    """``{module: names}`` that the reference pages render."""
    out: dict[str, set[str]] = {}
    for page in sorted((ROOT / "docs" / "api").glob("*.md")):
        for module, members in DIRECTIVE.findall(page.read_text()):
            names = {m.strip()[2:] for m in members.splitlines() if m.strip()}
            out.setdefault(module, set()).update(names)
    return out


def public_names() -> list[tuple[str, str]]:
    """``(defining module, name)`` of every exported name of every public module."""
    seen = set()
    for module_name in api_pages.public_modules():
        module = importlib.import_module(module_name)
        for name in api_pages.exported(module):
            seen.add((api_pages.home(module, name), name))
    return sorted(seen)


def _own_doc(module_name: str, name: str) -> str:
    """The docstring written for a name: a function's or class's own ``__doc__`` (not the
    one NamedTuple generates), or a constant's string literal after its assignment."""
    module = importlib.import_module(module_name)
    value = getattr(module, name)
    if api_pages.is_code(value):
        doc = value.__doc__ or ""
        return "" if re.fullmatch(rf"{name}\(.*\)", doc.strip(), re.S) else doc
    return api_pages.attribute_docstring(module, name)


def test_every_public_module_is_on_a_reference_page():
    pages = documented()
    missing = [m for m in api_pages.public_modules() if m not in pages]
    assert not missing, f"modules without a `::: module` directive in docs/api: {missing}"
    listed = {m for _, _, mods in api_pages.PAGES.values() for m in mods}
    assert listed == set(api_pages.public_modules()), "docs/_ext/api_pages.PAGES is out of date"


def test_every_exported_name_is_on_a_reference_page():
    pages = documented()
    missing = [f"{m}.{n}" for m, n in public_names() if n not in pages.get(m, set())]
    assert not missing, (
        f"exported but not in the API reference: {missing} (python docs/_ext/api_pages.py rewrites the pages)"
    )


def test_the_pages_are_what_the_generator_writes():
    for page in api_pages.PAGES:
        text = (ROOT / "docs" / "api" / f"{page}.md").read_text()
        assert text == api_pages.render(page), f"docs/api/{page}.md: rerun python docs/_ext/api_pages.py"


def test_every_exported_name_has_a_docstring():
    missing = [f"{m}.{n}" for m, n in public_names() if not _own_doc(m, n).strip()]
    assert not missing, f"exported names without a docstring: {missing}"


def _package_functions():
    seen = {}
    for package in PACKAGES:
        module = importlib.import_module(package)
        for name in api_pages.exported(module):
            value = inspect.unwrap(getattr(module, name))  # a jitted function: its Python function
            if inspect.isfunction(value):
                seen[f"{api_pages.home(module, name)}.{name}"] = value
    return sorted(seen.items())


@pytest.mark.parametrize("name, fn", _package_functions(), ids=[n for n, _ in _package_functions()])
def test_exported_functions_document_args_and_returns_and_annotate(name, fn):
    sig = inspect.signature(fn)
    doc = inspect.getdoc(fn) or ""
    unannotated = [p for p, v in sig.parameters.items() if v.annotation is inspect.Parameter.empty]
    assert not unannotated, f"{name}: arguments without annotations: {unannotated}"
    assert sig.return_annotation is not inspect.Signature.empty, f"{name}: no return annotation"
    if sig.parameters:
        assert re.search(r"^\s*Args:\s*$", doc, re.M), f"{name}: no Args section"
        for p, v in sig.parameters.items():
            shown = f"**{p}" if v.kind is inspect.Parameter.VAR_KEYWORD else p
            assert re.search(rf"^\s+{re.escape(shown)}( \(.*\))?:", doc, re.M), f"{name}: {shown} not in Args"
    returns_none = sig.return_annotation in (None, "None")
    if not returns_none:
        assert re.search(r"^\s*Returns:\s*$", doc, re.M), f"{name}: no Returns section"
