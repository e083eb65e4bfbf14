"""The spec's rules between fields, as the typed spec's model validator (:class:`~rzda_compare.spec.Spec`).

Each section's own fields are checked by its model (:mod:`rzda_compare.spec.schema`) and each component's by
its parameters' model (:mod:`rzda_compare.declaration`); what ties fields of different sections together
(a window inside the horizon, a commissioning window before the onset, enough calibration runs for the
budget) is checked here once the whole spec is typed.  The physics (set-points, steady states, a
stabilising controller) needs the plants built and is checked after (:mod:`rzda_compare.spec.validate`).
"""

from __future__ import annotations

import math

from .schema import _NUM, SpecError

__all__ = ["cross_field_rules"]


#: The most samples one run may have (``sim.horizon / sim.Ts``): a trace of one run then holds about 10 GB.
MAX_SAMPLES = 1e8


def _alarm_budget(spec):
    from ..verdict import Requirements

    return Requirements.from_spec(spec).far_budget


def _numbers(path, value, n=None):
    if not isinstance(value, list) or not all(isinstance(v, _NUM) and not isinstance(v, bool) for v in value):
        raise SpecError(path, f"must be an array of numbers (got {value!r})")
    if n is not None and len(value) != n:
        raise SpecError(path, f"must have {n} entries (got {len(value)})")
    return [float(v) for v in value]


def _window(path, value, spec, what=""):
    """A commissioning window ``[t0, t1)``: inside the attack-free part, at least one sample long."""
    a, s = spec.attack, spec.sim
    w = _numbers(path, value, 2)
    if not (0 <= w[0] < w[1]):
        raise SpecError(path, f"must satisfy 0 <= t0 < t1 (got {w})")
    if w[1] > a.onset + 1e-9:
        raise SpecError(path, f"must end by attack.onset (got {w[1]:g} > {a.onset:g}){what}")
    if w[1] - w[0] < s.Ts:
        raise SpecError(path, f"must be at least one sample long (got {w[1] - w[0]:g} s < sim.Ts = {s.Ts:g} s)")
    return w


#: Parameters that are a length of time read before the onset (the attack's observation or recording, the
#: recovery's averaging of x*): ``(section, parameter)``.
_BEFORE_ONSET = (("attack", "observe"), ("attack", "record"), ("mitigators", "x_star_window"))


def _before_onset_windows(spec):
    """``(field path, seconds)`` of every window of :data:`_BEFORE_ONSET` the spec sets."""
    out = []
    for section, name in _BEFORE_ONSET:
        entries = [("attack", spec.attack)] if section == "attack" else [
            (f"mitigators[{i}]", m) for i, m in enumerate(spec.mitigators)]
        for path, entry in entries:
            v = entry.params.get(name)
            if isinstance(v, (int, float)) and not isinstance(v, bool):
                out.append((f"{path}.{name}" if section == "attack" else f"{path}.params.{name}", float(v)))
    return out


def _check_faults(spec):
    """A fault (``role = "fault"``) begins after commissioning ends and before the run ends: the detectors are
    commissioned on the healthy plant, and its detection needs a sample after it."""
    from .components import build

    t1, horizon, Ts = float(spec.evaluation.commissioning[1]), float(spec.sim.horizon), float(spec.sim.Ts)
    for i, d in enumerate(spec.disturbances):
        if d.role != "fault":
            continue
        start = build("disturbance", d).begins()
        name = "at" if "at" in d.params else "start"
        if start is not None and not t1 + Ts - 1e-9 <= start < horizon - 1e-9:
            raise SpecError(f"disturbances[{i}].params.{name}", f"a fault must begin at least one sample after "
                            f"commissioning ends and before the run does ({t1:g} s + sim.Ts = {t1 + Ts:g} s <= "
                            f"{name} < sim.horizon = {horizon:g} s; got {start:g} s): the detectors are commissioned "
                            "on the healthy plant, and its runs are watched for false alarms until it begins")


def _first_sample(t, Ts):
    """The first sample time ``k Ts`` at or after ``t``."""
    return math.ceil(float(t) / float(Ts) - 1e-9) * float(Ts)


def cross_field_rules(spec):
    """Check ``spec`` (a :class:`~rzda_compare.spec.Spec`) across its sections; the windows become floats.

    Raises
    ------
    SpecError
        One line naming the field.
    """
    a = spec.attack
    s = spec.sim
    if s.Ts >= s.horizon:
        raise SpecError("sim.Ts", f"must be < sim.horizon (got {s.Ts:g} >= {s.horizon:g})")
    if a.end > s.horizon:
        raise SpecError("attack.end", f"must be <= sim.horizon (got {a.end:g} > {s.horizon:g})")
    al = spec.alarm
    al.window = _window("alarm.window", al.window, spec, ": the commissioning window has to be attack-free")
    ev = spec.evaluation
    ev.commissioning = _window("evaluation.commissioning", ev.commissioning, spec)
    _check_faults(spec)
    if ev.window > s.horizon:
        raise SpecError("evaluation.window", f"must be <= sim.horizon (got {ev.window:g} > {s.horizon:g} s)")
    if ev.early > a.end - a.onset + 1e-9:
        raise SpecError("evaluation.early", f"must be <= the attack's duration attack.end - attack.onset "
                        f"(got {ev.early:g} > {a.end - a.onset:g} s)")
    first = _first_sample(a.onset, s.Ts)
    if not first < a.end - 1e-9:
        raise SpecError("attack.end", f"the attack window [{a.onset:g}, {a.end:g}) s holds no sample of sim.Ts = "
                        f"{s.Ts:g} s (the first at or after the onset is at {first:g} s)")
    early_end = min(a.onset + ev.early, a.end)
    if not first < early_end - 1e-9:
        gap = first - a.onset
        need = f"above {gap:g} s" if gap > 1e-9 else f"to at least sim.Ts = {s.Ts:g} s"
        raise SpecError("evaluation.early", f"the early attack window [{a.onset:g}, {early_end:g}) s holds no sample "
                        f"of sim.Ts = {s.Ts:g} s (the first at or after the onset is at {first:g} s): raise "
                        f"evaluation.early {need} or lower sim.Ts")
    for path, v in _before_onset_windows(spec):
        if not (s.Ts - 1e-9 <= v <= a.onset + 1e-9):
            raise SpecError(path, f"must span at least one sample and at most the time before the onset "
                            f"(sim.Ts = {s.Ts:g} s <= value <= attack.onset = {a.onset:g} s; got {v:g} s)")
    n = spec.noise
    if n.noise_ts is not None:
        if not s.horizon / n.noise_ts < MAX_SAMPLES:
            raise SpecError("noise.noise_ts", f"gives {s.horizon / n.noise_ts:.4g} noise draws per run (sim.horizon "
                            f"{s.horizon:g} s / noise.noise_ts {n.noise_ts:g} s), more than the limit of "
                            f"{MAX_SAMPLES:.0e}; raise noise.noise_ts")
    if spec.design.point is not None:
        spec.design.point = _numbers("design.point", spec.design.point)
    rq = spec.requirements
    if rq.far_budget is not None and rq.far_per_hour is not None:
        raise SpecError("requirements", "give far_budget (per run) or far_per_hour, not both")
    try:
        _alarm_budget(spec)
    except ValueError as exc:
        raise SpecError("requirements.far_per_hour", f"gives no usable per-run budget ({exc})") from None
    if rq.deadline > a.end - a.onset + 1e-9:
        raise SpecError("requirements.deadline", f"must be <= the attack's duration attack.end - attack.onset "
                        f"(got {rq.deadline:g} > {a.end - a.onset:g} s)")
    if spec.mitigators and al.n_sigma == "budget":
        cal = spec.calibration
        budget = _alarm_budget(spec)
        if cal.n_runs * budget < 1 - 1e-12:
            raise SpecError("calibration.n_runs", f"{cal.n_runs} attack-free runs cannot calibrate the in-loop "
                            f"alarm to a false-alarm budget of {budget:.3g} (alarm.n_sigma = \"budget\"); need at "
                            f"least {math.ceil(1 / budget)}, or give alarm.n_sigma a number")
    if spec.detectors:
        cal = spec.calibration
        if cal.n_runs * cal.target_far < 1 - 1e-12:
            need = 1 / cal.target_far
            raise SpecError("calibration.n_runs", f"{cal.n_runs} attack-free runs cannot resolve "
                            f"target_far = {cal.target_far:g}; need at least "
                            f"{math.ceil(need) if need < 1e9 else format(need, '.3g')}")
    seq = spec.sequential
    if seq.stage_runs is not None and seq.max_runs is None:
        raise SpecError("sequential.stage_runs", "is given without sequential.max_runs (the cap on the runs the "
                        "stages add)")
    if seq.max_runs is not None:
        if seq.max_runs < spec.sim.n_runs:
            raise SpecError("sequential.max_runs", f"must be at least sim.n_runs, the first stage's runs (got "
                            f"{seq.max_runs} < {spec.sim.n_runs})")
        if not spec.detectors:
            raise SpecError("sequential.max_runs", "a sequential design adds runs until the detectors' verdicts "
                            "are decided: the study has no [[detectors]]")
    n = spec.noise
    if n.noise_std is not None and n.noise_power is not None:
        raise SpecError("noise", "give noise_std or noise_power, not both")
    if n.noise_power is not None and n.noise_ts is None:
        raise SpecError("noise.noise_ts", "is required with noise_power (sigma = sqrt(power / ts))")
