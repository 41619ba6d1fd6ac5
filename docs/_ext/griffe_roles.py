"""A griffe extension for the API reference (``extensions:`` in mkdocs.yml).

* The docstrings use Sphinx-style roles (``:func:`jaxplan.astar```), which Markdown would
  print as they are. Each role becomes a link to the object's entry when the reference
  renders that object (a public member of a module it documents), and plain code otherwise.
* The fields of the NamedTuple results and configs are documented by the comment on their
  line (``cost: Float[Array, ""]  # (), float32: ...``, house style): that comment, with
  its indented continuation lines, becomes the field's description, and a NamedTuple's
  fields are shown as one "Attributes" table of its class (name, type, default,
  description) instead of one entry each.
"""

from __future__ import annotations

import importlib
import pathlib
import re
from typing import Any

import griffe

ROLE = re.compile(r":(?:py:)?(?:func|class|mod|meth|attr|data|obj|exc|const):`~?([^`<>]+?)`")


class SphinxRoles(griffe.Extension):
    """Rewrite ``:role:`target``` in every docstring of the loaded package."""

    def on_package(self, *, pkg: griffe.Module, **kwargs: Any) -> None:
        self._comments(pkg)
        self._tables(pkg)
        self._rewrite(pkg, pkg)

    def _comments(self, obj: griffe.Object) -> None:
        if obj.is_attribute and obj.docstring is None and obj.parent is not None and obj.parent.is_class:
            comment = _field_comment(obj)
            if comment:
                obj.docstring = griffe.Docstring(comment, parent=obj)
        for member in obj.members.values():
            if not member.is_alias:
                self._comments(member)

    def _tables(self, obj: griffe.Object) -> None:
        for member in list(obj.members.values()):
            if member.is_alias:
                continue
            if member.is_class and any(str(b).split(".")[-1] == "NamedTuple" for b in member.bases):
                _fields_as_table(member)
            if member.is_module or member.is_class:
                self._tables(member)

    def _rewrite(self, obj: griffe.Object, pkg: griffe.Module) -> None:
        if obj.docstring is not None:
            text = _fence_doctests(obj.docstring.value)
            obj.docstring.value = ROLE.sub(lambda m: self._link(m.group(1), obj, pkg), text)
        for member in obj.members.values():
            if not member.is_alias:
                self._rewrite(member, pkg)

    def _link(self, target: str, obj: griffe.Object, pkg: griffe.Module) -> str:
        target = target.strip().rstrip("()")
        scopes = [obj] + list(_parents(obj))
        for scope in scopes:
            path = (
                target
                if target.startswith(pkg.name + ".") or target == pkg.name
                else f"{scope.path}.{target}"
            )
            found = _find(pkg, path)
            if found is not None:
                if _rendered(found):
                    return f"[`{target}`][{found.path}]"
                break
        return f"`{target}`"


def _parents(obj: griffe.Object):
    while obj.parent is not None:
        obj = obj.parent
        yield obj


def _find(pkg: griffe.Module, path: str):
    if path == pkg.name:
        return pkg
    if not path.startswith(pkg.name + "."):
        return None
    try:
        found = pkg[path[len(pkg.name) + 1 :]]
    except (KeyError, griffe.AliasResolutionError, griffe.CyclicAliasError):
        return None
    try:
        return found.final_target if found.is_alias else found
    except (griffe.AliasResolutionError, griffe.CyclicAliasError):
        return None


def _rendered(obj: griffe.Object) -> bool:
    """Whether the reference renders ``obj``: every part of its path public, and it public
    in its module (``__all__`` where the module has one)."""
    if any(part.startswith("_") for part in obj.path.split(".")):
        return False
    if obj.is_module:
        return True
    parent = obj.parent
    while parent is not None and not parent.is_module:
        obj, parent = parent, parent.parent
    exports = parent.exports if parent is not None else None
    if exports is None:  # a module without __all__: its functions and classes (api_pages.exported)
        return obj.is_function or obj.is_class
    return obj.name in {str(e) for e in exports}


def _fields_as_table(cls: griffe.Object) -> None:
    """Move a NamedTuple's fields into an ``Attributes:`` section of its docstring."""
    fields = [
        m for m in cls.members.values() if not m.is_alias and m.is_attribute and "property" not in m.labels
    ]
    if not fields:
        return
    fields.sort(key=lambda m: m.lineno or 0)
    defaults = _runtime_defaults(cls)
    lines = ["", "Attributes:"]
    for f in fields:
        text = f.docstring.value if f.docstring is not None else ""
        if f.value is not None:
            value = str(f.value)
            if re.search(r"(^|[^\w.])_\w", value) and f.name in defaults:  # a private name: its value
                value = repr(defaults[f.name])
            default = f"default ``{value}``"
            text = f"{text} ({default})" if text else default.capitalize()
        annotation = f" ({f.annotation})" if f.annotation is not None else ""
        lines.append(f"    {f.name}{annotation}: {' '.join(text.split())}")
    if cls.docstring is None:
        cls.docstring = griffe.Docstring("", parent=cls, parser="google")
    cls.docstring.value = cls.docstring.value.rstrip() + "\n" + "\n".join(lines)
    for f in fields:
        cls.del_member(f.name)


def _runtime_defaults(cls: griffe.Object) -> dict:
    """The NamedTuple's defaults as Python values (a default written as a private name, e.g.
    ``_DEFAULTS.heuristic``, then shows as its value)."""
    try:
        runtime = getattr(importlib.import_module(cls.module.path), cls.name)
        return dict(runtime._field_defaults)
    except Exception:  # not importable here: the source text is shown
        return {}


def _fence_doctests(text: str) -> str:
    """Put each doctest block (``>>>`` lines and their output, up to a blank line) that is
    not already in a code block into a ``pycon`` fence, so Markdown shows it as code."""
    out, lines, i, fenced = [], text.splitlines(), 0, False
    while i < len(lines):
        line = lines[i]
        if line.strip().startswith("```"):
            fenced = not fenced
        if not fenced and line.lstrip().startswith(">>>"):
            indent = line[: len(line) - len(line.lstrip())]
            out.append(indent + "```pycon")
            while i < len(lines) and lines[i].strip():
                out.append(lines[i])
                i += 1
            out.append(indent + "```")
            continue
        out.append(line)
        i += 1
    return "\n".join(out)


_SOURCES: dict[str, list[str]] = {}
FIELD_COMMENT = re.compile(r"\s#\s(.*)$")
CONTINUATION = re.compile(r"^\s*#\s{2,}(\S.*)$")


def _field_comment(attr: griffe.Object) -> str:
    """The comment on a class field's line and its indented continuation lines."""
    path = str(attr.filepath)
    if path not in _SOURCES:
        _SOURCES[path] = pathlib.Path(path).read_text().splitlines()
    lines = _SOURCES[path]
    end = attr.endlineno or attr.lineno
    if end is None:
        return ""
    found = FIELD_COMMENT.search(lines[end - 1])
    if found is None:
        return ""
    parts = [found.group(1).strip()]
    for line in lines[end:]:
        more = CONTINUATION.match(line)
        if more is None:
            break
        parts.append(more.group(1).strip())
    return " ".join(parts)
