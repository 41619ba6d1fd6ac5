"""The ``jaxplan`` command line: ``scen`` on the arena benchmark, ``plan``, forwarding."""

from __future__ import annotations

import csv
import json
import re
import sys
import types

import numpy as np
import pytest

from jaxplan import cli
from jaxplan.maps import _movingai as movingai

DATA = movingai.sample_dir()  # arena.map ships inside the package


def test_scen_on_arena(tmp_path, capsys):
    out = tmp_path / "arena.csv"
    rc = cli.main(["scen", f"{DATA}/arena.map", f"{DATA}/arena.map.scen", "--out", str(out), "--batch", "64"])
    printed = capsys.readouterr()
    assert rc == 0, printed.err
    with open(out, newline="") as f:
        rows = list(csv.reader(f))
    assert rows[0] == [
        "start_x",
        "start_y",
        "goal_x",
        "goal_y",
        "found",
        "cost",
        "optimal",
        "expanded",
        "generated",
    ]
    assert len(rows) == 161
    assert "queries=160" in printed.out and "mismatches=0" in printed.out
    body = rows[1:]
    assert all(r[4] == "1" for r in body)
    cost = np.array([float(r[5]) for r in body])
    opt = np.array([float(r[6]) for r in body])
    assert np.abs(cost - opt).max() <= 5e-5
    # rows are in file order: the first query of arena.map.scen is (1, 11) -> (1, 12), length 1
    assert body[0][:4] == ["1", "11", "1", "12"] and body[0][6] == "1"
    assert all(int(r[7]) >= 1 and int(r[8]) >= int(r[7]) for r in body)


def test_scen_reports_mismatches(tmp_path, capsys):
    scen = tmp_path / "wrong.scen"
    scen.write_text("version 1\n0\tarena.map\t49\t49\t1\t11\t1\t12\t2\n")  # true length is 1
    rc = cli.main(["scen", f"{DATA}/arena.map", str(scen), "--out", str(tmp_path / "o.csv"), "--quiet"])
    assert rc == 1
    assert "mismatches=1" in capsys.readouterr().out


def test_plan_prints_one_line(tmp_path, capsys):
    occ = np.zeros((5, 5), bool)
    occ[1:4, 2] = True
    np.save(tmp_path / "m.npy", occ)
    rc = cli.main(["plan", str(tmp_path / "m.npy"), "--start", "2", "0", "--goal", "2", "4"])
    out = capsys.readouterr().out.strip().splitlines()
    assert rc == 0 and len(out) == 1
    assert "status=OK" in out[0] and "cost=6.828427" in out[0] and "path_len=7" in out[0]
    rc = cli.main(["plan", str(tmp_path / "m.npy"), "--start", "2", "2", "--goal", "2", "4"])
    assert rc == 2 and "start" in capsys.readouterr().err


def test_plan_exit_codes_and_path_output(tmp_path, capsys):
    occ = np.zeros((5, 5), bool)
    occ[1:4, 2] = True
    m, walled = str(tmp_path / "m.npy"), str(tmp_path / "walled.npy")
    np.save(m, occ)
    occ[0, 1] = occ[0, 3] = occ[1, 1] = occ[1, 3] = True  # (0, 2) is walled in: unreachable
    np.save(walled, occ)
    csv_out, json_out = tmp_path / "p.csv", tmp_path / "p.json"
    # found: exit 0, the path printed and saved in both formats
    argv = ["plan", m, "--start", "2", "0", "--goal", "2", "4", "--print-path"]
    assert cli.main(argv + ["--save-path", str(csv_out)]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert "status=OK" in lines[0] and lines[1] == "row,col" and lines[2] == "2,0" and lines[-1] == "2,4"
    cells = [[int(v) for v in ln.split(",")] for ln in lines[2:]]
    assert len(cells) == 7 and all(
        max(abs(a - c), abs(b - d)) == 1 for (a, b), (c, d) in zip(cells, cells[1:])
    )
    with open(csv_out, newline="") as f:
        rows = list(csv.reader(f))
    assert rows[0] == ["row", "col"] and [[int(v) for v in r] for r in rows[1:]] == cells
    assert cli.main(argv[:-1] + ["--save-path", str(json_out)]) == 0
    doc = json.loads(json_out.read_text())
    assert doc["status"] == "OK" and doc["path"] == cells and doc["start"] == [2, 0] and doc["goal"] == [2, 4]
    assert doc["cost"] == pytest.approx(4 + 2 * np.sqrt(2), rel=1e-6)
    capsys.readouterr()
    # no path: exit 1, an empty path written (so no stale file is left), nothing printed
    argv = ["plan", walled, "--start", "2", "0", "--goal", "0", "2", "--print-path"]
    assert cli.main(argv + ["--save-path", str(csv_out)]) == 1
    out = capsys.readouterr()
    assert "status=NO_PATH" in out.out and len(out.out.strip().splitlines()) == 1 and "no path" in out.err
    assert csv_out.read_text().splitlines() == ["row,col"]
    assert cli.main(argv + ["--save-path", str(json_out)]) == 1
    doc = json.loads(json_out.read_text())
    assert doc["status"] == "NO_PATH" and doc["path"] == [] and doc["cost"] is None
    # a path longer than --max-path: exit 3, no partial path
    argv = [
        "plan",
        m,
        "--start",
        "2",
        "0",
        "--goal",
        "2",
        "4",
        "--max-path",
        "3",
        "--save-path",
        str(json_out),
    ]
    assert cli.main(argv) == 3
    assert json.loads(json_out.read_text())["path"] == [] and "PATH_OVERFLOW" in capsys.readouterr().out
    # a bad --save-path is refused before the search: exit 2, nothing written
    for bad in (tmp_path / "p.txt", tmp_path / "missing" / "p.csv"):
        assert cli.main(["plan", m, "--start", "2", "0", "--goal", "2", "4", "--save-path", str(bad)]) == 2
        out = capsys.readouterr()
        assert "--save-path" in out.err and out.out == "" and not bad.exists()


def test_plan_help_documents_exit_codes(capsys):
    with pytest.raises(SystemExit):
        cli.main(["plan", "--help"])
    text = capsys.readouterr().out
    assert "exit status" in text and "--save-path" in text and "--print-path" in text
    for code in cli.PLAN_EXIT_CODES:
        assert f"  {code}  " in text


@pytest.mark.parametrize("name", sorted(cli.FORWARDED))
def test_forwarding_subcommands(monkeypatch, name):
    seen = {}
    module = cli.FORWARDED_MODULES[name]
    fake = types.ModuleType(module)
    fake.main = lambda argv: seen.setdefault("argv", argv) and 0
    monkeypatch.setitem(sys.modules, module, fake)
    assert cli.main([name, "--fast", "x", "--help"]) == 0
    assert seen["argv"] == ["--fast", "x", "--help"]


def test_help_lists_all_subcommands(capsys):
    with pytest.raises(SystemExit):
        cli.main(["--help"])
    text = capsys.readouterr().out
    for name in ("demo", "plan", "scen", "sweep", "bench", "figures"):
        assert name in text


def test_python_m_jaxplan_runs_the_command_line(tmp_path):
    """``python -m jaxplan`` is the ``jaxplan`` command (jaxplan/__main__.py), from any folder."""
    import subprocess

    out = subprocess.run(
        [sys.executable, "-m", "jaxplan", "--help"], capture_output=True, text=True, cwd=tmp_path, timeout=120
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("usage: jaxplan ") and "plan" in out.stdout and "scen" in out.stdout


@pytest.mark.slow
def test_plan_every_format_every_planner(tmp_path, capsys):
    """jaxplan plan reads .map/.npy/.png/.pgm/ROS .yaml, runs astar/apf/hybrid, converts metres
    with --world, saves and draws; exit 4 when the robot does not reach the goal."""
    from jaxplan.maps import _files as files
    from jaxplan.maps import _movingai as movingai

    occ = np.zeros((14, 14), bool)
    occ[4:10, 7] = True
    paths = {".npy": tmp_path / "m.npy", ".map": tmp_path / "m.map", ".png": tmp_path / "m.png"}
    np.save(paths[".npy"], occ)
    movingai.write_map(paths[".map"], occ)
    files.write_image(paths[".png"], occ)
    files.write_ros(tmp_path / "m.yaml", occ, 0.1, (1.0, 2.0))
    for path in paths.values():
        assert cli.main(["plan", str(path), "--start", "7", "3", "--goal", "7", "11"]) == 0
    out = capsys.readouterr().out
    assert out.count("status=OK planner=astar") == 3
    # hybrid from metres on the ROS map: cell (7, 3) is x = 1 + 3.5 * 0.1, y = 2 + (13 - 7 + 0.5) * 0.1
    csv_path = tmp_path / "t.csv"
    argv = ["plan", str(tmp_path / "m.yaml"), "--world", "--start", "1.35", "2.65", "--goal", "2.15", "2.65"]
    argv += ["--planner", "hybrid", "--save-path", str(csv_path), "--out", str(tmp_path / "f.png")]
    assert cli.main(argv) == 0
    line = capsys.readouterr().out
    assert "status=OK planner=hybrid" in line and "steps=" in line and "min_clear_static=" in line
    rows = csv_path.read_text().splitlines()
    assert rows[0] == "row,col,x,y" and len(rows) > 50
    assert (tmp_path / "f.png").stat().st_size > 10_000
    # moving obstacles through a file; an APF that stalls in a U trap exits 4
    u = np.zeros((16, 16), bool)
    u[4:11, 5] = u[4:11, 10] = u[10, 5:11] = True
    np.save(tmp_path / "u.npy", u)
    mv = tmp_path / "mv.json"
    mv.write_text('{"ends": [[[1, 1], [1, 6]]], "speed": [0.5]}')
    argv = ["plan", str(tmp_path / "u.npy"), "--start", "2", "7.5", "--goal", "13", "7.5", "--planner", "apf"]
    assert cli.main([*argv, "--moving", str(mv)]) == 4
    out = capsys.readouterr()
    assert (
        "did not reach the goal" in out.err and len(re.findall(r"\bstatus=", out.out)) == 1
    )  # the status once
    assert cli.main(["plan", str(paths[".npy"]), "--world", "--start", "1", "1", "--goal", "2", "2"]) == 2
    assert "--world needs a ROS" in capsys.readouterr().err
    mv.write_text('{"ends": [1, 2]}')
    assert cli.main([*argv, "--moving", str(mv)]) == 2
    assert "mv.json" in capsys.readouterr().err


def test_the_command_cache_folder(monkeypatch, tmp_path):
    """The jaxplan command's compilation cache: $JAXPLAN_CACHE_DIR, 'off', or under the XDG cache."""
    monkeypatch.setenv("JAXPLAN_CACHE_DIR", str(tmp_path / "c"))
    assert cli.cache_dir() == str(tmp_path / "c")
    for off in ("off", "", "0"):
        monkeypatch.setenv("JAXPLAN_CACHE_DIR", off)
        assert cli.cache_dir() is None
    monkeypatch.delenv("JAXPLAN_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "x"))
    assert cli.cache_dir() == str(tmp_path / "x" / "jaxplan" / "jax")


def test_scen_without_queries_prints_no_timing(tmp_path, capsys):
    from jaxplan.maps import _movingai as movingai

    movingai.write_map(tmp_path / "e.map", np.zeros((8, 8), bool))
    (tmp_path / "e.scen").write_text("version 1\n")
    assert (
        cli.main(
            ["scen", str(tmp_path / "e.map"), str(tmp_path / "e.scen"), "--out", str(tmp_path / "o.csv")]
        )
        == 0
    )
    out = capsys.readouterr().out
    assert "queries=0" in out and "no queries" in out and "per_query" not in out


@pytest.fixture
def small_map(tmp_path):
    occ = np.zeros((5, 5), bool)
    occ[1:4, 2] = True
    np.save(tmp_path / "m.npy", occ)
    return str(tmp_path / "m.npy")


@pytest.mark.parametrize(
    ("extra", "named"),
    [
        (["--w", "2"], "--w must be in [0, 1], got 2.0"),
        (["--w", "nan"], "--w must be in [0, 1], got nan"),
        (["--w", "-0.5", "--planner", "hybrid"], "--w must be in [0, 1]"),
        (["--w", "1.5", "--planner", "apf"], "--w must be in [0, 1]"),
        (["--max-path", "0"], "--max-path must be an integer >= 1"),
        (["--robot-radius", "nan"], "--robot-radius must be >= 0"),
        (["--robot-radius", "-1", "--planner", "hybrid"], "--robot-radius must be >= 0"),
        (["--max-steps", "0", "--planner", "apf"], "--max-steps must be >= 1"),
        (["--planner", "hybrid", "--set", "k_rep=-1"], "--set k_rep: APFParams.k_rep must be"),
        (["--planner", "hybrid", "--w", "0.7", "--set", "rho0=0"], "--set rho0: APFParams.rho0 must be"),
    ],
)
def test_plan_refuses_a_number_out_of_range_naming_the_option(small_map, capsys, extra, named):
    """Invalid input is exit 2 before any work, named as the user typed it (not exit 3
    "search incomplete (INVALID_INPUT)", not "--params None" when --params was not given)."""
    rc = cli.main(["plan", small_map, "--start", "2", "0", "--goal", "2", "4", *extra])
    out = capsys.readouterr()
    assert rc == 2 and named in out.err and out.out == "", out.err
    assert "None" not in out.err and "INVALID_INPUT" not in out.err


@pytest.mark.parametrize("planner", ["astar", "hybrid"])
def test_plan_refuses_fractional_cells(small_map, capsys, planner):
    """The grid planners take cells: ``--start 1.5 2`` is refused like ``astar((1.5, 2), ...)``,
    not rounded; ``--start 2.0 0`` is the cell (2, 0)."""
    for flag, cell in (("--start", ["1.5", "0"]), ("--goal", ["2", "3.9"])):
        cells = {"--start": ["2", "0"], "--goal": ["2", "4"], flag: cell}
        argv = [
            "plan",
            small_map,
            "--planner",
            planner,
            "--start",
            *cells["--start"],
            "--goal",
            *cells["--goal"],
        ]
        assert cli.main(argv) == 2
        err = capsys.readouterr().err
        assert f"{flag} must be an integer (row, col) pair" in err, err
    assert cli.main(["plan", small_map, "--start", "2.0", "0", "--goal", "2", "4"]) == 0
    assert cli.main(["plan", small_map, "--start", "2", "2", "--goal", "2", "4"]) == 2
    assert "--start (2, 2) is on an obstacle" in capsys.readouterr().err


def test_sweep_names_the_set_option(capsys):
    with pytest.raises(SystemExit) as e:
        cli.main(["sweep", "--kind", "hybrid", "--set", "k_rep=-1", "--out", "never-written"])
    err = capsys.readouterr().err
    assert e.value.code == 2 and "--set k_rep: APFParams.k_rep" in err and "None" not in err, err


def test_every_command_takes_the_sample_names(tmp_path, capsys):
    """``sample:arena`` names the shipped map in ``plan`` and ``scen`` alike (and its
    scenario as ``scen``'s second argument), through one resolver."""
    out = tmp_path / "arena.csv"
    argv = ["scen", "sample:arena", "sample:arena", "--out", str(out), "--batch", "64", "--quiet"]
    assert cli.main(argv) == 0, capsys.readouterr().err
    assert "queries=160 mismatches=0" in capsys.readouterr().out
    assert cli.main([*argv[:2], "sample:arena.map.scen", *argv[3:]]) == 0
    assert cli.input_path("sample:arena") == cli.input_path("sample:arena.map") == f"{DATA}/arena.map"
    assert cli.input_path("sample:arena", "scen") == cli.input_path("sample:arena.map", "scen")
    assert cli.input_path("maps/x.map") == "maps/x.map"
    assert cli.main(["scen", "sample:nothing", "sample:arena", "--out", str(out)]) == 2
    assert "no shipped sample 'nothing.map'; the samples are arena.map" in capsys.readouterr().err


def test_scen_refuses_bad_numbers(capsys):
    base = ["scen", "sample:arena", "sample:arena", "--out", "never-written.csv", "--quiet"]
    for extra, named in (
        (["--w", "nan"], "--w must be in [0, 1]"),
        (["--batch", "0"], "--batch must be an integer >= 1"),
        (["--max-path", "-1"], "--max-path must be an integer >= 1"),
    ):
        assert cli.main([*base, *extra]) == 2
        assert named in capsys.readouterr().err


@pytest.mark.parametrize("planner", ["astar", "apf", "hybrid"])
def test_plan_refuses_a_robot_radius_that_fills_the_map(small_map, capsys, planner):
    """A radius that leaves no free cell is one line naming it, for every planner (not a start
    "on an obstacle", not a search that can only fail)."""
    argv = ["plan", small_map, "--start", "2", "0", "--goal", "2", "4", "--planner", planner]
    rc = cli.main([*argv, "--robot-radius", "6"])
    err = capsys.readouterr().err
    assert rc == 2 and "--robot-radius 6.0 leaves no free cell" in err and "on an obstacle" not in err, err


def test_plan_memory_budget_applies_to_reading_the_map(tmp_path, capsys):
    path = tmp_path / "big.npy"
    np.save(path, np.zeros((1000, 1000), bool))  # about 3 MB to read
    rc = cli.main(["plan", str(path), "--start", "0", "0", "--goal", "5", "5", "--memory", "1M"])
    err = capsys.readouterr().err
    assert rc == 5 and "big.npy" in err, err
