""":func:`simulate`: the checked entry point that builds the loop's state and runs it."""

from __future__ import annotations

import math

import numpy as np

from ..attacks import Attack, AttackSetup
from ..compiled import DEFAULT_BACKEND, check_backend
from ..components import LoopComponent, LoopContext, Readback
from ..control import Controller
from ..detector import Detector, DetectorSetup
from ..metrics import AlarmRule, CommissionedAlarm
from ..mitigation import Mitigator, MitigatorSetup
from ..plant import Plant
from ..references import reference_for
from .loop import (
    _compiled_loop,
    _open_loop,
    _passive_detector,
    _sample_loop,
    default_components,
)
from .records import (
    DEFAULT_N_SUB,
    DEFAULT_TS,
    RECORDABLE,
    Derived,
    MeasurementNoise,
    Trace,
)


def simulate(plant: Plant, controller: Controller, reference, *, horizon=None,
             Ts=DEFAULT_TS, n_sub=DEFAULT_N_SUB, attack: Attack | None = None,
             detector: Detector | None = None, alarm: AlarmRule | None = None,
             mitigator: Mitigator | None = None, noise: MeasurementNoise | None = None,
             seed=0, n_runs=1, run_ids=None, x0=None, detector_model: Plant | None = None,
             attack_model: Plant | None = None, disturbances=(), alarm_baseline=None, backend=DEFAULT_BACKEND,
             record=None, components=()):
    """Simulate ``n_runs`` runs of the sampled-data loop; returns a :class:`Trace`.

    Parameters
    ----------
    plant : Plant
        The true plant.
    controller : Controller
        The loop's controller.
    reference : callable
        ``reference(t) -> (N, p)`` output set-points (see :mod:`rzda_compare.references`).
    horizon : float, optional
        Simulated time [s]; samples at ``0, Ts, ..., horizon``.  Default: the plant's
        ``study_defaults["sim.horizon"]``.
    Ts : float
        Sample period [s] of controller, attack, detector and recovery.
    n_sub : int
        RK4 sub-steps per sample for the plant (and the model-based blocks).
    attack : Attack, optional
        Reset here with ``attack_model``.  An open-loop attack (:attr:`Attack.open_loop`) on the
        compiled whole-loop path is run once, for one run, ahead of the loop (its signal is the same
        for every run); it is then left reset for one run.
    detector : Detector, optional
        The in-loop detector whose residual is recorded and drives the
        alarm; it is reset here with the ``detector_model`` (nominal).
    alarm : AlarmRule, optional
        Alarm rule that switches the mitigator on (needs ``detector``).
    mitigator : Mitigator, optional
        Recovery; its correction is subtracted from the plant input from the
        next sample on (switched on per run by the alarm, at onset, or always).
    noise : MeasurementNoise, optional
    seed : int
        Seed of the noise streams.
    n_runs : int
        Batch size ``B`` (ignored when ``run_ids`` is given).
    run_ids : sequence of int, optional
        Which runs of the seed to simulate (default ``range(n_runs)``).
    x0 : None or array (n,)
        Initial plant state (the plant's coordinates); ``None`` starts the
        loop at rest at ``r(0)`` (plant at its steady state, integrator
        holding the steady input).
    detector_model : Plant, optional
        The defender's nominal model (default: the controller's model).
    attack_model : Plant, optional
        The attacker's model (default: the defender's nominal model).
    alarm_baseline : (array, array), optional
        A fixed ``(mean, threshold)`` per residual channel for the alarm
        instead of each run's own commissioning window (a commissioned alarm).
    disturbances : sequence of Disturbance
        Legitimate variation on the true plant (:mod:`rzda_compare.disturbances`),
        unknown to every other block.  ``u_p`` is recorded as commanded; an
        actuator drift changes what the plant receives.  When one changes the
        plant's parameters, the recorded state stays in ``plant``'s coordinates.
    record : iterable of str, optional
        Which run arrays to keep, among :data:`RECORDABLE` (default: all).
        The plant state is always kept (the true outputs, zero coordinates,
        signals and events derive from it); an array not kept is ``None``
        in the trace.  A study records what its reductions read.
    components : sequence of LoopComponent
        Further parts of the loop (:mod:`rzda_compare.components`), inserted into the default one
        (:func:`~rzda_compare.engine.loop.default_components`): a
        :class:`~rzda_compare.components.Readback` replaces the exact readback of the plant input, an
        :class:`~rzda_compare.components.ActuatorLag` wraps the applied input.
    backend : {"compiled", "numpy"}
        ``"compiled"`` (default) integrates the plant, the attacker's and the
        detectors' models with kernels compiled from their numpy code
        (:mod:`rzda_compare.compiled`); ``"numpy"`` is the reference path.
        The two agree to round-off (tested); what cannot be compiled runs on
        numpy with a :class:`~rzda_compare.compiled.CompiledFallbackWarning`.

    Returns
    -------
    Trace
    """
    if not isinstance(plant, Plant):
        raise TypeError(f"plant must be a Plant (got {type(plant).__name__})")
    if not (isinstance(Ts, (int, float)) and Ts > 0 and math.isfinite(Ts)):
        raise ValueError(f"Ts must be a finite number > 0 (got {Ts!r})")
    if not (isinstance(n_sub, int) and n_sub >= 1):
        raise ValueError(f"n_sub must be an integer >= 1 (got {n_sub!r})")
    if horizon is None:
        horizon = float(type(plant).study_default("sim.horizon", "simulate(horizon=...)"))
    if not horizon > 0:
        raise ValueError(f"horizon must be > 0 (got {horizon!r})")
    if mitigator is not None and getattr(mitigator, "switch", "alarm") == "alarm" and (detector is None or
                                                                                     alarm is None):
        raise ValueError("a mitigator with switch='alarm' needs an in-loop detector and an alarm rule")
    check_backend(backend)
    spoofed = attack is not None and "readback" in attack.resources().writes  # the readback rewritten after the loop
    if spoofed and detector is not None:
        raise ValueError(f"attack: {type(attack).__name__} writes the readback after the loop, which an in-loop "
                         "detector reads inside it; run the detectors on the trace")
    components = tuple(components)
    for comp in components:  # before any part is reset
        if not isinstance(comp, LoopComponent):
            raise TypeError(f"components: {type(comp).__name__} is not a LoopComponent")
    keep = set(RECORDABLE if record is None else record) - {"state"}  # the state is always kept
    if not keep <= set(RECORDABLE):
        raise ValueError(f"record: unknown array(s) {sorted(keep - set(RECORDABLE))} (known: {', '.join(RECORDABLE)})")
    asked = set(keep)
    if spoofed:  # the readback is rewritten from the applied input and the controller's command
        keep |= {"u_p", "u_c"}
    p, m = plant.n_outputs, plant.n_inputs
    run_ids = np.arange(n_runs) if run_ids is None else np.asarray(run_ids, dtype=int)
    B = len(run_ids)
    N = int(round(horizon / Ts)) + 1
    t = np.arange(N) * Ts
    reference = reference_for(reference, p)  # one value for every output, unless given per output
    r_all = np.asarray(reference(t), float)
    if r_all.shape != (N, p):
        raise ValueError(f"reference(t) must return shape ({N}, {p}) for {plant.name} (got {r_all.shape})")
    lo, hi = plant.y_min, plant.y_max
    bad = ~((r_all > lo) & (r_all <= hi))
    if bad.any():
        k, j = np.argwhere(bad)[0]
        o = plant.outputs[j]
        raise ValueError(f"reference: {o.name} must lie in ({lo[j]:g}, {hi[j]:g}] {o.unit} for {plant.name} "
                         f"(got {r_all[k, j]:g} at t = {t[k]:g} s)")
    noise = noise or MeasurementNoise()
    n_all = noise.sample(t, seed, run_ids, p, time_major=True) if noise.sigma > 0 else None  # (N, B, p)

    # initial state: loop at rest at r(0)
    r0 = r_all[0]
    if x0 is None:
        s0, u0 = plant.steady_state(r0)
    else:
        s0 = np.asarray(x0, float)
        u0 = controller.u_ff(r0)
    state = np.tile(s0, (B, 1))
    c = np.tile(controller.initial_state_at(u0, r0, float(Ts)), (B, 1))

    dmodel = detector_model or controller.model
    extra_req, extra_noise, switches = (), None, {}
    if detector is not None:
        extra_req = detector.extra_measurements(dmodel)
        detector.reset(DetectorSetup(model=dmodel, controller=controller, Ts=float(Ts), n_runs=B,
                                     n_sub=n_sub, x_design=tuple(r0), measured=tuple(n for n, _ in extra_req),
                                     backend=backend),
                       seed=seed)
        if extra_req:  # the noise of the extra sensors, drawn once (the signals are added sample by sample)
            from ..detector import measure_signals

            zero = {name: np.zeros((B, N)) for name, _ in extra_req}
            extra_noise = np.ascontiguousarray(np.swapaxes(measure_signals(zero, extra_req, seed, run_ids), 0, 1))
    cal = (CommissionedAlarm(alarm, B, detector.n_residuals_, baseline=alarm_baseline)
           if (alarm is not None and detector is not None) else None)
    if attack is not None:
        res = attack.resources()
        both = res.model == "both"  # the printed robust ZDA reads the true plant beside its model
        law = bool({"controller", "detector"} & set(res.knows))
        attack.reset(AttackSetup(model=attack_model or dmodel, Ts=float(Ts), n_runs=B, n_sub=n_sub, backend=backend,
                                 plant=plant if both else None, controller=controller if law else None,
                                 reference=reference if "reference" in res.reads else None), seed=seed)
    if mitigator is not None:
        mitigator.reset(MitigatorSetup(model=dmodel, controller=controller, Ts=float(Ts), n_runs=B, n_sub=n_sub,
                                       reference=reference, onset=None if attack is None else attack.onset,
                                       backend=backend),
                        seed=seed)
    applied = None
    if disturbances:
        from ..disturbances import DisturbanceSetup, combine_effects

        effects = [d.reset(DisturbanceSetup(plant=plant, t=t, run_ids=tuple(int(i) for i in run_ids), seed=seed,
                                            position=j)) for j, d in enumerate(disturbances)]
        applied = combine_effects(plant, t, effects)
        switches = dict(applied.plants)
        if applied.dy is not None:  # a drifting sensor: its offset joins the measurement noise, (N, B, p)
            drift = np.ascontiguousarray(np.swapaxes(applied.dy, 0, 1))
            n_all = drift if n_all is None else n_all + drift
            applied.dy = None
        if applied.empty:  # every disturbance is of size zero: the undisturbed loop, on the undisturbed path
            applied = None

    ctx = LoopContext(plant=plant, t=t, Ts=float(Ts), n_sub=n_sub, seed=seed, run_ids=run_ids, backend=backend,
                      r=r_all)
    ahead = ahead_beta = None
    if backend == "compiled" and hasattr(attack, "run_signals"):  # signals given per run: read per run in the loop
        ahead, ahead_beta = attack.run_signals(t)
    elif backend == "compiled" and _open_loop(attack):  # its whole signal in one compiled call
        ahead = np.broadcast_to(np.asarray(attack.open_loop_signal(t, r_all), float)[:, None], (N, B, m))
    parts = dict(state=state, c0=c, Ts=float(Ts), noise=n_all, attack=attack, ahead=ahead, ahead_beta=ahead_beta,
                 alarm=cal,
                 mitigator=mitigator, applied=applied, switches=switches, publish="extra" in keep)
    # an in-loop detector that switches nothing, and the package's readback (it only measures the applied input),
    # leave the loop as it is: the loop may run as one compiled function, then they run on its records
    passive = detector is not None and mitigator is None and cal is None
    readback = next((comp for comp in reversed(components) if isinstance(comp, Readback)), None)  # the last one
    measured = readback is not None and not readback.identity()
    inner = tuple(comp for comp in components if not isinstance(comp, Readback))
    out = None
    if backend == "compiled" and not (measured and any("u_m" in tuple(comp.reads) + tuple(comp.observes) +
                                                        tuple(comp.wraps) for comp in inner)):
        need = ({"y", "u_p"} if passive else set()) | ({"u_p"} if measured else set())
        loop = default_components(plant, controller, detector=None if passive else detector,
                                  extra=(extra_req, extra_noise) if extra_req and not passive else None,
                                  components=inner, **parts)
        out = _compiled_loop(loop, ctx, r_all, keep | need)
    if out is not None:
        rec, extra = out
        if measured:
            readback.start(ctx)
            rec["u_m"] = readback.whole({"u_p": rec["u_p"]})["u_m"]
        if passive:
            res, extra = _passive_detector(plant, detector, rec["u_m"] if measured else rec["u_p"], rec, extra_req,
                                           extra_noise, keep)
            rec["residual"] = res if "residual" in keep else None
        rec.update({k: None for k in ("y", "u_p", "u_m") if k not in keep and k in rec})
    else:  # sample by sample: each component on numpy or with its own compiled step
        loop = default_components(plant, controller, detector=detector,
                                  extra=(extra_req, extra_noise) if extra_req else None, components=components,
                                  **parts)
        rec, extra = _sample_loop(loop, ctx, r_all, keep)
    if spoofed:
        base = rec.get("u_m")
        rec["u_m"] = attack.readback_view(t, rec["u_p"] if base is None else base, rec["u_p"], rec["u_c"])
        rec.update({k: None for k in ("u_p", "u_c") if k not in asked and k in rec})
    st = rec["state"]
    signals = Derived(plant.signals, st)  # computed when read: a detection study reads neither these nor the events
    info = {"Ts": float(Ts), "n_sub": n_sub, "seed": seed, "plant": repr(plant),
            "attack": repr(attack), "mitigator": repr(mitigator), "detector": repr(detector)}
    if mitigator is not None:
        info.update(mitigator.run_info())
    if cal is not None and cal.mean is not None:
        info["baseline_mean"] = cal.mean.copy()
        info["baseline_thr"] = cal.thr.copy()
    names = {"states": [s.name for s in plant.states], "inputs": [s.name for s in plant.inputs],
             "outputs": [s.name for s in plant.outputs], "signals": [s.name for s in plant.signal_list()],
             "zero": [s.name for s in plant.zero_signals()]}
    units = {s.name: s.unit for s in plant.states + plant.inputs + plant.outputs + tuple(plant.signal_list())
             + tuple(plant.zero_signals())}
    return Trace(t=t, r=r_all, x=plant.output(st), z=plant.zero_coordinates(st), run_ids=run_ids,
                 signals=signals, extra=extra, events=Derived(plant.events, t, signals), names=names, units=units,
                 info=info, **rec)
