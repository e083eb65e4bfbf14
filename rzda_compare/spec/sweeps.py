"""Sweeps: a list given for a field sweeps it; the cases are the cartesian product, zipped groups aside."""

from __future__ import annotations

import copy
import json
import math

from ..registry import RegistryError, resolve
from .schema import (
    COMPONENT_DEFAULTS,
    SECTIONS,
    SpecError,
    _accepted,
    sweep_rule,
)

# --- sweeps ---------------------------------------------------------------------------------------------

def _paths(rule):
    return tuple(f"{sec}.{name}" for sec, model in SECTIONS.items() for name, info in model.model_fields.items()
                 if sweep_rule(info) == rule)


#: Fields whose value is a list of numbers: a list of such lists sweeps them (from the declarations).
VECTOR_FIELDS = _paths("vector")
#: Fields that take a number or a vector and are marked *swept by a list*: a list of numbers sweeps numbers,
#: a list of lists sweeps vectors.  ``reference.level`` is the one such field: the operating point is the
#: axis studies sweep most, and a constant reference of several outputs is a list of lists ``[[10, 12]]``.
#: Every other field that may hold a vector reads a flat list as that vector.
SCALAR_OR_PAIR = _paths("by_list")
#: List-valued fields that are never swept (sweep the whole table instead).
FIXED_LISTS = _paths("value")
#: Sections that an array of tables sweeps as a whole.
SWEEPABLE_SECTIONS = tuple(SECTIONS) + ("plant", "controller", "attack")


def swept_columns(table) -> list:
    """The columns of a study table that hold swept fields (``noise.noise_std``, or a whole section such as
    ``reference`` when an array of tables sweeps it, or the loop's ``components``), in table order."""
    return [c for c in table.columns if "." in c or c in SWEEPABLE_SECTIONS or c == "components"]


def _label(v):
    if isinstance(v, (dict, list)):
        return json.dumps(v, sort_keys=True, separators=(",", ":"))
    return v


def _loop_label(components):
    """A loop's label in the tables: ``"default loop"``, or each component as ``kind(param=value, ...)``."""
    if not components:
        return "default loop"
    parts = []
    for c in components:
        if not isinstance(c, dict):
            return _label(components)
        params = c.get("params") or {}
        args = ", ".join(f"{k}={_label(v)}" for k, v in sorted(params.items())) if isinstance(params, dict) else ""
        parts.append(c.get("label") or f"{c.get('kind')}({args})")
    return "; ".join(parts)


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
    if not isinstance(kind, str):
        return []  # validation names the missing or bad kind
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
            found.extend(_component_sweeps(key, v, key, True, COMPONENT_DEFAULTS.get(key, {}).get("kind")))
            continue
        for sub, info in SECTIONS[key].model_fields.items():
            path = f"{key}.{sub}"
            val = v.get(sub)
            if not isinstance(val, list) or path in FIXED_LISTS:
                continue
            if path in VECTOR_FIELDS:
                if not val or not all(isinstance(x, list) for x in val):
                    continue  # a plain vector, not a sweep
            elif path in SCALAR_OR_PAIR:
                if not val:
                    raise SpecError(path, "an empty list sweeps nothing")
            else:
                if list in _accepted(info.annotation):
                    continue
                if not val:
                    raise SpecError(path, "an empty list sweeps nothing")
            found.append((path, val, [_label(x) for x in val]))
    if isinstance(data.get("detector"), dict):
        found.extend(_component_sweeps("detector", data["detector"], "detector", False, None))
    loops = data.get("components")
    if isinstance(loops, list) and loops and all(isinstance(x, list) for x in loops):
        # an array of arrays sweeps the loop's components as a whole (an empty one: the default loop)
        found.append(("components", loops, [_loop_label(x) for x in loops]))
    for group, key in (("detector", "detectors"), ("mitigator", "mitigators"), ("disturbance", "disturbances"),
                       ("component", "components")):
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
    unknown = sorted(set(sw) - set(SECTIONS["sweep"].model_fields))
    if unknown:
        raise SpecError(f"sweep.{unknown[0]}",
                        f"unknown key (known: {', '.join(sorted(SECTIONS['sweep'].model_fields))}); a "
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
