"""The closed loop, sample by sample (any component on numpy or its compiled kernels) or as one
compiled kernel when every component allows it, with disturbances on the true plant."""

from __future__ import annotations

import numpy as np

from ..attacks import rk4_autonomous
from ..compiled import disturbed_loop, plant_flow, plant_kernels
from .records import (
    _RUN_ARRAYS,
)


def _disturbed_rate(plant, s, u, w, dx):
    """``x'`` of the true plant under disturbances: ``rhs(s, u)`` plus the declared inputs' and the channels'
    parts (``w``, ``dx`` may be ``None``); one definition for the numpy and the compiled step."""
    d = plant.rhs(s, u)
    if w is not None:
        d = d + plant.disturbance_rhs(s, plant.saturate(u), w)
    if dx is not None:
        d = d + dx
    return d


def _disturbed_flow(plant, applied):
    """The compiled step of :func:`_disturbed_rate` (its inputs ``(u, w, dx)`` concatenated), or ``None``."""
    from ..compiled import flow

    m = plant.n_inputs
    nw = 0 if applied.w is None else applied.w.shape[-1]
    nd = 0 if applied.dx is None else applied.dx.shape[-1]

    def rate(s, v):
        return _disturbed_rate(plant, s, v[:m], v[m:m + nw] if nw else None, v[m + nw:] if nd else None)

    return flow(rate, plant.n_states, m + nw + nd, plant.project, what=None)


def _disturbed_step(plant, state, u_p, applied, k, h, n_sub, flows=None):
    """One sample of the true plant under disturbances (inputs, gains and channels held over the sample).

    ``flows`` (a dict) caches the compiled step per plant; ``None``: the numpy path.
    """
    u = u_p if applied.gain is None else u_p * applied.gain[:, k]
    w = None if applied.w is None else applied.w[:, k]
    dx = None if applied.dx is None else applied.dx[:, k]
    if flows is not None:
        if id(plant) not in flows:
            flows[id(plant)] = _disturbed_flow(plant, applied)
        flow = flows[id(plant)]
        if flow is not None:
            v = np.concatenate([u] + [a for a in (w, dx) if a is not None], axis=1)
            return flow.step(state, v, h, n_sub)
    return rk4_autonomous(lambda s: _disturbed_rate(plant, s, u, w, dx), state, h, n_sub, plant.project)


def _open_loop(attack):
    """Whether ``attack``'s signal is known before the run: ``open_loop`` declared by its own class (a subclass may
    read ``y`` in its signal) and no write to the sensors."""
    return attack is not None and bool(type(attack).__dict__.get("open_loop")) and \
        "sensors" not in attack.resources().writes


def _sample_loop(plant, controller, attack, detector, mitigator, cal, applied, r_all, t, state, c, n_all, keep, Ts,
                 h, n_sub, backend, extra_req, extra_noise, switches):
    """The engine's loop, sample by sample, every block called on the whole batch (``n_all``: time-major noise
    ``(N, B, p)``); time-major records."""
    N, B = len(t), state.shape[0]
    p, m = plant.n_outputs, plant.n_inputs
    widths = {"y": p, "u_c": m, "alpha": m, "beta": p, "z_r": m, "u_p": m, "state": plant.n_states,
              "residual": detector.n_residuals_ if detector is not None else m}
    rec = {k: np.zeros((N, B, w)) for k, w in widths.items() if k in keep or k == "state"}
    if "residual" in rec:
        rec["residual"][:] = np.nan
    if "alarm" in keep:
        rec["alarm"] = np.zeros((N, B), dtype=bool)
    # what is not kept is written to a scratch row (one sample), so the loop below has one form
    scratch = {k: np.zeros((1, B, w)) for k, w in widths.items() if k not in rec}
    if "alarm" not in rec:
        scratch["alarm"] = np.zeros((1, B), dtype=bool)
    put = {k: (rec[k] if k in rec else scratch[k]) for k in list(widths) + ["alarm"]}
    row = {k: (1 if k in rec else 0) for k in put}

    def store(name, k, value):
        put[name][k * row[name]] = value
    extra = {}
    zeros = np.zeros((B, m))
    sensors = attack is not None and "sensors" in attack.resources().writes
    correction = zeros
    current = plant
    flow = plant_flow(plant) if backend == "compiled" and applied is None else None
    dflows = {} if backend == "compiled" else None  # the disturbed plants' compiled steps
    # an open-loop attack (its own class's declaration) on the compiled back end: its whole signal in one
    # compiled call, the same numbers as signal() and advance() sample by sample
    ahead = None
    if backend == "compiled" and _open_loop(attack):
        ahead = np.broadcast_to(np.asarray(attack.open_loop_signal(t, r_all), float)[:, None], (N, B, m))

    for k in range(N):
        tk = t[k]
        rk = r_all[k]
        rec["state"][k] = state if applied is None or current is plant else plant.state_from(current, state)
        y = plant.output(rec["state"][k])
        if n_all is not None:
            y = y + n_all[k]
        alpha = zeros if attack is None else (attack.signal(tk, rk, y) if ahead is None else ahead[k])
        if sensors:  # what the controller and the detectors see; the attacker read the sensors themselves
            beta = attack.sensor_signal(tk, rk, y)
            y_attacker, y = y, y + beta
            store("beta", k, beta)
        else:
            y_attacker = y
        store("y", k, y)
        u_c, c = controller.step(c, rk, y, Ts)
        z_r = correction
        u_p = plant.saturate(u_c + alpha - z_r)
        if attack is not None and ahead is None:
            attack.advance(tk, y_attacker, u_p)  # with disclosure resources it also watches the loop before onset
        res = al = None
        if detector is not None:
            res = detector.update(u_p, _measured(plant, y, rec["state"][k], extra_req, extra_noise, k))
            store("residual", k, res)
            _publish(detector, extra, k, N, B, keep)
            if cal is not None:
                al = cal.update(tk, res)
                store("alarm", k, al)
        if mitigator is not None:
            correction = mitigator.update(y, res, al, None if cal is None else cal.mean, u_c=u_c)
        store("u_c", k, u_c)
        store("alpha", k, alpha)
        store("z_r", k, z_r)
        store("u_p", k, u_p)
        if flow is not None:
            state = flow.step(state, u_p, h, n_sub)
        elif applied is None:
            state = rk4_autonomous(lambda s, u=u_p: plant.rhs(s, u), state, h, n_sub, plant.project)
        else:
            if k in switches:  # the true plant's parameters change from this sample on
                state = switches[k].state_from(current, state)
                current = switches[k]
            state = _disturbed_step(current, state, u_p, applied, k, h, n_sub, dflows)
    rec = {k: (np.swapaxes(rec[k], 0, 1) if k in rec else None) for k in _RUN_ARRAYS if k not in ("x", "z")}
    return rec, {k: np.swapaxes(v, 0, 1) for k, v in extra.items()}


def _measured(plant, y, state, extra_req, extra_noise, k):
    """What the in-loop detector measures at sample ``k``: ``y`` ``(B, p)``, then the signals it asks for of the
    plant's ``state`` ``(B, n)`` with their noise (:meth:`~rzda_compare.detector.Detector.extra_measurements`)."""
    if not extra_req:
        return y
    sig = plant.signals(state)
    return np.concatenate([y, np.stack([sig[n] for n, _ in extra_req], axis=-1) + extra_noise[k]], axis=-1)


def _publish(detector, extra, k, N, B, keep):
    """Record at sample ``k`` what the detector publishes (:meth:`~rzda_compare.detector.Detector.recorded`) into
    ``extra`` ``{name: (N, B, k)}`` (``nan`` before a name's first sample), when ``"extra"`` is kept."""
    for name, v in detector.recorded().items():
        v = np.asarray(v, float).reshape(B, -1)
        if "extra" not in keep:
            continue
        if name not in extra:
            extra[name] = np.full((N, B, v.shape[1]), np.nan)
        extra[name][k] = v


def _passive_detector(plant, detector, rec, extra_req, extra_noise, keep):
    """An in-loop detector that switches nothing (no mitigator, no alarm), after the loop ran whole: its
    :meth:`~rzda_compare.detector.Detector.update` on every sample in turn, with what the sample loop gives it
    (the recorded ``u_p`` and measured ``y``, copies; the extra signals of the recorded state with their noise),
    and what it publishes (:meth:`~rzda_compare.detector.Detector.recorded`): the same calls on the same numbers,
    so the residuals and extras of :func:`_sample_loop`.  ``rec`` holds run-major ``u_p``, ``y`` and ``state``."""
    u_p, y, state = rec["u_p"], rec["y"], rec["state"]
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


def _whole_loop_kernels(plant, controller, attack, detector, mitigator, applied, backend):
    """The plant's compiled kernels when the whole loop can run compiled, else ``None``.

    That is: the compiled back end, a decentralised PI without anti-windup,
    no in-loop detector, mitigator or disturbance, and no attack or an
    open-loop one (:attr:`Attack.open_loop`, set by the attack's own class: its signal is known in advance).
    """
    if backend != "compiled" or detector is not None or mitigator is not None or (applied is not None and
                                                                                  applied.plants):
        return None
    if controller.pi_form() is None or plant.n_inputs != plant.n_outputs or (attack is not None and
                                                                            not _open_loop(attack)):
        return None
    kernels = plant_kernels(plant)
    if kernels is None or applied is None:
        return kernels
    m = plant.n_inputs
    nw = 0 if applied.w is None else applied.w.shape[-1]
    nd = 0 if applied.dx is None else applied.dx.shape[-1]

    def rate(s, v):
        return _disturbed_rate(plant, s, v[:m], v[m:m + nw] if nw else None, v[m + nw:] if nd else None)

    return disturbed_loop(plant, rate, nw + nd, applied.gain is not None, key=(nw, nd, _disturbed_rate))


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
    kp, ki = controller.pi_form()
    state, y, u_c, u_p = kernels.closed_loop_batch(np.tile(s0, (B, 1)), c0, r_all, uff, alpha, n_all, kp, ki, Ts, h,
                                                   n_sub, keep_uc="u_c" in keep, keep_up="u_p" in keep, **extra)
    rec = {"state": state, "y": y if "y" in keep else None, "u_c": u_c, "u_p": u_p,
           "alpha": np.broadcast_to(alpha, (B, N, m)).copy() if "alpha" in keep else None,
           "beta": np.zeros((B, N, plant.n_outputs)) if "beta" in keep else None,
           "z_r": np.zeros((B, N, m)) if "z_r" in keep else None,
           "residual": np.full((B, N, m), np.nan) if "residual" in keep else None,
           "alarm": np.zeros((B, N), dtype=bool) if "alarm" in keep else None}
    return rec, {}
