"""Sweep runner: results equal direct calls, resume after interruption, CSV, bad specs."""

import json

import jax
import numpy as np
import pytest

import jaxplan
from jaxplan.sweep import SweepSpec, load_results, main, problems_for, run_sweep, write_csv

SPEC = SweepSpec("astar", n_maps=10, size=12, density=0.2, seed=3, params={"w": [0.0, 0.5, 1.0]}, chunk=4)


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
    assert rows[0].split(",")[:2] == ["map_index", "w"]
    assert len(rows) == 1 + 5 * 2
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["spec"]["seed"] == 0 and manifest["jax"] == jax.__version__
    res = load_results(str(out))
    write_csv(res, str(tmp_path / "again.csv"))
    assert (tmp_path / "again.csv").read_text() == (out / "results.csv").read_text()
    assert "5 maps x 2 combinations" in capsys.readouterr().out
