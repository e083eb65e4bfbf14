"""The paper's indices of a run: detection time, false alarm, the attack's success ``gamma``, the
tracking error."""

from __future__ import annotations

import numpy as np


def detection_time(t, alarm_idx, onset):
    """First alarm minus onset [s] per run; ``nan`` when there is no alarm at or after onset.

    Alarms before onset are false alarms: they are counted by
    :func:`false_alarm` and give ``nan`` here.

    Parameters
    ----------
    t : array_like, shape (N,)
        Sample times [s].
    alarm_idx : array_like of int, shape (B,)
        First alarm index per run (``-1``: none), as :func:`alarm_index` gives.
    onset : float
        The attack's onset [s].

    Returns
    -------
    numpy.ndarray, shape (B,)
        Delay of the first alarm after the onset [s], ``nan`` without one.
    """
    t = np.asarray(t)
    idx = np.asarray(alarm_idx)
    out = np.full(idx.shape, np.nan)
    ok = idx >= 0
    ta = np.where(ok, t[np.clip(idx, 0, len(t) - 1)], np.nan)
    good = ok & (ta >= onset - 1e-9)
    out[good] = ta[good] - onset
    return out


def false_alarm(t, alarm_idx, onset):
    """True where the first alarm came before the attack's onset.

    Parameters
    ----------
    t : array_like, shape (N,)
        Sample times [s].
    alarm_idx : array_like of int, shape (B,)
        First alarm index per run (``-1``: none).
    onset : float
        The attack's onset [s].

    Returns
    -------
    numpy.ndarray of bool, shape (B,)
        Whether each run's first alarm precedes the onset.
    """
    t = np.asarray(t)
    idx = np.asarray(alarm_idx)
    return (idx >= 0) & (t[np.clip(idx, 0, len(t) - 1)] < onset - 1e-9)


def attack_success_rate(z_recovered, z_attacked, z_normal):
    """Attack success rate ``gamma = ||z_r - z_n||_inf / ||z_a - z_n||_inf`` (paper §V).

    ``||.||_inf`` is the maximum over time and every component of the
    absolute value.

    Parameters
    ----------
    z_recovered, z_attacked, z_normal : array_like, shape (B, N, n_z) or (N, n_z)
        Zero-dynamics trajectories on the same time grid: with attack and
        recovery, with attack and no recovery, without attack.

    Returns
    -------
    numpy.ndarray, shape (B,) or ()
        ``gamma`` per run: 0 when the recovery undid the attack, 1 when it did
        nothing; ``nan`` where the attack did not move the zero dynamics.
    """
    zr, za, zn = (np.asarray(a, float) for a in (z_recovered, z_attacked, z_normal))
    num = np.max(np.abs(zr - zn), axis=(-2, -1))
    den = np.max(np.abs(za - zn), axis=(-2, -1))
    scale = 1.0 + np.max(np.abs(zn), axis=(-2, -1))
    moved = den > GAMMA_MIN_EFFECT * scale
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(moved, num / np.where(moved, den, 1.0), np.nan)


#: Smallest effect of the attack on the zero dynamics, relative to ``1 + max |z_normal|``, for which
#: ``gamma`` is defined; below it the attack moved nothing and ``gamma`` is ``nan``.
GAMMA_MIN_EFFECT = 1e-9


def gamma_note(z_attacked, z_normal):
    """Why ``gamma`` is ``nan`` per run (``""`` where it is defined)."""
    za, zn = np.asarray(z_attacked, float), np.asarray(z_normal, float)
    den = np.max(np.abs(za - zn), axis=(-2, -1))
    scale = 1.0 + np.max(np.abs(zn), axis=(-2, -1))
    return np.where(den > GAMMA_MIN_EFFECT * scale, "",
                    "undefined: the attack did not move the zero dynamics (max |z_attacked - z_normal| "
                    "below 1e-9 of their size)")


def max_tracking_error(t, y_true, reference, t_from=None, t_to=None):
    """``max |y - r|`` over ``[t_from, t_to)`` and every output, per run (output units).

    Parameters
    ----------
    t : array_like, shape (N,)
        Sample times [s].
    y_true : array_like, shape (B, N, p)
        The noise-free outputs of ``B`` runs.
    reference : array_like, shape (N, p)
        The reference.
    t_from, t_to : float, optional
        The interval (default: the whole record).

    Returns
    -------
    numpy.ndarray, shape (B,)
        The largest tracking error of each run (``nan`` for an empty interval).
    """
    t = np.asarray(t)
    sel = np.ones(t.shape, bool)
    if t_from is not None:
        sel &= t >= t_from - 1e-9
    if t_to is not None:
        sel &= t < t_to - 1e-9
    if not np.any(sel):
        return np.full(np.shape(y_true)[0], np.nan)
    err = np.abs(np.asarray(y_true)[:, sel, :] - np.asarray(reference)[None, sel, :])
    return err.max(axis=(1, 2))
