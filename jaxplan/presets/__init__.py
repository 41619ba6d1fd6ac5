"""Named gain sets shipped with the library, and the gains of a ``params.json``.

A preset is a JSON file beside this module (``jaxplan/presets/NAME.json``) in the format
``jaxplan tune --out DIR`` writes to ``DIR/params.json``: ``"params"`` holds every
:class:`jaxplan.apf.APFParams` field, ``"hybrid"`` the search and smoothing fields of
:class:`jaxplan.hybrid.HybridParams`; a preset adds ``"description"`` and ``"provenance"``
(the command that produced it, its seeds, the versions, the date). :data:`NAMES` lists them:

* ``"table3"``: the paper's Table 3, the library's defaults
  (:func:`jaxplan.hybrid.default_params`);
* ``"general"``: gains tuned with ``jaxplan tune`` on an equal mixture of five map families
  (see its ``provenance`` and the "Tune the gains" guide for what it was measured on).

:func:`load` turns a preset name or a ``params.json`` path, plus overrides, into a
:class:`jaxplan.hybrid.HybridParams` (its ``apf`` field is the :class:`~jaxplan.apf.APFParams`
of the APF planner). The commands use the same helper: :func:`add_options` gives a parser
``--params NAME_OR_FILE`` and ``--set NAME=VALUE``, :func:`from_args` reads them
(``jaxplan plan``) and :func:`sweep_values` turns them into one-value axes of a sweep
(``jaxplan sweep``).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import pathlib
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from jaxplan.hybrid import HybridParams

HERE = pathlib.Path(__file__).resolve().parent
NAMES = ("table3", "general")
"""The shipped presets (``jaxplan/presets/NAME.json``)."""
PLAN_FIELDS = ("w", "clearance", "corner_trim", "spacing")
"""The :class:`jaxplan.hybrid.HybridParams` fields of the search and smoothing stage."""


def settable() -> tuple[str, ...]:
    """Every name ``--set`` and :func:`load`'s overrides accept: the search and smoothing
    fields, then the :class:`jaxplan.apf.APFParams` fields.

    >>> settable()[:5]
    ('w', 'clearance', 'corner_trim', 'spacing', 'k_att')
    """
    from jaxplan.apf import APFParams

    return PLAN_FIELDS + tuple(APFParams._fields)


def _path(name_or_path: str) -> pathlib.Path:
    if name_or_path in NAMES:
        return HERE / f"{name_or_path}.json"
    if os.path.isfile(name_or_path):
        return pathlib.Path(name_or_path)
    raise ValueError(
        f"{name_or_path!r} is neither a preset ({', '.join(NAMES)}) nor a file "
        "(a params.json of jaxplan tune --out DIR)"
    )


def describe(name_or_path: str) -> dict:
    """The whole document of a preset or a ``params.json`` (values, description, provenance).

    Args:
      name_or_path: a name of :data:`NAMES` or the path of a ``params.json``.

    Returns:
      The parsed JSON document.

    >>> describe("table3")["params"]["k_att"]
    20.0
    """
    path = _path(name_or_path)
    try:
        with open(path) as fh:
            doc = json.load(fh)
    except json.JSONDecodeError as e:
        raise ValueError(f"{path}: not valid JSON ({e})") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("params"), dict):
        raise ValueError(f'{path}: no "params" object (expected the params.json of jaxplan tune)')
    return doc


def values(name_or_path: str) -> dict[str, float]:
    """Every settable value (:func:`settable`) of a preset or a ``params.json``; the fields it
    does not name keep the library's defaults.

    Args:
      name_or_path: a name of :data:`NAMES` or the path of a ``params.json``.

    Returns:
      ``{name: value}`` for every name of :func:`settable`, as Python floats.
    """
    from jaxplan import hybrid

    doc = describe(name_or_path)
    gains = doc["params"]
    top = doc.get("hybrid", {})
    apf_fields = settable()[len(PLAN_FIELDS) :]
    unknown = sorted(set(gains) - set(apf_fields)) + sorted(set(top) - set(PLAN_FIELDS))
    if unknown:
        raise ValueError(f"{name_or_path}: unknown fields {unknown}")
    base = hybrid.HybridParams()
    out = {n: float(top.get(n, getattr(base, n))) for n in PLAN_FIELDS}
    out.update({n: float(gains.get(n, getattr(base.apf, n))) for n in apf_fields})
    return out


def load(name_or_path: str = "table3", **overrides: float) -> HybridParams:
    """The parameters of a preset or a ``params.json``, with ``overrides`` on top, checked.

    Args:
      name_or_path: a name of :data:`NAMES` or the path of a ``params.json`` (the output
        of ``jaxplan tune --out DIR``: ``DIR/params.json``).
      **overrides: values of :func:`settable` names (``k_rep=5.0``, ``w=0.7``).

    Returns:
      A :class:`jaxplan.hybrid.HybridParams`, every field a float32 scalar; its ``apf``
        field is the :class:`jaxplan.apf.APFParams` of the APF planner.

    Raises:
      ValueError: an unknown preset, file or name, or a value out of its range (one line).

    >>> p = load("table3", k_rep=5.0)
    >>> float(p.apf.k_rep), float(p.apf.k_att), float(p.w)
    (5.0, 20.0, 0.5)
    """
    import numpy as np

    from jaxplan import apf, hybrid

    names = settable()
    bad = sorted(set(overrides) - set(names))
    if bad:
        raise ValueError(f"unknown name {bad[0]!r}; valid names: {', '.join(names)}")
    vals = values(name_or_path)
    for k, v in overrides.items():
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ValueError(f"{k} must be a finite number, got {v!r}")
        vals[k] = float(v)
    f32 = {k: np.float32(v) for k, v in vals.items()}
    gains = apf.default_params(**{k: f32[k] for k in names[len(PLAN_FIELDS) :]})
    params = hybrid.default_params()._replace(apf=gains, **{k: f32[k] for k in PLAN_FIELDS})
    hybrid.check_params(params)
    return params


def parse_set(items: list[str] | None) -> dict[str, float]:
    """``["NAME=VALUE", ...]`` (``--set`` options) as ``{name: value}``.

    Args:
      items: the strings (``None``: none).

    Returns:
      The values by name (a name given twice: the last).

    Raises:
      ValueError: not ``NAME=VALUE``, an unknown name (the message lists the valid ones) or
        a value that is not a finite number.

    >>> parse_set(["k_rep=5", "rho0=1.5"])
    {'k_rep': 5.0, 'rho0': 1.5}
    """
    names = settable()
    out = {}
    for item in items or []:
        name, sep, text = item.partition("=")
        name = name.strip()
        if not sep or not name:
            raise ValueError(f"--set {item!r}: expected NAME=VALUE")
        if name not in names:
            raise ValueError(f"--set {item!r}: unknown name {name!r}; valid names: {', '.join(names)}")
        try:
            v = float(text)
        except ValueError:
            raise ValueError(f"--set {item!r}: VALUE must be a number") from None
        if not math.isfinite(v):
            raise ValueError(f"--set {item!r}: VALUE must be a finite number")
        out[name] = v
    return out


def add_options(parser: argparse.ArgumentParser) -> None:
    """Give ``parser`` the options ``--params NAME_OR_FILE`` and ``--set NAME=VALUE``.

    Args:
      parser: the command's parser.
    """
    parser.add_argument(
        "--params",
        metavar="NAME_OR_FILE",
        default=None,
        help=f"start from a gain preset ({', '.join(NAMES)}; default: table3, the library's) or the "
        "params.json of jaxplan tune --out DIR",
    )
    parser.add_argument(
        "--set",
        action="append",
        default=None,
        metavar="NAME=VALUE",
        help="set one parameter on top of --params (repeatable), e.g. --set k_rep=5; names: "
        + ", ".join(settable()),
    )


def _with_option(
    e: ValueError, args, sets: dict[str, float], base: dict[str, float] | None = None
) -> ValueError:
    """``e`` prefixed with the option that gave the value at fault: ``--set NAME=VALUE``, the
    command's own option (``--w``) or ``--params``; the library's defaults never are."""
    text = str(e)
    if text.startswith("--"):
        return e
    field = text.split(" ", 1)[0].rsplit(".", 1)[-1]  # "APFParams.k_rep must be ..." -> k_rep
    if field in sets:
        return ValueError(f"--set {field}: {text}")
    if base and field in base:
        return ValueError(f"--{field.replace('_', '-')}: {text}")
    if args.params is not None:
        return ValueError(f"--params {args.params}: {text}")
    return e


def from_args(args: argparse.Namespace, **base: float) -> HybridParams | None:
    """The parameters that ``--params`` and ``--set`` ask for (:func:`load`), or ``None``
    when neither was given (the caller's defaults stay).

    Args:
      args: parsed options of a parser that :func:`add_options` extended.
      **base: the values of the command's own options (``w=args.w`` for ``--w``): they
        replace the preset's, and ``--set`` may not name them.

    Returns:
      A :class:`jaxplan.hybrid.HybridParams`, or ``None``.

    Raises:
      ValueError: one line naming the option at fault.
    """
    if args.params is None and not args.set:
        return None
    sets = parse_set(args.set)
    for name in sorted(set(sets) & set(base)):
        raise ValueError(f"--set {name}: this command sets {name} with --{name.replace('_', '-')}")
    try:
        return load(args.params or "table3", **{**base, **sets})
    except ValueError as e:
        raise _with_option(e, args, sets, base) from None


def sweep_values(args: argparse.Namespace, sweepable: tuple[str, ...]) -> dict[str, list[float]]:
    """``--params`` and ``--set`` as one-value axes of a sweep: every value of the preset
    that differs from the library's default, and every ``--set`` value.

    Args:
      args: parsed options of a parser that :func:`add_options` extended.
      sweepable: the names the sweep's kind can vary (:class:`jaxplan.sweep.Kind` outer and
        inner); preset values outside them are left out, ``--set`` names outside them are
        an error.

    Returns:
      ``{name: [value]}``.

    Raises:
      ValueError: one line naming the option at fault.
    """
    if args.params is None and not args.set:
        return {}
    sets = parse_set(args.set)
    bad = sorted(set(sets) - set(sweepable))
    if bad:
        raise ValueError(
            f"--set {bad[0]}: not a parameter of this sweep; valid names: {', '.join(sweepable)}"
        )
    try:
        load(args.params or "table3", **sets)  # the whole set is checked
        vals = values(args.params) if args.params is not None else {}
    except ValueError as e:
        raise _with_option(e, args, sets) from None
    defaults = values("table3")
    out = {k: [v] for k, v in vals.items() if k in sweepable and v != defaults[k]}
    out.update({k: [v] for k, v in sets.items()})
    return out


__all__ = [
    "NAMES",
    "PLAN_FIELDS",
    "add_options",
    "describe",
    "from_args",
    "load",
    "parse_set",
    "settable",
    "sweep_values",
]
