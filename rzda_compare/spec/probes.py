"""The physics a spec is checked against before anything runs: the loop stabilises the true plant at the
reference's start, and every detector runs on a short attack-free record of it."""

from __future__ import annotations

import json

from ..registry import resolve
from .components import build, reference_table
from .schema import SpecError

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

    from ..detector import DetectorSetup

    design = spec.design.point or [float(v) for v in ref(np.array([0.0]))[0]]
    entries = [("detector", spec.detector)] * (spec.detector is not None) + [(f"detectors[{i}]", d) for i,
                                                                             d in enumerate(spec.detectors)]
    loop_key = json.dumps([spec.plant.model_dump(), spec.controller.model_dump(), design, spec.sim.Ts,
                           reference_table(spec)],
                          sort_keys=True, default=str)
    for path, entry in entries:
        cls = resolve("detector", entry.kind)
        key = (loop_key, json.dumps(entry.model_dump(), sort_keys=True, default=str))
        if key in _PROBED:
            msg = _PROBED[key]
        else:
            msg = None
            try:
                det = build("detector", entry)
                reason = det.skip(nominal)
                if reason and path == "detector":  # the in-loop detector switches the recovery: it must run
                    raise ValueError(f"cannot run on {nominal.name}: {reason}")
                if reason:  # a compared detector that cannot run here is a skipped row, not a refused spec
                    _PROBED[key] = None
                    continue
                extra = det.extra_measurements(nominal)
                y0 = np.asarray(design, float)
                x0, u0 = true.steady_state(y0)
                record = None
                if getattr(det, "needs_commissioning", False):
                    rng = np.random.default_rng(0)
                    n = _PROBE_RECORD
                    record = {"t": np.arange(n) * float(spec.sim.Ts),
                              "u_p": u0 + 1e-3 * (1 + np.abs(u0)) * rng.standard_normal((n, u0.size)),
                              "y": y0 + 1e-3 * (1 + np.abs(y0)) * rng.standard_normal((n, y0.size))}
                setup = DetectorSetup(model=nominal, controller=controller, x_design=tuple(design),
                                      Ts=float(spec.sim.Ts), n_sub=1, n_runs=_PROBE_RUNS, reference=ref,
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
            raise SpecError(path, f"{entry.kind} fails on a short attack-free record before the study runs "
                            f"({msg})")


def _probe_attack(spec, true, nominal, controller=None, ref=None):
    """Build and reset the attack as a run would, before the study runs: parameter values an attack checks only
    in ``reset`` (a filter's coefficients, time constants that overflow its model) are refused here, naming the
    section, instead of failing every case after the simulation started.  Cached per plant and attack."""
    from ..attacks import AttackSetup

    key = json.dumps(["attack", spec.plant.model_dump(), spec.attack.model_dump(), spec.controller.model_dump(),
                      spec.sim.Ts, spec.sim.n_sub],
                     sort_keys=True, default=str)
    if key not in _PROBED:
        msg = None
        try:
            attack = build("attack", spec.attack)
            res = attack.resources()
            knows = res.model
            model = true if knows == "true" else nominal
            law = bool({"controller", "detector"} & set(res.knows))
            attack.reset(AttackSetup(model=model, Ts=float(spec.sim.Ts), n_runs=1, n_sub=int(spec.sim.n_sub),
                                     backend="numpy", plant=true if knows == "both" else None,
                                     controller=controller if law else None,
                                     reference=ref if "reference" in res.reads else None), seed=0)
        except Exception as exc:  # noqa: BLE001 - whatever a user's attack raises is the message
            msg = f"{type(exc).__name__}: {exc}"
        _PROBED[key] = msg
    msg = _PROBED[key]
    if msg:
        import re

        cls = resolve("attack", spec.attack.kind)
        m = re.match(r"\w+: attack\.(\w+)", msg)
        path = f"attack.{m.group(1)}" if m and m.group(1) in cls.declared_parameters() else "attack"
        raise SpecError(path, f"{spec.attack.kind} cannot be set up before the study runs ({msg})")


def _check_stability(plant, controller, y):
    import numpy as np

    from ..control import PIController, closed_loop_poles

    if controller.state_space() is None:  # a nonlinear law: no linearised loop to check
        return
    key = (repr(plant.params) if hasattr(plant, "params") else repr(plant), repr(controller), tuple(np.ravel(y)))
    worst = _STABILITY.get(key)
    if worst is None:
        with np.errstate(all="ignore"):  # a non-finite linearisation is the error below
            try:
                worst = float(closed_loop_poles(plant, controller, y).real.max())
            except (np.linalg.LinAlgError, ValueError, ArithmeticError) as exc:
                raise SpecError("plant.true", f"the linearised loop of {plant.name} at y* = {np.ravel(y).tolist()} "
                                f"cannot be computed ({exc}): a parameter of the plant is out of any physical "
                                "range (a zero area, an infinite gain)") from None
        _STABILITY[key] = worst
    if worst >= 0:
        if isinstance(controller, PIController):
            raise SpecError("controller", f"does not stabilise the linearised loop of {plant.name} at y* = "
                            f"{np.ravel(y).tolist()}: closed-loop pole at {worst:+.4g} 1/s (gains kp = "
                            f"{list(controller.kp)}, ki = {list(controller.ki)}); give controller.kp and "
                            "controller.ki for this plant")
        raise SpecError("controller", f"does not stabilise the linearised loop of {plant.name} at y* = "
                        f"{np.ravel(y).tolist()}: closed-loop pole at {worst:+.4g} 1/s ({controller!r})")


_STABILITY: dict = {}
