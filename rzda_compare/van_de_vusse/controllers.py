"""The van de Vusse plugin's controller and class data: the PI for cB, the presets, their nominal model,
set-point, controller and study defaults."""

from __future__ import annotations

from ..control import PIController
from .plant import VDV_NOMINAL, VDV_TRUE, VanDeVusse, VanDeVusseParams

__all__ = ["VDV_KP", "VDV_KI", "vdv_pi"]

#: PI gains for cB: ``kp`` [(1/h) per (mol/L)], ``ki`` [(1/h) per (mol/L) per s]; see :func:`vdv_pi`.
VDV_KP = (38.0,)
VDV_KI = (0.8,)


def vdv_pi(model=None):
    """The PI for ``cB`` with feedforward from ``model`` (``VDV_NOMINAL`` by default).

    Returns :class:`rzda_compare.control.PIController` with ``kp = VDV_KP = 38``
    (1/h per mol/L) and ``ki = VDV_KI = 0.8`` (1/h per mol/L per s), error
    ``e = r - cB``.  ``model`` is a :class:`VanDeVusse` or its parameters.

    Notes
    -----
    *Sign.*  The steady-state gain ``d cB / d D`` is positive on the left
    branch and changes sign at the peak of ``cB(D)``; the high-frequency
    gain ``d cB' / d D = -cB / 3600`` is negative (the unstable zero).
    Integral action needs ``ki * dcB/dD > 0``, so ``ki > 0`` here; the
    reversed gains ``(-38, -0.8)`` give an unstable loop on the whole
    branch, and these gains would be unstable right of the peak.

    *Choice.*  A grid search over ``kp`` in [0, 80] and ``ki`` in [0.05, 3]
    maximised the worst-case decay rate ``-max Re(pole)`` of the linearised
    loop (:func:`rzda_compare.control.closed_loop_poles`) over
    ``cB`` in [0.6, 1.2] mol/L on the left branch, for ``VDV_TRUE`` and
    ``VDV_NOMINAL``, subject to stability at twice the gains: the optimum is
    flat around ``kp = 76, ki = 1.6`` (worst pole -0.0102 1/s).  The gains
    used are half of it, so the loop stays stable up to 4 times the gains
    (unstable at 5 times) at every point of that range.

    *Poles* on ``VDV_TRUE``: at the Doyle et al. point (``cB = 1.117``,
    ``D = 34.3 1/h``) -0.00904 1/s and -0.0283 +- 0.0221j 1/s; the slowest
    pole over cB in [0.6, 1.2] is -0.00477 1/s (time constant 210 s) at
    ``cB = 1.2``.  Towards the peak the DC gain vanishes and the integral
    pole slows down (-0.00038 1/s at ``cB = 1.265``).
    """
    if model is None:
        model = VDV_NOMINAL
    if isinstance(model, VanDeVusseParams):
        model = VanDeVusse(model)
    return PIController(VDV_KP, VDV_KI, model)


VanDeVusse.presets = {"literature": VDV_TRUE, "nominal": VDV_NOMINAL}
VanDeVusse.nominal_of = {"literature": "nominal"}
VanDeVusse.setpoints = {name: (1.117,) for name in VanDeVusse.presets}  # Doyle et al.'s operating point
#: The same timeline as the four-tank's studies (commissioning 400-700 s, the attack 700-1000 s, 1200 s),
#: Doyle et al.'s point, a 0.01 mol/L offset of the attacker, and the alarm floor and NN margin the shipped
#: reactor studies have always run with.
VanDeVusse.study_defaults = {
    "sim.horizon": 1200.0, "alarm.window": [400.0, 700.0], "alarm.floor": 0.05,
    "evaluation.commissioning": [400.0, 700.0], "evaluation.early": 60.0, "requirements.deadline": 60.0,
    "reference.level": 1.117,
    "attack.onset": 700.0, "attack.end": 1000.0, "attack.delta0": 0.01, "attack.record": 100.0,
    "mitigators.h_min": 0.05,
}
VanDeVusse.controller_of = {name: {"kind": "pi", "kp": list(VDV_KP), "ki": list(VDV_KI)}
                            for name in VanDeVusse.presets}
