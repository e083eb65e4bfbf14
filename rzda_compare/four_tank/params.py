"""The four-tank's parameters: Johansson's P+ and P- sets and the nominal models of the paper."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass


@dataclass(frozen=True)
class FourTankParams:
    """Physical parameters of the four-tank process (immutable).

    Tank 3 sits above tank 1 and shares its area ``A_L`` and outlet ``a_L``;
    tank 4 sits above tank 2 (``A_R``, ``a_R``).  Pump 1 sends the fraction
    ``sigma1`` of its flow ``k1*u1`` to tank 1 and ``1 - sigma1`` to tank 4;
    pump 2 sends ``sigma2`` to tank 2 and ``1 - sigma2`` to tank 3.

    Parameters
    ----------
    A_L, A_R : float
        Cross-sections of the left (1, 3) and right (2, 4) tanks [cm^2].
    a_L, a_R : float
        Outlet cross-sections [cm^2].
    k1, k2 : float
        Pump gains [cm^3 / (V s)].
    sigma1, sigma2 : float
        Valve split ratios, each in (0, 1).  ``sigma1 + sigma2 < 1`` is the
        non-minimum-phase setting P+ of [2]_.
    g : float
        Gravity [cm/s^2].  The paper prints 9.81; the levels are in cm, so
        981 is the consistent value (the report's errata; ``four_tank/paper.py``).
    u_min, u_max : float
        Pump voltage saturation [V]; pumps only push water, so ``u_min >= 0``.
    height : float
        Height of the tanks [cm] (20 cm in [2]_): set-points above it are refused.

    Raises
    ------
    ValueError
        If a parameter is non-physical; the message names it and its value.
    """

    A_L: float = 28.0
    A_R: float = 32.0
    a_L: float = 0.071
    a_R: float = 0.057
    k1: float = 3.14
    k2: float = 3.29
    sigma1: float = 0.43
    sigma2: float = 0.34
    g: float = 981.0
    u_min: float = 0.0
    u_max: float = 10.0
    height: float = 20.0

    def __post_init__(self):
        for name in ("A_L", "A_R", "a_L", "a_R", "k1", "k2", "g", "height"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"FourTankParams.{name} must be a finite number > 0 (got {value!r})")
        for name in ("sigma1", "sigma2"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and 0.0 < value < 1.0):
                raise ValueError(f"FourTankParams.{name} must lie in (0, 1) (got {value!r})")
        if not (math.isfinite(self.u_min) and math.isfinite(self.u_max) and self.u_min < self.u_max):
            raise ValueError(
                f"FourTankParams.u_min must be < u_max, both finite (got {self.u_min!r}, {self.u_max!r})"
            )
        if self.u_min < 0:
            raise ValueError(f"FourTankParams.u_min must be >= 0 V: a pump cannot run backwards (got {self.u_min!r})")

    def replace(self, **changes) -> FourTankParams:
        """Return a copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


#: The plant of paper §V (Johansson's P+ setting) with g in cm/s^2.
TRUE = FourTankParams()


#: The defender's and attacker's nominal model of paper §V.
NOMINAL = FourTankParams(A_L=30.0, A_R=34.0, a_L=0.101, a_R=0.057, k1=3.14, k2=3.5)


#: Johansson's minimum-phase setting P- ([2]_, Table II): gamma = 0.70, 0.60; k = 3.33, 3.35.
P_MINUS = FourTankParams(k1=3.33, k2=3.35, sigma1=0.70, sigma2=0.60)


#: A nominal model of P- with the paper's mismatch pattern (areas, outlet a_L, k2 scaled as TRUE -> NOMINAL).
P_MINUS_NOMINAL = FourTankParams(A_L=30.0, A_R=34.0, a_L=0.101, a_R=0.057, k1=3.33, k2=3.35 * 3.5 / 3.29,
                                 sigma1=0.70, sigma2=0.60)


_PHYSICAL = ("A_L", "A_R", "a_L", "a_R", "k1", "k2", "sigma1", "sigma2")


def interpolate_params(factor: float, start: FourTankParams = TRUE,
                       end: FourTankParams = NOMINAL) -> FourTankParams:
    """Parameters ``start + factor * (end - start)`` for the physical fields.

    ``factor = 0`` gives ``start``, ``1`` gives ``end``; values above 1
    extrapolate.  Used to sweep the model mismatch.
    """
    changes = {n: getattr(start, n) + factor * (getattr(end, n) - getattr(start, n)) for n in _PHYSICAL}
    return start.replace(**changes)
