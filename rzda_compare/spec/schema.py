"""The framework sections of a spec, declared once as pydantic models: types, defaults, ranges, units, meanings.

Each section (``[sim]``, ``[evaluation]``, ...) is a model whose fields carry
the type, the default, the constraint and a ``unit`` and ``description``.  The
same declaration validates a spec (:func:`validate_sections`, every error
turned into one line naming the field), writes the field table of
``studies/README.md`` (:func:`sections_markdown`) and the JSON Schema for
editors (:func:`rzda_compare.spec.json_schema`).  pydantic does the type and
range checks in strict mode (no string is read as a number, no ``true`` as
``1``) and generates the JSON Schema from the same models; a hand-written
checker would have to be kept in step with a hand-written schema.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, ValidationError

from ..base import ParamError

#: An invalid study specification: the one error class of a spec's fields and a component's parameters
#: (:class:`~rzda_compare.base.ParamError`; ``str(err)`` is ``"<field.path>: <reason>"``).
SpecError = ParamError


_NUM = (int, float)
#: How thresholds are set: on attack-free runs of each case, once at the design conditions, on a
#: commissioning campaign at the design conditions that also runs declared legitimate changes, or once at the
#: design conditions with the baseline re-estimated after each set-point change the operator makes.
CALIBRATION_POLICIES = ("per_case", "commissioned", "campaign", "rebaselined")
#: The policies that fix the baseline and thresholds once at the design conditions.
FIXED_POLICIES = ("commissioned", "campaign", "rebaselined")

#: A number as TOML gives it: an integer stays an integer (a case's id hashes the values as given).
Number = int | float
Numbers = list[Number]


class _Reason:
    """Field metadata: the reason printed for any bad value of the field (instead of the derived one)."""

    def __init__(self, text):
        self.text = text


def unknown_keys(prefix, bad, known) -> ParamError:
    """The error of a table's unknown keys ``bad`` (all of them, the first as the field) among ``known``; ``prefix``
    is the table's path with its dot (``"plant."``, ``""`` at the top)."""
    bad = sorted(bad)
    also = f"; so are {', '.join(prefix + k for k in bad[1:])}" if bad[1:] else ""
    return SpecError(prefix + bad[0], f"unknown key{also} (known: {', '.join(sorted(known))})")


def _finite_table(v):
    bad = next(((k, x) for k, x in v.items() if isinstance(x, bool) or not isinstance(x, _NUM)
                or not math.isfinite(x)), None)
    if bad is not None:
        raise ValueError(f"{bad[0]}: must be a finite number (got {bad[1]!r})")
    return v


def _f(default, description, unit="", sweep=None, **constraints):
    """A field: its default, one line of meaning, its unit, its range (``gt``, ``ge``, ``lt``, ``le``).

    ``sweep="by_list"`` marks a field that takes a number or a vector and is swept by a flat list (see
    :func:`sweep_rule`).
    """
    if any(k in constraints for k in ("gt", "ge", "lt", "le")):
        constraints.setdefault("allow_inf_nan", False)
    extra = {k: v for k, v in (("unit", unit), ("sweep", sweep)) if v}
    return Field(default, description=description, json_schema_extra=extra or None, **constraints)


def sweep_rule(info) -> str:
    """How a list given for a framework field is read, from its declaration.

    Parameters
    ----------
    info : pydantic.fields.FieldInfo
        The field.

    Returns
    -------
    str
        ``"value"``: the field holds any list, which is never swept (sweep the whole table instead);
        ``"vector"``: it holds a list of numbers, so a list of lists sweeps it; ``"by_list"``: a number
        or a vector, marked swept by a flat list; ``"scalar"``: any list sweeps it.
    """
    import typing

    extra = info.json_schema_extra if isinstance(info.json_schema_extra, dict) else {}
    if extra.get("sweep") == "by_list":
        return "by_list"
    lists = [a for a in typing.get_args(info.annotation) + (info.annotation,)
             if a is list or typing.get_origin(a) is list]
    if any(a is list for a in lists):
        return "value"
    return "vector" if lists else "scalar"


class Section(BaseModel):
    """A framework section: unknown keys refused, no coercion, values kept as given."""

    model_config = ConfigDict(extra="forbid", strict=True, validate_default=False)


class ReferenceSection(Section):
    """``[reference]``: the set-point signal r(t) (its parameters are checked by the reference kind)."""

    kind: Literal["constant", "steps", "sine", "ramp"] = _f("constant", "constant, steps, sine or ramp")
    level: Number | Numbers | None = _f(None, "constant: the level, or one per output; default the plant's",
                                        "output units", sweep="by_list")
    levels: list[Number | Numbers] | None = _f(None, "steps: levels[0] until times[0], then levels[1], ... (a "
                                               "number, or one per output)", "output units")
    times: Numbers | None = _f(None, "steps: the switching times", "s")
    offset: Number | None = _f(None, "sine: offset + amplitude sin(omega t)", "output units")
    amplitude: Number | None = _f(None, "sine: the amplitude", "output units")
    omega: Number | None = _f(None, "sine: the angular frequency", "rad/s")
    start: Number | None = _f(None, "ramp: the level until t0", "output units")
    stop: Number | None = _f(None, "ramp: the level from t1", "output units")
    t0: Number | None = _f(None, "ramp: start of the ramp", "s")
    t1: Number | None = _f(None, "ramp: end of the ramp", "s")


class NoiseSection(Section):
    """``[noise]``: measurement noise on y."""

    noise_std: Number | None = _f(None, "standard deviation (unset: no noise)", "output units", ge=0)
    noise_power: Number | None = _f(None, "instead of noise_std: a spectral density, sigma = sqrt(power / "
                                    "noise_ts)", "output units^2 s", ge=0)
    noise_ts: Number | None = _f(None, "hold time of a noise value (default Ts; required with noise_power)",
                                 "s", gt=0)


class DesignSection(Section):
    """``[design]``: the detectors' design operating point."""

    point: Numbers | None = _f(None, "design operating point of the detectors (linearisations); default r(0)",
                               "output units")


class EvaluationSection(Section):
    """``[evaluation]``: one judging rule for every detector."""

    statistic: Literal["norm", "rms", "cusum"] = _f("rms", "norm (instantaneous), rms (moving RMS over window), "
                                                    "cusum (re-arming, with drift)")
    window: Number = _f(10.0, "moving-RMS window; at most sim.horizon", "s", gt=0)
    drift: Number = _f(1.0, "CUSUM drift, in units of the residual's commissioning spread", ge=0)
    commissioning: Numbers | None = _f(None, "attack-free window [t0, t1]: each run's residual is centred and "
                                       "scaled on it and monitoring starts at its end; default the plant's", "s")
    early: Number | None = _f(None, "length of the early attack window of auc_early; at most the attack's "
                              "duration; default the plant's", "s", gt=0)


class CalibrationSection(Section):
    """``[calibration]``: how thresholds are set."""

    policy: Literal["per_case", "commissioned", "campaign", "rebaselined"] = _f(
        "per_case", "per_case: thresholds on attack-free runs of each case; commissioned: baseline and "
        "thresholds fixed once at the design conditions and used unchanged; campaign: as commissioned, the "
        "thresholds set on a commissioning campaign that also runs the conditions of calibration.campaign; "
        "rebaselined: as commissioned, and after each set-point change the operator makes (a step of the "
        "reference, known where the controller is) monitoring pauses for calibration.pause and the baseline's "
        "mean is estimated again")
    pause: Number = _f(100.0, "rebaselined: how long monitoring pauses after a set-point change; the residual's "
                       "mean over the pause's second half becomes the baseline's", "s", gt=0)
    campaign: list[dict] = _f(
        [], "campaign: the legitimate variation the operator expects, one table per condition {label, reference, "
        "disturbances}: a [reference] table giving the change from the design point (levels = [0, 1]: a step of "
        "one unit up) and/or a [[disturbances]] array; the calibration runs are spread evenly over the quiet "
        "design conditions and these")
    baseline_runs: int = _f(20, "commissioned, campaign: attack-free runs at the design conditions that fix the "
                            "baseline", ge=1)
    n_runs: int = _f(200, "attack-free calibration runs; at least 1 / target_far", ge=1)
    target_far: Number = _f(0.01, "false-alarm probability per run the thresholds are set to", gt=0, lt=1)


class RequirementsSection(Section):
    """``[requirements]``: the operator's requirements the verdict is judged against."""

    far_budget: Number | None = _f(None, "tolerated false-alarm probability per attack-free run; passed where "
                                   "the upper end of its 95 % interval is within; default calibration.target_far",
                                   gt=0, lt=1)
    far_per_hour: Number | None = _f(None, "instead of far_budget: a false-alarm rate per hour of attack-free "
                                     "operation", "1/h", gt=0)
    deadline: Number | None = _f(None, "an attack must be detected within this time of its onset (and before "
                                 "the plant's failure less failure_margin); default the plant's", "s", gt=0)
    failure_margin: Number = _f(0.0, "how long before the plant's failure event the detection must come", "s",
                                ge=0)
    miss_budget: Number = _f(0.05, "tolerated missed-or-late rate of the attacked runs, decided as the "
                             "false-alarm budget is", gt=0, lt=1)


class AlarmSection(Section):
    """``[alarm]``: the in-loop alarm that switches a recovery on."""

    window: Numbers | None = _f(None, "commissioning window of the in-loop alarm; ends by attack.onset; default "
                                "the plant's", "s")
    n_sigma: Annotated[Number, Field(gt=0, allow_inf_nan=False)] | Literal["budget"] = Field(
        "budget", description="threshold in commissioning standard deviations, or \"budget\": the smallest that "
        "meets requirements.far_budget on the calibration runs")
    floor: Number | None = _f(None, "smallest threshold; default the plant's", "input units", ge=0)


class SimSection(Section):
    """``[sim]``: the simulation."""

    Ts: Number = _f(0.25, "sample period of controller, attack and detectors; below horizon", "s", gt=0)
    n_sub: int = _f(1, "RK4 steps per sample", ge=1)
    horizon: Number | None = _f(None, "simulated time; default the plant's", "s", gt=0)
    x0: Numbers | None = _f(None, "initial state of the true plant, one value per state; default at rest at the "
                            "reference's first value", "state units")
    n_runs: int = _f(1, "evaluation runs per case, each attack-free and attacked with the same noise", ge=1)
    seed: int = _f(0, "noise seed; run i uses SeedSequence(seed, spawn_key=(i,))", ge=0)
    block_runs: int = _f(100, "runs per task (the unit of parallel work, resuming and memory)", ge=1)
    save_traces: bool = _f(True, "store run 0 of every run kind under traces/<case>/")
    backend: Literal["compiled", "numpy"] = _f("compiled", "compiled (numba) or numpy; not part of a case's id")


def _range(v):
    if v is not None and not (len(v) == 2 and 0 <= v[0] < v[1]):
        raise ValueError(f"must be [low, high] with 0 <= low < high (got {v!r})")
    return v


class WorstCaseSection(Section):
    """``[worst_case]``: the search of the detector-aware attack (``rzda worst-case``)."""

    delta0: Annotated[Numbers | None, AfterValidator(_range)] = _f(
        None, "range of the offset along the unstable zero-dynamics direction, searched on a log scale; default "
        "1e-12 to 10 times the attack's (or the plant's) delta0", "zero-coordinate units")
    gain: Annotated[Numbers, AfterValidator(_range)] = _f([0.5, 1.5], "range of the gain on the robust ZDA's input")
    n_train: int = _f(20, "the attacker's own runs (noise of run ids after every run of the case)", ge=1)
    margin: Number = _f(0.02, "on its own runs the attack raises the statistic by at most margin times the "
                        "threshold", gt=0, lt=1)
    popsize: int = _f(5, "differential evolution: population per searched parameter", ge=2)
    maxiter: int = _f(5, "differential evolution: generations", ge=1)
    seed: int = _f(0, "the optimiser's seed", ge=0)


class AttackSearchSection(Section):
    """``[attack_search]``: the worst-case search by resource class (``rzda attack-search``)."""

    classes: list[Literal["actuators", "sensors", "readback", "actuators+sensors", "actuators+readback"]] = _f(
        ["actuators", "sensors", "readback", "actuators+sensors", "actuators+readback"],
        "the resource classes searched: the channels the attacker writes")
    knowledge: list[Literal["detector", "none"]] = _f(
        ["detector", "none"], "detector: the attacker knows the detector and its threshold (one search per "
        "detector); none: nothing of the defence (it keeps its readings within band; one search per case)")
    n_basis: int = _f(20, "knots of the piecewise-linear basis per written channel over the attack window", ge=2)
    n_train: int = _f(20, "the attacker's own runs (noise of run ids after every run of the case)", ge=1)
    budget: int = _f(300, "candidate evaluations per search (each on the n_train runs)", ge=20)
    margin: Number = _f(0.02, "the attacker keeps its statistic below (1 - margin) times the threshold, or within "
                        "margin times it of the attack-free twin's", gt=0, lt=1)
    band: Number | None = _f(None, "knowledge none: the largest change of the readings the attacker allows itself "
                             "(default: the measurement noise's standard deviation, or 1e-3 of the outputs' range "
                             "without noise)", "output units", gt=0)
    seed: int = _f(0, "the search's seed", ge=0)


class SequentialSection(Section):
    """``[sequential]``: evaluation runs added in stages until every detector's verdict is decided."""

    max_runs: int | None = _f(None, "cap on a case's evaluation runs: after each stage a case with an undecided "
                              "detector gets stage_runs more, up to this; default none (sim.n_runs, one stage)", ge=1)
    stage_runs: int | None = _f(None, "evaluation runs added per stage after the first (sim.n_runs); default "
                                "sim.n_runs", ge=1)


class SweepSection(Section):
    """``[sweep]``: groups of swept fields that move together."""

    zip: list = _f([], "groups of swept field paths that move together, e.g. [[\"a.b\", \"c.d\"]]")


#: The framework sections by name, in the order of the docs.
SECTIONS: dict[str, type[Section]] = {
    "reference": ReferenceSection, "design": DesignSection, "noise": NoiseSection,
    "evaluation": EvaluationSection, "calibration": CalibrationSection, "requirements": RequirementsSection,
    "alarm": AlarmSection, "sim": SimSection, "sweep": SweepSection, "worst_case": WorstCaseSection,
    "attack_search": AttackSearchSection,
    "sequential": SequentialSection,
}


class Header(Section):
    """The top-level fields that are not sections."""

    name: str = _f(None, "study name (in the manifest and the reports); required")
    description: str = _f("", "free text")
    claims: Annotated[dict[str, Any], AfterValidator(_finite_table)] = _f(
        {}, "numbers a paper reports for this study, shown beside the measured ones: detection_time, gamma (every "
        "recovery), gamma_<label> (the recovery of that label)")


#: The framework's fields: section -> field -> FieldInfo (and the top-level ones), read from the models.
SCHEMA = {**{k: v for k, v in Header.model_fields.items()}, **{s: dict(m.model_fields) for s, m in SECTIONS.items()}}
#: The component sections (validated from each component class's declared parameters).
COMPONENT_SECTIONS = ("plant", "controller", "attack", "detector", "detectors", "mitigators", "disturbances",
                      "components", "metrics")
#: Component kinds used when a section leaves ``kind`` out: only the controller has one (a PI loop is the
#: framework's loop); the plant, the attack and the in-loop detector are always named.
COMPONENT_DEFAULTS = {"controller": {"kind": "pi"}}
_TOP_KEYS = set(SCHEMA) | set(COMPONENT_SECTIONS)


# --- errors: pydantic's turned into one line naming the field ------------------------------------------------

_TYPE_NAMES = {int: "integer", float: "number", str: "string", list: "array", dict: "table", bool: "boolean"}


def _accepted(annotation):
    """The Python types a field accepts (``None`` left out), from its annotation."""
    import typing

    origin = typing.get_origin(annotation)
    if origin is Annotated:
        return _accepted(typing.get_args(annotation)[0])
    if origin in (typing.Union, __import__("types").UnionType):
        out = []
        for a in typing.get_args(annotation):
            out.extend(_accepted(a))
        return out
    if origin is Literal:
        return [type(a) for a in typing.get_args(annotation)]
    if origin is not None:
        return [origin]
    return [] if annotation is type(None) else [annotation]


def _typename(types):
    out = sorted({_TYPE_NAMES.get(t, t.__name__) for t in types})
    if "integer" in out and "number" in out:
        out.remove("integer")
    return " or ".join(out)


def _constraint(info):
    """``(words, reason)``: the field's range in words and an explicit reason, from its metadata."""
    import typing

    bounds, reason = {}, None
    metadata = list(info.metadata)
    for a in typing.get_args(info.annotation):
        if typing.get_origin(a) is Annotated:
            for m in typing.get_args(a)[1:]:
                metadata.extend(getattr(m, "metadata", [m]))
    for m in metadata:
        if isinstance(m, _Reason):
            reason = m.text
        for key in ("gt", "ge", "lt", "le"):
            if getattr(m, key, None) is not None:
                bounds[key] = getattr(m, key)
    return bounds, reason


def _show(v):
    return f"{type(v).__name__} {v!r}"


def _reason(info, value, kinds):
    """The one-line reason for a bad ``value`` of a field declared by ``info``."""
    import typing

    accepted = _accepted(info.annotation)
    literals = [a for a in typing.get_args(info.annotation) if typing.get_origin(a) is Literal]
    if typing.get_origin(info.annotation) is Literal:
        literals = [info.annotation]
    choices = sorted(x for lit in literals for x in typing.get_args(lit))
    bounds, _ = _constraint(info)
    number = isinstance(value, _NUM) and not isinstance(value, bool)
    if "budget" in choices and (int in accepted or float in accepted):  # a number or a keyword
        return f"must be a number > 0 or \"budget\" (got {value!r})"
    if kinds & {"literal_error"} and isinstance(value, str) and str in accepted:
        return f"must be one of {choices} (got {value!r})"
    if number and bounds and (int in accepted or float in accepted):
        if "gt" in bounds and "lt" in bounds:
            return f"must lie in ({bounds['gt']:g}, {bounds['lt']:g}) (got {value!r})"
        op, b = next((k, bounds[k]) for k in ("gt", "ge", "lt", "le") if k in bounds)
        words = {"gt": ">", "ge": ">=", "lt": "<", "le": "<="}[op]
        what = "an integer " if float not in accepted else ""
        return f"must be {what}{words} {b:g} (got {value!r})"
    if kinds & {"value_error", "assertion_error"}:  # the field's own validator says what is wrong
        return None
    if isinstance(value, list) and list in accepted:
        return f"must be an array of numbers (got {value!r})"
    tn = _typename(accepted)
    return f"must be {'an' if tn[0] in 'aeiou' else 'a'} {tn} (got {_show(value)})"


def validate_sections(data, model, prefix=""):
    """``data`` (a table of the spec) validated by ``model``; returns the validated model.

    Parameters
    ----------
    data : dict
        The table as read from TOML.
    model : type of pydantic.BaseModel
        Its declaration (:data:`SECTIONS` or :class:`Header`).
    prefix : str
        The table's path with a trailing dot (``"sim."``), for the messages.

    Returns
    -------
    pydantic.BaseModel
        The validated table (values as given, defaults filled in).

    Raises
    ------
    SpecError
        One line naming the first bad field.
    """
    if not isinstance(data, dict):
        raise SpecError(prefix.rstrip(".") or "spec", f"must be a table (got {type(data).__name__})")
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        errors = exc.errors()
    first = errors[0]
    key = first["loc"][0]
    if first["type"] == "extra_forbidden":  # every unknown key at once
        raise unknown_keys(prefix, {str(e["loc"][0]) for e in errors if e["type"] == "extra_forbidden"},
                           model.model_fields) from None
    kinds = {e["type"] for e in errors if e["loc"][:1] == (key,)}
    info = model.model_fields[key]
    value = data[key]
    reason = _reason(info, value, kinds)
    if reason is None:  # a validator's own message
        reason = str(first.get("ctx", {}).get("error", first["msg"]))
    raise SpecError(prefix + str(key), reason) from None
