"""APF / hybrid rollouts on CPU through the native kernel, inside ``jit`` and ``vmap`` (jax.ffi).

The kernel (``jaxplan/native/apf.cc``, loaded by :mod:`jaxplan.native`) runs the model of
:mod:`jaxplan.apf` (same force, checks, sub-goal rule, metrics and recorded rows, the
same float32 operations in the same order), problems independent of each other on the CPU
threads: where the CPU has AVX-512 (checked at run time) each thread steps sixteen problems
at once in vector lanes, where it has AVX2 eight, and refills a lane as soon as its problem
ends, else each problem runs alone on a thread from start to end; every form gives the same
bits (:func:`jaxplan.native.rollout_lanes`, ``$JAXPLAN_NATIVE_SIMD``). A recorded trajectory
is written as the problem runs, one row per recorded step, and its tail (the rows past the
last point, which repeat it) once when the problem ends, so the output is returned as
:attr:`jaxplan.apf.Rollout.traj` without a pass over it. It is called by
:func:`jaxplan.apf._engine.run_batch` with the engine's own packed inputs, so every public
entry point (``jax.jit(jax.vmap(apf_plan))``, ``hybrid_plan``, the sweeps) reaches it through
``APFConfig.backend`` (``"auto"``: native on CPU when built).

The same bits. A problem's arithmetic does not depend on the batch, so a problem run alone
reproduces its row of any batch bit for bit; and the kernel computes every operation of a
step in the JAX engine's float32 order with the same rounding (each product and square root
rounded on its own, the same turning-angle arctan2, ``turn_atan2`` of ``jaxplan/_f32.py``),
so both backends give the same rollouts to the last bit: status, steps, every metric, the
final position and the recorded trajectory (tested against each other and against a NumPy
reference at random gains, for every variant). The layout they share (row order, codes,
limits) is :mod:`jaxplan.native.layout`.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from jaxplan import backend as _backend
from jaxplan import native as _native
from jaxplan.apf._params import APFConfig
from jaxplan.native import layout

#: the kernel's limits (fixed-size per-step buffers): moving obstacles, repulsion window cells
MAX_MOVING = layout.MAX_MOVING
MAX_WINDOW_CELLS = layout.MAX_WINDOW_CELLS


def supports(n_moving: int = 0, n_cells: int = 0) -> _backend.Support:
    """Whether the kernel runs rollouts with ``n_moving`` moving obstacles and a repulsion
    window of ``n_cells`` cells (the kernel's fixed buffers: :data:`MAX_MOVING`,
    :data:`MAX_WINDOW_CELLS`, i.e. ``rho0_max`` up to 7.5); every ``APFConfig`` option runs."""
    if n_moving > MAX_MOVING or n_cells > MAX_WINDOW_CELLS:
        why = f"{n_moving} moving obstacles (at most {MAX_MOVING}), {n_cells} window cells (at most {MAX_WINDOW_CELLS})"
        return _backend.Support(False, why)
    return _backend.SUPPORTED


@functools.cache
def _call(n: int, n_f: int, n_i: int, rec_shape: tuple[int, ...]):
    s = jax.ShapeDtypeStruct
    out = (s((n, n_f), jnp.float32), s((n, n_i), jnp.int32), s(rec_shape, jnp.float32))
    return jax.ffi.ffi_call(_native.target("apf"), out)


def run(
    bits,
    cells,
    traj_flat,
    start,
    pf,
    pi,
    valid,
    *,
    shape,
    config: APFConfig,
    use_traj: bool,
    n_moving: int,
    rows: int,
    n_f: int,
    n_i: int,
):
    """The kernel on the engine's packed problem arrays (see :func:`jaxplan.apf._engine.run_batch`):
    returns ``(out_f (N, n_f), out_i (N, n_i), rec)``, the engine's lane rows per problem and
    the recorded positions: ``(N, rows, 2)``, :attr:`jaxplan.apf.Rollout.traj` as returned (the
    kernel fills each problem's tail once, when it ends), or ``(1, 2)`` with ``record="none"``."""
    _native.ensure_loaded()
    n = int(start.shape[0])
    rec_shape = (n, rows, 2) if config.record != "none" else (1, 2)
    return _call(n, n_f, n_i, rec_shape)(
        jnp.asarray(bits, jnp.uint32),
        jnp.asarray(np.asarray(cells, np.int32)),
        jnp.asarray(traj_flat, jnp.float32),
        jnp.asarray(start, jnp.float32),
        jnp.asarray(pf, jnp.float32),
        jnp.asarray(pi, jnp.int32),
        jnp.asarray(valid, bool),
        **_option_attrs(config, use_traj, n_moving, shape),
    )


def _option_attrs(config: APFConfig, use_traj: bool, n_moving: int, shape) -> dict:
    """The model's static options as the kernels' attributes (layout codes): the same
    dictionary for both handlers, decoded by name into one struct (``Options`` in apf.cc)."""
    return dict(
        h=np.int64(shape[0]),
        w=np.int64(shape[1]),
        max_steps=np.int64(config.max_steps),
        stall_window=np.int64(config.stall_window),
        record=np.int64(layout.RECORD_CODES[config.record]),
        record_every=np.int64(config.record_every),
        turn_tol=np.float32(config.turn_tol),
        repulsion=np.int64(layout.REPULSION_CODES[config.repulsion]),
        improved=np.int64(bool(config.improved)),
        goal_final=np.int64(config.goal_attraction == "final"),
        goal_scaled=np.int64(config.traj_gain == "goal_scaled"),
        rep_subgoal=np.int64(config.rep_goal == "subgoal"),
        use_traj=np.int64(bool(use_traj)),
        n_moving=np.int64(n_moving),
        rho0_max=np.float32(config.rho0_max),
    )


@functools.cache
def _force_call(n: int):
    return jax.ffi.ffi_call(_native.target("apf_force"), jax.ShapeDtypeStruct((n, 5), jnp.float32))


def force(
    words, cells, q, t, pf, pi, traj_pt, final, *, shape, config: APFConfig, use_traj: bool, n_moving: int
):
    """The kernel's force and checks at ``N`` points (for :func:`jaxplan.apf._engine.force_at`):
    ``(N, 5)`` float32 rows ``(f_r, f_c, clr_s, clr_m, hit)``; ``words`` are one map's packed
    windows, ``pf`` / ``pi`` the points' packed problem rows."""
    _native.ensure_loaded()
    return _force_call(int(q.shape[0]))(
        jnp.asarray(words, jnp.uint32),
        jnp.asarray(np.asarray(cells, np.int32)),
        jnp.asarray(q, jnp.float32),
        jnp.asarray(t, jnp.float32),
        jnp.asarray(pf, jnp.float32),
        jnp.asarray(pi, jnp.int32),
        jnp.asarray(traj_pt, jnp.float32),
        jnp.asarray(final, bool),
        **_option_attrs(config, use_traj, n_moving, shape),
    )


__all__ = ["force", "run", "supports"]
