"""The package's layering (docs/concepts/architecture.md): no module imports from a layer above
its own, and no import circle between modules. Every import counts, at module level or inside a
function; the imports are read from the source (``ast``), so nothing is executed."""

from __future__ import annotations

import ast
import pathlib

ROOT = pathlib.Path(__file__).resolve().parent.parent
PACKAGE = ROOT / "jaxplan"

#: module (or package) -> its layer, lowest first, as the architecture page lists them
LAYERS = {
    **dict.fromkeys(
        (
            "status",
            "_checks",
            "_f32",
            "_argparse",
            "native.layout",
            "native",
            "backend",
            "memory",
            "_optional",
            "_cache",
            "_progress",
        ),
        0,
    ),  # fmt: skip
    "grid": 1,
    "maps": 2,
    "search": 3,
    "path": 4,
    "apf": 5,
    "plot": 6,
    **dict.fromkeys(("hybrid", "metrics", "baselines", "planner"), 7),
    **dict.fromkeys(("presets", "sweep", "tune"), 8),
    **dict.fromkeys(("cli", "__main__"), 9),
    "": 10,  # jaxplan/__init__.py, the face over everything (its names load on first use)
}


def _modules() -> dict[str, pathlib.Path]:
    out = {}
    for p in sorted(PACKAGE.rglob("*.py")):
        parts = list(p.relative_to(PACKAGE).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = p
    return out


MODULES = _modules()


def layer(module: str) -> int:
    """The layer of ``module`` (a name relative to jaxplan): its longest listed prefix."""
    keys = [k for k in LAYERS if k and (module == k or module.startswith(k + "."))]
    return LAYERS[max(keys, key=len)] if keys else LAYERS[""]


def _top_level_name(name: str) -> str:
    """What ``from jaxplan import name`` reads: a submodule, a lazily loaded name's module, or
    (``status_counts``, ``__version__``) what jaxplan/__init__.py defines eagerly: layer 0."""
    if name in MODULES:
        return name
    lazy = ast.literal_eval(_lazy_table()).get(name)
    return lazy.removeprefix("jaxplan.") if lazy else "status"


def _lazy_table() -> str:
    tree = ast.parse((PACKAGE / "__init__.py").read_text())
    for node in tree.body:
        if isinstance(node, ast.AnnAssign | ast.Assign) and "_LAZY" in ast.unparse(node):
            table = {}
            for key, value in zip(node.value.keys, node.value.values):
                if key is None:  # **dict.fromkeys(names, module)
                    names, module = (ast.literal_eval(a) for a in value.args)
                    table.update(dict.fromkeys(names, module))
            return repr(table)
    raise AssertionError("jaxplan/__init__.py has no _LAZY table")


def imports(module: str) -> set[str]:
    """The jaxplan modules that ``module`` imports (relative names), anywhere in its source."""
    out = set()
    for node in ast.walk(ast.parse(MODULES[module].read_text())):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [f"{node.module}.{a.name}" for a in node.names]
        else:
            continue
        for name in names:
            if name != "jaxplan" and not name.startswith("jaxplan."):
                continue
            rel = name.removeprefix("jaxplan").removeprefix(".")
            if not rel:  # a bare `import jaxplan` runs what it defines eagerly (__version__)
                rel = "status"
            elif rel.count(".") == 0 and rel not in MODULES:  # from jaxplan import <a name>
                rel = _top_level_name(rel)
            while rel and rel not in MODULES:  # from pkg.mod import <a name>: the module
                rel = rel.rpartition(".")[0]
            if rel != module:
                out.add(rel)
    return out


def test_every_module_has_a_layer():
    listed = {k for k in LAYERS if k}
    assert {m.split(".")[0] for m in MODULES if m} <= {k.split(".")[0] for k in listed}


def test_no_module_imports_from_a_layer_above_its_own():
    upward = sorted(
        f"jaxplan.{m or '__init__'} (layer {layer(m)}) imports jaxplan.{t} (layer {layer(t)})"
        for m in MODULES
        for t in imports(m)
        if layer(t) > layer(m)
    )
    assert not upward, "\n".join(upward)


def test_no_import_circle():
    graph = {m: imports(m) for m in MODULES}
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    circles = []

    def visit(v):  # Tarjan's strongly connected components
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                circles.append(sorted(comp))

    for v in graph:
        if v not in index:
            visit(v)
    assert not circles, circles


def test_the_checks_see_an_upward_import_and_a_circle():
    assert layer("search._astar") == 3 and layer("path._native") == 4 and layer("native") == 0
    assert "grid" in imports("search._astar") and "status" in imports("cli")
    assert layer("hybrid") > layer("apf") > layer("path")


#: the modules that call the native kernels' loader: the kernel wrappers, beside their JAX
#: twins, and the one backend decision (the generated layout, ``native.layout``, is the two
#: sides' contract: any module may read it)
LOADER_USERS = {"backend", "search._native", "apf._native", "grid._native", "path._native"}


def test_only_the_wrappers_and_the_backend_import_the_native_loader():
    users = {m for m in MODULES if "native" in imports(m) and not (m == "native" or m.startswith("native."))}
    assert users == LOADER_USERS
