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


def test_no_module_uses_a_private_name_of_another():
    """The library, the experiments and the sweep scripts import public names only: no
    ``from m import _x`` and no ``m._x`` on an imported jaxplan module (issue 10)."""
    import ast

    root = pathlib.Path(__file__).resolve().parent.parent
    found = []
    for folder in ("jaxplan", "jaxplan_experiments", "sweeps"):
        for p in sorted((root / folder).rglob("*.py")):
            tree = ast.parse(p.read_text(encoding="utf-8"))
            modules = set()
            for node in ast.walk(tree):
                if isinstance(node, ast.ImportFrom) and node.module != "__future__":
                    for a in node.names:
                        if a.name.startswith("_") and not a.name.startswith("__"):
                            found.append(
                                f"{p.relative_to(root)}:{node.lineno}: from {node.module} import {a.name}"
                            )
                        if (node.module or "").startswith("jaxplan"):
                            modules.add(a.asname or a.name)
                elif isinstance(node, ast.Import):
                    modules.update(
                        (a.asname or a.name).split(".")[0] for a in node.names if a.name.startswith("jaxplan")
                    )
            for node in ast.walk(tree):
                if (
                    isinstance(node, ast.Attribute)
                    and node.attr.startswith("_")
                    and not node.attr.startswith("__")
                ):
                    base = node.value
                    while isinstance(base, ast.Attribute):
                        base = base.value
                    if (
                        isinstance(base, ast.Name)
                        and base.id in modules
                        and node.attr not in _PUBLIC_UNDERSCORE
                    ):
                        found.append(f"{p.relative_to(root)}:{node.lineno}: {ast.unparse(node)}")
    assert found == []
