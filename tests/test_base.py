"""Declared parameters: one declaration gives the constructor, clone, repr and the spec check."""

import pytest

from rzda_compare.base import Hyperparameters, Param, ParamError


class Thing(Hyperparameters):
    parameters = {
        "rate": Param(1.0, "a rate", unit="1/s", low=0, low_open=True),
        "mode": Param("a", "a mode", choices=("a", "b")),
        "gains": Param([1.0, 2.0], "two gains", length=2),
        "point": Param(None, "optional point", type="numbers", nullable=True),
    }


def test_the_declaration_makes_the_constructor_and_clone():
    t = Thing(rate=2.0)
    assert t.get_params() == {"rate": 2.0, "mode": "a", "gains": [1.0, 2.0], "point": None}
    assert repr(t) == "Thing(rate=2.0, mode='a', gains=[1.0, 2.0], point=None)"
    c = t.clone()
    assert c is not t and c.get_params() == t.get_params() and c.gains is not t.gains
    with pytest.raises(TypeError, match=r"unrecognized keyword\(s\): \['rat'\]"):
        Thing(rat=1.0)
    assert Thing(3.0).rate == 3.0  # positional in declaration order


@pytest.mark.parametrize("params, message", [
    ({"rate": 0.0}, "x.rate: must be > 0 1/s (got 0)"),
    ({"rate": float("nan")}, "x.rate: must be a finite number (got nan)"),
    ({"rate": True}, "x.rate: must be a number (got boolean True)"),
    ({"mode": "c"}, "x.mode: must be one of 'a', 'b' (got 'c')"),
    ({"gains": [1.0]}, "x.gains: must have 2 entries (got 1)"),
    ({"gains": [1.0, "2"]}, "x.gains[1]: must be a number (got string '2')"),
    ({"colour": 1}, "x.colour: unknown parameter of Thing (known: rate, mode, gains, point)"),
])
def test_a_bad_value_is_refused_with_the_field_and_the_reason(params, message):
    with pytest.raises(ParamError) as exc:
        Thing.validate_params(params, "x")
    assert str(exc.value) == message


def test_validation_fills_defaults_and_coerces_numbers():
    assert Thing.validate_params({"rate": 2, "point": [1, 2]}, "x") == {
        "rate": 2.0, "mode": "a", "gains": [1.0, 2.0], "point": [1.0, 2.0]}
