"""A component's declared parameters as a pydantic model: the one validation of a spec's values.

A class declares its parameters as a table of :class:`~rzda_compare.base.Param` (its default, meaning,
unit and range, in one line each); :func:`params_model` turns that table into a pydantic model, as the
framework sections of a spec are pydantic models (:mod:`rzda_compare.spec.schema`).  That model checks
every value (strict types: no string read as a number, no boolean as an integer; ranges; lengths; choices),
fills in the defaults, runs the class's constraints between fields (``_check_params``) as a model
validator, and gives the JSON Schema of the component's table.  A pydantic error becomes one
:class:`~rzda_compare.base.ParamError` naming the field (``"<path>.<name>[<i>]: <reason>"``).
"""

from __future__ import annotations

import copy
import math
from typing import Annotated, Any, Literal

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, ValidationError, create_model, model_validator

__all__ = ["ParamError", "params_model", "validate_with", "field_model"]

_MODELS: dict = {}


class ParamError(ValueError):
    """An invalid parameter value or spec field (also :class:`rzda_compare.SpecError`, the same class);
    ``str(err)`` is ``"<field>: <reason>"``.

    Parameters
    ----------
    path : str
        The field's path, e.g. ``attack.onset``.
    reason : str
        What is wrong with it.
    """

    def __init__(self, path, reason):
        self.path = path
        self.reason = reason
        super().__init__(f"{path}: {reason}")


def _show(value):
    kind = {bool: "boolean", int: "integer", float: "number", str: "string", list: "array",
            dict: "table"}.get(type(value), type(value).__name__)
    text = repr(value)
    return f"{kind} {text if len(text) <= 40 else text[:37] + '...'}"


def _unique(v):
    if len(set(v)) != len(v):
        raise ValueError(f"names a signal twice (got {v!r})")
    return v


def _not_nan(v):
    if math.isnan(v):
        raise ValueError("must be a number or an infinity (got nan)")
    return v


def _range_words(p, value):
    """``"must be >= 0, < 1 s (got 2)"``: a value outside the declared bounds, in words."""
    words = [f"{'>' if p.low_open else '>='} {p.low:g}"] if p.low is not None else []
    words += [f"{'<' if p.high_open else '<='} {p.high:g}"] if p.high is not None else []
    return f"must be {', '.join(words)}{' ' + p.unit if p.unit else ''} (got {value:g})"


def _int_bounds(p):
    def check(v):
        lo, hi = p.low, p.high
        if (lo is not None and (v <= lo if p.low_open else v < lo)) or \
                (hi is not None and (v >= hi if p.high_open else v > hi)):
            raise ValueError(_range_words(p, v))
        return v
    return check


def _one_of(choices):
    def check(v):
        bad = next((x for x in v if x not in choices), None)
        if bad is not None:
            raise ValueError(f"{bad!r} is not one of {', '.join(repr(c) for c in choices)}")
        return v
    return check


def _annotation(p):
    """The pydantic type of a :class:`Param` (without ``None``)."""
    bounds = {k: v for k, v in (("gt" if p.low_open else "ge", p.low), ("lt" if p.high_open else "le", p.high))
              if v is not None}
    num = Annotated[float, Field(allow_inf_nan=not p.finite, **bounds)]
    if not p.finite:  # infinities allowed, never nan
        num = Annotated[num, AfterValidator(_not_nan)]
    if p.type == "number":
        return num
    if p.type == "integer":  # its bounds may be floats or infinities: compared, not coerced to integers
        return Annotated[int, AfterValidator(_int_bounds(p))] if bounds else int
    if p.type == "boolean":
        return bool
    if p.type == "string":
        return Literal[tuple(p.choices)] if p.choices else str
    if p.type == "table":
        return dict[str, Any]
    if p.type == "strings":  # names checked after the duplicates, as the messages say
        names = Annotated[list[Annotated[str, Field(min_length=1)]], Field(min_length=1), AfterValidator(_unique)]
        if p.choices:
            names = Annotated[names, AfterValidator(_one_of(p.choices)),
                              Field(json_schema_extra={"items": {"type": "string", "enum": list(p.choices)}})]
        return names
    n = {"min_length": p.length or 1, **({"max_length": p.length} if p.length is not None else {})}
    vector = Annotated[list[num], Field(**n)]
    if p.type == "numbers":
        return vector
    return num | vector  # "number or numbers"


def _field(p, alias=None):
    """``(annotation, FieldInfo)`` of a :class:`Param`: its type, default, meaning and unit (``alias``: its name
    in the data, when the model's attribute is another)."""
    ann = _annotation(p) | None if p.nullable else _annotation(p)
    info = Field(default=copy.deepcopy(p.default), description=p.doc + (f" [{p.unit}]" if p.unit else ""),
                 alias=alias,
                 json_schema_extra={"unit": p.unit} if p.unit else None,
                 union_mode="left_to_right" if p.type == "number or numbers" else None)
    return ann, info


class _Params(BaseModel):
    """Base of the generated models: unknown names refused, no coercion, defaults checked too."""

    model_config = ConfigDict(extra="forbid", strict=True, validate_default=True)


def params_model(cls) -> type[BaseModel]:
    """The pydantic model of ``cls``'s declared parameters (built once per class).

    Parameters
    ----------
    cls : type
        A :class:`~rzda_compare.base.Hyperparameters` subclass with a ``parameters`` table.

    Returns
    -------
    type of pydantic.BaseModel
        Fields in declaration order; ``cls._check_params`` runs as its model validator, with the field's
        path from the validation context.
    """
    model = _MODELS.get(cls)
    if model is not None:
        return model
    declared = cls.declared_parameters()

    attrs = {name: f"p{i}" for i, name in enumerate(declared)}  # a parameter may be named model_config, json...

    def _constraints(self, info):
        values = {name: getattr(self, attrs[name]) for name in declared}
        cls._check_params(values, (info.context or {}).get("path", cls.__name__))
        return self

    fields = {}
    for name, p in declared.items():
        fields[attrs[name]] = _field(p, alias=name)
    model = create_model(f"{cls.__name__}Params", __base__=_Params, __doc__=(cls.__doc__ or cls.__name__),
                         __validators__={"_constraints": model_validator(mode="after")(_constraints)}, **fields)
    model.declared = declared
    model.attrs = attrs
    _MODELS[cls] = model
    return model


def field_model(p) -> type[BaseModel]:
    """A model of the one field ``value`` declared by ``p`` (what :meth:`Param.check` validates with); one per
    distinct declaration (a plant's table of parameters is built again on every call)."""
    key = ("field", repr(p))
    model = _MODELS.get(key)
    if model is None:
        model = create_model("Value", __base__=_Params, value=_field(p))
        model.param = p
        model.declared = {"value": p}
        _MODELS[key] = model
    return model


def validate_with(model, values: dict, path: str) -> dict:
    """``values`` validated by ``model`` (from :func:`params_model` or :func:`field_model`), as a dict.

    Raises
    ------
    ParamError
        ``"<path>.<name>: <reason>"`` of the first bad field (a constraint's own error unchanged).
    """
    try:
        out = model.model_validate(values, context={"path": path})
    except ValidationError as exc:
        raise _error(model, values, path, exc.errors()) from None
    except ParamError:
        raise
    attrs = getattr(model, "attrs", None) or {name: name for name in model.declared}
    return {name: getattr(out, attrs[name]) for name in model.declared}


def _error(model, values, path, errors):
    first = errors[0]
    if not first["loc"]:  # the model validator: the class's own constraint between fields
        err = first.get("ctx", {}).get("error")
        return err if isinstance(err, ParamError) else ParamError(path, str(err or first["msg"]))
    names = {a: n for n, a in (getattr(model, "attrs", None) or {}).items()}
    errors = [{**e, "loc": (names.get(e["loc"][0], e["loc"][0]),) + tuple(e["loc"][1:])} if e["loc"] else e
              for e in errors]  # a default's error names the model's attribute, an input's the parameter
    first = errors[0]
    name = first["loc"][0]
    p = model.declared[name]
    value = values.get(name, p.default)
    if p.type == "number or numbers" and value is not None:  # the member the value's kind selects
        member = [e for e in errors if e["loc"][:1] == (name,) and len(e["loc"]) > 1
                  and str(e["loc"][1]).startswith("list[") == isinstance(value, list)]
        first = member[0] if member else first
        loc = (name,) + tuple(first["loc"][2:])
    else:
        loc = first["loc"]
    if (p.type in ("numbers", "number or numbers") and isinstance(value, list) and p.length is not None
            and len(value) != p.length):  # a wrong length is said before a wrong entry
        first, loc = {"type": "too_short"}, (name,)
    field = path if getattr(model, "param", None) is not None else f"{path}.{name}"
    index = next((i for i in loc[1:] if isinstance(i, int)), None) if p.type != "strings" else None
    where = f"{field}[{index}]" if index is not None else field
    item = value[index] if index is not None else value
    return ParamError(where, _reason(p, first, item, value, where == field))


def _reason(p, err, item, value, whole):
    """Why ``item`` (the field's value, or the entry of it the error ``err`` is at) is refused, in words."""
    kind = err["type"]
    if value is None:
        return f"is required ({p.doc})"
    if kind in ("greater_than", "greater_than_equal", "less_than", "less_than_equal"):
        return _range_words(p, item)
    if kind == "finite_number":
        return f"must be a finite number (got {item!r})"
    if kind == "value_error":  # a validator of the field: its message is the reason
        return str(err.get("ctx", {}).get("error", err["msg"]))
    if p.type == "boolean":
        return f"must be true or false (got {_show(value)})"
    if p.type == "string":
        if kind == "literal_error" and isinstance(value, str):
            return f"must be one of {', '.join(repr(c) for c in p.choices)} (got {value!r})"
        return f"must be a string (got {_show(value)})"
    if p.type == "table":
        return f"must be a table (got {_show(value)})"
    if p.type == "strings":
        return f"must be a non-empty array of names (got {_show(value)})"
    if p.type == "integer":
        return f"must be an integer (got {_show(value)})"
    if p.type == "number" or (p.type == "number or numbers" and not isinstance(value, list)):
        return f"must be a number (got {_show(value)})"
    if not isinstance(value, list):
        return f"must be an array of numbers (got {_show(value)})"
    if kind in ("too_short", "too_long") and whole:
        return f"must have {p.length} entries (got {len(value)})" if p.length is not None else "must not be empty"
    return f"must be a number (got {_show(item)})"
