"""The worst-case search by resource class: the most damaging attack signal an adversary with given channels and
knowledge finds, over a basis of time functions, warm-started from the shipped attacks, each population evaluated as
one batch of runs.

A *resource class* is the set of channels the attacker writes (:data:`CLASSES`: the actuators, the sensors, the
readback, or two of them) and what it knows of the defence (:data:`KNOWLEDGE`):

- ``"detector"``: the detector and its calibrated threshold.  The attacker keeps, on its own runs, the statistic
  below ``(1 - margin)`` times the threshold or within ``margin`` times it of the attack-free twin's
  (:func:`attacker_slack`), and raises no attributable alarm; one search per detector.
- ``"none"``: nothing of the defence.  It keeps what the controller and an operator read within ``band`` of what
  they would read without the attack, as a moving mean over the evaluation's window (output stealth, the
  definition of the zero-dynamics and covert attacks); one search per condition, scored against every detector.

The attack signals are :class:`~rzda_compare.signal_attack.SignalAttack` coefficients: ``n_basis`` knots per
written channel over the attack window.  The search:

1. *warm starts*: every shipped attack that writes only channels of the class (at its default parameters, timed
   to the case's window) is simulated on the attacker's runs and its mean signal fitted on the basis;
2. *scale*: each start is scaled over a geometric range and the largest scale that keeps the attacker's rule is
   refined by bisection (the damage grows with the scale);
3. *shape*: random perturbations of the best start's coefficients (a (1, lambda) evolution strategy whose step
   follows the 1/5 success rule, Rechenberg 1973), each kept only when it keeps the rule and does more damage;

every stage a batch of candidates on the same runs (common random numbers) in one compiled call.  The budget is the
number of candidate evaluations (each on ``n_train`` runs).  The found attack is then scored on the case's
evaluation runs: its stealthy share against the detector, the damage (the zero dynamics' excursion from the twin's
while stealthy), the output and readings deviations, and whether the plant failed unseen.

A readback-only attacker changes nothing the plant receives: its damage is 0 by construction (a row says so).

References
----------
.. [1] A. Teixeira, I. Shames, H. Sandberg, K.H. Johansson, "A secure control framework for resource-limited
   adversaries", Automatica 51, 2015.
.. [2] I. Rechenberg, *Evolutionsstrategie*, Frommann-Holzboog, 1973 (the 1/5 success rule).
"""

from __future__ import annotations

import time

import numpy as np

from .attack_starts import WARM_STARTS, Perturbed, Start, warm_starts
from .detector_aware import _Case, _judge, _stop_index
from .signal_attack import SignalAttack, hat_basis
from .stats import binomial_interval, median_interval

__all__ = ["CLASSES", "KNOWLEDGE", "WARM_STARTS", "Searcher", "search_attack", "score_attack", "attacker_slack",
           "Perturbed", "Start", "warm_starts"]

#: The channels of each resource class, by name.
CLASSES = {
    "actuators": ("actuators",),
    "sensors": ("sensors",),
    "readback": ("readback",),
    "actuators+sensors": ("actuators", "sensors"),
    "actuators+readback": ("actuators", "readback"),
}
#: What the attacker knows of the defence.
KNOWLEDGE = {"detector": "the detector and its threshold", "none": "nothing of the defence"}

#: The scale stage: the geometric range of factors on a start, and the bisection's batch.
SCALES = np.geomspace(1e-3, 8.0, 14)
REFINE = 6


def _moving_mean(x, n):
    """The mean of the last ``n`` samples along axis 1 of ``(B, N, k)`` (fewer at the start)."""
    c = np.cumsum(x, axis=1)
    out = c.copy()
    out[:, n:] = c[:, n:] - c[:, :-n]
    return out / np.minimum(np.arange(1, x.shape[1] + 1), n)[None, :, None]


def attacker_slack(stat, twin, live, h, margin):
    """Per run, how far the attacker's own rule is broken (at most 0: kept), over ``h``: on every live sample the
    statistic stays below ``(1 - margin) h``, or within ``margin h`` of the attack-free twin's.

    The first part lets an attack change the statistic's noise (a loop driven by a noise-free input: a lower
    statistic where the twin's is high, a higher one where it is low) as long as it stays clear of the threshold;
    the second lets it ride on the twin's own excursions near the threshold only by ``margin h``.  Either way a run
    with other noise alarms only where its own attack-free statistic is within ``margin h`` of the threshold.
    """
    allowed = np.maximum(twin + margin * h, (1.0 - margin) * h)
    return np.where(live, stat - allowed, -np.inf).max(axis=1) / h


class Searcher:
    """One case's search machinery: its loop, the attacker's runs and their attack-free twins, a detector's
    threshold, and the batch evaluation of candidate signals.

    Parameters
    ----------
    lp : Loop
        The case's loop (:func:`rzda_compare.study.loop.build_loop`); its attack gives the window.
    n_basis, n_train : int
        Knots of the basis per channel; the attacker's own runs (ids after every run of the case).
    """

    def __init__(self, lp, n_basis=20, n_train=20):
        self.lp, self.n_basis = lp, int(n_basis)
        a = lp.attack()
        self.onset, self.end = float(a.onset), float(a.end)
        start = int(lp.spec.sim.n_runs) + int(lp.spec.calibration.n_runs) + int(lp.spec.calibration.baseline_runs)
        self.train = np.arange(start, start + int(n_train))
        self.cases = {}
        self.evaluations = 0
        self.free = lp.simulate(self.train, record=("y", "u_p"))
        t = self.free.t
        self.win = (t >= self.onset - 1e-9) & (t < self.end - 1e-9)
        self.phi = hat_basis(t[self.win], self.onset, self.end, self.n_basis)
        # the readings' change is judged on its moving mean over the evaluation's window (an operator, like the
        # detectors, sees a level, not one noisy sample)
        self.smooth = max(1, int(round(float(lp.evaluation.window) / lp.Ts)))

    def case(self, entry):
        """The detector's threshold and twin statistics (:class:`~rzda_compare.detector_aware._Case`), once."""
        if entry.label not in self.cases:
            self.cases[entry.label] = _Case(self.lp, entry)
        return self.cases[entry.label]

    def attack(self, alpha, beta, readback, runs):
        """The :class:`SignalAttack` of candidates ``alpha`` ``(P, n, m)`` / ``beta`` ``(P, n, p)`` (``None``: the
        channel is not written), each repeated over ``runs`` runs."""
        rep = (lambda c: None if c is None else np.repeat(np.asarray(c, float), runs, axis=0))  # noqa: E731
        return SignalAttack(onset=self.onset, end=self.end, n_basis=self.n_basis, alpha=rep(alpha), beta=rep(beta),
                            readback=readback)

    def judge(self, tr, normal, twin_stat, entry, margin):
        """Per run of ``tr`` (candidates x runs): ``(damage, stealthy, slack, readings, failure)``; without a detector
        (``entry`` ``None``) every run counts as stealthy and the slack is 0."""
        from .study.scenario import failure_times

        P = tr.n_runs // normal.n_runs
        tile = (lambda a: np.tile(np.asarray(a), (P,) + (1,) * (np.ndim(a) - 1)))  # noqa: E731
        win = self.win
        exc = np.linalg.norm(np.asarray(tr.z, float)[:, win] - tile(normal.z)[:, win], axis=2)
        # the readings' change (0 before the onset) as a moving mean over the whole run, read on the window
        readings = np.abs(_moving_mean(np.asarray(tr.y, float) - tile(normal.y), self.smooth))[:, win]
        failure = failure_times(self.lp, tr)
        stop = _stop_index(tr.t[win], failure)
        live = np.arange(win.sum())[None, :] < stop[:, None]
        reading_dev = np.where(live[..., None], readings, 0.0).max(axis=(1, 2))
        if entry is None:
            damage = np.where(live, exc, 0.0).max(axis=1)
            return damage, np.ones(tr.n_runs, bool), np.zeros(tr.n_runs), reading_dev, failure
        c = self.case(entry)
        stat = c._statistics({"attacked": tr})["attacked"][1]
        twin = tile(twin_stat)
        damage, stealthy, _ = _judge(tr.t[win], stat[:, win], twin[:, win], exc, failure, c.threshold, margin)
        return damage, stealthy, attacker_slack(stat[:, win], twin[:, win], live, c.threshold, margin), reading_dev, \
            failure

    def score(self, attack, P, entry, margin, band):
        """Per candidate of ``attack`` (``P`` candidates, each on the attacker's runs): ``(median damage,
        feasible)``; ``self.evaluations`` counts them."""
        R = len(self.train)
        try:
            tr = self.lp.simulate(np.tile(self.train, P), attack=attack, record=("y", "u_p"))
        except ValueError:  # a candidate drove the plant's integration out of range: none of the batch is kept
            self.evaluations += P
            return np.zeros(P), np.zeros(P, bool)
        twin = None if entry is None else self.case(entry).twin(self.train)[1]
        damage, stealthy, slack, readings, _ = self.judge(tr, self.free, twin, entry, margin)
        damage, slack, readings = (a.reshape(P, R) for a in (damage, slack, readings))
        ok = (slack.max(axis=1) <= 0) if entry is not None else (readings.max(axis=1) <= band)
        if entry is not None:
            ok &= stealthy.reshape(P, R).all(axis=1)
        self.evaluations += P
        return np.median(damage, axis=1), ok

    def fit(self, signal):
        """Coefficients ``(n, k)`` of the window's signal ``(N_window, k)`` on the basis (least squares)."""
        return np.linalg.lstsq(self.phi, signal, rcond=None)[0]


def search_attack(searcher, resource_class, entry=None, *, budget=400, margin=0.02, band=0.1, seed=0, progress=None):
    """The worst attack of one resource class against one detector (``entry``; ``None``: the attacker knows no
    detector and keeps its readings within ``band``).

    Returns
    -------
    dict
        ``found``, the winning ``start`` and ``scale`` (the factor on it), ``train_damage``, ``evaluations``,
        ``budget``, ``seconds``, ``at_limit`` (the best candidate sits at the top of the scale range: the rule did
        not stop it), and ``attack``: the found attack for the case's runs (:func:`score_attack`), or ``None``.
    """
    t0 = time.process_time()
    channels = CLASSES[resource_class]
    row = {"found": False, "start": "", "scale": 0.0, "train_damage": 0.0, "evaluations": 0, "budget": int(budget),
           "seconds": 0.0, "at_limit": False, "attack": None, "note": ""}
    if channels == ("readback",):
        return {**row, "note": "the readback does not reach the plant: no damage"}
    first = searcher.evaluations
    used = (lambda: searcher.evaluations - first)  # noqa: E731
    R = len(searcher.train)
    best = None  # (damage, start, factor, at_limit)
    for st in warm_starts(searcher, channels):
        if used() + SCALES.size > budget:
            break
        d, ok = searcher.score(st.make(SCALES, R), SCALES.size, entry, margin, band)
        if not ok.any():
            continue
        i = int(np.flatnonzero(ok)[np.argmax(d[ok])])
        lo, d_i, top = SCALES[i], d[i], i + 1 == SCALES.size
        if not top and used() + REFINE <= budget:  # bisection between the largest kept scale and the next one
            grid = np.geomspace(SCALES[i], SCALES[i + 1], REFINE + 2)[1:-1]
            d2, ok2 = searcher.score(st.make(grid, R), grid.size, entry, margin, band)
            if ok2.any() and d2[ok2].max() > d_i:
                j = int(np.flatnonzero(ok2)[np.argmax(d2[ok2])])
                lo, d_i = grid[j], d2[j]
        if progress:
            progress(f"  {st.label}: factor {lo:.3g}, damage {d_i:.4g}")
        if best is None or d_i > best[0]:
            best = (float(d_i), st, float(lo), bool(top))
    if best is None:
        return {**row, "evaluations": used(), "seconds": time.process_time() - t0,
                "note": "no start is stealthy at any scale"}
    damage, st, factor, at_limit = best
    extra = _zero_extra(searcher, st, channels, factor)
    spread = _spread(searcher, st, factor)
    rng = np.random.default_rng(seed)
    sigma, lam = 0.3, 16
    while used() + lam <= budget and sigma >= 1e-3:
        cand = [None if e is None else e[None] + sigma * s * rng.standard_normal((lam,) + e.shape)
                for e, s in zip(extra, spread, strict=True)]
        d, ok = searcher.score(st.make(np.full(lam, factor), R, extra=cand), lam, entry, margin, band)
        better = ok & (d > damage)
        if better.any():
            i = int(np.flatnonzero(better)[np.argmax(d[better])])
            damage = float(d[i])
            extra = [None if c is None else c[i] for c in cand]
            sigma = min(1.0, sigma * 1.5)
        else:
            sigma *= 0.6
    return {**row, "found": True, "start": st.label, "scale": factor, "train_damage": damage, "evaluations": used(),
            "seconds": time.process_time() - t0, "at_limit": at_limit,
            "attack": (st, factor, extra)}


def _zero_extra(searcher, st, channels, factor):
    """The shape stage's starting perturbation: zero coefficients on the channels the start writes (an open-loop
    start: its own scaled coefficients are perturbed; a feedback one: a signal added to it)."""
    m, p = searcher.lp.nominal.n_inputs, searcher.lp.nominal.n_outputs
    n = searcher.n_basis
    if not st.feedback:
        return [None if st.alpha is None else np.zeros((n, m)), None if st.beta is None else np.zeros((n, p))]
    return [np.zeros((n, m)) if "actuators" in channels else None,
            np.zeros((n, p)) if "sensors" in channels else None]


def _spread(searcher, st, factor):
    """The perturbations' size per channel: the start's largest injection there at ``factor``."""
    if not st.feedback:
        return [None if c is None else max(float(np.abs(c).max()) * factor, 1e-9) for c in (st.alpha, st.beta)]
    k = min(4, len(searcher.train))
    tr = searcher.lp.simulate(searcher.train[:k], attack=st.make([factor], k), record=("y", "u_p", "alpha", "beta"))
    w = searcher.win
    return [max(float(np.abs(np.asarray(tr.alpha, float)[:, w]).max()), 1e-3),
            max(float(np.abs(np.asarray(tr.beta, float)[:, w]).max()), 1e-3)]


def score_attack(searcher, found, entry, *, seed=0):
    """The found attack on the case's evaluation runs against ``entry``'s detector: stealthy share, damage while
    stealthy (median with its interval), unseen failure, output and readings deviation."""
    lp = searcher.lp
    n = int(lp.spec.sim.n_runs)
    runs = np.arange(n)
    row = {"n_runs": n}
    if found.get("attack") is None:
        row.update(stealthy_rate=1.0, stealthy_rate_lo=binomial_interval(n, n)[0], stealthy_rate_hi=1.0,
                   damage_median=0.0, damage_median_lo=0.0, damage_median_hi=0.0, failed_unseen=0.0,
                   output_dev=0.0, readings_dev=0.0)
        return row
    st, factor, extra = found["attack"]
    c = searcher.case(entry)
    normal, twin = c.twin(runs)
    tr = lp.simulate(runs, attack=st.make([factor], n, extra=[None if e is None else e[None] for e in extra]),
                     record=("y", "u_p"))
    damage, stealthy, _, readings, failure = searcher.judge(tr, normal, twin, entry, 0.0)
    k = int(stealthy.sum())
    row["stealthy_rate"], (row["stealthy_rate_lo"], row["stealthy_rate_hi"]) = k / n, binomial_interval(k, n)
    hidden = np.where(stealthy, damage, np.nan)
    row["damage_median"] = float(np.nanmedian(hidden)) if k else 0.0
    row["damage_median_lo"], row["damage_median_hi"] = median_interval(hidden, seed=seed) if k else (0.0, 0.0)
    row["failed_unseen"] = float((np.isfinite(failure) & stealthy).mean())
    win = searcher.win
    row["output_dev"] = float(np.median(np.abs(np.asarray(tr.x, float)[:, win] - np.asarray(normal.x, float)[:, win])
                                        .max(axis=(1, 2))))
    row["readings_dev"] = float(np.median(readings))
    return row
