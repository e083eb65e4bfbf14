"""The controller contract (:class:`Controller`), the closed loop's poles and a Kalman gain."""

from __future__ import annotations

import numpy as np

from ..base import Hyperparameters
from .kernel import PIKernel

__all__ = ["Controller", "closed_loop_poles", "kalman_gain", "ANTI_WINDUP", "DISCRETISATIONS"]

ANTI_WINDUP = ("none", "conditional")
#: how an LTI controller given in continuous time is run at the sample period (``control.c2d`` methods)
DISCRETISATIONS = ("tustin", "zoh", "foh", "backward_diff", "euler")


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

    def initial_state_at(self, u_target, r, Ts):
        """:meth:`initial_state` for the law run at sample period ``Ts`` (the engine's call; default: the same)."""
        return self.initial_state(u_target, r)

    def state_for_output(self, u_target, r, y, Ts):
        """A state whose output is ``u_target`` for reference ``r`` and measurement ``y`` (a detector's replica of
        the controller starts there, matching the first plant input it sees).

        Parameters
        ----------
        u_target, r, y : arrays ``(..., m)``, ``(..., p)``, ``(..., p)``
        Ts : float
            The sample period the law runs at.

        Returns
        -------
        ndarray ``(..., n_state)``
        """
        raise NotImplementedError(f"{type(self).__name__} does not say which state gives a required output "
                                  "(Controller.state_for_output)")

    def output(self, c, r, y):  # pragma: no cover - abstract
        raise NotImplementedError

    def step(self, c, r, y, Ts):  # pragma: no cover - abstract
        """Output for this sample and the state at the next one."""
        raise NotImplementedError

    def state_space(self):
        """The controller's law in continuous time from the error ``e = r - y`` to its output, when it is LTI.

        Returns
        -------
        tuple of ndarray or None
            ``(A, B, C, D)`` of ``c' = A c + B e``, ``u = C c + D e`` (plus the feedforward); ``None`` when the
            law is not linear time-invariant (the default).  The loop's stability check
            (:func:`closed_loop_poles`) uses it.
        """
        return None

    def u_ff(self, r):
        """Static feedforward ``u_ff(r)`` (default none)."""
        m = getattr(self, "model", None)
        return np.zeros(np.shape(r)[:-1] + ((m.n_inputs if m is not None else np.shape(r)[-1]),))

    def u_ff_sequence(self, r):
        """``u_ff`` of every row of ``r`` ``(N, p)``, each row computed as :meth:`step` computes it (once per
        stretch where the row is held: a reference is mostly held)."""
        r = np.asarray(r, dtype=float)
        if len(r) == 0:
            return np.zeros((0, self.model.n_inputs))
        start = np.flatnonzero(np.concatenate([[True], np.any(r[1:] != r[:-1], axis=1)]))  # where r changes
        held = np.stack([self.u_ff(np.array(r[k])) for k in start])
        return np.repeat(held, np.diff(np.append(start, len(r))), axis=0)

    def law_kernel(self, Ts):
        """The controller's own kernel: its law at sample period ``Ts`` as compiled code
        (:class:`~rzda_compare.control.kernel.LawKernel`), which the compiled loops inline.

        Returns
        -------
        LawKernel or None
            A :class:`~rzda_compare.control.kernel.PIKernel` when :meth:`pi_form` gives the law as a plain PI;
            else ``None`` (the default): the loops that run it run on numpy.
        """
        form = self.pi_form()
        return None if form is None else PIKernel(*form)

    def pi_form(self):
        """The controller's law as a decentralised PI, when it is one: the default :meth:`law_kernel` compiles
        it.

        Returns
        -------
        tuple of ndarray or None
            ``(kp, ki)`` (one gain per channel) when ``output`` is ``u_ff(r) + kp (r - y) + ki c`` and
            ``step`` integrates ``c' = r - y`` with no anti-windup; ``None`` otherwise (the default: the
            loop runs on numpy, and detectors that rebuild a PI refuse the controller).
        """
        return None


def closed_loop_poles(plant, controller: Controller, x_ref, sign=+1):
    """Poles [1/s] of ``plant`` linearised at ``x_ref`` in closed loop with the controller's linear law.

    ``sign=+1``: ``e = r - y`` (the corrected reading); ``sign=-1``: ``e = y - r``
    (as printed).  The controller's law is its :meth:`Controller.state_space` (a PI's: ``c' = e``,
    ``u = kp e + ki c``).

    Parameters
    ----------
    plant : Plant
        The plant, linearised at ``x_ref``.
    controller : Controller
        A controller with a linear law (:meth:`Controller.state_space`).
    x_ref : array_like, shape (p,)
        The output set-point.
    sign : {+1, -1}
        The error's sign convention.

    Returns
    -------
    numpy.ndarray of complex
        The closed loop's eigenvalues (states, then the controller's).

    Raises
    ------
    TypeError
        If the controller's law is not linear (``state_space()`` is ``None``).
    """
    law = controller.state_space()
    if law is None:
        raise TypeError(f"{type(controller).__name__} has no linear law (state_space() is None): its loop's poles "
                        "are not defined")
    Ac, Bc, Cc, Dc = law
    sys, _, _ = plant.linearize(x_ref)
    A, B, C = np.asarray(sys.A), np.asarray(sys.B), np.asarray(sys.C)
    # e = sign * (r - y) with r = 0 in deviations: e = -sign * C x
    Acl = np.block([[A - sign * B @ Dc @ C, B @ Cc], [-sign * Bc @ C, Ac]])
    return np.linalg.eigvals(Acl)


#: :func:`kalman_gain`'s gains by their matrices (the last 256)
_GAINS: dict = {}


def kalman_gain(A, G, C, Q, R):
    """The stationary Kalman predictor's gain ``L`` of ``control.dlqe(A, G, C, Q, R)``, solved once per process for
    equal matrices: a study resets the same observer at the same design point in every case and block.

    Parameters
    ----------
    A, G, C, Q, R : array_like
        As :func:`control.dlqe`.

    Returns
    -------
    ndarray
        A copy of the gain (the caller may change it).
    """
    mats = [np.asarray(a, float) for a in (A, G, C, Q, R)]
    key = tuple((a.shape, a.tobytes()) for a in mats)
    L = _GAINS.get(key)
    if L is None:
        import control as ct

        if len(_GAINS) >= 256:
            _GAINS.clear()
        L = _GAINS[key] = np.asarray(ct.dlqe(*mats)[0], float)
    return L.copy()
