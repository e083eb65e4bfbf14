"""The closed loop, sample by sample (any component on numpy or its compiled kernels) or as one
compiled kernel when every component allows it, with disturbances on the true plant."""

from __future__ import annotations

import numpy as np

from ..compiled import TraceError, disturbed_loop, fallback_warning, plant_kernels
from ..components import ClosedLoop, Readback
from ..components.standard import (
    AlarmBlock,
    AttackBlock,
    ControllerBlock,
    DetectorBlock,
    ExtraSensor,
    OutputSensor,
    PlantBlock,
    RecoveryBlock,
    Saturation,
    _disturbed_rate,
    _publish,
)
from .records import (
    _RUN_ARRAYS,
)


def _open_loop(attack):
    """Whether ``attack``'s signal is known before the run: ``open_loop`` declared by its own class (a subclass may
    read ``y`` in its signal) and no write to the sensors."""
    return attack is not None and bool(type(attack).__dict__.get("open_loop")) and \
        "sensors" not in attack.resources().writes


def default_components(plant, controller, *, state, c0, Ts, noise=None, attack=None, ahead=None, detector=None,
                       extra=None, alarm=None, mitigator=None, applied=None, switches=None, components=(),
                       publish=True):
    """The loop of :func:`~rzda_compare.engine.simulate` as components, in output order: plant, output sensors,
    attack, controller, recovery, saturation, the plant input's readback, extra sensors, detector, alarm; then
    ``components`` inserted (:meth:`~rzda_compare.components.ClosedLoop.inserted`: a readback of the spec's
    replaces the exact one, an actuator's dynamics wraps ``u_p``).

    ``extra``: ``(requests, noise (N, B, q))`` of the detector's extra sensors, or ``None``."""
    parts = [PlantBlock(plant, state, applied=applied, switches=switches), OutputSensor(noise)]
    if attack is not None:
        parts.append(AttackBlock(attack, ahead))
    parts.append(ControllerBlock(controller, c0, Ts))
    if mitigator is not None:
        parts.append(RecoveryBlock(mitigator, detector=detector is not None, alarm=alarm))
    parts += [Saturation(plant), Readback()]
    if detector is not None:
        if extra is not None:
            parts.append(ExtraSensor(plant, *extra))
        parts.append(DetectorBlock(detector, extra=extra is not None, publish=publish))
        if alarm is not None:
            parts.append(AlarmBlock(alarm))
    loop = ClosedLoop(parts)
    for c in components:
        loop = loop.inserted(c)
    return loop


def _sample_loop(loop, ctx, r_all, keep):
    """Run the component list ``loop`` sample by sample (:meth:`~rzda_compare.components.ClosedLoop.run`);
    run-major records of :data:`~rzda_compare.engine.records.RECORDABLE` (what the loop does not write: zeros,
    the residual ``nan``) and the detector's published signals."""
    p, m = ctx.plant.n_outputs, ctx.plant.n_inputs
    missing = {"alpha": (m, 0.0), "beta": (p, 0.0), "z_r": (m, 0.0), "residual": (m, np.nan)}
    names = {"state"} | (set(keep) & set(_RUN_ARRAYS))
    readback = loop.writer("u_m")
    if readback is None or readback.identity():
        names.discard("u_m")  # the measured input is the applied one: not recorded twice
    rec = loop.run(ctx, r_all, [n for n in _RUN_ARRAYS if n in names], missing=missing)
    detector = next(iter(loop.find("detector")), None)
    out = {k: (np.swapaxes(rec[k], 0, 1) if k in rec else None) for k in _RUN_ARRAYS if k not in ("x", "z")}
    extra = {} if detector is None else {k: np.swapaxes(v, 0, 1) for k, v in detector.extra.items()}
    return out, extra


def _measured(plant, y, state, extra_req, extra_noise, k):
    """What the in-loop detector measures at sample ``k``: ``y`` ``(B, p)``, then the signals it asks for of the
    plant's ``state`` ``(B, n)`` with their noise (:meth:`~rzda_compare.detector.Detector.extra_measurements`)."""
    if not extra_req:
        return y
    sig = plant.signals(state)
    return np.concatenate([y, np.stack([sig[n] for n, _ in extra_req], axis=-1) + extra_noise[k]], axis=-1)


def _passive_detector(plant, detector, u_m, rec, extra_req, extra_noise, keep):
    """An in-loop detector that switches nothing (no mitigator, no alarm), after the loop ran whole: its
    :meth:`~rzda_compare.detector.Detector.update` on every sample in turn, with what the sample loop gives it
    (the measured input ``u_m`` and the measured ``y``, copies; the extra signals of the recorded state with their
    noise),
    and what it publishes (:meth:`~rzda_compare.detector.Detector.recorded`): the same calls on the same numbers,
    so the residuals and extras of :func:`_sample_loop`.  ``u_m`` and ``rec``'s ``y`` and ``state`` are
    run-major."""
    u_p, y, state = u_m, rec["y"], rec["state"]
    B, N = u_p.shape[:2]
    if not extra_req and np.isfinite(u_p).all() and np.isfinite(y).all():  # (else update says at which sample)
        whole = detector._run_published(np.array(u_p), np.array(y))  # the detector's own whole-record path
        if whole is not None:
            return whole[0], (whole[1] if "extra" in keep else {})
    res = np.full((N, B, detector.n_residuals_), np.nan)
    extra = {}
    for k in range(N):
        yk = _measured(plant, np.array(y[:, k]), np.ascontiguousarray(state[:, k]), extra_req, extra_noise, k)
        res[k] = detector.update(np.array(u_p[:, k]), yk)
        _publish(detector, extra, k, N, B, keep)
    return np.swapaxes(res, 0, 1), {k: np.swapaxes(v, 0, 1) for k, v in extra.items()}


def _whole_loop_kernels(plant, controller, attack, detector, mitigator, applied, backend, Ts):
    """The plant's compiled kernels when the whole loop can run compiled, else ``None``.

    That is: the compiled back end, a controller that ships its law's kernel (:meth:`Controller.law_kernel`),
    no in-loop detector, mitigator or disturbance, and no attack or an
    open-loop one (:attr:`Attack.open_loop`, set by the attack's own class: its signal is known in advance).
    """
    if backend != "compiled" or detector is not None or mitigator is not None or (applied is not None and
                                                                                  applied.plants):
        return None
    if controller.law_kernel(Ts) is None or plant.n_inputs != plant.n_outputs or (attack is not None and
                                                                            not _open_loop(attack)):
        return None
    kernels = plant_kernels(plant)
    if kernels is None or applied is None:
        return _with_law(kernels, controller.law_kernel(Ts), plant.name)
    m = plant.n_inputs
    nw = 0 if applied.w is None else applied.w.shape[-1]
    nd = 0 if applied.dx is None else applied.dx.shape[-1]

    def rate(s, v):
        return _disturbed_rate(plant, s, v[:m], v[m:m + nw] if nw else None, v[m + nw:] if nd else None)

    return _with_law(disturbed_loop(plant, rate, nw + nd, applied.gain is not None, key=(nw, nd, _disturbed_rate)),
                     controller.law_kernel(Ts), None)


def _with_law(kernels, law, what):
    """``kernels`` with their module for the controller's ``law`` built, or ``None`` (with a warning naming
    ``what``, unless ``None``) when it cannot be."""
    if kernels is None:
        return None
    try:
        kernels.module_for(law)
    except TraceError as exc:
        if what is not None:
            fallback_warning(what, str(exc))
        return None
    return kernels


def _whole_loop(kernels, plant, controller, attack, applied, r_all, t, s0, u0, c0, n_all, keep, Ts, h, n_sub, m):
    """The loop of :func:`_whole_loop_kernels` in one compiled call (``n_all``: time-major noise ``(N, B, p)``;
    ``applied``: disturbances without parameter changes, or ``None``); run-major records."""
    N, B = len(t), c0.shape[0]
    extra = {}
    if applied is not None:  # the gains and the further inputs time-major, (N, B, k)
        tm = lambda a: np.swapaxes(np.broadcast_to(a, (B,) + a.shape[-2:]), 0, 1)  # noqa: E731
        parts = [tm(a) for a in (applied.w, applied.dx) if a is not None]
        extra = {"gain": None if applied.gain is None else tm(applied.gain),
                 "inputs": np.concatenate(parts, axis=-1) if parts else None}
    uff = controller.u_ff_sequence(r_all)
    # open loop: the same signal for every run, whatever the loop does
    alpha = np.zeros((N, m)) if attack is None else np.ascontiguousarray(attack.open_loop_signal(t, r_all), float)
    law = controller.law_kernel(Ts)
    state, y, u_c, u_p = kernels.closed_loop_batch(np.tile(s0, (B, 1)), c0, r_all, uff, alpha, n_all, law, Ts, h,
                                                   n_sub, keep_uc="u_c" in keep, keep_up="u_p" in keep, **extra)
    rec = {"state": state, "y": y if "y" in keep else None, "u_c": u_c, "u_p": u_p,
           "alpha": np.broadcast_to(alpha, (B, N, m)).copy() if "alpha" in keep else None,
           "beta": np.zeros((B, N, plant.n_outputs)) if "beta" in keep else None,
           "z_r": np.zeros((B, N, m)) if "z_r" in keep else None,
           "residual": np.full((B, N, m), np.nan) if "residual" in keep else None,
           "alarm": np.zeros((B, N), dtype=bool) if "alarm" in keep else None}
    return rec, {}
