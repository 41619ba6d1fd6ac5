"""The world both baselines move in and how a run is measured: the fusion's moving obstacles,
its collision rule, the stall rule and the metrics of a recorded run (the model is
described in :mod:`jaxplan.baselines`)."""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jaxtyping import Array, Bool, Float, Int

from jaxplan import apf, grid
from jaxplan import path as jpath
from jaxplan._checks import is_traced, ranges_valid
from jaxplan._f32 import gap_square, menger, mul, norm
from jaxplan.search import SearchConfig, search_config, search_core
from jaxplan.status import Status


def clock(steps: Int[Array, ""], dt: Float[Array, ""]) -> Float[Array, ""]:
    """The time of step ``steps``: ``steps * dt`` (no running sum, so any step's time is exact
    to one rounding and the metrics recompute it)."""
    return mul(steps.astype(jnp.float32), dt)


def hits(occ: Bool[Array, "H W"], q: Float[Array, "2"], t, moving_ends, moving_speed) -> Bool[Array, ""]:
    """Whether ``q`` collides at time ``t`` (see the module docstring)."""
    cell = grid.cell_of(q)
    h, w = occ.shape
    inside = grid.in_bounds(cell, occ.shape)
    hit = ~inside | occ[jnp.clip(cell[0], 0, h - 1), jnp.clip(cell[1], 0, w - 1)]
    if moving_ends.shape[0]:
        pos = apf.moving_positions(moving_ends, moving_speed, t)
        hit = hit | jnp.any(jnp.all(jnp.abs(q[None] - pos) <= 0.5, axis=-1))
    return hit


def moving_mask(shape: tuple[int, int], moving_ends, moving_speed, t, margin, horizon) -> Bool[Array, "H W"]:
    """Cells whose centre lies within ``margin + speed * horizon`` of a moving obstacle's
    square at time ``t`` (:func:`jaxplan.grid.square_distance`; margin 0 marks exactly the
    cells whose centre is on or inside a square)."""
    if not moving_ends.shape[0]:
        return jnp.zeros(shape, bool)
    pos = apf.moving_positions(moving_ends, moving_speed, t)  # (M, 2)
    reach = jnp.asarray(margin, jnp.float32) + mul(moving_speed, horizon)  # (M,)

    # grid.square_distance of every cell centre, its two rounded squares computed per row and
    # per column (they depend on one axis each) and added per cell: the same bits
    def squares(n: int, c):  # (M, n): the axis's term for the centres 0 .. n - 1
        return gap_square(jnp.arange(n, dtype=jnp.float32)[None, :] - c[:, None])

    # the per-axis squares made once, then one pass over the map per obstacle (a loop: fused
    # into one (M, H, W) loop, XLA would redo the positions and the squares for every cell)
    rows, cols = squares(shape[0], pos[:, 0]), squares(shape[1], pos[:, 1])

    def one(m, marked):
        return marked | (jnp.sqrt(rows[m][:, None] + cols[m][None, :]) <= reach[m])

    return jax.lax.fori_loop(0, moving_ends.shape[0], one, jnp.zeros(shape, bool))


def cells_marked(cells: Int[Array, "P 2"], moving_ends, moving_speed, t, margin, horizon) -> Bool[Array, "P"]:
    """:func:`moving_mask` at the given cells only, ``(P,)`` (a path's check, without the map)."""
    if not moving_ends.shape[0]:
        return jnp.zeros(cells.shape[:1], bool)
    pos = apf.moving_positions(moving_ends, moving_speed, t)
    reach = jnp.asarray(margin, jnp.float32) + mul(moving_speed, horizon)
    d = grid.square_distance(cells.astype(jnp.float32)[:, None, :], pos[None])  # (P, M)
    return jnp.any(d <= reach[None], axis=-1)


def stalled(ring, q, steps, window: int, ratio, step) -> Bool[Array, ""]:
    """The rollouts' stall rule: at least ``window`` steps taken and less than
    ``ratio * window * step`` travelled (net) over the last ``window``, the position
    ``window`` steps back read from the run's ring (:func:`ring_of`, :func:`ring_moved`)."""
    back = ring[(steps + 1) % (window + 1)]  # row steps - window (steps >= window)
    d = q - back
    return (steps >= window) & (norm(d[0], d[1]) < mul(ratio, mul(jnp.float32(window), step)))


def ring_of(q0: Float[Array, "2"], window: int) -> Float[Array, "W 2"]:
    """The last ``window + 1`` recorded positions, row ``s`` of the record at ``s % (window +
    1)``; the start fills it. A ring, not the record itself: a loop that reads the buffer it
    writes copies it at every step, and the ring is small."""
    return jnp.broadcast_to(q0, (window + 1, 2))


def ring_moved(ring, steps, q, move) -> Float[Array, "W 2"]:
    """The ring with record row ``steps`` set to ``q`` where ``move``."""
    i = steps % ring.shape[0]
    return ring.at[i].set(jnp.where(move, q, ring[i]))


def recorded(traj: Float[Array, "R 2"], steps: Int[Array, ""], q: Float[Array, "2"]) -> Float[Array, "R 2"]:
    """The record with row ``min(steps, R - 1)`` set to ``q``: one row written, nothing of
    the record read (so the loop that carries it writes in place; under ``vmap`` a scatter of
    one row per lane). A lane that does not move writes its position one row past its last (a
    row :func:`tracked` never reads, and the next move overwrites)."""
    return traj.at[jnp.minimum(steps, traj.shape[0] - 1)].set(q)


def end_status(hit, reached, stall) -> Int[Array, ""]:
    """Collision before goal before stall before the step cap (the rollouts' order)."""
    return jnp.where(
        hit,
        Status.COLLISION,
        jnp.where(reached, Status.OK, jnp.where(stall, Status.STALLED, Status.OUT_OF_STEPS)),
    ).astype(jnp.int32)


class Track(NamedTuple):
    """A run's metrics, accumulated as it moves (:func:`track_start`, :func:`track_move`):
    what :func:`jaxplan.metrics.path_metrics` and the clearances compute from the record,
    without a record."""

    prev: Array  # (2,) float32: the position before the run's current one
    has_heading: Array  # () bool: a segment longer than 1e-6 seen
    heading: Array  # () float32: its heading
    length: Array  # () float32
    total_turn: Array  # () float32
    n_turns: Array  # () int32
    max_curvature: Array  # () float32
    clear_static: Array  # () float32: capped at clear_cap
    clear_moving: Array  # () float32


class Wall(NamedTuple):
    """The padded maps a run's clearances read, made once before its loop (:func:`wall_of`)."""

    walled: Array  # the map with a wall border of `pad` cells (walled)
    pad: int
    window: tuple  # path.capped_window of `walled` for the clearance cap


def wall_of(occ, clear_cap: float) -> Wall:
    """:class:`Wall` of a map for the clearance cap ``clear_cap``: the map padded with obstacles
    by ``ceil(clear_cap) + 1`` cells (a border that counts as walls for the clearance)."""
    pad = int(math.ceil(clear_cap)) + 1
    w = jnp.pad(occ, pad, constant_values=True)
    return Wall(w, pad, jpath.capped_window(w, clear_cap))


def _clearances(wall: Wall, q, t, moving_ends, moving_speed, clear_cap):
    """The static clearance (capped) and the moving one of position ``q`` at time ``t``."""
    c_s = jpath.capped_clearance(wall.window, q + jnp.float32(wall.pad), clear_cap)
    if moving_ends.shape[0]:
        pos = apf.moving_positions(moving_ends, moving_speed, t)
        c_m = jnp.min(grid.square_distance(q[None, :], pos))
    else:
        c_m = jnp.float32(jnp.inf)
    return c_s, c_m


def track_start(wall, q0, dt, moving_ends, moving_speed, *, clear_cap: float) -> Track:
    """The metrics of a run at its start (the record's row 0); ``wall``: :func:`wall_of`."""
    c_s, c_m = _clearances(wall, q0, clock(jnp.int32(0), dt), moving_ends, moving_speed, clear_cap)
    z = jnp.float32(0.0)
    return Track(q0, jnp.bool_(False), z, z, z, jnp.int32(0), z, c_s, c_m)


def track_move(
    tr: Track, wall, q, q1, move, steps, dt, moving_ends, moving_speed, *, turn_tol: float, clear_cap: float
) -> Track:
    """The metrics with record row ``steps + 1`` (position ``q1``, after row ``steps`` at the
    run's current position ``q``) added where ``move``: the segment's length
    (:func:`jaxplan._f32.norm`) and heading change (as :func:`jaxplan.metrics.path_metrics`
    counts them), the curvature at ``q`` (from row 1 on), the clearances of ``q1`` at its time;
    ``wall``: :func:`wall_of`."""
    d = q1 - q
    seg = norm(d[0], d[1])
    moving = seg > 1e-6
    a = jnp.arctan2(d[1], d[0])
    dth = jnp.abs(jnp.arctan2(jnp.sin(a - tr.heading), jnp.cos(a - tr.heading)))
    turn = jnp.where(moving & tr.has_heading, dth, 0.0)
    k = jnp.where(
        steps >= 1,
        menger(tr.prev[0], tr.prev[1], q[0], q[1], q1[0], q1[1]),
        jnp.float32(0.0),
    )
    c_s, c_m = _clearances(wall, q1, clock(steps + 1, dt), moving_ends, moving_speed, clear_cap)
    new = Track(
        prev=q,
        has_heading=tr.has_heading | moving,
        heading=jnp.where(moving, a, tr.heading),
        length=tr.length + seg,
        total_turn=tr.total_turn + turn,
        n_turns=tr.n_turns + (turn > turn_tol).astype(jnp.int32),
        max_curvature=jnp.maximum(tr.max_curvature, k),
        clear_static=jnp.minimum(tr.clear_static, c_s),
        clear_moving=jnp.minimum(tr.clear_moving, c_m),
    )
    return jax.tree.map(lambda x, y: jnp.where(move, x, y), new, tr)


def tracked(tr: Track, traj, final, steps, status, subgoal, *, record: bool) -> apf.Rollout:
    """The :class:`jaxplan.apf.Rollout` of a run from its metrics (:class:`Track`), its final
    position and, with ``record``, its record (rows ``0 .. steps``; the rows after repeat the
    last)."""
    n = steps + 1
    return apf.Rollout(
        traj=jpath.fill_tail(traj, n) if record else final[None],
        n_points=n if record else jnp.int32(1),
        steps=steps,
        status=status,
        final=final,
        length=tr.length,
        turn_angle=tr.total_turn,
        n_turns=tr.n_turns,
        max_curvature=tr.max_curvature,
        min_clear_static=tr.clear_static,
        min_clear_moving=tr.clear_moving,
        subgoal=subgoal,
    )


def check_config(config, counts: dict[str, int]) -> None:
    """A baseline config's checks: its search options (:func:`search_of`), each count of
    ``counts`` (name -> least value) a whole number, ``clear_cap > 0``; ``ValueError`` naming
    the field as ``ReplanConfig.k`` / ``DWAConfig.k``."""
    search_of(config)
    kind = type(config).__name__
    for name, low in counts.items():
        v = getattr(config, name)
        if int(v) != v or v < low:
            raise ValueError(f"{kind}.{name} must be an integer >= {low}, got {v!r}")
    if not config.clear_cap > 0:
        raise ValueError(f"{kind}.clear_cap must be > 0, got {config.clear_cap!r}")


def search_of(config) -> SearchConfig:
    """A baseline config's A* options (``heuristic``, ``diagonal``, ``max_path``, ``backend``)
    as a checked :class:`~jaxplan.search.SearchConfig`."""
    return search_config(
        heuristic=config.heuristic, diagonal=config.diagonal, max_path=config.max_path, backend=config.backend
    )


def as_params(cls, params=None, **overrides):
    """``params`` (default ``cls()`` with ``overrides``) with every field a float32 array."""
    base = cls()._replace(**overrides) if params is None else params
    return cls(*(jnp.asarray(v, jnp.float32) for v in base))


def check_cells(occ, start, goal, moving_ends, moving_speed, robot_radius: float, cost=None) -> None:
    """The concrete door's checks of a problem: the moving obstacles' ranges
    (:func:`jaxplan.apf.check_moving`), the map (and its cell costs, whose lethal cells are
    obstacles), and start and goal free cells of the map inflated by ``robot_radius``; traced
    inputs are left to the run's status."""
    if moving_ends is not None and not grid.is_traced(moving_ends, moving_speed):
        apf.check_moving(moving_ends, moving_speed)
    if grid.is_traced(occ, start, goal, cost):
        return
    occ_np = grid.as_occupancy(occ)
    if cost is not None:
        occ_np = grid.with_lethal(occ_np, cost)
    used = grid.inflate_checked(occ_np, robot_radius, "robot_radius") if robot_radius >= 1 else occ_np
    grid.check_cell(used, start, "start")
    grid.check_cell(used, goal, "goal")


class Setup(NamedTuple):
    """One problem as both runs take it."""

    occ: Array  # (H, W) bool: the map inflated by the robot radius
    start: Array  # (2,) int32
    goal: Array  # (2,) int32
    moving_ends: Array  # (M, 2, 2) float32
    moving_speed: Array  # (M,) float32
    params: NamedTuple  # float32 fields
    search: SearchConfig  # the A* options, path capacity resolved for the map
    valid: Array  # () bool: parameters in range and moving obstacles finite (speeds >= 0)
    first: NamedTuple  # the A* on the (inflated) static map
    status: Array  # () int32: the first A*'s status, INVALID_INPUT where not valid
    cost: Array | None  # (H, W) float32: the cell costs as the searches read them, or None


def setup(occ, start, goal, params, moving_ends, moving_speed, ranges, config, cost=None) -> Setup:
    """Inputs as arrays, the map inflated, the lane's validity and the first A* (static map;
    on a cost map its lethal cells are obstacles and the searches run on its costs)."""
    occ = jnp.asarray(occ, bool)
    costs = None if cost is None else grid.cost_inputs(occ, cost)
    occ = grid.inflate(occ if costs is None else costs.obstacles, config.robot_radius)
    cost = None if costs is None else costs.cost
    start = jnp.asarray(start, jnp.int32)
    goal = jnp.asarray(goal, jnp.int32)
    me = jnp.asarray(moving_ends, jnp.float32)
    ms = jnp.asarray(moving_speed, jnp.float32)
    par = as_params(type(params), params)
    scfg = search_of(config)
    scfg = scfg._replace(max_path=scfg.path_capacity(occ.shape))
    valid = ranges_valid(ranges, par)
    if me.shape[0]:  # the fusion's ranges (apf.check_moving at the concrete door)
        ends_ok, speed_ok = apf.moving_valid(me, ms)
        valid = valid & ends_ok & speed_ok
    if costs is not None:
        valid = valid & costs.valid
    first = search_core(occ, start, goal, w=par.w, cost=cost, config=scfg)
    status = jnp.where(valid, first.status, Status.INVALID_INPUT).astype(jnp.int32)
    return Setup(occ, start, goal, me, ms, par, scfg, valid, first, status, cost)


def door(rollout, jitted, occ, start, goal, params, moving_ends, moving_speed, config, cost=None):
    """A public entry point's call after its checks: traced inputs trace ``rollout`` into
    the caller's program, concrete ones run the one compiled program ``jitted``."""
    me, ms = apf.no_moving(moving_ends, moving_speed)
    args = (jnp.asarray(occ, bool), jnp.asarray(start, jnp.int32), jnp.asarray(goal, jnp.int32))
    par = as_params(type(params), params)
    cost = None if cost is None else jnp.asarray(cost, jnp.float32)
    run = rollout if is_traced((args, par, me, ms, cost)) else jitted
    return run(*args, par, me, ms, config=config, cost=cost)
