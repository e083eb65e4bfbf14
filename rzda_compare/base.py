"""Hyperparameters: declared once per class, validated from data, scikit-learn's constructor convention.

A component class declares its parameters once, as a class attribute::

    class MyDetector(Detector):
        parameters = {
            "window": Param(10.0, "averaging window", unit="s", low=0, low_open=True),
            "project": Param(False, "project the residual on the input zero direction"),
        }

and gets a constructor that stores each of them unchanged under its own
name (no run state), ``get_params``, ``set_params``, ``clone`` and a
readable ``repr``.  The same declaration is a pydantic model
(:meth:`Hyperparameters.params_model`, built by :mod:`rzda_compare.declaration`)
that validates a study spec (the message names the field and what is wrong)
and gives the JSON Schema, and it writes the field table of
``studies/README.md``.  A class may instead write its own ``__init__``;
its parameters are then the signature's, checked by name only.
"""

from __future__ import annotations

import copy
import inspect
from dataclasses import dataclass

from .declaration import ParamError, _show, field_model, params_model, validate_with

__all__ = ["Hyperparameters", "Param", "ParamError", "PlantError"]


class PlantError(ValueError):
    """A plant that cannot be used as asked (infeasible set-point, broken assumption)."""


_TYPES = ("number", "integer", "boolean", "string", "numbers", "number or numbers", "table", "strings")


@dataclass(frozen=True)
class Param:
    """One declared parameter.

    Parameters
    ----------
    default : object
        Default value (``None`` allowed when ``nullable``).
    doc : str
        One line: what it means.
    unit : str
        Unit (``""`` for dimensionless).
    type : str
        ``"number"``, ``"integer"``, ``"boolean"``, ``"string"``, ``"numbers"`` (an array),
        ``"number or numbers"``, ``"table"`` or ``"strings"`` (an array of names); inferred from
        ``default`` when not given.
    choices : tuple, optional
        Allowed values (strings).
    low, high : float, optional
        Bounds on numbers (every entry of an array).
    low_open, high_open : bool
        The bounds are strict.
    length : int, optional
        Required length of an array.
    nullable : bool
        ``None`` (absent in TOML) is allowed: "not given".
    finite : bool
        Numbers must be finite (default True).
    """

    default: object
    doc: str
    unit: str = ""
    type: str = ""
    choices: tuple | None = None
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    length: int | None = None
    nullable: bool = False
    finite: bool = True

    def __post_init__(self):
        if not self.type:
            object.__setattr__(self, "type", _infer(self.default))
        if self.type not in _TYPES:
            raise ValueError(f"Param.type must be one of {_TYPES} (got {self.type!r})")

    def constraint(self):
        """The constraint in words (``"> 0"``, ``"one of 'a', 'b'"``), for docs and messages."""
        parts = []
        if self.choices:
            parts.append("one of " + ", ".join(repr(c) for c in self.choices))
        if self.low is not None:
            parts.append(f"{'>' if self.low_open else '>='} {self.low:g}")
        if self.high is not None:
            parts.append(f"{'<' if self.high_open else '<='} {self.high:g}")
        if self.length is not None:
            parts.append(f"{self.length} entries")
        return ", ".join(parts)

    def check(self, value, path):
        """The value, validated (ints to floats for numbers, lists copied); raises :class:`ParamError`.

        The check is the pydantic model of this one field (:func:`rzda_compare.declaration.field_model`),
        as a class's whole table is :func:`~rzda_compare.declaration.params_model`.
        """
        return validate_with(field_model(self), {"value": value}, path)["value"]


def _infer(default):
    if isinstance(default, bool):
        return "boolean"
    if isinstance(default, int):
        return "integer"
    if isinstance(default, float):
        return "number"
    if isinstance(default, str):
        return "string"
    if isinstance(default, (list, tuple)):
        return "numbers"
    if isinstance(default, dict):
        return "table"
    raise ValueError(f"cannot infer the type of a parameter with default {default!r}; give Param(type=...)")


class Hyperparameters:
    """Base class: parameters declared in ``parameters`` (or read from ``__init__``'s signature)."""

    #: ``{name: Param}``; when a class declares it and writes no ``__init__``, one is made from it.
    parameters: dict = {}

    def __init_subclass__(cls, **kw):
        super().__init_subclass__(**kw)
        if "parameters" in cls.__dict__ and "__init__" not in cls.__dict__:
            cls.__init__ = _make_init(cls, cls.parameters)

    @classmethod
    def declared_parameters(cls) -> dict:
        """``{name: Param}`` of the class (the nearest declaration); ``{}`` when it writes its own ``__init__``."""
        for klass in cls.__mro__:
            if "parameters" in klass.__dict__:
                return dict(klass.__dict__["parameters"])
            if "__init__" in klass.__dict__ and klass is not object:
                return {}
        return {}

    @classmethod
    def _param_names(cls):
        declared = cls.declared_parameters()
        if declared:
            return list(declared)
        sig = inspect.signature(cls.__init__)
        return [p.name for p in sig.parameters.values()
                if p.name != "self" and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)]

    @classmethod
    def validate_params(cls, params: dict, path: str = "params", *, defaults: bool = True) -> dict:
        """Check a table of parameters against the declaration; returns it with defaults filled in.

        Unknown names are an error; with a declaration, the class's pydantic
        model (:meth:`params_model`) checks every value (type, range, choices)
        and runs :meth:`_check_params` on the whole table (constraints between
        fields) as its model validator.  With ``defaults=False``
        only the given values are checked and returned (the caller fills
        the others).  Nothing is instantiated.

        Raises
        ------
        ParamError
            ``"<path>.<name>: <reason>"``.
        """
        if not isinstance(params, dict):
            raise ParamError(path, f"must be a table (got {_show(params)})")
        declared = cls.declared_parameters()
        names = list(declared) or cls._param_names()
        unknown = sorted(set(params) - set(names))
        if unknown:
            also = f"; so are {', '.join(unknown[1:])}" if unknown[1:] else ""  # every unknown name at once
            raise ParamError(f"{path}.{unknown[0]}", f"unknown parameter of {cls.__name__}{also} "
                             f"(known: {', '.join(names) or 'none'})")
        if not declared:
            return dict(params)
        if not defaults:
            return {k: declared[k].check(v, f"{path}.{k}") for k, v in params.items()}
        return validate_with(cls.params_model(), params, path)

    @classmethod
    def params_model(cls):
        """The pydantic model of the declared parameters (:func:`rzda_compare.declaration.params_model`):
        what validates a spec's table of them, fills in the defaults and gives their JSON Schema."""
        return params_model(cls)

    @classmethod
    def _check_params(cls, values: dict, path: str):
        """Constraints between parameters (default none); raise :class:`ParamError` naming the field."""

    def _validated(self):
        """This instance's parameters checked against the declaration (for ``reset``)."""
        return type(self).validate_params(self.get_params(), type(self).__name__)

    def skip(self, model):
        """Why this component cannot run on ``model``, or ``None`` (it can): benchopt's ``skip``.

        A component that needs something a plant may not provide (extra signals, closed forms) says so
        here instead of failing: the contract suites skip it on that plant with the reason, and a study
        writes its rows with ``status = "skipped"`` and the reason as the error.

        Parameters
        ----------
        model : Plant
            The plant (the nominal model) it would run on.

        Returns
        -------
        str or None
            The reason, in words.
        """
        return None

    def get_params(self):
        """Hyperparameters as given to the constructor.

        Raises
        ------
        AttributeError
            When an ``__init__`` argument is not stored under its own name (the
            convention ``clone`` and the study runner rely on); the message says so.
        """
        out = {}
        for name in self._param_names():
            try:
                out[name] = getattr(self, name)
            except AttributeError:
                raise AttributeError(f"{type(self).__name__}: __init__ takes {name!r} but stores no attribute "
                                     f"{name!r}; store every __init__ argument unchanged under its own name "
                                     f"(self.{name} = {name})") from None
        return out

    def set_params(self, **params):
        names = self._param_names()
        bad = sorted(set(params) - set(names))
        if bad:
            raise TypeError(f"unrecognized keyword(s): {bad}")
        for k, v in params.items():
            setattr(self, k, v)
        return self

    def clone(self):
        """A fresh, unreset instance with the same hyperparameters."""
        return type(self)(**copy.deepcopy(self.get_params()))

    def __repr__(self):
        try:
            params = self.get_params()
        except AttributeError:  # a repr never raises; the contract checks say what is wrong
            return f"{type(self).__name__}(<parameters not stored under their names>)"
        args = ", ".join(f"{k}={v!r}" for k, v in params.items())
        return f"{type(self).__name__}({args})"


def _make_init(cls, declared):
    names = list(declared)

    def __init__(self, *args, **kwargs):
        if len(args) > len(names):
            raise TypeError(f"{cls.__name__}() takes at most {len(names)} positional argument(s)")
        given = dict(zip(names, args, strict=False))
        dup = sorted(set(given) & set(kwargs))
        if dup:
            raise TypeError(f"{cls.__name__}() got multiple values for {dup}")
        given.update(kwargs)
        bad = sorted(set(given) - set(names))
        if bad:
            raise TypeError(f"unrecognized keyword(s): {bad}")
        for name in names:
            setattr(self, name, given[name] if name in given else copy.deepcopy(declared[name].default))

    __init__.__signature__ = inspect.Signature(
        [inspect.Parameter("self", inspect.Parameter.POSITIONAL_OR_KEYWORD)] +
        [inspect.Parameter(n, inspect.Parameter.POSITIONAL_OR_KEYWORD, default=declared[n].default) for n in names])
    __init__.__doc__ = f"Store the hyperparameters of {cls.__name__} (see the class docstring)."
    __init__._from_parameters = True
    return __init__
