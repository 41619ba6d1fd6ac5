"""jaxplan.presets: the shipped gain sets agree with what they claim (Table 3 is the library's
default, the tuned set carries its provenance), ``--params`` / ``--set`` on ``jaxplan plan``
and ``jaxplan sweep`` (one-line errors naming the valid names), and gains tuned on 32 x 32
rooms reach the goal of a room with a C-shaped wall where Table 3's gains stall."""

from __future__ import annotations

import json

import numpy as np
import pytest

from jaxplan import apf, cli, hybrid, presets
from jaxplan.maps import _files as files
from jaxplan.planner import plan_one


def c_wall_room(seed: int = 0, density: float = 0.04) -> np.ndarray:
    """A 30 x 40 room: one C-shaped wall whose pocket opens toward the start (left), and
    light uniform clutter (none around the start and the goal)."""
    occ = np.zeros((30, 40), bool)
    occ[7:23, 26] = True
    occ[7, 18:27] = True
    occ[22, 18:27] = True
    clutter = np.random.default_rng(seed).random(occ.shape) < density
    clutter[12:18, 2:8] = False
    clutter[12:18, 33:39] = False
    return occ | clutter


START, GOAL = ("15", "4"), ("15", "36")


def test_table3_preset_is_the_library_default():
    p, d = presets.load("table3"), hybrid.default_params()
    for name in presets.PLAN_FIELDS:
        assert float(getattr(p, name)) == float(getattr(d, name)), name
    for name in apf.APFParams._fields:
        assert float(getattr(p.apf, name)) == float(getattr(d.apf, name)), name


@pytest.mark.parametrize("name", presets.NAMES)
def test_every_preset_loads_checked_with_provenance(name):
    doc = presets.describe(name)
    assert doc["name"] == name and doc["description"] and doc["provenance"]
    hybrid.check_params(presets.load(name))
    if name != "table3":  # tuned: how it was made
        prov = doc["provenance"]
        assert prov["command"].startswith("jaxplan tune ") and prov["date"] and prov["versions"]["jax"]
        assert isinstance(prov["seed"], int) and prov["map_seeds"]
        assert set(doc["tuned"]) <= set(apf.APFParams._fields)
        tuned = presets.load(name).apf
        assert any(float(getattr(tuned, n)) != float(getattr(apf.default_params(), n)) for n in doc["tuned"])


def test_load_overrides_and_one_line_errors(tmp_path):
    p = presets.load("table3", k_rep=5.0, w=0.7)
    assert float(p.apf.k_rep) == 5.0 and float(p.w) == np.float32(0.7) and float(p.apf.k_att) == 20.0
    with pytest.raises(ValueError, match="unknown name 'k_nope'; valid names: w, clearance"):
        presets.load("table3", k_nope=1.0)
    with pytest.raises(ValueError, match="APFParams.k_rep must be"):
        presets.load("table3", k_rep=-1.0)
    with pytest.raises(ValueError, match="neither a preset"):
        presets.load("nope")
    bad = tmp_path / "p.json"
    bad.write_text(json.dumps({"params": {"k_att": 1.0, "k_zzz": 2.0}}))
    with pytest.raises(ValueError, match="k_zzz"):
        presets.load(str(bad))
    bad.write_text("{")
    with pytest.raises(ValueError, match="not valid JSON"):
        presets.load(str(bad))


def test_parse_set():
    assert presets.parse_set(["k_rep=5", "rho0=1.5", "k_rep=6"]) == {"k_rep": 6.0, "rho0": 1.5}
    for item, message in [
        ("k_rep", "expected NAME=VALUE"),
        ("k_zzz=1", "unknown name 'k_zzz'; valid names: w, clearance, corner_trim, spacing, k_att"),
        ("k_rep=abc", "VALUE must be a number"),
        ("k_rep=nan", "finite"),
    ]:
        with pytest.raises(ValueError, match=message):
            presets.parse_set([item])


@pytest.fixture
def room(tmp_path):
    path = tmp_path / "room.png"
    files.write_image(str(path), c_wall_room())
    return str(path)


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--set", "k_zzz=1"], "unknown name 'k_zzz'; valid names: w, clearance"),
        (["--set", "k_rep=abc"], "VALUE must be a number"),
        (["--set", "k_rep=-1"], "APFParams.k_rep must be"),
        (["--set", "w=0.7"], "sets w with --w"),
        (["--params", "nope"], "neither a preset (table3, general) nor a file"),
    ],
)
def test_plan_bad_params_are_one_line(room, capsys, extra, message):
    rc = cli.main(["plan", room, "--start", *START, "--goal", *GOAL, "--planner", "hybrid", *extra])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and message in err and len(err.splitlines()) == 1, err


def test_plan_params_need_a_rollout_planner(room):
    with pytest.raises(ValueError, match="apf and hybrid"):
        plan_one(c_wall_room(), (15, 4), (15, 36), planner="astar", params=presets.load("table3"))


def test_plan_with_the_general_preset_where_table3_stalls(room, capsys):
    argv = ["plan", room, "--start", *START, "--goal", *GOAL, "--planner", "hybrid"]
    assert cli.main(argv) == 4
    assert "status=STALLED" in capsys.readouterr().out
    assert cli.main([*argv, "--params", "general"]) == 0
    assert "status=OK" in capsys.readouterr().out
    # --set on top of a preset: Table 3 with general's gains set one by one is general
    g = presets.describe("general")["params"]
    sets = [f"--set={n}={g[n]!r}" for n in presets.describe("general")["tuned"]]
    assert cli.main([*argv, *sets]) == 0


def test_sweep_starts_from_a_preset():
    from jaxplan.sweep import _command as command

    ap = command.build_parser()
    base = ["--kind", "hybrid", "--maps", "2", "--size", "8", "--out", "unused"]
    spec = command.spec_from_args(ap, ap.parse_args([*base, "--params", "general", "--set", "k_rep=5"]))
    g = presets.values("general")
    tuned = presets.describe("general")["tuned"]
    assert spec.params["k_rep"] == [5.0]
    for n in tuned:
        if n != "k_rep":
            assert spec.params[n] == [g[n]], n
    # a --param axis of the same name wins over the preset's value
    spec = command.spec_from_args(ap, ap.parse_args([*base, "--params", "general", "--param", "k_att=10,20"]))
    assert spec.params["k_att"] == [10.0, 20.0]
    assert len(spec.combos()) == 2


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--kind", "astar", "--params", "general"], "has no gains"),
        (["--kind", "astar", "--set", "k_rep=5"], "not a parameter of this sweep; valid names: w"),
        (["--kind", "hybrid", "--set", "k_zzz=5"], "unknown name 'k_zzz'"),
        (["--kind", "apf", "--set", "w=0.7"], "not a parameter of this sweep"),
    ],
)
def test_sweep_bad_params_are_one_line(capsys, tmp_path, extra, message):
    from jaxplan.sweep import _command as command

    with pytest.raises(SystemExit) as e:
        command.main(["--maps", "2", "--size", "8", "--out", str(tmp_path / "o"), *extra])
    err = capsys.readouterr().err.strip()
    assert e.value.code == 2 and message in err and len(err.splitlines()) == 1, err
    assert not (tmp_path / "o").exists()


@pytest.mark.slow
def test_tuned_on_rooms_reaches_the_goal_where_table3_stalls(tmp_path, room, capsys):
    """``jaxplan tune --out DIR --generator rooms --size 32`` (the default settings), then
    ``jaxplan plan room.png --planner hybrid --params DIR/params.json``."""
    from jaxplan import tune

    out = tmp_path / "tuned"
    assert (
        tune.main(
            [
                "--out",
                str(out),
                "--generator",
                "rooms",
                "--size",
                "32",
                "--grid-maps",
                "0",
                "--test-maps",
                "0",
                "--no-progress",
            ]
        )
        == 0
    )
    argv = ["plan", room, "--start", *START, "--goal", *GOAL, "--planner", "hybrid"]
    assert cli.main(argv) == 4
    capsys.readouterr()
    assert cli.main([*argv, "--params", str(out / "params.json")]) == 0
    assert "status=OK" in capsys.readouterr().out
