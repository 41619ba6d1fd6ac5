"""Importing jaxplan has no side effects: the matplotlib backend stays what the caller chose
(a notebook's inline backend), and drawing to a file does not switch it either."""

from __future__ import annotations

import pathlib
import subprocess
import sys

CODE = """
import matplotlib
matplotlib.use("svg")
import jaxplan, jaxplan.plot, jaxplan.cli, jaxplan_experiments.bench, jaxplan_experiments.demo, jaxplan_experiments.figures
assert matplotlib.get_backend() == "svg", matplotlib.get_backend()
from jaxplan_experiments import bench
rec = dict(set="12x12", mode="exact", batch=6, per_map_ms=0.5)
bench.plot_records([rec, dict(rec, mode=None, peer="pathfinding", per_map_ms=2.0)], {png!r})
assert matplotlib.get_backend() == "svg", matplotlib.get_backend()
print("backend kept")
"""


def test_import_and_plot_keep_the_backend(tmp_path):
    png = tmp_path / "b.png"
    out = subprocess.run(
        [sys.executable, "-c", CODE.format(png=str(png))], capture_output=True, text=True, cwd=tmp_path
    )
    assert out.returncode == 0, out.stderr
    assert "backend kept" in out.stdout and png.stat().st_size > 5_000
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b.png"]  # nothing else written


def test_figures_need_out_inside_the_checkout(tmp_path, monkeypatch, capsys):
    """``jaxplan figures`` / ``jaxplan demo`` never write into the checkout's figures/ unasked."""
    import pytest

    from jaxplan_experiments import demo, figures

    root = figures.checkout_root()
    assert root == pathlib.Path(__file__).resolve().parent.parent
    for sub in (root, root / "notebooks"):
        with pytest.raises(ValueError, match="--out"):
            figures.output_dir(None, "jaxplan figures", cwd=sub)
        monkeypatch.chdir(sub)
        for main in (figures.main, demo.main):
            with pytest.raises(SystemExit) as e:
                main(["--quick"])
            assert e.value.code == 2
            assert "--out figures" in capsys.readouterr().err
    assert figures.output_dir(None, "x", cwd=tmp_path) == "figures"  # elsewhere: ./figures
    assert figures.output_dir("figures", "x", cwd=root) == "figures"  # asked explicitly


def test_the_library_imports_no_experiment_module():
    """jaxplan (the library) never imports jaxplan_experiments or the scripts (one-way flow)."""
    root = pathlib.Path(__file__).resolve().parent.parent / "jaxplan"
    offenders = [
        str(p.relative_to(root.parent))
        for p in root.rglob("*.py")
        if "import jaxplan_experiments" in p.read_text() or "from jaxplan_experiments" in p.read_text()
    ]
    assert offenders == []
    code = "import sys, jaxplan, jaxplan.cli, jaxplan.sweep, jaxplan.plot; print(any(m.startswith('jaxplan_experiments') for m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0 and out.stdout.strip() == "False", out.stderr


#: NamedTuple's own underscore API and jitted functions' cache counter are public
_PUBLIC_UNDERSCORE = {"_replace", "_fields", "_asdict", "_make", "_field_defaults", "_cache_size"}

#: the private modules that timing scripts measure on purpose (the engine or kernel alone,
#: below the public functions), and why
TIMED_INTERNALS = {
    "jaxplan.apf._engine": "the rollout engine alone (run_batch, lane statistics)",
    "jaxplan.search._native": "the native A* kernel alone, without the batch driver",
    "jaxplan.search._batched": "the batch driver's stages (screen, refill split) one by one",
    "jaxplan.grid._native": "the native concave closing alone, beside the JAX one",
    "jaxplan.path._native": "the native path stage alone, beside the JAX functions",
    "jaxplan.sweep._kinds": "a sweep kind re-pointed at another revision's rollout (sweeps/dwa_ab.py)",
    "jaxplan.sweep._command": "the sweep command's own parser, so a timed sweep is the command's",
}


def _face(dotted: str) -> str | None:
    """The public package over a private name (``jaxplan.search`` for ``jaxplan.search._astar``),
    ``None`` for a public one."""
    parts = dotted.split(".")
    for i, part in enumerate(parts):
        if part.startswith("_") and not part.startswith("__"):
            return ".".join(parts[:i])
    return None


def _private_uses(path: pathlib.Path) -> list[tuple[int, str]]:
    """``(line, dotted name)`` of every private jaxplan name a file reaches: ``from m import _x``,
    ``import m._x`` and ``alias._x`` on an imported jaxplan module."""
    import ast

    tree = ast.parse(path.read_text(encoding="utf-8"))
    uses, modules = [], {}
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("jaxplan"):
            for a in node.names:
                full = f"{node.module}.{a.name}"
                uses.append((node.lineno, full))
                modules[a.asname or a.name] = full
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name.startswith("jaxplan"):
                    uses.append((node.lineno, a.name))
                    modules[a.asname or a.name.split(".")[0]] = a.name if a.asname else a.name.split(".")[0]
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and node.attr.startswith("_") and not node.attr.startswith("__"):
            base, chain = node.value, [node.attr]
            while isinstance(base, ast.Attribute):
                chain.append(base.attr)
                base = base.value
            if isinstance(base, ast.Name) and base.id in modules and node.attr not in _PUBLIC_UNDERSCORE:
                uses.append((node.lineno, ".".join([modules[base.id], *reversed(chain)])))
    return [(line, name) for line, name in uses if _face(name) is not None]


def test_private_names_stay_inside_their_package():
    """A private module or name (``jaxplan.search._common``, ``jaxplan.grid._moves.x``) is used
    only inside the package whose face it sits under: other packages, the experiments and the
    sweep scripts go through the public faces (``jaxplan.search``), the scripts that time an
    engine alone excepted (:data:`TIMED_INTERNALS`). Tests may look inside."""
    root = pathlib.Path(__file__).resolve().parent.parent
    found = []
    for folder in ("jaxplan", "jaxplan_experiments", "sweeps"):
        for p in sorted((root / folder).rglob("*.py")):
            rel = p.relative_to(root)
            package = ".".join(rel.parent.parts) if folder == "jaxplan" else None
            for line, name in _private_uses(p):
                face = _face(name)
                inside = package is not None and (package == face or package.startswith(face + "."))
                timed = package is None and any(
                    name == m or name.startswith(m + ".") for m in TIMED_INTERNALS
                )
                if not (inside or timed):
                    found.append(f"{rel}:{line}: {name}")
    assert found == []


def test_the_private_name_check_sees_a_leak(tmp_path):
    """The check above can fail: a module of one package reaching into another's private module,
    or a name behind an underscore, is found; a package's own private module is not."""
    src = tmp_path / "jaxplan" / "hybrid.py"
    src.parent.mkdir()
    src.write_text(
        "from jaxplan.search import _common as common\n"
        "from jaxplan import grid\n"
        "from jaxplan import _checks\n"
        "x = grid._moves.OFFSETS\n"
    )
    names = [n for _, n in _private_uses(src)]
    assert names == ["jaxplan.search._common", "jaxplan._checks", "jaxplan.grid._moves"]
    assert [n for n in names if _face(n) != "jaxplan"] == ["jaxplan.search._common", "jaxplan.grid._moves"]
