"""The demo, the figure script and the sweep scripts run in their small modes."""

import json
import os
import pathlib
import runpy
import sys

import numpy as np
import pytest
from backends import NATIVE_OK, needs_native

ROOT = pathlib.Path(__file__).parent.parent


@pytest.mark.slow
def test_demo_writes_figures_and_tables(tmp_path):
    from jaxplan_experiments import demo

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
    assert "Total demo wall time: - s." in tables  # no timings unless --times: the same file every run


def run_script(monkeypatch, name: str, *args: str) -> None:
    """``python sweeps/NAME args``, in this process; it must exit 0."""
    monkeypatch.setattr(sys, "argv", [name, *args])
    with pytest.raises(SystemExit) as e:
        runpy.run_path(str(ROOT / "sweeps" / name), run_name="__main__")
    assert e.value.code == 0


@pytest.mark.slow
def test_w_sweep_quick(tmp_path, monkeypatch):
    run_script(monkeypatch, "w_sweep.py", "--quick", "--out", str(tmp_path))
    summary = (tmp_path / "summary.md").read_text()
    assert "| 0.5 |" in summary and "False" not in summary  # the (1-w)/w bound holds at every w
    assert (tmp_path / "w_sweep.png").exists()


@pytest.mark.slow
def test_apf_sweep_quick(tmp_path, monkeypatch):
    monkeypatch.setattr(sys, "argv", ["apf_sweep.py", "--quick", "--out", str(tmp_path)])
    with pytest.raises(SystemExit) as e:
        runpy.run_path(str(ROOT / "sweeps" / "apf_sweep.py"), run_name="__main__")
    assert e.value.code == 0
    summary = (tmp_path / "summary.md").read_text()
    assert "| hybrid | 1 |" in summary and "| apf | 2 |" in summary
    assert (tmp_path / "apf_sweep.png").exists() and (tmp_path / "hybrid" / "results.csv").exists()


@pytest.mark.slow
def test_baselines_compare_quick(tmp_path, monkeypatch):
    """The fusion-against-baselines comparison on 16 x 16 versions of two families."""
    monkeypatch.setattr(
        sys, "argv", ["baselines_compare.py", "--quick", "--tune", "2", "--out", str(tmp_path)]
    )
    with pytest.raises(SystemExit) as e:
        runpy.run_path(str(ROOT / "sweeps" / "baselines_compare.py"), run_name="__main__")
    assert e.value.code == 0
    res = json.loads((tmp_path / "results.json").read_text())
    assert [r["family"] for r in res] == ["moving-64", "clutter25-64"]
    rows = res[0]["planners"]
    assert {
        "fusion (general)",
        "apf (table3)",
        "astar+classic (general)",
        "replan (tuned)",
        "dwa (tuned)",
        "fusion (tuned)",
        "apf (tuned)",
        "astar+classic (tuned)",
    } <= set(rows)
    assert res[0]["reference"] == "fusion (tuned)"
    assert set(res[0]["tuned"]["replan"]["params"]) == {"k", "margin", "horizon", "ahead"}
    assert set(res[0]["tuned"]["fusion"]["params"]) == {"k_att", "k_rep", "rho0", "k_att_tra"}
    for r in rows.values():
        assert 0.0 <= r["ci95"][0] <= r["rate"] <= r["ci95"][1] <= 1.0
        assert r["success"] + r["collisions"] + r["stalled"] + r["out_of_steps"] <= r["n"]
    summary = (tmp_path / "summary.md").read_text()
    assert "McNemar p" in summary and "replan tuned on the train split" in summary
    assert "fusion tuned on the train split" in summary
    assert (tmp_path / "success.png").stat().st_size > 10_000


def test_mcnemar_matches_scipy():
    """The comparisons' paired test (jaxplan.metrics.mcnemar_p): McNemar's exact test is a
    two-sided binomial test of the discordant pairs (scipy's binomtest as the reference)."""
    from scipy.stats import binomtest

    from jaxplan.metrics import mcnemar_p

    rng = np.random.default_rng(0)
    for _ in range(20):
        a, b = rng.random(60) < rng.random(), rng.random(60) < rng.random()
        n01, n10 = int(np.sum(a & ~b)), int(np.sum(~a & b))
        want = binomtest(n01, n01 + n10, 0.5).pvalue if n01 + n10 else 1.0
        assert abs(mcnemar_p(a, b) - want) < 1e-12


@pytest.mark.slow
def test_random512_total_small(tmp_path, monkeypatch, capsys):
    """The all-queries comparison script on a 4-query spread sample, no peers."""
    import json

    out = tmp_path / "r.json"
    argv = [
        "random512_total.py",
        "--limit",
        "4",
        "--chunk",
        "4",
        "--modes",
        "exact",
        "--peers",
        "--out",
        str(out),
    ]
    monkeypatch.setattr(sys, "argv", argv)
    with pytest.raises(SystemExit) as e:
        runpy.run_path(str(ROOT / "sweeps" / "random512_total.py"), run_name="__main__")
    assert e.value.code == 0
    rows = json.loads(out.read_text())["rows"]
    assert rows[0]["planner"] == "jaxplan exact" and rows[0]["valid"] == "4/4 vs .scen"
    assert "| jaxplan exact | 4 |" in capsys.readouterr().out


def test_profile_step_has_no_buffer_copy(monkeypatch, capsys):
    """One-lane step profile on a small map: the loop must not copy a whole per-cell buffer
    (the fixed O(H * W)-per-expansion regression; only the copies outside the loop remain)."""
    monkeypatch.setattr(sys, "argv", ["profile_step.py", "--sizes", "48", "--cap", "200", "--repeats", "1"])
    with pytest.raises(SystemExit) as e:
        runpy.run_path(str(ROOT / "sweeps" / "profile_step.py"), run_name="__main__")
    assert e.value.code == 0
    row = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("| 48 x 48")][0]
    copies = int(row.split("|")[4])
    assert copies <= 4, row  # 4 initialisation copies outside the loop; 6 with the per-step copy


@pytest.mark.slow
@needs_native
def test_backend_agreement_small(tmp_path):
    """The native-vs-JAX agreement script runs its settings and finds every field bit-equal."""
    import json

    mod = runpy.run_path(str(ROOT / "sweeps" / "backend_agreement.py"))
    out = tmp_path / "agree.json"
    assert (
        mod["main"](["--maps", "10", "--size", "12", "--max-steps", "150", "--quick", "--out", str(out)]) == 0
    )
    res = json.loads(out.read_text())
    assert len(res["rows"]) == 6 and res["bit_equal"] == res["problems"] == 2 * (10 + 2 + 10)
    assert all(r["every_field_bit_equal"] == 1.0 for r in res["rows"])


@pytest.mark.slow
def test_sweep_bench_quick(tmp_path):
    """The sweep benchmark's small mode runs every part and reports what the benchmark pages quote."""
    import json

    mod = runpy.run_path(str(ROOT / "sweeps" / "sweep_bench.py"))
    out = tmp_path / "bench.json"
    assert mod["main"](["--quick", "--repeats", "2", "--out", str(out)]) == 0
    res = json.loads(out.read_text())
    assert [a["backend"] for a in res["apf"]] == ["native", "jax"]
    for a in res["apf"]:
        assert a["speedup_vs_loop"] > 1.0 and 0.0 < a["useful_fraction"] <= 1.0
    assert all(h["prestage_ms_per_problem"] > 0.0 for h in res["hybrid"])
    for s in res["sweep"]:
        assert s["runs"] == 16 * 4 and s["chunks_done"] == s["n_chunks"] and s["maxrss_mib"] > 0


@pytest.mark.slow
def test_claims_small(tmp_path):
    """The claims-at-scale script on 24 maps per claim: every figure and table, and the
    invariants each claim rests on (closing never changes a cost; w = 0.5 is optimal;
    forward and backward A* costs agree)."""
    mod = runpy.run_path(str(ROOT / "sweeps" / "claims.py"))
    assert mod["main"](["--maps", "24", "--out", str(tmp_path)]) == 0
    for name in ("preprocessing", "weights", "repulsion", "planners", "symmetry"):
        assert (tmp_path / f"claims_{name}.png").stat().st_size > 10_000
        assert (tmp_path / f"claims_{name}.pdf").exists()
    text = (tmp_path / "findings.md").read_text()
    for row in ("| traps | ", "| clutter | "):
        line = next(ln for ln in text.splitlines() if ln.startswith(row))
        assert line.rstrip().endswith("| True |"), line  # cost and status unchanged by closing
    assert "| 0.5 | " in text and "1.0000 (max 1.000)" in text
    assert "| equal cost both ways | 1.000 " in text
    assert "Total time:" in text


@pytest.mark.slow
def test_big_maps_small(tmp_path):
    # the large-map benchmark on a 64-cell floor plan: both runs, their peak memory, the plot
    out = tmp_path / "big.json"
    mod = runpy.run_path(str(ROOT / "sweeps" / "big_maps.py"))
    assert (
        mod["main"](["--sizes", "64", "--planners", "astar", "--out", str(out), "--maps", str(tmp_path)]) == 0
    )
    rows = json.loads(out.read_text())["rows"]
    assert [(r["run"], r["rc"], r["status"]) for r in rows] == [("cold", 0, "OK"), ("warm", 0, "OK")]
    assert all(50 < r["peak_rss_mib"] < 2048 for r in rows)
    assert (
        mod["main"](["--plot", str(out), str(tmp_path / "big.png")]) == 0
        and (tmp_path / "big.png").stat().st_size > 0
    )


@pytest.mark.skipif(sys.platform != "linux", reason="ru_maxrss in KiB and its carry-over across exec: Linux")
def test_big_maps_peak_rss_is_the_childs_own():
    # Linux keeps a process's memory high-water mark across exec: os.wait4 on a child of a
    # large process (a pytest worker) reads the parent's peak, not the child's
    import numpy as np

    measured = runpy.run_path(str(ROOT / "sweeps" / "big_maps.py"))["measured"]
    held = np.ones(256 << 20, np.uint8)  # 256 MiB touched in this process
    env = dict(os.environ)
    small = measured([sys.executable, "-S", "-c", "pass"], env)
    big = measured([sys.executable, "-S", "-c", "b = b'x' * (100 << 20)"], env)
    assert held[-1] == 1
    assert (small["rc"], small["signal"], big["rc"]) == (0, None, 0)
    assert small["peak_rss_mib"] < 50, small  # a bare Python: about 9 MiB (os.wait4 here: 283)
    assert 100 < big["peak_rss_mib"] < 150, big  # its own 100 MiB, not this process's 256+
    died = measured(
        [sys.executable, "-S", "-c", "import os, signal; os.kill(os.getpid(), signal.SIGSEGV)"], env
    )
    assert (died["rc"], died["signal"]) == (-11, "SIGSEGV")


@pytest.mark.slow
def test_startup_small(tmp_path, monkeypatch):
    # the start-up benchmark with one later run of A*: the later run finds its compiled stage
    out = tmp_path / "startup.json"
    monkeypatch.syspath_prepend(str(ROOT / "sweeps"))  # as `python sweeps/X.py`: its folder first
    mod = runpy.run_path(str(ROOT / "sweeps" / "startup.py"))
    assert mod["main"](["--runs", "1", "--planners", "astar", "--out", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert [(r["run"], r["rc"], r["status"]) for r in doc["rows"]] == [("first", 0, "OK"), ("later", 0, "OK")]
    assert doc["summary"]["astar"]["later_wall_median_s"] > 0 and len(doc["imports"]["import jax"]) == 1


@pytest.mark.slow
def test_eager_calls_small(tmp_path, monkeypatch):
    # one fresh process: a concrete rollout compiles a handful of programs (one per operation
    # would be about 80), a second one with other gains none
    out = tmp_path / "eager.json"
    monkeypatch.syspath_prepend(str(ROOT / "sweeps"))  # as `python sweeps/X.py`: its folder first
    mod = runpy.run_path(str(ROOT / "sweeps" / "eager_calls.py"))
    assert mod["main"](["--runs", "1", "--out", str(out)]) == 0
    s = json.loads(out.read_text())["summary"]["this"]
    assert s["first_rollout_compiles"] <= 15 and s["second_rollout_compiles"] == 0
    assert s["first_hybrid_compiles"] <= 15 and s["first_hybrid_s"] > 0


@pytest.mark.slow
def test_prestage_profile_small(tmp_path, monkeypatch):
    out = tmp_path / "prestage.json"
    monkeypatch.syspath_prepend(str(ROOT / "sweeps"))  # as `python sweeps/X.py`: its folder first
    mod = runpy.run_path(str(ROOT / "sweeps" / "prestage_profile.py"))
    assert mod["main"](["--maps", "8", "--rounds", "1", "--out", str(out)]) == 0
    ms = json.loads(out.read_text())["ms_per_problem"]
    # 6 parts; where the kernels are built, also the native closing, the native path stage and
    # the stage with the JAX closing and with the JAX path functions
    assert len(ms) == (10 if NATIVE_OK else 6) and all(v > 0 for v in ms.values())


@pytest.mark.slow
def test_engine_scale_small(tmp_path, capsys, monkeypatch):
    out = tmp_path / "scale.json"
    monkeypatch.syspath_prepend(str(ROOT / "sweeps"))  # as `python sweeps/X.py`: its folder first
    mod = runpy.run_path(str(ROOT / "sweeps" / "engine_scale.py"))
    assert mod["main"](["--sizes", "64", "--reps", "1", "--out", str(out)]) == 0
    (row,) = json.loads(out.read_text())["rows"]
    assert row["problems"] == 64 and 0 < row["useful_fraction"] <= 1 and row["us_per_lane_step"] > 0
    assert "rollouts/s" in capsys.readouterr().out


@needs_native
@pytest.mark.slow
def test_simd_bench_small(tmp_path, capsys):
    out = tmp_path / "simd.json"
    mod = runpy.run_path(str(ROOT / "sweeps" / "simd_bench.py"))
    assert mod["main"](["--only", "apf,matmul,targets", "--quick", "--out", str(out)]) == 0
    res = json.loads(out.read_text())
    r = res["apf"]
    assert r["bit_equal"] and r["problems"] == 256
    assert all(r[f"threads_{t}"]["us_per_problem_step"][f] > 0 for t in (1, 2) for f in res["forms"])
    t = res["targets"]
    assert t["bit_equal"] and t["problems"] == 256 and "scalar" in res["forms"]
    for form in res["forms"]:
        assert 0 < t["rows"][f"{form}, record=none"]["fraction_of_matmul"] < 1
        assert t["rows"][f"{form}, full / none"]["ratio"] > 0
    text = capsys.readouterr().out
    assert "us per problem-step" in text and "| scalar, full / none |" in text


@pytest.mark.slow
@pytest.mark.slow
def test_tune_methods_quick(tmp_path, monkeypatch):
    """Every tuning method on one small family; each stays within its budget of rollouts."""
    import json

    monkeypatch.setattr(
        sys, "argv", ["tune_methods.py", "--quick", "--out", str(tmp_path), "--families", "traps"]
    )
    with pytest.raises(SystemExit) as e:
        runpy.run_path(str(ROOT / "sweeps" / "tune_methods.py"), run_name="__main__")
    assert e.value.code == 0
    (res,) = json.loads((tmp_path / "results.json").read_text())
    assert set(res["methods"]) == {"table3", "surrogate", "grid", "random", "es", "surrogate+es"}
    for name, m in res["methods"].items():
        if name not in ("table3", "grid"):
            assert 0 < m["rollouts"] <= res["budget"], name
        lo, hi = m["summary"]["ci95"]
        assert lo <= m["summary"]["rate"] <= hi
    assert "| surrogate+es |" in (tmp_path / "summary.md").read_text()


@needs_native
def test_astar_expansion_bench_small(tmp_path):
    out = tmp_path / "astar.json"
    mod = runpy.run_path(str(ROOT / "sweeps" / "astar_expansion_bench.py"))
    assert mod["main"](["--small", "--no-peer", "--only", "corner20", "--out", str(out)]) == 0
    (row,) = json.loads(out.read_text())["compare"]
    assert row["queries"] == 64 and row["expanded_mean"] > 19  # a corner-to-corner path has >= 20 cells
    assert set(row["ms"]) == {"vmap(astar)", "kernel"} and all(
        v > 0 for v in row["ns_per_expansion"].values()
    )


@needs_native
def test_cost_bench_small(tmp_path, monkeypatch):
    pytest.importorskip("pyastar2d")  # a benchmark extra
    out = tmp_path / "cost.json"
    argv = ["cost_bench.py", "--small", "--sweep", "--sizes", "64", "--repeats", "1", "--out", str(out)]
    monkeypatch.setattr(sys, "argv", argv)
    with pytest.raises(SystemExit) as e:
        runpy.run_path(str(ROOT / "sweeps" / "cost_bench.py"), run_name="__main__")
    assert e.value.code == 0
    res = json.loads(out.read_text())
    row = res["compare"][0]
    assert row["entered"]["found"] == row["mean"]["found"] > 0  # the rules do not change reachability
    assert res["sweep"]["monotone"] is True and res["sweep"]["searches"] == 400


@needs_native
@pytest.mark.slow
def test_cost_bench_fusion_sweep_small():
    fusion_sweep = runpy.run_path(str(ROOT / "sweeps" / "cost_bench.py"))["fusion_sweep"]
    fused = fusion_sweep(50, 8, 1)  # the --small --fusion-sweep run
    assert fused["plans"] == 400 and 0.0 <= fused["success"] <= 1.0 and len(fused["by_scale"]) == 3


@pytest.mark.slow
def test_tune_costs_quick(tmp_path, monkeypatch):
    """Length-ranked against cost-ranked tuning on small cost maps: the files and their fields."""
    run_script(monkeypatch, "tune_costs.py", "--quick", "--out", str(tmp_path))
    res = json.loads((tmp_path / "results.json").read_text())
    assert set(res["rows"]) == {"table3", "length", "cost"}
    assert (
        res["settings"]["cost"]["objective"] == "cost"
        and res["settings"]["length"]["surrogate"]["w_cost"] == 0
    )
    for r in res["rows"].values():
        assert 0.0 <= r["ci95"][0] <= r["rate"] <= r["ci95"][1] <= 1.0
    assert "integrated cost" in (tmp_path / "summary.md").read_text()
    assert (tmp_path / "costs.png").stat().st_size > 10_000
