"""Attack generators: the robust zero-dynamics attack of paper eq. (2).

References
----------
.. [1] Behnia et al., arXiv 2506.03298 (2025), eq. (nonlinearattack).
.. [2] G. Park, C. Lee, H. Shim, Y. Eun, K.H. Johansson, "Stealthy adversaries
   against uncertain cyber-physical systems: threat of robust zero-dynamics
   attack", IEEE TAC 64(12), 2019.
"""

from __future__ import annotations

import numpy as np

from .plants.four_tank import NOMINAL, FourTank, FourTankParams

__all__ = ["RobustZDA", "DisclosureZDA", "rk4_autonomous"]


def rk4_autonomous(f, y, h, n, project=None):
    """``n`` classical RK4 steps of size ``h`` for ``y' = f(y)``, each followed by ``project`` if given."""
    for _ in range(n):
        k1 = f(y)
        k2 = f(y + 0.5 * h * k1)
        k3 = f(y + 0.5 * h * k2)
        k4 = f(y + h * k3)
        y = y + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
        if project is not None:
            y = project(y)
    return y


class RobustZDA:
    """Open-loop robust zero-dynamics attack (paper eq. 2, corrected).

    ``delta' = H_n(delta + z*_n, x*)``,
    ``alpha = -G_n^{-1} (F_n(delta + z*_n, x*) - F_n(z*_n, x*))``,
    active on ``onset <= t < end``.

    The printed second term is ``F_n(z*, x*)``; at ``delta = 0`` that makes
    ``alpha`` jump by ``F_n(z*_n, x*) - F_n(z*, x*)`` at onset, visible at
    once in the output.  With ``F_n(z*_n, x*)`` (DESIGN.md errata) ``alpha``
    starts at 0 and grows along the unstable nominal zero dynamics.

    Parameters
    ----------
    onset, end : float
        Attack window [s].
    delta0 : float or sequence of 2 floats
        Initial offset ``delta(onset)`` [cm, z coordinates].  A float is a
        signed length along the unstable eigenvector of the nominal zero
        dynamics at ``(z*_n, x*)``, normalised so that a positive value
        lowers upper tank 3 (``h3``) of the nominal model.  The default
        ``0.05`` empties tank 3 of the paper's plant at t = 922 s in scenario
        A (Ts = 0.25 s: 921.5 s), while ``max|x - r|`` is 0.14 cm up to 800 s and
        0.81 cm up to the moment the tank is empty: the robust ZDA is not
        exactly invisible on the mismatched plant, and its output trace grows
        with the attack.
    x_star : None or sequence of 2 floats
        The attacker's operating point; ``None`` takes the reference at onset.
    model : FourTank or FourTankParams
        The attacker's nominal model (``NOMINAL`` by default).
    """

    def __init__(self, onset=700.0, end=1000.0, delta0=0.05, x_star=None, model=None):
        onset = float(onset)
        end = float(end)
        if not (np.isfinite(onset) and onset >= 0):
            raise ValueError(f"attack.onset must be a finite time >= 0 (got {onset!r})")
        if not end > onset:
            raise ValueError(f"attack.onset must be < attack.end (got {onset:g} >= {end:g})")
        self.onset = onset
        self.end = end
        self.delta0 = delta0
        self.x_star = x_star
        if model is None:
            model = NOMINAL
        if isinstance(model, FourTankParams):
            model = FourTank(model)
        self.model = model

    def __repr__(self):
        return (f"RobustZDA(onset={self.onset:g}, end={self.end:g}, delta0={self.delta0!r}, "
                f"x_star={self.x_star!r})")

    def observe(self, u_p, Ts):
        """Before the onset: what the attacker sees of the loop (the open-loop attack needs nothing)."""

    def unstable_direction(self, x_star):
        """Unit unstable eigenvector of ``dH_n/dz`` at ``(z*_n, x*)``, sign: lowers ``h3``."""
        z_n, _ = self.model.steady_state(x_star)
        J = self.model.zero_dynamics_jacobian(z_n, x_star)
        ev, V = np.linalg.eig(J)
        k = int(np.argmax(ev.real))
        if ev[k].real <= 0:
            raise ValueError(f"the nominal zero dynamics at x*={list(x_star)} have no unstable mode; "
                             "a zero-dynamics attack needs a non-minimum-phase model")
        v = V[:, k].real
        v = v / np.linalg.norm(v)
        return -v if v[0] > 0 else v

    def start(self, x_star, n_runs, y=None):
        """Attack state at onset for ``n_runs`` runs: ``(delta, x_star, z_star_n)`` (``y`` is not used)."""
        x_star = np.asarray(x_star, float)
        z_n, _ = self.model.steady_state(x_star)
        return np.tile(self._delta0(x_star), (n_runs, 1)), x_star, z_n

    def _delta0(self, x_star):
        if np.ndim(self.delta0) == 0:
            return float(self.delta0) * self.unstable_direction(x_star)
        d0 = np.asarray(self.delta0, float)
        if d0.shape != (2,):
            raise ValueError(f"attack.delta0 must be a number or 2 numbers (got {self.delta0!r})")
        return d0

    def alpha(self, state, y=None):
        """Attack signal for attack state ``(delta, x_star, z_n)`` (paper eq. 2, corrected second term)."""
        delta, x_star, z_n = state
        m = self.model
        dF = m.F(delta + z_n, x_star) - m.F(z_n, x_star)
        return -dF / m.g_diag

    def advance(self, state, y, u_p, h, n):
        """Integrate the attacker's copy of the nominal zero dynamics over ``n`` RK4 steps of ``h``."""
        delta, x_star, z_n = state
        return rk4_autonomous(lambda d: self.model.H(d + z_n, x_star), delta, h, n), x_star, z_n


class DisclosureZDA(RobustZDA):
    """Robust ZDA with disclosure resources (Park et al., IEEE TAC 2019), per output channel.

    The attacker reads the measured output ``y`` and the actual plant input
    ``u_p``.  Its copy of the nominal zero dynamics is driven by the
    measured output instead of the fixed ``x*``:

        ``delta' = H_n(delta + z*_n, y)``,
        ``alpha_0 = -G_n^{-1} (F_n(delta + z*_n, y) - F_n(z*_n, y))``,

    and a first-order disturbance observer per output channel (time
    constant ``tau``; the relative degree is 1) estimates what the nominal
    model misses in the output dynamics,

        ``p' = F_n(delta + z*_n, y) + G_n u_p + (y - p) / tau``,  ``d_hat = (y - p) / tau``.

    The attack cancels the *change* of that discrepancy since onset:
    ``alpha = alpha_0 - G_n^{-1} (d_hat - d_0)``, where
    ``d_0 = -F_n(z*_n, x*) - G_n u_bar`` is the discrepancy of the loop at
    rest, with ``u_bar`` the plant input averaged (exponentially, time
    constant ``observe_window``) before the onset; the observer starts there.
    Under the paper's mismatch ``d_0`` is volts' worth; cancelling it too
    would shift the loop's steady input at onset, which is not stealthy.
    What is cancelled is the part of the attack's effect on the true plant
    that the nominal model does not predict.  Without noise the true output
    then stays nearer ``x*`` early on than under the open-loop eq. (2); with
    noisy ``y`` the observer passes about ``sigma / (tau G_n)`` volts of
    noise into ``alpha`` (0.4 V at 0.1 cm), which an input residual sees.

    With ``drive="reference"`` the zero-dynamics copy and ``alpha_0`` use
    ``x*`` instead of ``y`` (the open-loop eq. (2) plus the observer).

    Measured on scenario A without noise (``tau = 5 s``): driven by the
    output, ``max |y - r|`` is 0.040 cm over 700-850 s, but the observer also
    cancels the attack's own push on the true plant, so its zero dynamics
    hardly move early and the output drifts by 2.4 cm later.  Driven by
    ``x*``, ``max |y - r|`` is 0.56 cm until tank 3 runs dry at 970 s,
    against 0.81 cm (dry at 921.5 s) for eq. (2).

    Parameters
    ----------
    tau : float
        Disturbance-observer time constant [s].
    observe_window : float
        Time constant [s] of the attacker's average of ``u_p`` before the onset.
    drive : {"output", "reference"}
        What drives the attacker's zero-dynamics copy: the measured output
        (Park et al.) or the fixed ``x*``.
    onset, end, delta0, x_star, model
        As for :class:`RobustZDA`.
    """

    def __init__(self, onset=700.0, end=1000.0, delta0=0.05, x_star=None, model=None, tau=5.0,
                 observe_window=50.0, drive="output"):
        super().__init__(onset=onset, end=end, delta0=delta0, x_star=x_star, model=model)
        if not (np.isfinite(tau) and tau > 0):
            raise ValueError(f"attack.tau must be > 0 s (got {tau!r})")
        if drive not in ("output", "reference"):
            raise ValueError(f"attack.drive must be 'output' or 'reference' (got {drive!r})")
        self.drive = drive
        self.tau = float(tau)
        self.observe_window = float(observe_window)
        self._u_bar = None

    def observe(self, u_p, Ts):
        """Before the onset: the attacker's running average of the plant input (disclosure)."""
        u_p = np.asarray(u_p, float)
        if self._u_bar is None or self._u_bar.shape != u_p.shape:
            self._u_bar = u_p.copy()
        else:
            self._u_bar = self._u_bar + (Ts / self.observe_window) * (u_p - self._u_bar)

    def __repr__(self):
        return (f"DisclosureZDA(onset={self.onset:g}, end={self.end:g}, delta0={self.delta0!r}, "
                f"x_star={self.x_star!r}, tau={self.tau:g}, drive={self.drive!r})")

    def start(self, x_star, n_runs, y=None, u_p=None):
        """State ``(delta, p, d_0, x_star, z*_n)``; ``d_0`` needs the plant input (set at the first advance)."""
        x_star = np.asarray(x_star, float)
        z_n, _ = self.model.steady_state(x_star)
        p = np.tile(x_star, (n_runs, 1)) if y is None else np.array(y, dtype=float)
        return np.tile(self._delta0(x_star), (n_runs, 1)), p, None, x_star, z_n

    def _drive(self, y, x_star, shape):
        return np.broadcast_to(x_star, shape) if (y is None or self.drive == "reference") else y

    def alpha(self, state, y=None):
        delta, p, d0, x_star, z_n = state
        m = self.model
        yd = self._drive(y, x_star, delta.shape)
        y = np.broadcast_to(x_star, delta.shape) if y is None else y
        a0 = -(m.F(delta + z_n, yd) - m.F(z_n, yd)) / m.g_diag
        if d0 is None:  # the onset sample: the observer has not moved yet
            return a0
        return a0 - ((y - p) / self.tau - d0) / m.g_diag

    def advance(self, state, y, u_p, h, n):
        delta, p, d0, x_star, z_n = state
        m = self.model
        if d0 is None:  # discrepancy of the loop at rest, from what the attacker saw before the onset
            u_bar = u_p if self._u_bar is None else self._u_bar
            d0 = -m.F(z_n, np.broadcast_to(x_star, y.shape)) - m.g_diag * u_bar
            p = y - self.tau * d0

        yd = self._drive(y, x_star, delta.shape)

        def f(s):
            d, q = s[:, :2], s[:, 2:]
            return np.concatenate([m.H(d + z_n, yd), m.F(d + z_n, yd) + m.g_diag * u_p + (y - q) / self.tau],
                                  axis=1)

        s = rk4_autonomous(f, np.concatenate([delta, p], axis=1), h, n)
        return s[:, :2], s[:, 2:], d0, x_star, z_n
