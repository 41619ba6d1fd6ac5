"""Structured random maps: deterministic per key, the shapes they promise, placement in one
free component, moving obstacles away from the robot."""

from collections import deque

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxplan import grid
from jaxplan.maps import _structured as st


def _reachable(occ: np.ndarray, a, b) -> bool:
    """Plain BFS over the 8-move graph without corner cutting (the library's default rule)."""
    h, w = occ.shape
    seen = np.zeros_like(occ, bool)
    q = deque([tuple(a)])
    seen[tuple(a)] = True
    while q:
        r, c = q.popleft()
        if (r, c) == tuple(b):
            return True
        for dr, dc in grid.OFFSETS.tolist():
            rr, cc = r + dr, c + dc
            if not (0 <= rr < h and 0 <= cc < w) or occ[rr, cc] or seen[rr, cc]:
                continue
            if dr and dc and (occ[r + dr, c] or occ[r, c + dc]):
                continue
            seen[rr, cc] = True
            q.append((rr, cc))
    return False


@pytest.mark.parametrize(
    "kind, params",
    [
        ("clutter", {"density": 0.25}),
        ("traps", {"n": 4}),
        ("rectangles", {}),
        ("rooms", {"room": 6}),
        ("maze", {}),
        ("mixture", {"base": "traps", "n": 3}),
    ],
)
@pytest.mark.slow
def test_problems_are_deterministic_connected_and_separated(kind, params):
    make = jax.jit(jax.vmap(lambda k: st.problem(k, (24, 24), kind, params, min_sep=6.0, n_moving=2)))
    keys = jax.random.split(jax.random.key(11), 24)
    a, b = make(keys), make(keys)
    for f in a._fields:
        np.testing.assert_array_equal(np.asarray(getattr(a, f)), np.asarray(getattr(b, f)))
    assert float(np.mean(np.asarray(a.ok))) >= 0.9
    for i in range(24):
        occ, s, g = np.asarray(a.occ[i]), np.asarray(a.start[i]), np.asarray(a.goal[i])
        assert not occ[tuple(s)] and not occ[tuple(g)]
        assert _reachable(occ, s, g)
        if bool(a.ok[i]):
            assert np.linalg.norm(s - g) >= 6.0
        ends = np.asarray(a.moving_ends[i])
        assert np.all(np.linalg.norm(ends[:, 0] - s, axis=1) >= 2.0)  # never starts on the robot
        assert np.all(~occ[ends[:, 0, 0].astype(int), ends[:, 0, 1].astype(int)])
        assert np.all((ends >= 0) & (ends <= 23))


@pytest.mark.slow
def test_trap_shapes_and_their_pockets_close():
    occ0 = np.zeros((12, 12), bool)
    for orient in range(4):
        for kind in range(3):
            m = np.asarray(
                st.trap_mask((12, 12), jnp.array([3, 3]), jnp.int32(5), jnp.int32(orient), jnp.int32(kind))
            )
            n_cells = int(m.sum())
            assert n_cells == {0: 13, 1: 15, 2: 9}[kind], (orient, kind, n_cells)
            assert m[3:8, 3:8].sum() == n_cells  # inside its box
            if kind == 0:  # a U pocket is what the concave closing fills (paper Fig. 4)
                closed = np.asarray(grid.close_concave(occ0 | m, jnp.array([0, 0]), jnp.array([11, 11])))
                assert closed.sum() - m.sum() == 12  # the 3 x 4 pocket, up to the arm tips


def test_maze_is_a_tree_of_corridors():
    occ = np.asarray(st.maze(jax.random.key(5), (21, 21)))
    cells = 10 * 10
    assert int((~occ).sum()) == 2 * cells - 1  # cells + (cells - 1) openings: a spanning tree
    free = np.argwhere(~occ)
    assert all(_reachable(occ, free[0], f) for f in free[::17])


@pytest.mark.slow
def test_rooms_have_walls_and_doors():
    occ = np.asarray(st.rooms(jax.random.key(2), (16, 16), room=5, door=2))
    for r in (5, 10, 15):
        row = occ[r]
        assert 0 < (~row).sum() < 16  # a wall row with door gaps
    with pytest.raises(ValueError, match="door"):
        st.rooms(jax.random.key(0), (16, 16), room=3, door=2)


@pytest.mark.slow
def test_animation_of_a_rollout_writes_a_gif(tmp_path):
    from PIL import Image

    from jaxplan import apf, plot

    occ = np.zeros((10, 10), bool)
    occ[4, 3:7] = True
    ends = np.array([[[7.0, 2.0], [7.0, 7.0]]], np.float32)
    cfg = apf.APFConfig(max_steps=200, record="every_k", record_every=4)
    ro = apf.rollout(
        occ,
        np.array([2.0, 2.0]),
        np.array([7.0, 7.0]),
        apf.default_params(),
        ends,
        np.array([0.5]),
        config=cfg,
    )
    files = plot.animate_rollout(
        tmp_path / "a.gif",
        occ,
        ro.traj,
        ro.n_points,
        start=(2, 2),
        goal=(7, 7),
        moving_ends=ends,
        moving_speed=np.array([0.5]),
        record_every=4,
        frames=12,
        traj_points=np.array([[2.0, 2.0], [2.0, 7.0], [7.0, 7.0]]),
        n_traj=3,
    )
    assert files[0].endswith("a.gif")
    with Image.open(files[0]) as im:
        assert im.n_frames == min(12, int(ro.n_points)) and im.size[0] > 200
