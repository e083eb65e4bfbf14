"""The four-tank's PI controllers: the paper's (Johansson's P+) and Johansson's P- design.

Johansson's decentralised PI [1]_ acts on the sensor voltage (0.5 V/cm);
the gains below have that sensor gain folded in, so they act on levels in cm.

References
----------
.. [1] K.H. Johansson, "The quadruple-tank process", IEEE TCST 8(3), 2000, §IV:
   P+: K = 1.5, -0.12, Ti = 110 s, 220 s;  P-: K = 3.0, 2.7, Ti = 30 s, 40 s.
.. [2] Behnia et al., arXiv 2506.03298 (2025), eq. (contsim) (the P+ gains).
"""

from __future__ import annotations

from ..control import PIController
from .params import NOMINAL, P_MINUS_NOMINAL, FourTankParams
from .plant import FourTank

__all__ = ["PAPER_KP", "PAPER_KI", "P_MINUS_KP", "P_MINUS_KI", "paper_pi", "p_minus_pi"]

SENSOR_GAIN = 0.5  # V/cm
#: Johansson's P+ gains with the 0.5 V/cm sensor gain folded in (paper eq. contsim).
PAPER_KP = (0.75, -0.06)
PAPER_KI = (0.0068, -0.00027)
#: Johansson's P- gains (K = 3.0, 2.7; Ti = 30 s, 40 s) with the sensor gain folded in.
P_MINUS_KP = (3.0 * SENSOR_GAIN, 2.7 * SENSOR_GAIN)
P_MINUS_KI = (3.0 * SENSOR_GAIN / 30.0, 2.7 * SENSOR_GAIN / 40.0)


def _model(model, default):
    if model is None:
        model = default
    return FourTank(model) if isinstance(model, FourTankParams) else model


def paper_pi(model=None) -> PIController:
    """The PI of paper eq. (contsim) in the corrected reading, feedforward from ``model`` (``NOMINAL`` by default)."""
    return PIController(PAPER_KP, PAPER_KI, model=_model(model, NOMINAL))


def p_minus_pi(model=None) -> PIController:
    """Johansson's PI for the minimum-phase setting P-, feedforward from ``model`` (``P_MINUS_NOMINAL``)."""
    return PIController(P_MINUS_KP, P_MINUS_KI, model=_model(model, P_MINUS_NOMINAL))


_PAPER = {"kind": "pi", "kp": list(PAPER_KP), "ki": list(PAPER_KI)}
_JOHANSSON_P_MINUS = {"kind": "pi", "kp": list(P_MINUS_KP), "ki": list(P_MINUS_KI)}
FourTank.controller_of = {"P+": _PAPER, "P+ nominal": _PAPER, "P-": _JOHANSSON_P_MINUS,
                          "P- nominal": _JOHANSSON_P_MINUS}
