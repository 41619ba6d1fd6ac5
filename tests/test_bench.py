"""The benchmark harness end to end on a tiny set: run, JSON, markdown tables, plot."""

import json

import pytest
from backends import NATIVE_OK

from jaxplan_experiments import bench


@pytest.mark.slow
def test_bench_tiny_run_render_and_plot(tmp_path, capsys):
    out, png = tmp_path / "r.json", tmp_path / "b.png"
    modes = ["exact", "refill", "bf"] + (["native"] if NATIVE_OK else [])
    argv = ["--sizes", "12", "--batches", "6", "--modes", *modes, "--peers", "--movingai"]
    assert bench.main(argv + ["--repeats", "1", "--out", str(out), "--plot", str(png)]) == 0
    recs = json.loads(out.read_text())["records"]
    assert {r["mode"] for r in recs} == set(modes)
    assert all(r["valid"].startswith("6/6") for r in recs if r["mode"] != "bf")  # equal to the BF costs
    assert png.stat().st_size > 10_000
    capsys.readouterr()
    assert bench.main(["--render", str(out)]) == 0
    table = capsys.readouterr().out
    assert "### 12x12" in table and "| jaxplan exact + lane refill | 6 |" in table
