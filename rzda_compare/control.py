"""Controllers: the contract and the decentralised PI with static feedforward.

A controller's state (the integrators) is an array passed in and out, so
one controller object serves a whole batch of runs and also the detector's
copy of the loop (the paper's detector closes the nominal model with *the
same* controller).  It is built for a model: the feedforward is that
model's steady input at the reference.

References
----------
.. [1] Behnia et al., arXiv 2506.03298 (2025), eq. (contsim).
.. [2] K.J. Åström, T. Hägglund, *Advanced PID Control*, ISA 2006, §3.5
   (anti-windup by conditional integration).
"""

from __future__ import annotations

import numpy as np

from .base import Hyperparameters, Param
from .plant import Plant

__all__ = ["Controller", "PIController", "closed_loop_poles", "ANTI_WINDUP"]

ANTI_WINDUP = ("none", "conditional")


class Controller(Hyperparameters):
    """Base class of controllers: ``u = output(c, r, y)``, ``(u, c_next) = step(c, r, y, Ts)``.

    Subclasses store their hyperparameters in ``__init__`` (the model the
    feedforward comes from is one of them) and implement
    :meth:`initial_state`, :meth:`output` and :meth:`step`.
    """

    #: number of controller state entries per run
    n_state = 0

    def initial_state(self, u_target, r):  # pragma: no cover - abstract
        """Controller state whose output is ``u_target`` when ``y = r`` (a loop at rest)."""
        raise NotImplementedError

    def output(self, c, r, y):  # pragma: no cover - abstract
        raise NotImplementedError

    def step(self, c, r, y, Ts):  # pragma: no cover - abstract
        """Output for this sample and the state at the next one."""
        raise NotImplementedError

    def pi_form(self):
        """The controller's law as a decentralised PI, when it is one: what compiled paths run.

        Returns
        -------
        tuple of ndarray or None
            ``(kp, ki)`` (one gain per channel) when ``output`` is ``u_ff(r) + kp (r - y) + ki c`` and
            ``step`` integrates ``c' = r - y`` with no anti-windup; ``None`` otherwise (the default: the
            loop runs on numpy, and detectors that rebuild a PI refuse the controller).
        """
        return None


class PIController(Controller):
    """Decentralised PI with static feedforward, ``u = u_ff(r) + kp e + ki c``, ``c' = e``.

    The error is ``e = r - y`` (the paper prints ``y - r``, with which its
    gains give a diverging loop).  The feedforward is the steady input of
    ``model`` at the reference (paper eq. contsim).

    Parameters
    ----------
    kp, ki : sequence of floats, one per channel
        Diagonal proportional [input unit per output unit] and integral
        [same, per s] gains.
    model : Plant
        The model the feedforward is built from (the nominal model).
    feedforward : bool
        Use the static feedforward (default True).
    anti_windup : {"none", "conditional"}
        ``"conditional"``: a channel's integrator holds while its output is
        outside the model's input limits and the error would push it further.
    """

    parameters = {
        "kp": Param([1.0], "proportional gains, one per channel", unit="input unit per output unit", type="numbers"),
        "ki": Param([0.01], "integral gains, one per channel (non-zero)", unit="input unit per output unit per s",
                    type="numbers"),
        "feedforward": Param(True, "add the nominal model's steady input at the reference"),
        "anti_windup": Param("none", "integrator anti-windup", choices=ANTI_WINDUP),
    }

    @classmethod
    def _param_names(cls):
        return [*cls.parameters, "model"]

    def __init__(self, kp, ki, model, feedforward=True, anti_windup="none"):
        self.kp = tuple(float(v) for v in np.ravel(kp))
        self.ki = tuple(float(v) for v in np.ravel(ki))
        if not isinstance(model, Plant):
            raise TypeError(f"PIController.model must be a Plant (got {type(model).__name__})")
        m = model.n_inputs
        if len(self.kp) != m or len(self.ki) != m:
            raise ValueError(f"PIController.kp and ki must have {m} entries, one per input of {model.name} "
                             f"(got {list(kp)!r} and {list(ki)!r})")
        if not all(np.isfinite(v) for v in self.kp + self.ki):
            raise ValueError(f"PIController.kp and ki must be finite (got {list(kp)!r}, {list(ki)!r})")
        if any(v == 0 for v in self.ki):
            raise ValueError(f"PIController.ki entries must be non-zero (got {list(ki)!r})")
        if anti_windup not in ANTI_WINDUP:
            raise ValueError(f"PIController.anti_windup must be one of {list(ANTI_WINDUP)} (got {anti_windup!r})")
        self.model = model
        self.feedforward = bool(feedforward)
        self.anti_windup = anti_windup
        self._kp = np.array(self.kp)
        self._ki = np.array(self.ki)
        self.n_state = m

    @property
    def proportional_gain(self):
        """``kp`` as an array, one gain per output (read-only copy)."""
        return self._kp.copy()

    @property
    def integral_gain(self):
        """``ki`` as an array, one gain per output (read-only copy)."""
        return self._ki.copy()

    def pi_form(self):
        """``(kp, ki)`` without anti-windup, unless a subclass changes :meth:`output` or :meth:`step`.

        Returns
        -------
        tuple of ndarray or None
        """
        own = type(self).output is PIController.output and type(self).step is PIController.step
        return (self.proportional_gain, self.integral_gain) if own and self.anti_windup == "none" else None

    def __repr__(self):
        return (f"PIController(kp={self.kp}, ki={self.ki}, model={self.model!r}, "
                f"feedforward={self.feedforward}, anti_windup={self.anti_windup!r})")

    def u_ff(self, r):
        """Static feedforward ``u_ff(r)``."""
        if not self.feedforward:
            return np.zeros(np.shape(r)[:-1] + (self.model.n_inputs,))
        return self.model.steady_input(r, check=False)

    def output(self, c, r, y):
        """Controller output ``u_c`` for integrator state ``c``, reference ``r`` and measurement ``y``."""
        return self.u_ff(r) + self._kp * (r - y) + self._ki * c

    def _u_ff_held(self, r):
        """``u_ff(r)``, computed again only when ``r`` changes (a reference is mostly held)."""
        last = getattr(self, "_held", None)
        if last is None or last[0].shape != np.shape(r) or not np.array_equal(last[0], r):
            r = np.array(r, dtype=float)
            last = self._held = (r, self.u_ff(r))
        return last[1]

    def u_ff_sequence(self, r):
        """``u_ff`` of every row of ``r`` ``(N, p)``, each row computed as :meth:`step` computes it (once per
        distinct row: a reference is mostly held)."""
        r = np.asarray(r, dtype=float)
        rows, index = np.unique(r, axis=0, return_inverse=True)
        return np.stack([self.u_ff(np.array(row)) for row in rows])[np.ravel(index)]

    def step(self, c, r, y, Ts):
        """``(u_c, c_next)``: the output now and the integrator after one sample of ``Ts``."""
        e = r - y
        u = self._u_ff_held(r) + self._kp * e + self._ki * c
        if self.anti_windup == "none":
            return u, c + Ts * e
        m = self.model
        push = self._ki * e  # the direction the integrator moves the output
        hold = ((u >= m.u_max) & (push > 0)) | ((u <= m.u_min) & (push < 0))
        return u, np.where(hold, c, c + Ts * e)

    def initial_state(self, u_target, r):
        """Integrator state that makes the output ``u_target`` when ``y = r`` (a loop at rest)."""
        return (np.asarray(u_target, float) - self.u_ff(r)) / self._ki

    integrator_for = initial_state


def closed_loop_poles(plant, controller: PIController, x_ref, sign=+1):
    """Poles [1/s] of ``plant`` linearised at ``x_ref`` in closed loop with the PI's gains.

    ``sign=+1``: ``e = r - y`` (the corrected reading); ``sign=-1``: ``e = y - r``
    (as printed).  The integrator state is ``c' = e``.

    Parameters
    ----------
    plant : Plant
        The plant, linearised at ``x_ref``.
    controller : PIController
        Its gains.
    x_ref : array_like, shape (p,)
        The output set-point.
    sign : {+1, -1}
        The error's sign convention.

    Returns
    -------
    numpy.ndarray of complex
        The closed loop's eigenvalues (states, then the integrators).
    """
    sys, _, _ = plant.linearize(x_ref)
    A, B, C = np.asarray(sys.A), np.asarray(sys.B), np.asarray(sys.C)
    p = C.shape[0]
    Kp, Ki = np.diag(controller.kp), np.diag(controller.ki)
    Acl = np.block([[A - sign * B @ Kp @ C, B @ Ki], [-sign * C, np.zeros((p, p))]])
    return np.linalg.eigvals(Acl)
