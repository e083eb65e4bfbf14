"""The signal attack: injections on the actuators and the sensors given by their values on a grid over the attack
window (a basis of piecewise-linear time functions), optionally with the readback spoofed; the family the
worst-case search (:mod:`rzda_compare.attack_search`) explores.

``alpha(t) = sum_j a_j phi_j(t)`` and ``beta(t) = sum_j b_j phi_j(t)`` on ``onset <= t < end``, with ``phi_j``
the hat functions on ``n_basis`` knots spread evenly from the onset to the end (``phi_j(knot_i) = 1`` if ``i =
j``, else 0, linear in between): the signal at a knot is its coefficient and it is linear between two knots.  The
coefficients may differ per run (``(B, n_basis, m)``), so that a search evaluates a population of attacks as one
batch of runs (each candidate on the same runs: the same noise, common random numbers).

It is open-loop: it reads nothing of the loop, and on the compiled back end its whole signal is computed before
the loop and read there per run.

References
----------
.. [1] A. Teixeira, I. Shames, H. Sandberg, K.H. Johansson, "A secure control framework for resource-limited
   adversaries", Automatica 51, 2015 (the attack signals of an adversary with disruption resources).
"""

from __future__ import annotations

import numpy as np

from .attacks import WINDOW, Attack
from .base import Param, ParamError
from .resources import Resources

__all__ = ["SignalAttack", "hat_basis"]


def hat_basis(t, onset, end, n_basis):
    """The hat functions at the samples ``t``: ``(N, n_basis)``, zero outside ``[onset, end)``."""
    t = np.asarray(t, float)
    knots = np.linspace(float(onset), float(end), int(n_basis))
    width = knots[1] - knots[0]
    phi = np.clip(1.0 - np.abs(t[:, None] - knots[None, :]) / width, 0.0, None)
    phi[(t < float(onset) - 1e-9) | (t >= float(end) - 1e-9)] = 0.0
    return phi


class SignalAttack(Attack):
    """Injections given by their coefficients on :func:`hat_basis`, one set for every run or one per run.

    Parameters
    ----------
    onset, end : float
        Attack window [s].
    n_basis : int
        Knots of the basis over the window (at least 2).
    alpha : array, optional
        Actuator coefficients ``(n_basis, m)`` or, per run, ``(B, n_basis, m)`` [input unit]; unset: the
        actuators are not written.
    beta : array, optional
        Sensor coefficients ``(n_basis, p)`` or ``(B, n_basis, p)`` [output unit]; unset: the sensors are not written.
    readback : {"none", "command", "replay"}
        What the readback shows during the attack: the truth, the controller's command (the injection hidden), or
        the recording of the ``record`` seconds before the onset.
    record : float
        ``replay``: length of the recording [s].
    """

    open_loop = True
    model_knowledge = "none"
    parameters = {
        **WINDOW,
        "n_basis": Param(20, "knots of the piecewise-linear basis over the window", low=2, type="integer"),
        "alpha": Param(None, "actuator coefficients (n_basis, m), or per run (B, n_basis, m)", unit="input unit",
                       type="numbers", nullable=True),
        "beta": Param(None, "sensor coefficients (n_basis, p), or per run (B, n_basis, p)", unit="output unit",
                      type="numbers", nullable=True),
        "readback": Param("none", "what the readback shows during the attack: the truth, the controller's command, "
                          "or the recording before the onset", choices=("none", "command", "replay")),
        "record": Param(100.0, "replay: length of the recording of the readback before the onset", unit="s", low=0,
                        low_open=True),
    }

    @classmethod
    def _check_params(cls, v, path):
        super()._check_params(v, path)
        if v.get("alpha") is None and v.get("beta") is None and v.get("readback", "none") == "none":
            raise ParamError(f"{path}.alpha", "a signal attack writes something: give alpha, beta or a readback")

    def resources(self):
        """No model; reads nothing (``u_p`` to replay the readback); writes the channels it has coefficients for
        (the actuators when it has none)."""
        writes = tuple(ch for ch, c in (("actuators", self.alpha), ("sensors", self.beta)) if c is not None)
        if self.readback != "none":
            writes += ("readback",)
        return Resources(model="none", reads=("u_p",) if self.readback == "replay" else (),
                         writes=writes or ("actuators",))

    def skip(self, model):
        """Without coefficients there is no signal to run (the search gives them)."""
        if self.alpha is None and self.beta is None:
            return "a signal attack runs the coefficients it is given (alpha, beta); it has none"
        return None

    def _coefficients(self, name, width, n_runs):
        c = getattr(self, name)
        if c is None:
            return None
        c = np.asarray(c, float)
        n = int(self.n_basis)
        if c.shape == (n, width):
            c = np.broadcast_to(c, (n_runs, n, width))
        if c.shape != (n_runs, n, width):
            raise ValueError(f"SignalAttack.{name} must have shape ({n}, {width}) or ({n_runs}, {n}, {width}) for "
                             f"{n_runs} run(s) (got {c.shape})")
        return c

    def _reset(self, setup, rng):
        m, p = setup.model.n_inputs, setup.model.n_outputs
        self.a_ = self._coefficients("alpha", m, setup.n_runs)
        self.b_ = self._coefficients("beta", p, setup.n_runs)
        self.knots_ = np.linspace(float(self.onset), float(self.end), int(self.n_basis))

    def _phi(self, t):
        return hat_basis(np.array([t]), self.onset, self.end, self.n_basis)[0]

    def signal(self, t, r, y):
        if hasattr(self, "setup_"):
            self.t_ = float(t)
        return super().signal(t, r, y)

    def _start(self, x_star, y):
        pass

    def _alpha(self, y):
        if self.a_ is None:
            return np.zeros((self.setup_.n_runs, self.setup_.model.n_inputs))
        return np.matmul(self._phi(self.t_)[None, None], self.a_)[:, 0]

    def _beta(self, t, r, y):
        return np.matmul(self._phi(t)[None, None], self.b_)[:, 0]

    def _advance(self, y, u_p):
        pass

    def run_signals(self, t):
        """The whole signals at the samples ``t``: ``alpha`` ``(N, B, m)`` and ``beta`` ``(N, B, p)`` (``None`` when
        the sensors are not written), the same values :meth:`signal` and :meth:`sensor_signal` give."""
        phi = hat_basis(t, self.onset, self.end, self.n_basis)  # (N, n)
        st = self.setup_

        def time_major(c):  # (B, N, k) by one matrix product per run, then (N, B, k)
            return np.ascontiguousarray(np.swapaxes(np.matmul(phi[None], c), 0, 1))

        alpha = np.zeros((len(t), st.n_runs, st.model.n_inputs)) if self.a_ is None else time_major(self.a_)
        return alpha, None if self.b_ is None else time_major(self.b_)

    def readback_view(self, t, u_m, u_p, u_c):
        """The readback the detectors read (:func:`~rzda_compare.readback_attack.rewrite_readback`)."""
        from .readback_attack import rewrite_readback

        return rewrite_readback(self, self.readback, t, u_m, u_p, u_c, self.record)
