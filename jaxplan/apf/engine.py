"""The APF rollout engine: one step function for a single run and for batches of any size.

What a rollout is. The robot starts at ``start`` and moves a fixed step ``step_apf`` along
the unit vector of the resultant force ``F = -grad U`` (:mod:`jaxplan.apf.potentials`); the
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
* ``INVALID_INPUT``: a parameter outside its range (:func:`jaxplan.apf.params.check_params`)
  or a start / goal that is not a finite point of the map (step 0, nothing else computed).

With trajectory points (the fusion, eq. 25 as read in :mod:`jaxplan.hybrid`) the current
sub-goal index is advanced at each position to the first point not yet passed that lies at
least ``rho0_tra`` from the robot (the last point if none).

JAX adaptation. Everything runs on an explicit *lane* axis (the minor axis of every array):
:func:`run_batch` advances ``L`` problems side by side, and a single rollout is the same
code with ``L = 1``. The single-run functions are ``jax.custom_batching.custom_vmap``
functions whose batching rule calls :func:`run_batch`, so ``jax.jit(jax.vmap(rollout))``
(and nested ``vmap`` over maps x parameters, whose axes fold into one problem axis) runs
this engine instead of a ``vmap`` of a ``while_loop``; a problem replayed alone reproduces
its row of a batch bit for bit (tests), because each lane's arithmetic is element-wise over
lanes and every sum over window cells is written out in a fixed order (no reduction whose
order could depend on the batch shape).

Per lane-step the work is independent of the map size:

* the obstacle flags of the ``(2k+1)^2`` window around every cell are packed into
  ``ceil((2k+1)^2 / 32)`` 32-bit words once per map, so a step reads its window with one
  gather (not a ``dynamic_slice`` of the map);
* the force is the closed form of ``-grad U`` (eq. 16, 18, 23, 24 and the fusion term),
  separable over the window: the per-axis gaps of the ``2k+1`` rows and columns are computed
  once, then each cell costs a few multiply-adds, a square root and a division (about 1,000
  floating-point operations for the 7 x 7 window); the tests hold it against
  ``jax.grad`` of the potentials;
* the stall test reads ``q_(n - stall_window)`` from a per-lane ring buffer of
  ``stall_window`` positions (written in place, one slot per step);
* the metrics (length, turning angle and turns, max curvature, static and moving clearance)
  are updated at every step, so the trajectory itself is stored only when asked
  (``config.record``: ``"full"``, ``"every_k"`` or ``"none"``).

Stragglers. Rollouts of one batch end after very different step counts (tens to the cap).
Lanes that finish take the next problem of the batch (lane refill, every
``config.refill_every`` steps): the loop runs about ``sum(steps) / L`` iterations instead of
``max(steps)``. Problems point into tables of maps and trajectory points (``map_id``,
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

from jaxplan.apf.params import (
    APFConfig,
    APFParams,
    Rollout,
    as_f32,
    params_valid,
    record_rows,
)
from jaxplan.apf.potentials import triangle_wave
from jaxplan.status import Status

_BIG = jnp.float32(3.0e38)
#: the fewest lanes the engine runs (see _make_runner)
MIN_LANES = 8
_NP = len(APFParams._fields)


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

    iterations: Int[Array, ""]  # (), int32: lane-steps per lane (refill rounds x refill_every)
    lanes: int  # L (static)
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


def pack_windows(occ: Bool[Array, "H W"], cells) -> Int[Array, "HW n"]:
    """Obstacle flags of the window ``cells`` around every map cell, packed in uint32 words.

    Bit ``b % 32`` of word ``b // 32`` of map cell ``(r, c)`` is ``occ[r + dr, c + dc]`` for
    ``(dr, dc) = cells[b]`` (False outside the map). Rows are flat cell indices
    ``r * W + c`` (:func:`jaxplan.grid.to_flat` order).

    >>> import jax.numpy as jnp
    >>> occ = jnp.zeros((3, 3), bool).at[0, 1].set(True)
    >>> words = pack_windows(occ, ((0, 0), (-1, 0), (0, 1)))  # centre, above, right
    >>> [int(w) for w in words[:, 0]]  # cell (0, 1) itself; (1, 1) sees it above; (0, 0) to its right
    [4, 1, 0, 0, 2, 0, 0, 0, 0]
    """
    occ = jnp.asarray(occ, bool)
    h, w = occ.shape
    k = max(max(abs(dr), abs(dc)) for dr, dc in cells)
    pad = jnp.pad(occ, k, constant_values=False)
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


def _gap(x):
    """Signed gap from coordinate difference ``x`` to a unit interval centred at 0."""
    return x - jnp.clip(x, -0.5, 0.5)


def _sum0(x):
    """Sum over axis 0 in a fixed order (row by row): XLA's reductions pick their order from
    the shape, so a problem would not get the same bits alone and in a batch."""
    acc = x[0]
    for i in range(1, x.shape[0]):
        acc = acc + x[i]
    return acc


def _accumulate(on, g_r, g_c, d2, rho0, inv_rho, eps2, mode: str):
    """Sum (or nearest) of the repulsive-force pieces of obstacle squares, over axis 0.

    ``on, g_r, g_c, d2``: ``(S, L)``: whether the square counts, the signed gaps and the
    squared (unclamped) distance. Returns ``(A_r, A_c, B)``, each ``(L,)``, with the
    repulsive force ``k_rep * (s * A - 0.5 * B * grad s)`` (``s`` the eq. 21 factor, 1 for
    eq. 17): ``A = sum (1/d - 1/rho0) / d^3 * gap`` over unclamped squares within ``rho0``
    and ``B = sum (1/d - 1/rho0)^2`` over squares within ``rho0`` (``d`` clamped at eps).
    """
    if mode == "nearest":
        # the potential of the nearest square only; like jax.grad of a min, tied squares
        # share the gradient equally
        m = jnp.maximum(d2, eps2)
        m_min = jnp.min(jnp.where(on, m, _BIG), axis=0)
        tie = on & (m == m_min[None])
        cnt = jnp.sum(tie.astype(jnp.float32), axis=0)
        live = tie & (d2 > eps2)
        s_r = _sum0(jnp.where(live, g_r, 0.0))
        s_c = _sum0(jnp.where(live, g_c, 0.0))
        any_on = cnt > 0
        d = jnp.sqrt(jnp.where(any_on, m_min, 1.0))
        r = 1.0 / d
        inv = r - inv_rho
        within = any_on & (d <= rho0)
        c = jnp.where(within, inv * r * r * r / jnp.where(any_on, cnt, 1.0), 0.0)
        return c * s_r, c * s_c, jnp.where(within, inv * inv, 0.0)
    d = jnp.sqrt(jnp.maximum(d2, eps2))
    r = 1.0 / d
    inv = r - inv_rho
    within = on & (d <= rho0)
    c = jnp.where(within & (d2 > eps2), inv * r * r * r, 0.0)
    return _sum0(c * g_r), _sum0(c * g_c), _sum0(jnp.where(within, inv * inv, 0.0))


def _window_offsets(cells):
    """Static per-cell tables of the window: row / column offsets, word index, bit shift."""
    off = np.asarray(cells, np.float32)
    b = np.arange(len(cells))
    return off[:, :1], off[:, 1:], b // 32, (b % 32).astype(np.uint32)[:, None]


def _here(q_r, q_c, t, words, cell_r, cell_c, inside, goal, mov, par: APFParams, traj_pt, final, cfg):
    """Force and checks at ``q`` for every lane (closed form of ``-grad total_potential``).

    ``words``: ``(n_words, L)`` packed window flags around the lane's clipped cell
    ``(cell_r, cell_c)``; ``mov``: per moving obstacle ``(a_r, a_c, b_r, b_c, speed)``;
    ``traj_pt``: ``(r, c)`` of the current trajectory point or None (plain APF); ``final``:
    whether the sub-goal is the last point.
    """
    off_r, off_c, word_ix, shift = _window_offsets(window_cells(cfg.rho0_max))
    eps2 = par.eps * par.eps
    inv_rho = 1.0 / par.rho0
    on = ((words[word_ix] >> shift) & jnp.uint32(1)) == jnp.uint32(1)  # (S, L)
    g_r = _gap((q_r - cell_r.astype(jnp.float32))[None] - off_r)
    g_c = _gap((q_c - cell_c.astype(jnp.float32))[None] - off_c)
    d2 = g_r * g_r + g_c * g_c
    clr_s = jnp.minimum(jnp.sqrt(jnp.min(jnp.where(on, d2, _BIG), axis=0)), jnp.float32(cfg.rho0_max))
    hit = ~inside | on[0]
    clr_m = jnp.full_like(q_r, jnp.inf)
    if mov:
        a = jnp.stack([jnp.stack(o[:2], -1) for o in mov])  # (M, L, 2)
        b = jnp.stack([jnp.stack(o[2:4], -1) for o in mov])
        pos = triangle_wave(a, b, jnp.stack([o[4] for o in mov]), t[None])
        x_r = q_r[None] - pos[..., 0]
        x_c = q_c[None] - pos[..., 1]
        m_r = _gap(x_r)
        m_c = _gap(x_c)
        m2 = m_r * m_r + m_c * m_c
        clr_m = jnp.min(jnp.sqrt(m2), axis=0)
        hit = hit | jnp.any((jnp.abs(x_r) <= 0.5) & (jnp.abs(x_c) <= 0.5), axis=0)
        m_on = jnp.ones(m2.shape, bool)
        if cfg.repulsion == "sum":
            cat = (jnp.concatenate(p, axis=0) for p in ((on, m_on), (g_r, m_r), (g_c, m_c), (d2, m2)))
            a_r, a_c, b = _accumulate(*cat, par.rho0, inv_rho, eps2, "sum")
        else:
            a_r, a_c, b = _accumulate(on, g_r, g_c, d2, par.rho0, inv_rho, eps2, "nearest")
            n_r, n_c, n_b = _accumulate(m_on, m_r, m_c, m2, par.rho0, inv_rho, eps2, "nearest")
            a_r, a_c, b = a_r + n_r, a_c + n_c, b + n_b
    else:
        a_r, a_c, b = _accumulate(on, g_r, g_c, d2, par.rho0, inv_rho, eps2, cfg.repulsion)

    def dist_and_grad(tr, tc):
        """Clamped distance to a point and its gradient (0 where clamped)."""
        v_r = q_r - tr
        v_c = q_c - tc
        n2 = v_r * v_r + v_c * v_c
        d = jnp.sqrt(jnp.maximum(n2, eps2))
        live = n2 > eps2
        return d, jnp.where(live, v_r / d, 0.0), jnp.where(live, v_c / d, 0.0), n2

    d_goal, gd_r, gd_c, _ = dist_and_grad(goal[0], goal[1])
    if cfg.improved:
        if traj_pt is not None and cfg.rep_goal == "subgoal":
            d_rep, gq_r, gq_c, _ = dist_and_grad(traj_pt[0], traj_pt[1])
        else:
            d_rep, gq_r, gq_c = d_goal, gd_r, gd_c
        s = jnp.sqrt(d_rep)
        half_b = 0.5 * b * (0.5 / s)  # 0.5 * B * d(sqrt d_rep)/d(d_rep)
        f_r = par.k_rep * (s * a_r - half_b * gq_r)
        f_c = par.k_rep * (s * a_c - half_b * gq_c)
    else:
        f_r = par.k_rep * a_r
        f_c = par.k_rep * a_c

    goal_gain = par.k_att
    if traj_pt is not None:
        v_r = traj_pt[0] - q_r
        v_c = traj_pt[1] - q_c
        if cfg.traj_gain == "goal_scaled":
            gain = par.k_att_tra * d_goal
            extra = 0.5 * par.k_att_tra * (v_r * v_r + v_c * v_c)
            f_r = f_r + gain * v_r - extra * gd_r
            f_c = f_c + gain * v_c - extra * gd_c
        else:
            f_r = f_r + par.k_att_tra * v_r
            f_c = f_c + par.k_att_tra * v_c
        if cfg.goal_attraction == "final":
            goal_gain = jnp.where(final, par.k_att, 0.0)
    f_r = f_r + goal_gain * (goal[0] - q_r)
    f_c = f_c + goal_gain * (goal[1] - q_c)
    return _Here(f_r, f_c, hit, clr_s, clr_m)


# --------------------------------------------------------------------------------------
# Lane state, step, refill
# --------------------------------------------------------------------------------------


class _Lane(NamedTuple):
    """Per-lane state (every field (L,), or a tuple of (L,) arrays)."""

    prob: Array  # int32: problem index, N when the lane holds none
    done: Array  # bool: the problem has ended (its results wait for the next refill)
    status: Array  # int32
    steps: Array  # int32: steps taken
    q_r: Array  # float32 position
    q_c: Array
    t: Array  # float32 clock
    sub: Array  # int32 sub-goal index
    clr_s: Array  # float32 running minima
    clr_m: Array
    length: Array  # float32 online metrics
    turn: Array
    max_curv: Array
    n_turns: Array  # int32
    prev_r: Array  # float32: previous position (curvature)
    prev_c: Array
    head_r: Array  # float32: last non-degenerate step (turning angle)
    head_c: Array
    has_head: Array  # bool
    # the lane's problem (loaded at refill)
    goal_r: Array
    goal_c: Array
    par: APFParams  # fields (L,)
    cell_base: Array  # int32: map_id * H * W
    traj_base: Array  # int32: traj_id * T
    n_traj: Array  # int32
    mov: tuple  # per moving obstacle (a_r, a_c, b_r, b_c, speed), each (L,)


_OUT_F = ("final_r", "final_c", "length", "turn", "max_curv", "clr_s", "clr_m")
_OUT_I = ("status", "steps", "n_turns", "sub")


def _out_rows(lane: _Lane):
    f = jnp.stack(
        [lane.q_r, lane.q_c, lane.length, lane.turn, lane.max_curv, lane.clr_s, lane.clr_m], axis=-1
    )
    i = jnp.stack([lane.status, lane.steps, lane.n_turns, lane.sub], axis=-1)
    return f, i


def _menger(a_r, a_c, b_r, b_c, c_r, c_c):
    """Three-point curvature ``4 * area / (|ab| |bc| |ca|)`` (0 for degenerate triples)."""
    ab_r, ab_c = b_r - a_r, b_c - a_c
    bc_r, bc_c = c_r - b_r, c_c - b_c
    ca_r, ca_c = a_r - c_r, a_c - c_c
    cross = jnp.abs(ab_r * bc_c - ab_c * bc_r)
    den = jnp.sqrt(ab_r * ab_r + ab_c * ab_c) * jnp.sqrt(bc_r * bc_r + bc_c * bc_c)
    den = den * jnp.sqrt(ca_r * ca_r + ca_c * ca_c)
    return jnp.where(den > 1e-12, 2.0 * cross / jnp.where(den > 1e-12, den, 1.0), 0.0)


def _make_runner(shape, n_maps_cells, t_cap, n_problems, config: APFConfig, use_traj: bool, n_moving: int):
    """The batch loop for fixed shapes; returns ``run(bits, traj_flat, problems, valid)``."""
    h, w = shape
    cap = int(config.max_steps)
    win = int(config.stall_window)
    n = n_problems
    # at least MIN_LANES lanes (idle ones when the batch is smaller): XLA compiles very short
    # lane axes differently (1 and 2 lanes were seen to round differently), and a problem
    # alone must get the same bits as in a batch
    lanes = max(MIN_LANES, min(int(config.lanes), n))
    every = int(config.refill_every)
    rows = record_rows(config)
    record = config.record
    rec_k = 1 if record == "full" else int(config.record_every)
    lane_ix = jnp.arange(lanes, dtype=jnp.int32)

    def load(lane: _Lane, take, idx, pb: Problems, valid):
        """Lanes where ``take`` start problem ``idx`` (others keep their state)."""
        ix = jnp.clip(idx, 0, n - 1)

        def pick(new, old):
            return jnp.where(take, new, old)

        st_r = pb.start[ix, 0]
        st_c = pb.start[ix, 1]
        ok = valid[ix]
        z = jnp.zeros((lanes,), jnp.float32)
        zi = jnp.zeros((lanes,), jnp.int32)
        return _Lane(
            prob=jnp.where(take, idx, jnp.where(lane.done, n, lane.prob)),
            done=jnp.where(take, ~ok, lane.done),
            status=pick(
                jnp.where(ok, Status.OUT_OF_STEPS, Status.INVALID_INPUT).astype(jnp.int32), lane.status
            ),
            steps=pick(zi, lane.steps),
            q_r=pick(st_r, lane.q_r),
            q_c=pick(st_c, lane.q_c),
            t=pick(z, lane.t),
            sub=pick(zi, lane.sub),
            clr_s=pick(z + jnp.inf, lane.clr_s),
            clr_m=pick(z + jnp.inf, lane.clr_m),
            length=pick(z, lane.length),
            turn=pick(z, lane.turn),
            max_curv=pick(z, lane.max_curv),
            n_turns=pick(zi, lane.n_turns),
            prev_r=pick(st_r, lane.prev_r),
            prev_c=pick(st_c, lane.prev_c),
            head_r=pick(z, lane.head_r),
            head_c=pick(z, lane.head_c),
            has_head=pick(jnp.zeros((lanes,), bool), lane.has_head),
            goal_r=pick(pb.goal[ix, 0], lane.goal_r),
            goal_c=pick(pb.goal[ix, 1], lane.goal_c),
            par=APFParams(*(pick(v[ix], o) for v, o in zip(pb.params, lane.par))),
            cell_base=pick(pb.map_id[ix] * (h * w), lane.cell_base),
            traj_base=pick(pb.traj_id[ix] * t_cap, lane.traj_base),
            n_traj=pick(pb.n_traj[ix], lane.n_traj),
            mov=tuple(
                (
                    pick(pb.moving_ends[ix, m, 0, 0], o[0]),
                    pick(pb.moving_ends[ix, m, 0, 1], o[1]),
                    pick(pb.moving_ends[ix, m, 1, 0], o[2]),
                    pick(pb.moving_ends[ix, m, 1, 1], o[3]),
                    pick(pb.moving_speed[ix, m], o[4]),
                )
                for m, o in enumerate(lane.mov)
            ),
        )

    def step(carry, bits, traj_flat):
        """One step of every lane: check the current position, then move (unless ended)."""
        lane, ring_r, ring_c, rec = carry
        par = lane.par
        act = ~lane.done
        cell_r = jnp.floor(lane.q_r + 0.5).astype(jnp.int32)
        cell_c = jnp.floor(lane.q_c + 0.5).astype(jnp.int32)
        inside = (cell_r >= 0) & (cell_r < h) & (cell_c >= 0) & (cell_c < w)
        cl_r = jnp.clip(cell_r, 0, h - 1)
        cl_c = jnp.clip(cell_c, 0, w - 1)
        got = bits[lane.cell_base + cl_r * w + cl_c]  # (L, nw): one gather per lane-step
        words = got.T

        traj_pt = None
        final = None
        sub = lane.sub
        if use_traj:
            last = jnp.maximum(lane.n_traj - 1, 0)

            def point(j):
                p = traj_flat[lane.traj_base + j]
                return p[:, 0], p[:, 1]

            def near(pt, j):
                d_r = pt[0] - lane.q_r
                d_c = pt[1] - lane.q_c
                return act & (j < last) & (jnp.sqrt(d_r * d_r + d_c * d_c) < par.rho0_tra)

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
            final = sub >= lane.n_traj - 1

        hr = _here(
            lane.q_r,
            lane.q_c,
            lane.t,
            words,
            cl_r,
            cl_c,
            inside,
            (lane.goal_r, lane.goal_c),
            lane.mov,
            par,
            traj_pt,
            final,
            config,
        )
        e_r = lane.q_r - lane.goal_r
        e_c = lane.q_c - lane.goal_c
        reached = jnp.sqrt(e_r * e_r + e_c * e_c) <= par.goal_tol
        slot = (lane.steps % win) * lanes + lane_ix
        back_r = ring_r[slot]
        back_c = ring_c[slot]
        b_r = lane.q_r - back_r
        b_c = lane.q_c - back_c
        disp = jnp.sqrt(b_r * b_r + b_c * b_c)
        stalled = (lane.steps >= win) & (disp < par.stall_ratio * jnp.float32(win) * par.step_apf)
        # the write depends on the read (adds 0), so XLA orders the gather first and updates
        # the ring in place instead of copying it every step
        ring_r = ring_r.at[slot].set(lane.q_r + 0.0 * back_r)
        ring_c = ring_c.at[slot].set(lane.q_c + 0.0 * back_c)
        end = act & (hr.hit | reached | stalled | (lane.steps >= cap))
        code = jnp.where(
            hr.hit,
            Status.COLLISION,
            jnp.where(reached, Status.OK, jnp.where(stalled, Status.STALLED, Status.OUT_OF_STEPS)),
        ).astype(jnp.int32)

        if record != "none":
            on_row = (lane.steps % rec_k) == 0
            row = lane.steps // rec_k + jnp.where(on_row, 0, 1)
            put = act & (on_row | end)
            dst = jnp.where(put, lane.prob * rows + row, n * rows)
            rec = rec.at[dst].set(jnp.stack([lane.q_r, lane.q_c], axis=-1), mode="drop")

        # move
        go = act & ~end
        fn = jnp.sqrt(hr.force_r * hr.force_r + hr.force_c * hr.force_c)
        pos = fn > 1e-12
        safe = jnp.where(pos, fn, 1.0)
        n_r = jnp.where(pos, hr.force_r / safe, 0.0)
        n_c = jnp.where(pos, hr.force_c / safe, 0.0)
        q1_r = lane.q_r + par.step_apf * n_r
        q1_c = lane.q_c + par.step_apf * n_c
        v_r = q1_r - lane.q_r
        v_c = q1_c - lane.q_c
        seg = jnp.sqrt(v_r * v_r + v_c * v_c)
        moved = seg > 1e-6
        dth = jnp.arctan2(
            jnp.abs(lane.head_r * v_c - lane.head_c * v_r), lane.head_r * v_r + lane.head_c * v_c
        )
        dth = jnp.where(moved & lane.has_head, dth, 0.0)
        curv = jnp.where(
            lane.steps >= 1, _menger(lane.prev_r, lane.prev_c, lane.q_r, lane.q_c, q1_r, q1_c), 0.0
        )

        def adv(new, old):
            return jnp.where(go, new, old)

        lane = lane._replace(
            done=lane.done | end,
            status=jnp.where(end, code, lane.status),
            steps=adv(lane.steps + 1, lane.steps),
            q_r=adv(q1_r, lane.q_r),
            q_c=adv(q1_c, lane.q_c),
            t=adv(lane.t + par.step_apf / par.robot_speed, lane.t),
            sub=jnp.where(act, sub, lane.sub),
            clr_s=jnp.where(act, jnp.minimum(lane.clr_s, hr.clr_s), lane.clr_s),
            clr_m=jnp.where(act, jnp.minimum(lane.clr_m, hr.clr_m), lane.clr_m),
            length=adv(lane.length + seg, lane.length),
            turn=adv(lane.turn + dth, lane.turn),
            n_turns=adv(lane.n_turns + (dth > config.turn_tol).astype(jnp.int32), lane.n_turns),
            max_curv=adv(jnp.maximum(lane.max_curv, curv), lane.max_curv),
            prev_r=adv(lane.q_r, lane.prev_r),
            prev_c=adv(lane.q_c, lane.prev_c),
            head_r=jnp.where(go & moved, v_r, lane.head_r),
            head_c=jnp.where(go & moved, v_c, lane.head_c),
            has_head=lane.has_head | (go & moved),
        )
        return lane, ring_r, ring_c, rec

    def run(bits, traj_flat, pb: Problems, valid):
        z = jnp.zeros((lanes,), jnp.float32)
        zi = jnp.zeros((lanes,), jnp.int32)
        lane0 = _Lane(
            prob=jnp.full((lanes,), n, jnp.int32),
            done=jnp.ones((lanes,), bool),
            status=zi,
            steps=zi,
            q_r=z,
            q_c=z,
            t=z,
            sub=zi,
            clr_s=z,
            clr_m=z,
            length=z,
            turn=z,
            max_curv=z,
            n_turns=zi,
            prev_r=z,
            prev_c=z,
            head_r=z,
            head_c=z,
            has_head=jnp.zeros((lanes,), bool),
            goal_r=z,
            goal_c=z,
            par=APFParams(*([z + 1.0] * _NP)),
            cell_base=zi,
            traj_base=zi,
            n_traj=zi,
            mov=tuple((z, z, z, z, z) for _ in range(n_moving)),
        )
        out_f = jnp.zeros((n + 1, len(_OUT_F)), jnp.float32)
        out_i = jnp.zeros((n + 1, len(_OUT_I)), jnp.int32)
        rec = jnp.zeros((n * rows + 1, 2) if record != "none" else (1, 2), jnp.float32)
        ring_r = jnp.zeros((win * lanes,), jnp.float32)
        ring_c = jnp.zeros((win * lanes,), jnp.float32)

        def write_out(lane, out_f, out_i):
            f, i = _out_rows(lane)
            dst = jnp.where(lane.done, lane.prob, n)
            return out_f.at[dst].set(f), out_i.at[dst].set(i)

        def cond(c):
            lane, nxt = c[0], c[5]
            return jnp.any(~lane.done) | (nxt < n)

        def body(c):
            lane, ring_r, ring_c, rec, outs, nxt, it = c
            out_f, out_i = write_out(lane, *outs)
            rank = jnp.cumsum(lane.done.astype(jnp.int32)) - 1
            idx = nxt + rank
            take = lane.done & (idx < n)
            lane = load(lane, take, idx, pb, valid)
            nxt = nxt + jnp.sum(take.astype(jnp.int32))

            def inner(_, cc):
                return step(cc, bits, traj_flat)

            lane, ring_r, ring_c, rec = lax.fori_loop(0, every, inner, (lane, ring_r, ring_c, rec))
            return lane, ring_r, ring_c, rec, (out_f, out_i), nxt, it + every

        init = (lane0, ring_r, ring_c, rec, (out_f, out_i), jnp.int32(0), jnp.int32(0))
        lane, _, _, rec, outs, _, it = lax.while_loop(cond, body, init)
        out_f, out_i = write_out(lane, *outs)
        return out_f[:n], out_i[:n], rec, it, lanes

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
        ok = ok & jnp.all(jnp.isfinite(pb.moving_ends), axis=(1, 2, 3))
        ok = ok & jnp.all(jnp.isfinite(pb.moving_speed) & (pb.moving_speed >= 0), axis=1)
    return ok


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
      config: :class:`~jaxplan.apf.params.APFConfig` (static).
      use_traj: the fusion (sub-goal attraction) or plain APF (static).

    Returns:
      ``(Rollout with a leading axis N, BatchStats)``.
    """
    occ_table = jnp.asarray(occ_table, bool)
    nm, h, w = occ_table.shape
    n = problems.start.shape[0]
    cells = window_cells(config.rho0_max)
    bits = jax.vmap(lambda o: pack_windows(o, cells))(occ_table).reshape(nm * h * w, -1)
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
    run = _make_runner((h, w), nm * h * w, t_cap, n, config, use_traj, pb.moving_ends.shape[1])
    out_f, out_i, rec, it, lanes = run(bits, traj_flat, pb, valid)
    f = dict(zip(_OUT_F, out_f.T))
    i = dict(zip(_OUT_I, out_i.T))
    steps = i["steps"]
    final = jnp.stack([f["final_r"], f["final_c"]], axis=-1)
    rows = record_rows(config)
    if config.record == "none":
        traj = final[:, None, :]
        n_points = jnp.ones((n,), jnp.int32)
    else:
        kk = 1 if config.record == "full" else int(config.record_every)
        n_points = steps // kk + 1 + ((steps % kk) != 0).astype(jnp.int32)
        traj = rec[: n * rows].reshape(n, rows, 2)
        r = jnp.arange(rows)[None, :]
        idx = jnp.minimum(r, n_points[:, None] - 1)
        traj = jnp.take_along_axis(traj, idx[..., None], axis=1)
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
    return ro, BatchStats(iterations=it, lanes=lanes, useful=useful)


def force_at(occ, q, goal, params, moving_ends, moving_speed, t, traj_pt, final, *, config: APFConfig):
    """The engine's force at one position ``q`` (what :func:`run_batch` steps along), ``(2,)``.

    ``traj_pt``: the current trajectory point (fusion) or None; ``final``: whether it is the
    last one. Used by :func:`jaxplan.apf.apf_force` and held against ``jax.grad`` in tests.
    """
    occ = jnp.asarray(occ, bool)
    h, w = occ.shape
    q = jnp.asarray(q, jnp.float32)
    cell = jnp.floor(q + 0.5).astype(jnp.int32)
    inside = (cell[0] >= 0) & (cell[0] < h) & (cell[1] >= 0) & (cell[1] < w)
    cl = jnp.clip(cell, 0, jnp.array([h - 1, w - 1]))
    got = pack_windows(occ, window_cells(config.rho0_max))[cl[0] * w + cl[1]]
    me = jnp.asarray(moving_ends, jnp.float32)
    ms = jnp.asarray(moving_speed, jnp.float32)
    mov = [
        tuple(x[None] for x in (me[m, 0, 0], me[m, 0, 1], me[m, 1, 0], me[m, 1, 1], ms[m]))
        for m in range(me.shape[0])
    ]
    par = APFParams(*(v[None] for v in as_f32(params)))
    goal = jnp.asarray(goal, jnp.float32)
    tp = None if traj_pt is None else tuple(jnp.asarray(traj_pt, jnp.float32)[i][None] for i in range(2))
    hr = _here(
        q[0][None],
        q[1][None],
        jnp.asarray(t, jnp.float32)[None],
        got[:, None],
        cl[0][None],
        cl[1][None],
        inside[None],
        (goal[0][None], goal[1][None]),
        mov,
        par,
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


__all__ = ["BatchStats", "Problems", "force_at", "n_words", "pack_windows", "rollout_one", "run_batch"]
