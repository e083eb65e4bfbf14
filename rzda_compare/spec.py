"""Study specifications: TOML files validated into plain, typed dictionaries.

Every error names the field path and what is wrong, e.g.
``attack.onset: must be < attack.end (got 1000 >= 700)``.  Validation runs
before anything is simulated or written.
"""

from __future__ import annotations

import copy
import json
import math
import tomllib
from pathlib import Path

from .base import ParamError
from .registry import RegistryError, resolve

__all__ = ["SpecError", "load_spec", "validate_spec", "SCHEMA", "expand_spec", "load_study", "read_spec_file",
           "spec_hash", "build_plants", "build_controller", "build", "reference_table"]


class SpecError(ValueError):
    """An invalid study specification; ``str(err)`` is ``"<field.path>: <reason>"``.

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


_NUM = (int, float)
#: How thresholds are set: on attack-free runs of each case, or once at the design conditions.
CALIBRATION_POLICIES = ("per_case", "commissioned")

# field -> (types, default, check) ; check(value) returns an error string or None
def _pos(v):
    return None if (math.isfinite(v) and v > 0) else f"must be > 0 (got {v!r})"


def _nonneg(v):
    return None if (math.isfinite(v) and v >= 0) else f"must be >= 0 (got {v!r})"


def _int_pos(v):
    return None if v >= 1 else f"must be an integer >= 1 (got {v!r})"


#: Framework sections: field -> (types, default, check).  The component sections (``plant``,
#: ``controller``, ``attack``, ``detector``, ``detectors``, ``mitigators``) are validated from the
#: parameters each component class declares (:mod:`rzda_compare.base`).
SCHEMA = {
    "name": (str, None, None),
    "description": (str, "", None),
    "reference": {
        "kind": (str, "constant", lambda v: None if v in ("constant", "steps", "sine", "ramp")
                 else f"must be one of ['constant', 'ramp', 'sine', 'steps'] (got {v!r})"),
        "level": ((_NUM, list), None, None),
        "levels": (list, None, None),
        "times": (list, None, None),
        "offset": (_NUM, None, None),
        "amplitude": (_NUM, None, None),
        "omega": (_NUM, None, None),
        "start": (_NUM, None, None),
        "stop": (_NUM, None, None),
        "t0": (_NUM, None, None),
        "t1": (_NUM, None, None),
    },
    "noise": {
        "noise_std": (_NUM, None, _nonneg),
        "noise_power": (_NUM, None, _nonneg),
        "noise_ts": (_NUM, None, _pos),
    },
    "design": {
        "point": (list, None, None),
    },
    "evaluation": {
        "statistic": (str, "rms", lambda v: None if v in ("norm", "rms", "cusum")
                      else f"must be one of ['cusum', 'norm', 'rms'] (got {v!r})"),
        "window": (_NUM, 10.0, _pos),
        "drift": (_NUM, 1.0, _nonneg),
        "commissioning": (list, None, None),
        "early": (_NUM, 60.0, _pos),
    },
    "calibration": {
        "policy": (str, "per_case", lambda v: None if v in CALIBRATION_POLICIES
                   else f"must be one of {list(CALIBRATION_POLICIES)} (got {v!r})"),
        "baseline_runs": (int, 20, _int_pos),
        "n_runs": (int, 200, _int_pos),
        "target_far": (_NUM, 0.01, lambda v: None if 0 < v < 1 else f"must lie in (0, 1) (got {v!r})"),
    },
    "requirements": {
        "far_budget": (_NUM, None, lambda v: None if 0 < v < 1 else f"must lie in (0, 1) (got {v!r})"),
        "far_per_hour": (_NUM, None, _pos),
        "deadline": (_NUM, 60.0, _pos),
        "failure_margin": (_NUM, 0.0, _nonneg),
        "miss_budget": (_NUM, 0.05, lambda v: None if 0 < v < 1 else f"must lie in (0, 1) (got {v!r})"),
    },
    "alarm": {
        "window": (list, None, None),
        "n_sigma": ((_NUM, str), "budget", lambda v: (None if v == "budget" else f"must be a number > 0 or "
                                                      f"\"budget\" (got {v!r})") if isinstance(v, str) else _pos(v)),
        "floor": (_NUM, None, _nonneg),
    },
    "sim": {
        "Ts": (_NUM, 0.25, _pos),
        "n_sub": (int, 1, _int_pos),
        "horizon": (_NUM, None, _pos),
        "n_runs": (int, 1, _int_pos),
        "seed": (int, 0, lambda v: None if v >= 0 else f"must be an integer >= 0 (got {v!r})"),
        "block_runs": (int, 100, _int_pos),
        "save_traces": (bool, True, None),
        "backend": (str, "compiled", lambda v: None if v in ("compiled", "numpy")
                    else f"must be 'compiled' or 'numpy' (got {v!r})"),
    },
    "sweep": {
        "zip": (list, [], None),
    },
    "claims": (dict, {}, lambda v: next((f"{k}: must be a finite number (got {x!r})" for k, x in v.items()
                                         if isinstance(x, bool) or not isinstance(x, _NUM)
                                         or not math.isfinite(x)), None)),
}
#: Component sections: their defaults.
COMPONENT_DEFAULTS = {
    "plant": {"kind": "four_tank"},
    "controller": {"kind": "pi"},
    "attack": {"kind": "robust_zda"},
    "detector": {"kind": "nominal_residual"},
    "detectors": [],
    "mitigators": [],
    "disturbances": [],
}
_TOP_KEYS = set(SCHEMA) | set(COMPONENT_DEFAULTS)


def _typename(types):
    types = types if isinstance(types, tuple) else (types,)
    flat = []
    for t in types:
        flat.extend(t if isinstance(t, tuple) else (t,))
    names = {int: "integer", float: "number", str: "string", list: "array", dict: "table", bool: "boolean"}
    out = sorted({names.get(t, t.__name__) for t in flat})
    if "integer" in out and "number" in out:
        out.remove("integer")
    return " or ".join(out)


def _check_type(value, types):
    flat = []
    for t in (types if isinstance(types, tuple) else (types,)):
        flat.extend(t if isinstance(t, tuple) else (t,))
    if isinstance(value, bool):
        return bool in flat
    return isinstance(value, tuple(flat))


def _validate_table(data, schema, prefix):
    out = {}
    if not isinstance(data, dict):
        raise SpecError(prefix.rstrip("."), f"must be a table (got {type(data).__name__})")
    unknown = sorted(set(data) - set(schema))
    if unknown:
        raise SpecError(prefix + unknown[0], f"unknown key (known: {', '.join(sorted(schema))})")
    for key, rule in schema.items():
        path = prefix + key
        if isinstance(rule, dict):
            out[key] = _validate_table(data.get(key, {}), rule, path + ".")
            continue
        types, default, check = rule
        if key not in data:
            out[key] = copy.deepcopy(default)
            continue
        value = data[key]
        if not _check_type(value, types):
            tn = _typename(types)
            raise SpecError(path, f"must be {'an' if tn[0] in 'aeiou' else 'a'} {tn} (got {type(value).__name__} "
                            f"{value!r})")
        if check is not None:
            msg = check(value)
            if msg:
                raise SpecError(path, msg)
        out[key] = value
    return out


def _alarm_budget(spec):
    from .verdict import Requirements

    return Requirements.from_spec(spec).far_budget


def _numbers(path, value, n=None):
    if not isinstance(value, list) or not all(isinstance(v, _NUM) and not isinstance(v, bool) for v in value):
        raise SpecError(path, f"must be an array of numbers (got {value!r})")
    if n is not None and len(value) != n:
        raise SpecError(path, f"must have {n} entries (got {len(value)})")
    return [float(v) for v in value]


def validate_spec(data: dict) -> dict:
    """Validate a spec dictionary; returns it with defaults filled in (components resolved, nothing built).

    Parameters
    ----------
    data : dict
        One case's raw spec (no sweep left in it; see :func:`expand_spec`).

    Returns
    -------
    dict
        The spec with every default filled in: the framework's, then the plant's
        ``study_defaults``, then the components' declared parameters.

    Raises
    ------
    SpecError
        With the field path and the reason.
    """
    if not isinstance(data, dict):
        raise SpecError("spec", f"must be a table (got {type(data).__name__})")
    unknown = sorted(set(data) - _TOP_KEYS)
    if unknown:
        raise SpecError(unknown[0], f"unknown key (known: {', '.join(sorted(_TOP_KEYS))})")
    data = _with_plant_defaults(data)
    spec = _validate_table({k: v for k, v in data.items() if k in SCHEMA}, SCHEMA, "")
    for path in PLANT_SCALED:
        section, key = path.split(".")
        if spec[section][key] is None:
            raise SpecError(path, f"is required: {_plant_class(data).__name__} declares no default for it "
                            "(its study_defaults)")
    for i, group in enumerate(spec["sweep"]["zip"]):
        if group:
            raise SpecError(f"sweep.zip[{i}]", "names fields that are not swept in this case (a list sweeps a field)")
    if not spec["name"]:
        raise SpecError("name", "is required (a short study name)")
    try:
        spec["plant"] = _validate_plant(data.get("plant", {}))
        spec["controller"] = _validate_component("controller", data.get("controller", {}), "controller",
                                                 flat=True, default_kind="pi")
        spec["attack"] = _validate_component("attack", data.get("attack", {}), "attack", flat=True,
                                             default_kind="robust_zda")
        spec["detector"] = _validate_component("detector", data.get("detector", {}), "detector",
                                               default_kind="nominal_residual")
        spec["detectors"] = _validate_list("detector", data.get("detectors", []), "detectors")
        spec["mitigators"] = _validate_list("mitigator", data.get("mitigators", []), "mitigators")
        spec["disturbances"] = _validate_list("disturbance", data.get("disturbances", []), "disturbances")
    except (ParamError, RegistryError) as exc:
        raise SpecError(getattr(exc, "path", "spec"), getattr(exc, "reason", str(exc))) from None
    a = spec["attack"]
    s = spec["sim"]
    if s["Ts"] >= s["horizon"]:
        raise SpecError("sim.Ts", f"must be < sim.horizon (got {s['Ts']:g} >= {s['horizon']:g})")
    if a["end"] > s["horizon"]:
        raise SpecError("attack.end", f"must be <= sim.horizon (got {a['end']:g} > {s['horizon']:g})")
    al = spec["alarm"]
    w = _numbers("alarm.window", al["window"], 2)
    if not (0 <= w[0] < w[1]):
        raise SpecError("alarm.window", f"must satisfy 0 <= t0 < t1 (got {w})")
    if w[1] > a["onset"] + 1e-9:
        raise SpecError("alarm.window", f"must end by attack.onset (got {w[1]:g} > {a['onset']:g}): "
                        "the commissioning window has to be attack-free")
    if w[1] - w[0] < s["Ts"]:
        raise SpecError("alarm.window", f"must be at least one sample long (got {w[1] - w[0]:g} s < sim.Ts = "
                        f"{s['Ts']:g} s)")
    al["window"] = w
    ev = spec["evaluation"]
    w = _numbers("evaluation.commissioning", ev["commissioning"], 2)
    if not (0 <= w[0] < w[1]):
        raise SpecError("evaluation.commissioning", f"must satisfy 0 <= t0 < t1 (got {w})")
    if w[1] > a["onset"] + 1e-9:
        raise SpecError("evaluation.commissioning", f"must end by attack.onset (got {w[1]:g} > {a['onset']:g})")
    if w[1] - w[0] < s["Ts"]:
        raise SpecError("evaluation.commissioning", f"must be at least one sample long (got {w[1] - w[0]:g} s < "
                        f"sim.Ts = {s['Ts']:g} s)")
    ev["commissioning"] = w
    if ev["window"] > s["horizon"]:
        raise SpecError("evaluation.window", f"must be <= sim.horizon (got {ev['window']:g} > {s['horizon']:g} s)")
    if ev["early"] > a["end"] - a["onset"] + 1e-9:
        raise SpecError("evaluation.early", f"must be <= the attack's duration attack.end - attack.onset "
                        f"(got {ev['early']:g} > {a['end'] - a['onset']:g} s)")
    if spec["design"]["point"] is not None:
        spec["design"]["point"] = _numbers("design.point", spec["design"]["point"])
    rq = spec["requirements"]
    if rq["far_budget"] is not None and rq["far_per_hour"] is not None:
        raise SpecError("requirements", "give far_budget (per run) or far_per_hour, not both")
    try:
        _alarm_budget(spec)
    except ValueError as exc:
        raise SpecError("requirements.far_per_hour", f"gives no usable per-run budget ({exc})") from None
    if rq["deadline"] > a["end"] - a["onset"] + 1e-9:
        raise SpecError("requirements.deadline", f"must be <= the attack's duration attack.end - attack.onset "
                        f"(got {rq['deadline']:g} > {a['end'] - a['onset']:g} s)")
    if spec["mitigators"] and al["n_sigma"] == "budget":
        cal = spec["calibration"]
        budget = _alarm_budget(spec)
        if cal["n_runs"] * budget < 1 - 1e-12:
            raise SpecError("calibration.n_runs", f"{cal['n_runs']} attack-free runs cannot calibrate the in-loop "
                            f"alarm to a false-alarm budget of {budget:.3g} (alarm.n_sigma = \"budget\"); need at "
                            f"least {math.ceil(1 / budget)}, or give alarm.n_sigma a number")
    if spec["detectors"]:
        cal = spec["calibration"]
        if cal["n_runs"] * cal["target_far"] < 1 - 1e-12:
            need = 1 / cal["target_far"]
            raise SpecError("calibration.n_runs", f"{cal['n_runs']} attack-free runs cannot resolve "
                            f"target_far = {cal['target_far']:g}; need at least "
                            f"{math.ceil(need) if need < 1e9 else format(need, '.3g')}")
    n = spec["noise"]
    if n["noise_std"] is not None and n["noise_power"] is not None:
        raise SpecError("noise", "give noise_std or noise_power, not both")
    if n["noise_power"] is not None and n["noise_ts"] is None:
        raise SpecError("noise.noise_ts", "is required with noise_power (sigma = sqrt(power / ts))")
    from .references import reference_from_spec

    try:
        reference_from_spec(reference_table(spec))
    except ValueError as exc:
        msg = str(exc)
        head, sep, reason = msg.partition(": ")
        if sep and head.startswith("reference.") and " " not in head:
            raise SpecError(head, reason) from None
        raise SpecError("reference", msg.removeprefix("reference: ")) from None
    _check_physics(spec)
    if not spec["detectors"] and not spec["mitigators"]:
        raise SpecError("detectors", "the study measures nothing: give [[detectors]] to compare, or [[mitigators]] "
                        "to run the paper's scenario")
    return spec


#: Framework fields without a framework default: their scale is the plant's (its time constants, its
#: units), so the plant plugin declares them (:attr:`rzda_compare.plant.Plant.study_defaults`) or the spec
#: gives them.
PLANT_SCALED = ("sim.horizon", "alarm.window", "alarm.floor", "evaluation.commissioning")


def _plant_class(data):
    table = data.get("plant", {}) if isinstance(data.get("plant", {}), dict) else {}
    try:
        return resolve("plant", _kind_of(table, "plant", COMPONENT_DEFAULTS["plant"]["kind"]), spec=True)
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
                declared = resolve("attack", table.get("kind", COMPONENT_DEFAULTS["attack"]["kind"]),
                                   spec=True).declared_parameters()
            except RegistryError:
                continue
            if key not in declared:
                continue
        if section == "reference" and (key != "level" or table.get("kind", "constant") != "constant"):
            continue
        table[key] = copy.deepcopy(value)
    return data


def _kind_of(table, path, default_kind):
    kind = table.get("kind", default_kind)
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
    if flat:
        params = {k: v for k, v in table.items() if k not in ("kind", "label")}
        prefix = path
    else:
        known = {"kind", "params"} | ({"label"} if label else set()) | ({"during"} if group == "disturbance" else set())
        bad = sorted(set(table) - known)
        if bad:
            raise SpecError(f"{path}.{bad[0]}", f"unknown key (known: {', '.join(sorted(known))})")
        params = table.get("params", {})
        prefix = f"{path}.params"
    if group == "controller":  # gains not given come from the true plant's preset (see _check_physics)
        return {"kind": kind, "params": cls.validate_params(params, prefix, defaults=False)}
    values = cls.validate_params(params, prefix)
    return {"kind": kind, **values} if flat else {"kind": kind, "params": values}


#: Which runs a disturbance is present in (``"all"``: calibration and evaluation runs alike).
DISTURBANCE_DURING = ("all", "evaluation")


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
            item["during"] = during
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
        raise SpecError(f"plant.{bad[0]}", f"unknown key (known: {', '.join(sorted(known))})")
    kind = _kind_of(table, "plant", "four_tank")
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


def _check_physics(spec):
    """Set-points inside the plants' ranges with steady states; a controller that stabilises the loop."""
    import numpy as np

    from .plant import PlantError

    try:
        true, nominal = build_plants(spec)
    except (ValueError, TypeError) as exc:
        raise SpecError("plant.mismatch" if spec["plant"]["mismatch"] is not None else "plant", str(exc)) from None
    ctrl = spec["controller"]
    preset = spec["plant"]["true"]["preset"]
    base = dict(type(true).controller_of.get(preset, {}))
    if ctrl["kind"] != base.get("kind", ctrl["kind"]):
        base = {}
    missing = [k for k in ("kp", "ki") if k not in ctrl["params"] and k not in base]
    if ctrl["kind"] == "pi" and missing:
        raise SpecError(f"controller.{missing[0]}", f"is required: {type(true).__name__} preset {preset!r} "
                        "declares no PI gains")
    ctrl["params"] = {**{k: v for k, v in base.items() if k != "kind"}, **ctrl["params"]}
    from .references import reference_for, reference_from_spec

    ref = reference_for(reference_from_spec(reference_table(spec)), true.n_outputs)
    horizon = float(spec["sim"]["horizon"])
    t = np.linspace(0.0, horizon, 2001)
    r = np.asarray(ref(t), float)
    for model, which in ((true, "plant.true"), (nominal, "plant.nominal")):
        if r.shape[1:] != (model.n_outputs,):
            raise SpecError("reference", f"gives {r.shape[1]} level(s) but {model.name} has {model.n_outputs} "
                            f"output(s) ({', '.join(o.name for o in model.outputs)})")
        lo, hi = model.y_min, model.y_max
        bad = ~((r > lo) & (r <= hi))
        if bad.any():
            k, j = np.argwhere(bad)[0]
            o = model.outputs[j]
            raise SpecError("reference", f"{o.name} = {r[k, j]:g} {o.unit} at t = {t[k]:g} s is outside the "
                            f"physical range ({lo[j]:g}, {hi[j]:g}] {o.unit} of {model.name} ({which})")
    points = [("reference", r[0])]
    if spec["design"]["point"] is not None:
        points.append(("design.point", np.asarray(spec["design"]["point"], float)))
    onset = float(spec["attack"]["onset"])
    xs = spec["attack"].get("x_star")
    points.append(("attack.x_star" if xs is not None else "reference",
                   np.asarray(xs if xs is not None else ref(np.array([onset]))[0], float)))
    for path, y in points:
        for model, which in ((true, "plant.true"), (nominal, "plant.nominal")):
            try:
                model.check_setpoint(y, field=path)
            except PlantError as exc:
                raise SpecError(path, f"{str(exc).removeprefix(path + ': ')} ({which})") from None
    try:
        controller = build_controller(spec, nominal)
    except (ValueError, TypeError) as exc:
        raise SpecError("controller", str(exc)) from None
    _check_stability(true, controller, r[0])
    try:
        resolve("attack", spec["attack"]["kind"]).check_model(nominal)
    except ValueError as exc:
        raise SpecError("attack.kind", str(exc)) from None
    delta0 = spec["attack"].get("delta0")
    y_attack = points[-1][1]
    if delta0 is not None and np.ndim(delta0) == 1:
        n_z = int(np.shape(nominal.zero_coordinates(nominal.rest_state(y_attack)))[-1])
        if len(delta0) != n_z:
            raise SpecError("attack.delta0", f"must be a number or {n_z} numbers, one per zero coordinate of "
                            f"{nominal.name} (got {len(delta0)}: {list(delta0)!r})")
    if np.ndim(delta0) == 0 and delta0 is not None:
        try:
            nominal.normal_form().unstable_direction(points[-1][1])
        except PlantError as exc:
            raise SpecError("attack.delta0", f"{exc}; give delta0 as one offset per zero coordinate to run the "
                            "attack anyway (it decays)") from None
    _check_disturbances(spec, true)
    _probe_detectors(spec, true, nominal, controller, ref)


def _check_disturbances(spec, true):
    """Every disturbance can act on the true plant (a channel it has, parameters it knows)."""
    for i, entry in enumerate(spec["disturbances"]):
        path = f"disturbances[{i}].params"
        try:
            build("disturbance", entry).check_plant(true)
        except ParamError as exc:
            raise SpecError(f"{path}.{exc.path}", exc.reason) from None
        except (ValueError, TypeError) as exc:
            raise SpecError(path, str(exc)) from None


#: Probe inputs: samples and runs of the short attack-free record every detector is tried on.
_PROBE_SAMPLES, _PROBE_RUNS = 4, 2
#: Samples of the commissioning record a probed detector that learns from data gets.
_PROBE_RECORD = 400
_PROBED: dict = {}


def _probe_detectors(spec, true, nominal, controller, ref):
    """Build, reset and run every detector on a few attack-free samples at rest, before the study runs.

    Parameter values a detector checks only in ``reset`` (e.g. pole counts)
    and a residual of the wrong shape are refused here, naming the entry,
    instead of failing after everything is simulated.  One RK4 sub-step per
    sample (the probe checks the contract, not accuracy); cached per
    detector and loop, so a sweep over noise or seeds probes once.  A
    detector that learns from commissioning data (``needs_commissioning``)
    gets a short record at rest with a little seeded noise.  The probe runs on
    the numpy back end: it checks parameters and shapes, which do not depend
    on the back end, without compiling anything in this process.
    """
    import numpy as np

    from .detector import DetectorSetup

    design = spec["design"]["point"] or [float(v) for v in ref(np.array([0.0]))[0]]
    entries = [("detector", spec["detector"])] + [(f"detectors[{i}]", d) for i, d in enumerate(spec["detectors"])]
    loop_key = json.dumps([spec["plant"], spec["controller"], design, spec["sim"]["Ts"], reference_table(spec)],
                          sort_keys=True, default=str)
    for path, entry in entries:
        cls = resolve("detector", entry["kind"])
        key = (loop_key, json.dumps(entry, sort_keys=True, default=str))
        if key in _PROBED:
            msg = _PROBED[key]
        else:
            msg = None
            try:
                det = build("detector", entry)
                extra = det.extra_measurements()
                y0 = np.asarray(design, float)
                x0, u0 = true.steady_state(y0)
                record = None
                if getattr(det, "needs_commissioning", False):
                    rng = np.random.default_rng(0)
                    n = _PROBE_RECORD
                    record = {"t": np.arange(n) * float(spec["sim"]["Ts"]),
                              "u_p": u0 + 1e-3 * (1 + np.abs(u0)) * rng.standard_normal((n, u0.size)),
                              "y": y0 + 1e-3 * (1 + np.abs(y0)) * rng.standard_normal((n, y0.size))}
                setup = DetectorSetup(model=nominal, controller=controller, x_design=tuple(design),
                                      Ts=float(spec["sim"]["Ts"]), n_sub=1, n_runs=_PROBE_RUNS, reference=ref,
                                      measured=tuple(n for n, _ in extra), commissioning=record, backend="numpy")
                det.reset(setup, seed=0)
                if extra:
                    sig = true.signals(x0)
                    y0 = np.concatenate([y0, [float(sig[n]) for n, _ in extra]])
                shape = (_PROBE_RUNS, _PROBE_SAMPLES)
                det.run(np.broadcast_to(u0, shape + u0.shape), np.broadcast_to(y0, shape + y0.shape))
                det.get_params()  # every __init__ argument stored under its own name (clone, workers)
            except Exception as exc:  # noqa: BLE001 - whatever a user's detector raises is the message
                msg = f"{type(exc).__name__}: {exc}"
            _PROBED[key] = msg
        if msg:
            import re

            m = re.match(rf"\w+: {cls.__name__}\.(\w+)", msg)
            if m and m.group(1) in cls.declared_parameters():
                path = f"{path}.params.{m.group(1)}"
            raise SpecError(path, f"{entry['kind']} fails on a short attack-free record before the study runs "
                            f"({msg})")


def _check_stability(plant, controller, y):
    import numpy as np

    from .control import PIController, closed_loop_poles

    if not isinstance(controller, PIController):
        return
    key = (repr(plant.params) if hasattr(plant, "params") else repr(plant), repr(controller), tuple(np.ravel(y)))
    worst = _STABILITY.get(key)
    if worst is None:
        worst = float(closed_loop_poles(plant, controller, y).real.max())
        _STABILITY[key] = worst
    if worst >= 0:
        raise SpecError("controller", f"does not stabilise the linearised loop of {plant.name} at y* = "
                        f"{np.ravel(y).tolist()}: closed-loop pole at {worst:+.4g} 1/s (gains kp = "
                        f"{list(controller.kp)}, ki = {list(controller.ki)}); give controller.kp and "
                        "controller.ki for this plant")


_STABILITY: dict = {}


def build_plants(spec):
    """``(true, nominal)`` plants of a validated spec (the nominal one with ``plant.mismatch`` applied)."""
    pl = spec["plant"]
    cls = resolve("plant", pl["kind"])
    true = cls.from_spec(pl["true"]["preset"], **pl["true"]["params"])
    nominal = cls.from_spec(pl["nominal"]["preset"], **pl["nominal"]["params"])
    if pl["mismatch"] is not None:
        nominal = true.interpolate(nominal, float(pl["mismatch"]))
    return true, nominal


def build_controller(spec, model):
    """The loop's controller of a validated spec, with its feedforward from ``model``."""
    c = spec["controller"]
    cls = resolve("controller", c["kind"])
    return cls(**c["params"], model=model)


def build(group, entry):
    """A component of ``group`` from a validated ``{kind, params}`` (or flat) entry."""
    cls = resolve(group, entry["kind"])
    params = entry["params"] if "params" in entry else {k: v for k, v in entry.items() if k != "kind"}
    return cls(**params)


def reference_table(spec):
    """The reference parameters of a validated spec (``None`` entries dropped)."""
    return {k: v for k, v in spec["reference"].items() if v is not None}


# --- sweeps ---------------------------------------------------------------------------------------------

#: Fields whose value is a list of numbers: a list of such lists sweeps them.
VECTOR_FIELDS = ("design.point", "alarm.window", "evaluation.commissioning")
#: Fields that take a number or a vector and are marked *swept by a list*: a list of numbers sweeps numbers,
#: a list of lists sweeps vectors.  ``reference.level`` is the one such field: the operating point is the
#: axis studies sweep most, and a constant reference of several outputs is a list of lists ``[[10, 12]]``.
#: Every other field that may hold a vector reads a flat list as that vector.
SCALAR_OR_PAIR = ("reference.level",)
#: List-valued fields that are never swept (sweep the whole table instead).
FIXED_LISTS = ("reference.levels", "reference.times", "sweep.zip")
#: Sections that an array of tables sweeps as a whole.
SWEEPABLE_SECTIONS = tuple(k for k, v in SCHEMA.items() if isinstance(v, dict)) + ("plant", "controller", "attack")


def swept_columns(table) -> list:
    """The columns of a study table that hold swept fields (``noise.noise_std``, or a whole section such as
    ``reference`` when an array of tables sweeps it), in table order."""
    return [c for c in table.columns if "." in c or c in SWEEPABLE_SECTIONS]


def _label(v):
    if isinstance(v, (dict, list)):
        return json.dumps(v, sort_keys=True, separators=(",", ":"))
    return v


def _param_sweep(param, val):
    """True when ``val`` given for a declared ``param`` is a sweep of its values.

    A parameter whose value may be a list (``numbers``, ``strings``, ``number or numbers``) reads a flat
    list as its value, as numpy and python-control read a vector; a list of lists sweeps it.  Only a
    parameter of one number (or string, boolean) reads a list as a sweep.
    """
    if not isinstance(val, list):
        return False
    if param.type in ("numbers", "strings", "number or numbers"):
        return bool(val) and all(isinstance(x, list) for x in val)
    if param.type == "table":
        return False
    return True


def _component_sweeps(group, table, path, flat, default_kind):
    """Swept parameters of one component table (by the class's declared types)."""
    if not isinstance(table, dict):
        return []
    kind = table.get("kind", default_kind)
    try:
        cls = resolve(group, kind, spec=True)
    except RegistryError as exc:
        raise SpecError(f"{path}.kind", str(exc)) from None
    declared = cls.declared_parameters()
    params = {k: v for k, v in table.items() if k not in ("kind", "label")} if flat else table.get("params", {})
    prefix = path if flat else f"{path}.params"
    found = []
    if not isinstance(params, dict):
        return found
    for name, val in params.items():
        p = declared.get(name)
        if p is not None and _param_sweep(p, val):
            if not val:
                raise SpecError(f"{prefix}.{name}", "an empty list sweeps nothing")
            found.append((f"{prefix}.{name}", val, [_label(x) for x in val]))
    return found


def _find_sweeps(data):
    """``[(path, values, labels)]`` for every swept field of a raw spec."""
    found = []
    for key in SWEEPABLE_SECTIONS:
        if key not in data:
            continue
        v = data[key]
        if isinstance(v, list):  # an array of tables sweeps the whole section
            if not v or not all(isinstance(t, dict) for t in v):
                raise SpecError(key, "must be a table, or a non-empty array of tables to sweep it")
            labels = [t.get("label", _label({k: x for k, x in t.items() if k != "label"})) for t in v]
            found.append((key, [{k: x for k, x in t.items() if k != "label"} for t in v], labels))
            continue
        if not isinstance(v, dict):
            continue
        if key == "plant":
            for sub in ("true", "nominal", "mismatch"):
                val = v.get(sub)
                if isinstance(val, list):
                    if not val:
                        raise SpecError(f"plant.{sub}", "an empty list sweeps nothing")
                    found.append((f"plant.{sub}", val, [_label(x) for x in val]))
            continue
        if key in ("controller", "attack"):
            found.extend(_component_sweeps(key, v, key, True, COMPONENT_DEFAULTS[key]["kind"]))
            continue
        rule = SCHEMA[key]
        for sub, subrule in rule.items():
            path = f"{key}.{sub}"
            val = v.get(sub)
            if not isinstance(val, list) or path in FIXED_LISTS or isinstance(subrule, dict):
                continue
            if path in VECTOR_FIELDS:
                if not val or not all(isinstance(x, list) for x in val):
                    continue  # a plain vector, not a sweep
            elif path in SCALAR_OR_PAIR:
                if not val:
                    raise SpecError(path, "an empty list sweeps nothing")
            else:
                types = subrule[0] if isinstance(subrule[0], tuple) else (subrule[0],)
                if list in types:
                    continue
                if not val:
                    raise SpecError(path, "an empty list sweeps nothing")
            found.append((path, val, [_label(x) for x in val]))
    if isinstance(data.get("detector"), dict):
        found.extend(_component_sweeps("detector", data["detector"], "detector", False, "nominal_residual"))
    for group, key in (("detector", "detectors"), ("mitigator", "mitigators"), ("disturbance", "disturbances")):
        entries = data.get(key)
        if isinstance(entries, list):
            for i, d in enumerate(entries):
                if isinstance(d, dict) and "kind" in d:
                    found.extend(_component_sweeps(group, d, f"{key}[{i}]", False, None))
    return found


def _set(data, path, value):
    import re

    d = data
    parts = path.split(".")
    for p in parts[:-1]:
        m = re.fullmatch(r"(\w+)\[(\d+)\]", p)
        d = d[m.group(1)][int(m.group(2))] if m else d.setdefault(p, {})
    d[parts[-1]] = copy.deepcopy(value)


def expand_spec(data: dict) -> list[dict]:
    """Expand a raw spec's sweeps into cases: ``[{"index", "params", "data"}]``.

    A list given for a field sweeps it (see ``studies/README.md``); the
    cases are the cartesian product of the swept fields, except that the
    fields of each group in ``sweep.zip`` move together.  ``params`` maps
    each swept field path to its value's label; ``data`` is the case's
    spec with no sweep left in it (not yet validated).

    Raises
    ------
    SpecError
        For an empty sweep, an unknown or unswept field in ``sweep.zip``,
        or zipped fields of different lengths.
    """
    import itertools

    if not isinstance(data, dict):
        raise SpecError("spec", f"must be a table (got {type(data).__name__})")
    sw = data.get("sweep", {})
    if not isinstance(sw, dict):
        raise SpecError("sweep", f"must be a table (got {type(sw).__name__})")
    unknown = sorted(set(sw) - set(SCHEMA["sweep"]))
    if unknown:
        raise SpecError(f"sweep.{unknown[0]}", f"unknown key (known: {', '.join(sorted(SCHEMA['sweep']))}); a "
                        "field is swept by giving it a list where it is")
    sweeps = _find_sweeps(data)
    by_path = {p: (vals, labs) for p, vals, labs in sweeps}
    n_cases = math.prod(len(v) for _, v, _ in sweeps) if sweeps else 1
    if n_cases > MAX_CASES:
        raise SpecError("sweep", f"the swept fields give {n_cases:.3g} cases (before zipping), more than the "
                        f"limit of {MAX_CASES}; sweep fewer values or split the study")
    zips = sw.get("zip", [])
    if not isinstance(zips, list) or not all(isinstance(g, list) for g in zips):
        raise SpecError("sweep.zip", "must be an array of arrays of field paths, e.g. [[\"a.b\", \"c.d\"]]")
    grouped = set()
    groups = []
    for i, g in enumerate(zips):
        for path in g:
            if not isinstance(path, str) or path not in by_path:
                swept = ", ".join(by_path) or "none"
                raise SpecError(f"sweep.zip[{i}]", f"{path!r} is not a swept field (swept: {swept})")
            if path in grouped:
                raise SpecError(f"sweep.zip[{i}]", f"{path!r} is in more than one zip group")
            grouped.add(path)
        lens = {p: len(by_path[p][0]) for p in g}
        if len(set(lens.values())) > 1:
            detail = ", ".join(f"{p} has {n}" for p, n in lens.items())
            raise SpecError(f"sweep.zip[{i}]", f"zipped fields must have the same number of values ({detail})")
        if g:
            groups.append(list(g))
    axes = []
    for path, _, _ in sweeps:
        if path in grouped:
            g = next(g for g in groups if g[0] == path) if any(g[0] == path for g in groups) else None
            if g is not None:
                axes.append(g)
        else:
            axes.append([path])
    base = copy.deepcopy(data)
    base.pop("sweep", None)
    cases = []
    ranges = [range(len(by_path[a[0]][0])) for a in axes]
    for index, combo in enumerate(itertools.product(*ranges)):
        case = copy.deepcopy(base)
        params = {}
        for axis, j in zip(axes, combo, strict=True):
            for path in axis:
                vals, labs = by_path[path]
                _set(case, path, vals[j])
                params[path] = labs[j]
        cases.append({"index": index, "params": params, "data": case})
    return cases


#: The most cases a spec may sweep (each is validated before anything runs).
MAX_CASES = 100_000


def spec_hash(data: dict) -> str:
    """SHA-256 of a raw spec's canonical JSON (what identifies a study's results)."""
    import hashlib

    return hashlib.sha256(json.dumps(data, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def read_spec_file(path) -> dict:
    """Read a TOML spec file into a raw dictionary (not validated)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise SpecError(str(path), f"cannot read ({exc.strerror})") from None
    except UnicodeDecodeError as exc:
        raise SpecError(str(path), f"is not UTF-8 text (byte {exc.start}); TOML files are UTF-8") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SpecError(str(path), f"not valid TOML ({exc})") from None


def load_study(path_or_data):
    """A study: ``(raw spec, cases)`` with every case validated (nothing is simulated).

    ``path_or_data`` is a TOML file path or a raw dictionary.  Each case is
    ``{"index", "params", "spec"}`` with ``spec`` validated by
    :func:`validate_spec`.
    """
    data = path_or_data if isinstance(path_or_data, dict) else read_spec_file(path_or_data)
    cases = expand_spec(data)
    out = []
    for c in cases:
        out.append({"index": c["index"], "params": c["params"], "spec": validate_spec(c["data"])})
    return data, out


def load_spec(path) -> dict:
    """Read and validate a TOML spec file.

    Parameters
    ----------
    path : str or pathlib.Path
        A TOML spec that sweeps nothing.

    Returns
    -------
    dict
        The validated spec (:func:`validate_spec`).

    Raises
    ------
    SpecError
        For a file that cannot be read or parsed, or an invalid spec.
    """
    data = read_spec_file(path)
    cases = expand_spec(data)
    if len(cases) != 1:
        raise SpecError("spec", f"sweeps {len(cases)} cases; load it with load_study()")
    return validate_spec(cases[0]["data"])


# --- the component field tables, derived from the declarations --------------------------------------------

def _fmt_default(v):
    if v is None:
        return "unset"
    if isinstance(v, bool):
        return f"`{str(v).lower()}`"
    if isinstance(v, str):
        return f'`"{v}"`'
    return f"`{v}`"


def fields_markdown() -> str:
    """Markdown tables of every registered component's parameters (``rzda fields``; in ``studies/README.md``)."""
    from .registry import GROUPS, available

    where = {"plant": "`[plant]` `true` / `nominal` tables (beside `preset`)", "controller": "`[controller]`",
             "attack": "`[attack]`", "detector": "`params` of `[detector]` and `[[detectors]]`",
             "mitigator": "`params` of `[[mitigators]]`", "disturbance": "`params` of `[[disturbances]]`"}
    out = []
    for group in GROUPS:
        for name in available(group):
            cls = resolve(group, name)
            table = cls.parameter_table() if group == "plant" else cls.declared_parameters()
            head = f"**{group} `{name}`** ({cls.__module__}.{cls.__name__}), in {where[group]}"
            if group == "plant":
                head += "; presets: " + ", ".join(f'`"{p}"`' for p in cls.presets)
            out.append(head)
            out.append("")
            out.append("| parameter | unit | default | constraint | meaning |")
            out.append("|---|---|---|---|---|")
            for pname, p in table.items():
                out.append(f"| `{pname}` | {p.unit} | {_fmt_default(p.default)} | {p.constraint()} | {p.doc} |")
            out.append("")
    return "\n".join(out).rstrip() + "\n"
