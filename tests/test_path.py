from math import comb

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from draws import random_problems

from jaxplan import astar, metrics
from jaxplan import path as jpath


def _de_casteljau(ctrl, t):
    pts = [np.array(p, np.float64) for p in ctrl]
    while len(pts) > 1:
        pts = [(1 - t) * a + t * b for a, b in zip(pts[:-1], pts[1:])]
    return pts[0]


def test_bezier_matches_de_casteljau_and_bernstein():
    rng = np.random.default_rng(0)
    ts = np.linspace(0, 1, 17)
    f = jax.jit(jpath.bezier)
    for n in range(2, 10):
        ctrl = rng.uniform(0, 20, size=(n, 2)).astype(np.float32)
        padded = np.concatenate([ctrl, np.full((12 - n, 2), 99.0, np.float32)])
        got = np.asarray(f(padded, jnp.int32(n), ts))
        want = np.array([_de_casteljau(ctrl, t) for t in ts])
        np.testing.assert_allclose(got, want, atol=2e-3)
        # eq. 13 with explicit binomial coefficients
        k = n - 1
        eq13 = sum(comb(k, i) * (1 - ts[:, None]) ** (k - i) * ts[:, None] ** i * ctrl[i] for i in range(n))
        np.testing.assert_allclose(got, eq13, atol=2e-3)
    q = jpath.quadratic_bezier(
        jnp.array([0.0, 0.0]), jnp.array([1.0, 1.0]), jnp.array([2.0, 0.0]), jnp.array([0.5])
    )
    np.testing.assert_allclose(np.asarray(q), [[1.0, 0.5]])


def _seg_clear_ref(occ, a, b, clearance, n=400):
    """Dense sampling reference: every sample keeps > clearance from every obstacle square."""
    cells = np.argwhere(occ)
    if len(cells) == 0:
        return True
    for t in np.linspace(0, 1, n):
        p = a + t * (b - a)
        gap = np.maximum(np.abs(p - cells) - 0.5, 0.0)
        if np.min(np.hypot(gap[:, 0], gap[:, 1])) <= clearance:
            return False
    return True


@pytest.mark.slow
def test_prune_keeps_endpoints_free_and_shorter():
    occ, s, g = random_problems(3, 12, (12, 12), 0.25)
    res = jax.vmap(lambda o, a, b: astar(o, a, b))(occ, s, g)

    @jax.jit
    @jax.vmap
    def run(o, path, n, clr):
        pr = jpath.prune_path(o, path, n, clr)
        grid_len = metrics.path_metrics(o, path, n).length
        pr_len = metrics.path_metrics(o, pr.nodes, pr.n_nodes).length
        return pr, grid_len, pr_len

    clr = jnp.where(jnp.arange(12) % 2 == 0, 0.0, 0.3)
    pr, grid_len, pr_len = run(occ, res.path, res.path_len, clr)
    checked = 0
    for b in range(12):
        if int(res.status[b]) != 0:
            continue
        checked += 1
        n, k = int(res.path_len[b]), int(pr.n_nodes[b])
        nodes = np.asarray(pr.nodes[b, :k])
        path = np.asarray(res.path[b, :n])
        assert (nodes[0] == path[0]).all() and (nodes[-1] == path[-1]).all()
        assert np.all(np.asarray(pr.nodes[b, k:]) == -1)
        assert float(pr_len[b]) <= float(grid_len[b]) + 1e-4
        o = np.asarray(occ[b])
        grid_edges = {(tuple(a), tuple(c)) for a, c in zip(path[:-1], path[1:])}
        for a, c in zip(nodes[:-1], nodes[1:]):
            if (tuple(a), tuple(c)) in grid_edges:
                continue  # an original edge is kept whatever its clearance
            assert _seg_clear_ref(o, a.astype(float), c.astype(float), float(clr[b]) - 1e-3), (b, a, c)
            assert _seg_clear_ref(o, a.astype(float), c.astype(float), -1e-6)  # never touches
    assert checked >= 6


def test_segment_free_blocks_corner_cutting():
    occ = jnp.zeros((4, 4), bool).at[1, 2].set(True)
    assert not bool(jpath.segment_free(occ, jnp.array([1.0, 1.0]), jnp.array([2.0, 3.0])))
    assert not bool(jpath.segment_free(occ, jnp.array([0.0, 1.0]), jnp.array([1.0, 3.0])))
    assert bool(jpath.segment_free(occ, jnp.array([0.0, 0.0]), jnp.array([0.0, 3.0])))
    assert not bool(jpath.segment_free(occ, jnp.array([0.0, 0.0]), jnp.array([0.0, 3.0]), 0.6))


@pytest.mark.slow
def test_smooth_and_resample_keep_clearance_and_spacing():
    occ = np.zeros((12, 12), bool)
    occ[4:8, 4:8] = True
    nodes = jnp.array([[2, 2], [2, 9], [9, 9], [-1, -1]])
    for clr in (0.0, 1.0, 1.6):
        sp = jpath.smooth_path(occ, nodes, jnp.int32(3), clr, 3.0, samples=12)
        pts = np.asarray(sp.points[: int(sp.n_points)])
        np.testing.assert_array_equal(pts[0], [2, 2])
        np.testing.assert_array_equal(pts[-1], [9, 9])
        corner_ok = bool(sp.corner_ok[1])
        if corner_ok:
            clr_pts = np.asarray(jax.vmap(lambda q: jpath.point_clearance(occ, q))(jnp.asarray(pts)))
            assert clr_pts.min() > clr
        assert int(sp.n_fallback) == (0 if corner_ok else 1)
    # clearance 1.6 cannot be kept at the corner (2, 9): the turn stays sharp
    assert int(sp.n_fallback) == 1
    tr = jpath.resample(sp.points, sp.n_points, 0.5, 64)
    m = int(tr.n_points)
    d = np.linalg.norm(np.diff(np.asarray(tr.points[:m]), axis=0), axis=1)
    assert np.all(d <= 0.5 + 1e-4) and np.all(d[:-2] > 0.3)
    np.testing.assert_allclose(np.asarray(tr.points[m - 1]), [9, 9], atol=1e-5)
    assert not bool(tr.overflow)
    over = jpath.resample(sp.points, sp.n_points, 0.5, 8)
    assert bool(over.overflow) and int(over.n_points) == 8


@pytest.mark.slow
def test_global_bezier_checked_and_metrics():
    occ = np.zeros((12, 12), bool)
    occ[4:8, 4:8] = True
    nodes = jnp.array([[2, 2], [2, 9], [9, 9], [-1, -1]])
    # the one global curve cuts into the block (B(0.5) = (3.75, 7.25)): it is rejected
    g = jpath.smooth_path(occ, nodes, jnp.int32(3), 0.0, mode="global", samples=12)
    seg = jpath.smooth_path(occ, nodes, jnp.int32(3), 0.0, mode="segmented", samples=12)
    assert not bool(g.global_ok)
    np.testing.assert_allclose(np.asarray(g.points), np.asarray(seg.points))
    free = np.zeros((12, 12), bool)
    free[10, 0] = True
    g = jpath.smooth_path(free, nodes, jnp.int32(3), 0.5, mode="global", samples=12)
    assert bool(g.global_ok)
    pts = np.asarray(g.points[: int(g.n_points)])
    want = np.array([_de_casteljau(np.asarray(nodes[:3], float), t) for t in np.linspace(0, 1, len(pts))])
    np.testing.assert_allclose(pts, want, atol=1e-3)
    m = metrics.path_metrics(occ, nodes, jnp.int32(3))
    assert float(m.length) == 14.0 and int(m.n_turns) == 1
    np.testing.assert_allclose(float(m.total_turn), np.pi / 2, rtol=1e-5)
    np.testing.assert_allclose(float(m.min_clearance), np.hypot(1.5, 1.5), rtol=1e-5)  # at the points


def _brute_clearance(occ, pts):
    """Distance to the nearest obstacle square by a loop over every obstacle cell (NumPy)."""
    rows, cols = np.nonzero(occ)
    out = []
    for p in np.asarray(pts, np.float64):
        gr = np.abs(p[0] - rows) - 0.5
        gc = np.abs(p[1] - cols) - 0.5
        d = np.sqrt(np.maximum(gr, 0) ** 2 + np.maximum(gc, 0) ** 2)
        out.append(d.min() if d.size else np.inf)
    return np.array(out)


def test_exact_clearance_on_large_maps_searches_blocks_with_the_same_result():
    # above 64 x 64 cells the exact clearance searches blocks in rings around the point; it
    # must find the nearest square wherever it is (far away, off the point's block, none)
    rng = np.random.default_rng(7)
    shape = (70, 97)  # one shape: one compilation
    f = jax.jit(lambda o, p: jax.vmap(lambda q: jpath.point_clearance(o, q))(p))
    metrics_of = jax.jit(lambda o, p: metrics.path_metrics(o, p, jnp.int32(p.shape[0])).min_clearance)
    far = np.zeros(shape, bool)
    far[69, 0] = True  # one square in the far corner from the point (0, 96)
    for occ in (rng.random(shape) < 0.01, rng.random(shape) < 0.0004, np.zeros(shape, bool), far):
        pts = rng.uniform(-2.0, np.array(shape) + 1.0, size=(64, 2)).astype(np.float32)
        pts[0] = (0.0, 96.0)
        got = np.asarray(f(occ, pts))
        ref = _brute_clearance(occ, pts)
        np.testing.assert_allclose(got, ref, rtol=2e-6, atol=1e-5)
        assert np.array_equal(np.isinf(got), np.isinf(ref))
        # a path's minimum: one search for all points, stopped at the nearest square
        m = metrics_of(occ, pts)
        assert m == pytest.approx(ref.min(), rel=2e-6) if np.isfinite(ref.min()) else np.isinf(m)
    assert got[0] == pytest.approx(np.hypot(68.5, 95.5), rel=1e-6)


@pytest.mark.slow_unless("2.0")  # the dynamic window's default cap
@pytest.mark.parametrize("cap", [0.5, 2.0, 2.5, 3.0])
def test_table_clearance_equals_the_capped_clearance_bit_for_bit(cap):
    # the dynamic window's clearance: one chosen column per window row (capped_table) must give
    # point_clearance(occ, q, cap) exactly: inside and outside the map, far away, on cell edges
    # and half cells, a float step either side of them, on empty, sparse and dense maps
    rng = np.random.default_rng(11)
    shape = (13, 17)  # one shape per cap: one compilation
    ref_f = jax.jit(lambda o, p: jax.vmap(lambda q: jpath.point_clearance(o, q, cap))(p))
    got_f = jax.jit(lambda o, p: jpath.table_clearance(jpath.capped_table(o, cap), p, cap))
    for density in (0.0, 0.05, 0.3, 0.7):
        occ = rng.random(shape) < density
        edges = np.round(rng.uniform(-5, 22, (400, 2)) * 2).astype(np.float32) / 2
        step = rng.choice([-np.inf, np.inf], (400, 2)).astype(np.float32)
        pts = np.concatenate(
            [
                rng.uniform(-5, 22, (600, 2)),
                edges,
                np.nextafter(edges, step),
                rng.uniform(-1e6, 1e6, (40, 2)),
            ]
        ).astype(np.float32)
        got, ref = np.asarray(got_f(occ, pts)), np.asarray(ref_f(occ, pts))
        assert np.array_equal(got.view(np.uint32), ref.view(np.uint32))
        assert (ref < min(cap, 1.0)).any() or density == 0.0
    assert jpath.capped_table(occ, cap).m == max(int(np.ceil(cap)), 1)


def test_line_of_sight_near_the_segment_matches_the_whole_map_test():
    # above 64 x 64 cells, with a static clear_cap, segment_free tests windows along the
    # segment only: the same answers as the test against every cell, on random segments
    rng = np.random.default_rng(3)
    occ = rng.random((80, 90)) < 0.02
    a = rng.uniform(0, [79, 89], size=(300, 2)).astype(np.float32)
    b = a + rng.normal(0, 12, size=(300, 2)).astype(np.float32)
    b = np.clip(b, 0, [79, 89]).astype(np.float32)
    b[:20] = a[:20]  # zero-length segments
    b[20:40, 0] = a[20:40, 0]  # axis-aligned ones
    clr = rng.uniform(0, 1.9, size=300).astype(np.float32)
    clr[:100] = 0.0
    near = jax.jit(jax.vmap(lambda p, q, c: jpath.segment_free(occ, p, q, c, clear_cap=2.0)))
    every = jax.jit(jax.vmap(lambda p, q, c: jpath.segment_free(occ, p, q, c)))
    got, ref = np.asarray(near(a, b, clr)), np.asarray(every(a, b, clr))
    assert np.array_equal(got, ref) and 0.2 < ref.mean() < 0.8


def test_segment_lengths_and_square_distances_round_each_square():
    from jaxplan.path._smooth import _gaps

    rng = np.random.default_rng(0)
    pts = (rng.normal(size=(64, 300, 2)) * rng.choice([1e-3, 1.0, 50.0], (64, 1, 1))).astype(np.float32)
    d = np.diff(pts, axis=1)
    ref = np.sqrt(d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1])  # NumPy float32: every op rounded
    got = jax.jit(jax.vmap(_gaps))(jnp.asarray(pts))
    np.testing.assert_array_equal(np.asarray(got).view(np.int32), ref.view(np.int32))
    g = d - np.clip(d, -0.5, 0.5)  # square_distance from the unit square at the origin
    ref = np.sqrt(g[..., 0] * g[..., 0] + g[..., 1] * g[..., 1])
    got = jax.jit(lambda q: jpath.square_distance(q, jnp.zeros(2)))(jnp.asarray(d))
    np.testing.assert_array_equal(np.asarray(got).view(np.int32), ref.view(np.int32))


def _prefix_reference(x):
    """The documented order of jaxplan.path.prefix_sums in NumPy float32, element by element."""
    x = [np.float32(v) for v in x]
    k = jpath.PREFIX_BLOCK
    if len(x) <= k:
        out = [x[0]]
        for v in x[1:]:
            out.append(np.float32(out[-1] + v))
        return out
    blocks = [x[i : i + k] for i in range(0, len(x), k)]
    runs = [_prefix_reference(b + [np.float32(0)] * (k - len(b))) for b in blocks]
    before = _prefix_reference([r[-1] for r in runs])
    out = []
    for q, r in enumerate(runs):
        base = np.float32(0) if q == 0 else before[q - 1]
        out.extend(np.float32(base + v) for v in r)
    return out[: len(x)]


def test_prefix_sums_add_in_the_documented_order():
    rng = np.random.default_rng(0)
    for n in (1, 5, 16, 17, 300, 2529):
        x = (rng.random(n) * rng.choice([1e-3, 1.0, 7.0], n)).astype(np.float32)
        got = np.asarray(jpath.prefix_sums(x))
        want = np.array(_prefix_reference(x), np.float32)
        np.testing.assert_array_equal(got.view(np.int32), want.view(np.int32), err_msg=f"n={n}")
        np.testing.assert_allclose(got, np.cumsum(x.astype(np.float64)), rtol=1e-5)


def test_search_right_is_searchsorted_on_sorted_arrays():
    rng = np.random.default_rng(1)
    for n in (1, 2, 7, 64, 1000):
        s = np.sort(rng.integers(0, 20, n)).astype(np.float32)  # repeated values too
        q = rng.integers(-2, 23, 50).astype(np.float32)
        np.testing.assert_array_equal(
            np.asarray(jpath.search_right(s, q)), np.searchsorted(s, q, side="right")
        )
