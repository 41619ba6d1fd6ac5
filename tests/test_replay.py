"""jaxplan replay: a sweep row rebuilt from the manifest and rerun alone reproduces its stored
metrics bit for bit, on the sweep's backend and on the other one; a changed row is caught."""

from __future__ import annotations

import glob
import os

import numpy as np
import pytest
from backends import BACKENDS

from jaxplan import cli
from jaxplan.sweep import SweepSpec, load_results, run_sweep
from jaxplan.sweep import _replay as rp


@pytest.fixture(scope="module")
def sweeps(tmp_path_factory):
    out = {}
    specs = {
        "hybrid": SweepSpec(
            "hybrid", 8, 10, 0.15, 3, {"w": [0.5, 1.0], "k_rep": [5.0, 20.0], "rho0": [1.0, 2.0]}
        ),
        "astar": SweepSpec("astar", 8, 12, 0.2, 4, {"w": [0.5, 0.8]}),
    }
    for kind, spec in specs.items():
        folder = tmp_path_factory.mktemp(kind)
        run_sweep(spec, str(folder), progress=False, load=False)
        out[kind] = str(folder)
    return out


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.slow_ids("jax")
def test_rows_replay_bit_for_bit_on_either_backend(sweeps, backend):
    res = load_results(sweeps["hybrid"])
    n_rows = len(res["map_index"]) * len(res["combos"])
    rows = np.random.default_rng(0).choice(n_rows, size=12, replace=False)
    assert rp.replay_rows(sweeps["hybrid"], rows, backend=backend).all()
    if backend != "native":  # the rows on the other backend; the figures' runs below once
        return
    one = rp.replay(sweeps["hybrid"], int(rows[0]), backend=backend)
    assert one.reproduced and one.mismatched == () and set(one.stored) == set(one.rerun)
    assert one.combo == res["combos"][int(rows[0]) % len(res["combos"])]
    assert len(one.traj) == one.rerun["steps"] + 1  # the recorded run: every position
    assert np.array_equal(one.occ, np.asarray(rp.problems_for(res["spec"], np.array([one.map_index]))[0][0]))
    a = rp.replay(sweeps["astar"], 5, backend=backend)
    assert a.reproduced and len(a.path) == a.rerun["path_len"]
    assert "start" not in a.stored and "goal" not in a.stored  # (maps, 2) arrays, not metrics


def test_a_two_combination_sweep_writes_no_start_or_goal_column(sweeps, tmp_path):
    from jaxplan.sweep import write_csv

    write_csv(sweeps["astar"], str(tmp_path / "r.csv"))
    header = (tmp_path / "r.csv").read_text().splitlines()[0].split(",")
    assert "status" in header and "start" not in header and "goal" not in header


def test_a_changed_row_is_not_reproduced(sweeps, tmp_path, capsys):
    import shutil

    folder = tmp_path / "changed"
    shutil.copytree(sweeps["hybrid"], folder)
    first = sorted(glob.glob(os.path.join(folder, "chunk_*.npz")))[0]
    data = dict(np.load(first))
    data["length"] = data["length"].copy()
    data["length"][0, 1] = np.nextafter(data["length"][0, 1], np.float32(np.inf))  # one ulp off
    np.savez(first, **data)
    r = rp.replay(str(folder), 1, trajectory=False)
    assert r.mismatched == ("length",) and not r.reproduced
    assert cli.main(["replay", str(folder), "1"]) == 1
    out, err = capsys.readouterr()
    assert "NOT reproduced: length differ" in out and "length: stored" in err


def test_the_command_draws_and_refuses_bad_input(sweeps, tmp_path, capsys):
    fig = tmp_path / "row.png"
    assert cli.main(["replay", sweeps["hybrid"], "3", "--out", str(fig)]) == 0
    out = capsys.readouterr().out
    assert out.startswith("row 3: map 0,") and "reproduced bit for bit" in out and fig.stat().st_size > 0
    assert cli.main(["replay", sweeps["hybrid"], "64"]) == 2  # 8 maps x 8 combinations
    assert "row must be in [0, 64)" in capsys.readouterr().err
    assert cli.main(["replay", str(tmp_path), "0"]) == 2
    assert "no manifest.json" in capsys.readouterr().err
    assert cli.main(["replay", sweeps["hybrid"], "0", "--out", str(tmp_path / "x.txt")]) == 2
    with pytest.raises(ValueError, match="no rollout"):
        rp.animate(rp.replay(sweeps["astar"], 0), str(tmp_path / "a.gif"))


def test_the_animation_draws_the_figure_once_and_keeps_the_title_inside(sweeps, tmp_path, monkeypatch):
    """A replay's GIF: the map, ticks and legend are drawn once, not once per frame (a redraw
    and relayout per frame took 65-92 s for one 64 x 64 row), and the title, broken into lines,
    stays inside the frame (it ran off both sides)."""
    from matplotlib.figure import Figure
    from PIL import Image

    draws = []
    full_draw = Figure.draw
    monkeypatch.setattr(Figure, "draw", lambda self, renderer: draws.append(1) or full_draw(self, renderer))
    r = rp.replay(sweeps["hybrid"], 5)
    gains = {f"gain_{k}": 1.0 for k in range(12)}  # the row's title and more: wider than the figure
    (gif,) = rp.animate(r._replace(combo={**r.combo, **gains}), str(tmp_path / "row.gif"), frames=10)
    assert len(draws) == 1
    with Image.open(gif) as im:
        assert im.n_frames == min(10, len(r.traj))
        for i in (0, im.n_frames - 1):
            im.seek(i)
            rgb = np.asarray(im.convert("RGB"))
            assert (rgb[:, :3] == 255).all() and (rgb[:, -3:] == 255).all() and (rgb[:3] == 255).all()
    with pytest.raises(ValueError, match="frames must be an integer >= 1"):
        rp.animate(r, str(tmp_path / "none.gif"), frames=0)
    assert cli.main(["replay", sweeps["hybrid"], "5", "--out", str(tmp_path / "f.gif"), "--frames", "0"]) == 2
    assert not (tmp_path / "f.gif").exists()
