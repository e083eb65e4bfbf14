"""The isothermal van de Vusse CSTR (A -> B -> C, 2 A -> D): a SISO plant with an adjustable non-minimum phase.

States ``x = (cA, cB)`` [mol/L], input the dilution rate ``u = D`` [1/h],
output ``y = cB`` [mol/L] (``output_index = (1,)``)::

    cA' = -k1 cA - k3 cA^2 + D (cA0 - cA),
    cB' =  k1 cA - k2 cB   - D cB.

The output has relative degree 1 (``d cB' / d D = -cB``), so the generic
:class:`~rzda_compare.numerical_normal_form.NumericalNormalForm` applies with the zero
coordinate ``z = cA``.  The steady-state curve ``cB(D)`` has a peak; left of
it (smaller ``D``) the steady-state gain ``d cB / d D`` is positive and the
zero dynamics (``cA`` with ``cB`` held) are unstable, right of it the gain is
negative and they are stable.  The zero-dynamics eigenvalue passes through 0
exactly at the peak (a SISO linearisation's zero is at the origin where its
DC gain vanishes).  This module returns the *left* branch, the operating
region of Doyle et al. [2]_ (``D = 34.3 1/h``, ``cB = 1.117 mol/L``), where a
robust zero-dynamics attack can grow.

Time unit
---------
The framework's time is seconds.  The input ``D`` is kept in the literature's
unit, 1/h (``Signal("D", "1/h", ...)``), and so are the rate constants
(``k1``, ``k2`` [1/h], ``k3`` [L/(mol h)]); ``f`` and ``g`` are divided by
3600 so that ``x'`` is in mol/(L s).  Zero-dynamics eigenvalues and
closed-loop poles are therefore in 1/s; multiply by 3600 for 1/h.

References
----------
.. [1] C. Kravaris, P. Daoutidis, "Nonlinear state feedback control of
   second-order nonminimum-phase nonlinear systems", Comput. Chem. Eng.
   14(4-5), 439-449, 1990.
.. [2] F.J. Doyle III, B.A. Ogunnaike, R.K. Pearson, "Nonlinear model-based
   control using second-order Volterra models", Automatica 31(5), 697-714, 1995.
.. [3] M. Niemiec, C. Kravaris, "Nonlinear model-state feedback control for
   nonminimum-phase processes", Automatica 39(7), 1295-1302, 2003.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ..base import Param
from ..plant import Plant, PlantError, Signal

__all__ = ["VanDeVusseParams", "VanDeVusse", "VDV_TRUE", "VDV_NOMINAL", "SECONDS_PER_HOUR", "van_de_vusse", "peak",
           "operating_curve", "left_branch_ca"]

#: The rate constants and the input are per hour; the framework's time is seconds.
SECONDS_PER_HOUR = 3600.0


@dataclass(frozen=True)
class VanDeVusseParams:
    """Parameters of the isothermal van de Vusse CSTR (immutable).

    Parameters
    ----------
    k1 : float
        Rate constant of A -> B [1/h].
    k2 : float
        Rate constant of B -> C [1/h].
    k3 : float
        Rate constant of 2 A -> D [L/(mol h)].
    cA0 : float
        Feed concentration of A [mol/L].
    D_max : float
        Upper limit of the dilution rate [1/h]; the lower limit is 0 (the
        feed pump cannot run backwards).

    Raises
    ------
    ValueError
        If a parameter is non-physical; the message names it and its value.
    """

    k1: float = 50.0
    k2: float = 100.0
    k3: float = 10.0
    cA0: float = 10.0
    D_max: float = 200.0

    def __post_init__(self):
        for name in ("k1", "k2", "k3", "cA0", "D_max"):
            value = getattr(self, name)
            if isinstance(value, bool) or not (isinstance(value, (int, float)) and math.isfinite(value)
                                               and value > 0):
                raise ValueError(f"VanDeVusseParams.{name} must be a finite number > 0 (got {value!r})")

    def replace(self, **changes) -> VanDeVusseParams:
        """Return a copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


#: The plant: Kravaris & Daoutidis's / Doyle et al.'s parameters.
VDV_TRUE = VanDeVusseParams()
#: The defender's and attacker's nominal model: both rate constants of the A reactions 10 % high
#: (k1 = 55 1/h instead of 50, k3 = 11 L/(mol h) instead of 10); k2, cA0 and D_max exact.
VDV_NOMINAL = VanDeVusseParams(k1=55.0, k3=11.0)


def _ca_of_d(params, D):
    """Steady ``cA`` at dilution rate ``D`` (the positive root of ``k3 cA^2 + (k1 + D) cA - D cA0 = 0``)."""
    p = params
    D = np.asarray(D, float)
    s = p.k1 + D
    return 2.0 * D * p.cA0 / (s + np.sqrt(s * s + 4.0 * p.k3 * D * p.cA0))


def _d_of_ca(params, cA):
    """Steady ``D`` holding ``cA`` (from ``cA' = 0``; no cancellation for small ``cA``)."""
    p = params
    cA = np.asarray(cA, float)
    return cA * (p.k1 + p.k3 * cA) / (p.cA0 - cA)


def _zd_eigenvalue_per_hour(params, cA, cB):
    """``d/dcA [-k1 cA - k3 cA^2 + D*(cA) (cA0 - cA)]`` with ``D*(cA) = (k1 cA - k2 cB) / cB`` [1/h]."""
    p = params
    D = (p.k1 * cA - p.k2 * cB) / cB
    return -p.k1 - 2.0 * p.k3 * cA + p.k1 / cB * (p.cA0 - cA) - D


def peak(params: VanDeVusseParams = VDV_TRUE):
    """The peak of the steady-state curve ``cB(D)``: ``(D_peak [1/h], cA_peak, cB_peak [mol/L])``.

    Eliminating ``D`` from the steady-state equations gives, for a given
    ``cB``, the quadratic in ``cA``
    ``(k3 cB + k1) cA^2 + ((k1 - k2) cB - k1 cA0) cA + k2 cA0 cB = 0``.
    A steady state with that ``cB`` exists while its discriminant is
    ``>= 0``; the discriminant is itself a quadratic in ``cB``, positive at
    ``cB = 0``, and its smallest positive root is the peak, where the two
    branches meet (double root ``cA = -b / (2 a)``).  Analytic, no iteration.
    """
    p = params
    alpha, beta = p.k1 - p.k2, p.k1 * p.cA0
    A2 = alpha * alpha - 4.0 * p.k2 * p.k3 * p.cA0
    A1 = -2.0 * alpha * beta - 4.0 * p.k1 * p.k2 * p.cA0
    A0 = beta * beta
    roots = np.roots([A2, A1, A0]) if A2 != 0 else np.array([-A0 / A1])
    roots = np.real(roots[(np.abs(np.imag(roots)) <= 1e-12 * np.abs(roots)) & (np.real(roots) > 0)])
    if roots.size == 0:  # pragma: no cover - cB(D) -> 0 at both ends, so a peak always exists
        raise PlantError(f"no peak of the steady-state curve found for {p!r}")
    cB = float(np.min(roots))
    a = p.k3 * cB + p.k1
    b = (p.k1 - p.k2) * cB - p.k1 * p.cA0
    cA = -b / (2.0 * a)
    return float(_d_of_ca(p, cA)), float(cA), cB


def left_branch_ca(params: VanDeVusseParams, cB):
    """Steady ``cA`` on the left branch for ``cB`` (the smaller root of the quadratic in :func:`peak`).

    No checks: ``cB`` must lie in ``(0, cB_peak]`` (the discriminant is
    floored at 0 for round-off at the peak).
    """
    p = params
    cB = np.asarray(cB, float)
    a = p.k3 * cB + p.k1
    b = (p.k1 - p.k2) * cB - p.k1 * p.cA0  # < 0 for cB > 0 when k2 >= k1; the stable form needs -b > 0
    c = p.k2 * p.cA0 * cB
    sq = np.sqrt(np.maximum(b * b - 4.0 * a * c, 0.0))
    # smaller root (-b - sq) / (2 a), written without cancellation; -b > 0 on the physical set
    with np.errstate(divide="ignore", invalid="ignore"):
        small = np.where(-b > 0, 2.0 * c / (-b + sq), (-b - sq) / (2.0 * a))
    return small


def operating_curve(params: VanDeVusseParams = VDV_TRUE, n: int = 50):
    """The left branch of the steady-state curve: ``n`` points equally spaced in ``D`` up to the peak.

    ``D`` runs over ``D_top / n, 2 D_top / n, ..., D_top`` with ``D_top`` the
    peak's ``D`` (or ``D_max`` if smaller), so every row is a steady state
    with ``cB > 0`` that :meth:`VanDeVusse.steady_state` accepts.  Computed
    from ``D`` (``cA`` the positive root of ``cA' = 0``,
    ``cB = k1 cA / (k2 + D)``), independently of
    :meth:`VanDeVusse.steady_state`.

    Returns
    -------
    dict of ndarray, each ``(n,)``
        ``"D"`` [1/h], ``"cA"``, ``"cB"`` [mol/L] and
        ``"zero_dynamics_eigenvalue"`` [1/s], the analytic
        ``d/dcA [-k1 cA - k3 cA^2 + D*(cA) (cA0 - cA)] / 3600`` with
        ``D*(cA) = (k1 cA - k2 cB) / cB``: positive on the whole branch
        (non-minimum phase), 0 at the peak.
    """
    n = int(n)
    if n < 1:
        raise ValueError(f"operating_curve: n must be >= 1 (got {n!r})")
    D_top = min(peak(params)[0], params.D_max)
    D = D_top * np.arange(1, n + 1) / n
    cA = _ca_of_d(params, D)
    cB = params.k1 * cA / (params.k2 + D)
    lam = _zd_eigenvalue_per_hour(params, cA, cB) / SECONDS_PER_HOUR
    return {"D": D, "cA": cA, "cB": cB, "zero_dynamics_eigenvalue": lam}


class VanDeVusse(Plant):
    """The isothermal van de Vusse CSTR, ``x = (cA, cB)``, ``u = D`` [1/h], ``y = cB`` (left branch).

    Use :func:`van_de_vusse` to build one.  All methods accept leading
    batch axes.  ``f`` and ``g`` are in mol/(L s) (the per-hour model divided
    by 3600, see the module docstring).

    Attributes
    ----------
    D_peak, cA_peak, cB_peak : float
        The peak of the steady-state curve (:func:`peak`).
    y_min, y_max : array of 1 float
        ``0`` and the largest ``cB`` attainable on the left branch within
        ``[0, D_max]`` (the peak ``cB`` unless ``D_max < D_peak``).
    """

    states = (Signal("cA", "mol/L", "concentration of A"), Signal("cB", "mol/L", "concentration of B"))
    inputs = (Signal("D", "1/h", "dilution rate F/V"),)
    outputs = (Signal("cB", "mol/L", "concentration of B"),)
    output_index = (1,)
    zda_sign = ("cA", +1)
    disturbance_inputs = (Signal("cA0", "mol/L", "change of the feed concentration of A"),)
    Params = VanDeVusseParams
    param_docs = {"k1": Param(None, "rate constant of A -> B", type="number", unit="1/h", low=0, low_open=True),
                  "k2": Param(None, "rate constant of B -> C", type="number", unit="1/h", low=0, low_open=True),
                  "k3": Param(None, "rate constant of 2 A -> D", type="number", unit="L/(mol h)", low=0, low_open=True),
                  "cA0": Param(None, "feed concentration of A", type="number", unit="mol/L", low=0, low_open=True),
                  "D_max": Param(None, "highest dilution rate (the lowest is 0)", type="number", unit="1/h", low=0,
                                 low_open=True)}

    def __init__(self, params: VanDeVusseParams = VDV_TRUE):
        if not isinstance(params, VanDeVusseParams):
            raise TypeError(f"params must be a VanDeVusseParams (got {type(params).__name__})")
        self.params = params
        self.D_peak, self.cA_peak, self.cB_peak = peak(params)
        self.u_min = np.zeros(1)
        self.u_max = np.full(1, float(params.D_max))
        self.y_min = np.zeros(1)
        if params.D_max >= self.D_peak:
            self._cB_top = self.cB_peak
        else:  # the input limit cuts the left branch before the peak
            cA = float(_ca_of_d(params, params.D_max))
            self._cB_top = params.k1 * cA / (params.k2 + params.D_max)
        self.y_max = np.full(1, float(self._cB_top))

    def __repr__(self):
        return f"VanDeVusse({self.params!r})"

    # --- the model --------------------------------------------------------------------------
    def f(self, x):
        """Drift ``(-k1 cA - k3 cA^2, k1 cA - k2 cB) / 3600``, ``(..., 2)`` [mol/(L s)]."""
        p = self.params
        x = np.asarray(x, float)
        cA, cB = x[..., 0], x[..., 1]
        return np.stack([-p.k1 * cA - p.k3 * cA * cA, p.k1 * cA - p.k2 * cB], axis=-1) / SECONDS_PER_HOUR

    def g(self, x):
        """Input matrix ``((cA0 - cA), -cB) / 3600``, ``(..., 2, 1)`` [mol/L per (1/h) per s]."""
        x = np.asarray(x, float)
        cA, cB = x[..., 0], x[..., 1]
        return np.stack([self.params.cA0 - cA, -cB], axis=-1)[..., None] / SECONDS_PER_HOUR

    def disturbance_rhs(self, x, u, w):
        """A feed-concentration change ``w = (dcA0,)`` [mol/L] adds ``D dcA0`` to ``cA'`` (``D`` the dilution rate)."""
        D = np.clip(np.asarray(u, float)[..., 0], self.u_min[0], self.u_max[0])
        dca = D * np.asarray(w, float)[..., 0] / SECONDS_PER_HOUR
        return np.stack([dca, np.zeros_like(dca)], axis=-1)

    def project(self, x):
        """Concentrations are ``>= 0``."""
        return np.maximum(x, 0.0)

    # --- steady states ------------------------------------------------------------------------
    def steady_state(self, y_star):
        """``(x*, u*)`` holding ``cB = y_star`` on the left branch of the steady-state curve.

        Parameters
        ----------
        y_star : array_like, shape (..., 1)
            ``cB*`` [mol/L].

        Returns
        -------
        x_star : ndarray, shape (..., 2)
            ``(cA*, cB*)``; ``cA*`` is the smaller root of the quadratic of
            :func:`peak`, i.e. the branch left of the peak (smaller ``D``).
        u_star : ndarray, shape (..., 1)
            ``D* = cA* (k1 + k3 cA*) / (cA0 - cA*)`` [1/h].

        Raises
        ------
        PlantError
            If ``cB* <= 0``, ``cB*`` is above the peak of the steady-state
            curve (no steady state), or ``D*`` lies outside ``[0, D_max]``.
        """
        p = self.params
        y = np.asarray(y_star, float)
        if y.shape[-1:] != (1,):
            raise PlantError(f"{self.name}: the set-point is cB, an array with a trailing axis of length 1 "
                             f"(got shape {y.shape})")
        cB = y[..., 0]
        if not np.all(np.isfinite(cB)):
            raise PlantError(f"{self.name}: cB* must be finite (got {cB.tolist()})")
        if np.any(cB <= 0):
            bad = float(cB[cB <= 0].ravel()[0])
            raise PlantError(f"{self.name}: cB* = {bad:g} mol/L has no steady state: cB* must be > 0 mol/L "
                             f"(the maximum attainable cB is {self.cB_peak:.6g} mol/L, at D = {self.D_peak:.6g} 1/h)")
        tol = 1e-12 * self.cB_peak
        if np.any(cB > self.cB_peak + tol):
            bad = float(cB[cB > self.cB_peak + tol].ravel()[0])
            raise PlantError(f"{self.name}: cB* = {bad:.6g} mol/L has no steady state: it is above the peak of "
                             f"the steady-state curve, the maximum attainable cB = {self.cB_peak:.6g} mol/L "
                             f"(at D = {self.D_peak:.6g} 1/h)")
        cA = left_branch_ca(p, np.minimum(cB, self.cB_peak))
        D = _d_of_ca(p, cA)
        if np.any((D < 0) | (D > p.D_max)):
            bad = (D < 0) | (D > p.D_max)
            i = np.flatnonzero(bad.ravel())[0]
            raise PlantError(f"{self.name}: cB* = {float(cB.ravel()[i]):.6g} mol/L needs D* = "
                             f"{float(D.ravel()[i]):.6g} 1/h, outside the input limits [0, {p.D_max:g}] 1/h "
                             f"(the largest cB within them is {self._cB_top:.6g} mol/L)")
        return np.stack([cA, cB], axis=-1), D[..., None]

    def steady_input(self, y_star, *, check=True):
        """The steady dilution rate ``D*`` holding ``cB = y_star`` (the PI's feedforward).

        With ``check=False`` (a noisy measurement) ``cB`` is clipped into ``(0, y_max]`` and nothing is
        checked: the same numbers as :meth:`steady_state` of the clipped value, in plain numpy operations,
        so that the compiled back end can trace it.
        """
        if check:
            return self.steady_state(y_star)[1]
        lo, hi = self.y_min, self.y_max
        cB = np.clip(np.asarray(y_star, float), lo + 1e-9 * (1 + abs(lo)), hi)[..., 0]
        return _d_of_ca(self.params, left_branch_ca(self.params, np.minimum(cB, self.cB_peak)))[..., None]

    def steady_gain(self, y_star):
        """Steady-state gain ``d cB / d D`` [mol/L per 1/h] at the steady state of ``y_star`` (left branch: > 0).

        From ``cB = k1 cA / (k2 + D)`` and ``d cA / d D = (cA0 - cA) / (k1 + 2 k3 cA + D)``.
        """
        p = self.params
        x, u = self.steady_state(y_star)
        cA, cB, D = x[..., 0], x[..., 1], u[..., 0]
        dcA = (p.cA0 - cA) / (p.k1 + 2.0 * p.k3 * cA + D)
        return ((p.k1 * dcA - cB) / (p.k2 + D))[..., None]


def van_de_vusse(params: VanDeVusseParams = VDV_TRUE) -> VanDeVusse:
    """The van de Vusse CSTR with the given parameters (``VDV_TRUE`` by default).

    Examples
    --------
    >>> plant = van_de_vusse()
    >>> x_star, u_star = plant.steady_state([1.117])
    >>> round(float(u_star[0]), 2), round(float(x_star[0]), 3)
    (34.28, 3.0)
    """
    return VanDeVusse(params)
