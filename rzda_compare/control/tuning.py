"""Gains of a decentralised PI that stabilise a plant's linearised loop, for a new plant (``rzda plant --suggest-pi``).

The search: channel ``i`` drives output ``i`` (the pairing :class:`~rzda_compare.control.PIController` uses).
Each channel's proportional gain is a common factor ``k`` times the inverse of the channel's static gain
``G(0)_ii = (-C A^-1 B)_ii`` (so every loop has the same static loop gain ``k``), of the sign of that static
gain (the other signs are tried only when none of those stabilises), and its integral gain is ``kp_i / T`` for
one integral time ``T``.  ``k`` and ``T`` run over logarithmic grids; the suggestion is the pair whose slowest
closed-loop pole (of the linearised plant with the PI's law) is the fastest, and that pole, negated, is the
stated margin: the slowest decay rate of the linear loop [1/s].  It is a starting point for a nonlinear plant
(the loop is linear only near ``y*``), checked the way a study checks a controller
(:func:`~rzda_compare.control.closed_loop_poles`).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

__all__ = ["PISuggestion", "suggest_pi"]


@dataclass(frozen=True)
class PISuggestion:
    """Suggested PI gains and how stable they make the linearised loop.

    Attributes
    ----------
    kp, ki : tuple of float
        One gain per channel (``controller.kp``, ``controller.ki``).
    slowest_pole : float
        The largest real part of the closed loop's poles [1/s] (negative: stable).
    margin : float
        ``-slowest_pole``: the slowest decay rate of the linear loop [1/s].
    static_gain : numpy.ndarray
        The plant's static gain ``G(0)`` at the set-point ``(p, m)``.
    """

    kp: tuple
    ki: tuple
    slowest_pole: float
    margin: float
    static_gain: np.ndarray


def _poles(A, B, C, kp, ki):
    """The closed loop's poles with ``u = kp e + ki c``, ``c' = e``, ``e = -C x`` (deviations, ``r = 0``)."""
    Kp, Ki = np.diag(kp), np.diag(ki)
    Acl = np.block([[A - B @ Kp @ C, B @ Ki], [-C, np.zeros((C.shape[0], C.shape[0]))]])
    return np.linalg.eigvals(Acl)


def suggest_pi(plant, y_star, *, gains=None, times=None) -> PISuggestion:
    """PI gains that stabilise ``plant``'s linear loop at ``y_star``, with the slowest decay rate stated.

    Parameters
    ----------
    plant : Plant
        A square plant (as many inputs as outputs) with a steady state at ``y_star``.
    y_star : array_like, shape (p,)
        The output set-point.
    gains : array_like, optional
        Static loop gains ``k`` tried (default ``logspace(-2, 2, 17)``).
    times : array_like, optional
        Integral times ``T`` tried [s], as multiples of the plant's slowest open-loop time constant
        (default ``logspace(-1, 1.5, 11)``).

    Returns
    -------
    PISuggestion

    Raises
    ------
    ValueError
        The plant is not square, its static gain has a zero on the diagonal, or no candidate stabilises
        the linear loop (the message says so: a decentralised PI with this pairing may not exist).
    """
    sys, _, _ = plant.linearize(y_star)
    A, B, C = (np.asarray(M, float) for M in (sys.A, sys.B, sys.C))
    p, m = C.shape[0], B.shape[1]
    if p != m:
        raise ValueError(f"{plant.name}: a decentralised PI needs as many inputs as outputs (got {m} and {p})")
    G0 = -C @ np.linalg.solve(A, B)
    if np.any(np.abs(np.diag(G0)) < 1e-12 * max(np.abs(G0).max(), 1e-300)):
        raise ValueError(f"{plant.name}: channel i does not move output i at steady state (G(0) = "
                         f"{np.array2string(G0, precision=4)}); pair the channels otherwise")
    eig = np.linalg.eigvals(A)
    slow = np.min(np.abs(eig.real[eig.real < 0])) if np.any(eig.real < 0) else 1.0
    tau = 1.0 / slow
    gains = np.logspace(-2, 2, 17) if gains is None else np.asarray(gains, float)
    times = np.logspace(-1, 1.5, 11) if times is None else np.asarray(times, float)
    base = 1.0 / np.abs(np.diag(G0))
    best = None
    # each channel's gain of its own static gain's sign first; other signs only if none of those stabilises
    for signs in itertools.product((1.0, -1.0), repeat=m):
        s = np.asarray(signs) * np.sign(np.diag(G0))
        for k, T in itertools.product(gains, times):
            kp = k * base * s
            ki = kp / (T * tau)
            worst = float(_poles(A, B, C, kp, ki).real.max())
            if best is None or worst < best[0]:
                best = (worst, kp, ki)
        if best[0] < 0:
            break
    worst, kp, ki = best
    if not worst < 0:
        raise ValueError(f"{plant.name}: no decentralised PI of the searched family stabilises the linear loop at "
                         f"y* = {np.ravel(y_star).tolist()} (best slowest pole {worst:+.4g} 1/s; G(0) = "
                         f"{np.array2string(G0, precision=4)})")
    return PISuggestion(kp=tuple(float(v) for v in kp), ki=tuple(float(v) for v in ki), slowest_pole=worst,
                        margin=-worst, static_gain=G0)
