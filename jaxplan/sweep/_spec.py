"""A sweep's specification (:class:`SweepSpec`: the kind, the maps, the parameter grid) and its
problems: map ``i`` of a sweep is drawn from ``jax.random.fold_in(key(seed), i)``, so any map
can be regenerated alone (:func:`problems_for`)."""

from __future__ import annotations

import functools
import inspect
import itertools
import json
from typing import TYPE_CHECKING, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Int

from jaxplan import maps
from jaxplan.maps import random_problem
from jaxplan.sweep._kinds import check_spec, get_kind

if TYPE_CHECKING:
    pass


class SweepSpec(NamedTuple):
    """What a sweep runs (all plain Python values, saved in the manifest)."""

    kind: str  # a key of jaxplan.sweep.KINDS ("astar", "hybrid", "apf", "replan", "dwa")
    n_maps: int  # number of random problems
    size: int  # maps are size x size
    density: float  # obstacle probability per cell
    seed: int  # root seed; map i uses fold_in(key(seed), i)
    params: dict  # parameter name -> list of values (cartesian product)
    chunk: int | None = None  # maps per compiled call; None: from memory_gib
    static: dict = {}  # static options of the kind (heuristic, max_steps, rho0_max, ...)
    memory_gib: float = 2.0  # memory budget of the run (sets the chunk when chunk is None)
    generator: str = "clutter"  # map generator: "clutter" or a key of jaxplan.maps.GENERATORS
    generator_params: dict = {}  # its keyword arguments (and PLACEMENT's for the start / goal placement)

    def split(self) -> tuple[list[str], list[str]]:
        """Swept names of the kind's outer (shared) and inner stages, each sorted."""
        kind = get_kind(self.kind)
        outer = sorted(n for n in self.params if n in kind.outer)
        inner = sorted(n for n in self.params if n in kind.inner)
        return outer, inner

    def combos(self) -> list[dict]:
        """Every parameter combination, outer-major (the order of the result columns)."""
        outer, inner = self.split()
        o = list(itertools.product(*(self.params[n] for n in outer)))
        i = list(itertools.product(*(self.params[n] for n in inner)))
        return [dict(zip(outer + inner, a + b)) for a in o for b in i]

    def to_json(self) -> dict:
        return {k: (dict(v) if isinstance(v, dict) else v) for k, v in self._asdict().items()}


def check(spec: SweepSpec) -> None:
    """Validate a whole spec before anything runs or is written.

    Args:
        spec: the sweep: kind, counts, parameter names and values, static options, generator.

    Raises:
        ValueError: the first bad field, named.
    """
    if not isinstance(spec.n_maps, int) or spec.n_maps < 1:
        raise ValueError(f"n_maps must be an integer >= 1, got {spec.n_maps!r}")
    if not isinstance(spec.size, int) or spec.size < 2:
        raise ValueError(f"size must be an integer >= 2, got {spec.size!r}")
    if not (isinstance(spec.density, (int, float)) and 0.0 <= spec.density < 1.0):
        raise ValueError(f"density must be in [0, 1), got {spec.density!r}")
    if not isinstance(spec.seed, int) or spec.seed < 0:
        raise ValueError(f"seed must be an integer >= 0, got {spec.seed!r}")
    if spec.chunk is not None and (not isinstance(spec.chunk, int) or spec.chunk < 1):
        raise ValueError(f"chunk must be an integer >= 1 (or None), got {spec.chunk!r}")
    if not (isinstance(spec.memory_gib, (int, float)) and spec.memory_gib > 0):
        raise ValueError(f"memory_gib must be > 0, got {spec.memory_gib!r}")
    if not isinstance(spec.params, dict) or not isinstance(spec.static, dict):
        raise ValueError("params and static must be dicts")
    check_spec(spec.kind, spec.params, spec.static)
    check_generator(spec)


PLACEMENT = ("min_sep", "goal_at_wall")
"""``generator_params`` of the start / goal placement (``place`` of :func:`jaxplan.maps.problem`),
valid with every structured generator."""


def check_generator(spec: SweepSpec) -> None:
    """Validate ``generator`` and ``generator_params`` (names, then one traced map).

    Args:
        spec: the sweep; its ``generator``, ``generator_params`` and ``size`` are checked (a
            traced map of ``size`` x ``size`` is built with ``jax.eval_shape``, so no map is
            computed).

    Raises:
        ValueError: ``generator`` not in :data:`jaxplan.maps.GENERATORS`,
            ``generator_params`` not a dict, any ``generator_params`` for ``clutter``, an
            option the generator (for ``mixture``: also its base) and the placement
            (``min_sep``, ``goal_at_wall``) do not take, or options with which the
            generator fails (its message included).
    """
    if spec.generator not in maps.GENERATORS:
        raise ValueError(f"generator must be one of {sorted(maps.GENERATORS)}, got {spec.generator!r}")
    if not isinstance(spec.generator_params, dict):
        raise ValueError(f"generator_params must be a dict, got {spec.generator_params!r}")
    if spec.generator == "clutter" and spec.generator_params:
        raise ValueError("generator clutter takes its density from --density, no generator_params")
    names = set(inspect.signature(maps.GENERATORS[spec.generator]).parameters) - {"key", "shape"}
    if spec.generator == "mixture":
        base = spec.generator_params.get("base", "traps")
        if base in maps.GENERATORS:
            names |= set(inspect.signature(maps.GENERATORS[base]).parameters) - {"key", "shape"}
    for name in spec.generator_params:
        if name not in names | set(PLACEMENT):
            raise ValueError(
                f"generator_params: unknown option {name!r} for generator {spec.generator}; "
                f"choose from {', '.join(sorted(names | set(PLACEMENT)))}"
            )
    if spec.generator != "clutter":
        try:
            jax.eval_shape(
                lambda k: _generated(spec.size, spec.generator, spec.generator_params, k), jax.random.key(0)
            )
        except (TypeError, ValueError) as e:
            raise ValueError(f"generator_params: {spec.generator_params} fails: {e}") from e


def _generated(size: int, generator: str, generator_params: dict, key):
    """One structured problem; the PLACEMENT options go to the placement, the rest to the
    generator."""
    p = dict(generator_params)
    placement = {name: p.pop(name) for name in PLACEMENT if name in p}
    return maps.problem(key, (size, size), generator, p, **placement)


def problems_for(
    spec: SweepSpec, indices: np.ndarray
) -> tuple[Bool[Array, "n S S"], Int[Array, "n 2"], Int[Array, "n 2"]]:
    """The sweep's problems with the given map indices (a row of ``results.csv`` names its
    ``map_index``: this rebuilds its map).

    Args:
        spec: the sweep.
        indices: ``(n,)`` map indices.

    Returns:
        ``(occ, start, goal)``: ``(n, S, S)`` bool maps (``S = spec.size``) and ``(n, 2)``
        int32 cells.
    """
    return _problems(spec, indices)[:3]


def _problems(spec: SweepSpec, indices: np.ndarray):
    """``(occ, start, goal, ok)`` of the given map indices (``ok``: start and goal placed as
    asked; always True for clutter, whose goal may be unreachable: the search says so)."""
    draw = _drawer(
        spec.seed,
        spec.size,
        float(spec.density),
        spec.generator,
        json.dumps(spec.generator_params, sort_keys=True),
    )
    return draw(jnp.asarray(indices, jnp.uint32))


@functools.cache
def _drawer(seed: int, size: int, density: float, generator: str, generator_params: str):
    """The jitted draw of a sweep's maps by index (one program per map count, instead of
    one per operation: a replayed row or a chunk compiles it once)."""
    params = json.loads(generator_params)
    shape = (size, size)

    def draw(indices):
        root = jax.random.key(seed)
        keys = jax.vmap(lambda i: jax.random.fold_in(root, i))(indices)
        if generator == "clutter":
            occ, start, goal = jax.vmap(lambda k: random_problem(k, shape, density))(keys)
            return occ, start, goal, jnp.ones(indices.shape, bool)
        pb = jax.vmap(lambda k: _generated(size, generator, params, k))(keys)
        return pb.occ, pb.start, pb.goal, pb.ok

    return jax.jit(draw)


def _param_arrays(spec: SweepSpec) -> tuple[dict, dict]:
    """Outer arrays ``(C_out,)`` and inner arrays ``(C_in,)`` of the combination grid."""
    outer, inner = spec.split()
    o = list(itertools.product(*(spec.params[n] for n in outer)))
    i = list(itertools.product(*(spec.params[n] for n in inner)))
    oa = {n: jnp.asarray([c[k] for c in o], jnp.float32) for k, n in enumerate(outer)}
    ia = {n: jnp.asarray([c[k] for c in i], jnp.float32) for k, n in enumerate(inner)}
    return oa, ia


__all__ = [
    "PLACEMENT",
    "SweepSpec",
    "check",
    "check_generator",
    "problems_for",
]
