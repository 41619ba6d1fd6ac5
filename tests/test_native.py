"""The native A* kernel (``jaxplan/native``, :mod:`jaxplan.search`) against the JAX search.

The heapq-reference agreement tests of ``test_astar.py`` and the MovingAI checks of
``test_movingai.py`` run on both backends (parametrized); here: the two backends agree field
by field, bit for bit (status, cost bits, path, expanded, generated, steps, closed / opened)
on random maps x weights x heuristics x diagonal rules; ``vmap`` in every arrangement (nested,
shared map, under ``jit``); bad input gives the JAX path's errors and status codes and never
crashes the process (the kernel checks shapes itself too); ``plan_batch``, the hybrid planner
and the sweeps select the backend; ``backend="auto"`` falls back to JAX with one warning when
the library is missing (tests/test_packaging.py: the build itself); the kernel's scalar
neighbourhood test (non-x86 CPUs) searches like its SSE form.
"""

from __future__ import annotations

import functools
import importlib
import pathlib
import runpy
import shutil
import subprocess
import sys
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from backends import batched_astar, needs_native
from draws import random_problems
from reference import astar_ref

import jaxplan
from jaxplan import Status
from jaxplan import backend as backends
from jaxplan.search import _native as search_native

native_lib = importlib.import_module("jaxplan.native")

WS = np.array([0.0, 0.25, 0.5, 0.75, 1.0], np.float32)
FIELDS = ("found", "status", "cost", "path", "path_len", "expanded", "generated", "steps", "closed", "opened")


@functools.cache
def problems(shape, n, seed):
    occ, s, g = random_problems(seed, n, shape, np.linspace(0.0, 0.45, n))
    g = g.copy()
    g[0] = s[0]  # one start == goal
    return occ, s, g


def vmapped(backend, heuristic="euclidean", diagonal="no_corner_cutting", max_path=None, max_expansions=None):
    return batched_astar(heuristic, diagonal, max_path, max_expansions, backend)


def assert_fields_equal(a, b, what=""):
    for name in FIELDS:
        x, y = np.asarray(getattr(a, name)), np.asarray(getattr(b, name))
        if x.dtype == np.float32:  # the bits, inf included
            x, y = x.view(np.int32), y.view(np.int32)
        np.testing.assert_array_equal(x, y, err_msg=f"{name} {what}")


# one JAX compile per pair: test_astar.py runs every heuristic and rule on both backends against
# the reference, test_native_matches_reference_every_rule all 12 pairs on the kernel
PAIRS = [("manhattan", "no_squeeze"), ("octile", "allow")]


@needs_native
@pytest.mark.parametrize("heuristic, diagonal", PAIRS)
@pytest.mark.slow
def test_backends_agree_field_by_field(heuristic, diagonal):
    occ, s, g = problems((24, 40), 40, seed=3)
    k = len(WS)
    rep = lambda a: np.repeat(a, k, axis=0)  # noqa: E731
    ws = np.tile(WS, len(occ))
    args = (rep(occ), rep(s), rep(g), ws)
    a = vmapped("jax", heuristic, diagonal)(*args)
    b = vmapped("native", heuristic, diagonal)(*args)
    assert_fields_equal(a, b, f"{heuristic} {diagonal}")
    status = np.asarray(b.status)
    assert (status == Status.OK).sum() > 0
    assert diagonal == "allow" or (status == Status.NO_PATH).sum() > 0  # "allow" connects these maps


@needs_native
@pytest.mark.parametrize("heuristic", ["euclidean", "manhattan", "chebyshev", "octile"])
@pytest.mark.parametrize("diagonal", ["no_corner_cutting", "no_squeeze", "allow"])
@pytest.mark.slow_ids("no_corner_cutting-euclidean")
def test_native_matches_reference_every_rule(heuristic, diagonal):
    """Every (heuristic, diagonal) pair against the heapq reference (no JAX compile needed)."""
    occ, s, g = problems((13, 17), 12, seed=5)
    ws = np.tile(WS, len(occ))
    rep = lambda a: np.repeat(a, len(WS), axis=0)  # noqa: E731
    out = vmapped("native", heuristic, diagonal, max_path=13 * 17)(rep(occ), rep(s), rep(g), ws)
    for i in range(len(ws)):
        m = i // len(WS)
        ref = astar_ref(occ[m], s[m], g[m], ws[i], heuristic, diagonal)
        what = f"lane {i} {heuristic} {diagonal}"
        assert bool(out.found[i]) == ref.found, what
        assert int(out.expanded[i]) == ref.expanded and int(out.generated[i]) == ref.generated, what
        if ref.found:
            assert np.float32(out.cost[i]) == np.float32(ref.length), what
            n = int(out.path_len[i])
            assert out.path[i, :n].tolist() == [list(c) for c in ref.path], what
            assert int(out.closed[i].sum()) == ref.expanded, what
        assert int(out.opened[i].sum()) == ref.generated, what


@needs_native
@pytest.mark.slow
def test_caps_overflow_and_invalid_lanes_agree():
    occ, s, g = problems((16, 16), 24, seed=7)
    ws = np.linspace(-0.5, 1.5, 24).astype(np.float32)  # some w outside [0, 1]
    ws[3] = np.nan
    s = s.copy()
    s[5] = (-1, 3)  # off the map
    s[6] = (16, 0)
    g = g.copy()
    g[7] = (2, 10**6)
    occ = occ.copy()
    occ[8, s[8][0], s[8][1]] = True  # start on an obstacle
    kw = dict(max_expansions=40, max_path=9)  # some lanes run out of steps, some overflow the path
    a = vmapped("jax", "octile", **kw)(occ, s, g, ws)
    b = vmapped("native", "octile", **kw)(occ, s, g, ws)
    assert_fields_equal(a, b, str(kw))
    st = np.asarray(b.status).tolist()
    assert [st[i] for i in (3, 5, 6, 7, 8)] == [Status.INVALID_INPUT] * 5
    assert {Status.OK, Status.OUT_OF_STEPS, Status.PATH_OVERFLOW} <= set(st), st


@needs_native
def test_masks_of_short_and_long_searches():
    """The kernel writes a lane's masks two ways (it marks the cells of a search that opened
    under an eighth of the map, and reads a larger one off the whole map, 16 cells at a time
    plus a tail): both agree with the JAX search."""
    occ, s, g = problems((13, 37), 6, seed=11)
    occ, s, g = occ.copy(), s.copy(), g.copy()
    occ[0, :3, :5] = False  # lane 0: two cells apart on an open patch
    s[0], g[0] = (1, 1), (1, 3)
    occ[1] = False  # lane 1: corner to corner on an empty map
    s[1], g[1] = (0, 0), (12, 36)
    a = vmapped("jax", "octile")(occ, s, g, np.full(6, 0.5, np.float32))
    b = vmapped("native", "octile")(occ, s, g, np.full(6, 0.5, np.float32))
    assert_fields_equal(a, b)
    opened = np.asarray(b.opened).sum(axis=(1, 2))
    assert 8 * opened[0] < 13 * 37 <= 8 * opened[1], opened


def mixed_lanes(shape, n, offset):
    """``n`` lanes cycling through easy, hard, unreachable, start == goal, invalid, random and
    corridor ones (from kind ``offset`` on): per-lane maps, starts, goals and weights."""
    h, w = shape
    occ, s, g = problems(shape, 8, seed=13)
    occ, s, g = occ.copy(), s.copy(), g.copy()
    occ[:, :, w // 2] = True  # a wall with one gap at the bottom: the hard lanes go round it
    occ[:, h - 1, w // 2] = False
    kinds = []
    for k in range(8):
        o, a, b = occ[k].copy(), s[k].copy(), g[k].copy()
        kind = k % 7
        if kind == 0:  # easy: the goal two cells from the start, on an open patch
            a, b = np.array([2, 2]), np.array([3, 4])
            o[1:5, 1:6] = False
        elif kind == 1:  # hard: corner to corner, round the wall
            a, b = np.array([0, 0]), np.array([0, w - 1])
            o[0, 0] = o[0, w - 1] = False
        elif kind == 2:  # unreachable: the goal walled in
            b = np.array([h // 2, w // 4])
            o[b[0] - 1 : b[0] + 2, b[1] - 1 : b[1] + 2] = True
            o[b[0], b[1]] = False
            a = np.array([0, w - 1])
            o[0, w - 1] = False
        elif kind == 3:  # start == goal
            b = a
        elif kind == 4:  # invalid: the start on an obstacle
            o[a[0], a[1]] = True
        elif kind == 6:  # a corridor: few expansions, a path of 20 cells (over a cap of 12)
            a, b = np.array([2, 1]), np.array([2, 20])
            o[1:4, 0:22] = True
            o[2, 1:21] = False
        kinds.append((o, a, b))
    pick = [kinds[(offset + i) % len(kinds)] for i in range(n)]
    ws = np.array([WS[(offset + i) % len(WS)] for i in range(n)], np.float32)
    return (
        np.stack([p[0] for p in pick]),
        np.stack([p[1] for p in pick]).astype(np.int32),
        np.stack([p[2] for p in pick]).astype(np.int32),
        ws,
    )


@functools.cache
def shared_map_astar(backend, caps):
    """``jit(vmap(astar))`` over (start, goal, w) on one map (in_axes None: the kernel gets
    the map once for every lane), NumPy results."""
    one = functools.partial(jaxplan.astar, heuristic="octile", backend=backend, **dict(caps))
    run = jax.jit(jax.vmap(lambda o, a, b, w: one(o, a, b, w=w), (None, 0, 0, 0)))
    return lambda *args: jax.tree.map(np.asarray, run(*args))


@needs_native
@pytest.mark.parametrize("caps", [(), (("max_expansions", 150), ("max_path", 12))])
@pytest.mark.slow
def test_lanes_of_a_batch_do_not_interfere(caps):
    """Batches of 1, 3 and 7 lanes (easy, hard, unreachable, start == goal, invalid, capped,
    overflowing, mixed; per-lane maps and one shared map): every lane equals itself searched
    alone (a batch of one) and the JAX search, field by field. The kernel reuses each thread's
    scratch across lanes (stamps instead of clearing, the free map of a shared map built once),
    so a lane that leaked into the next one would show here."""
    shape = (48, 56)  # 7 lanes are enough work for two threads
    native, jax_search = (vmapped(b, "octile", **dict(caps)) for b in ("native", "jax"))
    native_shared, jax_shared = (shared_map_astar(b, caps) for b in ("native", "jax"))
    batches = [mixed_lanes(shape, n, offset) for n, offset in ((1, 1), (3, 0), (7, 2), (7, 5))]
    one_map = batches[-1][0][1]  # a map with the hard lanes' wall
    per_lane, shared = [], []
    for occ, s, g, ws in batches:
        n = len(s)
        a, b = native(occ, s, g, ws), native_shared(one_map, s, g, ws)
        for i in range(n):
            sl = slice(i, i + 1)
            for batch, alone, what in (
                (a, native(occ[sl], s[sl], g[sl], ws[sl]), "per-lane maps"),
                (b, native_shared(one_map, s[sl], g[sl], ws[sl]), "shared map"),
            ):
                lane = jax.tree.map(lambda x, sl=sl: x[sl], batch)
                assert_fields_equal(lane, alone, f"lane {i} of {n}, {what}, {caps}")
        per_lane.append(a)
        shared.append(b)
    # every lane of every batch against the JAX search (one batch: one compile)
    cat = lambda parts: jax.tree.map(lambda *x: np.concatenate(x), *parts)  # noqa: E731
    occ, s, g, ws = (np.concatenate(x) for x in zip(*batches))
    assert_fields_equal(cat(per_lane), jax_search(occ, s, g, ws), f"per-lane maps, jax {caps}")
    assert_fields_equal(cat(shared), jax_shared(one_map, s, g, ws), f"shared map, jax {caps}")
    statuses = set(np.asarray(cat(per_lane).status).tolist()) | set(np.asarray(cat(shared).status).tolist())
    want = {Status.OK, Status.NO_PATH, Status.INVALID_INPUT}
    want |= {Status.OUT_OF_STEPS, Status.PATH_OVERFLOW} if caps else set()
    assert want <= statuses, statuses


@needs_native
def test_vmap_arrangements():
    """Nested vmap (maps x weights), a shared map (in_axes None), jit of a single call."""
    occ, s, g = problems((12, 20), 6, seed=11)
    one = functools.partial(jaxplan.astar, heuristic="octile", backend="native")
    ref = np.array([[float(one(occ[i], s[i], g[i], w=w).cost) for w in WS] for i in range(len(occ))])
    nested = jax.jit(
        jax.vmap(jax.vmap(lambda o, a, b, w: one(o, a, b, w=w), (None, None, None, 0)), (0, 0, 0, None))
    )(occ, s, g, WS)
    assert nested.cost.shape == (6, 5) and nested.closed.shape == (6, 5, 12, 20)
    np.testing.assert_array_equal(np.asarray(nested.cost), ref)
    # the other nesting order, and one map shared by every lane
    swapped = jax.vmap(
        jax.vmap(lambda o, a, b, w: one(o, a, b, w=w), (0, 0, 0, None)), (None, None, None, 0)
    )(occ, s, g, WS)
    np.testing.assert_array_equal(np.asarray(swapped.cost), ref.T)
    shared = jax.vmap(lambda a, b: one(occ[0], a, b, w=0.5), (0, 0))(s, g)
    direct = [one(occ[0], s[i], g[i]) for i in range(len(s))]
    assert [int(x) for x in shared.status] == [int(d.status) for d in direct]
    assert [int(x) for x in shared.expanded] == [int(d.expanded) for d in direct]
    single = jax.jit(lambda o, a, b: search_native.native_search_core(o, a, b, 0.5, heuristic="octile"))(
        occ[1], s[1], g[1]
    )
    assert int(single.expanded) == int(one(occ[1], s[1], g[1]).expanded)


@needs_native
def test_bad_input_raises_like_the_jax_path_and_never_crashes():
    occ = np.zeros((6, 6), bool)
    for backend in ("jax", "native"):
        for kwargs, match in [
            (dict(occ=np.zeros((3, 3, 3), bool)), "occ"),
            (dict(occ=np.full((4, 4), 0.5)), "occ"),
            (dict(start=(6, 0)), "start"),
            (dict(goal=(0, -1)), "goal"),
            (dict(w=2.0), "w"),
            (dict(backend="cuda"), "backend"),
        ]:
            args = dict(occ=occ, start=(0, 0), goal=(5, 5), backend=backend) | kwargs
            with pytest.raises(ValueError, match=match):
                jaxplan.astar(args.pop("occ"), args.pop("start"), args.pop("goal"), **args)
    # wrong shapes reaching the traced entry point: a ValueError before the kernel is called
    for o, a, b, w in [
        (jnp.zeros((2, 6, 6), bool), jnp.zeros(2, jnp.int32), jnp.zeros(2, jnp.int32), 0.5),
        (jnp.zeros((6, 6), bool), jnp.zeros(3, jnp.int32), jnp.zeros(2, jnp.int32), 0.5),
        (jnp.zeros((6, 6), bool), jnp.zeros(2, jnp.int32), jnp.zeros(2, jnp.int32), jnp.zeros(3)),
        (jnp.zeros((6, 0), bool), jnp.zeros(2, jnp.int32), jnp.zeros(2, jnp.int32), 0.5),
    ]:
        with pytest.raises(ValueError):
            jax.jit(search_native.native_search_core)(o, a, b, w)
    # shapes that bypass the wrapper: the kernel refuses them with an error, the process lives
    call = search_native._call((2,), (6, 6), 10, True)
    attrs = dict(
        heuristic="octile", diagonal="allow", cost_rule="none", max_steps=np.int64(-1), max_path=np.int64(10)
    )
    none = (jnp.zeros((1, 0, 0)), jnp.zeros(1))  # a binary map's (unread) cost inputs
    cells = (jnp.ones((2, 6, 6)), jnp.ones(2))
    z2 = jnp.zeros((2, 2), jnp.int32)
    bad = [
        ((jnp.zeros((3, 6, 6), bool), z2, z2, jnp.zeros(2), *none), attrs),
        ((jnp.zeros((2, 6, 5), bool), z2, z2, jnp.zeros(2), *none), attrs),
        ((jnp.zeros((2, 6, 6), bool), jnp.zeros((2, 3), jnp.int32), z2, jnp.zeros(2), *none), attrs),
        # cost maps: costs of another shape, heuristic factors of another batch
        (
            (jnp.zeros((2, 6, 6), bool), z2, z2, jnp.zeros(2), jnp.ones((2, 6, 5)), jnp.ones(2)),
            {**attrs, "cost_rule": "mean"},
        ),
        (
            (jnp.zeros((2, 6, 6), bool), z2, z2, jnp.zeros(2), jnp.ones((2, 6, 6)), jnp.ones(3)),
            {**attrs, "cost_rule": "mean"},
        ),
        ((jnp.zeros((2, 6, 6), bool), z2, z2, jnp.zeros(2), *cells), {**attrs, "cost_rule": "max"}),
    ]
    for args, kw in bad:
        with pytest.raises(Exception, match="jaxplan native astar"):
            jax.block_until_ready(call(*args, **kw))
    good = (jnp.zeros((2, 6, 6), bool), z2, z2, jnp.zeros(2), *none)
    with pytest.raises(Exception, match="unknown heuristic"):
        jax.block_until_ready(call(*good, **{**attrs, "heuristic": "l3"}))
    assert int(call(*good[:4], *cells, **{**attrs, "cost_rule": "entered"})[1][0]) == Status.OK
    assert int(call(*good, **attrs)[1][0]) == Status.OK  # and the kernel still works
    # far out-of-map cells inside vmap: INVALID_INPUT (the kernel bounds-checks every lane)
    huge = np.array([[2**31 - 1, 0], [-(2**31), 5], [0, 0]], np.int32)
    out = vmapped("native")(np.zeros((3, 6, 6), bool), huge, huge[::-1], np.full(3, 0.5, np.float32))
    assert [int(x) for x in out.status] == [Status.INVALID_INPUT] * 3


@needs_native
def test_plan_batch_backends():
    from jaxplan.search import plan_batch

    occ, s, g = problems((20, 20), 64, seed=13)
    b = plan_batch(occ, s, g, heuristic="octile", backend="native")
    c = plan_batch(occ, s, g, heuristic="octile", chunk=10)  # auto: several padded calls
    assert (b.backend, c.backend, b.n_chunks, c.n_chunks) == ("native", "native", 1, 7)
    one = vmapped("native", "octile", max_path=160)(occ, s, g, np.full(64, 0.5, np.float32))
    for name in ("found", "status", "cost", "path", "path_len", "expanded", "generated", "steps"):
        np.testing.assert_array_equal(getattr(b, name), np.asarray(getattr(one, name)), err_msg=name)
        np.testing.assert_array_equal(getattr(b, name), getattr(c, name), err_msg=name)
    assert (b.status == Status.NO_PATH).any() and b.useful_fraction == 1.0
    # a shared map, invalid queries, w per query
    goals = np.array([g[0], g[1], (20, 0), g[3], g[4]])
    shared = plan_batch(occ[0], s[:5], goals, w=[0.5, 1.0, 0.5, 2.0, 0.0], heuristic="octile")
    assert shared.backend == "native" and shared.n_screened == 2
    assert [int(x) for x in shared.status[[2, 3]]] == [Status.INVALID_INPUT] * 2
    assert int(shared.expanded[0]) == int(jaxplan.astar(occ[0], s[0], g[0], heuristic="octile").expanded)
    with pytest.raises(ValueError, match="exact"):
        plan_batch(occ, s, g, mode="bf", backend="native")
    assert backends.pick("auto", "A*", search_native.supports("band")) == "jax"
    assert backends.pick("auto", "A*", search_native.supports("exact")) == "native"


@needs_native
def test_hybrid_and_sweep_select_the_backend():
    """HybridConfig.backend picks the search (tests/test_hybrid.py runs the planner on "auto")."""
    from jaxplan.hybrid import HybridConfig, HybridParams, prepare
    from jaxplan.sweep import _kinds as kinds

    occ, s, g = problems((14, 14), 4, seed=17)
    for backend, calls in (("native", True), ("jax", False)):
        cfg = HybridConfig(backend=backend)
        jaxpr = str(
            jax.make_jaxpr(lambda o, a, b, c=cfg: prepare(o, a, b, HybridParams(), config=c))(
                occ[0], s[0], g[0]
            )
        )
        assert (native_lib.target("astar") in jaxpr) == calls, backend
    assert "backend" in kinds.KINDS["astar"].static and "backend" in kinds.KINDS["hybrid"].static
    with pytest.raises(ValueError, match="backend"):
        kinds.KINDS["astar"].check({"w": [0.5]}, {"backend": "gpu"})
    fn = kinds.KINDS["astar"].build({"backend": "native", "preprocess": False}, {"w": [0.5]})
    out = jax.jit(fn)(occ[0], s[0], g[0], {"w": jnp.float32(0.5)}, {})
    assert int(out["expanded"][0]) == astar_ref(occ[0], s[0], g[0], 0.5, "euclidean").expanded


def test_resolve_backend_and_fallback(monkeypatch, tmp_path):
    """A missing library: "auto" warns once and runs the JAX search; "native" raises."""
    assert backends.resolve("jax") == "jax"
    assert backends.resolve("auto", platform="gpu") == "jax"
    with pytest.raises(ValueError, match="CPU"):
        backends.resolve("native", platform="gpu")
    with pytest.raises(ValueError, match="backend"):
        backends.resolve("fast")
    monkeypatch.setenv(native_lib.LIB_ENV, str(tmp_path / "missing.so"))
    monkeypatch.setattr(backends, "_said", set())
    ok, why = native_lib.availability()
    assert not ok and "missing.so" in why
    with pytest.warns(RuntimeWarning, match="backend='auto' uses the JAX search") as rec:
        assert backends.resolve("auto") == "jax"
    assert len(rec) == 1 and "\n" not in str(rec[0].message)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # said once per process
        occ = np.zeros((5, 5), bool)
        res = jaxplan.astar(occ, (0, 0), (4, 4), heuristic="octile", max_path=9)
        assert int(res.status) == Status.OK and int(res.path_len) == 5
    with pytest.raises(native_lib.NativeUnavailableError, match="missing.so"):
        jaxplan.astar(occ, (0, 0), (4, 4), backend="native")
    with pytest.raises(native_lib.NativeUnavailableError):
        search_native.native_search_core(occ, jnp.zeros(2, jnp.int32), jnp.zeros(2, jnp.int32), 0.5)


def test_import_has_no_side_effects():
    """Importing loads no library and registers nothing (that happens on first use)."""
    code = (
        "import jaxplan, jaxplan.native as n, jaxplan.search._native, jaxplan.search._astar;"
        "print(n._load.cache_info().currsize, len(n._REGISTERED))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout.split()
    assert out == ["0", "0"]


@pytest.mark.skipif(shutil.which("g++") is None, reason="no C++ compiler")
@pytest.mark.slow
def test_the_scalar_and_sse_neighbourhood_tests_search_alike(tmp_path):
    """The kernel compares an expansion's neighbourhood with SSE on x86-64 and in a scalar loop
    on other CPUs (or with ``-DJAXPLAN_ASTAR_SCALAR``). Both forms built into the one-thread
    timing program (``sweeps/astar_kernel_timing.cc``) print the same checksum of every lane's
    cost bits, counts and path on the same queries, on binary maps and on cost maps of both
    rules."""
    root = pathlib.Path(__file__).resolve().parent.parent
    gen = tmp_path / "generated"
    gen.mkdir()
    layout_py = root / "jaxplan" / "native" / "layout.py"
    subprocess.run([sys.executable, str(layout_py), str(gen / "jaxplan_layout.h")], check=True)
    bench = runpy.run_path(str(root / "sweeps" / "astar_expansion_bench.py"))
    sets = []
    for size, n in ((20, 64), (37, 16)):
        path = tmp_path / f"corner{size}.bin"
        bench["dump"](str(path), *bench["corner_set"](size, n))
        sets.append(path)
    inc = ["-I" + jax.ffi.include_dir(), f"-I{gen}", f"-I{root / 'jaxplan' / 'native'}"]
    sums = {}
    for form, flags in (("sse", []), ("scalar", ["-DJAXPLAN_ASTAR_SCALAR"])):
        exe = tmp_path / f"timing_{form}"
        cmd = ["g++", "-std=c++17", "-O2", "-ffp-contract=off", "-w", *inc, *flags]
        cmd += ['-DASTAR_SRC="../jaxplan/native/astar.cc"', str(root / "sweeps" / "astar_kernel_timing.cc")]
        subprocess.run([*cmd, "-o", str(exe)], check=True)
        outs = [
            subprocess.run([str(exe), str(p), "1", rule], check=True, capture_output=True, text=True).stdout
            for p in sets
            for rule in ("none", "mean", "entered")
        ]
        sums[form] = [o.split("checksum ")[1].strip() for o in outs]
    assert sums["sse"] == sums["scalar"], sums
    assert len(set(sums["sse"])) == len(sums["sse"])  # the rules search differently


def test_a_search_after_one_on_another_shape_with_as_many_cells():
    # 6 x 1 and 1 x 6 maps pad to the same number of cells; the per-thread scratch is laid out
    # for one shape, and reusing it for the other (its padding ring free) gave wrong counts, or
    # a write past the scratch with several lanes. Checked against the heapq reference.
    tall = np.array([[1], [0], [1], [0], [1], [0]], bool)
    flat = np.zeros((1, 6), bool)

    def agrees(out, occ, s, g, w, heuristic, lane=None):
        pick = (lambda a: np.asarray(a)) if lane is None else (lambda a: np.asarray(a)[lane])
        ref = astar_ref(occ, s, g, w, heuristic)
        assert bool(pick(out.status) == Status.OK) == ref.found
        assert int(pick(out.expanded)) == ref.expanded and int(pick(out.generated)) == ref.generated
        if ref.found:
            assert pick(out.path)[: int(pick(out.path_len))].tolist() == [list(c) for c in ref.path]

    out = jaxplan.astar(tall, (3, 0), (3, 0), w=0.75, heuristic="octile", max_path=12, backend="native")
    agrees(out, tall, (3, 0), (3, 0), 0.75, "octile")
    out = jaxplan.astar(flat, (0, 0), (0, 3), w=0.5, heuristic="octile", max_path=12, backend="native")
    agrees(out, flat, (0, 0), (0, 3), 0.5, "octile")
    # eight lanes of each shape, one batch after the other
    w = np.full(8, 0.5, np.float32)
    for occ, s, g in ((tall, (1, 0), (5, 0)), (flat, (0, 0), (0, 5)), (tall, (1, 0), (3, 0))):
        ss, gg = np.tile(np.int32(s), (8, 1)), np.tile(np.int32(g), (8, 1))
        nat = batched_astar(max_path=12, backend="native")(np.broadcast_to(occ, (8, *occ.shape)), ss, gg, w)
        for lane in range(8):
            agrees(nat, occ, s, g, 0.5, "euclidean", lane)
