"""One case's spec validated: every section, the fields that depend on each other, and the physics
(set-points, steady states, a stabilising controller, detectors that run on a short record)."""

from __future__ import annotations

from ..base import ParamError
from ..registry import RegistryError, resolve
from .components import (
    PLANT_SCALED,
    _plant_class,
    _validate_component,
    _validate_list,
    _validate_plant,
    _with_plant_defaults,
    build,
    build_controller,
    build_plants,
    reference_table,
)
from .model import DisturbanceEntry, Spec
from .probes import _check_stability, _probe_attack, _probe_detectors
from .schema import (
    _TOP_KEYS,
    SECTIONS,
    Header,
    SpecError,
    unknown_keys,
    validate_sections,
)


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
        raise unknown_keys("", unknown, _TOP_KEYS)
    data = _with_plant_defaults(data)
    spec = validate_sections({k: v for k, v in data.items() if k in Header.model_fields}, Header).model_dump()
    for section, model in SECTIONS.items():
        spec[section] = validate_sections(data.get(section, {}), model, section + ".").model_dump()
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
        spec["attack"] = _validate_component("attack", data.get("attack", {}), "attack", flat=True)
        if "detector" in data or data.get("mitigators"):  # the in-loop detector runs only with a recovery
            spec["detector"] = _validate_component("detector", data.get("detector", {}), "detector")
        else:
            spec["detector"] = None
        spec["detectors"] = _validate_list("detector", data.get("detectors", []), "detectors")
        spec["mitigators"] = _validate_list("mitigator", data.get("mitigators", []), "mitigators")
        spec["disturbances"] = _validate_list("disturbance", data.get("disturbances", []), "disturbances")
        spec["components"] = _validate_list("component", data.get("components", []), "components")
        spec["metrics"] = _validate_list("metric", data.get("metrics", []), "metrics")
    except (ParamError, RegistryError) as exc:
        raise SpecError(getattr(exc, "path", "spec"), getattr(exc, "reason", str(exc))) from None
    spec = Spec.from_validated(spec)
    from ..references import reference_from_spec

    try:
        reference_from_spec(reference_table(spec))
    except ValueError as exc:
        msg = str(exc)
        head, sep, reason = msg.partition(": ")
        if sep and head.startswith("reference.") and " " not in head:
            raise SpecError(head, reason) from None
        raise SpecError("reference", msg.removeprefix("reference: ")) from None
    _check_campaign(spec)
    _check_physics(spec)
    if not spec.detectors and not spec.mitigators:  # last: a component that cannot run says so first
        raise SpecError("detectors", "the study measures nothing: give [[detectors]] to compare, or [[mitigators]] "
                        "to run the paper's scenario")
    return spec


#: Framework fields without a framework default: their scale is the plant's (its time constants, its
#: units), so the plant plugin declares them (:attr:`rzda_compare.plant.Plant.study_defaults`) or the spec
#: gives them.


def _check_physics(spec):
    """Set-points inside the plants' ranges with steady states; a controller that stabilises the loop."""
    import numpy as np

    from ..plant import PlantError

    try:
        true, nominal = build_plants(spec)
    except (ValueError, TypeError) as exc:
        raise SpecError("plant.mismatch" if spec.plant.mismatch is not None else "plant", str(exc)) from None
    _check_noise_scale(spec, true)
    _check_readback(spec, true)
    ctrl = spec.controller
    preset = spec.plant.true.preset
    base = dict(type(true).controller_of.get(preset, {}))
    if ctrl.kind != base.get("kind", ctrl.kind):
        base = {}
    missing = [k for k in ("kp", "ki") if k not in ctrl.params and k not in base]
    if ctrl.kind == "pi" and missing:
        raise SpecError(f"controller.{missing[0]}", f"is required: {type(true).__name__} preset {preset!r} "
                        "declares no PI gains")
    ctrl.params = {**{k: v for k, v in base.items() if k != "kind"}, **ctrl.params}
    from ..references import reference_for, reference_from_spec

    ref = reference_for(reference_from_spec(reference_table(spec)), true.n_outputs)
    r = _check_reference_range(ref, "reference", spec, true, nominal)
    points = [("reference", r[0])]
    if spec.design.point is not None:
        points.append(("design.point", np.asarray(spec.design.point, float)))
    onset = float(spec.attack.onset)
    xs = spec.attack.params.get("x_star")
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
    x0 = spec.sim.x0
    if x0 is not None:
        if len(x0) != true.n_states:
            raise SpecError("sim.x0", f"gives {len(x0)} value(s) but {true.name} has {true.n_states} state(s) "
                            f"({', '.join(s.name for s in true.states)})")
        if not np.all(np.isfinite(np.asarray(x0, float))):
            raise SpecError("sim.x0", f"must be finite numbers (got {list(x0)!r})")
    try:
        resolve("attack", spec.attack.kind).check_model(nominal)
    except ValueError as exc:
        raise SpecError("attack.kind", str(exc)) from None
    delta0 = spec.attack.params.get("delta0")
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
    _check_campaign_references(spec, true, nominal, r[0])
    _check_disturbances(spec, true)
    _probe_detectors(spec, true, nominal, controller, ref)
    _probe_attack(spec, true, nominal, controller, ref)


def _check_reference_range(ref, path, spec, true, nominal, what=""):
    """The reference's values ``(2001, p)`` over the horizon; refused when it gives the wrong number of levels or
    leaves a plant's physical range."""
    import numpy as np

    t = np.linspace(0.0, float(spec.sim.horizon), 2001)
    r = np.asarray(ref(t), float)
    for model, which in ((true, "plant.true"), (nominal, "plant.nominal")):
        if r.shape[1:] != (model.n_outputs,):
            raise SpecError(path, f"gives {r.shape[1]} level(s) but {model.name} has {model.n_outputs} "
                            f"output(s) ({', '.join(o.name for o in model.outputs)})")
        lo, hi = model.y_min, model.y_max
        bad = ~((r > lo) & (r <= hi))
        if bad.any():
            k, j = np.argwhere(bad)[0]
            o = model.outputs[j]
            raise SpecError(path, f"{what}{o.name} = {r[k, j]:g} {o.unit} at t = {t[k]:g} s is outside the "
                            f"physical range ({lo[j]:g}, {hi[j]:g}] {o.unit} of {model.name} ({which})")
    return r


def _check_campaign_references(spec, true, nominal, r0):
    """Each campaign reference, a change from the design point, stays in the plants' ranges and every level it
    holds has a steady state (as the case's own reference)."""
    import numpy as np

    from ..plant import PlantError
    from ..references import Shifted, reference_for, reference_from_spec

    design = np.asarray(spec.design.point if spec.design.point is not None else r0, float)
    for i, entry in enumerate(spec.calibration.campaign):
        if entry["reference"] is None:
            continue
        path = f"calibration.campaign[{i}].reference"
        n = true.n_outputs
        offset = reference_for(reference_from_spec(entry["reference"]), n)
        if np.asarray(offset(np.array([0.0])), float).shape[1:] != (n,):
            raise SpecError(path, f"gives {np.asarray(offset(np.array([0.0]))).shape[-1]} level(s) but "
                            f"{true.name} has {n} output(s)")
        r = _check_reference_range(reference_for(Shifted(design, offset), n), path, spec, true, nominal,
                                   what="a change from the design point: ")
        for y in np.unique(r, axis=0):
            for model, which in ((true, "plant.true"), (nominal, "plant.nominal")):
                try:
                    model.check_setpoint(y, field=path)
                except PlantError as exc:
                    raise SpecError(path, f"{str(exc).removeprefix(path + ': ')} ({which})") from None


def _check_campaign(spec):
    """``calibration.campaign``: each condition a label, a valid reference table, valid disturbances.

    The entries are replaced by their validated form ``{"label", "reference", "disturbances"}``
    (``reference`` a table with its defaults or ``None``; ``disturbances`` validated entries).
    """
    from ..references import reference_from_spec
    from .schema import ReferenceSection

    cal = spec.calibration
    if cal.policy == "campaign" and not cal.campaign:
        raise SpecError("calibration.campaign", "is required with policy = \"campaign\": the conditions the "
                        "commissioning campaign runs besides the quiet design conditions")
    out = []
    for i, entry in enumerate(cal.campaign):
        path = f"calibration.campaign[{i}]"
        unknown = sorted(set(entry) - {"label", "reference", "disturbances"})
        if unknown:
            raise unknown_keys(f"{path}.", unknown, ("disturbances", "label", "reference"))
        label = entry.get("label", f"condition {i + 1}")
        if not isinstance(label, str) or not label:
            raise SpecError(f"{path}.label", f"must be a non-empty string (got {label!r})")
        ref = entry.get("reference")
        if ref is not None:
            if not isinstance(ref, dict):
                raise SpecError(f"{path}.reference", f"must be a table like [reference] (got {ref!r})")
            ref = {k: v for k, v in validate_sections(ref, ReferenceSection, f"{path}.reference.").model_dump().items()
                   if v is not None}
            try:
                reference_from_spec(ref)
            except ValueError as exc:
                head, sep, reason = str(exc).partition(": ")
                if sep and head.startswith("reference.") and " " not in head:
                    raise SpecError(f"{path}.{head}", reason) from None
                raise SpecError(f"{path}.reference", str(exc).removeprefix("reference: ")) from None
        try:
            dist = _validate_list("disturbance", entry.get("disturbances", []), f"{path}.disturbances")
        except (ParamError, RegistryError) as exc:
            raise SpecError(getattr(exc, "path", path), getattr(exc, "reason", str(exc))) from None
        if ref is None and not dist:
            raise SpecError(path, "changes nothing: give a reference, disturbances or both")
        for j, d in enumerate(entry.get("disturbances", [])):
            if isinstance(d, dict) and "during" in d:
                raise SpecError(f"{path}.disturbances[{j}].during", "has no meaning in a campaign (its disturbances "
                                "act on its calibration runs only)")
            if isinstance(d, dict) and d.get("role", "change") != "change":
                raise SpecError(f"{path}.disturbances[{j}].role", "a campaign commissions the detectors on "
                                "legitimate changes; a fault is what they should see, not learn (give it in "
                                "[[disturbances]] instead)")
        out.append({"label": label, "reference": ref, "disturbances": dist})
    labels = [e["label"] for e in out]
    if len(set(labels)) < len(labels):
        raise SpecError("calibration.campaign", f"labels must be unique (got {labels})")
    cal.campaign = out


def _check_disturbances(spec, true):
    """Every disturbance can act on the true plant (a channel it has, parameters it knows)."""
    entries = [(f"disturbances[{i}].params", e) for i, e in enumerate(spec.disturbances)] + [
        (f"calibration.campaign[{i}].disturbances[{j}].params", DisturbanceEntry(**e))
        for i, c in enumerate(spec.calibration.campaign) for j, e in enumerate(c["disturbances"])]
    for path, entry in entries:
        try:
            build("disturbance", entry).check_plant(true)
        except ParamError as exc:
            raise SpecError(f"{path}.{exc.path}", exc.reason) from None
        except (ValueError, TypeError) as exc:
            raise SpecError(path, str(exc)) from None


def _span(low, high):
    """The width of a range, a large finite one where a bound is infinite."""
    import numpy as np

    span = np.asarray(high, float) - np.asarray(low, float)
    span = np.where(np.isfinite(span), span, np.maximum(1.0, np.abs(np.asarray(high, float))) * 1e6)
    return np.where(np.isfinite(span), span, 1e12)


def _check_readback(spec, true):
    """A readback's noise no larger than the inputs' range and a resolution the inputs can be divided by: a
    noise of 1e308, or a quantum of 1e-308, made every detector fail on a non-finite measured input."""
    import numpy as np

    span = _span(true.u_min, true.u_max)
    for i, entry in enumerate(spec.components):
        for name in ("noise_std", "quantum"):
            v = entry.params.get(name)
            if v is None or v == 0:
                continue
            too = (v > span.min()) if name == "noise_std" else (float(span.max()) / float(v) > 1e12)
            if too or not np.isfinite(float(v)):
                what = ("more than the inputs' whole range" if name == "noise_std" else
                        "finer than a millionth of a millionth of the inputs' range")
                raise SpecError(f"components[{i}].params.{name}", f"= {float(v):.4g} is {what} ({float(span.min()):.4g}"
                                "): the measured input would carry no information or overflow")


def _check_noise_scale(spec, true):
    """Measurement noise no larger than the outputs' whole range: a value that passes the field's own check
    and cannot run (``noise_std = 1e308`` made every detector fail on a non-finite input) is refused here."""
    import numpy as np

    n = spec.noise
    if n.noise_std is not None:
        sigma, field = np.broadcast_to(np.asarray(n.noise_std, float), (true.n_outputs,)), "noise.noise_std"
    elif n.noise_power is not None:
        with np.errstate(over="ignore", invalid="ignore"):  # an overflow is the value refused below
            sigma = np.broadcast_to(np.sqrt(np.asarray(n.noise_power, float) / float(n.noise_ts)),
                                    (true.n_outputs,))
        field = "noise.noise_power"
    else:
        return
    span = _span(true.y_min, true.y_max)
    bad = np.flatnonzero(~np.isfinite(sigma) | (sigma > span))
    if bad.size:
        j = int(bad[0])
        out = true.outputs[j]
        raise SpecError(field, f"gives a noise standard deviation of {sigma[j]:.4g} {out.unit} on {out.name}, more "
                        f"than its whole range ({span[j]:.4g} {out.unit}): the measurement would carry no "
                        "information and its samples overflow; give a noise below the output's range")

