"""The closed loop of a validated case spec: every component is built here, in one place.

Nothing else in the package reads the component sections of a spec; the
runner, the scenario scoring and the detector reductions receive a
:class:`Loop`.
"""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np

from ..detector import DetectorSetup
from ..engine import MeasurementNoise, simulate
from ..metrics import AlarmRule, Evaluation, Metric, alarm_margin, calibrate_threshold
from ..references import Constant, Shifted, reference_for, reference_from_spec, step_times
from ..spec import FIXED_POLICIES, Spec, build, build_controller, build_plants, reference_table
from ..spec.components import fault_start
from ..spec.model import DisturbanceEntry
from ..verdict import Requirements
from .shared import remember_key, shared, simulation_spec

__all__ = ["Loop", "build_loop"]

#: Per process: the commissioned policy's baseline runs, by the spec of their design conditions.
_BASELINES: dict = {}
#: Per process: the in-loop alarm's calibrated ``n_sigma``, by the spec of its calibration runs.
_ALARMS: dict = {}
#: The in-loop alarm's ``n_sigma`` under ``"budget"`` when the calibration runs are all alike (no noise): the
#: paper's 5 standard deviations, or just above the attack-free runs' own peak deviation if that is larger.
NOISE_FREE_N_SIGMA = 5.0


@dataclass
class Loop:
    """The pieces of one case's closed loop, built from its validated spec.

    ``attack()``, ``in_loop_detector()``, ``mitigator(label)`` and
    ``detector(label)`` return fresh objects (each simulation resets its own).
    """

    spec: Spec
    plant: object
    nominal: object
    controller: object
    reference: object
    noise: MeasurementNoise
    alarm_rule: AlarmRule
    evaluation: Evaluation
    Ts: float
    n_sub: int
    horizon: float
    seed: int
    #: the true plant's initial state (``sim.x0``; ``None``: at rest at the reference's first value)
    x0: tuple | None = None

    @property
    def requirements(self) -> Requirements:
        """The study's operating requirements (``[requirements]``)."""
        return Requirements.from_spec(self.spec)

    @property
    def alarm(self) -> AlarmRule:
        """The in-loop alarm's rule; with ``alarm.n_sigma = "budget"`` its ``n_sigma`` is calibrated.

        Calibrated on ``calibration.n_runs`` attack-free runs with the in-loop detector (the
        calibration runs: at the case's conditions per case, at the design conditions under the
        commissioned policy, spread over the campaign's conditions under the campaign policy): the
        smallest ``n_sigma`` at which at most ``far_budget`` of them alarm
        (:func:`~rzda_compare.metrics.alarm_margin`), the rule every passive detector's threshold
        follows too.  When the calibration runs are all alike (a noise-free loop) there is no
        false-alarm rate to budget: :data:`NOISE_FREE_N_SIGMA`.  Computed once per process and
        calibration setup.
        """
        rule = self.alarm_rule
        if self.spec.alarm.n_sigma != "budget":
            return rule
        budget = self.requirements.far_budget
        drop = ("name", "description", "claims", "attack", "mitigators", "detectors", "requirements")
        key = json.dumps([{k: v for k, v in self.spec.model_dump().items() if k not in drop}, budget, self.Ts,
                          self.n_sub],
                         sort_keys=True, default=str)
        if key not in _ALARMS:
            n_cal = int(self.spec.calibration.n_runs)
            start = int(self.spec.sim.n_runs)
            trs = self.calibration_traces(np.arange(start, start + n_cal), detector=self.in_loop_detector(),
                                          record=("residual",))
            stats = self._alarm_stats()
            margins = np.concatenate([alarm_margin(tr.t, tr.residual, rule, stats) for tr in trs.values()])
            top = float(np.max(margins))
            if np.isfinite(top) and np.ptp(margins) <= 1e-9 * max(1.0, top):
                # a noise-free loop: every calibration run is the same run, there is no false-alarm rate to
                # budget and the quantile would sit on the attack-free run's own peak (round-off decides)
                n_sigma = max(NOISE_FREE_N_SIGMA, top * (1 + 1e-6))
            else:
                n_sigma = calibrate_threshold(margins, budget)
            if not np.isfinite(n_sigma):
                raise ValueError(f"alarm.n_sigma = \"budget\": the in-loop residual of more than {budget:g} of the "
                                 "attack-free calibration runs leaves alarm.floor on a channel whose commissioning "
                                 "standard deviation is 0; raise alarm.floor or give alarm.n_sigma a number")
            if len(_ALARMS) > 32:
                _ALARMS.clear()
            _ALARMS[key] = float(n_sigma)
        return AlarmRule(window=rule.window, n_sigma=_ALARMS[key], floor=rule.floor)

    @property
    def onset(self):
        return float(self.spec.attack.onset)

    @property
    def end(self):
        return float(self.spec.attack.end)

    @property
    def fault_start(self):
        """When the first fault of the evaluation runs begins [s] (``role = "fault"`` of ``[[disturbances]]``), or
        ``None`` without one: the attack-free runs' false-alarm window ends there, and an alarm after it detects
        the fault."""
        return fault_start(self.spec)

    def attack(self):
        return build("attack", self.spec.attack)

    def in_loop_detector(self):
        return build("detector", self.spec.detector)

    @property
    def mitigator_labels(self):
        return [m.label for m in self.spec.mitigators]

    def mitigator(self, label):
        entry = next(m for m in self.spec.mitigators if m.label == label)
        return build("mitigator", entry)

    @property
    def detector_entries(self):
        return self.spec.detectors

    def detector(self, entry):
        return build("detector", entry)

    def metrics(self):
        """``[(label, Metric)]`` of ``[[metrics]]`` that score the runs (a detector's are scored with its
        threshold, by the case's tables), built fresh."""
        built = [(entry.label, build("metric", entry)) for entry in self.spec.metrics]
        return [(label, m) for label, m in built if isinstance(m, Metric)]

    def components(self):
        """The loop components of ``[[components]]``, built fresh (a readback, an actuator's dynamics...), in every
        run of the case alike: attacked, attack-free and calibration runs."""
        return tuple(build("component", entry) for entry in self.spec.components)

    @property
    def design_point(self):
        """The design operating point: ``design.point``, or the reference at ``t = 0``."""
        return self.spec.design.point or [float(v) for v in self.reference(np.array([0.0]))[0]]

    @property
    def policy(self):
        """The calibration policy, ``"per_case"``, ``"commissioned"``, ``"campaign"`` or ``"rebaselined"`` (see
        :meth:`simulate`)."""
        return self.spec.calibration.policy

    @property
    def fixed(self):
        """True when the baseline and thresholds are fixed once at the design conditions (``commissioned``, and
        ``campaign``, whose thresholds also see the campaign's conditions)."""
        return self.policy in FIXED_POLICIES

    def set_point_changes(self):
        """When the operator changes the set-point [s]: the step times of the evaluation runs' reference whose
        pause (``calibration.pause``) reaches past commissioning (a reference of another kind changes none), where
        the ``rebaselined`` policy re-estimates the baseline (``()`` under another policy)."""
        if self.policy != "rebaselined":
            return ()
        t1, pause = float(self.evaluation.commissioning[1]), float(self.spec.calibration.pause)
        return tuple(t for t in step_times(self.reference) if t + pause > t1 + 1e-9)  # its pause reaches past t1

    def campaign_size(self):
        """Conditions of the commissioning campaign: the quiet design conditions and ``calibration.campaign``."""
        return 1 + len(self.spec.calibration.campaign) if self.policy == "campaign" else 1

    def calibration_reference(self, condition=0):
        """The reference of the calibration runs of campaign ``condition`` under a fixed policy: the design point's
        (condition 0), or the design point plus the campaign entry's reference, a change from it, when it gives
        one (``levels = [0, 1]``: a step of one output unit up from the design point)."""
        if condition:
            table = self.spec.calibration.campaign[condition - 1]["reference"]
            if table is not None:
                n = self.plant.n_outputs
                return reference_for(Shifted(self.design_point, reference_for(reference_from_spec(table), n)), n)
        return self.design_reference()

    def calibration_traces(self, run_ids, *, record=None, detector=None):
        """The attack-free calibration runs ``run_ids``: ``{"calibration": trace}``, or under the campaign policy
        one trace per campaign condition, ``{"calibration@j": trace}`` (run ``i`` runs condition ``i mod k``)."""
        k = self.campaign_size()
        if k == 1:
            return {"calibration": self.simulate(run_ids, part="calibration", record=record, detector=detector)}
        run_ids = np.asarray(run_ids)
        return {f"calibration@{j}": self.simulate(run_ids[run_ids % k == j], part="calibration", condition=j,
                                                  record=record, detector=detector)
                for j in range(k) if np.any(run_ids % k == j)}

    def design_reference(self):
        """A constant reference at the design point (the commissioned policy's calibration runs)."""
        return reference_for(Constant(list(self.design_point)), self.plant.n_outputs)

    def detector_setup(self, n_runs, *, reference=None, measured=(), commissioning=None):
        """What a passive detector knows: the nominal model, the controller, the design point, ``Ts``."""
        return DetectorSetup(model=self.nominal, controller=self.controller, x_design=tuple(self.design_point),
                             Ts=self.Ts, n_sub=self.n_sub, n_runs=n_runs,
                             reference=self.reference if reference is None else reference, measured=measured,
                             commissioning=commissioning, backend=self.backend)

    def baseline_run_ids(self):
        """Run ids of the commissioned policy's baseline runs: after the evaluation and calibration runs."""
        start = int(self.spec.sim.n_runs) + int(self.spec.calibration.n_runs)
        return np.arange(start, start + int(self.spec.calibration.baseline_runs))

    def baseline_trace(self, *, in_loop=False, n_runs=None):
        """Attack-free runs at the design conditions that fix the commissioned baseline (cached per process).

        With ``in_loop`` they carry the in-loop detector's residual (the
        in-loop alarm's baseline).  Every task of a case, and every case that
        shares the design conditions, computes the same runs, so the baseline
        is the same whatever the blocks run on.
        """
        drop = ("name", "description", "claims", "attack", "mitigators")
        if self.fixed:  # the design conditions do not depend on the case's reference
            drop += ("reference",)
        spec = {k: v for k, v in self.spec.model_dump().items() if k not in drop}
        spec["calibration"] = {k: v for k, v in spec["calibration"].items() if k not in ("campaign", "policy")}
        spec["fixed"] = self.fixed
        spec["disturbances"] = [d.model_dump() for d in self.spec.disturbances
                                if d.during == "all" and not self.fixed]
        ids = self.baseline_run_ids()[:n_runs]
        key = json.dumps([spec, self.design_point, self.Ts, self.n_sub, in_loop, ids.tolist()], sort_keys=True,
                         default=str)
        if key not in _BASELINES:
            if len(_BASELINES) > 8:
                _BASELINES.clear()
            # what the baseline is read for: the detectors' inputs (the plant's signals derive from the state,
            # always kept) and the in-loop residual
            _BASELINES[key] = self.simulate(ids, part="calibration",
                                            record=("y", "u_p", "u_m") + (("residual",) if in_loop else ()),
                                            detector=self.in_loop_detector() if in_loop else None)
        return _BASELINES[key]

    def commissioning_record(self):
        """An attack-free record ``{"t", "u_p", "y"}`` for detectors that learn from data (``needs_commissioning``).

        The first baseline run (:meth:`baseline_run_ids`), simulated as a
        calibration run: at the case's conditions per case, at the design
        conditions under the commissioned policy; never an evaluation run.
        Only its commissioning window (``evaluation.commissioning``) is
        given: what the loop did before monitoring starts, not the
        legitimate changes a case makes after it.
        """
        tr = self.baseline_trace(n_runs=None if self.fixed else 1)
        t0, t1 = self.evaluation.commissioning
        sel = (tr.t >= t0 - 1e-9) & (tr.t <= t1 + 1e-9)
        return {"t": tr.t[sel], "u_p": tr.measured_input[0, sel], "y": tr.y[0, sel]}

    def _alarm_stats(self):
        """The in-loop alarm's fixed ``(mean, std)`` under the commissioned policy (``None`` per case)."""
        if not self.fixed:
            return None
        tr = self.baseline_trace(in_loop=True)
        w = self.alarm_rule.window
        sel = (tr.t >= w[0] - 1e-9) & (tr.t < w[1] - 1e-9)
        seg = tr.residual[:, sel, :].reshape(-1, tr.residual.shape[2])
        return seg.mean(axis=0), seg.std(axis=0)

    def alarm_baseline(self):
        """The in-loop alarm's fixed ``(mean, threshold)`` under the commissioned policy (``None`` per case)."""
        stats = self._alarm_stats()
        if stats is None:
            return None
        rule = self.alarm
        return stats[0], np.maximum(rule.n_sigma * stats[1], rule.floor)

    def disturbances(self, part="evaluation", condition=0):
        """Fresh disturbances present in the runs of ``part`` (``"calibration"`` or ``"evaluation"``).

        Calibration runs get those with ``during = "all"`` per case, and none
        under a fixed policy (the design conditions are the plant before it
        moved) but those of campaign ``condition``.
        """
        if part == "calibration" and self.fixed:
            entries = self.spec.calibration.campaign[condition - 1]["disturbances"] if condition else []
            return [build("disturbance", DisturbanceEntry(**d)) for d in entries]
        return [build("disturbance", d) for d in self.spec.disturbances
                if part == "evaluation" or d.during == "all"]

    @property
    def backend(self):
        """``sim.backend``: ``"compiled"`` or ``"numpy"``."""
        return self.spec.sim.backend

    def simulate(self, run_ids, *, attack=False, detector=None, mitigator=None, part="evaluation", record=None,
                 condition=0):
        """One batch of runs of this loop (the noise of run ``i`` is the same whatever else is simulated).

        ``part="calibration"`` simulates attack-free calibration runs: per
        case with the disturbances present ``during = "all"`` runs; under the
        ``commissioned`` policy at the design conditions (a constant
        reference at the design point, no disturbance) instead of the case's,
        and under the ``campaign`` policy at campaign ``condition`` (0: the
        design conditions; see :meth:`calibration_traces`).
        Under that policy the in-loop alarm that switches a mitigator uses the
        fixed baseline of :meth:`alarm_baseline` instead of each run's own.
        ``record`` names the run arrays to keep (:func:`~rzda_compare.engine.simulate`; default all).
        ``attack`` is ``True`` for the case's attack, or an :class:`~rzda_compare.attacks.Attack` to run instead
        (:mod:`rzda_compare.detector_aware`).
        """

        key = self.simulation_key(run_ids, attack=attack, part=part, condition=condition, record=record,
                                  detector=detector, mitigator=mitigator)
        work = shared() if key is not None else None
        if work is not None and ("trace", key) in work:
            return work[("trace", key)]
        tr = self._simulate(run_ids, attack=attack, detector=detector, mitigator=mitigator, part=part, record=record,
                            condition=condition)
        if key is not None:
            remember_key(tr, key)
            if work is not None:
                work[("trace", key)] = tr  # the detectors' contract: they do not write to their inputs
        return tr

    def simulation_key(self, run_ids, *, attack=False, part="evaluation", condition=0, record=None, detector=None,
                       mitigator=None):
        """A string naming what :meth:`simulate` computes for these arguments, or ``None`` when it is not named
        (an in-loop detector or mitigator, an attack object): :func:`simulation_spec` of the part, the attack
        when there is one, the campaign condition, the run ids and the recorded arrays."""
        from ..attacks import Attack

        if detector is not None or mitigator is not None or isinstance(attack, Attack):
            return None
        d = simulation_spec(self.spec, part, condition)
        if not attack:
            d.pop("attack")
        return json.dumps([d, part, bool(attack), self.Ts, self.n_sub, [int(i) for i in np.asarray(run_ids).ravel()],
                           None if record is None else sorted(record)], sort_keys=True, default=str)

    def _simulate(self, run_ids, *, attack, detector, mitigator, part, record, condition):
        from ..attacks import Attack

        reference = self.reference
        if part == "calibration" and self.fixed:
            reference = self.calibration_reference(condition)
        attacker = attack if isinstance(attack, Attack) else (self.attack() if attack else None)
        # an attacker with full model knowledge (its resources) is computed from the true plant
        attack_model = self.plant if attacker is not None and attacker.resources().model == "true" else None
        tr = simulate(self.plant, self.controller, reference, horizon=self.horizon, Ts=self.Ts,
                        n_sub=self.n_sub, noise=self.noise, seed=self.seed, run_ids=run_ids,
                        detector_model=self.nominal, attack=attacker, attack_model=attack_model,
                        detector=detector, mitigator=mitigator, alarm=self.alarm if mitigator is not None else None,
                        alarm_baseline=self.alarm_baseline() if mitigator is not None else None,
                        disturbances=self.disturbances(part, condition), backend=self.backend, record=record,
                        components=self.components(),
                        x0=None if self.x0 is None else np.asarray(self.x0, float))
        _check_finite_state(tr, self.plant, self.Ts, self.n_sub)
        return tr


def _check_finite_state(tr, plant, Ts, n_sub):
    """The plant's own divergence said as the plant's (before any detector reads its non-finite outputs)."""
    state = getattr(tr, "state", None)
    if state is None or np.isfinite(state).all():
        return
    bad = ~np.isfinite(state).all(axis=2)  # (B, N)
    b = int(np.argmax(bad.any(axis=1)))
    k = int(np.argmax(bad[b]))
    last = state[b, max(k - 1, 0)]
    raise ValueError(f"{type(plant).__name__}: its state is not finite from sample {k} (t = {k * Ts:g} s, run "
                     f"{int(tr.run_ids[b]) if tr.run_ids is not None else b}; the state before: "
                     f"{np.array2string(last, precision=4)}): its integration diverged; raise sim.n_sub "
                     f"({n_sub} RK4 step(s) per sample now) or lower sim.Ts ({Ts:g} s now)")


def _noise(spec):
    n = spec.noise
    if n.noise_power is not None:
        return MeasurementNoise(power=float(n.noise_power), ts=float(n.noise_ts))
    return MeasurementNoise(std=float(n.noise_std or 0.0), ts=n.noise_ts)


def build_loop(spec, *, Ts=None, n_sub=None) -> Loop:
    """The :class:`Loop` of a validated (unswept) spec; ``Ts`` and ``n_sub`` override the spec's."""
    sim = spec.sim
    plant, nominal = build_plants(spec)
    a = spec.alarm
    e = spec.evaluation
    n_sigma = 0.0 if a.n_sigma == "budget" else float(a.n_sigma)  # "budget": calibrated by Loop.alarm
    return Loop(spec=spec, plant=plant, nominal=nominal, controller=build_controller(spec, nominal),
                reference=reference_for(reference_from_spec(reference_table(spec)), plant.n_outputs),
                noise=_noise(spec),
                alarm_rule=AlarmRule(window=tuple(a.window), n_sigma=n_sigma, floor=float(a.floor)),
                evaluation=Evaluation(statistic=e.statistic, window=float(e.window), drift=float(e.drift),
                                      commissioning=tuple(e.commissioning)),
                Ts=float(sim.Ts if Ts is None else Ts), n_sub=int(sim.n_sub if n_sub is None else n_sub),
                horizon=float(sim.horizon), seed=int(sim.seed),
                x0=None if sim.x0 is None else tuple(float(v) for v in sim.x0))


def __getattr__(name):
    """What the tasks share, which moved to :mod:`rzda_compare.study.shared`, for one release with a
    :class:`DeprecationWarning`."""
    if name in ("simulation_spec", "shared_work", "trace_key"):
        import warnings

        warnings.warn(f"rzda_compare.study.loop.{name} moved to rzda_compare.study.shared.{name}; this name goes "
                      "in the next release", DeprecationWarning, stacklevel=2)
        from . import shared as moved

        return getattr(moved, name)
    raise AttributeError(f"module 'rzda_compare.study.loop' has no attribute {name!r}")
