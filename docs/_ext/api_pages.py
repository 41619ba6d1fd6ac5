"""The public API of jaxplan and the reference pages that document it.

The public names: every module of the package whose path has no part starting with ``_``
(a package's face, such as ``jaxplan.search``, or a public module, such as ``jaxplan.hybrid``),
and in each the names of its ``__all__`` (or, where it has none, the functions and classes
it defines). A name is documented once, at its home: the module that defines it, or, where
that module is private (``jaxplan/search/_astar.py``), the public face above it, which must
export it; a re-export elsewhere (``jaxplan.astar``) links there. ``tests/test_docs.py`` checks the pages against this list and every name's
docstring; ``python docs/_ext/api_pages.py`` rewrites the pages after the API changed.
"""

from __future__ import annotations

import ast
import importlib
import inspect
import pathlib
import pkgutil
import sys
from types import ModuleType

ROOT = pathlib.Path(__file__).resolve().parents[2]
API = ROOT / "docs" / "api"

#: reference page -> (title, intro, modules documented on it, in order)
PAGES: dict[str, tuple[str, str, list[str]]] = {
    "jaxplan": (
        "jaxplan",
        "The top-level package: the names most programs need, re-exported from the modules "
        "that define them, and the status codes every result carries.",
        ["jaxplan", "jaxplan.status"],
    ),
    "grid": ("jaxplan.grid", "Coordinates, moves, heuristics and map preprocessing.", ["jaxplan.grid"]),
    "search": (
        "jaxplan.search",
        "Weighted A* (exact, lane refill, native), Band A*, Bellman-Ford and the batch driver.",
        [
            "jaxplan.search",
        ],
    ),
    "path": ("jaxplan.path", "Pruning, Bezier smoothing, resampling and path metrics.", ["jaxplan.path"]),
    "apf": (
        "jaxplan.apf",
        "Artificial potential fields: gains and configuration, the potentials, the rollout and "
        "its two backends.",
        [
            "jaxplan.apf",
        ],
    ),
    "hybrid": ("jaxplan.hybrid", "The A* + APF fusion planner (eq. 25) and APF alone.", ["jaxplan.hybrid"]),
    "baselines": (
        "jaxplan.baselines",
        "The baselines beside the fusion: A* with replanning and the dynamic window follower.",
        ["jaxplan.baselines"],
    ),
    "metrics": (
        "jaxplan.metrics",
        "Symmetry, Frechet distance, per-run metrics, intervals.",
        ["jaxplan.metrics"],
    ),
    "maps": (
        "jaxplan.maps",
        "Map generators, the paper's scenario, APF failure cases and map files.",
        [
            "jaxplan.maps",
        ],
    ),
    "planner": (
        "jaxplan.planner",
        "One query on a map of your own, with any planner, and the memory a run may take.",
        ["jaxplan.planner", "jaxplan.memory"],
    ),
    "sweep": (
        "jaxplan.sweep",
        "Chunked, resumable parameter sweeps on one or several processes.",
        [
            "jaxplan.sweep",
        ],
    ),
    "tune": (
        "jaxplan.tune",
        "Gradient tuning of the gains with optax, and its grid baseline.",
        [
            "jaxplan.tune",
        ],
    ),
    "presets": (
        "jaxplan.presets",
        "Named gain sets (Table 3, tuned) with their provenance, and the --params / --set options.",
        ["jaxplan.presets"],
    ),
    "plot": ("jaxplan.plot", "Drawing helpers (the `plot` extra: matplotlib).", ["jaxplan.plot"]),
    "backend": (
        "jaxplan.backend",
        "Which implementation runs: the native C++ kernels or the pure-JAX code, for the search "
        "and the rollouts alike.",
        ["jaxplan.backend"],
    ),
    "native": (
        "jaxplan.native",
        "The native kernels' library (where it is, whether it loads) and the layout contract "
        "that the kernels' header is generated from.",
        ["jaxplan.native", "jaxplan.native.layout"],
    ),
    "cli": ("jaxplan.cli", "The `jaxplan` command.", ["jaxplan.cli"]),
}


def all_modules() -> list[str]:
    """Every Python module of the package, private ones too, sorted."""
    import jaxplan

    names = ["jaxplan"] + [info.name for info in pkgutil.walk_packages(jaxplan.__path__, "jaxplan.")]
    return sorted(n for n in names if _is_python(n))


def is_private(module_name: str) -> bool:
    """A module with a part of its path starting with ``_`` (``jaxplan.search._astar``)."""
    return any(part.startswith("_") for part in module_name.split("."))


def public_modules() -> list[str]:
    """Every public module of the package, sorted."""
    return [n for n in all_modules() if not is_private(n)]


def face_of(module_name: str) -> str:
    """The public module over ``module_name``: itself, or its path up to its first private part."""
    parts = module_name.split(".")
    for i, part in enumerate(parts):
        if part.startswith("_"):
            return ".".join(parts[:i])
    return module_name


def _is_python(name: str) -> bool:
    spec = importlib.util.find_spec(name)
    return spec is not None and spec.origin is not None and spec.origin.endswith(".py")


def is_code(value: object) -> bool:
    """A function (also a wrapped one, e.g. ``functools.cache``) or a class."""
    return inspect.isfunction(inspect.unwrap(value)) or inspect.isclass(value)


def exported(module: ModuleType) -> list[str]:
    """The public names of a module: ``__all__``, or the functions and classes it defines."""
    names = getattr(module, "__all__", None)
    if names is not None:
        return [n for n in names if not inspect.ismodule(getattr(module, n))]
    return [
        n
        for n, v in vars(module).items()
        if not n.startswith("_") and is_code(v) and v.__module__ == module.__name__
    ]


def _bound(node: ast.stmt) -> set[str]:
    """The names a top-level assignment binds (none for other statements)."""
    if isinstance(node, ast.Assign):
        names = set()
        for target in node.targets:
            elts = target.elts if isinstance(target, ast.Tuple) else [target]
            names |= {t.id for t in elts if isinstance(t, ast.Name)}
        return names
    if isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
        return {node.target.id}
    return set()


def _assigned(module: ModuleType) -> set[str]:
    """Names bound at the top level of a module's source by an assignment or a definition."""
    tree = ast.parse(inspect.getsource(module))
    names = set()
    for node in tree.body:
        names |= _bound(node)
        if isinstance(node, (ast.FunctionDef, ast.ClassDef)):
            names.add(node.name)
    return names


def attribute_docstring(module: ModuleType, name: str) -> str:
    """The docstring of a module-level constant: the string literal right after the
    assignment that binds ``name`` (what the reference shows under it), in the module that
    assigns it (a face re-exports constants of its private modules)."""
    module = importlib.import_module(defined_in(module, name))
    tree = ast.parse(inspect.getsource(module))
    for node, after in zip(tree.body, tree.body[1:] + [None]):
        if name in _bound(node):
            if isinstance(after, ast.Expr) and isinstance(after.value, ast.Constant):
                if isinstance(after.value.value, str):
                    return after.value.value
            return ""
    return ""


def defined_in(module: ModuleType, name: str) -> str:
    """The module, private or public, that defines or assigns ``module.name``."""
    value = getattr(module, name)
    defined = getattr(value, "__module__", None) if is_code(value) else None
    if defined is not None and defined.startswith("jaxplan"):
        return defined
    if name in _assigned(module):
        return module.__name__
    for other in all_modules():  # a re-exported constant: the module that assigns it
        mod = importlib.import_module(other)
        if other != module.__name__ and getattr(mod, name, None) is value and name in _assigned(mod):
            return other
    raise LookupError(f"{module.__name__}.{name}: cannot tell where it is defined")


def home(module: ModuleType, name: str) -> str:
    """The public module whose reference section documents ``module.name``: where it is
    defined, or the face over the private module that defines it (which must export it); a
    name of the top level's private modules (``jaxplan/_checks.py``) that the top level does
    not export is documented at the one public module that does (``jaxplan.grid``)."""
    defined = defined_in(module, name)
    where = face_of(defined)
    if name in exported(importlib.import_module(where)):
        return where
    value = getattr(module, name)
    others = [m for m in public_modules() if name in exported(importlib.import_module(m))]
    others = [m for m in others if getattr(importlib.import_module(m), name) is value]
    if where == "jaxplan" and others:
        return min(others, key=lambda m: (m.count("."), m))
    raise LookupError(
        f"{module.__name__}.{name} is defined in {defined}, but its face {where} does not export it"
    )


def own_names(module_name: str) -> list[str]:
    """The public names a module defines itself (its reference section renders these)."""
    module = importlib.import_module(module_name)
    return [n for n in exported(module) if home(module, n) == module_name]


def directive(module_name: str, heading: bool = True) -> str:
    """The ``::: module`` block that renders a module's own public names."""
    names = own_names(module_name)
    members = "\n".join(f"        - {n}" for n in names) if names else None
    opts = "      members:\n" + members if members else "      members: false"
    if not heading:  # the page's title names the module already
        opts += "\n      show_root_heading: false"
    return f"::: {module_name}\n    options:\n{opts}\n"


def render(page: str) -> str:
    title, intro, modules = PAGES[page]
    parts = [f"# `{title}`\n", f"{intro}\n"]
    if page == "jaxplan":
        parts.append(_reexports_table())
    for name in modules:
        parts.append(directive(name, heading=len(modules) > 1))
        if name != "jaxplan":
            parts.append(_reexports_line(name))
    return "\n".join(p for p in parts if p)


def _reexports_line(module_name: str) -> str:
    """A package's re-exports, linked to where they are documented."""
    module = importlib.import_module(module_name)
    links = [f"[`{n}`][{home(module, n)}.{n}]" for n in exported(module) if home(module, n) != module_name]
    if not links:
        return ""
    return f"Also importable from `{module_name}`: " + ", ".join(links) + ".\n"


def _reexports_table() -> str:
    import jaxplan

    rows = ["| name | defined in |", "|---|---|"]
    for n in jaxplan.__all__:
        value = getattr(jaxplan, n)
        if inspect.ismodule(value):
            continue
        where = home(jaxplan, n)
        rows.append(f"| [`jaxplan.{n}`][{where}.{n}] | `{where}` |")
    mods = ", ".join(f"[`jaxplan.{m}`][jaxplan.{m}]" for m in sorted(jaxplan._SUBMODULES))
    return "\n".join(rows) + f"\n\nSubmodules (loaded on first use): {mods}.\n"


def main() -> int:
    sys.path.insert(0, str(ROOT))
    for page in PAGES:
        (API / f"{page}.md").write_text(render(page))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
