"""APF parameters (traced), configuration (static), the rollout result, and input validation.

:class:`APFParams` holds everything a sweep may vary (one scalar per field; ``vmap`` over any
of them). :class:`APFConfig` fixes shapes, loop caps and the variant of the planner; it is
hashable and changing it recompiles. :data:`RANGES` is the one place that says which
values are legal: the public entry points check concrete inputs against it
(:func:`check_params`: ``ValueError`` naming the parameter), and the rollout engine
evaluates :func:`params_valid`, the same rules on traced values, so a bad lane inside
``jit`` / ``vmap`` ends at step 0 with ``Status.INVALID_INPUT``.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Float, Int

from jaxplan._checks import Bound, Range, check_ranges, holds, number_text, ranges_valid
from jaxplan.backend import BACKENDS
from jaxplan.native import layout

REPULSION_MODES = tuple(layout.REPULSION_CODES)  # ("sum", "nearest")
"""The values of ``APFConfig.repulsion``: the sum over the window's cells within ``rho0``, or
the nearest cell only."""
GOAL_ATTRACTION = ("always", "final")
"""The values of ``APFConfig.goal_attraction`` (fusion): the goal attracts ``"always"`` or only
at the ``"final"`` sub-goal."""
TRAJ_GAINS = ("goal_scaled", "constant")
REP_GOALS = ("goal", "subgoal")
RECORD_MODES = ("full", "every_k", "none")
"""The values of ``APFConfig.record``: every step, every k-th step, or the final point only."""
BORDERS = ("wall", "open")
"""The values of ``APFConfig.border``: cells outside the map repel like obstacles (``"wall"``)
or not (``"open"``)."""


class APFParams(NamedTuple):
    """Traced APF parameters (each a scalar; ``vmap`` over any of them). Table 3 defaults.

    Each field has a closed finite range (:data:`RANGES`: gains and lengths at most 1e6, the
    fields the model divides by at least 1e-6), inside which the model's float32 arithmetic
    stays finite on maps up to 2^24 cells a side, but for the squared norm of an extreme force,
    whose inf gives an exact zero step (docs/concepts/status.md, "The ranges of the rollouts'
    inputs"); outside it a rollout is refused (``ValueError``) or,
    traced, ends at step 0 with ``INVALID_INPUT``, on both backends.
    """

    k_att: Float[Array, ""] | float = 20.0  # (), float32: goal attraction gain (eq. 15), in [0, 1e6]
    k_rep: Float[Array, ""] | float = 20.0  # (), float32: repulsion gain (eq. 17, 21), in [0, 1e6]
    rho0: Float[Array, ""] | float = 2.0  # (), float32: repulsion radius, in [1e-6, config.rho0_max]
    k_att_tra: Float[Array, ""] | float = (
        3.0  # (), float32: trajectory-point attraction (eq. 25), in [0, 1e6]
    )
    rho0_tra: Float[Array, ""] | float = 1.0  # (), float32: sub-goal advance radius (eq. 25), in [0, 1e6]
    step_apf: Float[Array, ""] | float = 0.05  # (), float32: fixed step length (cells), in [1e-6, 1e6]
    goal_tol: Float[Array, ""] | float = 0.1  # (), float32: reached when within this of the goal, in [0, 1e6]
    stall_ratio: Float[Array, ""] | float = 0.1  # (), float32: stall if displacement over the
    #   window < stall_ratio * stall_window * step_apf, in [0, 1e6]
    robot_speed: Float[Array, ""] | float = 1.0  # (), float32: cells per time unit (sets dt), in [1e-6, 1e6]
    eps: Float[Array, ""] | float = 1e-3  # (), float32: clamp of d(q, q_r) and d(q, q_g), in [1e-6, 1e6]


class APFConfig(NamedTuple):
    """Static APF configuration (hashable; changing it recompiles).

    ``lanes`` and ``refill_every`` only tune the JAX batch engine (how many problems run side
    by side and how often finished lanes take new ones); results do not depend on them.
    ``backend`` picks the implementation of the rollouts: ``"native"`` (the C++ kernel of
    :mod:`jaxplan.apf`: problems run independently on the CPU threads, sixteen at a
    time in vector lanes where the CPU has AVX-512, eight where it has AVX2), ``"jax"`` (the XLA
    engine of :mod:`jaxplan.apf`, any device) or ``"auto"`` (native on a CPU when the
    kernel is built, else JAX; :mod:`jaxplan.backend`). Both run the same model in the same
    float32 operations and give the same results bit for bit, batched or alone (see
    :mod:`jaxplan.apf`).
    """

    max_steps: int = 2000  # rollout cap
    rho0_max: float = 2.0  # largest rho0 the repulsion window must cover (window half k = ceil + 1)
    repulsion: str = "sum"  # "sum" over window cells within rho0, or "nearest" only
    improved: bool = True  # eq. (21) improved repulsion (False: classic eq. 17)
    border: str = "wall"  # "wall": cells outside the map repel like obstacles; "open": they do not
    stall_window: int = 160  # steps over which net displacement is measured (8 cells at step 0.05)
    goal_attraction: str = "final"  # fusion only: goal attracts only at the "final" sub-goal, or "always"
    traj_gain: str = "goal_scaled"  # fusion only: k_att_tra * d(q, q_g) (eq. 25) or "constant"
    rep_goal: str = "goal"  # fusion only: sqrt factor of eq. 21 uses the final "goal" or the "subgoal"
    # (see jaxplan.hybrid for the reading of eq. 25 behind the three fusion options)
    record: str = "full"  # trajectory kept: "full" (every step), "every_k" or "none" (final point)
    record_every: int = 10  # the k of record="every_k"
    turn_tol: float = 1e-3  # heading changes above this (radians) count as turns
    lanes: int | None = None  # engine: problems side by side (None: about N / 4, at most 4096)
    refill_every: int = 8  # engine: steps between two refills of finished lanes
    backend: str = "auto"  # "auto" (native C++ kernel on CPU when built), "native" or "jax"


DEFAULT_CONFIG = APFConfig()
"""``APFConfig()``: the defaults of every rollout."""

# the field order is the kernels' (jaxplan.native.layout.PARAMS, their header is generated from it)
if APFParams._fields != layout.PARAMS:  # pragma: no cover - a contract broken by an edit
    raise RuntimeError(f"APFParams fields {APFParams._fields} differ from jaxplan.native.layout.PARAMS")


class Rollout(NamedTuple):
    """Result of one APF rollout (add a leading batch axis under ``vmap``).

    Every metric is computed while the robot moves, so it is there whatever ``record`` is.
    """

    traj: Float[Array, "R 2"]  # (R, 2), float32: recorded positions, tail repeats the last
    #   (R = max_steps + 1 for record="full", ceil(max_steps / k) + 1 for "every_k", 1 for "none")
    n_points: Int[Array, ""]  # (), int32: valid rows of traj
    steps: Int[Array, ""]  # (), int32: steps taken
    status: Int[Array, ""]  # (), int32: OK / COLLISION / STALLED / OUT_OF_STEPS / INVALID_INPUT
    final: Float[Array, "2"]  # (2,), float32: final position (row, col)
    length: Float[Array, ""]  # (), float32: travelled length (sum of step lengths)
    turn_angle: Float[Array, ""]  # (), float32: sum of heading changes between steps (radians)
    n_turns: Int[Array, ""]  # (), int32: heading changes above config.turn_tol
    max_curvature: Float[Array, ""]  # (), float32: max three-point (Menger) curvature of the path
    min_clear_static: Float[Array, ""]  # (), float32: min distance to a static square (capped at rho0_max;
    #   with border="wall" the cells outside the map count)
    min_clear_moving: Float[Array, ""]  # (), float32: min distance to a moving square (inf if M = 0)
    subgoal: Int[Array, ""]  # (), int32: final trajectory-point index (fusion; 0 for plain APF)


def default_params(**overrides: float | Array) -> APFParams:
    """The paper's Table 3 gains as float32 arrays.

    Args:
        **overrides: :class:`APFParams` fields to set instead (``k_rep=5.0``); an array
            value gives a batched ``APFParams`` for ``vmap``.

    Returns:
        The :class:`APFParams`, every field a float32 array.

    >>> p = default_params(k_rep=5.0)
    >>> float(p.k_att), float(p.k_rep)
    (20.0, 5.0)
    """
    return APFParams(**{k: jnp.float32(v) for k, v in APFParams()._replace(**overrides)._asdict().items()})


def as_f32(params: APFParams) -> APFParams:
    """Every field as a float32 array.

    Args:
        params: the gains, each field a Python number or an array (any shape: a batched
            ``APFParams`` stays batched).

    Returns:
        The same :class:`APFParams` with every field converted by
        ``jnp.asarray(v, jnp.float32)``.
    """
    return APFParams(*(jnp.asarray(v, jnp.float32) for v in params))


def window_half(config: APFConfig) -> int:
    """Half width of the static repulsion window.

    Args:
        config: the configuration whose ``rho0_max`` the window must cover.

    Returns:
        ``k = ceil(rho0_max) + 1``: the window is ``(2k + 1) x (2k + 1)`` cells.
    """
    return int(math.ceil(config.rho0_max)) + 1


def record_rows(config: APFConfig) -> int:
    """Rows ``R`` of :attr:`Rollout.traj` for ``config.record``."""
    if config.record == "full":
        return int(config.max_steps) + 1
    if config.record == "every_k":
        return -(-int(config.max_steps) // int(config.record_every)) + 1
    return 1


# --------------------------------------------------------------------------------------
# Validation: one set of rules, checked on concrete values (raise) and traced ones (status)
# --------------------------------------------------------------------------------------

GAIN_MAX = 1e6
"""The largest gain, distance, length, ratio or speed (every :class:`APFParams` field but
``rho0``, capped by ``APFConfig.rho0_max``; the moving obstacles' speeds too)."""
DIVISOR_MIN = 1e-6
"""The smallest value of the fields the model divides by, or by whose square root it divides
(``rho0``, ``step_apf``'s clock ``step_apf / robot_speed``, ``robot_speed``, ``eps``)."""
MOVING_COORD_MAX = 1e9
"""The largest ``|coordinate|`` of a moving obstacle's segment end (maps reach 2^24 cells a
side; 1e9 keeps every squared distance to it below float32's largest value)."""

RANGES = {
    "k_att": Range(0.0, GAIN_MAX),
    "k_rep": Range(0.0, GAIN_MAX),
    "rho0": Range(DIVISOR_MIN, None),
    "k_att_tra": Range(0.0, GAIN_MAX),
    "rho0_tra": Range(0.0, GAIN_MAX),
    "step_apf": Range(DIVISOR_MIN, GAIN_MAX),
    "goal_tol": Range(0.0, GAIN_MAX),
    "stall_ratio": Range(0.0, GAIN_MAX),
    "robot_speed": Range(DIVISOR_MIN, GAIN_MAX),
    "eps": Range(DIVISOR_MIN, GAIN_MAX),
}
"""Field -> ``Range(lowest, highest)`` legal value, both allowed (``None``: ``APFConfig.rho0_max``).
Inside these ranges the model's float32 arithmetic stays finite on maps up to 2^24 cells a
side (the concepts page on status codes, "The ranges"), so both backends compute one result;
:func:`check_params` refuses a value outside, and :func:`params_valid` marks its lane: both
read this one table."""
if tuple(RANGES) != APFParams._fields:  # pragma: no cover - a contract broken by an edit
    raise RuntimeError("apf.RANGES must list the APFParams fields in their order")


def _bounds(config: APFConfig) -> dict[str, Bound]:
    """The bound of ``rho0`` that ``config`` sets."""
    return {"rho0": Bound(config.rho0_max, "rho0_max", " (raise APFConfig.rho0_max to sweep larger radii)")}


def check_config(config: APFConfig) -> None:
    """Raise ``ValueError`` for an unusable static configuration.

    Args:
        config: the static configuration to check.

    Raises:
        ValueError: a string option (``repulsion``, ``goal_attraction``, ``traj_gain``,
            ``rep_goal``, ``record``, ``border``, ``backend``) outside its allowed values;
            ``max_steps`` not an integer >= 0; ``stall_window``, ``record_every``,
            ``lanes`` (unless ``None``) or ``refill_every`` not an integer >= 1; or
            ``rho0_max`` not a finite number > 0.
    """
    choices = {
        "repulsion": REPULSION_MODES,
        "goal_attraction": GOAL_ATTRACTION,
        "traj_gain": TRAJ_GAINS,
        "rep_goal": REP_GOALS,
        "record": RECORD_MODES,
        "border": BORDERS,
        "backend": BACKENDS,
    }
    for name, allowed in choices.items():
        if getattr(config, name) not in allowed:
            raise ValueError(f"APFConfig.{name} must be one of {allowed}, got {getattr(config, name)!r}")
    for name in ("max_steps", "stall_window", "record_every", "lanes", "refill_every"):
        v = getattr(config, name)
        if v is None and name == "lanes":
            continue
        if int(v) != v or v < (0 if name == "max_steps" else 1):
            raise ValueError(
                f"APFConfig.{name} must be an integer >= {0 if name == 'max_steps' else 1}, got {v!r}"
            )
    if not (math.isfinite(config.rho0_max) and config.rho0_max > 0):
        raise ValueError(f"APFConfig.rho0_max must be a finite number > 0, got {config.rho0_max!r}")


def check_params(params: APFParams, config: APFConfig = DEFAULT_CONFIG) -> None:
    """Check the gains; concrete values only (arrays element-wise, so a batched
    ``APFParams`` is checked whole); tracers are skipped (the engine gives such lanes
    ``INVALID_INPUT``).

    Args:
        params: the gains.
        config: the configuration (``rho0`` must be at most ``config.rho0_max``).

    Raises:
        ValueError: naming the first field of ``params`` outside its range.

    >>> check_params(APFParams(k_rep=-1.0))
    Traceback (most recent call last):
    ...
    ValueError: APFParams.k_rep must be a finite number in [0, 1e6] (got -1.0)
    """
    check_ranges("APFParams", RANGES, params, _bounds(config))


def params_valid(params: APFParams, config: APFConfig) -> Bool[Array, "..."]:
    """The rules of :func:`check_params` on (traced) arrays: True where every field is legal."""
    return ranges_valid(RANGES, params, _bounds(config))


def moving_valid(
    moving_ends: Float[ArrayLike, "*B M 2 2"], moving_speed: Float[ArrayLike, "*B M"], xp: Any = jnp
) -> tuple[Bool[Array, "*B"], Bool[Array, "*B"]]:
    """Per problem, whether every moving obstacle is in range: segment ends ``(..., M, 2, 2)``
    within ``[-MOVING_COORD_MAX, MOVING_COORD_MAX]``, speeds ``(..., M)`` in ``[0, GAIN_MAX]``
    (float32 values, NaN and inf out). One rule for every door and lane: :func:`check_moving`
    (concrete), the engine's ``INVALID_INPUT`` lanes (both backends) and the baselines'.

    Args:
        moving_ends: ``(..., M, 2, 2)`` float32 segment ends.
        moving_speed: ``(..., M)`` float32 speeds.
        xp: ``numpy`` (concrete values) or ``jax.numpy`` (traced).

    Returns:
        ``(ends_ok, speed_ok)``, ``(...)`` bool each.
    """
    c = xp.float32(MOVING_COORD_MAX)
    ends_ok = xp.all(holds(moving_ends, -c, c), axis=(-3, -2, -1))
    speed_ok = xp.all(holds(moving_speed, xp.float32(0.0), xp.float32(GAIN_MAX)), axis=-1)
    return ends_ok, speed_ok


def check_moving(moving_ends, moving_speed) -> None:
    """Raise ``ValueError`` unless the (concrete) moving obstacles are in range
    (:func:`moving_valid`); shapes ``(M, 2, 2)`` and ``(M,)``."""
    me, ms = np.asarray(moving_ends, np.float64), np.asarray(moving_speed, np.float64)
    if me.ndim != 3 or me.shape[1:] != (2, 2) or ms.shape != me.shape[:1]:
        raise ValueError(f"moving_ends must be (M, 2, 2) and moving_speed (M,), got {me.shape}, {ms.shape}")
    with np.errstate(over="ignore"):
        ends_ok, speed_ok = moving_valid(me.astype(np.float32), ms.astype(np.float32))
    if not ends_ok:
        bad = me[~holds(me.astype(np.float32), -MOVING_COORD_MAX, MOVING_COORD_MAX)].ravel()[0]
        raise ValueError(
            f"moving_ends must be in [{number_text(-MOVING_COORD_MAX)}, {number_text(MOVING_COORD_MAX)}] (got {float(bad)!r})"
        )
    if not speed_ok:
        bad = ms[~holds(ms.astype(np.float32), 0.0, GAIN_MAX)].ravel()[0]
        raise ValueError(
            f"moving_speed must be in [0, {number_text(GAIN_MAX)}] cells per time unit (got {float(bad)!r})"
        )


def check_point(value, shape: tuple[int, int], name: str) -> np.ndarray:
    """Validate a concrete ``(row, col)`` point (int cell or float position) inside the map."""
    v = np.asarray(value, np.float64)
    if v.shape != (2,) or not np.all(np.isfinite(v)):
        raise ValueError(f"{name} must be a finite (row, col) pair, got {value!r}")
    cell = np.floor(v + 0.5)
    if not (0 <= cell[0] < shape[0] and 0 <= cell[1] < shape[1]):
        raise ValueError(f"{name}={tuple(v.tolist())} is outside the map of shape {tuple(shape)}")
    return v.astype(np.float32)


__all__ = [
    "BORDERS",
    "APFConfig",
    "APFParams",
    "DEFAULT_CONFIG",
    "DIVISOR_MIN",
    "GAIN_MAX",
    "GOAL_ATTRACTION",
    "MOVING_COORD_MAX",
    "RECORD_MODES",
    "RANGES",
    "REPULSION_MODES",
    "Rollout",
    "as_f32",
    "check_config",
    "check_moving",
    "check_params",
    "check_point",
    "default_params",
    "moving_valid",
    "params_valid",
    "record_rows",
    "window_half",
]
