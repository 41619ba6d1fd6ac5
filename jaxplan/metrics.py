"""Metrics: discrete Frechet distance, path symmetry, and per-run numbers (paper section 3).

What it implements. The paper judges a planner by path length, number of trajectory nodes,
search effort, smoothness (turns, turning angle) and clearance, and insists the optimal
path is *symmetric*: planning ``s -> g`` and ``g -> s`` gives the same path. Here:

* :func:`path_symmetric`: exact equality of the forward grid path and the reversed
  backward grid path (bool);
* :func:`discrete_frechet`: the discrete Frechet distance (Eiter and Mannila's coupling
  DP) between two padded point sequences, and :func:`trajectory_symmetry`, the distance
  between a forward trajectory and the reversed backward one;
* :func:`run_metrics`: one dict of arrays per run (works under ``vmap``).

JAX adaptation. The Frechet DP ``c[i, j] = max(d(i, j), min(c[i-1, j], c[i-1, j-1],
c[i, j-1]))`` has a sequential dependency along rows and columns but not along
anti-diagonals, so it runs as a ``lax.fori_loop`` over the ``N + M - 1`` anti-diagonals
``k = i + j`` (static cap), each a vectorised update of ``N`` cells from the two previous
diagonals: O((N + M) * N) work, O(N) memory, no recursion. Cells beyond the counts are
``inf`` and the answer is read at ``(n - 1, m - 1)``.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import lax
from jaxtyping import Array, ArrayLike, Bool, Float, Int

from jaxplan import apf, grid
from jaxplan import path as jpath
from jaxplan.hybrid import HybridPlan, HybridResult


class PathMetrics(NamedTuple):
    """Geometric metrics of one polyline (add a leading axis under ``vmap``)."""

    length: Float[Array, ""]  # (), float32: sum of segment lengths
    n_nodes: Int[Array, ""]  # (), int32: number of points
    n_turns: Int[Array, ""]  # (), int32: interior points where the heading changes > turn_tol
    total_turn: Float[Array, ""]  # (), float32: sum of absolute heading changes (radians)
    max_curvature: Float[Array, ""]  # (), float32: max Menger curvature over interior points
    min_clearance: Float[Array, ""]  # (), float32: min distance point -> obstacle square (inf if none)


def path_metrics(
    occ: Bool[Array, "H W"],
    points: Float[Array, "N 2"],
    n: Int[Array, ""],
    turn_tol: float = 1e-3,
    clear_cap: float | None = None,
    *,
    with_clearance: bool = True,
) -> PathMetrics:
    """Length, nodes, turns, total turning angle, max curvature, min static clearance.

    ``points`` may be a grid path (int, ``-1`` padded) or a trajectory; only the first ``n``
    rows count. Consecutive duplicate points are ignored for headings. ``clear_cap``: the
    clearance is ``min(clearance, clear_cap)`` from a window per point (see
    :func:`jaxplan.path.point_clearance`); ``None``: exact over the whole map.

    Args:
        occ: the map, ``(H, W)`` bool.
        points: ``(N, 2)`` grid path or trajectory.
        n: ``()`` the number of valid rows.
        turn_tol: heading changes above this (radians) count as turns.
        clear_cap: static bound of the clearance, or ``None``.
        with_clearance: static; ``False`` skips the clearance (``min_clearance`` is then NaN),
            for a caller that computes it elsewhere (:func:`plan_metrics`, on either backend
            through :func:`jaxplan.path.trajectory_clearance`).

    Returns:
        The :class:`PathMetrics` (``()`` fields).

    >>> import jax.numpy as jnp  # doctest: +SLOW
    >>> occ = jnp.zeros((4, 4), bool).at[3, 0].set(True)
    >>> m = path_metrics(occ, jnp.array([[0, 0], [0, 2], [2, 2]]), jnp.int32(3))
    >>> float(m.length), int(m.n_turns), round(float(m.total_turn), 4), round(float(m.min_clearance), 4)
    (4.0, 1, 1.5708, 1.5811)
    """
    occ = jnp.asarray(occ, bool)
    n = jnp.asarray(n, jnp.int32)
    pts = jpath.fill_tail(points, n)
    d = jnp.diff(pts, axis=0)
    seg = jnp.sqrt(jnp.sum(d * d, axis=-1))
    moving = seg > 1e-6
    ang = jnp.arctan2(d[:, 1], d[:, 0])

    # heading change between consecutive non-degenerate segments; the sums run in this
    # sequential scan (a fixed order: the same bits alone and in a batch)
    def scan_fn(prev, x):
        a, mv, sg = x
        has_prev, prev_a, length, total = prev
        dth = jnp.abs(jnp.arctan2(jnp.sin(a - prev_a), jnp.cos(a - prev_a)))
        turn = jnp.where(mv & has_prev, dth, 0.0)
        return (has_prev | mv, jnp.where(mv, a, prev_a), length + sg, total + turn), turn

    z = jnp.float32(0.0)
    (_, _, length, total_turn), turns = lax.scan(scan_fn, (jnp.bool_(False), z, z, z), (ang, moving, seg))
    curv = jpath.menger_curvature(pts, n)
    return PathMetrics(
        length=length,
        n_nodes=n,
        n_turns=jnp.sum(turns > turn_tol).astype(jnp.int32),
        total_turn=total_turn,
        max_curvature=jnp.max(curv),
        min_clearance=jpath.min_clearance(occ, pts, clear_cap) if with_clearance else jnp.float32(jnp.nan),
    )


def reverse_padded(points: Array, n: Int[Array, ""]) -> Array:
    """Reverse the first ``n`` rows of a padded buffer.

    Args:
        points: ``(N, ...)`` rows, of which the first ``n`` are valid.
        n: ``()`` the number of valid rows.

    Returns:
        ``(N, ...)``: rows ``n - 1, ..., 0``, then the tail repeats the new last row.
    """
    points = jnp.asarray(points)
    i = jnp.arange(points.shape[0])
    idx = jnp.clip(n - 1 - i, 0, points.shape[0] - 1)
    return jnp.where((i < n)[:, None], points[idx], points[0])


def discrete_frechet(
    p: Float[Array, "N 2"], n: Int[Array, ""], q: Float[Array, "M 2"], m: Int[Array, ""]
) -> Float[Array, ""]:
    """Discrete Frechet distance between two padded point sequences.

    Args:
        p: first sequence, ``(N, 2)`` float, of which the first ``n`` rows count.
        n: number of valid rows of ``p``, ``()`` int.
        q: second sequence, ``(M, 2)`` float, of which the first ``m`` rows count.
        m: number of valid rows of ``q``, ``()`` int.

    Returns:
        The distance between ``p[:n]`` and ``q[:m]``, ``()`` float32; ``inf`` if a count is 0.

    >>> import jax.numpy as jnp
    >>> p = jnp.array([[0.0, 0.0], [0.0, 1.0], [0.0, 2.0]])
    >>> q = jnp.array([[1.0, 0.0], [1.0, 2.0], [9.0, 9.0]])
    >>> float(discrete_frechet(p, jnp.int32(3), q, jnp.int32(2)))
    1.4142135381698608
    """
    p = jnp.asarray(p, jnp.float32)
    q = jnp.asarray(q, jnp.float32)
    n = jnp.asarray(n, jnp.int32)
    m = jnp.asarray(m, jnp.int32)
    nn, mm = p.shape[0], q.shape[0]
    i = jnp.arange(nn)
    inf = jnp.float32(jnp.inf)

    def diag(k, carry):
        prev1, prev2, ans = carry  # diagonals k-1 and k-2, indexed by i
        j = k - i
        valid = (j >= 0) & (j < m) & (i < n)
        qj = q[jnp.clip(j, 0, mm - 1)]
        d = jnp.sqrt(jnp.sum((p - qj) ** 2, axis=-1))
        up = jnp.concatenate([jnp.full((1,), inf), prev1[:-1]])  # c[i-1, j]
        left = prev1  # c[i, j-1]
        corner = jnp.concatenate([jnp.full((1,), inf), prev2[:-1]])  # c[i-1, j-1]
        best = jnp.minimum(jnp.minimum(up, left), corner)
        best = jnp.where(k == 0, 0.0, best)
        cur = jnp.where(valid, jnp.maximum(d, best), inf)
        ans = jnp.where(k == n + m - 2, cur[jnp.clip(n - 1, 0, nn - 1)], ans)
        return cur, prev1, ans

    init = (jnp.full((nn,), inf), jnp.full((nn,), inf), inf)
    _, _, ans = lax.fori_loop(0, nn + mm - 1, diag, init)
    return jnp.where((n > 0) & (m > 0), ans, inf)


@jax.jit
def path_symmetric(
    path_fwd: Int[Array, "P 2"], len_fwd: Int[Array, ""], path_bwd: Int[Array, "Q 2"], len_bwd: Int[Array, ""]
) -> Bool[Array, ""]:
    """Whether the backward grid path, reversed, equals the forward one cell by cell.

    Args:
        path_fwd: ``(P, 2)`` int cells of the forward path, -1 padded.
        len_fwd: ``()`` its length.
        path_bwd: ``(Q, 2)`` int cells of the backward path (goal to start).
        len_bwd: ``()`` its length.

    Returns:
        ``()`` bool: both found and the same cells.

    >>> import jax.numpy as jnp
    >>> f = jnp.array([[0, 0], [1, 1], [2, 1]])
    >>> bool(path_symmetric(f, jnp.int32(3), f[::-1], jnp.int32(3)))
    True
    """
    path_fwd = jnp.asarray(path_fwd)
    rev = reverse_padded(jnp.asarray(path_bwd), len_bwd)
    k = min(path_fwd.shape[0], rev.shape[0])
    i = jnp.arange(k)
    same = jnp.all((path_fwd[:k] == rev[:k]) | (i >= len_fwd)[:, None])
    return (len_fwd == len_bwd) & (len_fwd > 0) & same


@jax.jit
def trajectory_symmetry(
    traj_fwd: Float[Array, "N 2"], n_fwd: Int[Array, ""], traj_bwd: Float[Array, "M 2"], n_bwd: Int[Array, ""]
) -> Float[Array, ""]:
    """Discrete Frechet distance between a forward trajectory and the reversed backward one.

    Args:
        traj_fwd: ``(N, 2)`` float points of the forward run.
        n_fwd: ``()`` its valid points.
        traj_bwd: ``(M, 2)`` float points of the backward run (goal to start).
        n_bwd: ``()`` its valid points.

    Returns:
        ``()`` float32 distance in cells (``inf`` if a run is empty).
    """
    return discrete_frechet(traj_fwd, n_fwd, reverse_padded(traj_bwd, n_bwd), n_bwd)


def plan_metrics(
    occ: Bool[Array, "H W"],
    plan: HybridPlan | HybridResult,
    turn_tol: float = 1e-3,
    clear_cap: float | None = None,
    backend: str = "auto",
    cost: Float[Array, "H W"] | None = None,
) -> dict[str, Array]:
    """Metrics of the stage before the rollout.

    Args:
        occ: the map, ``(H, W)`` bool.
        plan: a :class:`jaxplan.hybrid.HybridPlan` or :class:`jaxplan.hybrid.HybridResult`.
        turn_tol: heading changes above this (radians) count as turns.
        clear_cap: cap of the clearance of the trajectory points; ``None`` for none.
        backend: where the trajectory's clearance is computed (:data:`jaxplan.backend.BACKENDS`,
            kernel ``"trajectory"``): the native kernel
            or the JAX code (:func:`jaxplan.path.trajectory_clearance`), the same value.
        cost: the cell costs the plan was made on (a cost map), or ``None``.

    Returns:
        ``{name: ()}``: ``search_status``, ``search_cost`` (A* path length; on a cost map its
        summed move costs), ``expanded``, ``generated``, ``grid_nodes``, ``key_nodes``,
        ``traj_nodes`` and the geometry of the trajectory points (``traj_length``,
        ``traj_turns``, ``traj_turn_angle``, ``traj_max_curvature``, ``traj_min_clearance``);
        on a cost map also ``traj_cost``, the trajectory's integrated cost
        (:func:`jaxplan.path.polyline_cost` of the points; ``nan`` if their spacing exceeds a
        cell).
    """
    m_tr = path_metrics(occ, plan.traj_points, plan.n_traj, turn_tol, clear_cap, with_clearance=False)
    clear = jpath.trajectory_clearance(occ, plan.traj_points, plan.n_traj, clear_cap, backend=backend)
    m_tr = m_tr._replace(min_clearance=clear)
    return dict(
        search_status=plan.search_status,
        search_cost=plan.search_cost,
        expanded=plan.expanded,
        generated=plan.generated,
        grid_nodes=plan.search_path_len,
        key_nodes=plan.n_nodes,
        traj_nodes=plan.n_traj,
        traj_length=m_tr.length,
        traj_turns=m_tr.n_turns,
        traj_turn_angle=m_tr.total_turn,
        traj_max_curvature=m_tr.max_curvature,
        traj_min_clearance=m_tr.min_clearance,
        **({} if cost is None else {"traj_cost": trajectory_cost(cost, plan.traj_points, plan.n_traj)}),
    )


def trajectory_cost(
    cost: Float[ArrayLike, "H W"], points: Float[Array, "N 2"], n: Int[ArrayLike, ""]
) -> Float[Array, ""]:
    """The integrated cost of the first ``n`` points (a trajectory) on the cell costs as the
    searches read them (:func:`jaxplan.grid.cost_inputs`: costs below ``2**-126`` as ``0``):
    :func:`jaxplan.path.polyline_cost` (``nan`` for a step over a cell in an axis).

    Args:
        cost: ``(H, W)`` float32 cell costs.
        points: ``(N, 2)`` float ``(row, col)`` points.
        n: ``()`` the number of valid points.

    Returns:
        ``()`` float32.
    """
    cost = jnp.asarray(cost, jnp.float32)
    read = grid.cost_inputs(jnp.zeros(cost.shape, bool), cost).cost
    return jpath.polyline_cost(read, points, n)


def rollout_metrics(ro: apf.Rollout) -> dict[str, Array]:
    """Metrics of an executed rollout, all computed while it ran (so any ``record`` mode).

    Args:
        ro: the rollout.

    Returns:
        ``{name: ()}``: ``rollout_status``, ``steps``, ``length``, ``turns``, ``turn_angle``,
        ``max_curvature``, ``min_clear_static`` (capped at ``APFConfig.rho0_max``),
        ``min_clear_moving``.
    """
    return dict(
        rollout_status=ro.status,
        steps=ro.steps,
        length=ro.length,
        turns=ro.n_turns,
        turn_angle=ro.turn_angle,
        max_curvature=ro.max_curvature,
        min_clear_static=ro.min_clear_static,
        min_clear_moving=ro.min_clear_moving,
    )


def run_metrics(
    occ: Bool[Array, "H W"],
    result: HybridResult | apf.Rollout,
    turn_tol: float = 1e-3,
    clear_cap: float | None = None,
    backend: str = "auto",
) -> dict[str, Array]:
    """Per-run metrics of one planner run (``vmap`` gives a dict of batches).

    Args:
        occ: the map the run was planned on, ``(H, W)`` bool.
        result: a :class:`jaxplan.hybrid.HybridResult` or a bare :class:`jaxplan.apf.Rollout`.
        turn_tol: heading changes above this (radians) count as turns of the trajectory
            points (:func:`plan_metrics`).
        clear_cap: cap of the trajectory points' clearance (:func:`plan_metrics`); ``None``
            for no cap.
        backend: where that clearance is computed (:func:`plan_metrics`).

    Returns:
        ``{name: ()}`` arrays: ``status``, then for a hybrid result the search counts and the
        geometry of its trajectory points (:func:`plan_metrics`), and for the executed
        rollout :func:`rollout_metrics` (length, turns, turning angle, curvature, clearances).
    """
    occ = jnp.asarray(occ, bool)
    if isinstance(result, HybridResult):
        out = dict(status=result.status, **plan_metrics(occ, result, turn_tol, clear_cap, backend))
        return dict(out, **rollout_metrics(result.rollout))
    return dict(status=result.status, **rollout_metrics(result))


def wilson_interval(successes: int | float, n: int | float, z: float = 1.96) -> tuple[float, float]:
    """Wilson score interval of a success rate.

    Args:
        successes: the number of successes.
        n: the number of trials.
        z: the normal quantile (1.96: 95 %).

    Returns:
        ``(low, high)``; ``(nan, nan)`` if ``n = 0``.

    >>> [round(v, 3) for v in wilson_interval(45, 50)]
    [0.786, 0.957]
    """
    import math

    k, n = float(successes), float(n)
    if n <= 0:
        return float("nan"), float("nan")
    p = k / n
    den = 1.0 + z * z / n
    mid = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return max(0.0, mid - half), min(1.0, mid + half)


def mcnemar_p(a_ok: ArrayLike, b_ok: ArrayLike) -> float:
    """McNemar's exact test of paired successes (two planners on the same problems): the
    two-sided binomial p-value of the discordant pairs.

    Args:
        a_ok: ``(N,)`` bool, the first planner's successes.
        b_ok: ``(N,)`` bool, the second's on the same problems.

    Returns:
        The p-value (1 when no pair is discordant).

    >>> round(mcnemar_p([True] * 9 + [False], [False] * 9 + [True]), 4)
    0.0215
    """
    import math

    import numpy as np

    a, b = np.asarray(a_ok, bool), np.asarray(b_ok, bool)
    n01, n10 = int(np.sum(a & ~b)), int(np.sum(~a & b))
    n = n01 + n10
    if n == 0:
        return 1.0
    tail = sum(math.comb(n, i) for i in range(min(n01, n10) + 1)) / 2.0**n
    return min(1.0, 2.0 * tail)


def mean_interval(x: ArrayLike, z: float = 1.96) -> tuple[float, float, float]:
    """The mean and its normal-approximation interval.

    Args:
        x: values of any shape; non-finite ones are dropped.
        z: the normal quantile (1.96: 95 %).

    Returns:
        ``(mean, low, high)``; NaNs if no value is finite.
    """
    import numpy as np

    x = np.asarray(x, np.float64).ravel()
    x = x[np.isfinite(x)]
    if x.size == 0:
        return float("nan"), float("nan"), float("nan")
    m = float(x.mean())
    half = z * float(x.std(ddof=1)) / np.sqrt(x.size) if x.size > 1 else 0.0
    return m, m - half, m + half


def batch_run_metrics(occ: Bool[Array, "B H W"], result: HybridResult | apf.Rollout) -> dict[str, Array]:
    """:func:`run_metrics` over a leading batch axis (maps and results batched together).

    Args:
        occ: ``(B, H, W)`` bool maps.
        result: a batched :class:`jaxplan.hybrid.HybridResult` or :class:`jaxplan.apf.Rollout`.

    Returns:
        ``{name: (B,)}``.
    """
    return jax.vmap(run_metrics)(occ, result)


__all__ = [
    "PathMetrics",
    "batch_run_metrics",
    "path_metrics",
    "mcnemar_p",
    "mean_interval",
    "wilson_interval",
    "plan_metrics",
    "rollout_metrics",
    "discrete_frechet",
    "path_symmetric",
    "reverse_padded",
    "run_metrics",
    "trajectory_cost",
    "trajectory_symmetry",
]
