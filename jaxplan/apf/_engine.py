"""The APF rollout engine: one step function for a single run and for batches of any size.

What a rollout is. The robot starts at ``start`` and moves a fixed step ``step_apf`` along
the unit vector of the resultant force ``F = -grad U`` (:mod:`jaxplan.apf`); the
clock advances ``dt = step_apf / robot_speed`` per step (robot speed 1 cell per time unit by
default; moving obstacles' speeds are in the same unit). Each visited position ``q_n`` is
checked before the robot moves on, and the run ends with a status (:class:`jaxplan.Status`):

* ``COLLISION``: ``q_n`` is in a static obstacle cell, outside the map, or inside (or on)
  the square of a moving obstacle (checked first);
* ``OK``: ``q_n`` is within ``goal_tol`` of the goal;
* ``STALLED``: ``n >= stall_window`` and ``|q_n - q_(n - stall_window)|`` is below
  ``stall_ratio * stall_window * step_apf`` (oscillation or a local minimum; a zero force
  gives a zero step and stalls too);
* ``OUT_OF_STEPS``: ``n = max_steps`` and none of the above;
* ``INVALID_INPUT``: a parameter outside its range (:func:`jaxplan.apf.check_params`)
  or a start / goal that is not a finite point of the map (step 0, nothing else computed).

With trajectory points (the fusion, eq. 25 as read in :mod:`jaxplan.hybrid`) the current
sub-goal index is advanced at each position to the first point not yet passed that lies at
least ``rho0_tra`` from the robot (the last point if none).

JAX adaptation. Everything runs on an explicit *lane* axis (the minor axis of every array):
:func:`run_batch` advances ``L`` problems side by side, and a single rollout is the same
code with ``L = 1``. The single-run functions are ``jax.custom_batching.custom_vmap``
functions whose batching rule calls :func:`run_batch`, so ``jax.jit(jax.vmap(rollout))``
(and nested ``vmap`` over maps x parameters, whose axes fold into one problem axis) runs
this engine instead of a ``vmap`` of a ``while_loop``. A problem replayed alone reproduces
its row of a batch bit for bit, for any lane count (tests): each lane's arithmetic is
element-wise over lanes, every sum over window cells runs in a fixed order (no XLA reduction,
whose order depends on the shape), and every product that feeds an add is rounded on its own
(:func:`jaxplan.grid.rounded`), because XLA fuses differently for different lane counts and a
multiply-add contracted in one fusion and not in another changes the last bit.

Backends. :func:`run_batch` packs the problems (window words, problem rows, in the order of
:mod:`jaxplan.native.layout`) the same way for both backends of ``config.backend`` and then
runs either the XLA loop below (``"jax"``) or the native C++ kernel on the packed arrays
(``"native"``, ``apf/_native.py``: problems independent on the CPU threads; ``"auto"``
picks it on a CPU when installed, :mod:`jaxplan.backend`). Both give the same bits: the
rounding that makes a problem's bits independent of the lane count (every product that
feeds an add, and every square root a division reads, rounded on its own: XLA would
otherwise contract multiply-adds and turn ``a / sqrt(b)`` into ``a * rsqrt(b)``) is also
plain IEEE float32 arithmetic, which the kernel does operation for operation, and the
turning angle uses one arctan2 of basic operations (:func:`turn_atan2`), not XLA's or the C
library's. Everything about lanes, refill and compaction below is the JAX loop's.

Per lane-step the work is independent of the map size:

* the obstacle flags of the window cells that can lie within ``rho0_max`` of the robot's
  cell (:func:`window_cells`: 37 of the 7 x 7 window for ``rho0_max = 2``) are packed into
  32-bit words once per map, so a step reads its window with one gather (not a
  ``dynamic_slice`` of the map); cells outside the map count as obstacles with
  ``config.border = "wall"`` (default);
* the force is the closed form of ``-grad U`` (eq. 16, 18, 23, 24 and the fusion term): per
  window cell a few multiply-adds, a square root and a division (about 1,000 floating-point
  operations per step), all cells folded into three sums in one pass; the tests hold it
  against ``jax.grad`` of the potentials;
* the stall test reads ``q_(n - stall_window)`` from a per-lane ring buffer of
  ``stall_window`` positions (written in place, one slot per step; a regression test checks
  the compiled loop copies no buffer);
* the metrics (length, turning angle and turns, max curvature, static and moving clearance)
  are updated at every step, so the trajectory itself is stored only when asked
  (``config.record``: ``"full"``, ``"every_k"`` or ``"none"``).

Stragglers. Rollouts of one batch end after very different step counts (tens to the cap).
Lanes that finish take the next problem of the batch (lane refill, every
``config.refill_every`` steps): the loop runs about ``sum(steps) / L`` iterations instead of
``max(steps)``. Once the queue is empty and at most a quarter of the lanes are still
running, they move to a state of ``L / 4`` lanes (again down to ``COMPACT_MIN_LANES``), so the
last, longest problems do not keep every lane stepping (``BatchStats`` counts the lane-steps:
96 % of them do work on 4096 maps of 20 x 20, 89 % without this). Problems point into tables of maps and trajectory points (``map_id``,
``traj_id``), so a sweep of many parameter combinations over few maps stores each map (and
each trajectory) once.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax
from jax.custom_batching import custom_vmap
from jaxtyping import Array, Bool, Float, Int

from jaxplan import backend as _backend
from jaxplan._f32 import menger, mul, square_gap, turn_atan2
from jaxplan._f32 import sqrt as f32_sqrt
from jaxplan.apf import _native as apf_native
from jaxplan.apf._params import (
    APFConfig,
    APFParams,
    Rollout,
    as_f32,
    moving_valid,
    params_valid,
    record_rows,
)
from jaxplan.apf._potentials import triangle_wave
from jaxplan.native import layout
from jaxplan.status import Status

_BIG = np.float32(3.0e38)
MIN_LANES = 1
"""The fewest lanes the engine runs."""
COMPACT_MIN_LANES = 16
"""The tail of a batch runs on a quarter of the lanes, then a quarter of that, down to this many."""
PROBLEMS_PER_LANE = 4
"""With ``APFConfig.lanes = None`` the engine runs about ``N / PROBLEMS_PER_LANE`` lanes."""
MAX_LANES = 4096
"""The most lanes ``APFConfig.lanes = None`` chooses."""


class Problems(NamedTuple):
    """A batch of rollout problems (leading axis ``N``), pointing into map / trajectory tables."""

    map_id: Int[Array, "N"]  # (N,), int32: row of the map table
    traj_id: Int[Array, "N"]  # (N,), int32: row of the trajectory table (fusion; else 0)
    n_traj: Int[Array, "N"]  # (N,), int32: valid trajectory points (fusion; else 0)
    start: Float[Array, "N 2"]  # (N, 2), float32: (row, col)
    goal: Float[Array, "N 2"]  # (N, 2), float32
    params: APFParams  # each field (N,), float32
    moving_ends: Float[Array, "N M 2 2"]  # (N, M, 2, 2), float32: segment endpoints
    moving_speed: Float[Array, "N M"]  # (N, M), float32: cells per time unit


class BatchStats(NamedTuple):
    """Loop counters of one :func:`run_batch` call."""

    slots: Int[Array, ""]  # (), int32: lane-steps run (every lane of every step, idle ones too)
    lanes: int  # L at the start (the tail runs on fewer, see COMPACT_MIN_LANES); 1 on the native
    #   backend, where every problem runs alone (slots = useful)
    useful: Int[Array, ""]  # (), int32: lane-steps that checked a position of a problem


# --------------------------------------------------------------------------------------
# Packed windows
# --------------------------------------------------------------------------------------


@functools.cache
def window_cells(rho0_max: float) -> tuple[tuple[int, int], ...]:
    """Offsets ``(dr, dc)`` of the cells that can lie within ``rho0_max`` of a robot in the
    centre cell, the centre first.

    A robot in cell ``c`` is at most 0.5 from its centre per axis, so the square of cell
    ``c + (dr, dc)`` is at least ``sqrt(max(|dr| - 1, 0)^2 + max(|dc| - 1, 0)^2)`` away; the
    cells where that bound exceeds ``rho0_max`` never repel and are left out (for
    ``rho0_max = 2``: 37 of the 7 x 7 window). Distances up to ``rho0_max`` are exact.

    >>> len(window_cells(2.0)), window_cells(2.0)[0]
    (37, (0, 0))
    """
    k = int(np.ceil(rho0_max)) + 1
    keep = [
        (dr, dc)
        for dr in range(-k, k + 1)
        for dc in range(-k, k + 1)
        if max(abs(dr) - 1, 0) ** 2 + max(abs(dc) - 1, 0) ** 2 <= rho0_max**2
    ]
    keep.remove((0, 0))
    return ((0, 0), *keep)


def n_words(n_cells: int) -> int:
    """32-bit words per map cell for a window of ``n_cells`` cells."""
    return -(-n_cells // 32)


def pack_windows(occ: Bool[Array, "H W"], cells, outside: bool = False) -> Int[Array, "HW n"]:
    """Obstacle flags of the window ``cells`` around every map cell, packed in uint32 words.

    Bit ``b % 32`` of word ``b // 32`` of map cell ``(r, c)`` is ``occ[r + dr, c + dc]`` for
    ``(dr, dc) = cells[b]`` (``outside`` beyond the map: True makes the border a wall). Rows
    are flat cell indices ``r * W + c`` (:func:`jaxplan.grid.to_flat` order).

    >>> import jax.numpy as jnp
    >>> occ = jnp.zeros((3, 3), bool).at[0, 1].set(True)
    >>> words = pack_windows(occ, ((0, 0), (-1, 0), (0, 1)))  # centre, above, right
    >>> [int(w) for w in words[:, 0]]  # cell (0, 1) itself; (1, 1) sees it above; (0, 0) to its right
    [4, 1, 0, 0, 2, 0, 0, 0, 0]
    """
    occ = jnp.asarray(occ, bool)
    h, w = occ.shape
    k = max(max(abs(dr), abs(dc)) for dr, dc in cells)
    pad = jnp.pad(occ, k, constant_values=outside)
    words = [jnp.zeros((h, w), jnp.uint32) for _ in range(n_words(len(cells)))]
    for b, (dr, dc) in enumerate(cells):
        bit = pad[k + dr : k + dr + h, k + dc : k + dc + w].astype(jnp.uint32) << jnp.uint32(b % 32)
        words[b // 32] = words[b // 32] | bit
    return jnp.stack(words, axis=-1).reshape(h * w, -1)


# --------------------------------------------------------------------------------------
# The force and the checks at a position (closed form of -grad U), on lane arrays
# --------------------------------------------------------------------------------------


class _Here(NamedTuple):
    """What a lane sees at its current position."""

    force_r: Array  # (L,) resultant force, row component
    force_c: Array  # (L,) column component
    hit: Array  # (L,) bool: in a static obstacle, outside the map, or in a moving square
    clr_s: Array  # (L,) min distance to a static square (capped at rho0_max)
    clr_m: Array  # (L,) min distance to a moving square (inf if none)


def _fold_rows(x):
    """Row-by-row (fixed order) sums of channels 0-2 and min of channel 3 of ``x (S, 4, L)``.

    XLA's reductions pick their order from the shape, so a problem would not get the same
    bits alone and in a batch; and one stacked array folded in one pass lets XLA fuse every
    per-cell term into that pass instead of writing each ``(S, L)`` intermediate to memory.
    """
    acc = x[0, :3]
    low = x[0, 3]
    for i in range(1, x.shape[0]):
        acc = acc + x[i, :3]
        low = jnp.minimum(low, x[i, 3])
    return acc[0], acc[1], acc[2], low


def _cell_terms(on, g_r, g_c, d2, rho0, inv_rho, eps2):
    """Per-square pieces of the repulsive force (sum mode), ``(S, 3, L)``: ``inv / d^3 * gap``
    (row, column) over unclamped squares within ``rho0`` and ``inv^2`` over squares within
    ``rho0``, ``inv = 1/d - 1/rho0``, ``d`` clamped at eps. The repulsive force is
    ``k_rep * (s * A - 0.5 * B * grad s)`` with ``A``, ``B`` their sums and ``s`` the eq. 21
    factor (1 for eq. 17)."""
    d = f32_sqrt(jnp.maximum(d2, eps2))
    r = 1.0 / d
    inv = r - inv_rho
    within = on & (d <= rho0)
    c = jnp.where(within & (d2 > eps2), inv * r * r * r, 0.0)
    return jnp.stack([mul(c, g_r), mul(c, g_c), jnp.where(within, mul(inv, inv), 0.0)], axis=1)


def _nearest(on, g_r, g_c, d2, rho0, inv_rho, eps2):
    """``(A_r, A_c, B)`` of the nearest square only; like ``jax.grad`` of a min, tied squares
    share the gradient equally."""
    m = jnp.maximum(d2, eps2)
    m_min = jnp.min(jnp.where(on, m, _BIG), axis=0)
    tie = on & (m == m_min[None])
    cnt = jnp.sum(tie.astype(jnp.float32), axis=0)
    live = tie & (d2 > eps2)
    s_r, s_c, _, _ = _fold_rows(
        jnp.stack([jnp.where(live, g_r, 0.0), jnp.where(live, g_c, 0.0), jnp.zeros_like(g_r), d2], axis=1)
    )
    any_on = cnt > 0
    d = f32_sqrt(jnp.where(any_on, m_min, 1.0))
    r = 1.0 / d
    inv = r - inv_rho
    within = any_on & (d <= rho0)
    c = jnp.where(within, inv * r * r * r / jnp.where(any_on, cnt, 1.0), 0.0)
    return mul(c, s_r), mul(c, s_c), jnp.where(within, mul(inv, inv), 0.0)


def _window_flags(words, cells):
    """``(S, L)`` obstacle flags of the window cells from the lanes' packed words ``(n, L)``
    (static shifts per word; no gather)."""
    parts = []
    for w in range(words.shape[0]):
        shift = (np.arange(32 * w, min(32 * (w + 1), len(cells))) % 32).astype(np.uint32)[:, None]
        parts.append(((words[w][None] >> shift) & jnp.uint32(1)) == jnp.uint32(1))
    return jnp.concatenate(parts, axis=0)


def _here(q_r, q_c, t, words, cell_r, cell_c, inside, goal, mov, par: APFParams, traj_pt, final, cfg):
    """Force and checks at ``q`` for every lane (closed form of ``-grad total_potential``).

    ``words``: ``(n_words, L)`` packed window flags around the lane's clipped cell
    ``(cell_r, cell_c)``; ``mov``: per moving obstacle ``(a_r, a_c, b_r, b_c, speed)``;
    ``traj_pt``: ``(r, c)`` of the current trajectory point or None (plain APF); ``final``:
    whether the sub-goal is the last point.
    """
    cells = window_cells(cfg.rho0_max)
    off = np.asarray(cells, np.float32)
    eps2 = par.eps * par.eps
    inv_rho = 1.0 / par.rho0
    rep = (par.rho0, inv_rho, eps2)
    on = _window_flags(words, cells)  # (S, L)
    g_r = square_gap((q_r - cell_r.astype(jnp.float32))[None] - off[:, :1])
    g_c = square_gap((q_c - cell_c.astype(jnp.float32))[None] - off[:, 1:])
    # squares rounded before the add (no fused multiply-add): XLA fuses differently for
    # different lane counts, and a contracted sum would change the bits
    d2 = mul(g_r, g_r) + mul(g_c, g_c)
    hit = ~inside | on[0]
    clr_m = jnp.full_like(q_r, jnp.inf)
    if mov:
        a = jnp.stack([jnp.stack(o[:2], -1) for o in mov])  # (M, L, 2)
        b = jnp.stack([jnp.stack(o[2:4], -1) for o in mov])
        pos = triangle_wave(a, b, jnp.stack([o[4] for o in mov]), t[None])
        x_r = q_r[None] - pos[..., 0]
        x_c = q_c[None] - pos[..., 1]
        m_r = square_gap(x_r)
        m_c = square_gap(x_c)
        m2 = mul(m_r, m_r) + mul(m_c, m_c)
        clr_m = jnp.min(jnp.sqrt(m2), axis=0)
        hit = hit | jnp.any((jnp.abs(x_r) <= 0.5) & (jnp.abs(x_c) <= 0.5), axis=0)
        m_on = jnp.ones(m2.shape, bool)
    static_min = jnp.where(on, d2, _BIG)[:, None]
    if cfg.repulsion == "sum":
        rows = jnp.concatenate([_cell_terms(on, g_r, g_c, d2, *rep), static_min], axis=1)  # (S, 4, L)
        if mov:
            big = jnp.full((m2.shape[0], 1) + m2.shape[1:], _BIG)
            rows = jnp.concatenate(
                [rows, jnp.concatenate([_cell_terms(m_on, m_r, m_c, m2, *rep), big], 1)], 0
            )
        a_r, a_c, b, m_static = _fold_rows(rows)
    else:
        a_r, a_c, b = _nearest(on, g_r, g_c, d2, *rep)
        m_static = jnp.min(static_min[:, 0], axis=0)
        if mov:
            n_r, n_c, n_b = _nearest(m_on, m_r, m_c, m2, *rep)
            a_r, a_c, b = a_r + n_r, a_c + n_c, b + n_b
    clr_s = jnp.minimum(jnp.sqrt(m_static), jnp.float32(cfg.rho0_max))

    def dist_and_grad(tr, tc):
        """Clamped distance to a point and its gradient (0 where clamped)."""
        v_r = q_r - tr
        v_c = q_c - tc
        n2 = mul(v_r, v_r) + mul(v_c, v_c)
        d = f32_sqrt(jnp.maximum(n2, eps2))
        live = n2 > eps2
        return d, jnp.where(live, v_r / d, 0.0), jnp.where(live, v_c / d, 0.0), n2

    d_goal, gd_r, gd_c, _ = dist_and_grad(goal[0], goal[1])
    if cfg.improved:
        if traj_pt is not None and cfg.rep_goal == "subgoal":
            d_rep, gq_r, gq_c, _ = dist_and_grad(traj_pt[0], traj_pt[1])
        else:
            d_rep, gq_r, gq_c = d_goal, gd_r, gd_c
        s = f32_sqrt(d_rep)
        half_b = 0.5 * b * (0.5 / s)  # 0.5 * B * d(sqrt d_rep)/d(d_rep)
        f_r = mul(par.k_rep, mul(s, a_r) - mul(half_b, gq_r))
        f_c = mul(par.k_rep, mul(s, a_c) - mul(half_b, gq_c))
    else:
        f_r = mul(par.k_rep, a_r)
        f_c = mul(par.k_rep, a_c)

    goal_gain = par.k_att
    if traj_pt is not None:
        v_r = traj_pt[0] - q_r
        v_c = traj_pt[1] - q_c
        if cfg.traj_gain == "goal_scaled":
            gain = par.k_att_tra * d_goal
            extra = 0.5 * par.k_att_tra * (mul(v_r, v_r) + mul(v_c, v_c))
            f_r = f_r + mul(gain, v_r) - mul(extra, gd_r)
            f_c = f_c + mul(gain, v_c) - mul(extra, gd_c)
        else:
            f_r = f_r + mul(par.k_att_tra, v_r)
            f_c = f_c + mul(par.k_att_tra, v_c)
        if cfg.goal_attraction == "final":
            goal_gain = jnp.where(final, par.k_att, 0.0)
    f_r = f_r + mul(goal_gain, goal[0] - q_r)
    f_c = f_c + mul(goal_gain, goal[1] - q_c)
    return _Here(f_r, f_c, hit, clr_s, clr_m)


# --------------------------------------------------------------------------------------
# Lane state, step, refill
# --------------------------------------------------------------------------------------


#: rows of the lanes' float state, int state, and problem data (packed: one array each, so a
#: step updates each with one fused kernel instead of one per field); the native kernel reads
#: and writes the same rows (both sides take them from jaxplan.native.layout)
LANE_FLOATS = layout.LANE_FLOATS
LANE_INTS = layout.LANE_INTS
PROBLEM_INTS = layout.PROBLEM_INTS
FLOAT_ROW = {k: j for j, k in enumerate(LANE_FLOATS)}  # lane float name -> its row
INT_ROW = {k: j for j, k in enumerate(LANE_INTS)}  # lane int name -> its row


def _pf_names(n_moving: int) -> tuple[str, ...]:
    """Rows of the problem floats: goal, the APFParams fields, each moving obstacle."""
    mov = tuple(f"m{m}_{x}" for m in range(n_moving) for x in layout.MOVING_FLOATS)
    return (*layout.GOAL_FLOATS, *layout.PARAMS, *mov)


class _Lane(NamedTuple):
    """Per-lane state, packed by kind (lane axis last)."""

    f: Array  # (len(LANE_FLOATS), L) float32: position, clock, running minima, online metrics
    i: Array  # (len(LANE_INTS), L) int32: problem index (N: none), done, status, steps, sub-goal, ...
    pf: Array  # (n_pf, L) float32: the lane's problem: goal, parameters, moving obstacles
    pi: Array  # (3, L) int32: map cell base, trajectory base, trajectory point count


def _advance_subgoal(traj_flat, traj_base, n_traj, sub, q_r, q_c, act, rho0_tra):
    """The fusion's sub-goal of each lane (paper eq. 25): from its current trajectory point,
    advance past every point nearer than ``rho0_tra`` (never past the last). Returns the new
    index, the point ``(row, col)`` and whether it is the last one."""
    last = jnp.maximum(n_traj - 1, 0)

    def point(j):
        p = traj_flat[traj_base + j]
        return p[:, 0], p[:, 1]

    def near(pt, j):
        d_r = pt[0] - q_r
        d_c = pt[1] - q_c
        return act & (j < last) & (jnp.sqrt(mul(d_r, d_r) + mul(d_c, d_c)) < rho0_tra)

    def adv_cond(c):
        return jnp.any(c[2])

    def adv_body(c):
        j, pt, nr = c
        j = j + nr.astype(jnp.int32)
        new = point(j)
        pt = (jnp.where(nr, new[0], pt[0]), jnp.where(nr, new[1], pt[1]))
        return j, pt, nr & near(pt, j)

    pt0 = point(sub)
    sub, traj_pt, _ = lax.while_loop(adv_cond, adv_body, (sub, pt0, near(pt0, sub)))
    return sub, traj_pt, sub >= n_traj - 1


def _stall(ring, q_r, q_c, steps, win: int, par: APFParams):
    """The stall check: a lane that moved less than ``stall_ratio * win * step_apf`` in its
    last ``win`` steps is stalled. Reads the position ``win`` steps back from the lanes' ring
    and writes the current one in its place; returns ``(stalled, ring)``."""
    # each lane's ring is contiguous (lane-major): consecutive steps touch the same cache line
    slot = jnp.arange(q_r.shape[0], dtype=jnp.int32) * win + steps % win
    back = ring[slot]  # (L, 2): q_(n - win)
    b_r = q_r - back[:, 0]
    b_c = q_c - back[:, 1]
    disp = jnp.sqrt(mul(b_r, b_r) + mul(b_c, b_c))
    stalled = (steps >= win) & (disp < par.stall_ratio * jnp.float32(win) * par.step_apf)
    # the write depends on the read (adds 0), so XLA orders the gather first and updates
    # the ring in place instead of copying it every step; 0 where the old slot is not
    # finite (0 * inf is NaN): a lane's previous problem (an INVALID_INPUT start at inf)
    # must not reach the next one through its ring
    ring = ring.at[slot].set(jnp.stack([q_r, q_c], axis=-1) + jnp.where(jnp.isfinite(back), 0.0 * back, 0.0))
    return stalled, ring


def _end_status(hit, reached, stalled):
    """The status of a lane that ends this step: collision before goal before stall before
    the step cap."""
    return jnp.where(
        hit,
        Status.COLLISION,
        jnp.where(reached, Status.OK, jnp.where(stalled, Status.STALLED, Status.OUT_OF_STEPS)),
    ).astype(jnp.int32)


def _record(rec, q_r, q_c, iv, act, end, rows: int, rec_k: int, n: int):
    """Write the lanes' positions into their problems' recorded rows (every ``rec_k``-th step
    and the last one; lanes with nothing to write go to the spare row ``n * rows``)."""
    steps = iv["steps"]
    on_row = (steps % rec_k) == 0
    row = steps // rec_k + jnp.where(on_row, 0, 1)
    put = act & (on_row | end)
    dst = jnp.where(put, iv["prob"] * rows + row, n * rows)
    return rec.at[dst].set(jnp.stack([q_r, q_c], axis=-1), mode="drop")


class _Move(NamedTuple):
    """A step's move (the native model's ``Move``): the new position, the step's length,
    turning angle and curvature, and whether it moved."""

    q1_r: Array
    q1_c: Array
    seg: Array
    dth: Array
    curv: Array
    moved: Array


def _move(hr, q_r, q_c, f, steps, par: APFParams) -> _Move:
    """One ``step_apf`` along the unit force (none where the force vanishes), with the online
    metrics of the step: its length, the turn from the last heading, the Menger curvature."""
    fr, fc = hr.force_r, hr.force_c
    fn = f32_sqrt(mul(fr, fr) + mul(fc, fc))
    pos = fn > 1e-12
    safe = jnp.where(pos, fn, 1.0)
    q1_r = q_r + mul(par.step_apf, jnp.where(pos, fr / safe, 0.0))
    q1_c = q_c + mul(par.step_apf, jnp.where(pos, fc / safe, 0.0))
    v_r = q1_r - q_r
    v_c = q1_c - q_c
    seg = jnp.sqrt(mul(v_r, v_r) + mul(v_c, v_c))
    moved = seg > 1e-6
    h_r, h_c = f["head_r"], f["head_c"]
    dth = turn_atan2(jnp.abs(mul(h_r, v_c) - mul(h_c, v_r)), mul(h_r, v_r) + mul(h_c, v_c))
    curv = jnp.where(steps >= 1, menger(f["prev_r"], f["prev_c"], q_r, q_c, q1_r, q1_c), 0.0)
    return _Move(q1_r, q1_c, seg, dth, curv, moved)


def _lane_update(f, iv, act, end, code, sub, mv: _Move, hr, par: APFParams, config: APFConfig):
    """The lanes' next state rows: lanes that go on move and add the step to their metrics,
    lanes that end keep their position and take ``code``; every active lane folds its
    clearances."""
    go = act & ~end
    q_r, q_c = f["q_r"], f["q_c"]
    h_r, h_c = f["head_r"], f["head_c"]
    has_head = iv["has_head"] == 1
    dth = jnp.where(mv.moved & has_head, mv.dth, 0.0)
    turn_now = go & mv.moved
    v_r = mv.q1_r - q_r
    v_c = mv.q1_c - q_c

    def adv(new, old):
        return jnp.where(go, new, old)

    steps = iv["steps"]
    new_f = {
        "q_r": adv(mv.q1_r, q_r),
        "q_c": adv(mv.q1_c, q_c),
        "t": adv(f["t"] + par.step_apf / par.robot_speed, f["t"]),
        "clr_s": jnp.where(act, jnp.minimum(f["clr_s"], hr.clr_s), f["clr_s"]),
        "clr_m": jnp.where(act, jnp.minimum(f["clr_m"], hr.clr_m), f["clr_m"]),
        "length": adv(f["length"] + mv.seg, f["length"]),
        "turn": adv(f["turn"] + dth, f["turn"]),
        "max_curv": adv(jnp.maximum(f["max_curv"], mv.curv), f["max_curv"]),
        "prev_r": adv(q_r, f["prev_r"]),
        "prev_c": adv(q_c, f["prev_c"]),
        "head_r": jnp.where(turn_now, v_r, h_r),
        "head_c": jnp.where(turn_now, v_c, h_c),
    }
    new_i = {
        "prob": iv["prob"],
        "done": (~act | end).astype(jnp.int32),
        "status": jnp.where(end, code, iv["status"]),
        "steps": adv(steps + 1, steps),
        "sub": jnp.where(act, sub, iv["sub"]),
        "n_turns": adv(iv["n_turns"] + (dth > config.turn_tol).astype(jnp.int32), iv["n_turns"]),
        "has_head": (has_head | turn_now).astype(jnp.int32),
    }
    return new_f, new_i


def _make_runner(shape, t_cap, n_problems, config: APFConfig, use_traj: bool, n_moving: int):
    """The batch loop for fixed shapes; returns ``run(bits, traj_flat, start, pf, pi, valid)``."""
    h, w = shape
    cap = int(config.max_steps)
    win = int(config.stall_window)
    n = n_problems
    # by default about PROBLEMS_PER_LANE problems per lane (at most MAX_LANES), so refill has
    # work to hand out and the tail (lanes idle while the last problems finish) is short
    auto = min(MAX_LANES, -(-n // PROBLEMS_PER_LANE) // 8 * 8)
    lanes = max(MIN_LANES, min(int(config.lanes), n) if config.lanes is not None else auto)
    every = int(config.refill_every)
    rows = record_rows(config)
    record = config.record
    rec_k = 1 if record == "full" else int(config.record_every)
    pf_names = _pf_names(n_moving)
    pf_row = {k: j for j, k in enumerate(pf_names)}  # problem float name -> its row

    def load(lane: _Lane, take, idx, start, pf, pi, valid):
        """Lanes where ``take`` start problem ``idx`` (others keep their state)."""
        ix = jnp.clip(idx, 0, n - 1)
        st = start[ix].T  # (2, L)
        ok = valid[ix]
        size = lane.f.shape[1]
        z = jnp.zeros((size,), jnp.float32)
        inf = jnp.full((size,), jnp.inf, jnp.float32)
        start_f = dict(q_r=st[0], q_c=st[1], clr_s=inf, clr_m=inf, prev_r=st[0], prev_c=st[1])
        fresh_f = jnp.stack([start_f.get(k, z) for k in LANE_FLOATS])  # every other row starts at 0
        zi = jnp.zeros((size,), jnp.int32)
        status = jnp.where(ok, Status.OUT_OF_STEPS, Status.INVALID_INPUT).astype(jnp.int32)
        start_i = dict(prob=idx, done=(~ok).astype(jnp.int32), status=status)
        fresh_i = jnp.stack([start_i.get(k, zi) for k in LANE_INTS])
        idle = jnp.where(lane.i[INT_ROW["done"]] == 1, n, lane.i[INT_ROW["prob"]])
        keep_i = lane.i.at[INT_ROW["prob"]].set(idle)
        return _Lane(
            f=jnp.where(take[None], fresh_f, lane.f),
            i=jnp.where(take[None], fresh_i, keep_i),
            pf=jnp.where(take[None], pf[ix].T, lane.pf),
            pi=jnp.where(take[None], pi[ix].T, lane.pi),
        )

    def step(carry, bits, traj_flat):
        """One step of every lane: check the current position, then move (unless ended)."""
        lane, ring, rec = carry
        f = {k: lane.f[j] for k, j in FLOAT_ROW.items()}
        iv = {k: lane.i[j] for k, j in INT_ROW.items()}
        pv = {k: lane.pf[j] for k, j in pf_row.items()}
        par = APFParams(*(lane.pf[pf_row[k]] for k in APFParams._fields))
        pi_row = {k: lane.pi[j] for j, k in enumerate(PROBLEM_INTS)}
        q_r, q_c = f["q_r"], f["q_c"]
        act = iv["done"] == 0
        cell_r = jnp.floor(q_r + 0.5).astype(jnp.int32)
        cell_c = jnp.floor(q_c + 0.5).astype(jnp.int32)
        inside = (cell_r >= 0) & (cell_r < h) & (cell_c >= 0) & (cell_c < w)
        cl_r = jnp.clip(cell_r, 0, h - 1)
        cl_c = jnp.clip(cell_c, 0, w - 1)
        words = bits[pi_row["cell_base"] + cl_r * w + cl_c].T  # (nw, L): one gather per lane-step

        sub, traj_pt, final = iv["sub"], None, None
        if use_traj:
            sub, traj_pt, final = _advance_subgoal(
                traj_flat, pi_row["traj_base"], pi_row["n_traj"], sub, q_r, q_c, act, par.rho0_tra
            )
        mov = [tuple(pv[f"m{m}_{x}"] for x in ("ar", "ac", "br", "bc", "speed")) for m in range(n_moving)]
        goal = (pv["goal_r"], pv["goal_c"])
        hr = _here(q_r, q_c, f["t"], words, cl_r, cl_c, inside, goal, mov, par, traj_pt, final, config)
        e_r = q_r - goal[0]
        e_c = q_c - goal[1]
        reached = jnp.sqrt(mul(e_r, e_r) + mul(e_c, e_c)) <= par.goal_tol
        stalled, ring = _stall(ring, q_r, q_c, iv["steps"], win, par)
        end = act & (hr.hit | reached | stalled | (iv["steps"] >= cap))
        code = _end_status(hr.hit, reached, stalled)
        if record != "none":
            rec = _record(rec, q_r, q_c, iv, act, end, rows, rec_k, n)
        mv = _move(hr, q_r, q_c, f, iv["steps"], par)
        new_f, new_i = _lane_update(f, iv, act, end, code, sub, mv, hr, par, config)
        new_f = jnp.stack([new_f[k] for k in LANE_FLOATS])
        new_i = jnp.stack([new_i[k] for k in LANE_INTS])
        return lane._replace(f=new_f, i=new_i), ring, rec

    # once the queue is empty the last problems finish on fewer lanes (compaction): the tail
    # would otherwise keep all L lanes stepping for the longest of the last L problems
    stages = [lanes]
    while stages[-1] >= 4 * COMPACT_MIN_LANES:
        stages.append(stages[-1] // 4)

    def run(bits, traj_flat, start, pf, pi, valid):
        lane0 = _Lane(
            f=jnp.zeros((len(LANE_FLOATS), lanes), jnp.float32),
            i=jnp.zeros((len(LANE_INTS), lanes), jnp.int32)
            .at[INT_ROW["prob"]]
            .set(n)
            .at[INT_ROW["done"]]
            .set(1),
            pf=jnp.ones((len(pf_names), lanes), jnp.float32),
            pi=jnp.zeros((len(PROBLEM_INTS), lanes), jnp.int32),
        )
        out_f = jnp.zeros((n + 1, len(LANE_FLOATS)), jnp.float32)
        out_i = jnp.zeros((n + 1, len(LANE_INTS)), jnp.int32)
        rec = jnp.zeros((n * rows + 1, 2) if record != "none" else (1, 2), jnp.float32)
        ring = jnp.zeros((lanes * win, 2), jnp.float32)

        def write_out(lane, out_f, out_i):
            dst = jnp.where(lane.i[INT_ROW["done"]] == 1, lane.i[INT_ROW["prob"]], n)
            return out_f.at[dst].set(lane.f.T), out_i.at[dst].set(lane.i.T)

        def n_active(lane):
            return jnp.sum((lane.i[INT_ROW["done"]] == 0).astype(jnp.int32))

        def body(c):
            lane, ring, rec, outs, nxt, slots = c
            out_f, out_i = write_out(lane, *outs)
            done = lane.i[INT_ROW["done"]] == 1
            rank = jnp.cumsum(done.astype(jnp.int32)) - 1
            idx = nxt + rank
            take = done & (idx < n)
            lane = load(lane, take, idx, start, pf, pi, valid)
            nxt = nxt + jnp.sum(take.astype(jnp.int32))

            def inner(_, cc):
                return step(cc, bits, traj_flat)

            lane, ring, rec = lax.fori_loop(0, every, inner, (lane, ring, rec))
            return lane, ring, rec, (out_f, out_i), nxt, slots + every * lane.f.shape[1]

        def compact(c, size):
            """The (at most ``size``) active lanes move to a state of ``size`` lanes."""
            lane, ring, rec, outs, nxt, slots = c
            outs = write_out(lane, *outs)
            active = lane.i[INT_ROW["done"]] == 0
            order = jnp.argsort(~active, stable=True)[:size]  # active lanes first
            small = _Lane(lane.f[:, order], lane.i[:, order], lane.pf[:, order], lane.pi[:, order])
            # lanes that were done are idle now (results written above)
            small = small._replace(
                i=small.i.at[INT_ROW["prob"]].set(jnp.where(active[order], small.i[INT_ROW["prob"]], n))
            )
            ring = ring.reshape(-1, win, 2)[order].reshape(-1, 2)
            return small, ring, rec, outs, nxt, slots

        c = (lane0, ring, rec, (out_f, out_i), jnp.int32(0), jnp.int32(0))
        for k in range(len(stages)):
            below = stages[k + 1] if k + 1 < len(stages) else 0
            c = lax.while_loop(lambda c, b=below: (c[4] < n) | (n_active(c[0]) > b), body, c)
            if below:
                c = compact(c, below)
        lane, _, rec, outs, _, slots = c
        out_f, out_i = write_out(lane, *outs)
        return out_f[:n], out_i[:n], rec, slots, lanes

    return run


def _problems_valid(pb: Problems, occ_table, config: APFConfig) -> Bool[Array, "N"]:
    h, w = occ_table.shape[1:]

    def point_ok(p):
        c = jnp.floor(p + 0.5)
        return jnp.all(jnp.isfinite(p), -1) & (c[:, 0] >= 0) & (c[:, 0] < h) & (c[:, 1] >= 0) & (c[:, 1] < w)

    def free(p, occ_table, map_id):
        c = jnp.clip(jnp.floor(p + 0.5).astype(jnp.int32), 0, jnp.array([h - 1, w - 1]))
        return ~occ_table[map_id, c[:, 0], c[:, 1]]

    ok = params_valid(pb.params, config) & point_ok(pb.start) & point_ok(pb.goal)
    ok = ok & free(pb.start, occ_table, pb.map_id) & free(pb.goal, occ_table, pb.map_id)
    if pb.moving_ends.shape[1]:
        ends_ok, speed_ok = moving_valid(pb.moving_ends, pb.moving_speed)
        ok = ok & ends_ok & speed_ok
    return ok


def _pack(pb: Problems, cells_per_map: int, t_cap: int):
    """A batch's packed rows ``(pf (N, n_pf) float32, pi (N, 3) int32)``, in the order of
    :mod:`jaxplan.native.layout` (the native kernel reads them in that order)."""
    n, m = pb.start.shape[0], pb.moving_ends.shape[1]
    goal = dict(goal_r=pb.goal[:, 0], goal_c=pb.goal[:, 1])
    me, ms = pb.moving_ends, pb.moving_speed
    per_moving = dict(ar=me[:, :, 0, 0], ac=me[:, :, 0, 1], br=me[:, :, 1, 0], bc=me[:, :, 1, 1], speed=ms)
    pf = jnp.concatenate(
        [
            jnp.stack([goal[k] for k in layout.GOAL_FLOATS], axis=1),
            jnp.stack([jnp.broadcast_to(getattr(pb.params, k), (n,)) for k in layout.PARAMS], axis=1),
            jnp.stack([per_moving[k] for k in layout.MOVING_FLOATS], axis=2).reshape(n, len(per_moving) * m),
        ],
        axis=1,
    )
    packed_i = dict(cell_base=pb.map_id * cells_per_map, traj_base=pb.traj_id * t_cap, n_traj=pb.n_traj)
    return pf, jnp.stack([packed_i[k] for k in PROBLEM_INTS], axis=1)


def run_batch(
    occ_table: Bool[Array, "NM H W"],
    traj_table: Float[Array, "NT T 2"],
    problems: Problems,
    *,
    config: APFConfig,
    use_traj: bool,
) -> tuple[Rollout, BatchStats]:
    """Run ``N`` rollouts on ``min(N, config.lanes)`` refilled lanes.

    Args:
      occ_table: ``bool[NM, H, W]`` static obstacle maps; problem ``i`` uses
        ``occ_table[problems.map_id[i]]``.
      traj_table: ``float32[NT, T, 2]`` trajectory points (fusion); problem ``i`` uses row
        ``problems.traj_id[i]`` and its first ``problems.n_traj[i]`` points. Ignored (may
        be ``(1, 1, 2)``) when ``use_traj`` is False.
      problems: :class:`Problems` with a leading axis ``N``.
      config: :class:`~jaxplan.apf.APFConfig` (static).
      use_traj: the fusion (sub-goal attraction) or plain APF (static).

    Returns:
      ``(Rollout with a leading axis N, BatchStats)``.
    """
    occ_table = jnp.asarray(occ_table, bool)
    nm, h, w = occ_table.shape
    n = problems.start.shape[0]
    cells = window_cells(config.rho0_max)
    wall = config.border == "wall"
    bits = jax.vmap(lambda o: pack_windows(o, cells, wall))(occ_table).reshape(nm * h * w, -1)
    traj_table = jnp.asarray(traj_table, jnp.float32)
    t_cap = traj_table.shape[1]
    traj_flat = traj_table.reshape(-1, 2)
    pb = problems._replace(
        params=as_f32(problems.params),
        start=jnp.asarray(problems.start, jnp.float32),
        goal=jnp.asarray(problems.goal, jnp.float32),
        moving_ends=jnp.asarray(problems.moving_ends, jnp.float32),
        moving_speed=jnp.asarray(problems.moving_speed, jnp.float32),
        map_id=jnp.asarray(problems.map_id, jnp.int32),
        traj_id=jnp.asarray(problems.traj_id, jnp.int32),
        n_traj=jnp.asarray(problems.n_traj, jnp.int32),
    )
    valid = _problems_valid(pb, occ_table, config)
    m = pb.moving_ends.shape[1]
    pf, pi = _pack(pb, h * w, t_cap)
    if _backend.pick(config.backend, "APF", apf_native.supports(m, len(cells))) == "native":
        out_f, out_i, rec = apf_native.run(
            bits, cells, traj_flat, pb.start, pf, pi, valid, shape=(h, w), config=config, use_traj=use_traj,
            n_moving=m, rows=record_rows(config), n_f=len(LANE_FLOATS), n_i=len(LANE_INTS),
        )  # fmt: skip
        slots, lanes = jnp.sum(out_i[:, INT_ROW["steps"]] + 1), 1  # counted per problem: its useful steps
        tail_filled = True  # rec is (N, rows, 2), each tail filled by the kernel
    else:
        run = _make_runner((h, w), t_cap, n, config, use_traj, m)
        out_f, out_i, rec, slots, lanes = run(bits, traj_flat, pb.start, pf, pi, valid)
        tail_filled = False
    f = {k: out_f[:, j] for k, j in FLOAT_ROW.items()}
    i = {k: out_i[:, j] for k, j in INT_ROW.items()}
    steps = i["steps"]
    final = jnp.stack([f["q_r"], f["q_c"]], axis=-1)
    rows = record_rows(config)
    if config.record == "none":
        traj = final[:, None, :]
        n_points = jnp.ones((n,), jnp.int32)
    else:
        kk = 1 if config.record == "full" else int(config.record_every)
        n_points = steps // kk + 1 + ((steps % kk) != 0).astype(jnp.int32)
        if tail_filled:
            traj = rec
        else:
            # the tail repeats each problem's last recorded row: one row gathered per problem,
            # then one select over the rows (no per-row index)
            traj = rec[: n * rows].reshape(n, rows, 2)
            last = jnp.take_along_axis(traj, (n_points - 1)[:, None, None], axis=1)  # (N, 1, 2)
            traj = jnp.where(jnp.arange(rows)[None, :, None] < n_points[:, None, None], traj, last)
    ro = Rollout(
        traj=traj,
        n_points=n_points,
        steps=steps,
        status=i["status"],
        final=final,
        length=f["length"],
        turn_angle=f["turn"],
        n_turns=i["n_turns"],
        max_curvature=f["max_curv"],
        min_clear_static=f["clr_s"],
        min_clear_moving=f["clr_m"],
        subgoal=i["sub"],
    )
    useful = jnp.sum(steps + 1)
    return ro, BatchStats(slots=slots, lanes=lanes, useful=useful)


def force_at(occ, q, goal, params, moving_ends, moving_speed, t, traj_pt, final, *, config: APFConfig):
    """The engine's force at one position ``q`` (what :func:`run_batch` steps along), ``(2,)``.

    ``traj_pt``: the current trajectory point (fusion) or None; ``final``: whether it is the
    last one. Evaluated by the backend ``config.backend`` selects (:mod:`jaxplan.backend`):
    the JAX closed form below, or the native kernel's (the same bits). Used by
    :func:`jaxplan.apf.apf_force`, and held against ``jax.grad`` of the potentials in tests.

    Under ``jit``, pass the inputs as arguments: XLA rewrites a division by a compile-time
    constant (an array closed over) into a multiplication by its reciprocal, which can move
    the last bit of the JAX result. (The rollouts are immune: their divisors are loop state.)
    """
    occ = jnp.asarray(occ, bool)
    h, w = occ.shape
    q = jnp.asarray(q, jnp.float32)
    cells = window_cells(config.rho0_max)
    words = pack_windows(occ, cells, config.border == "wall")
    me = jnp.asarray(moving_ends, jnp.float32)
    ms = jnp.asarray(moving_speed, jnp.float32)
    par = as_f32(params)
    goal = jnp.asarray(goal, jnp.float32)
    t = jnp.asarray(t, jnp.float32)
    if _backend.pick(config.backend, "APF", apf_native.supports(me.shape[0], len(cells))) == "native":
        one = jnp.zeros((1,), jnp.int32)
        pb = Problems(
            one, one, one, q[None], goal[None], APFParams(*(v[None] for v in par)), me[None], ms[None]
        )
        pf, pi = _pack(pb, h * w, 1)
        tp = jnp.zeros((2,), jnp.float32) if traj_pt is None else jnp.asarray(traj_pt, jnp.float32)
        fin = jnp.zeros((), bool) if final is None else jnp.asarray(final, bool)
        out = apf_native.force(
            words, cells, q[None], t[None], pf, pi, tp[None], fin[None], shape=(h, w), config=config,
            use_traj=traj_pt is not None, n_moving=me.shape[0],
        )  # fmt: skip
        return out[0, :2]
    cell = jnp.floor(q + 0.5).astype(jnp.int32)
    inside = (cell[0] >= 0) & (cell[0] < h) & (cell[1] >= 0) & (cell[1] < w)
    cl = jnp.clip(cell, 0, jnp.array([h - 1, w - 1]))
    got = words[cl[0] * w + cl[1]]
    mov = [
        tuple(x[None] for x in (me[m, 0, 0], me[m, 0, 1], me[m, 1, 0], me[m, 1, 1], ms[m]))
        for m in range(me.shape[0])
    ]
    tp = None if traj_pt is None else tuple(jnp.asarray(traj_pt, jnp.float32)[i][None] for i in range(2))
    hr = _here(
        q[0][None],
        q[1][None],
        t[None],
        got[:, None],
        cl[0][None],
        cl[1][None],
        inside[None],
        (goal[0][None], goal[1][None]),
        mov,
        APFParams(*(v[None] for v in par)),
        tp,
        None if final is None else jnp.asarray(final)[None],
        config,
    )
    return jnp.stack([hr.force_r[0], hr.force_c[0]])


# --------------------------------------------------------------------------------------
# custom_vmap wiring: vmap of a single rollout runs the batch engine
# --------------------------------------------------------------------------------------


def _fold_tables(axis_size, in_batched, table, ids):
    """Fold a new leading axis into a (table, ids) pair: tables concatenate, ids shift."""
    table_b, ids_b = in_batched
    if table_b:
        per = table.shape[1]
        table = table.reshape((axis_size * per,) + table.shape[2:])
        if not ids_b:
            ids = jnp.broadcast_to(ids, (axis_size,) + ids.shape)
        ids = ids + (jnp.arange(axis_size, dtype=jnp.int32) * per).reshape(
            (axis_size,) + (1,) * (ids.ndim - 1)
        )
    elif not ids_b:
        ids = jnp.broadcast_to(ids, (axis_size,) + ids.shape)
    return table, ids.reshape(-1)


@functools.cache
def _batched_fn(config: APFConfig, use_traj: bool):
    """``f(occ_table, traj_table, problems) -> Rollout[N]``, a custom_vmap function whose
    rule folds a new leading axis into the problem axis (nested vmap -> one engine call)."""

    def impl(occ_table, traj_table, problems):
        return run_batch(occ_table, traj_table, problems, config=config, use_traj=use_traj)[0]

    fn = custom_vmap(impl)

    @fn.def_vmap
    def rule(axis_size, in_batched, occ_table, traj_table, problems):
        ob, tb, pbb = in_batched
        occ_table, map_id = _fold_tables(axis_size, (ob, pbb.map_id), occ_table, problems.map_id)
        traj_table, traj_id = _fold_tables(axis_size, (tb, pbb.traj_id), traj_table, problems.traj_id)

        def fold(x, b):
            x = x if b else jnp.broadcast_to(x, (axis_size,) + x.shape)
            return x.reshape((x.shape[0] * x.shape[1],) + x.shape[2:])

        rest = jax.tree.map(fold, problems, pbb)
        pb = rest._replace(map_id=map_id, traj_id=traj_id)
        out = fn(occ_table, traj_table, pb)
        out = jax.tree.map(lambda x: x.reshape((axis_size, x.shape[0] // axis_size) + x.shape[1:]), out)
        return out, jax.tree.map(lambda _: True, out)

    return fn


@functools.cache
def _single_fn(config: APFConfig, use_traj: bool):
    """``f(occ, traj, start, goal, params, moving_ends, moving_speed, n_traj) -> Rollout``
    for one problem (the engine with one lane); ``vmap`` of it calls the batch engine."""
    batched = _batched_fn(config, use_traj)

    def impl(occ, traj, start, goal, params, me, ms, n_traj):
        one = jnp.zeros((1,), jnp.int32)
        pb = Problems(
            one, one, *jax.tree.map(lambda x: jnp.asarray(x)[None], (n_traj, start, goal, params, me, ms))
        )
        return jax.tree.map(lambda x: x[0], batched(occ[None], traj[None], pb))

    fn = custom_vmap(impl)

    @fn.def_vmap
    def rule(axis_size, in_batched, occ, traj, start, goal, params, me, ms, n_traj):
        ob, tb, sb, gb, pbb, meb, msb, nb = in_batched

        def bc(x, b):
            return x if b else jnp.broadcast_to(x, (axis_size,) + jnp.shape(x))

        pb = Problems(
            map_id=jnp.arange(axis_size, dtype=jnp.int32) if ob else jnp.zeros((axis_size,), jnp.int32),
            traj_id=jnp.arange(axis_size, dtype=jnp.int32) if tb else jnp.zeros((axis_size,), jnp.int32),
            n_traj=bc(n_traj, nb),
            start=bc(start, sb),
            goal=bc(goal, gb),
            params=jax.tree.map(bc, params, pbb),
            moving_ends=bc(me, meb),
            moving_speed=bc(ms, msb),
        )
        out = batched(occ if ob else occ[None], traj if tb else traj[None], pb)
        return out, jax.tree.map(lambda _: True, out)

    return fn


def rollout_one(occ, traj, start, goal, params, moving_ends, moving_speed, n_traj, *, config, use_traj):
    """One rollout through the engine (``vmap`` it for batches)."""
    return _single_fn(config, use_traj)(occ, traj, start, goal, params, moving_ends, moving_speed, n_traj)


__all__ = [
    "MAX_LANES",
    "MIN_LANES",
    "PROBLEMS_PER_LANE",
    "BatchStats",
    "Problems",
    "force_at",
    "n_words",
    "pack_windows",
    "rollout_one",
    "run_batch",
    "window_cells",
]
