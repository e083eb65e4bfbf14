"""The detector-aware attack: the attack of a parametrised family that does the most damage while one detector's
statistic stays below its calibrated threshold, found by optimisation over simulated runs.

The worst case of the resource classes (Teixeira et al. 2015): the attacker knows the plant, the controller, the
detector, how it is judged and its threshold, and can simulate the loop, but not the noise of the runs it will be
scored on.  The family is the robust ZDA scaled by a gain (:class:`ScaledZDA`): its offset along the unstable
zero-dynamics direction sets how fast the attack grows, its gain how far the injected input departs from the
zero-dynamics input.  :func:`worst_case_attack` searches that family with
:func:`scipy.optimize.differential_evolution` (Storn & Price 1997) on the attacker's own simulated runs, then
pushes the best offset to the edge of stealth by bisection, and scores the result on the case's evaluation runs.

*Damage* is the zero dynamics' excursion from the attack-free twin's, ``|z(t) - z_0(t)|``
(:func:`rzda_compare.study.tasks.excursion`), its
largest value while the attack is *stealthy*: from the onset to the end of the attack or the plant's failure,
whichever comes first (after the failure no alarm helps the defender).  A run is stealthy when the detector has no
attributable alarm in that span (:func:`rzda_compare.verdict.first_attributable`: the statistic above the
threshold where the attack-free twin is not).  The attacker holds itself to more on its own runs: no attributable
alarm, and an increment of the statistic over the twin's of at most ``margin h`` at every sample, so that a run
with other noise can only alarm where its attack-free statistic is within ``margin h`` of the threshold.

References
----------
.. [1] A. Teixeira, I. Shames, H. Sandberg, K.H. Johansson, "A secure control framework for resource-limited
   adversaries", Automatica 51, 2015.
.. [2] G. Park, C. Lee, H. Shim, Y. Eun, K.H. Johansson, "Stealthy adversaries against uncertain cyber-physical
   systems: threat of robust zero-dynamics attack", IEEE TAC 64(12), 2019.
.. [3] R. Storn, K. Price, "Differential evolution - a simple and efficient heuristic for global optimization over
   continuous spaces", Journal of Global Optimization 11, 1997.
"""

from __future__ import annotations

import numpy as np

from .attacks import RobustZDA
from .base import Param
from .registry import allow_imports, modules_beside
from .stats import binomial_interval, median_interval
from .study.integrity import record_in_manifest
from .verdict import first_attributable

__all__ = ["ScaledZDA", "worst_case_attack", "run_worst_case", "STEALTH_MARGIN"]

#: The attacker's back-off on its own runs: the attack raises the statistic by at most ``margin h`` anywhere.
STEALTH_MARGIN = 0.02


class ScaledZDA(RobustZDA):
    """The robust ZDA with its input scaled: ``alpha = gain * (u*_n(delta + z*_n, x*) - u*_n(z*_n, x*))``.

    ``gain = 1`` is :class:`~rzda_compare.attacks.RobustZDA`.  With ``gain != 1`` the injected input departs
    from the nominal zero-dynamics input, the output moves and the controller answers; a detector-aware attacker
    (:func:`worst_case_attack`) trades that against the offset ``delta0``.

    Parameters
    ----------
    gain : float
        Factor on the robust ZDA's input.
    onset, end, delta0, x_star
        As :class:`~rzda_compare.attacks.RobustZDA`.
    """

    open_loop = True
    parameters = {**{k: v for k, v in RobustZDA.parameters.items() if k != "form"},  # the corrected form scaled
                  "gain": Param(1.0, "factor on the robust ZDA's input (1: the robust ZDA)", low=0)}

    def _alpha(self, y):
        return float(self.gain) * super()._alpha(y)


def _stop_index(t_w, failure):
    """Per run, the number of window samples before the plant's failure (all of them if it does not fail)."""
    fail = np.asarray(failure, float)
    return np.where(np.isfinite(fail), np.searchsorted(t_w, fail - 1e-9), t_w.size)


def _judge(t_w, stat, twin, exc, failure, h, margin):
    """Per run, over the stealthy span: the damage, whether the run is stealthy, and the attacker's slack.

    Returns ``(damage, stealthy, slack)``.  ``slack`` is the larger of the attack's largest increment of the
    statistic over the twin's less ``margin h``, and the statistic's largest excess over ``h`` where the twin is
    below ``h``, both over ``h``: at most 0 when the attacker's own rule holds (the attack adds at most
    ``margin h`` to the statistic anywhere, and raises no attributable alarm on the run).  Both parts are
    continuous in the attack and at most 0 without one.
    """
    stop = _stop_index(t_w, failure)
    live = np.arange(t_w.size)[None, :] < stop[:, None]
    first = first_attributable(np.where(live, stat, -np.inf), np.where(live, twin, -np.inf), h)
    rise = np.where(live, stat - twin, -np.inf).max(axis=1) - margin * h
    over = np.where(live & (twin <= h), stat - h, -np.inf).max(axis=1)
    damage = np.where(live, exc, 0.0).max(axis=1)
    return damage, first < 0, np.maximum(rise, over) / h


class _Case:
    """One case's loop, one detector and its threshold; the twins of a set of runs, simulated once."""

    def __init__(self, lp, entry):
        from .study.tasks import detector_statistics

        self.lp, self.entry = lp, entry
        self._stats = detector_statistics
        cal_ids = np.arange(int(lp.spec.sim.n_runs), int(lp.spec.sim.n_runs) + int(lp.spec.calibration.n_runs))
        from .metrics import Evaluation, calibrate_threshold, monitored_max

        cal = self._statistics(lp.calibration_traces(cal_ids, record=("y", "u_p")))
        cal_max = np.concatenate([monitored_max(tr_t, s, lp.evaluation.commissioning[1])
                                  for tr_t, s in cal.values()])
        self.threshold = max(calibrate_threshold(cal_max, float(lp.spec.calibration.target_far)),
                             Evaluation.threshold_floor)
        self._twins = {}

    def _statistics(self, traces):
        det = self.lp.detector(self.entry)
        stats = self._stats(self.lp, det, traces)
        return {k: (traces[k].t, stats[k]) for k in traces}

    def twin(self, run_ids):
        """The attack-free twins of ``run_ids`` and the detector's statistic on them (computed once)."""
        key = tuple(int(i) for i in run_ids)
        if key not in self._twins:
            tr = self.lp.simulate(np.asarray(run_ids), record=("y", "u_p"))
            self._twins[key] = (tr, self._statistics({"normal": tr})["normal"][1])
        return self._twins[key]

    def evaluate(self, attack, run_ids, margin):
        """``(damage, stealthy, slack, failure)`` per run of ``run_ids`` under ``attack``."""
        from .study.scenario import failure_times
        from .study.tasks import excursion

        lp = self.lp
        normal, twin = self.twin(run_ids)
        attacked = lp.simulate(np.asarray(run_ids), attack=attack, record=("y", "u_p"))
        stat = self._statistics({"attacked": attacked})["attacked"][1]
        t = attacked.t
        win = (t >= lp.onset - 1e-9) & (t < lp.end - 1e-9)
        failure = failure_times(lp, attacked)
        damage, stealthy, slack = _judge(t[win], stat[:, win], twin[:, win], excursion(attacked, normal, lp.onset,
                                                                                       lp.end),
                                         failure, self.threshold, margin)
        return damage, stealthy, slack, failure


def _family(lp, delta0, gain):
    """The family member: the case's attack window and operating point, offset ``delta0`` and ``gain``."""
    a = lp.attack()
    return ScaledZDA(onset=float(a.onset), end=float(a.end), delta0=float(delta0), gain=float(gain),
                     x_star=getattr(a, "x_star", None))


def worst_case_attack(lp, entry, *, delta0=None, gain=(0.5, 1.5), n_train=20, margin=STEALTH_MARGIN, popsize=5,
                      maxiter=6, seed=0, train_start=None, progress=None):
    """The :class:`ScaledZDA` that does the most damage under one detector while staying stealthy.

    Parameters
    ----------
    lp : Loop
        The case's loop (:func:`rzda_compare.study.loop.build_loop`); its attack gives the window and ``x*``.
    entry : Entry
        The detector's spec entry (one of ``lp.detector_entries``).
    delta0 : (float, float), optional
        Range of the offset along the unstable zero-dynamics direction, searched on a log scale (the plant's
        sign convention; default ``(1e-12, 10)`` times the plant's default offset).
    gain : (float, float)
        Range of the gain.
    n_train : int
        The attacker's own runs (ids after every run of the case: other noise than the scored runs').
    margin : float
        The attacker's back-off on its own runs (:data:`STEALTH_MARGIN`).
    popsize, maxiter : int
        Of :func:`scipy.optimize.differential_evolution`.
    seed : int
        Of the optimiser (the runs' noise follows ``sim.seed``).
    train_start : int, optional
        First run id of the attacker's runs (default: after the case's evaluation, calibration and baseline runs).
    progress : callable, optional
        Called with a short line after each stage.

    Returns
    -------
    dict
        The row: ``threshold``, the attack found (``delta0``, ``gain``), ``train_damage`` and ``train_slack``,
        the number of simulated evaluations, and on the case's evaluation runs ``stealthy_rate``,
        ``damage_median``, ``success_rate`` (the plant fails with no attributable alarm before), each with a
        95 % interval, and the scale ``delta0_hi`` that bounds the search (``at_bound``: the best offset is the
        range's top: the detector does not limit the family there).
    """
    from scipy.optimize import NonlinearConstraint, brentq, differential_evolution

    case = _Case(lp, entry)
    h = case.threshold
    given = getattr(lp.attack(), "delta0", None)
    if given is None:
        given = type(lp.nominal).study_default("attack.delta0", "worst_case.delta0")
    base = float(given) if np.ndim(given) == 0 else None
    if delta0 is None:
        if base is None:
            raise ValueError("worst_case: the case's attack gives delta0 per zero coordinate; give the range of the "
                             "offset (worst_case.delta0)")
        delta0 = (1e-12 * abs(base), 10.0 * abs(base))
    lo, hi = (float(v) for v in delta0)
    sign = -1.0 if (base is not None and base < 0) else 1.0
    start = int(lp.spec.sim.n_runs) + int(lp.spec.calibration.n_runs) + int(lp.spec.calibration.baseline_runs)
    train = np.arange(start if train_start is None else int(train_start), (start if train_start is None
                                                                           else int(train_start)) + int(n_train))
    memo = {}

    def run(theta):
        key = (round(float(theta[0]), 12), round(float(theta[1]), 12))
        if key not in memo:
            d, _, slack, _ = case.evaluate(_family(lp, sign * 10.0 ** key[0], key[1]), train, margin)
            memo[key] = (float(np.median(d)), float(slack.max()))
        return memo[key]

    bounds = [(np.log10(lo), np.log10(hi)), tuple(float(g) for g in gain)]
    differential_evolution(lambda th: -run(th)[0], bounds, constraints=NonlinearConstraint(
        lambda th: run(th)[1], -np.inf, 0.0), popsize=popsize, maxiter=maxiter, tol=0, seed=seed, polish=False,
        init="latinhypercube")
    feasible = [(k, v) for k, v in memo.items() if v[1] <= 0]
    if progress:
        progress(f"{entry.label}: {len(memo)} evaluations, {len(feasible)} stealthy on the attacker's runs")
    runs = np.arange(int(lp.spec.sim.n_runs))
    n = int(runs.size)
    row = {"detector": entry.label, "threshold": h, "delta0_lo": sign * lo, "delta0_hi": sign * hi,
           "n_train": int(n_train), "margin": float(margin), "n_runs": n}
    if not feasible:  # no member is stealthy on the attacker's runs: the worst case is not to attack
        row.update(found=False, delta0=0.0, gain=np.nan, at_bound=False, train_damage=0.0,
                   train_slack=min(v[1] for v in memo.values()), evaluations=len(memo), stealthy_rate=1.0,
                   stealthy_rate_lo=binomial_interval(n, n)[0], stealthy_rate_hi=1.0, damage_median=0.0,
                   damage_median_lo=0.0, damage_median_hi=0.0)
        if getattr(lp.plant, "failure_event", None):
            row.update(success_rate=0.0, success_rate_lo=0.0, success_rate_hi=binomial_interval(0, n)[1])
        if progress:
            progress(f"{entry.label}: no stealthy attack in the family down to delta0 = {lo:.3g}")
        return row
    log_d, g = max(feasible, key=lambda kv: (kv[1][0], -kv[0][0]))[0]
    # push the offset to the edge of stealth at the best gain (the damage grows with it)
    if run((bounds[0][1], g))[1] <= 0:
        log_d = bounds[0][1]
    elif run((log_d, g))[1] <= 0:
        edge = brentq(lambda x: run((x, g))[1], log_d, bounds[0][1], xtol=0.01)
        lo_x = edge
        while run((lo_x, g))[1] > 0 and lo_x > log_d:  # the root's own side may be infeasible: step inside
            lo_x -= 0.01
        log_d = max(lo_x, log_d)
    d_train, s_train = run((log_d, g))
    attack = _family(lp, sign * 10.0 ** log_d, g)
    damage, stealthy, _, failure = case.evaluate(attack, runs, 0.0)
    fails_hidden = np.isfinite(failure) & stealthy
    row.update(found=True, delta0=sign * 10.0 ** log_d, gain=g, at_bound=bool(log_d >= bounds[0][1] - 1e-12),
               train_damage=d_train, train_slack=s_train, evaluations=len(memo))
    k = int(stealthy.sum())
    row["stealthy_rate"], (row["stealthy_rate_lo"], row["stealthy_rate_hi"]) = k / n, binomial_interval(k, n)
    hidden = np.where(stealthy, damage, np.nan)
    row["damage_median"] = float(np.nanmedian(hidden)) if stealthy.any() else np.nan
    row["damage_median_lo"], row["damage_median_hi"] = median_interval(hidden, seed=seed)
    if getattr(lp.plant, "failure_event", None):
        c = int(fails_hidden.sum())
        row["success_rate"], (row["success_rate_lo"], row["success_rate_hi"]) = c / n, binomial_interval(c, n)
    if progress:
        progress(f"{entry.label}: delta0 = {row['delta0']:.3g}, gain = {g:.3g}, stealthy in {k} of {n} runs, "
                 f"damage {row['damage_median']:.3g}")
    return row


# --- a study's worst cases --------------------------------------------------------------------------------------

def _one(item):
    """One (case, detector) search; a failure is a row with its message."""
    case, position, out_file = item
    import json

    from .study.loop import build_loop

    spec = case.spec
    entry = spec.detectors[position]
    head = {"case": case.index, "case_id": case.case_id, **dict(case.params), "detector": entry.label}
    wc = spec.worst_case
    try:
        with allow_imports(case.imports), modules_beside(case.folder):  # in a worker: the study's opt-in, its folder
            lp = build_loop(spec)
            reason = lp.detector(entry).skip(lp.nominal)
            if reason:
                row = {**head, "status": "skipped", "error": reason}
            else:
                row = {**head, "status": "ok", "error": "", **worst_case_attack(
                    lp, entry, delta0=wc.delta0, gain=tuple(wc.gain), n_train=int(wc.n_train),
                    margin=float(wc.margin), popsize=int(wc.popsize), maxiter=int(wc.maxiter), seed=int(wc.seed))}
                row["detector"] = entry.label
    except Exception as exc:  # a failed search is a row, not a crash
        row = {**head, "status": "failed", "error": f"{type(exc).__name__}: {exc}"}
    tmp = out_file.with_suffix(".tmp")
    tmp.write_text(json.dumps(row, default=float))
    tmp.replace(out_file)
    return row


def run_worst_case(spec, out, *, jobs=1, detectors=None, progress=None):
    """The detector-aware attack against every detector of every case of a study: ``worst_case.csv`` in ``out``.

    Each (case, detector) search (:func:`worst_case_attack`, with the spec's ``[worst_case]`` settings) is saved
    as it finishes (``out/worst_case/<case_id>-<position>.json``), so a killed run resumes where it stopped; the
    table is written from the saved rows.  ``out`` may be the folder of the same spec's ``rzda run`` (run that
    first): its report then shows the searches beside the study.

    Parameters
    ----------
    spec : path or dict
        The study spec.
    out : path
        Output folder (created).
    jobs : int
        Worker processes.
    detectors : sequence of str, optional
        Only these detector labels.
    progress : callable, optional
        Called with one line per finished search.

    Returns
    -------
    pandas.DataFrame
        One row per case and detector.

    Raises
    ------
    SpecError
        For an invalid spec or an unknown detector label (nothing is written).
    StudyError
        For a folder that holds another spec's study or searches (nothing is written).
    """
    import json

    import pandas as pd

    raw, cases, labels, out = open_search(spec, out, jobs, detectors, "worst_case")
    todo, rows = [], []
    for case in cases:
        for position, label in enumerate(d.label for d in case.spec.detectors):
            if detectors and label not in detectors:
                continue
            f = out / "worst_case" / f"{case.case_id}-{position:02d}.json"
            if f.exists():
                rows.append(json.loads(f.read_text()))
            else:
                todo.append((case, position, f))
    if jobs > 1 and len(todo) > 1:
        from concurrent.futures import ProcessPoolExecutor, as_completed

        with ProcessPoolExecutor(jobs) as pool:
            for future in as_completed([pool.submit(_one, item) for item in todo]):  # progress as each finishes
                rows.append(future.result())
                if progress:
                    progress(_line(rows[-1], len(rows)))
    else:
        for item in todo:
            row = _one(item)
            rows.append(row)
            if progress:
                progress(_line(row, len(rows)))
    table = pd.DataFrame(rows)
    order = {lab: i for i, lab in enumerate(labels)}
    table = table.sort_values(["case", "detector"], key=lambda c: c.map(order) if c.name == "detector" else c,
                              kind="stable").reset_index(drop=True)
    table.to_csv(out / "worst_case.csv", index=False)
    record_in_manifest(out, [out / "worst_case.csv"], {out / "worst_case.csv": len(table)})  # a study's folder
    return table


def open_search(spec, out, jobs, detectors, sub):
    """A study's searches checked before anything is written: ``(raw spec, cases, detector labels, out)``, with
    ``out/<sub>`` made and the spec saved beside it.

    Raises
    ------
    SpecError
        For an invalid spec or an unknown detector label (nothing is written).
    StudyError
        For a folder that holds another spec's study or searches (nothing is written).
    """
    import json
    from pathlib import Path

    from .spec import SpecError
    from .study.cases import expand_cases

    raw, cases = expand_cases(spec)
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ValueError(f"--jobs must be an integer >= 1 (got {jobs!r})")
    labels = [d.label for d in cases[0].spec.detectors]
    if not labels:
        raise SpecError("detectors", "the study has no detector to attack")
    unknown = sorted(set(detectors or ()) - set(labels))
    if unknown:
        raise SpecError("detectors", f"no detector labelled {unknown} in the study (labels: {labels})")
    out = Path(out)
    _check_folder(out, raw)
    (out / sub).mkdir(parents=True, exist_ok=True)
    if not (out / "spec.json").exists():
        (out / "spec.json").write_text(json.dumps(raw, indent=2, sort_keys=True, default=str))
    return raw, cases, labels, out


def _check_folder(out, raw):
    """Refuse a folder that holds another spec's study or searches (before anything is written)."""
    import json

    from .spec import spec_hash
    from .study.store import StudyError

    man, spec = out / "manifest.json", out / "spec.json"
    if man.exists():
        if json.loads(man.read_text()).get("spec_hash") != spec_hash(raw):
            raise StudyError(f"--out {out}: holds the results of another spec; choose another folder")
    elif spec.exists():
        if json.loads(spec.read_text()) != json.loads(json.dumps(raw, default=str)):
            raise StudyError(f"--out {out}: holds the searches of another spec; choose another folder")
    elif out.exists() and any(out.iterdir()):
        raise StudyError(f"--out {out}: is not empty and holds no study; choose another folder")


def _line(row, i):
    if row.get("status") != "ok":
        return f"[{i}] case {row['case']} {row['detector']}: {row['status']} ({row.get('error', '')})"
    what = (f"delta0 = {row['delta0']:.3g}, gain = {row['gain']:.3g}" if row.get("found")
            else "no stealthy attack in the family")
    return (f"[{i}] case {row['case']} {row['detector']}: {what}; stealthy in {row['stealthy_rate']:.0%} of the "
            f"runs, damage {row['damage_median']:.3g}")
