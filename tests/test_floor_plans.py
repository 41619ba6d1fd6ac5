"""Every planner through ``jaxplan plan`` on ROS floor plans with walls, doors and clutter.

Each test writes a floor plan of ``sweeps/big_maps.py`` (rooms behind walls with doors, or
three walls with one door each, 0-10 % random clutter, 5 cm cells) as a ROS map, runs the
command in a child process (measured as the sweep measures it: its exit status or signal
and its own peak RSS) and asserts a planner outcome: the status line, an exit status of the
planner status set, no signal, at most 2 GiB. Where the kernels are built, the command ran
them (``backend="auto"``), and the tests replan the query in this process through the Python
API with ``backend="jax"`` on the same map: the same status, cost, metrics and path.
"""

import functools
import json
import math
import os
import pathlib
import runpy

import jax
import numpy as np
import pytest
from backends import NATIVE_OK

import jaxplan
from jaxplan import apf, hybrid, metrics
from jaxplan.cli import PLAN_EXIT_CODES, write_path
from jaxplan.maps import _files as files
from jaxplan.planner import step_cap
from jaxplan.search import default_max_path

ROOT = pathlib.Path(__file__).parent.parent
BIG_MAPS = runpy.run_path(str(ROOT / "sweeps" / "big_maps.py"))
#: the exit status of each planner outcome (jaxplan.cli.PLAN_EXIT_CODES less 2, usage, and 5,
#: memory); OUT_OF_STEPS is 3 for the search and 4 for a rollout
EXIT_OF = {"OK": 0, "NO_PATH": 1, "PATH_OVERFLOW": 3, "COLLISION": 4, "STALLED": 4}
PLANNER_EXITS = {0, 1, 3, 4}
LIMIT_MIB = 2048


def exit_of(status, planner):
    if status == "OUT_OF_STEPS":
        return 3 if planner == "astar" else 4
    return EXIT_OF[status]


def test_exit_codes_are_the_commands():
    for name, code in EXIT_OF.items():
        assert name in PLAN_EXIT_CODES[code]
    assert "OUT_OF_STEPS" in PLAN_EXIT_CODES[3] and "OUT_OF_STEPS" in PLAN_EXIT_CODES[4]
    assert set(EXIT_OF.values()) == PLANNER_EXITS and not PLANNER_EXITS & {2, 5}


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    """The command's cache folder, shared by this module's runs (under a test session's
    JAX_COMPILATION_CACHE_DIR the command keeps its compiled stages there instead)."""
    return str(tmp_path_factory.mktemp("jaxplan-cache"))


def plan(tmp_path, cache, n, layout, pct, planner):
    """Write the floor plan, run ``jaxplan plan`` on its query; the run's record, the saved
    path document and the map as the command read it."""
    path = str(tmp_path / f"{layout}{n}.yaml")
    BIG_MAPS["write_floor_plan"](n, path, layout, pct / 100)
    saved = tmp_path / "path.json"
    cmd = BIG_MAPS["plan_command"](path, n, layout, planner, "--save-path", str(saved))
    r = BIG_MAPS["measured"](cmd, dict(os.environ, JAXPLAN_CACHE_DIR=cache))
    where = f"{planner} on {layout} {n} x {n}, {pct} % clutter: {r}"
    assert r["signal"] is None, where
    assert r["rc"] in PLANNER_EXITS, where
    assert r["line"].startswith(f"status={r['status']} planner={planner} cost="), where
    assert exit_of(r["status"], planner) == r["rc"], where
    assert r["peak_rss_mib"] <= LIMIT_MIB, where
    return r, json.loads(saved.read_text()), files.read_ros(path).occ


@functools.cache
def _stage(kind, config):
    """One jitted stage per configuration (the twin of jaxplan.planner's, on explicit configs)."""
    if kind == "astar":
        return jax.jit(lambda o, s, g: jaxplan.astar(o, s, g, w=0.5, max_path=config, backend="jax"))
    if kind == "apf":

        def run(o, s, g, p, me, ms):
            ro = apf.rollout(o, s, g, p, me, ms, config=config)
            return ro, metrics.run_metrics(o, ro, backend="jax")

        return jax.jit(run)
    if kind == "prepare":
        return jax.jit(lambda o, s, g, p: hybrid.prepare(o, s, g, p, config=config))
    if kind == "follow":

        def follow(o, s, g, pl, p, me, ms):
            res = hybrid.combine(pl, hybrid.follow(o, s, g, pl, p, me, ms, config=config))
            return res, metrics.run_metrics(o, res, backend="jax")

        return jax.jit(follow)
    raise AssertionError(kind)


def jax_twin(occ, start, goal, planner):
    """The command's query (default options) planned with ``backend="jax"``: the status name,
    the cost, the points (path or trajectory) and the metrics in the command's order."""
    occ = np.asarray(occ, bool)
    s, g = np.asarray(start, np.int32), np.asarray(goal, np.int32)
    cap = default_max_path(occ.shape)
    if planner == "astar":
        res = _stage("astar", cap)(occ, s, g)
        if int(res.status) == jaxplan.Status.PATH_OVERFLOW:
            res = _stage("astar", occ.size)(occ, s, g)
        ok = int(res.status) == jaxplan.Status.OK
        length = float(res.cost) if ok else math.inf
        m = {"path_len": int(res.path_len), "expanded": int(res.expanded), "generated": int(res.generated)}
        pts = np.asarray(res.path)[: int(res.path_len)] if ok else np.zeros((0, 2), np.int32)
        return jaxplan.status_name(int(res.status)), length, pts, {**m, "length": length}
    params = hybrid.default_params()._replace(w=np.float32(0.5))
    me, ms = apf.no_moving(None, None)
    step = float(params.apf.step_apf)
    if planner == "apf":
        sf, gf = s.astype(np.float32), g.astype(np.float32)
        cfg = apf.APFConfig(
            max_steps=step_cap(float(np.hypot(*(gf - sf))), step), record="full", backend="jax"
        )
        ro, m = _stage("apf", cfg)(occ, sf, gf, params.apf, me, ms)
        m = {k: v for k, v in m.items() if k != "status"}
        return (
            jaxplan.status_name(int(ro.status)),
            float(m["length"]),
            np.asarray(ro.traj)[: int(ro.n_points)],
            m,
        )
    cfg = hybrid.HybridConfig(apf=apf.APFConfig(max_steps=2048, record="full"), max_path=cap, backend="jax")
    pl = _stage("prepare", cfg)(occ, s, g, params)
    if int(pl.search_status) == jaxplan.Status.PATH_OVERFLOW:
        cfg = cfg._replace(max_path=occ.size)
        pl = _stage("prepare", cfg)(occ, s, g, params)
    cfg = cfg._replace(apf=cfg.apf._replace(max_steps=step_cap(float(pl.traj_length), step)))
    res, m = _stage("follow", cfg)(occ, s, g, pl, params.apf, me, ms)
    m = {k: v for k, v in m.items() if k != "status"}
    pts = np.asarray(res.rollout.traj)[: int(res.rollout.n_points)]
    return jaxplan.status_name(int(res.status)), float(res.search_cost), pts, m


def fields_of(line):
    """The ``name=value`` fields of the command's status line, without its time."""
    fields = dict(kv.split("=", 1) for kv in line.split())
    fields.pop("time")
    return fields


def twin_fields(planner, name, cost, m):
    """The fields the command prints for the twin's values (its formats)."""
    fields = {"status": name, "planner": planner, "cost": f"{cost:.6f}"}
    for k, v in m.items():
        a = np.asarray(v)
        v = a.item() if a.dtype.kind in "iub" else float(a)
        fields[k] = f"{v:.4f}" if isinstance(v, float) else f"{v}"
    return fields


def check_against_jax(tmp_path, r, doc, occ, n, layout, planner):
    start, goal = BIG_MAPS["query"](n, layout)
    name, cost, pts, m = jax_twin(occ, start, goal, planner)
    assert fields_of(r["line"]) == twin_fields(planner, name, cost, m)
    ok = name == "OK"
    twin = tmp_path / "twin.json"  # written as the command writes its path
    write_path(
        str(twin),
        pts if ok else np.zeros((0, 2), np.int32),
        status=name,
        cost=cost if ok else math.inf,
        start=[float(v) for v in start],
        goal=[float(v) for v in goal],
    )
    assert doc == json.loads(twin.read_text())


def case(n, layout, pct, planner, compare):
    fast = (n, layout, pct, planner, compare) == (512, "walls", 10, "hybrid", False)
    return pytest.param(
        n,
        layout,
        pct,
        planner,
        compare,
        id=f"{n}-{layout}-{pct}-{planner}-{'jax' if compare else 'cli'}",
        marks=() if fast else pytest.mark.slow,
    )


PLANNERS = ("astar", "apf", "hybrid")
CASES = [
    # every planner through the command on the 512 map with three walls and 10 % clutter (the
    # fusion's pre-fix path stage died there by SIGSEGV in 4 runs of 4; the fusion's case is in
    # make test, every other case is slow) ...
    *(case(512, "walls", 10, p, False) for p in PLANNERS),
    # ... and compared with the JAX code: on 128 maps, on every 512 map with the fusion and the
    # 10 % ones with astar and apf, on 1024; on the 2048 map of the reported crash (three walls
    # with doors, 3 % clutter, the query (1024, 128) -> (1024, 1920)) apf only: the JAX search
    # takes about 5 minutes there (2.4 million expansions; astar and hybrid agreed with it once,
    # 2026-12-25 page)
    *(case(128, "walls", 10, p, True) for p in PLANNERS),
    *(case(512, lay, pct, "hybrid", True) for lay in ("rooms", "walls") for pct in (0, 3, 10)),
    *(case(512, lay, 10, p, True) for lay in ("rooms", "walls") for p in ("astar", "apf")),
    *(case(1024, "walls", 10, p, True) for p in PLANNERS),
    *(case(2048, "walls", 3, p, p == "apf") for p in PLANNERS),
]


@pytest.mark.parametrize("n,layout,pct,planner,compare", CASES)
def test_floor_plan(tmp_path, cache, n, layout, pct, planner, compare):
    r, doc, occ = plan(tmp_path, cache, n, layout, pct, planner)
    if compare and NATIVE_OK:  # the command ran the kernels: the JAX code gives the same result
        check_against_jax(tmp_path, r, doc, occ, n, layout, planner)
