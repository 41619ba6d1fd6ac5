"""Input checks that every layer may use: whether a value is traced, and the range tables of
the parameter sets.

A parameter set (a NamedTuple of scalars: :class:`jaxplan.apf.APFParams`,
:class:`jaxplan.hybrid.HybridParams`, the tuner's :class:`~jaxplan.tune.TuneSettings`)
declares beside itself a table ``field -> Range(low, high, low_open)``, and this module reads
that table, so each rule is written once and read three ways:

* :func:`check_ranges` at a public door: a concrete value (an array element-wise, so a
  batched set is checked whole) outside its range raises ``ValueError`` naming the field;
  traced values are skipped;
* :func:`ranges_valid` inside ``jit`` / ``vmap``: ``True`` where every field is in range, the
  mask whose ``False`` lanes end with ``Status.INVALID_INPUT``;
* :func:`check_number` for a plain Python setting (an ``int`` or ``float``, compared as it is).

:func:`check_ranges` and :func:`ranges_valid` compare the value rounded to float32 with the
float32 ends of the range (the values the planners compute with), so the door and the mask
agree (but on a negative subnormal, which XLA's comparisons may read as -0:
:func:`ranges_valid`); NaN and inf are outside every range.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import ArrayLike, Float, Int


def is_traced(*trees: object) -> bool:
    """Whether any leaf of ``trees`` is a JAX tracer (inside ``jit`` / ``vmap`` / ``grad``).

    The entry points validate concrete inputs and run them as one compiled program, and leave
    traced ones to the caller's transformation; every door that checks concrete inputs only
    asks this.

    Args:
        trees: the inputs (arrays, Python values or pytrees of them), any number.

    Returns:
        True if one of them is traced.

    >>> seen = []
    >>> _ = jax.jit(lambda x: seen.append(is_traced(x)) or x)(1.0)
    >>> is_traced(1.0, (np.zeros(2), None)), seen
    (False, [True])
    """
    return any(isinstance(x, jax.core.Tracer) for x in jax.tree.leaves(trees))


_FLOAT_MAX = float(np.finfo(np.float64).max)


class Range(NamedTuple):
    """The legal values of one parameter: the finite numbers from ``low`` to ``high``."""

    low: float  # the least legal value (legal itself unless low_open)
    high: float | None = math.inf  # the largest legal value, legal itself (inf: any finite
    #   number; None: a bound the configuration sets, given to the checks as a Bound)
    low_open: bool = False  # True: low itself is refused (a length the model divides by)
    integer: bool = False  # check_number only: an int (not a bool) instead of any number


class Bound(NamedTuple):
    """The value of a ``Range.high`` that the configuration sets, and how messages name it."""

    value: float  # the bound (APFConfig.rho0_max)
    name: str  # its name in the message ("rho0_max")
    hint: str = ""  # appended to the message (how to raise it)


def number_text(x: float) -> str:
    """``1e6``, ``1e-6``, ``0``, ``2``: a bound as the messages and the docs write it.

    >>> number_text(1e6), number_text(1e-6), number_text(0.0), number_text(0.6)
    ('1e6', '1e-6', '0', '0.6')
    """
    return f"{x:g}".replace("e+0", "e").replace("e-0", "e-")


def range_text(r: Range, bound: Bound | None = None) -> str:
    """The rule as the messages write it: ``a finite number in [0, 1e6]``, ``... > 0``.

    >>> range_text(Range(0.0, 1.0)), range_text(Range(0.0, low_open=True))
    ('a finite number in [0, 1]', 'a finite number > 0')
    >>> range_text(Range(4, integer=True)), range_text(Range(0.0, 2.0, low_open=True))
    ('an integer >= 4', 'a finite number in (0, 2]')
    >>> range_text(Range(1e-6, None), Bound(2.0, "rho0_max", " (raise it)"))
    'a finite number in [1e-6, rho0_max = 2] (raise it)'
    """
    what = "an integer" if r.integer else "a finite number"
    low = number_text(r.low)
    if r.high is None:
        assert bound is not None, "a bound the configuration sets needs its Bound"
        high = f"{bound.name} = {number_text(bound.value)}"
    elif math.isinf(r.high):
        return f"{what} {'>' if r.low_open else '>='} {low}"
    else:
        high = number_text(r.high)
    return f"{what} in {'(' if r.low_open else '['}{low}, {high}]" + (bound.hint if r.high is None else "")


def holds(v, low, high=None, low_open: bool = False, finite: bool = False):
    """True where ``v`` (an array or a number) lies in ``[low, high]`` (``(low, high]`` with
    ``low_open``; ``high`` ``None``: any finite number from ``low``); NaN never does, nor inf.
    The ends are compared in the type they come in (:func:`float32_ends` for the planners'
    values). ``finite``: test ``isfinite(v)`` as well where ``high`` is given (see
    :func:`ranges_valid`).

    >>> holds(np.array([0.0, 0.5, np.inf, np.nan]), 0.0).tolist()
    [True, True, False, False]
    >>> bool(holds(np.float32(0.0), np.float32(0.0), np.float32(1.0), low_open=True))
    False
    """
    test_finite = finite or high is None
    fin = (jnp.isfinite if isinstance(v, jax.Array) else np.isfinite)(v) if test_finite else None
    ok = (v > low) if low_open else (v >= low)
    if test_finite:
        ok = fin & ok
    return ok if high is None else ok & (v <= high)


def float32_ends(r: Range, bound: Bound | None = None) -> tuple[np.float32, np.float32 | None]:
    """The float32 ends of ``r`` (``bound``: the value of a ``high`` the configuration sets;
    ``None`` for no upper end, as :func:`holds` takes it)."""
    high = bound.value if r.high is None else r.high
    return np.float32(r.low), (None if math.isinf(high) else np.float32(high))


def _holds_f32(v, r: Range, bound: Bound | None, finite: bool = False):
    low, high = float32_ends(r, bound)
    return holds(v, low, high, r.low_open, finite)


def check_ranges(
    owner: str, table: Mapping[str, Range], values: NamedTuple, bounds: Mapping[str, Bound] | None = None
) -> None:
    """Raise ``ValueError`` naming the first field of ``values`` outside its range of ``table``.

    Concrete values only, element-wise (a batched parameter set is checked whole); a traced
    field is skipped (:func:`ranges_valid` gives its lanes ``INVALID_INPUT``).

    Args:
        owner: the parameter set's name, for the message (``"APFParams"``).
        table: field -> its :class:`Range`, in the order the fields are checked.
        values: the parameter set (a NamedTuple with the table's fields).
        bounds: field -> the :class:`Bound` of each range whose ``high`` is ``None``.

    Raises:
        ValueError: ``"{owner}.{field} must be a finite number in [...] (got {value})"``.

    >>> class P(NamedTuple):
    ...     w: float = 0.5
    >>> check_ranges("P", {"w": Range(0.0, 1.0)}, P(w=1.5))
    Traceback (most recent call last):
    ...
    ValueError: P.w must be a finite number in [0, 1] (got 1.5)
    """
    bounds = bounds or {}
    for name, r in table.items():
        value = getattr(values, name)
        if is_traced(value):
            continue
        v = np.asarray(value, np.float64)
        with np.errstate(over="ignore", invalid="ignore"):  # above float32's range: inf, refused
            ok = _holds_f32(v.astype(np.float32), r, bounds.get(name))
        if not np.all(ok):
            bad = v[~ok].ravel()[0] if v.ndim else float(v)
            raise ValueError(f"{owner}.{name} must be {range_text(r, bounds.get(name))} (got {float(bad)!r})")


def ranges_valid(
    table: Mapping[str, Range],
    values: NamedTuple,
    bounds: Mapping[str, Bound] | None = None,
    *,
    finite: bool = False,
):
    """The rules of :func:`check_ranges` on (traced) arrays: True where every field of
    ``values`` is in its range (a lane that is not ends with ``Status.INVALID_INPUT``).

    ``finite``: test ``isfinite`` on the fields with an upper end too (it is always tested on
    those without). Where the end is given the test decides nothing, NaN and inf being outside
    anyway, but it is part of the compiled program: XLA's CPU comparisons may flush a
    negative subnormal to -0 (then inside ``[0, ...]``) in one fusion and not in another, so
    each planner keeps the form its mask was compiled with (the fusion's with the test, the
    rollouts' without), and with it the results it gave.
    """
    bounds = bounds or {}
    ok = jnp.bool_(True)
    for name, r in table.items():
        v = jnp.asarray(getattr(values, name), jnp.float32)
        ok = ok & _holds_f32(v, r, bounds.get(name), finite)
    return ok


def check_number(name: str, value: object, r: Range) -> None:
    """Raise ``ValueError`` unless ``value`` is a plain Python number in ``r`` (an ``int`` where
    ``r.integer``; a bool is not a number), compared as it is (no float32 rounding).

    >>> check_number("lr", 0.0, Range(0.0, low_open=True))
    Traceback (most recent call last):
    ...
    ValueError: lr must be a finite number > 0, got 0.0
    """
    ok = isinstance(value, int if r.integer else (int, float)) and not isinstance(value, bool)
    if ok and not r.integer:  # finite as a float (an int past float's range is not)
        ok = value == value and abs(value) <= _FLOAT_MAX
    if not (ok and holds(value, r.low, r.high, r.low_open)):
        raise ValueError(f"{name} must be {range_text(r)}, got {value!r}")


# --------------------------------------------------------------------------------------
# Inputs at the Python boundary (before jit): maps, cells, batch sizes, choices
# --------------------------------------------------------------------------------------

OCCUPANCY_CONVENTION = "bool with True = obstacle, or integers 0/1 with 1 = obstacle"
"""The obstacle convention of every map input (arrays and ``.npy`` files)."""


def as_occupancy(occ: ArrayLike, name: str = "occ") -> np.ndarray:
    """Validate and convert a map to a NumPy ``bool[H, W]``, ``True`` = obstacle.

    Accepted: ``bool`` arrays (``True`` = obstacle) and integer arrays holding only 0 and 1
    (1 = obstacle). Refused with a ``ValueError`` that says how to convert, because each has
    two plausible readings and the wrong one inverts the map:

    * float arrays, even of 0.0 / 1.0 (a normalised image has 1.0 = white = free);
    * integer arrays with other values (a grayscale image, 0..255: ``img < 128`` if dark
      cells are obstacles);
    * arrays that are not 2-D (an RGB image: reduce it to one channel first).

    An integer 0/1 array is always read with 1 = obstacle; an image stored as 0/1 with
    1 = white = free must be inverted first (``arr == 0``). The ``.npy`` loader
    (:func:`jaxplan.maps.read_npy`) also refuses a 0/1 file whose cells are mostly 1.

    Args:
        occ: the map: bool, or integers 0/1, ``(H, W)``.
        name: the argument's name, for the messages.

    Returns:
        ``(H, W)`` bool NumPy array.

    Raises:
        ValueError: an array that has two readings (float, an image, not 2-D), saying how
            to convert it.

    >>> as_occupancy(np.array([[0, 1], [0, 0]], np.uint8)).tolist()
    [[False, True], [False, False]]
    >>> as_occupancy(np.array([[0, 255], [0, 0]], np.uint8))  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    ValueError: occ holds values [0, 255], not only 0/1: a grayscale image? ...
    """
    try:
        arr = np.asarray(occ)
    except Exception as e:  # pragma: no cover - exotic inputs
        raise ValueError(f"{name} must be a 2-D boolean-convertible array, got {type(occ).__name__}") from e
    if arr.ndim == 3 and arr.shape[-1] in (3, 4):
        raise ValueError(
            f"{name} has shape {arr.shape}: an RGB(A) image? Reduce it to a 2-D map ({OCCUPANCY_CONVENTION}),"
            f" e.g. occ = img[..., :3].mean(-1) < 128 if dark = obstacle"
        )
    if arr.ndim != 2:
        raise ValueError(f"{name} must be 2-D (H, W), got shape {arr.shape}")
    if arr.shape[0] < 1 or arr.shape[1] < 1:
        raise ValueError(f"{name} must be non-empty, got shape {arr.shape}")
    if arr.dtype == bool:
        return arr
    if arr.dtype.kind == "f":
        raise ValueError(
            f"{name} is a float array ({arr.dtype}), which has no single obstacle reading (1.0 is"
            f" white = free in a normalised image): pass {OCCUPANCY_CONVENTION}, e.g."
            f" occ = arr > 0.5 if 1.0 = obstacle, occ = arr < 0.5 if 1.0 = free"
        )
    if arr.dtype.kind in "iu":
        vals = np.unique(arr)
        if np.all(np.isin(vals, [0, 1])):
            return arr.astype(bool)
        shown = vals[:5].tolist() + (["..."] if vals.size > 5 else [])
        hint = (
            "a grayscale image? Convert it, e.g. occ = img < 128 if dark = obstacle"
            " (np.save(path, img < 128) for a map file); labels? occ = arr != 0 if nonzero = obstacle"
        )
        raise ValueError(
            f"{name} holds values {shown}, not only 0/1: {hint}. Maps are {OCCUPANCY_CONVENTION}"
        )
    raise ValueError(f"{name} must be {OCCUPANCY_CONVENTION}, got dtype {arr.dtype}")


def check_cell(occ: np.ndarray, cell: Int[ArrayLike, "2"] | tuple[int, int], name: str) -> np.ndarray:
    """Validate one ``(row, col)`` cell against a NumPy map (raises ``ValueError``).

    Args:
        occ: the map, ``(H, W)`` bool NumPy array.
        cell: ``(row, col)``: a pair of integers (or an integer array of shape ``(2,)``).
        name: the argument's name, for the message.

    Returns:
        ``(2,)`` int32 NumPy cell.

    Raises:
        ValueError: not two integers, outside the map, or on an obstacle.
    """
    c = np.asarray(cell)
    if c.shape != (2,) or c.dtype.kind not in "iu":
        if c.shape == (2,) and c.dtype.kind == "f" and np.all(np.mod(c, 1) == 0):
            c = c.astype(np.int64)
        else:
            raise ValueError(f"{name} must be an integer (row, col) pair, got {cell!r}")
    r, k = int(c[0]), int(c[1])
    h, w = occ.shape
    if not (0 <= r < h and 0 <= k < w):
        raise ValueError(f"{name}={(r, k)} is outside the map of shape {(h, w)}")
    if occ[r, k]:
        raise ValueError(f"{name}={(r, k)} is on an obstacle")
    return np.array([r, k], dtype=np.int32)


def batch_size(shared: str = "", **sizes: int | None) -> int:
    """The one batch size of a batched call's arguments, each given by its leading size.

    Args:
        shared: what the caller broadcasts (e.g. ``"occ may be one (H, W) map"``), for the
            message.
        **sizes: ``name=`` the argument's batch size, or ``None`` for an argument given once
            for the whole batch (a shared map, a scalar weight), which does not count.

    Returns:
        The common size (1 when every argument is shared).

    Raises:
        ValueError: the sizes differ, naming every argument with its size.

    >>> batch_size(occ=8, starts=8, goals=8, w=None)
    8
    >>> batch_size(occ=8, starts=5, goals=8)
    Traceback (most recent call last):
    ...
    ValueError: batch sizes differ: occ 8, starts 5, goals 8; each needs one row per query
    """
    given = {k: int(v) for k, v in sizes.items() if v is not None}
    if len(set(given.values())) > 1:
        listed = ", ".join(f"{k} {v}" for k, v in given.items())
        raise ValueError(
            f"batch sizes differ: {listed}; each needs one row per query" + (f" ({shared})" if shared else "")
        )
    return next(iter(given.values()), 1)


def check_choice(value: str, choices: tuple[str, ...], name: str) -> str:
    """Check a static string option.

    Args:
        value: the option's value.
        choices: the allowed values.
        name: the option's name, for the message.

    Returns:
        ``value``.

    Raises:
        ValueError: ``value`` is not one of ``choices``, naming the option.
    """
    if value not in choices:
        raise ValueError(f"{name} must be one of {choices}, got {value!r}")
    return value


def check_unit_interval(value: Float[ArrayLike, ""] | float, name: str) -> float:
    """A float in [0, 1] (not NaN), for ``w`` at the API boundary.

    Args:
        value: the number.
        name: the argument's name, for the message.

    Returns:
        ``value`` as a float.

    Raises:
        ValueError: NaN, or outside [0, 1].
    """
    try:
        v = float(value)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{name} must be a number in [0, 1], got {value!r}") from e
    if not (0.0 <= v <= 1.0):  # False for NaN too
        raise ValueError(f"{name} must be in [0, 1], got {value!r}")
    return v


__all__ = [
    "OCCUPANCY_CONVENTION",
    "Bound",
    "Range",
    "as_occupancy",
    "batch_size",
    "check_cell",
    "check_choice",
    "check_number",
    "check_ranges",
    "check_unit_interval",
    "float32_ends",
    "holds",
    "is_traced",
    "number_text",
    "range_text",
    "ranges_valid",
]
