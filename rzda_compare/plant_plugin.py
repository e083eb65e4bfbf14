"""A plant's plugin metadata: how a spec builds it (parameters, presets, their nominal models, controllers and
set-points, the plant-scaled study defaults).  :class:`~rzda_compare.plant.Plant` inherits it; the model
itself (dynamics, steady states, zero dynamics) is :mod:`rzda_compare.plant`."""

from __future__ import annotations

import dataclasses

from .base import Param, ParamError


class PlantPlugin:
    """The class data a plant plugin declares besides its model, and the constructors a spec uses.

    Everything here has a default (a plant without parameters or presets is built with ``cls()``).
    """

    #: the frozen dataclass of the plant's parameters (its constructor's only argument)
    Params = None
    #: ``{field: Param(...)}`` (or ``(unit, one-line meaning)``) of :attr:`Params`: unit, meaning and range, for docs
    #: and the spec's checks (:meth:`parameter_table`)
    param_docs: dict = {}
    #: named parameter sets ``{name: Params(...)}``; the first is the default truth
    presets: dict = {}
    #: ``{preset: preset of its nominal model}`` (used when a spec names no nominal model)
    nominal_of: dict = {}
    #: ``{preset: {"kind": ..., <controller parameters>}}``: a controller that stabilises the preset
    controller_of: dict = {}
    #: ``{preset: output set-point}``: its usual operating point (the contract loop runs there)
    setpoints: dict = {}
    #: ``{field path: value}``: what a study of this plant takes for a field its spec leaves out, where the
    #: framework has no default because the value depends on the plant's time and size scales, e.g.
    #: ``{"sim.horizon": 1200.0, "attack.onset": 700.0, "reference.level": 10.0}``.  Paths name framework
    #: fields (``sim.horizon``, ``alarm.window``, ``alarm.floor``, ``evaluation.commissioning``,
    #: ``reference.level`` of a constant reference), the attack's parameters (``attack.<param>``, applied when
    #: the attack declares the parameter) and the mitigators' (``mitigators.<param>``, applied to every
    #: mitigator that declares it).  A field neither the spec nor this table gives is required.
    study_defaults: dict = {}
    #: the contract loop's scales (:mod:`rzda_compare.testing`), each optional: ``"Ts"`` the sample period [s]
    #: (0.25), ``"step"`` the reference step per output (10 % of the set-point), ``"noise_std"`` the output
    #: noise (0.005 of the set-point), ``"attack_onset"`` [s] where the attack checks start an attack (the
    #: study's default onset).  The loop's horizon and times are stated in samples, so a plant sampled every
    #: millisecond is checked in as many samples as one sampled every quarter second.
    contract_scales: dict = {}


    @classmethod
    def study_default(cls, path, what=None):
        """:attr:`study_defaults` ``[path]``; a ``ValueError`` naming ``what`` (default ``path``) when not declared."""
        if path not in cls.study_defaults:
            raise ValueError(f"{what or path} is required: {cls.__name__} declares no default for it "
                             f"({cls.__name__}.study_defaults has no {path!r})")
        return cls.study_defaults[path]

    @classmethod
    def from_spec(cls, preset=None, **overrides):
        """The plant of a preset with some parameters changed (``overrides`` are field values)."""
        if cls.Params is None:
            if preset is not None or overrides:
                raise ValueError(f"{cls.__name__} has no parameters to set")
            return cls()
        name = preset if preset is not None else next(iter(cls.presets), None)
        if name is None:
            base = cls.Params()
        elif name not in cls.presets:
            raise ValueError(f"unknown preset {name!r} of {cls.__name__} (presets: {', '.join(cls.presets)})")
        else:
            base = cls.presets[name]
        fields = {f.name for f in dataclasses.fields(cls.Params)}
        bad = sorted(set(overrides) - fields)
        if bad:
            raise ParamError(bad[0], f"unknown parameter of {cls.__name__} (known: {', '.join(sorted(fields))})")
        return cls(dataclasses.replace(base, **overrides))

    @classmethod
    def parameter_table(cls) -> dict:
        """``{field: Param}`` of :attr:`Params` (defaults from the first preset), for docs and spec checks.

        :attr:`param_docs` declares each field as every component declares its parameters: a
        :class:`~rzda_compare.base.Param` (unit, meaning and range; its default is the first preset's
        value), or a ``(unit, meaning)`` pair for a field without a range.

        Returns
        -------
        dict
        """
        if cls.Params is None:
            return {}
        base = next(iter(cls.presets.values()), None) or cls.Params()
        out = {}
        for f in dataclasses.fields(cls.Params):
            decl = cls.param_docs.get(f.name, ("", f.name))
            value = getattr(base, f.name)
            if isinstance(decl, Param):
                out[f.name] = dataclasses.replace(decl, default=value)
            else:
                unit, doc = decl
                out[f.name] = Param(value, doc, unit=unit)
        return out

    def interpolate(self, other, factor):
        """Parameters ``self + factor * (other - self)`` field by field (numbers only): a model-mismatch axis."""
        a, b = self.params, other.params
        changes = {f.name: getattr(a, f.name) + factor * (getattr(b, f.name) - getattr(a, f.name))
                   for f in dataclasses.fields(a) if isinstance(getattr(a, f.name), (int, float))
                   and not isinstance(getattr(a, f.name), bool) and getattr(a, f.name) != getattr(b, f.name)}
        return type(self)(dataclasses.replace(a, **changes))
