"""The demo, the figure script and the sweep scripts run in their small modes."""

import pathlib
import runpy
import sys

import pytest

ROOT = pathlib.Path(__file__).parent.parent


def test_demo_writes_figures_and_tables(tmp_path):
    from jaxplan import demo

    demo.main(["--out", str(tmp_path), "--quick"])
    names = ["fig11_preprocessing", "fig12_diagonal", "fig13_weights", "fig14_apf_vs_astar", "fig15_hybrid"]
    for name in names + ["fig16_comparison", "fig_apf_failures"]:
        assert (tmp_path / f"{name}.png").stat().st_size > 10_000
        assert (tmp_path / f"{name}.pdf").exists()
    tables = (tmp_path / "tables.md").read_text()
    assert "Table 1" in tables and "Table 2" in tables
    assert "squeezes (14, 10) -> (15, 11): True" in tables  # Fig. 12 case really cuts the corner
    assert "Same cost: True" in tables
    assert "Table 4" in tables and "Symmetry" in tables
    assert "| hybrid (this library) | OK |" in tables  # the fusion reaches the goal on the scenario


def test_w_sweep_quick(tmp_path, monkeypatch):
    monkeypatch.setattr(sys, "argv", ["w_sweep.py", "--quick", "--out", str(tmp_path)])
    with pytest.raises(SystemExit) as e:
        runpy.run_path(str(ROOT / "sweeps" / "w_sweep.py"), run_name="__main__")
    assert e.value.code == 0
    summary = (tmp_path / "summary.md").read_text()
    assert "| 0.5 |" in summary and "False" not in summary  # the (1-w)/w bound holds at every w
    assert (tmp_path / "w_sweep.png").exists()


def test_apf_sweep_quick(tmp_path, monkeypatch):
    monkeypatch.setattr(sys, "argv", ["apf_sweep.py", "--quick", "--out", str(tmp_path)])
    with pytest.raises(SystemExit) as e:
        runpy.run_path(str(ROOT / "sweeps" / "apf_sweep.py"), run_name="__main__")
    assert e.value.code == 0
    summary = (tmp_path / "summary.md").read_text()
    assert "| hybrid | 1 |" in summary and "| apf | 2 |" in summary
    assert (tmp_path / "apf_sweep.png").exists() and (tmp_path / "hybrid" / "results.csv").exists()
