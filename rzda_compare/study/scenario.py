"""The paper's scenarios: attack-free, attacked, attacked with each recovery, and their indices.

All run kinds of a scenario share their noise streams (common random numbers).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from ..engine import Trace
from ..metrics import (
    alarm_exceedance,
    alarm_index,
    attack_success_rate,
    false_alarm,
    gamma_note,
    max_tracking_error,
)
from ..verdict import classify_runs, first_attributable, run_deadlines
from .loop import build_loop

__all__ = ["ScenarioResult", "run_scenario", "scenario_traces", "score_scenario", "summarize", "load_traces",
           "recovery_time", "RECOVERY_BAND", "example_run"]

#: Band (output units) around the reference within which a run counts as recovered after the attack.
RECOVERY_BAND = 0.2


def recovery_time(t, x, r, t_from, band):
    """Seconds after ``t_from`` from which ``max |x - r| <= band`` holds to the end of the run; ``nan`` if never."""
    t = np.asarray(t)
    sel = t >= t_from - 1e-9
    err = np.abs(np.asarray(x)[sel] - np.asarray(r)[sel]).max(axis=1)
    out = err > band
    if not out.any():
        return 0.0
    last = np.flatnonzero(out)[-1]
    if last == out.size - 1:
        return float("nan")
    return float(t[sel][last + 1] - t_from)


@dataclass
class ScenarioResult:
    spec: dict
    table: pd.DataFrame
    traces: dict  # kind -> Trace


def scenario_traces(lp, run_ids):
    """``{"normal", "attacked", "recovery_<label>" ...}`` traces with the in-loop detector."""
    traces = {"normal": lp.simulate(run_ids, detector=lp.in_loop_detector()),
              "attacked": lp.simulate(run_ids, attack=True, detector=lp.in_loop_detector())}
    for label in lp.mitigator_labels:
        traces[f"recovery_{label}"] = lp.simulate(run_ids, attack=True, detector=lp.in_loop_detector(),
                                                  mitigator=lp.mitigator(label))
    return traces


def run_scenario(spec: dict, *, Ts=None, n_sub=None, run_ids=None) -> ScenarioResult:
    """Simulate a validated (unswept) spec's scenario: attack-free, attacked, attacked with each recovery.

    ``Ts`` and ``n_sub`` override the spec (used by the convergence test);
    ``run_ids`` default to ``range(sim.n_runs)``.

    Parameters
    ----------
    spec : dict
        A validated spec with mitigators.
    Ts, n_sub : float, int, optional
        Override the spec's sample period and sub-steps.
    run_ids : sequence of int, optional
        The runs to simulate.

    Returns
    -------
    ScenarioResult
        The traces of each run kind and the scenario table.
    """
    lp = build_loop(spec, Ts=Ts, n_sub=n_sub)
    run_ids = np.arange(int(spec.sim.n_runs)) if run_ids is None else np.asarray(run_ids)
    traces = scenario_traces(lp, run_ids)
    return ScenarioResult(spec=spec, table=score_scenario(lp, traces), traces=traces)


def failure_times(lp, tr):
    """Per run, the time the plant left its operating region (its ``failure_event``; ``nan`` if never)."""
    name = getattr(lp.plant, "failure_event", None)
    return np.asarray(tr.events[name], float) if name in tr.events else np.full(tr.n_runs, np.nan)


def score_scenario(lp, traces):
    """Tidy table: one row per run kind and run, with every index (the plant's events as columns).

    The in-loop alarm is scored as every passive detector is (:mod:`rzda_compare.verdict`): an alarm
    before the onset is a false alarm (``outcome = "pre_onset"``); the detection time is that of the
    first sample at or after the onset where the run alarms and its attack-free twin (the
    ``normal`` run with the same noise) does not; ``outcome`` compares it with the run's deadline.
    ``twin_alarm_time`` is the twin's first alarm after the onset (``nan`` if none).
    """
    spec, rule = lp.spec, lp.alarm
    onset, end = lp.onset, lp.end
    normal, attacked = traces["normal"], traces["attacked"]
    t = normal.t
    rows = []
    fixed = lp.alarm_baseline()
    req = lp.requirements
    exceed_normal = alarm_exceedance(t, normal.residual, rule, fixed)
    fa_normal = exceed_normal.any(axis=1)
    after = t >= onset - 1e-9
    twin_after = exceed_normal[:, after]
    twin_time = np.where(twin_after.any(axis=1), t[after][np.argmax(twin_after, axis=1)], np.nan)
    win = (t >= rule.window[0]) & (t < rule.window[1])
    note = gamma_note(attacked.z, normal.z)
    for kind, tr in traces.items():
        exceed = alarm_exceedance(t, tr.residual, rule, fixed)
        fa = false_alarm(t, alarm_index(t, tr.residual, rule, fixed), onset)
        own = first_attributable(exceed[:, after], exceed_normal[:, after], 0.5)
        t_alarm = np.where(own >= 0, t[after][np.clip(own, 0, None)], np.nan)
        t_fail = failure_times(lp, tr)
        outcome, det = classify_runs(t_alarm, fa, run_deadlines(onset, req, t_fail), onset)
        if kind.startswith("recovery"):
            gamma = attack_success_rate(tr.z, attacked.z, normal.z)
            sel = (t >= onset - 1e-9) & (t < end - 1e-9)
            gamma_win = attack_success_rate(tr.z[:, sel], attacked.z[:, sel], normal.z[:, sel])
        else:
            gamma = gamma_win = np.full(tr.n_runs, np.nan)
        stop = np.where(np.isfinite(t_fail) & (t_fail < end), t_fail, end)
        for b in range(tr.n_runs):
            row = {
                "scenario": spec.name, "kind": kind, "run": int(tr.run_ids[b]),
                "detection_time": det[b] if kind != "normal" else np.nan,
                "outcome": str(outcome[b]) if kind != "normal" else "",
                "false_alarm": bool(fa[b]) if kind != "normal" else bool(fa_normal[b]),
                "twin_alarm_time": float(twin_time[b]),
                "alarm_n_sigma": float(rule.n_sigma),
                "gamma": gamma[b], "gamma_attack_window": gamma_win[b],
                "max_track_err_attack": max_tracking_error(t, tr.x[b:b + 1], tr.r, onset, stop[b])[0],
                "max_track_err_after": max_tracking_error(t, tr.x[b:b + 1], tr.r, end, None)[0],
                "recovery_time": recovery_time(t, tr.x[b], tr.r, end, RECOVERY_BAND),
            }
            for name, v in tr.events.items():
                v = np.asarray(v)
                row[name] = v[b].item() if v.dtype.kind in "iub" else float(v[b])
            for j in range(normal.residual.shape[2]):
                row[f"residual_bias{j + 1}"] = float(np.nanmean(normal.residual[b, win, j]))
            row["peak_u_p"] = float(np.max(tr.u_p[b]))
            if kind != "normal":
                # the last tenth of the attack before the plant failed (after a failure no claim applies)
                tail = (t >= stop[b] - 0.1 * (stop[b] - onset) - 1e-9) & (t < stop[b] - 1e-9)
                row["residual_attack_gap"] = _gap(tr.residual, tr.alpha, b, tail, normal.residual[b, win].mean(axis=0))
                row["nn_attack_gap"] = _gap(tr.z_r, tr.alpha, b, tail) if kind.startswith("recovery") else np.nan
            if kind.startswith("recovery") and note[b]:
                row["gamma_note"] = str(note[b])
            rows.append(row)
    return pd.DataFrame(rows)


def _gap(signal, alpha, b, tail, bias=0.0):
    """How far a signal is from the attack over ``tail``: ``RMS(signal - bias - alpha) / RMS(alpha)``.

    The paper's claims that the residual (Theorem 1) and the NN output converge to the attack, as a
    number: 0 where they do, 1 where the signal is as far from the attack as the attack from 0.
    ``nan`` where a signal is not recorded or has another width than the attack.
    """
    if signal is None or alpha is None or np.shape(signal)[-1] != np.shape(alpha)[-1] or not tail.any():
        return np.nan
    a = np.asarray(alpha)[b, tail]
    size = np.sqrt(np.mean(a ** 2))
    if not size > 0:
        return np.nan
    return float(np.sqrt(np.mean((np.asarray(signal)[b, tail] - bias - a) ** 2)) / size)


def example_run(table):
    """The run a scenario's pages show, by a stated rule: the attacked run with the median detection time.

    Among the attacked runs detected by the in-loop alarm (``outcome`` detected or late), the one
    whose detection time is the lower median (ties: the lowest run id); without such a run, the first
    run.  Returns ``(run id, the rule in words)``.
    """
    att = table[table["kind"] == "attacked"].sort_values("run")
    seen = att[np.isfinite(att["detection_time"].to_numpy(float))]
    if seen.empty:
        return int(att["run"].iloc[0]), "the first run (no attacked run was detected)"
    order = seen.sort_values(["detection_time", "run"], kind="stable")
    pick = order.iloc[(len(order) - 1) // 2]
    return int(pick["run"]), "the attacked run with the median detection time"


def summarize(table: pd.DataFrame) -> pd.DataFrame:
    """Mean over runs of the headline scenario indices, one row per run kind.

    The plant's event times (columns ``*_time`` other than the detection and
    recovery times, e.g. the four-tank's ``emptied_time``) are included.
    """
    events = [c for c in table.columns if c.endswith("_time")
              and c not in ("detection_time", "recovery_time", "twin_alarm_time")]
    cols = ["detection_time", "gamma", "gamma_attack_window", "max_track_err_attack"] + events
    g = table.groupby("kind", sort=False)[cols].mean()
    g["false_alarms"] = table.groupby("kind", sort=False)["false_alarm"].sum()
    g["runs"] = table.groupby("kind", sort=False).size()
    return g


def load_traces(folder):
    """``kind -> Trace`` from the ``traces_<kind>.npz`` or ``<kind>.npz`` files of a folder."""
    from pathlib import Path

    out = {}
    for p in sorted(Path(folder).glob("*.npz")):
        out[p.stem.removeprefix("traces_")] = Trace.load(p)
    return out
