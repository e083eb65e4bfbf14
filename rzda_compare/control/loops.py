"""One step of any controller's law and its state at rest, as the nominal loop of a detector runs them (a PI
by its integrators, any other controller by its own step)."""

from __future__ import annotations

import numpy as np

from .pi import PIController

__all__ = ["loop_step", "loop_rest_state"]


def loop_step(controller, c, r, y, Ts):
    """One sample of a controller in a detector's copy of the loop: ``(u, c_next)``.

    A PI runs by its integrators, ``u = u_ff(r) + kp (r - y) + ki c``, ``c' = r - y`` (the paper's nominal loop:
    no anti-windup, whatever the controller's own setting); any other controller by its :meth:`Controller.step`.

    Parameters
    ----------
    controller : Controller
    c : ndarray ``(B, n_state)``
    r, y : ndarray ``(B, p)``
    Ts : float

    Returns
    -------
    tuple of ndarray
    """
    if isinstance(controller, PIController):
        return controller.output(c, r, y), c + Ts * (r - y)
    return controller.step(c, r, y, Ts)


def loop_rest_state(controller, model, y, Ts):
    """The state of a detector's copy of the loop at rest at output ``y``: a PI's zero integrators (its feedforward
    holds the model's steady input), another controller's state whose output is the model's steady input.

    Parameters
    ----------
    controller : Controller
    model : Plant
    y : ndarray ``(B, p)``
    Ts : float

    Returns
    -------
    ndarray ``(B, n_state)``
    """
    y = np.asarray(y, float)
    if isinstance(controller, PIController):
        return np.zeros(y.shape[:-1] + (controller.n_state,))
    return np.asarray(controller.state_for_output(model.steady_input(y, check=False), y, y, Ts), float)
