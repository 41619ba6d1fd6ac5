"""The range tables of the parameter sets (jaxplan._checks): each set declares its table once,
the door (ValueError) and the traced mask (INVALID_INPUT) read it and agree, and the tuner's
settings are checked from their own table."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxplan import apf, hybrid
from jaxplan._checks import Bound, Range, check_number, check_ranges, range_text, ranges_valid
from jaxplan.tune import _settings as settings
from jaxplan.tune._surrogate import SurrogateConfig

F32 = np.float32
#: the ends of the tables' ranges, one float32 step either side of them, and the non-finite
EDGES = sorted(
    {
        float(x)
        for e in (0.0, 1e-6, 0.5, 1.0, 2.0, 3.0, 1e6)
        for x in (F32(e), np.nextafter(F32(e), F32(-np.inf)), np.nextafter(F32(e), F32(np.inf)))
    }
    | {-1.0, 3.4e38, -np.inf, np.inf}
)
#: XLA's comparisons may read a negative subnormal as -0 (see ranges_valid): not compared here
EDGES = [v for v in EDGES if not (v < 0 and abs(v) < np.finfo(np.float32).tiny)] + [np.nan]


def _door(owner, table, values, bounds):
    try:
        check_ranges(owner, table, values, bounds)
    except ValueError as e:
        return str(e)
    return None


@pytest.mark.parametrize(
    "owner, params, table, bounds, finite",
    [
        ("APFParams", apf.APFParams(), apf.RANGES, {"rho0": Bound(2.0, "rho0_max")}, False),
        ("HybridParams", hybrid.HybridParams(apf=None), hybrid.RANGES, None, True),
    ],
    ids=["apf", "hybrid"],
)
def test_the_door_and_the_traced_mask_read_one_table(owner, params, table, bounds, finite):
    values = jnp.asarray(EDGES, jnp.float32)
    mask = jax.jit(lambda p: jax.vmap(lambda q: ranges_valid(table, q, bounds, finite=finite))(p))
    for name in table:
        batch = params._replace(**{f: jnp.full(len(EDGES), getattr(params, f), jnp.float32) for f in table})
        traced = np.asarray(mask(batch._replace(**{name: values})))
        for v, ok in zip(EDGES, traced):
            message = _door(owner, table, params._replace(**{name: v}), bounds)
            assert (message is None) == bool(ok), (name, v, message)
            if message is not None:
                assert message.startswith(f"{owner}.{name} must be a finite number "), message


def test_a_batch_is_checked_whole_and_a_traced_field_is_left_to_the_mask():
    p = apf.default_params(k_rep=jnp.array([1.0, 2e6, 3.0]))
    with pytest.raises(
        ValueError, match=r"APFParams\.k_rep must be a finite number in \[0, 1e6\] \(got 2000000\.0\)"
    ):
        apf.check_params(p)
    seen = []
    jax.jit(lambda q: seen.append(apf.check_params(q)) or q.k_rep)(apf.default_params(k_rep=-1.0))
    assert seen == [None]


def test_the_messages_name_the_rule():
    assert range_text(apf.RANGES["k_att"]) == "a finite number in [0, 1e6]"
    assert range_text(apf.RANGES["rho0"], Bound(2.5, "rho0_max", " (raise it)")) == (
        "a finite number in [1e-6, rho0_max = 2.5] (raise it)"
    )
    assert [range_text(r) for r in hybrid.RANGES.values()] == [
        "a finite number in [0, 1]",
        "a finite number >= 0",
        "a finite number >= 0",
        "a finite number > 0",
    ]
    with pytest.raises(ValueError, match=r"rho0 must be a finite number in \[1e-6, rho0_max = 2\] \(raise"):
        apf.check_params(apf.default_params(rho0=2.5))
    with pytest.raises(ValueError, match=r"HybridParams\.spacing must be a finite number > 0 \(got 0\.0\)"):
        hybrid.check_params(hybrid.default_params()._replace(spacing=0.0))


def test_each_table_lists_fields_of_its_set_in_their_order():
    assert tuple(apf.RANGES) == apf.APFParams._fields
    for table, fields in (
        (hybrid.RANGES, hybrid.HybridParams._fields),
        (settings.SETTINGS_RANGES, settings.TuneSettings._fields),
        (settings.SURROGATE_RANGES, SurrogateConfig._fields),
    ):
        assert list(table) == [f for f in fields if f in table]


@pytest.mark.parametrize(
    "value, r, ok",
    [
        (4, Range(4, integer=True), True),
        (3, Range(4, integer=True), False),
        (4.0, Range(4, integer=True), False),  # an integer setting takes an int
        (True, Range(0, integer=True), False),  # a bool is not a number
        (True, Range(0.0), False),
        (10**400, Range(0, integer=True), True),
        (10**400, Range(0.0), False),  # past float's range: not a finite number
        (0.0, Range(0.0, low_open=True), False),
        (2.0, Range(0.0, 2.0, low_open=True), True),
        (0.6000000001, Range(0.0, 0.6), False),  # compared as given, no float32 rounding
        (float("nan"), Range(0.0), False),
        (float("inf"), Range(0.0), False),
        ("1", Range(0.0), False),
    ],
)
def test_a_plain_setting(value, r, ok):
    if ok:
        check_number("x", value, r)
    else:
        with pytest.raises(ValueError, match=r"^x must be (a finite number|an integer) "):
            check_number("x", value, r)


def test_the_tuner_settings_are_checked_from_their_tables():
    s = settings.TuneSettings()
    settings.check_settings(s)
    for field, bad, message in [
        ("size", 3, "size must be an integer >= 4, got 3"),
        ("density", 0.7, "density must be a finite number in [0, 0.6], got 0.7"),
        ("lr", 0.0, "lr must be a finite number > 0, got 0.0"),
        ("rho0_min", 0.0, "rho0_min must be a finite number in (0, 2], got 0.0"),
        ("max_steps", -1, "max_steps must be an integer >= 0, got -1"),
    ]:
        with pytest.raises(ValueError) as e:
            settings.check_settings(s._replace(**{field: bad}))
        assert str(e.value) == message
    for field, bad, message in [
        ("horizon", 0, "horizon must be an integer >= 1, got 0"),
        ("delta", 0.0, "surrogate delta must be a finite number > 0, got 0.0"),
        ("w_clear", -1.0, "surrogate weight w_clear must be a finite number >= 0, got -1.0"),
    ]:
        with pytest.raises(ValueError) as e:
            settings.check_settings(s._replace(surrogate=s.surrogate._replace(**{field: bad})))
        assert str(e.value) == message
