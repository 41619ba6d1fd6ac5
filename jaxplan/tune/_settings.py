"""What a tuning run depends on: the tunable gains, the default grid, the map splits, the
settings (:class:`TuneSettings`, validated by :func:`check_settings`) and the
parametrisation of the tuned gains.

Parametrisation (:class:`Space`). Positive gains are optimised as logarithms; ``rho0`` as
``rho0 = rho0_min + (rho0_max - rho0_min) * sigmoid(u)``, so it stays in ``(rho0_min,
APFConfig.rho0_max)``, inside the repulsion window (``rho0 = rho0_max`` itself, Table 3's
2.0, is not reachable: the start moves to 98 % of the range, 1.965).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from jaxplan import apf, hybrid
from jaxplan._checks import Range, check_number
from jaxplan.apf import APFConfig, APFParams
from jaxplan.tune._surrogate import DEFAULT_SURROGATE, SurrogateConfig

TUNABLE = ("k_att", "k_rep", "rho0", "k_att_tra", "rho0_tra", "step_apf")
"""Gains the surrogate can tune (all are APFParams fields)."""
DEFAULT_TUNED = {
    "hybrid": ("k_att", "k_rep", "rho0", "k_att_tra"),
    "apf": ("k_att", "k_rep", "rho0"),
}
"""What is tuned by default, per planner (APF alone has no trajectory points). ``rho0_tra`` is
held at Table 3's 1.0 unless asked (``--tune``): its gradient exists only through the
order-free soft sub-goal switch, which rewards a longer look-ahead than the real index rule
tolerates; tuning it sent it to 1.6-2.9 and the held-out success to 0.52 (25 % density) and
0.95 (traps), against 1.00 and 1.00 with it held (the gain tuning benchmark page)."""
PLANNERS = tuple(DEFAULT_TUNED)
"""The planners ``jaxplan tune`` tunes."""
GENERATORS = ("clutter", "traps", "rectangles", "rooms", "maze", "passages", "mixture")
"""Map generators (the sweep runner's: "clutter" is uniform at ``density``, the others are
:data:`jaxplan.maps.GENERATORS`, e.g. "traps" for concave traps)."""
SPLIT_OFFSETS = {"train": 0, "val": 1_000_000, "test": 2_000_000}
"""Map ``i`` of a split is map ``offset + i`` of the sweep runner's draw
``fold_in(key(seed), .)``; train maps start at 0, so a sweep of ``n`` maps with the same seed
runs the first ``n`` of them."""
GRID = {
    "hybrid": {
        "k_att": [10.0, 20.0, 40.0, 80.0],
        "k_rep": [2.5, 5.0, 10.0, 20.0],
        "rho0": [0.5, 1.0, 1.5, 2.0],
        "k_att_tra": [1.5, 3.0, 6.0, 12.0],
        "rho0_tra": [0.5, 1.0, 1.5, 2.0],
    },
    "apf": {
        "k_att": [10.0, 20.0, 40.0, 80.0],
        "k_rep": [2.5, 5.0, 10.0, 20.0],
        "rho0": [0.5, 1.0, 1.5, 2.0],
    },
}
"""The default grid of the baseline sweep, per planner: 4 values per tuned gain (4^5 = 1024
cells for the fusion, 4^3 = 64 for APF), factor-2 steps around Table 3 (k_rep toward the
smaller values that the project's earlier sweep, figures/apf_sweep_summary.md, found best;
rho0 within the window rho0_max = 2)."""
FAMILIES = {
    "clutter25-64": dict(generator="clutter", density=0.25),
    "clutter35-64": dict(generator="clutter", density=0.35),
    "traps-clutter-64": dict(
        generator="mixture",
        generator_params={
            "base": "traps",
            "n": 8,
            "min_size": 6,
            "max_size": 14,
            "density": 0.08,
            "min_sep": 20,
        },
    ),
    "rooms-64": dict(generator="rooms", generator_params={"room": 8, "door": 1, "min_sep": 20}),
    "maze-64": dict(generator="maze", generator_params={"min_sep": 20}),
    "passages-64": dict(generator="passages", generator_params={"n": 3, "gap": 1, "min_sep": 20}),
    "goal-wall-64": dict(
        generator="rectangles",
        generator_params={"n": 24, "min_side": 2, "max_side": 8, "min_sep": 20, "goal_at_wall": True},
    ),
    "moving-64": dict(
        generator="clutter",
        density=0.1,
        moving={"n": 24, "min_len": 6, "max_len": 16, "speed": (1.0, 2.0), "clear": 4.0},
    ),
    "moving-slow-64": dict(
        generator="clutter",
        density=0.1,
        moving={"n": 48, "min_len": 6, "max_len": 16, "speed": (0.25, 0.75), "clear": 4.0},
    ),
    "moving-clutter25-64": dict(
        generator="clutter",
        density=0.25,
        moving={"n": 16, "min_len": 6, "max_len": 16, "speed": (0.5, 1.5), "clear": 4.0},
    ),
    "moving-rooms-64": dict(
        generator="rooms",
        generator_params={"room": 8, "door": 2, "min_sep": 20},
        moving={"n": 16, "min_len": 4, "max_len": 10, "speed": (0.5, 1.5), "clear": 4.0},
    ),
    "moving-passages-64": dict(
        generator="passages",
        generator_params={"n": 3, "gap": 2, "min_sep": 20},
        moving={"n": 12, "min_len": 4, "max_len": 10, "speed": (0.5, 1.5), "clear": 4.0},
    ),
}
"""Map families of the tuning benchmarks (:func:`family_settings`): each a generator setting
on 64 x 64 maps with a rollout cap derived from the run's maps (``max_steps`` 0:
:func:`jaxplan.tune.resolve_max_steps`, the cap ``jaxplan plan`` would give the longest
trajectory; ``max_steps=1500``, the sweep runner's cap, i.e. 75 cells of travel at
``step_apf`` 0.05, binds on the longer paths of the families), and the splits of
:data:`SPLIT_OFFSETS` as its train, validation and test seeds. ``min_sep`` 20: start and goal
at least 20 cells apart.

* ``clutter25-64``, ``clutter35-64``: uniform clutter at 25 % and 35 %;
* ``traps-clutter-64``: 8 concave traps (U, C, L) of side 6-14 and 8 % clutter;
* ``rooms-64``: rooms of side 8 behind one-cell walls, one one-cell door per wall segment;
* ``maze-64``: the binary-tree maze, one-cell corridors;
* ``passages-64``: 3 walls across the map, each with a one-cell gap
  (:func:`jaxplan.maps.passages`);
* ``goal-wall-64``: 24 rectangles of side 2-8, the goal on a free cell next to an obstacle;
* ``moving-64``: 10 % clutter and 24 moving obstacles going back and forth on segments of 6-16
  cells at 1-2 cells per time unit (the robot moves at 1: they are faster), none within 4
  cells of the start (:func:`jaxplan.maps.moving`); touching one is a collision, a failure.
  The sweep runner has no moving obstacles, so its grid runs on the tuner's own rollouts
  (:func:`jaxplan.tune.grid_rollouts`);
* ``moving-slow-64``: 10 % clutter and 48 moving obstacles slower than the robot (0.25-0.75
  cells per time unit), so that a planner that reacts in time avoids them;
* ``moving-clutter25-64``: 25 % clutter and 16 moving obstacles at 0.5-1.5;
* ``moving-rooms-64``: rooms of side 8 with two-cell doors and 16 moving obstacles at 0.5-1.5
  on segments of 4-10 cells;
* ``moving-passages-64``: 3 walls with a two-cell gap each and 12 moving obstacles at 0.5-1.5.
"""
SIZE_FAMILIES = 64
#: maps of the FAMILIES are SIZE_FAMILIES x SIZE_FAMILIES


def family_settings(name: str, **overrides) -> "TuneSettings":
    """The :class:`TuneSettings` of a family of :data:`FAMILIES` (``overrides``: any other field).

    >>> s = family_settings("passages-64", n_train=64)
    >>> s.generator, s.size, s.n_train, s.generator_params["gap"], s.max_steps
    ('passages', 64, 64, 1, 0)
    """
    if name not in FAMILIES:
        raise ValueError(f"family must be one of {', '.join(FAMILIES)}, got {name!r}")
    f = dict(FAMILIES[name])
    f["generator_params"] = dict(f.get("generator_params", {}))
    f["moving"] = dict(f.get("moving", {}))
    return TuneSettings(**({"size": SIZE_FAMILIES, "max_steps": 0} | f | overrides))


#: HybridParams fields of the search and smoothing stage (held at Table 3's values)
PLAN_FIELDS = ("w", "clearance", "corner_trim", "spacing")
#: problems per compiled call of the preparation and of the real evaluation
CHUNK = 128


class Space(NamedTuple):
    """Which gains are tuned and how they map to unconstrained numbers (static)."""

    names: tuple[str, ...] = DEFAULT_TUNED["hybrid"]  # tuned APFParams fields
    rho0_min: float = 0.25  # lower end of rho0 (the upper one is APFConfig.rho0_max)
    rho0_max: float = 2.0  # = APFConfig.rho0_max of the runs


#: fraction of the rho0 range where a start at the upper bound (Table 3's rho0 = rho0_max) begins
RHO0_START_FRACTION = 0.98


class TuneSettings(NamedTuple):
    """Everything a tuning run depends on (plain Python values, saved in ``params.json``)."""

    planner: str = "hybrid"  # "hybrid" or "apf"
    generator: str = "clutter"  # map generator (GENERATORS), or several joined by "+" (families)
    generator_params: dict = {}  # its keyword arguments (as the sweep's --generator-params)
    size: int = 20  # maps are size x size
    density: float = 0.15  # obstacle probability per cell
    seed: int = 0  # root seed: train, validation and test maps and the minibatches derive from it
    n_train: int = 256  # training maps drawn (the unsolvable ones are dropped)
    n_val: int = 128  # validation maps drawn (real planner, early stopping)
    batch: int = 16  # maps per gradient step
    steps: int = 150  # gradient steps at most
    lr: float = 0.1  # peak learning rate (in log-gain units)
    warmup: int = 10  # linear warm-up steps
    end_lr: float = 0.05  # final learning rate as a fraction of lr (cosine decay)
    clip: float = 1.0  # global gradient-norm clip
    eval_every: int = 10  # gradient steps between two validation evaluations
    patience: int = 5  # evaluations without improvement before stopping
    tuned: tuple[str, ...] = ()  # tuned gains (empty: DEFAULT_TUNED[planner])
    rho0_min: float = 0.25  # Space.rho0_min
    max_steps: int = 1500  # step cap of the real rollouts (the sweep runner's default); 0: derived
    #   from the run's maps (jaxplan.tune.resolve_max_steps: planner.step_cap of the longest path)
    surrogate: SurrogateConfig = DEFAULT_SURROGATE
    moving: dict = {}  # moving obstacles of the real rollouts: jaxplan.maps.moving's keyword
    #   arguments (n, min_len, max_len, speed, clear); {}: none. The surrogate sees them with
    #   surrogate.moving (off by default).
    costs: dict = {}  # cost maps: every map's cells cost 1 + cost_scale * its nav2 inflation layer
    #   (the sweep's static option costs "inflation"; keys COST_OPTIONS, missing ones at the
    #   sweep's defaults); {}: binary maps
    objective: str = "length"  # what ranks gains of equal success (OBJECTIVE_VALUES): "length", the mean
    #   length of the successful runs, or "cost", the mean integrated cost of their executed
    #   trajectories (needs costs)

    def names(self) -> tuple[str, ...]:
        return tuple(self.tuned) if self.tuned else DEFAULT_TUNED[self.planner]

    def to_json(self) -> dict:
        d = self._asdict()
        d["tuned"] = list(self.names())
        d["surrogate"] = self.surrogate._asdict()
        d["generator_params"] = dict(self.generator_params)
        d["moving"] = dict(self.moving)
        d["costs"] = dict(self.costs)
        return d

    def cost_options(self) -> dict:
        """``costs`` with the missing parameters at their defaults (empty for binary maps).

        >>> TuneSettings(costs={"cost_scale": 8}).cost_options()["cost_scale"]
        8.0
        """
        if not self.costs:
            return {}
        from jaxplan.sweep import COST_DEFAULTS, MAX_INFLATION

        given = {**COST_DEFAULTS, "max_inflation": MAX_INFLATION} | dict(self.costs)
        return {k: float(v) for k, v in given.items()}


DEFAULT_SETTINGS = TuneSettings()

OBJECTIVE_VALUES = ("length", "cost")
"""The values of ``TuneSettings.objective``: each the name of the metric it ranks by (the keys
of :func:`jaxplan.tune.summarize` and of :func:`jaxplan.tune.evaluate` on cost maps)."""
COST_OPTIONS = ("cost_scale", "inflation_radius", "inflation_decay", "inscribed_radius", "max_inflation")
"""The keys of ``TuneSettings.costs``: the cost parameters of the sweep's inflation costs
(``jaxplan.sweep.COST_FIELDS``, at the sweep's defaults unless given) and the layer's radius
bound ``max_inflation`` (cells, default 10)."""

#: the numeric settings -> their ranges (check_settings, in this order)
SETTINGS_RANGES = {
    "size": Range(4, integer=True),
    "density": Range(0.0, 0.6),
    "seed": Range(0, integer=True),
    "n_train": Range(1, integer=True),
    "n_val": Range(1, integer=True),
    "batch": Range(1, integer=True),
    "steps": Range(0, integer=True),
    "lr": Range(0.0, low_open=True),
    "warmup": Range(0, integer=True),
    "end_lr": Range(0.0, 1.0),
    "clip": Range(0.0, low_open=True),
    "eval_every": Range(1, integer=True),
    "patience": Range(1, integer=True),
    "rho0_min": Range(0.0, 2.0, low_open=True),
    "max_steps": Range(0, integer=True),
}
#: the numeric fields of the surrogate's SurrogateConfig -> their ranges (check_settings)
SURROGATE_RANGES = {
    "horizon": Range(1, integer=True),
    **dict.fromkeys(("delta", "tau_sub", "tau_goal", "margin"), Range(0.0, low_open=True)),
    **dict.fromkeys(("w_final", "w_mean", "w_excess", "w_turn", "w_clear", "w_cost"), Range(0.0)),
}


def check_settings(s: TuneSettings) -> None:
    """Raise ``ValueError`` naming the first unusable setting."""

    if s.planner not in PLANNERS:
        raise ValueError(f"planner must be one of {', '.join(PLANNERS)}, got {s.planner!r}")
    fams = families(s)
    for g in fams:
        if g not in GENERATORS:
            raise ValueError(f"generator must be one of {', '.join(GENERATORS)}, got {g!r}")
    if len(set(fams)) != len(fams):
        raise ValueError(f"generator names a family twice: {s.generator!r}")
    if len(fams) > 1 and s.generator_params:
        raise ValueError(f"generator_params need a single generator, got {s.generator!r}")
    for name, r in SETTINGS_RANGES.items():
        check_number(name, getattr(s, name), r)
    from jaxplan.sweep import check_generator

    for g in fams:  # names and values of generator_params, as the sweep does
        check_generator(sweep_spec(s._replace(generator=g), 1))
    if not isinstance(s.moving, dict):
        raise ValueError(f"moving must be a dict, got {s.moving!r}")
    if s.moving:
        import inspect

        from jaxplan.maps import moving

        allowed = set(inspect.signature(moving).parameters) - {"key", "occ", "start"}
        for name in s.moving:
            if name not in allowed:
                raise ValueError(f"moving: unknown option {name!r}; choose from {', '.join(sorted(allowed))}")
    check_costs(s)
    names = s.names()
    if not names or len(set(names)) != len(names):
        raise ValueError(f"tuned must name distinct gains of {', '.join(TUNABLE)}, got {list(names)}")
    for n in names:
        if n not in TUNABLE:
            raise ValueError(f"tuned gain {n!r} is not one of {', '.join(TUNABLE)}")
        if s.planner == "apf" and n in ("k_att_tra", "rho0_tra"):
            raise ValueError(f"{n} has no effect on the apf planner (no trajectory points)")
    if s.batch > s.n_train:
        raise ValueError(f"batch ({s.batch}) must not exceed the training maps ({s.n_train})")
    sc = s.surrogate
    check_number("horizon", sc.horizon, SURROGATE_RANGES["horizon"])
    if sc.dtype not in ("float32", "float64"):
        raise ValueError(f"surrogate dtype must be float32 or float64, got {sc.dtype!r}")
    for name, r in SURROGATE_RANGES.items():
        if name != "horizon":
            what = "surrogate weight" if name.startswith("w_") else "surrogate"
            check_number(f"{what} {name}", getattr(sc, name), r)


def check_costs(s: TuneSettings) -> None:
    """Raise ``ValueError`` for unusable ``costs`` / ``objective`` settings."""
    if not isinstance(s.costs, dict):
        raise ValueError(f"costs must be a dict, got {s.costs!r}")
    for name, v in s.costs.items():
        if name not in COST_OPTIONS:
            raise ValueError(f"costs option {name!r} is unknown; choose from {', '.join(COST_OPTIONS)}")
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
            raise ValueError(f"costs option {name} must be a finite number >= 0, got {v!r}")
    if s.costs:
        from jaxplan.sweep import COST_FIELDS, check_spec

        opts = s.cost_options()
        m = opts["max_inflation"]
        if m != int(m) or m < 1:
            raise ValueError(
                f"costs option max_inflation must be an integer >= 1, got {s.costs['max_inflation']!r}"
            )
        try:  # the rest of the sweep's checks of its inflation costs (the radius within the bound)
            check_spec(
                "hybrid", {k: [opts[k]] for k in COST_FIELDS}, {"costs": "inflation", "max_inflation": int(m)}
            )
        except ValueError as e:
            raise ValueError(f"costs option {str(e).removeprefix('static option ')}") from None
    if s.objective not in OBJECTIVE_VALUES:
        raise ValueError(f"objective must be one of {', '.join(OBJECTIVE_VALUES)}, got {s.objective!r}")
    if s.objective == "cost" and not s.costs:
        raise ValueError("objective 'cost' needs cost maps (costs)")


def sweep_spec(settings: TuneSettings, n_maps: int, params: dict | None = None):
    """The :class:`jaxplan.sweep.SweepSpec` of a run's maps (documented as
    :func:`jaxplan.tune.sweep_spec`; here, below the problems, so that
    :func:`check_settings` checks the generator's options as the sweep does)."""
    from jaxplan.sweep import SweepSpec

    return SweepSpec(
        kind=settings.planner,
        n_maps=int(n_maps),
        size=settings.size,
        density=float(settings.density),
        seed=settings.seed,
        params=params if params is not None else {"k_att": [20.0]},
        static={"max_steps": settings.max_steps},
        generator=settings.generator,
        generator_params=settings.generator_params,
    )


def families(settings: TuneSettings) -> tuple[str, ...]:
    """The map families of a run: ``settings.generator`` split at ``+`` ("clutter+traps+rooms":
    each split draws about the same number of maps from each, see
    :func:`jaxplan.tune.make_problems`).

    >>> families(TuneSettings(generator="clutter+rooms"))
    ('clutter', 'rooms')
    """
    return tuple(g.strip() for g in str(settings.generator).split("+"))


def hybrid_config(settings: TuneSettings) -> hybrid.HybridConfig:
    """The planner configuration of the real rollouts (the sweep runner's: no recorded
    trajectory, ``max_steps`` cap, default window ``rho0_max = 2``). A derived cap
    (``max_steps`` 0) must be resolved first (:func:`jaxplan.tune.resolve_max_steps`)."""
    if settings.max_steps == 0:
        raise ValueError("max_steps 0 (derived from the maps) is resolved by tune.resolve_max_steps first")
    return hybrid.HybridConfig(apf=APFConfig(max_steps=settings.max_steps, record="none"))


def prepare_config(settings: TuneSettings) -> hybrid.HybridConfig:
    """The configuration of the search and smoothing stage (:func:`jaxplan.hybrid.prepare`):
    :func:`hybrid_config`'s with the default rollout cap, which that stage does not use (so a
    derived cap need not be resolved yet, and every cap shares one compiled stage)."""
    return hybrid_config(settings._replace(max_steps=TuneSettings().max_steps))


def space_of(settings: TuneSettings, config: APFConfig) -> Space:
    return Space(settings.names(), float(settings.rho0_min), float(config.rho0_max))


def to_raw(params: APFParams, space: Space) -> dict:
    """Unconstrained values of the tuned gains (log, or the rho0 logit); the inverse of
    :func:`from_raw`. A ``rho0`` at or beyond the range's ends starts at 98 % / 2 % of it.

    >>> raw = to_raw(apf.default_params(), Space(("k_rep", "rho0")))
    >>> round(float(from_raw(raw, apf.default_params(), Space(("k_rep", "rho0"))).rho0), 3)
    1.965
    """
    import jax.numpy as jnp

    raw = {}
    for n in space.names:
        v = float(np.asarray(getattr(params, n)))
        if n == "rho0":
            f = (v - space.rho0_min) / (space.rho0_max - space.rho0_min)
            f = min(max(f, 1.0 - RHO0_START_FRACTION), RHO0_START_FRACTION)
            raw[n] = jnp.float32(math.log(f / (1.0 - f)))
        else:
            if not v > 0:
                raise ValueError(f"{n} must be > 0 to be tuned in log space, got {v!r}")
            raw[n] = jnp.float32(math.log(v))
    return raw


def from_raw(raw: dict, base: APFParams, space: Space) -> APFParams:
    """``base`` with the tuned gains replaced by their values from ``raw`` (traceable)."""
    import jax
    import jax.numpy as jnp

    vals = {}
    for n in space.names:
        if n == "rho0":
            vals[n] = space.rho0_min + (space.rho0_max - space.rho0_min) * jax.nn.sigmoid(raw[n])
        else:
            vals[n] = jnp.exp(raw[n])
        # kept inside the parameter's range (jaxplan.apf.RANGES): a log-space step
        # past 1e6 would make the real planner's lanes INVALID_INPUT
        r = apf.RANGES[n]
        vals[n] = jnp.clip(vals[n], r.low, space.rho0_max if r.high is None else r.high)
    return apf.as_f32(base)._replace(**vals)


__all__ = [
    "DEFAULT_TUNED",
    "FAMILIES",
    "family_settings",
    "GENERATORS",
    "PLANNERS",
    "TUNABLE",
    "GRID",
    "SPLIT_OFFSETS",
    "Space",
    "TuneSettings",
    "check_settings",
    "COST_OPTIONS",
    "OBJECTIVE_VALUES",
    "families",
    "to_raw",
    "from_raw",
    "prepare_config",
]
