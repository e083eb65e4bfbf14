"""The validated spec as a typed object (:class:`Spec`), and the JSON Schema of the spec files for editors.

:func:`rzda_compare.spec.validate_spec` returns a :class:`Spec`: the loop, the
tasks and the report read ``spec.sim.Ts`` or ``spec.attack.onset``, never a
raw table.  ``spec.model_dump()`` is the plain dictionary a case's id is the
hash of.  :func:`json_schema` describes what a user writes: the framework
sections from their models, each component section from the parameters its
registered kinds declare, and a list wherever a list sweeps a field.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, ValidationError, model_validator

from .rules import cross_field_rules
from .schema import (
    SECTIONS,
    AlarmSection,
    AttackSearchSection,
    CalibrationSection,
    DesignSection,
    EvaluationSection,
    Header,
    NoiseSection,
    Number,
    ReferenceSection,
    RequirementsSection,
    Section,
    SequentialSection,
    SimSection,
    SpecError,
    SweepSection,
    WorstCaseSection,
)
from .sweeps import FIXED_LISTS

__all__ = ["Spec", "Component", "Entry", "DisturbanceEntry", "AttackSpec", "PlantSpec", "PlantModel", "json_schema"]


class _Validated(BaseModel):
    """A validated part of a spec: values as validation left them (no coercion), attributes may be refined."""

    model_config = ConfigDict(extra="forbid")


class Component(_Validated):
    """A component: its registered kind and its validated parameters."""

    kind: str
    params: dict[str, Any] = {}


class Entry(Component):
    """An entry of ``[[detectors]]`` or ``[[mitigators]]``: a component with its label in the tables."""

    label: str


class DisturbanceEntry(Entry):
    """An entry of ``[[disturbances]]``: which runs it is present in, and whether it is a legitimate change or a
    fault (an alarm under a fault detects it; it is never in the calibration runs)."""

    during: Literal["all", "evaluation"] = "all"
    role: Literal["change", "fault"] = "change"


class AttackSpec(BaseModel):
    """``[attack]``: the kind and, flat beside it, the attack's declared parameters (``spec.attack.onset``)."""

    model_config = ConfigDict(extra="allow")
    kind: str

    @property
    def params(self) -> dict:
        """The attack's parameters (everything but ``kind``)."""
        return dict(self.model_extra or {})


class PlantModel(_Validated):
    """One of the plant's two models: a preset and the parameters given over it."""

    preset: str | None = None
    params: dict[str, Any] = {}


class PlantSpec(_Validated):
    """``[plant]``: the kind, the true plant, the nominal model and the mismatch between them."""

    kind: str
    true: PlantModel
    nominal: PlantModel
    mismatch: Number | None = None


class Spec(_Validated):
    """One validated case of a study: every default filled in, every component resolved and checked.

    Built by :func:`rzda_compare.spec.validate_spec`; read as attributes.
    ``model_dump()`` gives the plain dictionary (a case's identity).
    """

    name: str
    description: str = ""
    claims: dict[str, Any] = {}
    reference: ReferenceSection
    design: DesignSection
    noise: NoiseSection
    evaluation: EvaluationSection
    calibration: CalibrationSection
    requirements: RequirementsSection
    alarm: AlarmSection
    sim: SimSection
    sweep: SweepSection
    worst_case: WorstCaseSection
    attack_search: AttackSearchSection = AttackSearchSection()  # stored specs from before the section: defaults
    sequential: SequentialSection = SequentialSection()  # stored specs from before the section: one stage
    plant: PlantSpec
    controller: Component
    attack: AttackSpec
    detector: Component | None = None
    detectors: list[Entry] = []
    mitigators: list[Entry] = []
    disturbances: list[DisturbanceEntry] = []
    components: list[Entry] = []
    metrics: list[Entry] = []

    @classmethod
    def from_validated(cls, data: dict) -> Spec:
        """The typed spec of a validated dictionary (the sections are not checked again).

        Parameters
        ----------
        data : dict
            What validation produced.

        Returns
        -------
        Spec
        """
        parts = {k: (SECTIONS[k].model_construct(**v) if k in SECTIONS else v) for k, v in data.items()}
        try:
            return cls.model_validate(parts)
        except ValidationError as exc:  # a rule's own one-line error, not pydantic's wrapping of it
            err = exc.errors()[0].get("ctx", {}).get("error")
            if isinstance(err, SpecError):
                raise err from None
            raise

    @model_validator(mode="after")
    def _rules(self):
        """The rules between sections (:func:`rzda_compare.spec.rules.cross_field_rules`)."""
        cross_field_rules(self)
        return self


# --- the JSON Schema of a spec file, for editors ------------------------------------------------------------

def _params_schema(cls, group) -> dict:
    """``{name: JSON Schema}`` of a kind's parameters, from the pydantic model that validates them."""
    from ..declaration import field_model

    if group == "plant":  # a plant's table: its declared parameters beside its presets' values
        props = {k: field_model(p).model_json_schema()["properties"]["value"]
                 for k, p in cls.parameter_table().items()}
    else:
        props = cls.params_model().model_json_schema()["properties"] if cls.declared_parameters() else {}
    out = {}
    for k, sch in props.items():
        sch = _json_type_fix(sch)
        if sch.get("default", 0) is None:  # "not given": TOML has no null to write
            sch.pop("default")
        out[k] = sch
    return out


def _sweepable(schema: dict) -> dict:
    """A field's schema that also admits a sweep: a list of values (of vectors, for a vector field)."""
    return {"anyOf": [schema, {"type": "array", "items": schema, "minItems": 1,
                               "description": "a sweep: one case per value"}]}


def _labelled(schema: dict) -> dict:
    """The schema of one table of an array of tables that sweeps a section: the table plus its ``label``."""
    import copy

    out = copy.deepcopy(schema)
    for table in out.get("anyOf", [out]):
        table.setdefault("properties", {})["label"] = {"type": "string", "description": "the case's name"}
    return out


def _sweeps_section(schema: dict) -> dict:
    """A section's schema that also admits an array of tables (one case each)."""
    return {"anyOf": [schema, {"type": "array", "items": _labelled(schema), "minItems": 1}]}


def _component_schema(group, flat=False, listed=False) -> dict:
    """``anyOf`` one table per registered kind of ``group``, each with the parameters that kind declares."""
    from ..registry import available, resolve

    kinds = []
    for name in available(group):
        cls = resolve(group, name)
        props = {k: _sweepable(sch) for k, sch in _params_schema(cls, group).items()}
        if group == "plant":
            model = {"anyOf": [{"type": "string", "enum": list(cls.presets)},
                               {"type": "object", "additionalProperties": False,
                                "properties": {"preset": {"type": "string", "enum": list(cls.presets)}, **props}}]}
            entry = {"type": "object", "additionalProperties": False, "required": ["kind"],
                     "properties": {"kind": {"const": name}, "true": _sweepable(model),
                                    "nominal": _sweepable(model),
                                    "mismatch": _sweepable({"type": "number"})}}
        else:
            own = {"kind": {"const": name}}
            if listed:
                own["label"] = {"type": "string", "minLength": 1}
            if group == "disturbance":
                own["during"] = {"enum": ["all", "evaluation"], "default": "all"}
                own["role"] = {"enum": ["change", "fault"], "default": "change"}
            if flat:
                own.update(props)
            else:
                own["params"] = {"type": "object", "additionalProperties": False, "properties": props}
            entry = {"type": "object", "additionalProperties": False, "required": ["kind"], "properties": own,
                     "description": (cls.__doc__ or name).strip().splitlines()[0]}
        kinds.append(entry)
    # a class imported from a module (``module:Class``, with --allow-imports): its parameters are its own
    kinds.append({"type": "object", "required": ["kind"], "description": "a component imported from a module",
                  "properties": {"kind": {"type": "string", "pattern": "^[A-Za-z_][\\w.]*:[A-Za-z_]\\w*$"}}})
    return {"anyOf": kinds}


def _json_type_fix(node):
    """pydantic's schema of ``int | float`` and of a constrained union made plain JSON Schema."""
    if isinstance(node, dict):
        node = {k: _json_type_fix(v) for k, v in node.items()}
        if node.get("anyOf") == [{"type": "integer"}, {"type": "number"}]:
            node.pop("anyOf")
            node["type"] = "number"
        for ours, theirs in (("gt", "exclusiveMinimum"), ("ge", "minimum"), ("lt", "exclusiveMaximum"),
                             ("le", "maximum")):
            if ours in node and not isinstance(node[ours], dict):
                node[theirs] = node.pop(ours)
        node.pop("title", None)
        node.pop("sweep", None)  # the package's own sweep marker (spec.schema.sweep_rule), not JSON Schema
        return node
    if isinstance(node, list):
        return [_json_type_fix(v) for v in node]
    return node


def _section_schema(section, model: type[Section]) -> dict:
    props = {}
    for name in model.model_fields:
        sch = _json_type_fix(model.model_json_schema()["properties"][name])
        path = f"{section}.{name}"
        if path not in FIXED_LISTS:
            sch = _sweepable(sch)
        props[name] = sch
    table = {"type": "object", "additionalProperties": False, "properties": props,
             "description": (model.__doc__ or "").strip()}
    return _sweeps_section(table) if section != "sweep" else table


def json_schema() -> dict:
    """The JSON Schema (draft 2020-12) of a study spec file, for editors (``rzda schema``).

    Returns
    -------
    dict
        Framework sections from their models, component sections from the kinds registered in this
        environment and the parameters they declare; a list is admitted wherever a list sweeps a field.
    """
    header = _json_type_fix(Header.model_json_schema())["properties"]
    props = {**header}
    props.update({s: _section_schema(s, m) for s, m in SECTIONS.items()})
    comps = {"plant": _component_schema("plant"), "controller": _component_schema("controller", flat=True),
             "attack": _component_schema("attack", flat=True), "detector": _component_schema("detector")}
    for key in ("plant", "controller", "attack"):
        comps[key] = _sweeps_section(comps[key])
    comps["detectors"] = {"type": "array", "items": _component_schema("detector", listed=True)}
    comps["mitigators"] = {"type": "array", "items": _component_schema("mitigator", listed=True)}
    comps["disturbances"] = {"type": "array", "items": _component_schema("disturbance", listed=True)}
    comps["components"] = {"type": "array", "items": _component_schema("component", listed=True)}
    comps["metrics"] = {"type": "array", "items": _component_schema("metric", listed=True)}
    props.update(comps)
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", "title": "rzda-compare study spec",
            "type": "object", "additionalProperties": False, "required": ["name", "plant", "attack"],
            "properties": props}

