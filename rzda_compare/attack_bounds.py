"""Bounds of the linearised loop beside a found attack: the output-to-output gain from a detector's residual to the
zero dynamics over the search's family of attack signals, and the channels a detector is blind to.

The loop is linearised along its attack-free, noise-free course in the case's conditions: the response of the
zero coordinates ``z`` and of the detector's residual ``r`` to each basis signal of the search
(:func:`~rzda_compare.signal_attack.hat_basis`, ``n_basis`` knots per written channel over the attack window) is
computed by a small injection, all of them in one batch of runs.  That gives the Jacobians ``J_z`` and ``J_r``
(samples of the window stacked) of the coefficients ``c``; the residual is scaled per channel by its commissioning
standard deviation ``sigma`` (as the statistic scales it).  Then (Teixeira, Shames, Sandberg, Johansson,
Automatica 2015: the largest impact of an attack whose residual stays within a bound, for a residual of quadratic
form):

- ``gain = sup_c |J_z c|_2 / |J_r c / sigma|_2``, a generalised eigenvalue;
- the *blind* directions are the coefficients the scaled residual does not see (``|J_r c| ~ 0``) while ``z``
  moves: the gain is then infinite, and the channels that carry such a direction are named;
- a stealthy run keeps the moving RMS of the scaled residual below the threshold ``h`` over every window of ``w``
  samples, so over the ``N`` samples of the attack window its energy is at most ``(N + w) n_r h^2``; the attack adds
  at most ``(1 + h) sqrt((N + w) n_r)`` to the twin's scaled residual (whose energy is about ``N n_r``), and the
  zero dynamics move by at most ``bound = gain (1 + h) sqrt((N + w) n_r)`` (``max_t |dz(t)| <= |dz|_2``).

This is a bound of the linearisation, over the family the search explores, not of the nonlinear loop or of all
signals; the readback's channel is not linearised (a class that writes it gets no bound).
"""

from __future__ import annotations

import numpy as np

from .engine import MeasurementNoise, simulate
from .signal_attack import SignalAttack

__all__ = ["linearised_bound", "BLIND_TOL"]

#: A coefficient direction is blind when the scaled residual's response is below this share of its largest one
#: while the zero dynamics' response is above it.
BLIND_TOL = 1e-6


def _columns(lp, channels, n_basis):
    """``[(channel, index)]`` of the coefficients of the written channels (the actuators' inputs, the sensors'
    outputs)."""
    cols = []
    if "actuators" in channels:
        cols += [("actuators", i) for i in range(lp.nominal.n_inputs)]
    if "sensors" in channels:
        cols += [("sensors", i) for i in range(lp.nominal.n_outputs)]
    return cols


def _size(lp, channel):
    """The injection's size per channel: 1e-4 of the range, or 1e-4 when it is not finite."""
    plant = lp.plant
    lo, hi = ((plant.u_min, plant.u_max) if channel == "actuators" else (plant.y_min, plant.y_max))
    span = np.asarray(hi, float) - np.asarray(lo, float)
    return np.where(np.isfinite(span), 1e-4 * span, 1e-4)


def linearised_bound(searcher, entry, channels):
    """The linearised gain and bound of one detector against one resource class's channels.

    Parameters
    ----------
    searcher : Searcher
        The case's search (:class:`~rzda_compare.attack_search.Searcher`): its loop, window and basis.
    entry : Entry
        The detector's spec entry.
    channels : tuple of str
        The channels written (``"actuators"``, ``"sensors"``; with ``"readback"`` nothing is computed).

    Returns
    -------
    dict
        ``bound`` (``inf`` when blind; ``nan`` when not computed), ``gain``, ``blind`` (the channels that carry a
        blind direction, ``", "``-joined, or ``""``), ``bound_note``.
    """
    from .study.tasks import _residuals

    if "readback" in channels:
        return {"bound": np.nan, "gain": np.nan, "blind": "", "bound_note": "the readback is not linearised"}
    lp = searcher.lp
    n = searcher.n_basis
    m, p = lp.nominal.n_inputs, lp.nominal.n_outputs
    cols = _columns(lp, channels, n)
    k = len(cols) * n
    alpha = np.zeros((k + 1, n, m))
    beta = np.zeros((k + 1, n, p))
    sizes = np.zeros(k)
    for c, (ch, i) in enumerate(cols):
        eps = float(np.atleast_1d(_size(lp, ch))[i])
        for j in range(n):
            col = c * n + j
            sizes[col] = eps
            (alpha if ch == "actuators" else beta)[col + 1, j, i] = eps
    atk = SignalAttack(onset=searcher.onset, end=searcher.end, n_basis=n,
                       alpha=alpha if "actuators" in channels else None, beta=beta if "sensors" in channels else None)
    # the loop without noise, simulated apart from the case's loop (whose cached records are the noisy runs'); the
    # detector is set up as on the case's runs (its commissioning record is the noisy one)
    tr = simulate(lp.plant, lp.controller, lp.reference, horizon=lp.horizon, Ts=lp.Ts, n_sub=lp.n_sub,
                  noise=MeasurementNoise(), seed=lp.seed, run_ids=np.zeros(k + 1, dtype=int),
                  detector_model=lp.nominal, attack=atk, disturbances=lp.disturbances("evaluation", 0),
                  backend=lp.backend, record=("y", "u_p"), components=lp.components(),
                  x0=None if lp.x0 is None else np.asarray(lp.x0, float))
    r = _residuals(lp, lp.detector(entry), [tr], ["attacked"])[0]["attacked"]  # (k + 1, N, n_r)
    win = searcher.win
    scale = _residual_scale(searcher, entry)
    dr = (r[1:, win] - r[:1, win]) / scale / sizes[:, None, None]
    dz = (np.asarray(tr.z, float)[1:, win] - np.asarray(tr.z, float)[:1, win]) / sizes[:, None, None]
    Jr = dr.reshape(k, -1).T  # (N n_r, k)
    Jz = dz.reshape(k, -1).T
    h = searcher.case(entry).threshold
    N, n_r = int(win.sum()), r.shape[2]
    w = max(1, int(round(float(lp.evaluation.window) / lp.Ts)))
    room = (1.0 + h) * np.sqrt((N + w) * n_r)
    U, s, Vt = np.linalg.svd(Jr, full_matrices=False)
    zs = np.linalg.norm(Jz, 2)
    null = s < BLIND_TOL * max(s.max(), 1e-300)
    if null.any() and zs > 0:
        V0 = Vt[null].T  # the residual's blind directions
        moved = np.linalg.norm(Jz @ V0, axis=0) > BLIND_TOL * zs
        if moved.any():
            weight = np.abs(V0[:, moved]).reshape(len(cols), n, -1).max(axis=(1, 2))
            blind = sorted({cols[c][0] for c in np.flatnonzero(weight > 0.1 * weight.max())})
            return {"bound": np.inf, "gain": np.inf, "blind": ", ".join(blind),
                    "bound_note": f"unbounded: blind to the {' and the '.join(blind)}"}
    keep = s > BLIND_TOL * s.max()
    # gain = the largest singular value of J_z V S^-1 on the residual's range
    gain = float(np.linalg.norm(Jz @ Vt[keep].T / s[keep], 2))
    return {"bound": gain * room, "gain": gain, "blind": "", "bound_note": ""}


def _residual_scale(searcher, entry):
    """The residual's commissioning standard deviation per channel on the attacker's noisy attack-free runs (their
    median), floored as the evaluation floors it."""
    from .study.tasks import _residuals

    lp = searcher.lp
    r = _residuals(lp, lp.detector(entry), [searcher.free], ["normal"])[0]["normal"]
    sel = lp.evaluation._window_mask(searcher.free.t)
    return np.maximum(np.median(r[:, sel].std(axis=1), axis=0), lp.evaluation.scale_floor)
