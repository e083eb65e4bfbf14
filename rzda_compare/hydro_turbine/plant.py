"""Park et al.'s hydro-turbine power system: a linear SISO plant of relative degree two with an unstable zero.

A load-frequency model of one hydro unit in deviation coordinates (per unit), as in the public simulation of
Park, Lee, Shim, Eun, Johansson [1]_ (``CDSL-GitHub/RobustZeroDynamicsAttack-Sim``, ``Power_system_*.slx``):
a governor with droop, a hydro turbine and the load and machine::

    X' = (-X + u - f / R) / Tg                     governor valve (droop 1/R inside the plant)
    w' = (-2 w + 6 X) / Th,   P = w - 2 X           hydro turbine (-Th s + 1) / (0.5 Th s + 1)
    f' = (-f + Klm P) / Tlm                        load and machine, y = f

The states are ``x = (X, P, f)``: the valve, the mechanical power and the frequency deviation (``w = P + 2 X``
is the turbine block's internal state).  The input ``u`` is the governor's set-point (the controller's output
plus an actuator attack); the load disturbance of the models is not connected, so it is zero.

The output has relative degree two: ``f'`` holds ``P`` but not ``u``; ``f''`` holds ``X'``, so ``u`` with
``L_g L_f h = -2 Klm / (Tlm Tg)`` (``gn`` of the published script).  The zero coordinate of its
Byrnes–Isidori form is ``z = w + 3 Tlm f / (Th Klm)`` (the combination that the input and ``X`` do not
enter), with ``z' = z / Th + Gn f``: the turbine's non-minimum-phase zero at ``+1/Th``.  The uncertainty
cases of the simulation differ in ``Th`` only: 4 s (``NU``, the nominal model), 5 s (``SU``), 6 s (``LU``).

References
----------
.. [1] G. Park, C. Lee, H. Shim, Y. Eun, K.H. Johansson, "Stealthy adversaries against uncertain
   cyber-physical systems: threat of robust zero-dynamics attack", IEEE TAC 64(12), 4907-4919, 2019.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ..base import Param
from ..plant import Plant, Signal

__all__ = ["HydroTurbineParams", "HydroTurbine", "HYDRO_NU", "HYDRO_SU", "HYDRO_LU", "bi_form"]


@dataclass(frozen=True)
class HydroTurbineParams:
    """Parameters of the hydro-turbine power system (immutable; times in s, gains per unit).

    Parameters
    ----------
    Klm : float
        Gain of the load and machine.
    Tlm : float
        Time constant of the load and machine [s].
    Th : float
        Water time constant of the turbine [s]; its zero is at ``+1/Th``.
    Tg : float
        Time constant of the governor [s].
    R : float
        Droop (speed regulation) [p.u. frequency per p.u. power].

    Raises
    ------
    ValueError
        If a parameter is not a finite positive number; the message names it.
    """

    Klm: float = 1.0
    Tlm: float = 6.0
    Th: float = 4.0
    Tg: float = 0.2
    R: float = 0.05

    def __post_init__(self):
        for name in ("Klm", "Tlm", "Th", "Tg", "R"):
            value = getattr(self, name)
            if isinstance(value, bool) or not (isinstance(value, (int, float)) and math.isfinite(value)
                                               and value > 0):
                raise ValueError(f"HydroTurbineParams.{name} must be a finite number > 0 (got {value!r})")

    def replace(self, **changes) -> HydroTurbineParams:
        """Return a copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


#: No uncertainty: the nominal model of the published simulation (``Thn = 4``).
HYDRO_NU = HydroTurbineParams()
#: Small uncertainty (``Th1 = 5``).
HYDRO_SU = HydroTurbineParams(Th=5.0)
#: Large uncertainty (``Th2 = 6``).
HYDRO_LU = HydroTurbineParams(Th=6.0)


def bi_form(params: HydroTurbineParams) -> dict:
    """The Byrnes–Isidori form's constants, as the published script writes them for the nominal model.

    ``z' = Sn z + Gn y``, ``y'' = psin z + phin1 y + phin2 y' + gn u`` (``Power_system_RZA_m.m``, with ``Th``
    for ``Thn``).  A hand derivation, independent of the package's generic one (a test compares the two).

    Returns
    -------
    dict
        ``{"Sn", "Gn", "psin", "phin1", "phin2", "gn"}``.
    """
    p = params
    Klm, Tlm, Th, Tg, R = p.Klm, p.Tlm, p.Th, p.Tg, p.R
    return {
        "phin1": 2 * Klm / Tlm / Tg / R - 1 / Tlm / Tg - 3 / Tlm / Th - 3 / Th / Th - 3 / Th / Tg,
        "phin2": -1 / Tlm - 3 / Th - 1 / Tg,
        "psin": Klm / Tlm / Th + Klm / Tlm / Tg,
        "gn": -2 * Klm / Tlm / Tg,
        "Sn": 1 / Th,
        "Gn": 3 / Th / Klm * (-1 - Tlm / Th),
    }


class HydroTurbine(Plant):
    """Park et al.'s hydro-turbine power system (module docstring): states ``(X, P, f)``, input ``u``, output ``f``.

    Parameters
    ----------
    params : HydroTurbineParams, optional
        Default :data:`HYDRO_NU`.
    """

    states = (Signal("X", "p.u.", "governor valve deviation"),
              Signal("P", "p.u.", "mechanical power deviation"),
              Signal("f", "p.u.", "frequency deviation"))
    inputs = (Signal("u", "p.u.", "governor set-point (controller output plus attack)"),)
    outputs = (Signal("f", "p.u.", "frequency deviation"),)
    output_index = (2,)
    relative_degree = (2,)
    linear = True
    #: a positive attack offset raises the zero coordinate, which opens the valve (the published figures)
    zda_sign = None

    Params = HydroTurbineParams
    param_docs = {
        "Klm": Param(1.0, "gain of the load and machine", unit="", low=0.0, low_open=True),
        "Tlm": Param(6.0, "time constant of the load and machine", unit="s", low=0.0, low_open=True),
        "Th": Param(4.0, "water time constant of the turbine (its zero is at +1/Th)", unit="s", low=0.0,
                    low_open=True),
        "Tg": Param(0.2, "time constant of the governor", unit="s", low=0.0, low_open=True),
        "R": Param(0.05, "droop (speed regulation)", unit="", low=0.0, low_open=True),
    }
    presets = {"NU": HYDRO_NU, "SU": HYDRO_SU, "LU": HYDRO_LU}
    nominal_of = {"NU": "NU", "SU": "NU", "LU": "NU"}
    setpoints = {"NU": (0.0,), "SU": (0.0,), "LU": (0.0,)}
    #: the published scenario: attack at 60 s, horizon 115 s, ``zna0 = -0.001`` (``delta0``), ``tau = 0.001`` s;
    #: the attacker averages the plant input over 5 s before the onset (the loop has settled by then)
    #: a defender must see the attack within 10 s (the valve is 1 p.u. open about 30 s after the onset); the
    #: alarm and the detectors are commissioned on the settled loop, 30-60 s
    #: the published controller (Power_system_RZA_m.m): a PD with integral action and a band-limited derivative
    controller_of = {name: {"kind": "lti", "num": [1.8124, -18.8558, 0.1523], "den": [0.01, 1.0, 0.0]}
                     for name in ("NU", "SU", "LU")}
    #: the contract loop (rzda_compare.testing): sampled every 10 ms (the controller's fastest pole is at
    #: -100 1/s), a step of 0.005 p.u. of the frequency, noise of 0.0005 p.u., attacks from 2 s
    contract_scales = {"Ts": 0.01, "step": 0.005, "noise_std": 0.0005, "attack_onset": 2.0}
    study_defaults = {"sim.horizon": 115.0, "attack.onset": 60.0, "attack.end": 115.0, "attack.delta0": 0.001,
                      "attack.tau": 0.001, "attack.record": 1.0,
                      "attack.observe_window": 5.0, "reference.level": 0.0, "alarm.window": [30.0, 60.0],
                      "alarm.floor": 0.001, "evaluation.commissioning": [30.0, 60.0], "evaluation.early": 10.0,
                      "requirements.deadline": 10.0}

    def __init__(self, params: HydroTurbineParams = HYDRO_NU):
        if not isinstance(params, HydroTurbineParams):
            raise TypeError(f"HydroTurbine needs HydroTurbineParams (got {type(params).__name__})")
        self.params = params
        # the published model has no actuator limit (its attack saturates at +-20000, far outside any run)
        self.u_min = np.array([-np.inf])
        self.u_max = np.array([np.inf])
        self.y_min = np.array([-0.5])
        self.y_max = np.array([0.5])
        self._abc = self._matrices()
        self._AT = self._abc[0].T.copy()

    @property
    def matrices(self):
        """``(A, B, C)`` of ``x' = A x + B u``, ``y = C x`` in the states ``(X, P, f)`` (copies)."""
        return tuple(M.copy() for M in self._abc)

    def _matrices(self):
        p = self.params
        a_x = np.array([-1 / p.Tg, 0.0, -1 / (p.R * p.Tg)])
        # P = w - 2 X: P' = (-2 w + 6 X) / Th - 2 X' with w = P + 2 X
        a_p = np.array([2 / p.Th, -2 / p.Th, 0.0]) - 2 * a_x
        a_f = np.array([0.0, p.Klm / p.Tlm, -1 / p.Tlm])
        A = np.stack([a_x, a_p, a_f])
        B = np.array([[1 / p.Tg], [-2 / p.Tg], [0.0]])
        C = np.array([[0.0, 0.0, 1.0]])
        return A, B, C

    def f(self, x):
        return np.asarray(x) @ self._AT

    def g(self, x):
        B = self._abc[1]
        return np.broadcast_to(B, np.shape(x)[:-1] + B.shape)

    def steady_state(self, y_star):
        """``(x*, u*)`` at frequency deviation ``y_star``: ``P = X = f / Klm``, ``u = X + f / R``."""
        p = self.params
        f = np.asarray(y_star, float)[..., 0]
        X = f / p.Klm
        x = np.stack([X, X, f], axis=-1)
        return x, (X + f / p.R)[..., None]

    def zero_coordinates(self, x):
        """``z = P + 2 X + 3 Tlm f / (Th Klm)``: the Byrnes–Isidori zero coordinate (module docstring)."""
        p = self.params
        x = np.asarray(x)
        return (x[..., 1] + 2 * x[..., 0] + 3 * p.Tlm / (p.Th * p.Klm) * x[..., 2])[..., None]

    def zero_signals(self):
        return (Signal("z", "p.u.", "zero coordinate P + 2 X + 3 Tlm f / (Th Klm)"),)

    def __repr__(self):
        return f"HydroTurbine(Th={self.params.Th:g})"
