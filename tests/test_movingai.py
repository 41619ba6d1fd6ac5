"""MovingAI benchmark maps: parsing, malformed files, and A* costs against the published
optimal lengths (w = 0.5, octile heuristic, no corner cutting: the benchmark's rules)."""

from __future__ import annotations

import pathlib
import re
import subprocess

import numpy as np
import pytest
from backends import BACKENDS

from jaxplan import Status
from jaxplan.maps import _movingai as movingai
from jaxplan.maps import read_map, read_scen, write_map
from jaxplan.maps._movingai import data_dir
from jaxplan.search import path_cost64, plan_batch

ROOT = pathlib.Path(__file__).resolve().parent.parent
DATA = str(ROOT / "tests" / "data" / "movingai")  # the larger maps ship inside the repository
SAMPLE = [f"{m}.map{ext}" for m in ("den312d", "random512-10-0") for ext in ("", ".scen")]
SHIPPED = ["arena.map", "arena.map.scen"]  # inside the package: movingai.sample_dir()


def git_files(*paths) -> list[str]:
    """Files under ``paths`` that git tracks (the contents of a fresh clone)."""
    if not (ROOT / ".git").exists():
        pytest.skip("not a git checkout")
    cmd = ["git", "ls-files", "--", *paths]
    return subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, check=True).stdout.split()


def load(name):
    occ = read_map(movingai.find(f"{name}.map"))
    scen = read_scen(movingai.find(f"{name}.map.scen"))
    movingai.check_scen_map(scen, occ, name)
    return occ, scen


def plan_queries(occ, starts, goals, *, batch=None, **kw):
    """What ``jaxplan scen`` computes: :func:`plan_batch` fields and the float64 ``length``."""
    res = plan_batch(occ, starts, goals, chunk=batch, **kw)
    out = {k: getattr(res, k) for k in ("found", "status", "cost", "path_len", "expanded", "generated")}
    out["length"] = path_cost64(res.path, res.path_len)
    return out


def check_queries(occ, scen, idx, **kw):
    out = plan_queries(occ, scen.start_rc[idx], scen.goal_rc[idx], w=0.5, heuristic="octile", **kw)
    assert (out["status"] == Status.OK).all(), np.unique(out["status"], return_counts=True)
    err = np.abs(out["length"] - scen.optimal[idx])
    bad = np.nonzero(err > scen.tolerance[idx])[0]
    assert bad.size == 0, [(int(idx[i]), float(out["length"][i]), scen.optimal_text[idx[i]]) for i in bad[:5]]
    # the sample's lengths are tighter than the tolerance allows for (which covers float32
    # optima): within half the last printed digit plus 3e-10 relative (their sqrt 2 has 9
    # decimals), so the paths are optimal to the printed precision
    strict = (
        np.array([movingai.printed_tolerance(scen.optimal_text[i]) for i in idx]) + 3e-10 * scen.optimal[idx]
    )
    assert (err <= strict).all(), np.nonzero(err > strict)[0][:5]
    # the float32 g agrees with the exact length of the returned path, within the float32
    # rounding of each addition and of sqrt 2 (each at most 2**-24 of the running sum)
    bound = 2.0 * out["path_len"] * np.maximum(out["length"], 1.0) * 2.0**-24
    assert (np.abs(out["cost"] - out["length"]) <= bound).all()
    return out


def test_sample_ships_in_the_repository(monkeypatch):
    """A fresh clone finds the sample: ``data_dir()`` defaults to the tracked in-repo copy."""
    monkeypatch.delenv("JAXPLAN_MOVINGAI", raising=False)
    assert pathlib.Path(data_dir()).resolve() == pathlib.Path(DATA)
    tracked = git_files("tests/data/movingai")
    assert sorted(tracked) == sorted(f"tests/data/movingai/{f}" for f in SAMPLE + ["README.md"])
    shipped = git_files("jaxplan/maps/samples")
    assert sorted(shipped) == sorted(f"jaxplan/maps/samples/{f}" for f in SHIPPED + ["README.md"])
    for folder in (ROOT / "tests" / "data" / "movingai", pathlib.Path(movingai.sample_dir())):
        readme = (folder / "README.md").read_text()
        for words in ("Sturtevant", "Benchmarks for Grid-Based Pathfinding", "4(2)", "2012", "ODC-By"):
            assert words in readme


def test_data_dir_override(monkeypatch, tmp_path):
    monkeypatch.setenv("JAXPLAN_MOVINGAI", str(tmp_path))
    assert data_dir() == str(tmp_path)
    monkeypatch.setenv("JAXPLAN_MOVINGAI", str(tmp_path / "missing"))
    with pytest.raises(FileNotFoundError, match="JAXPLAN_MOVINGAI"):
        data_dir()


def test_nothing_refers_to_a_folder_outside_the_repository():
    """Code, tests, scripts and build files use only what the clone contains. (The pattern is
    assembled from pieces so that this file does not match it.)"""
    word = "sha" + "red"
    # a path through the folder ("<word>/data", "../<word>"), os.path.join(..., "<word>",
    # "data") or pathlib's / "<word>"; the word alone (a test parameter name) is fine
    pattern = re.compile(rf"{word}[/\\]|[\"']{word}[\"']\s*,\s*[\"']data|/\s*[\"']{word}[\"']")
    listed = git_files(
        "jaxplan", "tests", "sweeps", "figures", "notebooks", "Makefile", "pyproject.toml", "README.md", ".ci"
    )
    texts = [f for f in listed if not f.endswith((".png", ".pdf", ".map", ".scen"))]
    assert len(texts) > 40
    hits = [f for f in texts if pattern.search((ROOT / f).read_text(encoding="utf-8"))]
    assert hits == []


def test_map_and_scen_parsing():
    occ, scen = load("den312d")
    assert occ.shape == (81, 65)  # height 81 rows, width 65 columns
    assert len(scen.bucket) == 320 and (scen.width == 65).all() and (scen.height == 81).all()
    assert scen.start_rc.shape == (320, 2)
    # first query: "0 maps/dao/den312d.map 65 81 10 11 13 12 3.41421": x = column, y = row
    assert scen.start_rc[0].tolist() == [11, 10] and scen.goal_rc[0].tolist() == [12, 13]
    assert scen.optimal_text[0] == "3.41421" and scen.tolerance[0] == pytest.approx(5e-6 + 1e-5 * 3.41421)
    assert not occ[11, 10] and not occ[12, 13]
    occ5, scen5 = load("random512-10-0")
    assert occ5.shape == (512, 512) and len(scen5.bucket) == 1780
    assert scen5.tolerance[0] == pytest.approx(5e-9 + 1e-5 * 2.41421356)
    # '@' and 'T' are blocked, '.' is free: count them in the raw text
    text = open(movingai.sample_path("arena")).read().splitlines()[4:]
    arena = read_map(movingai.sample_path("arena"))
    assert arena.sum() == sum(row.count("T") + row.count("@") for row in text)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("name", ["arena", "den312d"])
@pytest.mark.slow_ids("den312d-jax", "arena-jax")
def test_all_queries_match_optimal(name, backend):
    occ, scen = load(name)
    check_queries(occ, scen, np.arange(len(scen.bucket)), backend=backend)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.slow
def test_random512_sample_matches_optimal(backend):
    occ, scen = load("random512-10-0")
    idx = np.arange(0, len(scen.bucket), 7)  # 255 queries over all buckets, short and long
    assert scen.bucket[idx].max() == scen.bucket.max()
    check_queries(occ, scen, idx, max_path=2048, batch=64, backend=backend)


# native: all 1780 queries in seconds, in the default suite; the JAX search behind the slow marker
@pytest.mark.parametrize("backend", [pytest.param("jax", marks=pytest.mark.slow), BACKENDS[1]])
@pytest.mark.slow_ids("native")
def test_random512_all_queries_match_optimal(backend):
    occ, scen = load("random512-10-0")
    check_queries(occ, scen, np.arange(len(scen.bucket)), max_path=2048, batch=64, backend=backend)


def test_write_map_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    occ = rng.random((7, 11)) < 0.3
    p = tmp_path / "r.map"
    write_map(p, occ)
    assert np.array_equal(read_map(p), occ)


def test_float32_printed_optimum_counts_as_optimal(tmp_path, capsys):
    """A DAO scenario prints 78.8822 for 11 straight + 48 diagonal moves (the exact length is
    78.88225099, the file's value a float32 sum): the optimal path is not a mismatch."""
    from jaxplan import cli

    write_map(tmp_path / "open.map", np.zeros((49, 60), bool))
    line = "0\topen.map\t60\t49\t0\t0\t59\t48\t{}\n"  # (x, y) = (0, 0) -> (59, 48)
    (tmp_path / "f32.scen").write_text("version 1\n" + line.format("78.8822"))
    scen = read_scen(tmp_path / "f32.scen")
    exact = 11 + 48 * np.sqrt(2.0)
    assert abs(exact - scen.optimal[0]) > movingai.printed_tolerance("78.8822")  # the old check failed
    assert abs(exact - scen.optimal[0]) <= scen.tolerance[0]
    argv = ["scen", str(tmp_path / "open.map"), str(tmp_path / "f32.scen"), "--quiet"]
    assert cli.main(argv + ["--out", str(tmp_path / "o.csv")]) == 0
    assert "mismatches=0" in capsys.readouterr().out
    row = (tmp_path / "o.csv").read_text().splitlines()[1].split(",")
    assert float(row[5]) == pytest.approx(exact, abs=1e-8)  # the returned path: 11 + 48 sqrt 2
    # a length one straight move away is still a mismatch (and so is 0.3 % off)
    for wrong in ("79.8822", "79.1188", "78.6459"):
        (tmp_path / "w.scen").write_text("version 1\n" + line.format(wrong))
        argv = ["scen", str(tmp_path / "open.map"), str(tmp_path / "w.scen"), "--quiet"]
        assert cli.main(argv + ["--out", str(tmp_path / "w.csv")]) == 1, wrong
        assert "mismatches=1" in capsys.readouterr().out


def test_printed_tolerance():
    assert movingai.printed_tolerance("3.41421") == pytest.approx(5e-6)
    assert movingai.printed_tolerance("708.51385192") == pytest.approx(5e-9)
    assert movingai.printed_tolerance("62.1543") == pytest.approx(5e-5)
    assert movingai.printed_tolerance("2") == pytest.approx(5e-5)  # %g: "2" is "2.0000"
    assert movingai.printed_tolerance("1.5e-3") == pytest.approx(5e-5 * 1e-3)


GOOD_MAP = "type octile\nheight 2\nwidth 3\nmap\n..@\nT.G\n"


@pytest.mark.parametrize(
    "text, line",
    [
        ("type hex\nheight 2\nwidth 3\nmap\n..@\nT.G\n", 1),
        ("type octile\nheight two\nwidth 3\nmap\n..@\nT.G\n", 2),
        ("type octile\nheight 2\nwidth 3\nmop\n..@\nT.G\n", 4),
        ("type octile\nheight 2\nwidth 3\nmap\n..@\nT.\n", 6),  # short row
        ("type octile\nheight 2\nwidth 3\nmap\n..@\nT?G\n", 6),  # unknown terrain
        ("type octile\nheight 3\nwidth 3\nmap\n..@\nT.G\n", 7),  # missing row
    ],
)
def test_malformed_map_names_file_and_line(tmp_path, text, line):
    p = tmp_path / "bad.map"
    p.write_text(text)
    with pytest.raises(ValueError, match=rf"bad\.map:{line}:"):
        read_map(p)
    (tmp_path / "good.map").write_text(GOOD_MAP)
    assert read_map(tmp_path / "good.map").tolist() == [[False, False, True], [True, False, False]]


@pytest.mark.parametrize(
    "body, line",
    [
        ("version 2\n", 1),
        ("version 1\n0\tm.map\t3\t2\t0\t0\t1\t1\t1.41421\n0\tm.map\t3\t2\t0\t0\t1\t1\n", 3),  # 8 fields
        ("version 1\n0\tm.map\t3\t2\tx\t0\t1\t1\t1.41421\n", 2),  # not a number
        ("version 1\n0\tm.map\t3\t2\t0\t0\t1\t1\tnan\n", 2),
        ("version 1\n\n0\tm.map\t3\t2\t0\t0\t3\t1\t2\n", 3),  # goal outside the map
    ],
)
def test_malformed_scen_names_file_and_line(tmp_path, body, line):
    p = tmp_path / "bad.scen"
    p.write_text(body)
    with pytest.raises(ValueError, match=rf"bad\.scen:{line}:"):
        read_scen(p)
