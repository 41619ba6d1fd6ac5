"""Random maps with structure: concave traps, rectangles, rooms with doors, mazes, mixtures.

Every generator is ``f(key, shape, ...) -> bool[H, W]`` (True = obstacle): key first, shape
and counts static, one map per key, jittable and vmappable (``jax.vmap`` over keys gives a
batch). Same seed, same maps, on any machine (only ``jax.random`` with the default threefry
generator and integer arithmetic are used).

* :func:`traps`: ``n`` concave obstacles like the paper's (Fig. 4): U, C (a U whose arm tips
  turn inward) and L shapes, one cell thick, of random size in ``[min_size, max_size]``,
  random orientation (4 rotations) and position;
* :func:`rectangles`: ``n`` filled axis-aligned rectangles of random sides;
* :func:`rooms`: a grid of square rooms (side ``room``) separated by one-cell walls, one door
  of width ``door`` at a random place in every wall segment between two rooms;
* :func:`maze`: a perfect maze with one-cell corridors on the odd cells (the *binary tree*
  construction: every maze cell opens to its north or its east neighbour at random, which
  needs no sequential carving and vectorises; its corridors are biased toward the north-east
  corner, a known property of the construction);
* :func:`passages`: ``n`` walls across the map (all vertical or all horizontal), each with
  one narrow gap of ``gap`` cells at a random place: every path between two bays threads
  the gaps;
* :func:`clutter`: uniform random obstacles (:func:`jaxplan.maps.random_map`);
* :func:`mixture`: one of the above, plus clutter of a given density.

Shapes, counts and sizes are static and checked by the shared checks of
:mod:`jaxplan.maps` (``check_shape``, ``check_count``, ``check_density``), also
under ``jit``: a ``ValueError`` naming the argument, never an error from inside JAX.

JAX adaptation: each shape is rasterised by comparisons of the whole grid's row / column
indices with the shape's (traced) corner, size and orientation, so a map is a handful of
``(n, H, W)`` element-wise ops and an ``any`` over the shapes; no loops, no data-dependent
shapes.

:func:`place` puts the start and the goal in the same free component (the largest one) at
least ``min_sep`` apart (Euclidean, in cells), optionally with the goal next to an obstacle
(``goal_at_wall``), and says whether it could; :func:`moving`
draws moving obstacles on random periodic segments that never start within ``clear`` cells
of the robot; :func:`problem` does all three for one key.
"""

from __future__ import annotations

import functools
from typing import TYPE_CHECKING, NamedTuple

import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Bool, Float, Int

from jaxplan import grid
from jaxplan.maps._generators import check_count, check_shape, random_map

if TYPE_CHECKING:
    from collections.abc import Sequence

SHAPES = ("U", "C", "L")
"""The trap shapes of :func:`traps`: U, C (U turned sideways) and L."""


class Problem(NamedTuple):
    """One generated planning problem (add a leading axis under ``vmap``)."""

    occ: Bool[Array, "H W"]  # (H, W), bool: True = obstacle
    start: Int[Array, "2"]  # (2,), int32: (row, col)
    goal: Int[Array, "2"]  # (2,), int32
    ok: Bool[Array, ""]  # (), bool: start and goal connected and at least min_sep apart
    moving_ends: Float[Array, "M 2 2"]  # (M, 2, 2), float32: segments of the moving obstacles
    moving_speed: Float[Array, "M"]  # (M,), float32: cells per time unit


def _flat(draw, key, shape, *args):
    """``draw(key, shape, *args)`` drawn as a vector and reshaped: the same bits (counters run
    in row-major order), and XLA's CPU compiler takes several times longer on some
    multi-dimensional shapes of the random bits (e.g. 2 x 16 x 16) than on a vector."""
    n = 1
    for d in shape:
        n *= d
    return draw(key, (n,), *args).reshape(shape)


def _grid_index(shape):
    h, w = shape
    return jnp.arange(h, dtype=jnp.int32)[:, None], jnp.arange(w, dtype=jnp.int32)[None, :]


def _rotate(u, v, size, orient):
    """Local coordinates ``(u, v)`` in a ``size`` box seen in orientation ``orient`` (0-3)."""
    s1 = size - 1
    ur = jnp.where(orient == 1, v, jnp.where(orient == 2, s1 - u, jnp.where(orient == 3, s1 - v, u)))
    vr = jnp.where(orient == 1, s1 - u, jnp.where(orient == 2, s1 - v, jnp.where(orient == 3, u, v)))
    return ur, vr


@functools.partial(jax.jit, static_argnames=("shape",))
def trap_mask(shape, top, size, orient, kind) -> Bool[Array, "H W"]:
    """One trap: a U (kind 0), C (1) or L (2) in the ``size`` box at ``top`` (row, col).

    In orientation 0 a U is open at the top: bottom row and both side columns; a C adds
    ``max(1, size // 4)`` cells of the top row inward of each arm (the tips turn in); an L is
    the bottom row and the left column. Orientations 1-3 rotate the box by quarter turns.

    >>> import jax.numpy as jnp
    >>> m = trap_mask((5, 5), jnp.array([0, 0]), jnp.int32(4), jnp.int32(0), jnp.int32(0))
    >>> [''.join('#' if x else '.' for x in row) for row in m.tolist()]
    ['#..#.', '#..#.', '#..#.', '####.', '.....']
    """
    rows, cols = _grid_index(shape)
    u = rows - top[0]
    v = cols - top[1]
    inside = (u >= 0) & (u < size) & (v >= 0) & (v < size)
    ur, vr = _rotate(u, v, size, orient)
    sides = (vr == 0) | (vr == size - 1)
    bottom = ur == size - 1
    lip = jnp.maximum(1, size // 4)
    tips = (ur == 0) & (((vr >= 1) & (vr <= lip)) | ((vr >= size - 1 - lip) & (vr <= size - 2)))
    wall_u = bottom | sides
    wall = jnp.where(kind == 0, wall_u, jnp.where(kind == 1, wall_u | tips, bottom | (vr == 0)))
    return inside & wall


def traps(
    key: Array,
    shape: tuple[int, int],
    n: int = 3,
    min_size: int = 4,
    max_size: int = 8,
    kinds: Sequence[str] = SHAPES,
) -> Bool[Array, "H W"]:
    """``n`` random concave traps (U, C, L; ``kinds`` picks among them; see :func:`trap_mask`).

    Each trap draws its box side uniformly in ``[min_size, max_size]``, its top-left corner
    uniformly where the box fits (row or column 0 on a side where it does not), one of the 4 orientations
    and one of ``kinds``; traps may overlap.

    Args:
        key: a JAX PRNG key.
        shape: ``(H, W)``, static.
        n: number of traps, static, at least 0.
        min_size: least side of a trap's box in cells, static, at least 1.
        max_size: largest side of a trap's box, static, at least ``min_size``.
        kinds: the shapes to draw from, uniformly: a non-empty selection of
            :data:`jaxplan.maps.SHAPES` (``"U"``, ``"C"``, ``"L"``).

    Returns:
        The map, ``(H, W)`` bool, ``True`` = obstacle (the union of the traps).

    Raises:
        ValueError: a shape that is not two integers >= 1, a count or size out of range
            (naming it), or ``kinds`` empty or with a name not in ``SHAPES``.

    >>> import jax  # doctest: +SLOW
    >>> traps(jax.random.key(0), (20, 20)).shape
    (20, 20)
    """
    h, w = check_shape(shape)
    n = check_count(n, "n")
    min_size = check_count(min_size, "min_size", 1)
    max_size = check_count(max_size, "max_size", min_size)
    if not kinds or any(k not in SHAPES for k in kinds):
        raise ValueError(f"kinds must be some of {SHAPES}, got {kinds!r}")
    allowed = jnp.array([SHAPES.index(k) for k in kinds], jnp.int32)
    k_size, k_r, k_c, k_o, k_kind = jax.random.split(key, 5)
    size = jax.random.randint(k_size, (n,), min_size, max_size + 1)
    r0 = jax.random.randint(k_r, (n,), 0, jnp.maximum(h - size + 1, 1))
    c0 = jax.random.randint(k_c, (n,), 0, jnp.maximum(w - size + 1, 1))
    orient = jax.random.randint(k_o, (n,), 0, 4)
    kind = allowed[jax.random.randint(k_kind, (n,), 0, allowed.shape[0])]
    masks = jax.vmap(lambda t, s, o, k: trap_mask(shape, t, s, o, k))(
        jnp.stack([r0, c0], 1), size, orient, kind
    )
    return jnp.any(masks, axis=0)


def rectangles(
    key: Array, shape: tuple[int, int], n: int = 6, min_side: int = 2, max_side: int = 6
) -> Bool[Array, "H W"]:
    """``n`` filled rectangles with sides in ``[min_side, max_side]`` at random places.

    Each rectangle draws its height and width independently and uniformly in
    ``[min_side, max_side]`` and its top-left corner uniformly where it fits (row or column
    0 on a side where it does not); rectangles may overlap.

    Args:
        key: a JAX PRNG key.
        shape: ``(H, W)``, static.
        n: number of rectangles, static, at least 0.
        min_side: least side in cells, static, at least 1.
        max_side: largest side in cells, static, at least ``min_side``.

    Returns:
        The map, ``(H, W)`` bool, ``True`` = obstacle (the union of the rectangles).

    Raises:
        ValueError: a shape that is not two integers >= 1, or a count or side out of range
            (naming it).
    """
    h, w = check_shape(shape)
    n = check_count(n, "n")
    min_side = check_count(min_side, "min_side", 1)
    max_side = check_count(max_side, "max_side", min_side)
    k_h, k_w, k_r, k_c = jax.random.split(key, 4)
    rh = jax.random.randint(k_h, (n,), min_side, max_side + 1)
    rw = jax.random.randint(k_w, (n,), min_side, max_side + 1)
    r0 = jax.random.randint(k_r, (n,), 0, jnp.maximum(h - rh + 1, 1))
    c0 = jax.random.randint(k_c, (n,), 0, jnp.maximum(w - rw + 1, 1))
    rows, cols = _grid_index(shape)
    inside = (
        (rows[None] >= r0[:, None, None])
        & (rows[None] < (r0 + rh)[:, None, None])
        & (cols[None] >= c0[:, None, None])
        & (cols[None] < (c0 + rw)[:, None, None])
    )
    return jnp.any(inside, axis=0)


@functools.partial(jax.jit, static_argnames=("shape", "room", "door"))
def rooms(key: Array, shape: tuple[int, int], room: int = 5, door: int = 1) -> Bool[Array, "H W"]:
    """Square rooms of inner side ``room - 1`` behind one-cell walls on every ``room``-th row
    and column (the map border is open), one door of ``door`` cells per wall segment.

    Args:
        key: a JAX PRNG key (draws the door positions).
        shape: ``(H, W)``, static.
        room: the period of the walls in cells, static, at least 3: walls on rows and
            columns ``room, 2 * room, ...``.
        door: the width of every door in cells, static, at least 1 and less than
            ``room - 1``.

    Returns:
        The map, ``(H, W)`` bool, ``True`` = obstacle (the walls).

    Raises:
        ValueError: ``room`` < 3, ``door`` < 1 or ``door >= room - 1``, or a shape that is not
            two integers >= 1.

    >>> import jax  # doctest: +SLOW
    >>> occ = rooms(jax.random.key(1), (11, 11), room=5)
    >>> bool(occ[5, 0:5].sum() == 4) and bool(occ[0:5, 5].sum() == 4)  # a wall with its door
    True
    """
    room = check_count(room, "room", 3)
    door = check_count(door, "door", 1)
    if door >= room - 1:
        raise ValueError(f"door ({door}) must be narrower than a room's inner side ({room - 1})")
    h, w = check_shape(shape)
    rows, cols = _grid_index(shape)
    n_r = h // room + 1
    n_c = w // room + 1
    k_h, k_v = jax.random.split(key)
    span = room - 1 - door + 1  # door start offsets 1 .. room - door within a segment
    off_h = (
        _flat(jax.random.randint, k_h, (n_r, n_c), 0, span) + 1
    )  # horizontal walls: per (wall row, segment)
    off_v = _flat(jax.random.randint, k_v, (n_r, n_c), 0, span) + 1
    on_h = (rows % room == 0) & (rows > 0)
    on_v = (cols % room == 0) & (cols > 0)
    seg_c = cols // room
    seg_r = rows // room
    d_h = off_h[jnp.clip(rows // room, 0, n_r - 1), jnp.clip(seg_c, 0, n_c - 1)]
    d_v = off_v[jnp.clip(seg_r, 0, n_r - 1), jnp.clip(cols // room, 0, n_c - 1)]
    in_door_h = (cols % room >= d_h) & (cols % room < d_h + door)
    in_door_v = (rows % room >= d_v) & (rows % room < d_v + door)
    wall_h = on_h & ~in_door_h & ~on_v
    wall_v = on_v & ~in_door_v & ~on_h
    corners = on_h & on_v
    return wall_h | wall_v | corners


@functools.partial(jax.jit, static_argnames=("shape",))
def maze(key: Array, shape: tuple[int, int]) -> Bool[Array, "H W"]:
    """A perfect maze with one-cell corridors (binary-tree construction, see the module).

    Maze cells sit at odd ``(row, col)``; everything else starts as wall; each maze cell opens
    the wall to its north or its east neighbour (the top row always east, the east column
    always north). Every free cell is reachable from every other.

    Args:
        key: a JAX PRNG key (draws the north / east choice of every maze cell).
        shape: ``(H, W)``, static, at least 3 x 3. The border is wall (on an even side
            its last two rows or columns).

    Returns:
        The map, ``(H, W)`` bool, ``True`` = obstacle (wall).

    Raises:
        ValueError: a shape that is not two integers >= 3.

    >>> import jax  # doctest: +SLOW
    >>> occ = maze(jax.random.key(0), (9, 9))
    >>> int((~occ).sum())  # 16 maze cells + 15 openings
    31
    """
    h, w = check_shape(shape, min_side=3)  # one maze cell at least
    mr, mc = (h - 1) // 2, (w - 1) // 2
    north = _flat(lambda k, sh: jax.random.bernoulli(k, 0.5, sh), key, (mr, mc))
    i = jnp.arange(mr)[:, None]
    j = jnp.arange(mc)[None, :]
    north = jnp.where(i == 0, False, jnp.where(j == mc - 1, True, north))
    last = (i == 0) & (j == mc - 1)
    rows, cols = _grid_index(shape)
    odd_r = (rows % 2 == 1) & (rows < 2 * mr + 1)
    odd_c = (cols % 2 == 1) & (cols < 2 * mc + 1)
    cell = odd_r & odd_c
    # opening north of maze cell (i, j) is at (2i, 2j + 1); east at (2i + 1, 2j + 2)
    ci = jnp.clip((rows - 1) // 2, 0, mr - 1)
    cj = jnp.clip((cols - 1) // 2, 0, mc - 1)
    up_i = jnp.clip(rows // 2, 0, mr - 1)
    open_n = (rows % 2 == 0) & (rows > 0) & (rows < 2 * mr) & odd_c & north[up_i, cj]
    left_j = jnp.clip(cols // 2 - 1, 0, mc - 1)
    open_e = odd_r & (cols % 2 == 0) & (cols > 0) & (cols < 2 * mc) & ~north[ci, left_j] & ~last[ci, left_j]
    return ~(cell | open_n | open_e)


@functools.partial(jax.jit, static_argnames=("shape", "n", "gap", "vertical"))
def passages(
    key: Array, shape: tuple[int, int], n: int = 3, gap: int = 1, vertical: bool | None = None
) -> Bool[Array, "H W"]:
    """``n`` one-cell walls across the whole map with one gap of ``gap`` cells each.

    The walls sit on the columns (``vertical``; rows otherwise) ``round((i + 1) * W / (n +
    1))``, ``i = 0 .. n - 1``; each gap starts at a uniform offset in ``[1, L - gap - 1]``
    (``L`` the wall's length), so it never touches the border. ``vertical=None`` draws the
    orientation from the key.

    Args:
        key: a JAX PRNG key (draws the gap offsets, and the orientation when ``vertical``
            is ``None``).
        shape: ``(H, W)``, static.
        n: number of walls, static, at least 0.
        gap: width of each wall's gap in cells, static, at least 1.
        vertical: ``True`` for walls on columns, ``False`` for walls on rows, ``None`` to
            draw the orientation from ``key``; static.

    Returns:
        The map, ``(H, W)`` bool, ``True`` = obstacle (the walls).

    Raises:
        ValueError: a shape that is not two integers >= 1, ``n`` < 0 or ``gap`` < 1.

    >>> import jax  # doctest: +SLOW
    >>> occ = passages(jax.random.key(0), (12, 12), n=2, gap=1, vertical=True)
    >>> [int(occ[:, c].sum()) for c in (4, 8)], int(occ.sum())
    ([11, 11], 22)
    """
    h, w = check_shape(shape)
    n = check_count(n, "n")
    gap = check_count(gap, "gap", 1)
    k_o, k_g = jax.random.split(key)
    vert = jax.random.bernoulli(k_o) if vertical is None else jnp.bool_(vertical)
    rows, cols = _grid_index(shape)
    length = jnp.where(vert, h, w)
    across = jnp.where(vert, w, h)
    pos = jnp.round((jnp.arange(n) + 1) * across / (n + 1)).astype(jnp.int32)  # (n,)
    off = jax.random.randint(k_g, (n,), 1, jnp.maximum(length - gap, 2))
    line = jnp.where(vert, cols, rows)[None]  # (1, H, W) coordinate across the walls
    along = jnp.where(vert, rows, cols)[None]  # coordinate along a wall
    on = line == pos[:, None, None]
    in_gap = (along >= off[:, None, None]) & (along < (off + gap)[:, None, None])
    return jnp.any(on & ~in_gap, axis=0)


def clutter(
    key: Array, shape: tuple[int, int], density: Float[ArrayLike, ""] | float = 0.15
) -> Bool[Array, "H W"]:
    """Uniform random obstacles (each cell with probability ``density``).

    The same map as :func:`jaxplan.maps.random_map` with the same arguments.

    Args:
        key: a JAX PRNG key.
        shape: ``(H, W)``, static.
        density: probability of an obstacle per cell, ``()``, in [0, 1]; may be traced.

    Returns:
        The map, ``(H, W)`` bool, ``True`` = obstacle.

    Raises:
        ValueError: a shape that is not two integers >= 1, or a concrete density outside
            [0, 1].
    """
    return random_map(key, shape, density)


GENERATORS = {
    "clutter": clutter,
    "traps": traps,
    "rectangles": rectangles,
    "rooms": rooms,
    "maze": maze,
    "passages": passages,
}
"""Map generators by name, each ``f(key, shape, **params) -> (H, W) bool``; sweeps and
:func:`problem` take these names."""


def mixture(
    key: Array,
    shape: tuple[int, int],
    base: str = "traps",
    density: Float[ArrayLike, ""] | float = 0.05,
    **base_kw: int | bool | Sequence[str] | None,
) -> Bool[Array, "H W"]:
    """The ``base`` generator's map plus clutter of ``density``.

    Args:
        key: a JAX PRNG key (split into the base map's key and the clutter's).
        shape: ``(H, W)``, static.
        base: the name of the base generator in :data:`jaxplan.maps.GENERATORS`, any but
            ``"clutter"``.
        density: probability of an extra obstacle per cell, ``()``, in [0, 1]; may be
            traced.
        **base_kw: keyword arguments of the base generator
            (``GENERATORS[base](key, shape, **base_kw)``), e.g. ``n=4`` for ``"traps"``.

    Returns:
        The map, ``(H, W)`` bool, ``True`` = obstacle: the union of the base map and the
        clutter.

    Raises:
        ValueError: ``base`` not a generator name or ``"clutter"``, a concrete density
            outside [0, 1], or what the base generator refuses.
    """
    if base not in GENERATORS or base == "clutter":
        raise ValueError(f"mixture base must be one of {sorted(set(GENERATORS) - {'clutter'})}, got {base!r}")
    k_base, k_clutter = jax.random.split(key)
    return GENERATORS[base](k_base, shape, **base_kw) | random_map(k_clutter, shape, density)


GENERATORS["mixture"] = mixture


def place(
    key: Array,
    occ: Bool[Array, "H W"],
    min_sep: float = 5.0,
    diagonal: str = "no_corner_cutting",
    goal_at_wall: bool = False,
) -> tuple[Int[Array, "2"], Int[Array, "2"], Bool[Array, ""]]:
    """Start and goal in the largest free component, at least ``min_sep`` apart.

    The start is uniform over the cells of the largest component (ties: the lowest label),
    the goal uniform over its cells at least ``min_sep`` from the start (``goal_at_wall``:
    and with an obstacle among its 4 neighbours inside the map, the case where the
    obstacle's repulsion competes with the goal's attraction); if there are none, the goal
    is the farthest cell of the component and ``ok`` is False (also False on a map without
    free cells). Returns ``(start, goal, ok)``.
    """
    occ = jnp.asarray(occ, bool)
    h, w = occ.shape
    n = h * w
    lab = grid.component_labels(occ, diagonal).reshape(-1)
    sizes = jnp.zeros((n,), jnp.int32).at[jnp.where(lab >= 0, lab, 0)].add((lab >= 0).astype(jnp.int32))
    biggest = jnp.argmax(sizes)
    member = (lab == biggest) & (lab >= 0)
    k_s, k_g = jax.random.split(key)
    s_idx = jnp.argmax(jnp.where(member, jax.random.uniform(k_s, (n,)), -1.0))
    s_rc = jnp.stack([s_idx // w, s_idx % w]).astype(jnp.int32)
    rows, cols = jnp.divmod(jnp.arange(n), w)
    dist = jnp.sqrt(((rows - s_rc[0]) ** 2 + (cols - s_rc[1]) ** 2).astype(jnp.float32))
    far = member & (dist >= min_sep)
    if goal_at_wall:
        pad = jnp.pad(occ, 1, constant_values=False)
        touch = pad[:-2, 1:-1] | pad[2:, 1:-1] | pad[1:-1, :-2] | pad[1:-1, 2:]
        far = far & touch.reshape(-1)
    g_pick = jnp.argmax(jnp.where(far, jax.random.uniform(k_g, (n,)), -1.0))
    g_far = jnp.argmax(jnp.where(member, dist, -1.0))
    ok = jnp.any(far)
    g_idx = jnp.where(ok, g_pick, g_far)
    g_rc = jnp.stack([g_idx // w, g_idx % w]).astype(jnp.int32)
    return s_rc, g_rc, ok & jnp.any(member)


def moving(
    key: Array,
    occ: Bool[Array, "H W"],
    start: Int[Array, "2"],
    n: int = 2,
    min_len: int = 2,
    max_len: int = 5,
    speed: tuple[float, float] | Float[ArrayLike, "2"] = (0.2, 0.8),
    clear: float = 2.0,
) -> tuple[Float[Array, "M 2 2"], Float[Array, "M"]]:
    """``n`` moving obstacles on random straight segments (row or column direction) that
    start on free cells at least ``clear`` cells from ``start``, go back and forth at a speed
    uniform in ``speed`` (cells per time unit). Segment ends are clipped to the map; the
    segments may cross static obstacles (the obstacles are independent of the map).

    Each obstacle's first end is a free cell drawn uniformly among those at least ``clear``
    (Euclidean) from ``start`` (cell ``(0, 0)`` when there are none); its direction is one of
    the 4 axis directions and its length uniform in ``[min_len, max_len]`` cells.

    Args:
        key: a JAX PRNG key.
        occ: the map, ``(H, W)`` bool, ``True`` = obstacle.
        start: the robot's start cell, ``(2,)`` ``(row, col)``.
        n: number of moving obstacles ``M``, static, at least 0.
        min_len: least segment length in cells, static, at least 0.
        max_len: largest segment length in cells, static, at least ``min_len``.
        speed: ``(low, high)`` range of the speeds, ``0 <= low <= high`` (checked when
            concrete).
        clear: least distance in cells from ``start`` to a segment's first end.

    Returns:
        ``(ends, speeds)``: segment ends ``(M, 2, 2)`` float32 ``(row, col)``, the first end
        the obstacle's position at ``t = 0``, and speeds ``(M,)`` float32.

    Raises:
        ValueError: a count or length out of range (naming it), or a concrete ``speed`` that
            is not a range ``0 <= low <= high``.
    """
    n = check_count(n, "n")
    min_len = check_count(min_len, "min_len")
    max_len = check_count(max_len, "max_len", min_len)
    if not grid.is_traced(speed) and not 0.0 <= float(speed[0]) <= float(speed[1]):
        raise ValueError(f"speed must be a range (low, high) with 0 <= low <= high, got {speed!r}")
    occ = jnp.asarray(occ, bool)
    h, w = occ.shape
    k_cell, k_dir, k_len, k_speed = jax.random.split(key, 4)
    rows, cols = jnp.divmod(jnp.arange(h * w), w)
    d = jnp.sqrt(((rows - start[0]) ** 2 + (cols - start[1]) ** 2).astype(jnp.float32))
    eligible = ~occ.reshape(-1) & (d >= clear)
    scores = jnp.where(eligible[None], _flat(jax.random.uniform, k_cell, (n, h * w)), -1.0)
    idx = jnp.argmax(scores, axis=1)
    a = jnp.stack([idx // w, idx % w], axis=1).astype(jnp.float32)
    dirs = jnp.array([[-1, 0], [0, 1], [1, 0], [0, -1]], jnp.float32)[jax.random.randint(k_dir, (n,), 0, 4)]
    length = jax.random.randint(k_len, (n,), min_len, max_len + 1).astype(jnp.float32)
    b = jnp.clip(a + dirs * length[:, None], 0.0, jnp.array([h - 1, w - 1], jnp.float32))
    v = jax.random.uniform(k_speed, (n,), minval=speed[0], maxval=speed[1])
    return jnp.stack([a, b], axis=1), v


def problem(
    key: Array,
    shape: tuple[int, int],
    generator: str = "traps",
    params: dict | None = None,
    *,
    min_sep: float = 5.0,
    n_moving: int = 0,
    diagonal: str = "no_corner_cutting",
    goal_at_wall: bool = False,
) -> Problem:
    """One generated problem: a map, a start and a goal, and moving obstacles.

    Keyed and jittable; ``jax.vmap`` over split keys gives a batch.

    Args:
        key: a JAX PRNG key (split into the map's, the placement's and the moving
            obstacles' keys).
        shape: ``(H, W)``, static.
        generator: a name of :data:`GENERATORS` (``traps``, ``rooms``, ``maze``, ...).
        params: the generator's keyword arguments, ``GENERATORS[generator](key, shape, **params)``.
        min_sep: least start-goal distance in cells (:func:`place`).
        n_moving: number of moving obstacles (:func:`moving`), static.
        diagonal: the diagonal rule under which start and goal must be connected.
        goal_at_wall: put the goal on a free cell next to an obstacle (:func:`place`).

    Returns:
        A :class:`Problem`: ``occ`` ``(H, W)`` bool, ``start`` and ``goal`` ``(2,)`` int32,
        ``ok`` ``()`` bool (a connected placement was found), the moving obstacles' segment
        ends ``(n_moving, 2, 2)`` and speeds ``(n_moving,)``.

    >>> import jax  # doctest: +SLOW
    >>> batch = jax.vmap(lambda k: problem(k, (16, 16), "rooms", {"room": 5}))(jax.random.split(jax.random.key(0), 4))
    >>> batch.occ.shape, batch.ok.tolist()
    ((4, 16, 16), [True, True, True, True])
    """
    if generator not in GENERATORS:
        raise ValueError(f"generator must be one of {sorted(GENERATORS)}, got {generator!r}")
    shape = check_shape(shape, min_cells=2, need="a start and a distinct goal")
    n_moving = check_count(n_moving, "n_moving")
    k_map, k_place, k_move = jax.random.split(key, 3)
    occ = GENERATORS[generator](k_map, shape, **(params or {}))
    start, goal, ok = place(k_place, occ, min_sep, diagonal, goal_at_wall)
    ends, speed = moving(k_move, occ, start, n_moving)
    return Problem(occ, start, goal, ok, ends, speed)


__all__ = [
    "GENERATORS",
    "SHAPES",
    "Problem",
    "clutter",
    "maze",
    "mixture",
    "moving",
    "passages",
    "place",
    "problem",
    "rectangles",
    "rooms",
    "trap_mask",
    "traps",
]
