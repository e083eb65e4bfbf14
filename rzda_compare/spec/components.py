"""The component sections of a spec (plant, controller, attack, detectors, mitigators, disturbances),
validated from the parameters each class declares, the plant's study defaults, and building them."""

from __future__ import annotations

import copy
import math

from ..registry import RegistryError, resolve
from .schema import (
    _NUM,
    SpecError,
    unknown_keys,
)

PLANT_SCALED = ("sim.horizon", "alarm.window", "alarm.floor", "evaluation.commissioning", "evaluation.early",
                "requirements.deadline")


def _plant_class(data):
    table = data.get("plant", {})
    if not isinstance(table, dict):
        raise SpecError("plant", f"must be a table (got {table!r})")
    try:
        return resolve("plant", _kind_of(table, "plant", None), spec=True)
    except RegistryError as exc:
        raise SpecError("plant.kind", str(exc)) from None


def _with_plant_defaults(data):
    """``data`` with the fields it leaves out taken from the plant's ``study_defaults`` (a copy; ``data`` is kept).

    ``section.key`` fills a framework field (``reference.level`` only for a constant reference), ``attack.<p>``
    a parameter the attack declares, ``mitigators.<p>`` every mitigator entry whose class declares ``p``.
    """
    defaults = _plant_class(data).study_defaults
    if not defaults:
        return data
    data = copy.deepcopy(data)
    for path, value in defaults.items():
        section, _, key = path.partition(".")
        if section == "mitigators":
            for entry in data.get("mitigators", []) if isinstance(data.get("mitigators"), list) else []:
                if not isinstance(entry, dict) or not isinstance(entry.get("params", {}), dict):
                    continue
                try:
                    declared = resolve("mitigator", entry.get("kind"), spec=True).declared_parameters()
                except RegistryError:
                    continue  # reported with its field path by the validation
                if key in declared and key not in entry.get("params", {}):
                    entry.setdefault("params", {})[key] = copy.deepcopy(value)
            continue
        table = data.setdefault(section, {})
        if not isinstance(table, dict) or key in table:
            continue
        if section == "attack":
            try:
                declared = resolve("attack", table.get("kind"), spec=True).declared_parameters()
            except (RegistryError, TypeError, ValueError):
                continue
            if key not in declared:
                continue
        if section == "reference" and (key != "level" or table.get("kind", "constant") != "constant"):
            continue
        table[key] = copy.deepcopy(value)
    return data


def _kind_of(table, path, default_kind):
    kind = table.get("kind", default_kind)
    if kind is None:
        raise SpecError(f"{path}.kind", "is required (a registry name, see `rzda list`, or 'module:Class')")
    if not isinstance(kind, str) or not kind:
        raise SpecError(f"{path}.kind", f"must be a registry name or 'module:Class' (got {kind!r})")
    return kind


def _validate_component(group, table, path, *, flat=False, default_kind=None, label=False):
    """``{kind, params}`` (or, ``flat``, ``{kind, **params}``) of one component, its class resolved first."""
    if not isinstance(table, dict):
        raise SpecError(path, f"must be a table (got {type(table).__name__} {table!r})")
    kind = _kind_of(table, path, default_kind)
    try:
        cls = resolve(group, kind, spec=True)
    except RegistryError as exc:
        raise SpecError(f"{path}.kind", str(exc)) from None
    if not hasattr(cls, "validate_params"):  # a loop component or metric of one's own declares its parameters too
        raise SpecError(f"{path}.kind", f"{kind} must also derive from rzda_compare.base.Hyperparameters (its "
                        "declared parameters), as the examples of the docs do")
    if flat:
        params = {k: v for k, v in table.items() if k not in ("kind", "label")}
        prefix = path
    else:
        known = {"kind", "params"} | ({"label"} if label else set()) | (
            {"during", "role"} if group == "disturbance" else set())
        bad = sorted(set(table) - known)
        if bad:
            raise unknown_keys(f"{path}.", bad, known)
        params = table.get("params", {})
        prefix = f"{path}.params"
    if group == "controller":  # gains not given come from the true plant's preset (see _check_physics)
        return {"kind": kind, "params": cls.validate_params(params, prefix, defaults=False)}
    values = cls.validate_params(params, prefix)
    return {"kind": kind, **values} if flat else {"kind": kind, "params": values}


#: Which runs a disturbance is present in (``"all"``: calibration and evaluation runs alike).
DISTURBANCE_DURING = ("all", "evaluation")

#: What a disturbance is to the defender: a legitimate ``"change"`` of the plant's conditions (an alarm under it is
#: a false alarm) or a ``"fault"`` (an alarm under it detects the fault; never in the calibration runs).
DISTURBANCE_ROLES = ("change", "fault")


def _validate_list(group, entries, path):
    """An array of ``{kind, label, params}``; labels default to kinds and must be unique."""
    if not isinstance(entries, list):
        raise SpecError(path, f"must be an array of tables (got {entries!r})")
    out = []
    for i, d in enumerate(entries):
        p = f"{path}[{i}]"
        if not isinstance(d, dict):
            raise SpecError(p, f"must be a table with a kind (got {d!r})")
        if "kind" not in d:
            raise SpecError(f"{p}.kind", "is required (a registry name or 'module:Class')")
        entry = _validate_component(group, d, p, label=True)
        lab = d.get("label", d["kind"])
        if not isinstance(lab, str) or not lab:
            raise SpecError(f"{p}.label", f"must be a non-empty string (got {lab!r})")
        if not lab.isprintable():
            raise SpecError(f"{p}.label", f"must not hold control characters (got {lab!r})")
        if group == "mitigator" and (any(ch in lab for ch in '/\\') or lab.startswith(".")):
            raise SpecError(f"{p}.label", f"must not contain '/' or '\\' or start with '.' (it names the run kind "
                            f"recovery_<label> and its trace file; got {lab!r})")
        item = {"kind": entry["kind"], "label": lab, "params": entry["params"]}
        if group == "disturbance":
            during = d.get("during", "all")
            if during not in DISTURBANCE_DURING:
                raise SpecError(f"{p}.during", f"must be one of {list(DISTURBANCE_DURING)} (got {during!r}): all "
                                "runs, or the evaluation runs only (not the calibration runs)")
            role = d.get("role", "change")
            if role not in DISTURBANCE_ROLES:
                raise SpecError(f"{p}.role", f"must be one of {list(DISTURBANCE_ROLES)} (got {role!r}): a "
                                "legitimate change (an alarm under it is a false alarm) or a fault (an alarm "
                                "under it detects the fault)")
            if role == "fault":
                if d.get("during", "evaluation") != "evaluation":
                    raise SpecError(f"{p}.during", "must be \"evaluation\" for a fault (or left out): a detector "
                                    "is calibrated on the healthy plant, so a fault is never in the calibration runs")
                during = "evaluation"
            item["during"] = during
            if role != "change":
                item["role"] = role
        out.append(item)
    labels = [d["label"] for d in out]
    for i, lab in enumerate(labels):
        if lab in labels[:i]:
            raise SpecError(f"{path}[{i}].label", f"duplicate label {lab!r}; give each entry its own label")
    return out


def _plant_model(cls, value, path):
    """``{"preset", "params"}`` from a preset name or a table ``{preset = ..., <field> = ...}``."""
    if isinstance(value, str):
        value = {"preset": value}
    if not isinstance(value, dict):
        raise SpecError(path, f"must be a preset name or a table of parameters (got {value!r})")
    preset = value.get("preset")
    if preset is not None and preset not in cls.presets:
        raise SpecError(f"{path}.preset" if "preset" in value and len(value) > 1 else path,
                        f"unknown preset {preset!r} of {cls.__name__} (presets: {', '.join(cls.presets) or 'none'})")
    table = cls.parameter_table()
    params = {}
    for k, v in value.items():
        if k == "preset":
            continue
        if k not in table:
            raise SpecError(f"{path}.{k}", f"unknown parameter of {cls.__name__} (known: preset, "
                            f"{', '.join(table)})")
        params[k] = table[k].check(v, f"{path}.{k}")
    try:
        cls.from_spec(preset, **params)
    except (ValueError, TypeError) as exc:
        raise SpecError(path, str(exc)) from None
    return {"preset": preset, "params": params}


def _validate_plant(table):
    if not isinstance(table, dict):
        raise SpecError("plant", f"must be a table (got {table!r})")
    known = {"kind", "true", "nominal", "mismatch"}
    bad = sorted(set(table) - known)
    if bad:
        raise unknown_keys("plant.", bad, known)
    kind = _kind_of(table, "plant", None)
    try:
        cls = resolve("plant", kind, spec=True)
    except RegistryError as exc:
        raise SpecError("plant.kind", str(exc)) from None
    first = next(iter(cls.presets), None)
    none = {"preset": None, "params": {}}
    for which in ("true", "nominal"):
        if which in table and cls.Params is None:
            raise SpecError(f"plant.{which}", f"{cls.__name__} declares no parameters (no Params), so there is no "
                            f"{which} model to choose; leave plant.{which} out")
    true = _plant_model(cls, table.get("true", first), "plant.true") if "true" in table or cls.presets else none
    mismatch = table.get("mismatch")
    if mismatch is not None:
        if isinstance(mismatch, bool) or not isinstance(mismatch, _NUM) or not math.isfinite(mismatch):
            raise SpecError("plant.mismatch", f"must be a finite number (got {mismatch!r})")
        if cls.Params is None:
            raise SpecError("plant.mismatch", f"{cls.__name__} declares no parameters (no Params), so its models "
                            "cannot be interpolated; leave plant.mismatch out")
    default_nominal = cls.nominal_of.get(true["preset"] or first, true["preset"])
    if "nominal" in table:
        nominal = _plant_model(cls, table["nominal"], "plant.nominal")
    else:
        nominal = _plant_model(cls, default_nominal, "plant.nominal") if cls.presets else true
    return {"kind": kind, "true": true, "nominal": nominal, "mismatch": mismatch}


def build_plants(spec):
    """``(true, nominal)`` plants of a validated :class:`~rzda_compare.spec.Spec` (``plant.mismatch`` applied)."""
    return plant_models(spec.plant)


def plant_models(plant):
    """``(true, nominal)`` plants of a validated ``[plant]`` section (:class:`~rzda_compare.spec.PlantSpec`).

    Parameters
    ----------
    plant : PlantSpec
        The section: kind, true and nominal models, mismatch.

    Returns
    -------
    tuple
        The true plant and the nominal model, with ``mismatch`` applied to the latter.
    """
    cls = resolve("plant", plant.kind)
    true = cls.from_spec(plant.true.preset, **plant.true.params)
    nominal = cls.from_spec(plant.nominal.preset, **plant.nominal.params)
    if plant.mismatch is not None:
        nominal = true.interpolate(nominal, float(plant.mismatch))
    return true, nominal


def build_controller(spec, model):
    """The loop's controller of a validated spec, with its feedforward from ``model``."""
    c = spec.controller
    cls = resolve("controller", c.kind)
    return cls(**c.params, model=model)


def build(group, entry):
    """A component of ``group`` from a validated entry of a :class:`~rzda_compare.spec.Spec` (``kind``, ``params``)."""
    return resolve(group, entry.kind)(**entry.params)


def fault_start(spec):
    """When the first fault of a validated spec's evaluation runs begins [s] (``role = "fault"`` of
    ``[[disturbances]]``, :meth:`~rzda_compare.disturbances.Disturbance.begins`), or ``None`` without one: the
    false-alarm window of its runs ends there."""
    starts = [build("disturbance", d).begins() for d in spec.disturbances if d.role == "fault"]
    starts = [s for s in starts if s is not None]
    return min(starts) if starts else None


def reference_table(spec):
    """The reference parameters of a validated spec (``None`` entries dropped)."""
    return {k: v for k, v in spec.reference.model_dump().items() if v is not None}
