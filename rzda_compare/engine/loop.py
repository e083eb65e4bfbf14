"""The closed loop, sample by sample (any component on numpy or its compiled kernels) or as one
compiled kernel when every component allows it, with disturbances on the true plant."""

from __future__ import annotations

import numpy as np

from ..components import ClosedLoop, Readback, compile_loop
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


def default_components(plant, controller, *, state, c0, Ts, noise=None, attack=None, ahead=None, ahead_beta=None,
                       detector=None,
                       extra=None, alarm=None, mitigator=None, applied=None, switches=None, components=(),
                       publish=True):
    """The loop of :func:`~rzda_compare.engine.simulate` as components, in output order: plant, output sensors,
    attack, controller, recovery, saturation, the plant input's readback, extra sensors, detector, alarm; then
    ``components`` inserted (:meth:`~rzda_compare.components.ClosedLoop.inserted`: a readback of the spec's
    replaces the exact one, an actuator's dynamics wraps ``u_p``).

    ``extra``: ``(requests, noise (N, B, q))`` of the detector's extra sensors, or ``None``."""
    parts = [PlantBlock(plant, state, applied=applied, switches=switches), OutputSensor(noise)]
    if attack is not None:
        parts.append(AttackBlock(attack, ahead, ahead_beta))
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


def _compiled_loop(loop, ctx, r_all, keep):
    """:func:`_sample_loop`'s records from the component list compiled as one function
    (:func:`~rzda_compare.components.compile_loop`), or ``None`` when a component ships no kernel."""
    p, m = ctx.plant.n_outputs, ctx.plant.n_inputs
    names = {"state"} | (set(keep) & set(_RUN_ARRAYS))
    readback = loop.writer("u_m")
    if readback is None or readback.identity():
        names.discard("u_m")
    rec = compile_loop(loop, ctx, r_all, [n for n in _RUN_ARRAYS if n in names])
    if rec is None:
        return None
    B, N = ctx.n_runs, ctx.n_samples
    fill = {"alpha": (m, 0.0), "beta": (p, 0.0), "z_r": (m, 0.0), "residual": (m, np.nan)}
    out = {}
    for k in _RUN_ARRAYS:
        if k in ("x", "z"):
            continue
        if k in rec:
            out[k] = rec[k]
        elif k in names and k == "alarm":
            out[k] = np.zeros((B, N), dtype=bool)
        elif k in names and k in fill:
            out[k] = np.full((B, N, fill[k][0]), fill[k][1])
        else:
            out[k] = None
    return out, {}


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


