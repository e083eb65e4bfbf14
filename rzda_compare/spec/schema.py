"""The framework sections of a spec: field -> (types, default, check), and the checks of one table."""

from __future__ import annotations

import copy
import math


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
