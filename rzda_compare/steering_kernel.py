"""The compiled kernel of the steering attacks (:class:`~rzda_compare.input_override.InputOverride`,
:class:`~rzda_compare.controller_steering.ControllerSteering`) on a decentralised PI: the same operations as their
numpy code, in a compiled loop (:class:`~rzda_compare.components.Kernel`).

Per run, at sample ``k``: before the onset the attacker's copy of the PI starts from the first applied input and
integrates ``r - y``, and the applied input is summed over the ``observe`` seconds before the onset; from the onset
the target input is the held input moved along the unit direction (a step or a ramp, amplitude per run), clipped to
the actuators' limits; the override injects ``u_t - u_c``, the steering reads ``y - (u_t - u_c) / kp`` (in the band
and the outputs' range), and the copy integrates what the controller saw.
"""

from __future__ import annotations

import numpy as np

from .compiled.codegen import _each
from .components.kernel import Kernel, signal

I4, I8, I12, I16 = " " * 4, " " * 8, " " * 12, " " * 16


def _clip_is_saturation(model):
    """Whether the model's saturation is ``np.clip`` to its limits (checked on a grid)."""
    lo, hi = np.asarray(model.u_min, float), np.asarray(model.u_max, float)
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        return False
    u = np.linspace(lo - 1.0, hi + 1.0, 7)
    return np.array_equal(model.saturate(u), np.clip(u, lo, hi))


def steering_kernel(attack, ctx, steer):
    """The kernel of a reset steering attack in the loop of ``ctx`` (``steer``: the sensors are written), or ``None``
    (a controller that is not a plain PI, a reference not known ahead, a saturation that is not a clip)."""
    st = attack.setup_
    ctrl = attack.copy_.controller
    form = ctrl.pi_form()
    m, p = ctx.plant.n_inputs, ctx.plant.n_outputs
    if form is None or ctx.r is None or m != p or st.model.n_inputs != m or not _clip_is_saturation(st.model):
        return None
    kp, ki = (np.asarray(v, float).reshape(m) for v in form)
    if np.any(kp == 0) or np.any(ki == 0):
        return None
    t = np.asarray(ctx.t, float)
    on = np.flatnonzero([attack.active(tk) for tk in t])
    a, y = [signal("alpha", i) for i in range(m)], [signal("y_m", i) for i in range(p)]
    if on.size == 0:
        return Kernel(sample=_each(m, signal("alpha", "{i}") + " = 0.0", I12) +
                      (_each(p, signal("beta", "{i}") + " = 0.0", I12) if steer else ""))
    k_on, k_end = int(on[0]), int(on[-1]) + 1
    if not np.all(np.diff(on) == 1) or k_on == 0:
        return None
    obs = np.flatnonzero((t >= float(attack.onset) - float(attack.observe) - 1e-9) & (np.arange(t.size) < k_on))
    if obs.size == 0:
        return None
    direction = attack.unit_direction(np.asarray(ctx.r[k_on], float))
    B = ctx.n_runs
    amp = np.broadcast_to(np.reshape(np.asarray(attack.amplitude, float), (-1,)), (B,)).copy()
    span = (float(attack.ramp_end) if attack.ramp_end is not None else float(attack.end)) - float(attack.onset)
    band = (np.asarray(attack.band, float) if getattr(attack, "band", None) is not None
            else np.array([np.inf, np.inf]))
    consts = np.concatenate([kp, ki, direction, np.asarray(st.model.u_min, float) * np.ones(m),
                             np.asarray(st.model.u_max, float) * np.ones(m), np.asarray(st.model.y_min, float) *
                             np.ones(p), np.asarray(st.model.y_max, float) * np.ones(p), band,
                             [span, 1.0 if attack.shape == "step" else 0.0, float(obs.size)]])
    arrays = {"sk_c": consts, "sk_win": np.array([k_on, k_end, int(obs[0])], dtype=np.int64),
              "sk_uff": np.ascontiguousarray(ctrl.u_ff_sequence(ctx.r)), "sk_amp": amp,
              "sk_C": np.zeros((m, B)), "sk_S": np.zeros((m, B)), "sk_UB": np.zeros((m, B)), "sk_Y": np.zeros((p, B))}
    names = (["kp", "ki", "d", "umin", "umax"], m), (["ymin", "ymax"], p)
    setup, j = [], 0
    for group, width in names:
        for nm in group:
            setup += [f"{I4}sk_{nm}_{i} = sk_c[{j + i}]\n" for i in range(width)]
            j += width
    setup += [f"{I4}sk_b0 = sk_c[{j}]\n", f"{I4}sk_b1 = sk_c[{j + 1}]\n", f"{I4}sk_span = sk_c[{j + 2}]\n",
              f"{I4}sk_step = sk_c[{j + 3}] > 0.5\n", f"{I4}sk_nobs = sk_c[{j + 4}]\n",
              f"{I4}sk_on = sk_win[0]\n", f"{I4}sk_end = sk_win[1]\n", f"{I4}sk_obs = sk_win[2]\n"]
    r = [signal("r", i) for i in range(p)]
    up = [signal("u_p", i) for i in range(m)]
    act = f"{I12}if k >= sk_on and k < sk_end:\n"
    act += "".join(f"{I16}if k == sk_on:\n{I16}    sk_UB[{i}, b] = sk_S[{i}, b] / sk_nobs\n" for i in range(m))
    act += f"{I16}sk_g = 1.0 if sk_step else min(1.0, (k - sk_on) * Ts / sk_span)\n"
    for i in range(m):
        act += (f"{I16}sk_ut = sk_UB[{i}, b] + sk_amp[b] * sk_g * sk_d_{i}\n"
                f"{I16}sk_ut = min(max(sk_ut, sk_umin_{i}), sk_umax_{i})\n"
                f"{I16}sk_uc = sk_uff[k, {i}] + sk_kp_{i} * ({r[i]} - {y[i]}) + sk_ki_{i} * sk_C[{i}, b]\n")
        if steer:
            act += (f"{I16}{a[i]} = 0.0\n"
                    f"{I16}sk_s = {y[i]} + (sk_ut - sk_uc) / (-sk_kp_{i})\n"
                    f"{I16}sk_lo = max(sk_ymin_{i}, {r[i]} - sk_b0)\n{I16}sk_hi = min(sk_ymax_{i}, {r[i]} + sk_b1)\n"
                    f"{I16}sk_s = min(max(sk_s, sk_lo), sk_hi)\n"
                    f"{I16}{signal('beta', i)} = sk_s - {y[i]}\n{I16}sk_Y[{i}, b] = sk_s\n")
        else:
            act += f"{I16}{a[i]} = sk_ut - sk_uc\n{I16}sk_Y[{i}, b] = {y[i]}\n"
    act += f"{I12}else:\n" + "".join(f"{I16}{a[i]} = 0.0\n{I16}sk_Y[{i}, b] = {y[i]}\n" for i in range(m))
    if steer:
        act += "".join(f"{I16}{signal('beta', i)} = 0.0\n" for i in range(p))
    update = (f"{I12}if k < sk_on:\n" +
              "".join(f"{I16}if k == 0:\n{I16}    sk_C[{i}, b] = ({up[i]} - sk_uff[0, {i}] - sk_kp_{i} * ({r[i]} - "
                      f"{y[i]})) / sk_ki_{i}\n" for i in range(m)) +
              "".join(f"{I16}sk_C[{i}, b] = sk_C[{i}, b] + Ts * ({r[i]} - {y[i]})\n" for i in range(m)) +
              f"{I16}if k >= sk_obs:\n" + "".join(f"{I16}    sk_S[{i}, b] = sk_S[{i}, b] + {up[i]}\n"
                                                  for i in range(m)) +
              f"{I12}elif k < sk_end:\n" +
              "".join(f"{I16}sk_C[{i}, b] = sk_C[{i}, b] + Ts * ({r[i]} - sk_Y[{i}, b])\n" for i in range(m)))
    return Kernel(arrays=arrays, setup="".join(setup), sample=act, update=update)
