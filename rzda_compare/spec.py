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

__all__ = ["SpecError", "load_spec", "validate_spec", "SCHEMA", "expand_spec", "load_study", "read_spec_file",
           "spec_hash"]


class SpecError(ValueError):
    """An invalid study specification; ``str(err)`` is ``"<field.path>: <reason>"``."""

    def __init__(self, path, reason):
        self.path = path
        self.reason = reason
        super().__init__(f"{path}: {reason}")


_NUM = (int, float)

# field -> (types, default, check) ; check(value) returns an error string or None
def _pos(v):
    return None if (math.isfinite(v) and v > 0) else f"must be > 0 (got {v!r})"


def _nonneg(v):
    return None if (math.isfinite(v) and v >= 0) else f"must be >= 0 (got {v!r})"


def _int_pos(v):
    return None if v >= 1 else f"must be an integer >= 1 (got {v!r})"


PLANT_PARAMS = ("A_L", "A_R", "a_L", "a_R", "k1", "k2", "sigma1", "sigma2", "g")

SCHEMA = {
    "name": (str, None, None),
    "description": (str, "", None),
    "plant": {
        "true": ((str, dict), "TRUE", None),
        "nominal": ((str, dict), "NOMINAL", None),
        "mismatch": (_NUM, None, lambda v: None if math.isfinite(v) else f"must be a finite number (got {v!r})"),
        "u_min": (_NUM, 0.0, None),
        "u_max": (_NUM, 10.0, None),
    },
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
    "attack": {
        "kind": (str, "robust_zda", lambda v: None if v in ("robust_zda", "disclosure_zda")
                 else f"must be 'robust_zda' or 'disclosure_zda' (got {v!r})"),
        "tau": (_NUM, 5.0, _pos),
        "drive": (str, "output", lambda v: None if v in ("output", "reference")
                  else f"must be 'output' or 'reference' (got {v!r})"),
        "onset": (_NUM, 700.0, _nonneg),
        "end": (_NUM, 1000.0, _pos),
        "delta0": ((_NUM, list), 0.05, None),
        "x_star": (list, None, None),
    },
    "detector": {
        "name": (str, "nominal_residual", None),
        "params": (dict, {}, None),
    },
    "detectors": (list, [], None),
    "design": {
        "point": (list, None, None),
    },
    "evaluation": {
        "statistic": (str, "rms", lambda v: None if v in ("norm", "rms", "cusum")
                      else f"must be one of ['cusum', 'norm', 'rms'] (got {v!r})"),
        "window": (_NUM, 10.0, _pos),
        "drift": (_NUM, 1.0, _nonneg),
        "commissioning": (list, [400.0, 700.0], None),
        "early": (_NUM, 60.0, _pos),
    },
    "calibration": {
        "n_runs": (int, 200, _int_pos),
        "target_far": (_NUM, 0.01, lambda v: None if 0 < v < 1 else f"must lie in (0, 1) (got {v!r})"),
    },
    "alarm": {
        "window": (list, [400.0, 700.0], None),
        "n_sigma": (_NUM, 5.0, _pos),
        "floor": (_NUM, 0.05, _nonneg),
    },
    "mitigation": {
        "variants": (list, [], None),
        "lam": (_NUM, 1.0, _pos),
        "norm": (str, "channel", lambda v: None if v in ("channel", "frobenius")
                 else f"must be 'channel' or 'frobenius' (got {v!r})"),
        "h_min": (_NUM, 0.05, _pos),
        "x_star_window": (_NUM, 20.0, _pos),
        "gamma": (_NUM, 0.003, _pos),
        "tau_m": (_NUM, 50.0, _pos),
        "sigma": (_NUM, 0.001, _nonneg),
        "switch": (str, "alarm", lambda v: None if v in ("alarm", "onset")
                   else f"must be 'alarm' or 'onset' (got {v!r})"),
    },
    "sim": {
        "Ts": (_NUM, 0.25, _pos),
        "n_sub": (int, 1, _int_pos),
        "horizon": (_NUM, 1200.0, _pos),
        "n_runs": (int, 1, _int_pos),
        "seed": (int, 0, None),
        "block_runs": (int, 100, _int_pos),
        "save_traces": (bool, True, None),
    },
    "sweep": {
        "zip": (list, [], None),
    },
}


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
            raise SpecError(path, f"must be a {_typename(types)} (got {type(value).__name__} {value!r})")
        if check is not None:
            msg = check(value)
            if msg:
                raise SpecError(path, msg)
        out[key] = value
    return out


def _numbers(path, value, n=None):
    if not isinstance(value, list) or not all(isinstance(v, _NUM) and not isinstance(v, bool) for v in value):
        raise SpecError(path, f"must be an array of numbers (got {value!r})")
    if n is not None and len(value) != n:
        raise SpecError(path, f"must have {n} entries (got {len(value)})")
    return [float(v) for v in value]


def validate_spec(data: dict) -> dict:
    """Validate a spec dictionary; returns it with defaults filled in.

    Raises
    ------
    SpecError
        With the field path and the reason.
    """
    spec = _validate_table(data, SCHEMA, "")
    if spec["plant"]["mismatch"] is not None and "nominal" in data.get("plant", {}):
        raise SpecError("plant.mismatch", "give plant.nominal or plant.mismatch, not both")
    for i, group in enumerate(spec["sweep"]["zip"]):
        if group:
            raise SpecError(f"sweep.zip[{i}]", "names fields that are not swept in this case (a list sweeps a field)")
    if not spec["name"]:
        raise SpecError("name", "is required (a short study name)")
    a = spec["attack"]
    if not a["onset"] < a["end"]:
        raise SpecError("attack.onset", f"must be < attack.end (got {a['onset']:g} >= {a['end']:g})")
    s = spec["sim"]
    if a["end"] > s["horizon"]:
        raise SpecError("attack.end", f"must be <= sim.horizon (got {a['end']:g} > {s['horizon']:g})")
    if isinstance(a["delta0"], list):
        a["delta0"] = _numbers("attack.delta0", a["delta0"], 2)
    if a["x_star"] is not None:
        a["x_star"] = _numbers("attack.x_star", a["x_star"], 2)
        if min(a["x_star"]) <= 0:
            raise SpecError("attack.x_star", f"levels must be > 0 cm (got {a['x_star']})")
    al = spec["alarm"]
    w = _numbers("alarm.window", al["window"], 2)
    if not (0 <= w[0] < w[1]):
        raise SpecError("alarm.window", f"must satisfy 0 <= t0 < t1 (got {w})")
    if w[1] > a["onset"] + 1e-9:
        raise SpecError("alarm.window", f"must end by attack.onset (got {w[1]:g} > {a['onset']:g}): "
                        "the commissioning window has to be attack-free")
    al["window"] = w
    ev = spec["evaluation"]
    w = _numbers("evaluation.commissioning", ev["commissioning"], 2)
    if not (0 <= w[0] < w[1]):
        raise SpecError("evaluation.commissioning", f"must satisfy 0 <= t0 < t1 (got {w})")
    if w[1] > a["onset"] + 1e-9:
        raise SpecError("evaluation.commissioning", f"must end by attack.onset (got {w[1]:g} > {a['onset']:g})")
    ev["commissioning"] = w
    if spec["design"]["point"] is not None:
        spec["design"]["point"] = _numbers("design.point", spec["design"]["point"], 2)
        if min(spec["design"]["point"]) <= 0:
            raise SpecError("design.point", f"levels must be > 0 cm (got {spec['design']['point']})")
    spec["detectors"] = _validate_detectors(spec["detectors"])
    if spec["detectors"]:
        cal = spec["calibration"]
        if cal["n_runs"] * cal["target_far"] < 1 - 1e-12:
            raise SpecError("calibration.n_runs", f"{cal['n_runs']} attack-free runs cannot resolve "
                            f"target_far = {cal['target_far']:g}; need at least {math.ceil(1 / cal['target_far'])}")
    n = spec["noise"]
    if n["noise_std"] is not None and n["noise_power"] is not None:
        raise SpecError("noise", "give noise_std or noise_power, not both")
    if n["noise_power"] is not None and n["noise_ts"] is None:
        raise SpecError("noise.noise_ts", "is required with noise_power (sigma = sqrt(power / ts))")
    for v in spec["mitigation"]["variants"]:
        if v not in ("literal", "bias_aware", "adaptive"):
            raise SpecError("mitigation.variants",
                            f"entries must be 'literal', 'bias_aware' or 'adaptive' (got {v!r})")
    for which in ("true", "nominal"):
        p = spec["plant"][which]
        path = f"plant.{which}"
        if isinstance(p, str):
            if p not in ("TRUE", "NOMINAL"):
                raise SpecError(path, f"must be 'TRUE', 'NOMINAL' or a table of parameters (got {p!r})")
        else:
            bad = sorted(set(p) - set(PLANT_PARAMS))
            if bad:
                raise SpecError(f"{path}.{bad[0]}", f"unknown key (known: {', '.join(PLANT_PARAMS)})")
            for k, v in p.items():
                if not isinstance(v, _NUM) or isinstance(v, bool):
                    raise SpecError(f"{path}.{k}", f"must be a number (got {v!r})")
    pl = spec["plant"]
    if not pl["u_min"] < pl["u_max"]:
        raise SpecError("plant.u_min", f"must be < plant.u_max (got {pl['u_min']:g} >= {pl['u_max']:g})")
    # build the reference once to check its parameters
    from .references import reference_from_spec

    try:
        reference_from_spec(reference_table(spec))
    except ValueError as exc:
        raise SpecError("reference", str(exc).removeprefix("reference: ").removeprefix("reference.")) from None
    for which in ("true", "nominal"):
        try:
            plant_params(spec, which)
        except (ValueError, TypeError) as exc:
            raise SpecError(f"plant.{which}", str(exc)) from None
    return spec


def _validate_detectors(entries):
    """``detectors``: an array of tables ``{name, label, params}``; labels default to names and must be unique."""
    out = []
    for i, d in enumerate(entries):
        path = f"detectors[{i}]"
        if not isinstance(d, dict):
            raise SpecError(path, f"must be a table with a name (got {d!r})")
        unknown = sorted(set(d) - {"name", "label", "params"})
        if unknown:
            raise SpecError(f"{path}.{unknown[0]}", "unknown key (known: label, name, params)")
        if not isinstance(d.get("name"), str) or not d["name"]:
            raise SpecError(f"{path}.name", "is required (a registry name or 'module:Class')")
        params = d.get("params", {})
        if not isinstance(params, dict):
            raise SpecError(f"{path}.params", f"must be a table (got {params!r})")
        label = d.get("label", d["name"])
        if not isinstance(label, str) or not label:
            raise SpecError(f"{path}.label", f"must be a non-empty string (got {label!r})")
        out.append({"name": d["name"], "label": label, "params": dict(params)})
    labels = [d["label"] for d in out]
    for i, lab in enumerate(labels):
        if lab in labels[:i]:
            raise SpecError(f"detectors[{i}].label", f"duplicate label {lab!r}; give each entry its own label")
    return out


def reference_table(spec):
    """The reference parameters of a validated spec (``None`` entries dropped)."""
    return {k: v for k, v in spec["reference"].items() if v is not None}


def plant_params(spec, which):
    """``FourTankParams`` for ``which`` in ``{"true", "nominal"}`` of a validated spec."""
    from .four_tank import NOMINAL, TRUE

    if which == "nominal" and spec["plant"].get("mismatch") is not None:
        from .four_tank import interpolate_params

        true = plant_params(spec, "true")
        return interpolate_params(float(spec["plant"]["mismatch"]), start=true, end=NOMINAL.replace(
            u_min=true.u_min, u_max=true.u_max))
    p = spec["plant"][which]
    base = {"TRUE": TRUE, "NOMINAL": NOMINAL}[p] if isinstance(p, str) else (TRUE if which == "true"
                                                                               else NOMINAL)
    changes = {} if isinstance(p, str) else {k: float(v) for k, v in p.items()}
    changes.update(u_min=float(spec["plant"]["u_min"]), u_max=float(spec["plant"]["u_max"]))
    return base.replace(**changes)


# --- sweeps ---------------------------------------------------------------------------------------------

#: Fields whose value is a list of numbers: a list of such lists sweeps them.
VECTOR_FIELDS = ("design.point", "attack.x_star", "alarm.window", "evaluation.commissioning")
#: Fields that take a number or a pair: a list of numbers (or of pairs) sweeps them.
SCALAR_OR_PAIR = ("reference.level", "attack.delta0")
#: List-valued fields that are never swept (sweep the whole table instead).
FIXED_LISTS = ("reference.levels", "reference.times", "mitigation.variants", "sweep.zip")


def _label(v):
    if isinstance(v, (dict, list)):
        return json.dumps(v, sort_keys=True, separators=(",", ":"))
    return v


def _find_sweeps(data):
    """``[(path, values, labels)]`` for every swept field of a raw spec, in schema order."""
    found = []
    for key, rule in SCHEMA.items():
        if key not in data or not isinstance(rule, dict):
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
    return found


def _set(data, path, value):
    parts = path.split(".")
    d = data
    for p in parts[:-1]:
        d = d.setdefault(p, {})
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
    sweeps = _find_sweeps(data)
    by_path = {p: (vals, labs) for p, vals, labs in sweeps}
    zips = data.get("sweep", {}).get("zip", []) if isinstance(data.get("sweep"), dict) else []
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


def spec_hash(data: dict) -> str:
    """SHA-256 of a raw spec's canonical JSON (what identifies a study's results)."""
    import hashlib

    return hashlib.sha256(json.dumps(data, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def read_spec_file(path) -> dict:
    """Read a TOML spec file into a raw dictionary (not validated)."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise SpecError(str(path), f"cannot read ({exc.strerror})") from None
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
