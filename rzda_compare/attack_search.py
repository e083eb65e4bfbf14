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

from .attacks import Attack
from .base import Param
from .detector_aware import _Case, _judge, _stop_index
from .resources import Resources
from .signal_attack import SignalAttack, hat_basis
from .stats import binomial_interval, median_interval

__all__ = ["CLASSES", "KNOWLEDGE", "WARM_STARTS", "Searcher", "search_attack"]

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

#: The shipped attacks a search starts from: ``(label, registry kind, parameters)``; each is used by a class that
#: writes every channel it writes (the window is the case's).
WARM_STARTS = (
    ("robust ZDA", "robust_zda", {}),
    ("bias step", "bias_injection", {"size": 0.1}),
    ("bias ramp", "bias_injection", {"size": 0.1, "shape": "ramp"}),
    ("override +u1", "input_override", {"direction": "e0", "amplitude": 1.0}),
    ("override +u2", "input_override", {"direction": "e1", "amplitude": 1.0}),
    ("override -u1", "input_override", {"direction": "-e0", "amplitude": 1.0}),
    ("override -u2", "input_override", {"direction": "-e1", "amplitude": 1.0}),
    ("override, orthogonal to the zero dynamics", "input_override", {"orthogonal_to": "zero_dynamics"}),
    ("steering +u1", "controller_steering", {"direction": "e0", "amplitude": 1.0}),
    ("steering +u2", "controller_steering", {"direction": "e1", "amplitude": 1.0}),
    ("steering -u1", "controller_steering", {"direction": "-e0", "amplitude": 1.0}),
    ("steering -u2", "controller_steering", {"direction": "-e1", "amplitude": 1.0}),
    ("steering, orthogonal to the zero dynamics", "controller_steering", {"orthogonal_to": "zero_dynamics"}),
    ("statistic matching", "statistic_matching", {"amplitude": 1.0}),
    ("replay", "replay", {}),
    ("covert", "covert", {}),
    ("readback command", "readback_zda", {"mode": "command"}),
    ("readback replay", "readback_zda", {"mode": "replay"}),
)
#: The scale stage: the geometric range of factors on a start, and the bisection's batch.
SCALES = np.geomspace(1e-3, 8.0, 14)
REFINE = 6


def _direction(spec, m):
    """``"e0"``, ``"-e1"``: a unit vector of the input space (``None`` is every input alike)."""
    if not isinstance(spec, str):
        return spec
    sign = -1.0 if spec.startswith("-") else 1.0
    d = np.zeros(m)
    d[int(spec.lstrip("-e"))] = sign
    return list(d)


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


class Perturbed(Attack):
    """A feedback attack with a signal attack's injections added on top (the shape stage of a search around a
    closed-loop start): its resources are the two's together."""

    open_loop = False
    parameters = {"base": Param(None, "the feedback attack", type="table", nullable=True),
                  "extra": Param(None, "the signal attack added to it", type="table", nullable=True)}

    @property
    def onset(self):
        return self.base.onset

    @property
    def end(self):
        return self.base.end

    def resources(self):
        a, b = self.base.resources(), self.extra.resources()
        writes = tuple(dict.fromkeys(a.writes + b.writes))
        return Resources(model=a.model, reads=a.reads, writes=writes, knows=a.knows)

    def reset(self, setup, *, seed=None):
        self.base.reset(setup, seed=seed)
        self.extra.reset(setup, seed=seed)
        self.setup_ = setup
        return self

    def signal(self, t, r, y):
        return self.base.signal(t, r, y) + self.extra.signal(t, r, y)

    def sensor_signal(self, t, r, y):
        return self.base.sensor_signal(t, r, y) + self.extra.sensor_signal(t, r, y)

    def advance(self, t, y, u_p):
        self.base.advance(t, y, u_p)
        self.extra.advance(t, y, u_p)

    def kernel(self, ctx):
        """The base's kernel with the signal attack's injections added per run, or ``None`` without one."""
        from .compiled.codegen import _each
        from .components.kernel import Kernel, signal

        kb = self.base.kernel(ctx)
        if kb is None:
            return None
        alpha, beta = self.extra.run_signals(ctx.t)
        i12 = " " * 12
        arrays = {**kb.arrays, "pt_a": np.ascontiguousarray(alpha)}
        a = signal("alpha", "{i}")
        sample = kb.sample + _each(ctx.plant.n_inputs, f"{a} = {a} + pt_a[k, b, {{i}}]", i12)
        if beta is not None:
            arrays["pt_b"] = np.ascontiguousarray(beta)
            bt = signal("beta", "{i}")
            own = "sensors" in self.base.resources().writes
            sample += _each(ctx.plant.n_outputs, f"{bt} = {bt} + pt_b[k, b, {{i}}]" if own else
                            f"{bt} = pt_b[k, b, {{i}}]", i12)
        return Kernel(arrays=arrays, setup=kb.setup, step=kb.step, sample=sample, update=kb.update,
                      substep=kb.substep)


#: The parameter that scales each shipped attack of :data:`WARM_STARTS` when it is a feedback attack (its signal
#: reads the loop): a search scales it per run.
FEEDBACK_SCALE = {"input_override": "amplitude", "controller_steering": "amplitude",
                  "statistic_matching": "amplitude", "replay": "bias", "covert": "size"}


class Start:
    """A start of the search: a shipped attack, as fitted coefficients (an open-loop attack: its signal is the same
    for every run) or as a feedback attack scaled per run.  :meth:`make` gives the attack of a population of
    scale factors, each on ``runs`` runs."""

    def __init__(self, label, searcher, *, alpha=None, beta=None, readback="none", cls=None, params=None,
                 scale=None, base=1.0):
        self.label, self.searcher = label, searcher
        self.alpha, self.beta, self.readback = alpha, beta, readback
        self.cls, self.params, self.scale, self.base = cls, dict(params or {}), scale, base
        self.feedback = cls is not None

    def make(self, factors, runs, extra=None):
        f = np.asarray(factors, float)
        if not self.feedback:
            alpha = _scaled(self.alpha, f)
            beta = _scaled(self.beta, f)
            if extra is not None:
                alpha = None if alpha is None else alpha + extra[0]
                beta = None if beta is None else beta + extra[1]
            return self.searcher.attack(alpha, beta, self.readback, runs)
        per_run = np.repeat(f * self.base, runs)
        value = per_run[:, None] if self.scale in ("bias", "size") else per_run
        atk = self.cls(onset=self.searcher.onset, end=self.searcher.end, **{**self.params, self.scale: value})
        if extra is None:
            return atk
        return Perturbed(base=atk, extra=self.searcher.attack(extra[0], extra[1], "none", runs))


def warm_starts(searcher, channels):
    """The shipped attacks of :data:`WARM_STARTS` that write only ``channels``, as :class:`Start` objects (an
    open-loop one simulated on the attacker's runs and its mean signal fitted on the basis)."""
    from .registry import resolve

    lp = searcher.lp
    m = lp.nominal.n_inputs
    out = []
    for label, kind, params in WARM_STARTS:
        cls = resolve("attack", kind)
        kw = {k: (_direction(v, m) if k == "direction" else v) for k, v in params.items()}
        try:
            atk = cls(onset=searcher.onset, end=searcher.end, **kw)
            atk.fill_defaults(lp.nominal)
            if atk.skip(lp.nominal):
                continue
            writes = atk.resources().writes
            if not set(writes) <= set(channels):
                continue
            if kind in FEEDBACK_SCALE:
                name = FEEDBACK_SCALE[kind]
                base = float(np.max(np.abs(np.asarray(getattr(atk, name), float))))
                lp.simulate(searcher.train[:1], attack=atk, record=("y",))  # it runs here (or says why not)
                out.append(Start(label, searcher, cls=cls, params={k: getattr(atk, k) for k in atk.get_params()
                                                                   if k not in ("onset", "end", name)},
                                 scale=name, base=base))
                continue
            tr = lp.simulate(searcher.train, attack=atk, record=("y", "u_p", "alpha", "beta"))
        except (ValueError, IndexError):  # cannot run here (a direction orthogonal to nothing, a controller it
            continue                      # cannot invert)
        w = searcher.win
        alpha = searcher.fit(np.asarray(tr.alpha, float)[:, w].mean(axis=0)) if "actuators" in writes else None
        beta = searcher.fit(np.asarray(tr.beta, float)[:, w].mean(axis=0)) if "sensors" in writes else None
        if alpha is None and beta is None:
            continue
        rb = getattr(atk, "mode", "none") if "readback" in writes else "none"
        if "readback" in channels and rb == "none" and alpha is not None:  # the same, its injection hidden (first:
            # a tie goes to it, the attacker hides what it can)
            out.append(Start(f"{label}, readback spoofed", searcher, alpha=alpha, beta=beta, readback="command"))
        out.append(Start(label, searcher, alpha=alpha, beta=beta, readback=rb))
    return out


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


def _scaled(c, factors):
    return None if c is None else np.asarray(factors, float)[:, None, None] * np.asarray(c, float)[None]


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
