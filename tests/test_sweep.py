"""Sweep runner: results equal direct calls, resume after interruption, CSV, bad specs."""

import json

import jax
import numpy as np
import pytest

import jaxplan
from jaxplan.backend import resolve as resolve_backend
from jaxplan.sweep import SweepSpec, load_frame, load_results, main, problems_for, run_sweep, write_csv

SPEC = SweepSpec("astar", n_maps=10, size=12, density=0.2, seed=3, params={"w": [0.0, 0.5, 1.0]}, chunk=4)


@pytest.mark.slow
def test_sweep_matches_direct_calls_and_resumes(tmp_path):
    # interrupted run: only the first chunk
    part = run_sweep(SPEC, str(tmp_path / "a"), progress=False, max_chunks=1)
    assert not part["complete"] and part["cost"].shape == (4, 3)
    full = run_sweep(SPEC, str(tmp_path / "a"), progress=False)
    once = run_sweep(SPEC, str(tmp_path / "b"), progress=False)
    assert full["complete"] and full["cost"].shape == (10, 3)
    for k in ("cost", "expanded", "generated", "status"):
        np.testing.assert_array_equal(full[k], once[k])
    # every entry equals a direct, independent call on the regenerated problem
    occ, start, goal = problems_for(SPEC, np.arange(10))
    close = jax.jit(jaxplan.grid.close_concave)
    search = jax.jit(lambda o, s, g, w: jaxplan.astar(o, s, g, w=w))
    for i in range(10):
        closed = close(occ[i], start[i], goal[i])
        for j, combo in enumerate(full["combos"]):
            res = search(closed, start[i], goal[i], combo["w"])
            assert int(res.expanded) == full["expanded"][i, j]
            assert int(res.status) == full["status"][i, j]
            if bool(res.found):
                assert float(res.cost) == pytest.approx(full["cost"][i, j])
    # w >= 0.5 is optimal: equal costs across w = 0.5 and 1 where found
    found = full["found"][:, 1]
    np.testing.assert_allclose(full["cost"][found, 1], full["cost"][found, 2], rtol=1e-6)


@pytest.mark.slow
def test_sweep_rejects_a_different_spec_in_the_same_folder(tmp_path):
    run_sweep(SPEC, str(tmp_path), progress=False, max_chunks=1)
    other = SPEC._replace(seed=4)
    with pytest.raises(ValueError, match="different sweep"):
        run_sweep(other, str(tmp_path), progress=False)


def test_sweep_bad_spec():
    with pytest.raises(ValueError, match="kind"):
        run_sweep(SPEC._replace(kind="nope"), "/tmp/unused-jaxplan", progress=False)
    with pytest.raises(ValueError, match="params"):
        run_sweep(SPEC._replace(params={}), "/tmp/unused-jaxplan", progress=False)


def test_sweep_cli_and_csv(tmp_path, capsys):
    out = tmp_path / "cli"
    main(
        [
            "--maps",
            "5",
            "--size",
            "10",
            "--chunk",
            "5",
            "--param",
            "w=0.5,1",
            "--out",
            str(out),
            "--no-progress",
        ]
    )
    rows = (out / "results.csv").read_text().strip().splitlines()
    header = rows[0].split(",")
    assert header[:9] == [
        "kind",
        "generator",
        "generator_params",
        "size",
        "density",
        "seed",
        "jax",
        "jaxplan",
        "kernels",
    ]
    assert header[9:11] == ["map_index", "w"]
    first = rows[1].split(",")
    assert first[0] == "astar" and first[1] == "clutter" and first[5] == "0" and first[6] == jax.__version__
    assert first[8] == f"search={resolve_backend()}"  # which A* ran (native or jax)
    assert len(rows) == 1 + 5 * 2
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["spec"]["seed"] == 0 and manifest["jax"] == jax.__version__
    res = load_results(str(out))
    write_csv(res, str(tmp_path / "again.csv"))
    assert (tmp_path / "again.csv").read_text() == (out / "results.csv").read_text()
    assert "5 maps x 2 combinations" in capsys.readouterr().out
    df = load_frame(str(out))  # the same rows as the CSV, as a DataFrame
    assert len(df) == 5 * 2 and list(df.columns) == header
    assert df["w"].tolist() == [0.5, 1.0] * 5 and (df["jaxplan"] == jaxplan.__version__).all()
    assert np.allclose(df["cost"], [float(r.split(",")[header.index("cost")]) for r in rows[1:]])
    i = header.index("status")  # each status code column is followed by its name
    assert header[i + 1] == "status_name"
    assert [r.split(",")[i + 1] for r in rows[1:]] == [
        jaxplan.status_name(int(r.split(",")[i])) for r in rows[1:]
    ]
    assert df["status_name"].tolist() == [jaxplan.status_name(v) for v in df["status"]]


HSPEC = SweepSpec(
    "hybrid",
    n_maps=5,
    size=12,
    density=0.15,
    seed=2,
    params={"w": [0.5, 1.0], "k_rep": [5.0, 20.0], "rho0": [1.0, 2.5]},
    chunk=8,
    static={"max_steps": 400, "max_pocket": 4},
)


@pytest.mark.slow
def test_hybrid_sweep_shared_stage_equals_direct_calls(tmp_path):
    """Each row of a sweep (search once per w, every APF setting on it) equals hybrid_plan
    + run_metrics on that map and setting alone, bit for bit."""
    res = run_sweep(HSPEC, str(tmp_path), progress=False)
    assert res["complete"] and res["status"].shape == (5, 8)
    assert res["combos"][:2] == [
        {"w": 0.5, "k_rep": 5.0, "rho0": 1.0},
        {"w": 0.5, "k_rep": 5.0, "rho0": 2.5},
    ]
    occ, start, goal = problems_for(HSPEC, np.arange(5))
    acfg = jaxplan.apf.APFConfig(max_steps=400, rho0_max=2.5, record="none")
    cfg = jaxplan.HybridConfig(apf=acfg, max_pocket=4)

    @jax.jit
    def one(o, s, g, w, k_rep, rho0):
        p = jaxplan.hybrid.default_params()
        p = p._replace(w=w, apf=p.apf._replace(k_rep=k_rep, rho0=rho0))
        return jaxplan.run_metrics(o, jaxplan.hybrid_plan(o, s, g, p, config=cfg), clear_cap=2.5)

    for i in range(5):
        for j, c in enumerate(res["combos"]):
            m = one(occ[i], start[i], goal[i], c["w"], c["k_rep"], c["rho0"])
            for k, v in m.items():
                assert np.array_equal(np.asarray(v), res[k][i, j]), (i, c, k)
    assert len(set(res["status"].ravel().tolist())) >= 2


@pytest.mark.parametrize(
    "argv, match",
    [
        (["--kind", "astar", "--param", "W=0:1:3"], "unknown parameter 'W'"),
        (["--kind", "astar", "--param", "w=2"], "w must be in"),
        (["--kind", "hybrid", "--param", "krep=5"], "unknown parameter 'krep'"),
        (["--kind", "hybrid", "--param", "k_rep=-5"], "k_rep"),
        (["--kind", "apf", "--param", "w=0.5"], "unknown parameter 'w'"),
        (["--maps", "0"], "--maps"),
        (["--kind", "hybrid", "--static", '{"max_step": 10}'], "unknown static option 'max_step'"),
        (["--kind", "hybrid", "--static", '{"repulsion": "all"}'], "repulsion"),
        (["--kind", "hybrid", "--static", "[1]"], "JSON object"),
        (["--param", "w=0.5", "--param", "w=1"], "twice"),
        (["--kind", "hybrid", "--param", "rho0=2,3", "--static", '{"rho0_max": 2.5}'], "rho0"),
        (["--generator", "foo"], "--generator must be one of"),
        (["--generator", "traps", "--generator-params", '{"nn": 1}'], "unknown option 'nn'"),
        (["--generator", "rooms", "--generator-params", '{"room": 3, "door": 2}'], "door"),
        (["--generator", "clutter", "--generator-params", '{"n": 2}'], "--generator clutter"),
    ],
)
def test_sweep_cli_refuses_a_bad_spec_before_writing(tmp_path, capsys, argv, match):
    out = tmp_path / "run"
    with pytest.raises(SystemExit) as e:
        main([*argv, "--size", "10", "--out", str(out), "--no-progress"])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and match in err, err
    assert not out.exists()  # nothing written: the corrected command starts clean


@pytest.mark.slow
def test_sweep_cli_static_rho0_max_and_resume_message(tmp_path, capsys, monkeypatch):
    out = tmp_path / "run"
    argv = ["--kind", "apf", "--maps", "16", "--size", "10", "--chunk", "8", "--param", "rho0=1,3.5"]
    argv += ["--static", '{"rho0_max": 4, "max_steps": 200}', "--out", str(out), "--no-progress"]
    from jaxplan.sweep import _store as store

    real = store._write_atomic
    calls = []

    def interrupt_second(path, arrays):
        calls.append(path)
        if len(calls) == 2:
            raise KeyboardInterrupt
        real(path, arrays)

    monkeypatch.setattr(store, "_write_atomic", interrupt_second)
    assert main(argv) == 130
    assert "rerun the same command to resume" in capsys.readouterr().out
    monkeypatch.setattr(store, "_write_atomic", real)
    assert main(argv) == 0  # resumes: one chunk was kept
    res = load_results(str(out))
    assert res["complete"] and res["status"].shape == (16, 2)
    assert "16 maps x 2 combinations" in capsys.readouterr().out


@pytest.mark.slow
def test_structured_generator_sweep_rows_are_the_generated_problems(tmp_path):
    """A sweep over trap maps runs exactly the problems jaxplan.maps.problem makes."""
    from jaxplan.maps import _structured as structured

    spec = SweepSpec(
        "astar",
        n_maps=6,
        size=14,
        density=0.0,
        seed=5,
        params={"w": [0.5]},
        chunk=8,
        generator="traps",
        generator_params={"n": 3, "min_sep": 6.0},
    )
    res = run_sweep(spec, str(tmp_path), progress=False)
    root = jax.random.key(5)
    search = jax.jit(lambda o, s, g: jaxplan.astar(o, s, g, w=0.5))
    close = jax.jit(jaxplan.grid.close_concave)
    for i in range(6):
        pb = structured.problem(jax.random.fold_in(root, i), (14, 14), "traps", {"n": 3}, min_sep=6.0)
        np.testing.assert_array_equal(res["start"][i], np.asarray(pb.start))
        np.testing.assert_array_equal(res["goal"][i], np.asarray(pb.goal))
        assert bool(res["placed"][i]) == bool(pb.ok)
        r = search(close(pb.occ, pb.start, pb.goal), pb.start, pb.goal)
        assert int(r.status) == res["status"][i, 0] == 0  # placed in one component: always found
        assert int(r.expanded) == res["expanded"][i, 0]
