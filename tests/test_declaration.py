"""A component's declared parameters as a pydantic model: validation, defaults, constraints, JSON Schema."""

import math

import pytest

from rzda_compare.base import Hyperparameters, Param, ParamError
from rzda_compare.declaration import params_model, validate_with
from rzda_compare.registry import GROUPS, available, resolve


class _Window(Hyperparameters):
    """A component with a window and a choice."""

    parameters = {
        "start": Param(0.0, "when it begins", unit="s", low=0),
        "stop": Param(None, "when it ends", unit="s", type="number", nullable=True, low=0),
        "shape": Param("step", "time profile", choices=("step", "ramp")),
        "lags": Param(2, "lags", low=1),
        "gains": Param([1.0, 1.0], "gains", length=2, low=0, low_open=True),
        "signals": Param(None, "signals", type="strings", nullable=True, choices=("h3", "h4")),
    }

    @classmethod
    def _check_params(cls, v, path):
        if v["stop"] is not None and not v["stop"] > v["start"]:
            raise ParamError(f"{path}.stop", f"must be > start (got {v['stop']:g})")


def test_the_model_fills_defaults_and_converts_integers_to_floats():
    out = _Window.validate_params({"start": 1, "stop": 5}, "x")
    assert out == {"start": 1.0, "stop": 5.0, "shape": "step", "lags": 2, "gains": [1.0, 1.0], "signals": None}
    assert isinstance(out["start"], float) and isinstance(out["lags"], int)
    assert params_model(_Window) is _Window.params_model()  # built once per class


@pytest.mark.parametrize("params, message", [
    ({"start": "1"}, "x.start: must be a number (got string '1')"),
    ({"start": True}, "x.start: must be a number (got boolean True)"),
    ({"start": -1}, "x.start: must be >= 0 s (got -1)"),
    ({"start": math.inf}, "x.start: must be a finite number (got inf)"),
    ({"lags": 1.5}, "x.lags: must be an integer (got number 1.5)"),
    ({"lags": True}, "x.lags: must be an integer (got boolean True)"),
    ({"shape": "saw"}, "x.shape: must be one of 'step', 'ramp' (got 'saw')"),
    ({"gains": [1.0]}, "x.gains: must have 2 entries (got 1)"),
    ({"gains": [1.0, "a"]}, "x.gains[1]: must be a number (got string 'a')"),
    ({"gains": [1.0, 0.0]}, "x.gains[1]: must be > 0 (got 0)"),
    ({"signals": ["h3", "h3"]}, "x.signals: names a signal twice (got ['h3', 'h3'])"),
    ({"signals": ["h3", "h9"]}, "x.signals: 'h9' is not one of 'h3', 'h4'"),
    ({"start": 5.0, "stop": 2.0}, "x.stop: must be > start (got 2)"),  # the model validator
    ({"stpo": 2.0}, "x.stpo: unknown parameter of _Window"),
])
def test_a_bad_value_is_one_line_naming_the_field(params, message):
    with pytest.raises(ParamError) as err:
        _Window.validate_params(params, "x")
    assert str(err.value).startswith(message)
    assert "\n" not in str(err.value)


def test_a_constraint_error_keeps_its_own_path_through_the_model():
    with pytest.raises(ParamError) as err:
        validate_with(params_model(_Window), {"start": 5.0, "stop": 2.0}, "attack.params")
    assert err.value.path == "attack.params.stop"


def test_the_json_schema_of_a_component_is_its_model_s():
    props = _Window.params_model().model_json_schema()["properties"]
    assert props["start"]["minimum"] == 0 and props["start"]["unit"] == "s"
    assert props["gains"]["minItems"] == props["gains"]["maxItems"] == 2
    assert set(props["shape"]["enum"]) == {"step", "ramp"}


def test_every_registered_kind_s_defaults_pass_their_own_fields():
    """Each declared default passes its field's model (a default outside its own range would refuse every spec
    that leaves it out); a default left unset (``None``) is said to be required unless it may be unset."""
    for group in GROUPS:
        if group == "plant":
            continue
        for name in available(group):
            cls = resolve(group, name)
            declared = cls.declared_parameters()
            given = {k: p.default for k, p in declared.items() if p.default is not None}
            assert cls.validate_params(given, name, defaults=False).keys() == given.keys()
            for k, p in declared.items():
                if p.default is None and not p.nullable:
                    with pytest.raises(ParamError, match=r"is required"):
                        p.check(None, f"{name}.{k}")


def test_an_integer_with_a_float_or_infinite_bound_and_a_parameter_named_like_pydantic_s_methods():
    import math

    class Odd(Hyperparameters):
        parameters = {"n": Param(3, "n", low=0.5), "m": Param(3, "m", high=math.inf),
                      "model_config": Param(1.0, "a name pydantic's models use"), "json": Param(True, "another")}

    assert Odd.validate_params({"n": 1, "model_config": 2}, "x") == {"n": 1, "m": 3, "model_config": 2.0,
                                                                    "json": True}
    with pytest.raises(ParamError, match=r"^x\.n: must be >= 0\.5 \(got 0\)$"):
        Odd.validate_params({"n": 0}, "x")
    assert list(Odd.params_model().model_json_schema()["properties"]) == ["n", "m", "model_config", "json"]


def test_a_plant_s_table_built_again_on_every_call_makes_no_new_model():
    from rzda_compare.declaration import _MODELS
    from rzda_compare.four_tank import FourTank

    for _ in range(3):
        for p in FourTank.parameter_table().values():
            p.check(p.default if p.default is not None else 1.0, "plant.true.x")
    n = len(_MODELS)
    for _ in range(20):
        for p in FourTank.parameter_table().values():
            p.check(p.default if p.default is not None else 1.0, "plant.true.x")
    assert len(_MODELS) == n
