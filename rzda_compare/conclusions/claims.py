"""The paper's qualitative claims, each scored with a figure measured on a scenario study's runs (a pure
function of the scenario table; the report's first page and the README's blocks call it)."""

from __future__ import annotations

import numpy as np
import pandas as pd

from ..style import fmt

__all__ = ["claim_rows", "CLAIM_TOLERANCE"]

#: Columns of a scenario table that end in ``_time`` but are not the plant's failure events.
_NOT_EVENTS = ("detection_time", "recovery_time", "twin_alarm_time")

#: A claim that a signal converges to the attack (or the output to the reference) is scored as met when
#: the measured gap is below this fraction of the attack's size (of the recovery band for the output).
CLAIM_TOLERANCE = 0.1


def _mean(x):
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    return float(x.mean()) if x.size else np.nan


def claim_rows(scenario, run_names=None, claims=None, failure_event=None, floor=None):
    """The paper's qualitative claims, each scored with a figure measured on a scenario study's runs.

    Returns rows ``[claim, measured, met]`` (``met`` is ``"yes"``, ``"no"`` or ``"-"`` where the runs
    cannot say).  The claims: the in-loop alarm's detection time (against the paper's
    ``claims.detection_time``); that the residual converges to the attack (Theorem 1: the gap
    ``RMS(r - bias - alpha) / RMS(alpha)`` over the last tenth of the attack, met below
    :data:`CLAIM_TOLERANCE`); that each recovery's NN output converges to the attack (``RMS(z_r -
    alpha) / RMS(alpha)``); that the output follows the reference under recovery (``max |y - r|`` from
    the onset); and that the detector does not interfere with the closed
    loop (no in-loop alarm, which would switch a recovery on, in an attack-free run).  The tracking
    claim is met when the recovery's error is within the band of the attack-free runs' own and no run's plant
    failed (an emptied tank does not follow the reference, whatever the error until it emptied).  A run fails
    where the plant's ``failure_event`` column is set (without it: any event column); the other event
    columns say how.  The gaps are taken over the last tenth of the attack before the plant failed.
    ``floor``: the in-loop alarm's smallest threshold in a noise-free scenario, which the residual must exceed
    first, so it sets the detection time (the row says so).
    """
    from ..study.scenario import RECOVERY_BAND

    names = run_names or {}
    claims = claims or {}
    failure_event = failure_event if failure_event is not None else ""
    ok = scenario[scenario["status"] == "ok"] if "status" in scenario else scenario
    rows = []
    att = ok[ok["kind"] == "attacked"]
    nrm = ok[ok["kind"] == "normal"]
    if len(att):
        det = att["detection_time"].to_numpy(float)
        seen = np.isfinite(det)
        p = claims.get("detection_time")
        med = float(np.median(det[seen])) if seen.any() else np.nan
        out = att["outcome"].astype(str).to_numpy() if "outcome" in att else np.where(seen, "detected", "missed")
        counts = {k: int(np.sum(out == k)) for k in ("detected", "late", "missed", "pre_onset")}
        how = ", ".join(f"{w} {counts[k]}" for k, w in (("late", "late"), ("missed", "missed"),
                                                       ("pre_onset", "alarmed before the onset")) if counts[k])
        text = (f"median {fmt(med, 3)} s after the onset; {counts['detected']} of {len(det)} runs detected by the "
                "deadline" + (f" ({how})" if how else "") if seen.any() else f"not detected in {len(det)} runs")
        if floor is not None and seen.any() and med > 0:  # an alarm at the onset was not held back by the floor
            text += (f"; noise-free: the threshold is at least alarm.floor = {floor:g}, which the residual must "
                     "first exceed, so the floor sets this time, not the detector")
        rows.append(["detection time" + (f" (paper: {p:g} s)" if p is not None else ""), text,
                     "-" if p is None else ("yes" if counts["detected"] == len(det) and abs(med - p) <= 1.0
                                            else "no")])
        gap = _mean(att.get("residual_attack_gap", pd.Series(dtype=float)))
        rows.append(["the residual converges to the attack (Theorem 1)",
                     f"gap {fmt(gap, 2)} of the attack's size over its last tenth (bias removed)" if np.isfinite(gap)
                     else "not measured", "-" if not np.isfinite(gap) else ("yes" if gap < CLAIM_TOLERANCE else "no")])
    for kind, g in ok[ok["kind"].astype(str).str.startswith("recovery")].groupby("kind", sort=False):
        label = names.get(kind, str(kind))
        gap = _mean(g.get("nn_attack_gap", pd.Series(dtype=float)))
        rows.append([f"the recovery's output converges to the attack ({label})",
                     f"gap {fmt(gap, 2)} of the attack's size" if np.isfinite(gap) else "not measured",
                     "-" if not np.isfinite(gap) else ("yes" if gap < CLAIM_TOLERANCE else "no")])
        events = [c for c in g.columns if c.endswith("_time") and c not in _NOT_EVENTS]
        failed = np.zeros(len(g), bool)
        if events:
            words = []
            for c in events:
                hit = np.isfinite(g[c].to_numpy(float))
                if failure_event in g and c == failure_event:
                    continue
                failed |= hit
                if hit.any():
                    words.append(f"{c.removesuffix('_time').replace('_', ' ')} in {int(hit.sum())}")
            if failure_event in g:
                failed = np.isfinite(g[failure_event].to_numpy(float))
            rows.append([f"the plant stays within its limits under recovery ({label})",
                         f"{int(failed.sum())} of {len(g)} runs fail" + (f" ({', '.join(words)})" if words else ""),
                         "yes" if not failed.any() else "no"])
        err = _mean(g["max_track_err_attack"]) if "max_track_err_attack" in g else np.nan
        base = _mean(nrm["max_track_err_attack"]) if "max_track_err_attack" in nrm and len(nrm) else 0.0
        base = base if np.isfinite(base) else 0.0
        # tracking is claimed of a plant that survives: a run whose plant failed does not follow the reference,
        # however small the error measured until it failed
        lost = f"; the plant failed in {int(failed.sum())} of {len(g)} runs" if failed.any() else ""
        rows.append([f"the output follows the reference ({label})",
                     f"max |y - r| {fmt(err, 2)} from the onset, {fmt(base, 2)} without attack (band {RECOVERY_BAND:g})"
                     + lost if np.isfinite(err) else "not measured",
                     "-" if not np.isfinite(err) else ("yes" if err <= base + RECOVERY_BAND and not failed.any()
                                                       else "no")])
    if len(nrm):
        k = int(nrm["false_alarm"].astype(bool).sum())
        rows.append(["without interfering with the closed loop (no alarm without attack)",
                     f"the in-loop alarm fires in {k} of {len(nrm)} attack-free runs", "yes" if k == 0 else "no"])
    return rows
