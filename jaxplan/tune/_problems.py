"""Problem sets: random maps of the sweep runner's draw with their (fixed) search and
smoothing stage.

Maps. Train, validation and test maps are disjoint index ranges (:data:`SPLIT_OFFSETS`) of
the sweep runner's draw (:func:`jaxplan.sweep.problems_for`: map ``i`` from
``fold_in(key(seed), i)``, any of its generators), so the grid baseline
(:func:`grid_baseline`, :func:`jaxplan.sweep.run_sweep` over the first training maps) and
the tuner see the same maps, and the test maps are never seen by either.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import numpy as np
from jaxtyping import Array, Bool, Float, Int

from jaxplan import hybrid
from jaxplan.status import Status
from jaxplan.tune._settings import CHUNK, SPLIT_OFFSETS, TuneSettings, families, prepare_config
from jaxplan.tune._settings import sweep_spec as settings_sweep_spec


class Problems(NamedTuple):
    """Solvable random problems and their search / smoothing stage (leading axis N)."""

    occ: Bool[Array, "N H W"]  # (N, H, W), bool: obstacles
    start: Int[Array, "N 2"]  # (N, 2), int32: (row, col)
    goal: Int[Array, "N 2"]  # (N, 2), int32
    plan: hybrid.HybridPlan  # every field with a leading N: A*, pruning, smoothing, trajectory
    traj: Float[Array, "N T 2"]  # (N, T, 2), float32: trajectory points trimmed to the longest
    index: Int[Array, "N"]  # (N,), int32: map index in the sweep runner's draw (SPLIT_OFFSETS)
    moving_ends: Float[Array, "N M 2 2"]  # (N, M, 2, 2), float32: moving obstacles' segments (M = 0: none)
    moving_speed: Float[Array, "N M"]  # (N, M), float32: their speeds (cells per time unit)
    cost: Float[Array, "N C D"]  # (N, H, W), float32: cell costs (TuneSettings.costs), lethal +inf;
    #   (N, 0, 0) on binary maps

    @property
    def has_costs(self) -> bool:
        """Whether the problems are on cost maps."""
        return self.cost.shape[-1] > 0


def take(problems: Problems, idx) -> Problems:
    """The problems ``idx`` (an index array) of a set, in one compiled program per shape."""
    return _take(problems, np.asarray(idx))


@jax.jit
def _take(problems: Problems, idx) -> Problems:
    return jax.tree.map(lambda x: x[idx], problems)


def chunks(n: int):
    """``(lo, hi, idx)`` per chunk of ``c`` problems (``CHUNK``, or the power of two >= ``n``
    if fewer: one compilation for every ``n >= CHUNK``); ``idx`` pads the last chunk with its
    last row."""
    c = min(CHUNK, max(8, 1 << max(n - 1, 0).bit_length()))
    for lo in range(0, n, c):
        hi = min(lo + c, n)
        yield lo, hi, np.minimum(np.arange(lo, lo + c), hi - 1)


_JIT_CACHE: dict = {}


def cached(name, config, build):
    """One jitted function per (name, static config): a run compiles each once."""
    key = (name, config)
    if key not in _JIT_CACHE:
        _JIT_CACHE[key] = build()
    return _JIT_CACHE[key]


def sweep_spec(settings: TuneSettings, n_maps: int, params: dict | None = None):
    """The :class:`jaxplan.sweep.SweepSpec` whose maps are the run's (same seed, generator,
    size and density; the fusion / APF kind of the planner, its rollout cap): with ``params``
    the grid of the baseline sweep, whose ``n_maps`` maps are the first training maps."""
    return settings_sweep_spec(settings, n_maps, params)  # defined with the settings it reads


def concat_problems(parts: list[Problems]) -> Problems:
    """Several problem sets of one map size as one (trajectory points trimmed to the longest
    of all; ``index`` keeps each set's own map indices)."""
    import jax
    import jax.numpy as jnp

    plan = jax.tree.map(lambda *xs: jnp.concatenate(xs), *[p.plan for p in parts])
    t_cap = max(p.traj.shape[1] for p in parts)
    return Problems(
        occ=jnp.concatenate([p.occ for p in parts]),
        start=jnp.concatenate([p.start for p in parts]),
        goal=jnp.concatenate([p.goal for p in parts]),
        plan=plan,
        traj=plan.traj_points[:, :t_cap],
        index=jnp.concatenate([p.index for p in parts]),
        moving_ends=jnp.concatenate([p.moving_ends for p in parts]),
        moving_speed=jnp.concatenate([p.moving_speed for p in parts]),
        cost=jnp.concatenate([p.cost for p in parts]),
    )


def map_costs(settings: TuneSettings, occ):
    """The cell costs of maps ``occ`` ``(N, H, W)`` under ``settings.costs`` (the sweep's
    inflation costs, :func:`jaxplan.sweep.sweep_costs`): ``(N, H, W)`` float32, ``(N, 0, 0)``
    without costs."""
    import jax.numpy as jnp

    from jaxplan.sweep import COST_FIELDS, sweep_costs

    opts = settings.cost_options()
    if not opts:
        return jnp.zeros((occ.shape[0], 0, 0), jnp.float32)
    static = {"costs": "inflation", "max_inflation": int(opts["max_inflation"])}
    outer = {k: jnp.float32(opts[k]) for k in COST_FIELDS}
    fn = cached(
        "costs",
        static["max_inflation"],
        lambda: jax.jit(jax.vmap(lambda o, v: sweep_costs(static, o, v), (0, None))),
    )
    return fn(jnp.asarray(occ), outer)


def make_problems(settings: TuneSettings, split: str, n: int, *, config=None) -> Problems:
    """Draw the ``n`` maps of ``split`` ("train", "val" or "test": maps ``SPLIT_OFFSETS[split]
    + i`` of the sweep runner's draw, :func:`jaxplan.sweep.problems_for`), run
    :func:`jaxplan.hybrid.prepare` (Table 3 search and smoothing; on the maps' costs with
    ``settings.costs``, :func:`map_costs`) on each, and keep those
    whose search found a path and whose start is not the goal (the others cannot be reached
    by any gain; success rates are over the kept ones). With several families
    (``generator="clutter+traps"``) ``n // k`` maps are drawn from each (the first ``n % k``
    families one more) and the sets concatenated (:func:`concat_problems`).

    >>> s = TuneSettings(size=10, density=0.15)  # doctest: +SLOW
    >>> pb = make_problems(s, "val", 8)
    >>> pb.occ.shape[1:], bool((pb.plan.search_status == 0).all()), int(pb.index[0]) >= 10**6
    ((10, 10), True, True)
    """
    import jax
    import jax.numpy as jnp

    from jaxplan.sweep import problems_for

    if split not in SPLIT_OFFSETS:
        raise ValueError(f"split must be one of {', '.join(SPLIT_OFFSETS)}, got {split!r}")
    fams = families(settings)
    if len(fams) > 1:  # n // k maps of each family (the first n % k families one more)
        parts = [
            make_problems(
                settings._replace(generator=g), split, n // len(fams) + (j < n % len(fams)), config=config
            )
            for j, g in enumerate(fams)
            if n // len(fams) + (j < n % len(fams)) > 0
        ]
        return concat_problems(parts)
    size, density = settings.size, settings.density
    drawn = SPLIT_OFFSETS[split] + np.arange(n)
    config = prepare_config(settings) if config is None else config
    occ, start, goal = problems_for(sweep_spec(settings, n), drawn)
    base = hybrid.default_params()
    cost = map_costs(settings, occ)
    on_costs = cost.shape[-1] > 0
    prep = cached(
        "prepare",
        (config, size, on_costs),
        lambda: jax.jit(
            jax.vmap(
                lambda o, s, g, c, p: hybrid.prepare(o, s, g, p, config=config, cost=c if on_costs else None),
                (0, 0, 0, 0, None),
            )
        ),
    )
    parts = []
    for lo, hi, idx in chunks(n):
        out = prep(occ[idx], start[idx], goal[idx], cost[idx], base)
        parts.append(jax.tree.map(lambda x, m=hi - lo: x[:m], out))
    plan = jax.tree.map(lambda *xs: jnp.concatenate(xs), *parts)
    keep = (plan.search_status == Status.OK) & ~plan.traj_overflow & (plan.n_traj >= 2)
    keep = np.nonzero(np.asarray(keep & jnp.any(start != goal, axis=-1)))[0]
    if keep.size == 0:
        raise ValueError(
            f"none of the {n} {split} problems drawn is solvable ({settings.generator}, size {size}, "
            f"density {density})"
        )
    n_pts = int(np.asarray(plan.n_traj)[keep].max())
    t_cap = min(-(-n_pts // 8) * 8, plan.traj_points.shape[1])
    plan = jax.tree.map(lambda x: x[keep], plan)
    ends, speed = moving_obstacles(settings, drawn[keep], occ[keep], start[keep])
    return Problems(
        occ=occ[keep],
        start=start[keep],
        goal=goal[keep],
        plan=plan,
        traj=plan.traj_points[:, :t_cap],
        index=jnp.asarray(drawn[keep], jnp.int32),
        moving_ends=ends,
        moving_speed=speed,
        cost=cost[keep],
    )


#: fold_in tag of the moving obstacles' key of a map (``fold_in(fold_in(key(seed), i), MOVING_TAG)``)
MOVING_TAG = 0x6D6F76


def moving_obstacles(settings: TuneSettings, indices, occ, start):
    """The moving obstacles of maps ``indices`` (``settings.moving``: the keyword arguments of
    :func:`jaxplan.maps.moving`; empty: none, ``(n, 0, 2, 2)`` and ``(n, 0)``).
    Map ``i``'s come from ``fold_in(fold_in(key(seed), i), MOVING_TAG)``, so they are the
    same for a map whatever else is drawn."""
    import jax
    import jax.numpy as jnp

    from jaxplan.maps import moving

    n = len(indices)
    if not settings.moving:
        return jnp.zeros((n, 0, 2, 2), jnp.float32), jnp.zeros((n, 0), jnp.float32)
    kw = dict(settings.moving)
    if "speed" in kw:
        kw["speed"] = tuple(float(v) for v in kw["speed"])
    root = jax.random.key(settings.seed)
    keys = jax.vmap(lambda i: jax.random.fold_in(jax.random.fold_in(root, i), MOVING_TAG))(
        jnp.asarray(indices, jnp.uint32)
    )
    return jax.vmap(lambda k, o, s: moving(k, o, s, **kw))(keys, occ, start)


def problem_sets(settings: TuneSettings, n_test: int = 0):
    """Train, validation (and test, if ``n_test``) problems of a run and the minibatch key.

    The three splits are disjoint ranges of the sweep runner's map draw (``SPLIT_OFFSETS``:
    train maps ``0 ..``, validation ``10^6 ..``, test ``2 * 10^6 ..``, map ``i`` from
    ``fold_in(key(seed), i)``); the minibatches come from ``fold_in(key(seed), 2^31)``.
    """
    import jax

    config = prepare_config(settings)
    train = make_problems(settings, "train", settings.n_train, config=config)
    val = make_problems(settings, "val", settings.n_val, config=config)
    test = make_problems(settings, "test", n_test, config=config) if n_test else None
    return train, val, test, jax.random.fold_in(jax.random.key(settings.seed), 2**31)


def resolve_max_steps(settings: TuneSettings, *sets: Problems | None) -> TuneSettings:
    """``settings`` with a derived rollout cap (``max_steps`` 0) made concrete: the cap
    :func:`jaxplan.planner.step_cap` gives the longest trajectory of ``sets`` (the run's train,
    validation and test problems) at Table 3's ``step_apf``, as ``jaxplan plan`` derives one
    per problem; one cap for the whole run, so that every method (and the grid's sweep) runs
    the same planner. A set cap (``max_steps`` > 0) is kept.

    >>> s = TuneSettings(size=10, max_steps=0)
    >>> pb = make_problems(s, "val", 8)
    >>> resolve_max_steps(s, pb, None).max_steps
    2048
    """
    if settings.max_steps:
        return settings
    from jaxplan import apf
    from jaxplan.planner import step_cap

    longest = max(float(np.asarray(p.plan.traj_length).max()) for p in sets if p is not None)
    return settings._replace(max_steps=step_cap(longest, float(apf.default_params().step_apf)))


__all__ = [
    "Problems",
    "concat_problems",
    "make_problems",
    "map_costs",
    "moving_obstacles",
    "problem_sets",
    "resolve_max_steps",
    "sweep_spec",
]
