"""jaxplan.grid: coordinates, moves, inflation, components and concave-pocket closing,
each against a brute-force NumPy / scipy / BFS reference."""

from __future__ import annotations

import functools
import logging
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.ndimage
from draws import random_problems
from reference import DIAGONAL_RULES, MOVES, bfs_labels, dijkstra_ref, legal_moves, move_graph

import jaxplan
from jaxplan import grid
from jaxplan.maps import paper_scenario

# ---------------------------------------------------------------------------------------
# coordinates
# ---------------------------------------------------------------------------------------


def test_paper_coordinates_round_trip():
    h = 20
    xs, ys = np.meshgrid(np.arange(1, 21), np.arange(1, 21))
    r, c = grid.paper_to_rc(xs, ys, h)
    assert r.min() == 0 and r.max() == 19 and c.min() == 0 and c.max() == 19
    x2, y2 = grid.rc_to_paper(r, c, h)
    assert np.array_equal(x2, xs) and np.array_equal(y2, ys)
    assert grid.paper_to_rc(1, 1, h) == (19, 0)  # origin: lower-left cell
    assert grid.paper_to_rc(1, 20, h) == (0, 0)  # top-left
    assert grid.paper_to_rc(6, 3, h) == (17, 5)
    # continuous points and JAX arrays
    r, c = grid.paper_to_rc(jnp.float32(2.5), jnp.float32(3.25), h)
    assert (float(r), float(c)) == (16.75, 1.5)
    assert grid.rc_to_paper(*grid.paper_to_rc(2.5, 3.25, h), h) == (2.5, 3.25)


def test_flat_round_trip():
    h, w = 7, 11
    rc = np.stack(np.meshgrid(np.arange(h), np.arange(w), indexing="ij"), -1).reshape(-1, 2)
    flat = np.asarray(grid.to_flat(rc, w))
    assert np.array_equal(flat, np.arange(h * w))  # row-major
    assert np.array_equal(np.asarray(grid.from_flat(flat, w)), rc)
    assert np.asarray(grid.from_flat(jnp.arange(h * w), w)).dtype == np.int32


# ---------------------------------------------------------------------------------------
# moves
# ---------------------------------------------------------------------------------------


def moves_from(mask, r, c):
    return {tuple(grid.OFFSETS[k]) for k in range(8) if mask[k, r, c]}


def test_move_mask_fig12_corner_case():
    # two diagonal obstacles at (0, 1) and (1, 0): the move (0,0) -> (1,1) squeezes between
    occ = np.array([[0, 1, 0], [1, 0, 0], [0, 0, 0]], bool)
    m = {d: np.asarray(grid.move_mask(occ, d)) for d in DIAGONAL_RULES}
    assert moves_from(m["allow"], 0, 0) == {(1, 1)}
    assert moves_from(m["no_squeeze"], 0, 0) == set()
    assert moves_from(m["no_corner_cutting"], 0, 0) == set()
    # one side blocked: no_squeeze allows it, no_corner_cutting forbids it
    occ1 = np.array([[0, 1, 0], [0, 0, 0], [0, 0, 0]], bool)
    m1 = {d: np.asarray(grid.move_mask(occ1, d)) for d in DIAGONAL_RULES}
    assert (1, 1) in moves_from(m1["no_squeeze"], 0, 0)
    assert (1, 1) in moves_from(m1["allow"], 0, 0)
    assert moves_from(m1["no_corner_cutting"], 0, 0) == {(1, 0)}
    # from the centre of an empty 3 x 3 map all 8 moves, from a corner 3; none from obstacles
    free = np.zeros((3, 3), bool)
    mf = np.asarray(grid.move_mask(free))
    assert len(moves_from(mf, 1, 1)) == 8 and moves_from(mf, 0, 0) == {(0, 1), (1, 0), (1, 1)}
    assert not np.asarray(grid.move_mask(occ))[:, 0, 1].any()


@pytest.mark.parametrize("diagonal", DIAGONAL_RULES)
@pytest.mark.slow_ids("no_corner_cutting", "no_squeeze")
def test_move_mask_and_neighbour_moves_match_reference(diagonal):
    rng = np.random.default_rng(1)
    nb = jax.jit(jax.vmap(lambda o, c: grid.neighbour_moves(o, c, diagonal), in_axes=(None, 0)))
    for trial in range(6):
        h, w = rng.integers(3, 14, size=2)
        occ = rng.random((h, w)) < rng.uniform(0.1, 0.5)
        mask = np.asarray(grid.move_mask(occ, diagonal))
        cells = np.stack(np.meshgrid(np.arange(h), np.arange(w), indexing="ij"), -1).reshape(-1, 2)
        nbr, ok = (np.asarray(a) for a in nb(occ, cells))
        graph = move_graph(occ, diagonal).tocoo()
        edges = set(zip(graph.row.tolist(), graph.col.tolist()))
        for i, (r, c) in enumerate(cells):
            ref = {(nr - r, nc - c) for nr, nc, _ in legal_moves(occ, r, c, diagonal)}
            assert moves_from(mask, r, c) == ref, (trial, r, c)
            assert {tuple(nbr[i, k] - (r, c)) for k in range(8) if ok[i, k]} == ref
            # the two encodings of the reference agree with each other too
            assert {((r + dr) * w + c + dc) for dr, dc in ref} == {b for a, b in edges if a == r * w + c}


# ---------------------------------------------------------------------------------------
# inflation
# ---------------------------------------------------------------------------------------


def inflate_brute(occ, radius):
    h, w = occ.shape
    out = occ.copy()
    obs = np.argwhere(occ)
    for r in range(h):
        for c in range(w):
            if len(obs) and (((obs - (r, c)) ** 2).sum(1) <= radius * radius + 1e-9).any():
                out[r, c] = True
    return out


@pytest.mark.parametrize("radius", [0.0, 0.5, 1.0, 1.5, 2.0, 2.3, 3.0])
def test_inflate_matches_brute_force(radius):
    rng = np.random.default_rng(int(radius * 10))
    for h, w in ((5, 19), (12, 7), (19, 19), (8, 16)):  # the same shapes for every radius (one program each)
        occ = rng.random((h, w)) < 0.1
        assert np.array_equal(np.asarray(grid.inflate(occ, radius)), inflate_brute(occ, radius))


def inflate_by_offsets(occ, radius):
    """The disc inflation as jaxplan wrote it first: one shifted copy of the map per offset of
    the disc (``O(radius**2)`` copies), the disc rule written out here on its own."""
    r = math.floor(radius)
    out = np.asarray(occ, bool).copy()
    h, w = out.shape
    for i in range(-min(r, h - 1), min(r, h - 1) + 1):  # offsets past the map reach no cell
        for j in range(-min(r, w - 1), min(r, w - 1) + 1):
            if (i, j) != (0, 0) and i * i + j * j <= radius * radius + 1e-9:
                src = occ[max(0, -i) : h - max(0, i), max(0, -j) : w - max(0, j)]
                out[max(0, i) : h - max(0, -i), max(0, j) : w - max(0, -j)] |= src
    return out


# radii at and around every rounding of the disc rule: integers, just below and above them
# (inside the 1e-9 tolerance or outside it), sums of two squares, float32 values, and radii
# larger than any of the maps (one of them infinite)
_RADII = [
    0.0,
    0.5,
    1.0,
    1.5,
    2.3,
    10.0,
    3 - 1e-12,
    3 - 1e-6,
    5 - 1e-11,
    5 + 1e-12,
    math.sqrt(2),
    math.sqrt(8),
]
_RADII += [math.sqrt(13) - 1e-12, np.float32(2.3), np.float32(math.sqrt(5)), 7, -1.0, 40.0, 1000.0, math.inf]
_SHAPES = [(1, 1), (1, 30), (30, 1), (7, 13), (23, 17), (37, 39)]


@pytest.mark.parametrize("radius", _RADII, ids=repr)
def test_inflate_equals_the_disc_of_offsets_on_random_maps(radius):
    """The distance-transform inflation and the offset-by-offset one give the same cells on
    random maps of many shapes and densities (free, single obstacles, cluttered)."""
    rng = np.random.default_rng(_RADII.index(radius))
    for shape in _SHAPES:  # the same shapes for every radius: one compiled program per shape
        for density in rng.choice([0.0, 0.002, 0.02, 0.1, 0.3, 0.6], size=3, replace=False):
            occ = rng.random(shape) < density
            got = np.asarray(grid.inflate(occ, radius))
            want = np.full(shape, occ.any()) if math.isinf(radius) else inflate_by_offsets(occ, radius)
            assert np.array_equal(got, want), (shape, density)


@pytest.mark.parametrize("radius", [r for r in _RADII if r < 50], ids=repr)
def test_disc_profile_holds_the_cells_of_disc_offsets(radius):
    half = grid.disc_profile(radius, 60, 59)
    cells = {(k, j) for k in range(-59, 60) for j in range(-59, 60) if abs(j) <= half[abs(k)]}
    assert cells == set(grid.disc_offsets(radius))
    assert half[-1] == -1
    assert np.array_equal(grid.disc_profile(radius, 60, 3), np.minimum(half, 3))  # capped


def test_inflate_compiles_once_per_shape_for_every_radius(caplog):
    """The disc is data of one compiled program (a table), not its shape: a new radius on a
    map of the same shape compiles nothing, and a radius of 12 costs the program of 2."""
    occ = np.zeros((11, 13), bool)
    occ[3, 4] = True
    want = {r: inflate_by_offsets(occ, r) for r in (2.5, 7.5, 12.5)}
    assert np.array_equal(np.asarray(grid.inflate(occ, 2.5)), want[2.5])
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="jax"), jax.log_compiles():
        later = {r: np.asarray(grid.inflate(occ, r)) for r in (7.5, 12.5)}
    assert [m for m in caplog.messages if "Compiling" in m] == []
    assert all(np.array_equal(later[r], want[r]) for r in later)


def test_inflate_of_a_huge_radius_and_under_vmap():
    occ = np.zeros((6, 50), bool)
    occ[5, 49] = True
    assert bool(np.asarray(grid.inflate(occ, math.inf)).all())
    assert int(np.asarray(grid.inflate(occ, 49.0)).sum()) == int(inflate_by_offsets(occ, 49.0).sum())
    assert bool(np.asarray(grid.inflate(occ, 1e300)).all())
    with pytest.raises(ValueError, match="radius"):
        grid.inflate(occ, math.nan)
    maps = np.random.default_rng(0).random((5, 12, 9)) < 0.05
    got = jax.jit(jax.vmap(lambda o: grid.inflate(o, 3.5)))(maps)
    assert all(np.array_equal(np.asarray(got[i]), inflate_by_offsets(maps[i], 3.5)) for i in range(5))


@pytest.mark.parametrize("radius", [15.0, 1000.0])
def test_a_radius_that_leaves_no_free_cell_is_refused_by_the_planners(radius):
    """One obstacle in the middle of a 20 x 20 map and a robot of radius 15 or 1000: no cell is
    left to stand on, which the doors say in one line before any search (not ``NO_PATH``,
    not ``INVALID_INPUT``, not a start "on an obstacle" that is free on the user's map)."""
    from jaxplan import apf, hybrid
    from jaxplan.planner import plan_one

    occ = np.zeros((20, 20), bool)
    occ[10, 10] = True
    msg = f"robot_radius={radius!r} leaves no free cell on the 20 x 20 map"
    with pytest.raises(ValueError, match=msg):
        grid.inflate_checked(occ, radius)
    cfg = hybrid.HybridConfig(robot_radius=radius, apf=apf.APFConfig(max_steps=64))
    p = hybrid.default_params()
    with pytest.raises(ValueError, match=msg):
        hybrid.hybrid_plan(occ, np.array([1, 1]), np.array([18, 18]), p, config=cfg)
    with pytest.raises(ValueError, match=msg):
        hybrid.apf_plan(occ, np.array([1.0, 1.0]), np.array([18.0, 18.0]), p, config=cfg)
    with pytest.raises(ValueError, match=msg):
        plan_one(occ, (1, 1), (18, 18), planner="hybrid", robot_radius=radius)
    # a radius that leaves free cells, and a map that was full to begin with, pass as they are
    assert np.array_equal(grid.inflate_checked(occ, 9.5), inflate_by_offsets(occ, 9.5))
    assert grid.inflate_checked(np.ones((3, 3), bool), radius).all()
    with pytest.raises(ValueError, match="robot_radius=2.0 leaves no free cell on the 3 x 3 map"):
        grid.inflate_checked(np.eye(3, dtype=bool), 2.0, inflated=np.ones((3, 3), bool))


# ---------------------------------------------------------------------------------------
# components
# ---------------------------------------------------------------------------------------


def same_partition(a, b):
    """Two labelings define the same components (and the same obstacle cells)."""
    if not np.array_equal(a < 0, b < 0):
        return False
    pairs = set(zip(a[a >= 0].tolist(), b[b >= 0].tolist()))
    return len(pairs) == len(set(a[a >= 0].tolist())) == len(set(b[b >= 0].tolist()))


@pytest.mark.parametrize("diagonal", DIAGONAL_RULES)
def test_component_labels_against_bfs_and_scipy(diagonal):
    rng = np.random.default_rng(2)
    labels = jax.jit(lambda o: grid.component_labels(o, diagonal))
    for _ in range(8):
        h, w = 17, 23
        occ = rng.random((h, w)) < rng.uniform(0.2, 0.55)
        lab = np.asarray(labels(occ))
        ref = bfs_labels(occ, diagonal)
        assert np.array_equal(lab, ref)  # same convention: smallest flat index, -1 obstacles
        if diagonal == "allow":  # plain 8-connectivity
            sl, _ = scipy.ndimage.label(~occ, structure=np.ones((3, 3)))
            assert same_partition(lab, np.where(occ, -1, sl))
        if diagonal == "no_corner_cutting":  # equals 4-connectivity (a diagonal needs a free side)
            sl, _ = scipy.ndimage.label(~occ)
            assert same_partition(lab, np.where(occ, -1, sl))


# ---------------------------------------------------------------------------------------
# closing concave pockets
# ---------------------------------------------------------------------------------------


close_jit = jax.jit(grid.close_concave)


def search(occ, start, goal, diagonal="no_corner_cutting"):
    res = jaxplan.astar(occ, start, goal, w=0.5, heuristic="euclidean", diagonal=diagonal, max_path=400)
    return float(res.cost), int(res.expanded)


def c_shape():
    occ = np.zeros((15, 15), bool)
    occ[3, 5:10] = True  # top arm
    occ[11, 5:10] = True  # bottom arm
    occ[3:12, 9] = True  # back wall: the pocket opens to the left, toward the start
    return occ, (7, 1), (7, 13)


def u_shape():
    occ = np.zeros((15, 15), bool)
    occ[4:10, 4] = True
    occ[4:10, 10] = True
    occ[9, 4:11] = True  # bottom: the pocket opens upward, toward the start
    return occ, (1, 7), (13, 7)


@pytest.mark.parametrize("make", [c_shape, u_shape], ids=["C", "U"])
def test_close_concave_fills_pockets_toward_the_start(make):
    occ, start, goal = make()
    closed = np.asarray(close_jit(occ, start, goal))
    assert (closed >= occ).all() and closed.sum() > occ.sum()
    assert not closed[start] and not closed[goal]
    c0, e0 = search(occ, start, goal)
    c1, e1 = search(closed, start, goal)
    assert c1 == pytest.approx(c0) and np.isfinite(c0)
    assert e1 < e0, (e0, e1)


def test_close_concave_leaves_an_l_corner_alone():
    occ = np.zeros((15, 15), bool)
    occ[9, 3:10] = True
    occ[3:10, 9] = True  # L: corner at (9, 9), open above and to the left
    start, goal = (2, 2), (13, 13)
    closed = np.asarray(close_jit(occ, start, goal))
    assert np.array_equal(closed, occ)
    c0, e0 = search(occ, start, goal)
    c1, e1 = search(closed, start, goal)
    assert c1 == pytest.approx(c0) and e1 <= e0


def test_close_concave_paper_scenario():
    sc = paper_scenario()
    closed = np.asarray(close_jit(sc.occ, sc.start, sc.goal))
    assert closed.sum() > sc.occ.sum() and (closed >= sc.occ).all()
    c0, _ = search(sc.occ, sc.start, sc.goal)
    c1, _ = search(closed, sc.start, sc.goal)
    assert c1 == pytest.approx(c0) and np.isfinite(c0)


@functools.cache
def batched_close(shape):
    return jax.jit(jax.vmap(lambda o, s, g: grid.close_concave(o, s, g)))


CLOSE_SHAPES = ((10, 10), (14, 27), (22, 22), (31, 17), (40, 40))


@pytest.mark.parametrize("shape", CLOSE_SHAPES, ids=lambda s: f"{s[0]}x{s[1]}")
@pytest.mark.slow
def test_close_concave_random_property(shape):
    n = 44  # 5 shapes x 44 = 220 maps
    occ, start, goal = random_problems(shape[0] * 100 + shape[1], n, shape, np.linspace(0.1, 0.4, n))
    closed = np.asarray(batched_close(shape)(occ, start, goal))
    n_filled = 0
    for i in range(n):
        s, g = tuple(start[i]), tuple(goal[i])
        assert (closed[i] >= occ[i]).all()
        assert not closed[i][s] and not closed[i][g]
        n_filled += int(closed[i].sum() - occ[i].sum())
        kept = ~closed[i]
        for diagonal in DIAGONAL_RULES:
            d0 = dijkstra_ref(occ[i], s, diagonal)
            d1 = dijkstra_ref(closed[i], s, diagonal)
            # every kept cell keeps its shortest distance from the start (so the goal's
            # reachability and optimal cost are unchanged)
            np.testing.assert_allclose(d1[kept], d0[kept], rtol=1e-12, err_msg=f"map {i}, {diagonal}")
            assert np.isfinite(d1[g]) == np.isfinite(d0[g])
    assert n_filled > 0, "the sample must exercise the filling"


def test_offsets_and_costs_are_the_documented_moves():
    assert {tuple(o) for o in grid.OFFSETS.tolist()} == set(MOVES)
    for (dr, dc), cost in zip(grid.OFFSETS.tolist(), grid.MOVE_COST.tolist()):
        assert cost == (1.0 if dr == 0 or dc == 0 else float(np.float32(np.sqrt(2))))


def test_close_concave_in_bands_of_rows_is_the_same(monkeypatch):
    # maps taller than grid._preprocess._BAND rows are peeled band by band: the same runs as the whole
    # map at once, bit for bit, pockets across a band's edge included (bands of 5 rows here)
    rng = np.random.default_rng(11)
    occ = rng.random((37, 23)) < 0.3
    occ[3:12, 3:9] = True  # a U pocket open upward, across the edges of two bands
    occ[3:11, 4:8] = False
    protected = np.zeros_like(occ)
    protected[20, 10] = True
    whole = np.asarray(jax.jit(grid._preprocess._peel_rows, static_argnums=2)(occ, protected, 8))
    monkeypatch.setattr(grid._preprocess, "_BAND", 5)
    banded = np.asarray(jax.jit(grid._preprocess._peel, static_argnums=2)(occ, protected, 8))
    assert np.array_equal(banded, whole) and whole[10, 4:8].all() and whole.sum() > 4
