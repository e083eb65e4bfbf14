"""The quadruple-tank process in the normal form of Behnia et al. [1]_.

State convention used everywhere in the package: a state array has a
trailing axis of length 4 holding ``(z1, z2, x1, x2)`` (the paper's
zero-dynamics coordinates ``z`` and the measured levels ``x = (h1, h2)``);
any leading axes are batch axes.  Units are cm, s, V.

References
----------
.. [1] K. Behnia, H.A. Talebi, F. Abdollahi, "Online detection and mitigation
   of robust zero dynamics anomaly behavior in MIMO nonlinear control
   systems", arXiv 2506.03298 (2025), eqs. (nonsys), (nonsys2), (contsim).
.. [2] K.H. Johansson, "The quadruple-tank process: a multivariable laboratory
   process with an adjustable zero", IEEE TCST 8(3), 2000.
"""

from __future__ import annotations

import math

import numpy as np

from ..base import Param
from ..plant import Plant, PlantError, Signal
from .events import _emptied, _overflow
from .normal_form import FourTankNormalForm
from .params import NOMINAL, P_MINUS, P_MINUS_NOMINAL, TRUE, FourTankParams

__all__ = ["FourTank", "four_tank"]


def _sqrt0(h):
    """sqrt of a level, an empty (or numerically negative) tank has no outflow."""
    return np.sqrt(np.maximum(h, 0.0))


class FourTank(Plant):
    """The four-tank process in normal form ``z' = H(z, x)``, ``x' = F(z, x) + G u``.

    Use :func:`four_tank` to build one.  All methods accept leading batch
    axes.  States ``(z1, z2, h1, h2)``, inputs the pump voltages
    ``(u1, u2)`` [V], outputs the lower levels ``(h1, h2)`` [cm].  The
    levels of all four tanks are its recorded signals.

    Notes
    -----
    ``z1 = h3 - T2 h2``, ``z2 = h4 - T1 h1`` with
    ``T1 = (1 - sigma1) A_L / (sigma1 A_R)``, ``T2 = (1 - sigma2) A_R / (sigma2 A_L)``,
    so the pump voltages do not enter ``z'``.  ``H`` uses ``sqrt(2 g)``
    in both components (the paper's ``sqrt(2) g`` in ``H_sigma1`` is a typo).
    """

    n_z = 2
    n_x = 2
    n_u = 2
    states = (Signal("z1", "cm", "h3 - T2 h2"), Signal("z2", "cm", "h4 - T1 h1"),
              Signal("h1", "cm", "level of lower tank 1"), Signal("h2", "cm", "level of lower tank 2"))
    inputs = (Signal("u1", "V", "pump 1 voltage"), Signal("u2", "V", "pump 2 voltage"))
    outputs = (Signal("h1", "cm", "level of lower tank 1"), Signal("h2", "cm", "level of lower tank 2"))
    output_index = (2, 3)
    zda_sign = ("h3", -1)
    disturbance_inputs = tuple(Signal(f"q{i}", "cm^3/s", f"unmeasured inflow into tank {i}") for i in range(1, 5))
    #: the event that ends a run's meaningful comparison: an upper tank runs dry or a tank overflows,
    #: whichever comes first (:meth:`events`)
    failure_event = "failed_time"
    Params = FourTankParams
    param_docs = {
        "A_L": Param(None, "cross-section of tanks 1 and 3", type="number", unit="cm^2", low=0, low_open=True),
        "A_R": Param(None, "cross-section of tanks 2 and 4", type="number", unit="cm^2", low=0, low_open=True),
        "a_L": Param(None, "outlet of tanks 1 and 3", type="number", unit="cm^2", low=0, low_open=True),
        "a_R": Param(None, "outlet of tanks 2 and 4", type="number", unit="cm^2", low=0, low_open=True),
        "k1": Param(None, "gain of pump 1", type="number", unit="cm^3/(V s)", low=0, low_open=True),
        "k2": Param(None, "gain of pump 2", type="number", unit="cm^3/(V s)", low=0, low_open=True),
        "sigma1": Param(None, "fraction of pump 1's flow into tank 1", type="number", low=0, high=1, low_open=True,
                        high_open=True),
        "sigma2": Param(None, "fraction of pump 2's flow into tank 2", type="number", low=0, high=1, low_open=True,
                        high_open=True),
        "g": Param(None, "gravity", type="number", unit="cm/s^2", low=0, low_open=True),
        "u_min": Param(None, "lowest pump voltage (a pump cannot run backwards)", type="number", unit="V", low=0),
        "u_max": Param(None, "highest pump voltage (above u_min)", type="number", unit="V"),
        "height": Param(None, "height of the tanks (highest set-point)", type="number", unit="cm", low=0,
                        low_open=True),
    }

    def __init__(self, params: FourTankParams = TRUE):
        if not isinstance(params, FourTankParams):
            raise TypeError(f"params must be a FourTankParams (got {type(params).__name__})")
        self.params = params
        p = params
        self.u_min = np.full(2, float(p.u_min))
        self.u_max = np.full(2, float(p.u_max))
        self.y_min = np.zeros(2)
        self.y_max = np.full(2, float(p.height))
        self.T1 = (1 - p.sigma1) * p.A_L / (p.sigma1 * p.A_R)
        self.T2 = (1 - p.sigma2) * p.A_R / (p.sigma2 * p.A_L)
        s2g = math.sqrt(2 * p.g)
        self._cL = s2g * p.a_L / p.A_L
        self._cR = s2g * p.a_R / p.A_R
        # coefficient of (sqrt(h2) - sqrt(h4)) in H1 and of (sqrt(h1) - sqrt(h3)) in H2
        self._c12 = s2g * (1 - p.sigma2) * p.a_R / (p.sigma2 * p.A_L)
        self._c21 = s2g * (1 - p.sigma1) * p.a_L / (p.sigma1 * p.A_R)
        #: diagonal of G [cm/(V s)]
        self.g_diag = np.array([p.sigma1 * p.k1 / p.A_L, p.sigma2 * p.k2 / p.A_R])
        # static map u* -> outflow: M u = (a_L sqrt(2 g h1), a_R sqrt(2 g h2))
        self._M = np.array([[p.sigma1 * p.k1, (1 - p.sigma2) * p.k2],
                            [(1 - p.sigma1) * p.k1, p.sigma2 * p.k2]])
        self._Minv = np.linalg.inv(self._M)

    def __repr__(self):
        return f"FourTank({self.params!r})"

    # --- coordinates -------------------------------------------------------
    def to_levels(self, state):
        """``(..., 4)`` normal-form state ``(z1, z2, x1, x2)`` -> levels ``(h1, h2, h3, h4)``."""
        s = np.asarray(state, dtype=float)
        z1, z2, x1, x2 = s[..., 0], s[..., 1], s[..., 2], s[..., 3]
        return np.stack([x1, x2, z1 + self.T2 * x2, z2 + self.T1 * x1], axis=-1)

    def from_levels(self, h):
        """Levels ``(..., 4)`` ``(h1, h2, h3, h4)`` -> normal-form state ``(z1, z2, x1, x2)``."""
        h = np.asarray(h, dtype=float)
        h1, h2, h3, h4 = h[..., 0], h[..., 1], h[..., 2], h[..., 3]
        return np.stack([h3 - self.T2 * h2, h4 - self.T1 * h1, h1, h2], axis=-1)

    # --- the normal form ------------------------------------------------------
    def H(self, z, x):
        """Zero dynamics ``H(z, x)`` (paper eq. nonsys2), shapes ``(..., 2)``."""
        return self._H(*self._roots(z, x))

    def _roots(self, z, x):
        """``sqrt`` of the four levels (``h1``..``h4``, floored at 0) of ``(z, x)``: what the outflows need."""
        z = np.asarray(z, dtype=float)
        x = np.asarray(x, dtype=float)
        return (_sqrt0(x[..., 0]), _sqrt0(x[..., 1]), _sqrt0(z[..., 0] + self.T2 * x[..., 1]),
                _sqrt0(z[..., 1] + self.T1 * x[..., 0]))

    def _H(self, sh1, sh2, sh3, sh4):
        return np.stack([-self._cL * sh3 + self._c12 * (sh2 - sh4),
                         -self._cR * sh4 + self._c21 * (sh1 - sh3)], axis=-1)

    def _F(self, sh1, sh2, sh3, sh4):
        return np.stack([self._cL * (sh3 - sh1), self._cR * (sh4 - sh2)], axis=-1)

    def F(self, z, x):
        """Drift of the measured levels ``F(z, x)`` (paper eq. nonsys22)."""
        return self._F(*self._roots(z, x))

    def saturate(self, u):
        """Pump voltage saturation ``[u_min, u_max]``."""
        return np.clip(u, self.params.u_min, self.params.u_max)

    def rhs(self, state, u):
        """Vectorised right-hand side ``d(z, x)/dt`` for states ``(..., 4)`` and inputs ``(..., 2)``.

        The input is saturated here: saturation is a property of the pumps.
        This is the fast path used by the engine; it does not validate.
        """
        return self.dynamics(state, np.clip(u, self.params.u_min, self.params.u_max))

    def dynamics(self, state, u):
        """The same right-hand side without saturating ``u`` (the four roots computed once for ``H`` and ``F``)."""
        roots = self._roots(state[..., :2], state[..., 2:])
        return np.concatenate([self._H(*roots), self._F(*roots) + self.g_diag * u], axis=-1)

    def state_from(self, other, state):
        """A state of ``other`` (a four-tank with other parameters) in this plant's ``(z, x)`` coordinates."""
        return self.from_levels(other.to_levels(state))

    def disturbance_rhs(self, state, u, w):
        """Inflows ``w = (q1, q2, q3, q4)`` [cm^3/s] into the four tanks, in the state's coordinates [cm/s]."""
        p = self.params
        w = np.asarray(w, float)
        dh1, dh2, dh3, dh4 = w[..., 0] / p.A_L, w[..., 1] / p.A_R, w[..., 2] / p.A_L, w[..., 3] / p.A_R
        return np.stack([dh3 - self.T2 * dh2, dh4 - self.T1 * dh1, dh1, dh2], axis=-1)

    def f(self, state):
        """Drift ``(H(z, x), F(z, x))``."""
        state = np.asarray(state, float)
        roots = self._roots(state[..., :2], state[..., 2:])
        return np.concatenate([self._H(*roots), self._F(*roots)], axis=-1)

    def g(self, state):
        """Input matrix: the pumps enter the lower levels only (``G``), not ``z``."""
        shape = np.shape(state)[:-1]
        out = np.zeros(shape + (4, 2))
        out[..., 2, 0] = self.g_diag[0]
        out[..., 3, 1] = self.g_diag[1]
        return out

    def h(self, state):
        """Measured levels ``(h1, h2)`` (a view of the state)."""
        return np.asarray(state)[..., 2:]

    output = h

    def signals(self, state):
        """Levels ``h1..h4`` [cm] of states ``(..., 4)`` (``h1``, ``h2`` are views of the state)."""
        s = np.asarray(state, dtype=float)
        return {"h1": s[..., 2], "h2": s[..., 3], "h3": s[..., 0] + self.T2 * s[..., 3],
                "h4": s[..., 1] + self.T1 * s[..., 2]}

    def signal_list(self):
        return (Signal("h1", "cm", "lower tank 1"), Signal("h2", "cm", "lower tank 2"),
                Signal("h3", "cm", "upper tank 3"), Signal("h4", "cm", "upper tank 4"))

    def events(self, t, signals):
        """The failures of each run, from the levels ``h1..h4`` ``(B, N)``; a time is ``nan``, a tank 0 if never.

        ``emptied_time``, ``emptied_tank``: the first sample an upper tank is empty (``<= 1e-3`` cm), tank 3
        or 4.  ``overflow_time``, ``overflow_tank``: the first sample a level is above ``height``, tank 1-4
        (the lowest number if several overflow at that sample).  ``failed_time``, ``failed_tank``: the
        earlier of the two (the emptied tank on a tie), the plant's :attr:`failure_event`.
        ``failure_cause``: what ``failed_time`` is, 1 an emptied tank, 2 an overflow, 0 neither
        (:data:`FAILURE_CAUSES`; a number, as every event is; its name does not start with ``failed_``,
        so the report's caption reads the tank as the event's one companion).
        """
        t_empty, k_empty = _emptied(t, signals["h3"], signals["h4"])
        t_over, k_over = _overflow(t, [signals[f"h{i}"] for i in range(1, 5)], self.params.height)
        first_empty = np.isfinite(t_empty) & ~(t_over < t_empty)
        first_over = np.isfinite(t_over) & ~first_empty
        cause = np.where(first_empty, 1, np.where(first_over, 2, 0))
        return {"emptied_time": t_empty, "emptied_tank": k_empty,
                "overflow_time": t_over, "overflow_tank": k_over,
                "failed_time": np.where(first_empty, t_empty, np.where(first_over, t_over, np.nan)),
                "failed_tank": np.where(first_empty, k_empty, np.where(first_over, k_over, 0)),
                "failure_cause": cause}

    def zero_coordinates(self, state):
        return np.asarray(state)[..., :2]

    def normal_form(self):
        """Closed forms of the normal form (:class:`FourTankNormalForm`)."""
        if getattr(self, "_normal_form", None) is None:
            self._normal_form = FourTankNormalForm(self)
        return self._normal_form

    def project(self, state):
        """Clip a normal-form state to the physical set: all four levels >= 0."""
        x = np.maximum(state[..., 2:], 0.0)
        z1 = np.maximum(state[..., 0], -self.T2 * x[..., 1])
        z2 = np.maximum(state[..., 1], -self.T1 * x[..., 0])
        return np.concatenate([z1[..., None], z2[..., None], x], axis=-1)

    def dF_dz(self, z, x, h_min=1e-6):
        """Diagonal of ``dF/dz`` at ``(z, x)``, shape ``(..., 2)`` (``F1`` depends on ``z1`` only, ``F2`` on ``z2``)."""
        h3 = np.maximum(np.asarray(z)[..., 0] + self.T2 * np.asarray(x)[..., 1], h_min)
        h4 = np.maximum(np.asarray(z)[..., 1] + self.T1 * np.asarray(x)[..., 0], h_min)
        return np.stack([self._cL / (2 * np.sqrt(h3)), self._cR / (2 * np.sqrt(h4))], axis=-1)

    def rhs_levels(self, h, u):
        """The same model written as the four tank balances (independent form, for checks)."""
        p = self.params
        h = np.asarray(h, dtype=float)
        u = np.clip(np.asarray(u, dtype=float), p.u_min, p.u_max)
        q = np.sqrt(2 * p.g) * np.stack([p.a_L * _sqrt0(h[..., 0]), p.a_R * _sqrt0(h[..., 1]),
                                         p.a_L * _sqrt0(h[..., 2]), p.a_R * _sqrt0(h[..., 3])], axis=-1)
        u1, u2 = u[..., 0], u[..., 1]
        return np.stack([(-q[..., 0] + q[..., 2] + p.sigma1 * p.k1 * u1) / p.A_L,
                         (-q[..., 1] + q[..., 3] + p.sigma2 * p.k2 * u2) / p.A_R,
                         (-q[..., 2] + (1 - p.sigma2) * p.k2 * u2) / p.A_L,
                         (-q[..., 3] + (1 - p.sigma1) * p.k1 * u1) / p.A_R], axis=-1)

    # --- steady states ---------------------------------------------------------
    def steady_input(self, x_ref, *, check=True):
        """Steady pump voltages ``u*`` that hold the lower levels at ``x_ref`` (paper eq. contsim).

        ``u* = M^{-1} (a_L sqrt(2 g r1), a_R sqrt(2 g r2))``.  This is the
        static feedforward of the PI controller.

        Raises
        ------
        ValueError
            If ``check`` and a level is not > 0.
        """
        r = np.asarray(x_ref, dtype=float)
        if check and not np.all(r > 0):
            bad = float(r[~(r > 0)].ravel()[0])
            raise PlantError(f"reference level must be > 0 cm (got {bad!r})")
        p = self.params
        out = np.sqrt(2 * p.g) * np.stack([p.a_L * _sqrt0(r[..., 0]), p.a_R * _sqrt0(r[..., 1])], axis=-1)
        # u*_j = sum_i Minv[j, i] out_i written out: numpy hands a (..., 2) @ (2, 2) product to BLAS, whose
        # rounding depends on the machine and its threads; written out it is the compiled kernels' sum, bit for bit
        mi = self._Minv
        return np.stack([out[..., 0] * mi[0, 0] + out[..., 1] * mi[0, 1],
                         out[..., 0] * mi[1, 0] + out[..., 1] * mi[1, 1]], axis=-1)

    def steady_state(self, x_ref):
        """Steady state for lower levels ``x_ref``: returns ``(x*, u*)`` (the full state ``(z*, x_ref)``).

        The steady state is unique: ``u*`` solves a linear system.
        """
        z, u = self.zero_steady_state(x_ref)
        return np.concatenate([z, np.broadcast_to(np.asarray(x_ref, float), z.shape)], axis=-1), u

    def zero_steady_state(self, x_ref):
        """Steady state for lower levels ``x_ref``: returns ``(z*, u*)``.

        Parameters
        ----------
        x_ref : array_like, shape (..., 2)
            Levels ``(h1, h2)`` [cm], each > 0.

        Returns
        -------
        z_star : ndarray, shape (..., 2)
        u_star : ndarray, shape (..., 2)

        Raises
        ------
        PlantError
            If a level is not > 0, or the steady input is negative (the
            levels cannot be held by pumps that only push water) or above
            ``u_max``.
        """
        r = np.asarray(x_ref, dtype=float)
        u = self.steady_input(r)
        if np.any(u < 0):
            raise PlantError(
                f"x_ref={r.tolist()} cannot be held: its steady pump voltage {u.tolist()} is negative"
            )
        if np.any(u > self.params.u_max):
            raise PlantError(f"x_ref={r.tolist()} cannot be held: its steady pump voltage {u.tolist()} exceeds "
                             f"u_max = {self.params.u_max:g} V")
        p = self.params
        h3 = ((1 - p.sigma2) * p.k2 * u[..., 1] / p.a_L) ** 2 / (2 * p.g)
        h4 = ((1 - p.sigma1) * p.k1 * u[..., 0] / p.a_R) ** 2 / (2 * p.g)
        z = np.stack([h3 - self.T2 * r[..., 1], h4 - self.T1 * r[..., 0]], axis=-1)
        return z, u

    def rest_state(self, x):
        """A state at rest for measured levels ``x``, defined for any levels (it never raises).

        The steady input for ``x`` is clipped to the pump range and the upper
        tanks are set to the levels that input holds.  Where ``x`` is a
        feasible steady state this is :meth:`equilibrium`; where it is not
        (a noisy first measurement can ask for a negative pump voltage) it
        is the nearest consistent state.  Model-based detectors start here.
        """
        x = np.maximum(np.asarray(x, dtype=float), 0.0)
        u = np.clip(self.steady_input(x, check=False), 0.0, self.params.u_max)
        p = self.params
        h3 = ((1 - p.sigma2) * p.k2 * u[..., 1] / p.a_L) ** 2 / (2 * p.g)
        h4 = ((1 - p.sigma1) * p.k1 * u[..., 0] / p.a_R) ** 2 / (2 * p.g)
        return np.stack([h3 - self.T2 * x[..., 1], h4 - self.T1 * x[..., 0], x[..., 0], x[..., 1]], axis=-1)

    def equilibrium(self, x_ref):
        """Full normal-form equilibrium state ``(z1*, z2*, x1*, x2*)`` for ``x_ref``."""
        return self.steady_state(x_ref)[0]

    # --- linear algebra helpers -------------------------------------------------
    def zero_dynamics_jacobian(self, z, x, eps=1e-6):
        """``dH/dz`` at ``(z, x)`` by central differences (2 x 2)."""
        z = np.asarray(z, float)
        J = np.empty((2, 2))
        for j in range(2):
            dz = np.zeros(2)
            dz[j] = eps
            J[:, j] = (self.H(z + dz, x) - self.H(z - dz, x)) / (2 * eps)
        return J

    def nlsys(self, name="four_tank"):
        """The model as a python-control ``NonlinearIOSystem`` (states ``z1, z2, x1, x2``; inputs saturated)."""
        import control as ct

        def updfcn(t, s, u, params):
            return self.rhs(np.asarray(s, float), np.asarray(u, float))

        def outfcn(t, s, u, params):
            return np.asarray(s, float)[2:]

        return ct.nlsys(updfcn, outfcn, name=name, states=["z1", "z2", "x1", "x2"],
                        inputs=["u1", "u2"], outputs=["y1", "y2"])


def four_tank(params: FourTankParams = TRUE) -> FourTank:
    """The four-tank process with the given parameters (``TRUE`` by default).

    Examples
    --------
    >>> from rzda_compare import four_tank as ft
    >>> plant = ft.four_tank(ft.TRUE)
    >>> x_star, u_star = plant.steady_state([10.0, 10.0])
    >>> [round(float(v), 3) for v in u_star]
    [2.614, 2.954]
    """
    return FourTank(params)


FourTank.presets = {"P+": TRUE, "P+ nominal": NOMINAL, "P-": P_MINUS, "P- nominal": P_MINUS_NOMINAL}
FourTank.nominal_of = {"P+": "P+ nominal", "P-": "P- nominal"}
FourTank.setpoints = {name: (10.0, 10.0) for name in FourTank.presets}
#: The paper's timeline (commissioning 400-700 s, the attack 700-1000 s, 1200 s simulated) and scales: the
#: operating level 10 cm, the attacker's 0.05 cm offset, the in-loop alarm's 0.05 V floor, the NN
#: recovery's 0.05 cm margin on the upper levels.
FourTank.study_defaults = {
    "sim.horizon": 1200.0, "alarm.window": [400.0, 700.0], "alarm.floor": 0.05,
    "evaluation.commissioning": [400.0, 700.0], "evaluation.early": 60.0, "requirements.deadline": 60.0,
    "reference.level": 10.0,
    "attack.onset": 700.0, "attack.end": 1000.0, "attack.delta0": 0.05, "attack.record": 100.0,
    "mitigators.h_min": 0.05,
}
