"""Run a paper scenario: attack-free, attacked, attacked with each recovery variant.

All runs of a scenario share the noise streams (common random numbers), so
``gamma`` compares like with like.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from .attacks import RobustZDA
from .control import paper_pi
from .detector import DetectorSetup
from .engine import MeasurementNoise, Trace, simulate
from .metrics import (
    AlarmRule,
    Evaluation,
    alarm_index,
    attack_success_rate,
    auc,
    calibrate_threshold,
    detection_time,
    emptied_time,
    false_alarm,
    first_event,
    max_tracking_error,
    monitored_max,
    roc_curve,
)
from .mitigation import NNRecovery
from .plants.four_tank import FourTank
from .references import reference_from_spec
from .registry import make_detector
from .spec import plant_params, reference_table

__all__ = ["ScenarioResult", "run_scenario", "write_scenario", "DetectorStudyResult", "simulate_detector_traces",
           "score_detectors", "run_detector_study", "write_detector_study"]

#: The paper's claimed indices (Section V), shown beside the measured ones.
PAPER_CLAIMS = {
    "paper_a": {"detection_time": 0.0, "gamma": 0.0},
    "paper_b": {"detection_time": 0.0, "gamma": 0.0041},
    "paper_c": {"detection_time": 0.0, "gamma": 0.0019},
}


@dataclass
class ScenarioResult:
    spec: dict
    table: pd.DataFrame
    traces: dict  # kind -> Trace


def _noise(spec):
    n = spec["noise"]
    if n["noise_power"] is not None:
        return MeasurementNoise(power=float(n["noise_power"]), ts=float(n["noise_ts"]))
    return MeasurementNoise(std=float(n["noise_std"] or 0.0), ts=n["noise_ts"])


@dataclass
class _Loop:
    """The pieces of a validated spec's closed loop."""

    plant: FourTank
    nominal: FourTank
    controller: object
    reference: object
    attack: RobustZDA
    common: dict  # keyword arguments of simulate() shared by every run kind


def _loop(spec, Ts=None, n_sub=None):
    sim = spec["sim"]
    Ts = float(sim["Ts"] if Ts is None else Ts)
    n_sub = int(sim["n_sub"] if n_sub is None else n_sub)
    nominal = FourTank(plant_params(spec, "nominal"))
    a = spec["attack"]
    common = dict(horizon=float(sim["horizon"]), Ts=Ts, n_sub=n_sub, noise=_noise(spec), seed=int(sim["seed"]),
                  n_runs=int(sim["n_runs"]), detector_model=nominal)
    return _Loop(plant=FourTank(plant_params(spec, "true")), nominal=nominal, controller=paper_pi(nominal),
                 reference=reference_from_spec(reference_table(spec)),
                 attack=RobustZDA(onset=a["onset"], end=a["end"], delta0=a["delta0"], x_star=a["x_star"],
                                  model=nominal), common=common)


def run_scenario(spec: dict, *, Ts=None, n_sub=None) -> ScenarioResult:
    """Simulate a validated scenario spec; returns the per-run table and the traces.

    ``Ts`` and ``n_sub`` override the spec (used by the convergence test).
    """
    lp = _loop(spec, Ts, n_sub)
    plant, ctrl, ref, attack, common = lp.plant, lp.controller, lp.reference, lp.attack, lp.common
    rule = AlarmRule(window=tuple(spec["alarm"]["window"]), n_sigma=float(spec["alarm"]["n_sigma"]),
                     floor=float(spec["alarm"]["floor"]))
    m = spec["mitigation"]

    def det():
        return make_detector(spec["detector"]["name"], **spec["detector"]["params"])

    traces = {"normal": simulate(plant, ctrl, ref, detector=det(), **common),
              "attacked": simulate(plant, ctrl, ref, attack=attack, detector=det(), **common)}
    for variant in m["variants"]:
        mit = NNRecovery(lam=float(m["lam"]), variant=variant, norm=m["norm"], h_min=float(m["h_min"]),
                         x_star_window=float(m["x_star_window"]))
        traces[f"recovery_{variant}"] = simulate(plant, ctrl, ref, attack=attack, detector=det(), alarm=rule,
                                                 mitigator=mit, **common)
    return ScenarioResult(spec=spec, table=score_scenario(spec, traces, rule), traces=traces)


def score_scenario(spec, traces, rule):
    """Tidy table: one row per run kind and run, with every index."""
    onset, end = spec["attack"]["onset"], spec["attack"]["end"]
    normal, attacked = traces["normal"], traces["attacked"]
    t = normal.t
    rows = []
    fa_normal = false_alarm(t, alarm_index(t, normal.residual, rule), np.inf)
    for kind, tr in traces.items():
        idx = alarm_index(t, tr.residual, rule)
        det = detection_time(t, idx, onset)
        fa = false_alarm(t, idx, onset)
        t_empty, tank = emptied_time(t, tr.h)
        if kind.startswith("recovery"):
            gamma = attack_success_rate(tr.z, attacked.z, normal.z)
            sel = (t >= onset - 1e-9) & (t < end - 1e-9)
            gamma_win = attack_success_rate(tr.z[:, sel], attacked.z[:, sel], normal.z[:, sel])
        else:
            gamma = gamma_win = np.full(tr.n_runs, np.nan)
        stop = np.where(np.isfinite(t_empty) & (t_empty < end), t_empty, end)
        for b in range(tr.n_runs):
            rows.append({
                "scenario": spec["name"], "kind": kind, "run": int(tr.run_ids[b]),
                "detection_time": det[b] if kind != "normal" else np.nan,
                "false_alarm": bool(fa[b]) if kind != "normal" else bool(fa_normal[b]),
                "gamma": gamma[b], "gamma_attack_window": gamma_win[b],
                "max_track_err_attack": max_tracking_error(t, tr.x[b:b + 1], tr.r, onset, stop[b])[0],
                "max_track_err_after": max_tracking_error(t, tr.x[b:b + 1], tr.r, end, None)[0],
                "emptied_time": t_empty[b], "emptied_tank": int(tank[b]),
                "residual_bias1": float(np.nanmean(normal.residual[b, (t >= rule.window[0]) &
                                                                   (t < rule.window[1]), 0])),
                "residual_bias2": float(np.nanmean(normal.residual[b, (t >= rule.window[0]) &
                                                                   (t < rule.window[1]), 1])),
                "peak_u_p": float(np.max(tr.u_p[b])),
            })
    return pd.DataFrame(rows)


def write_scenario(result: ScenarioResult, out):
    """Write ``results.csv``, ``spec.json`` and one ``traces_<kind>.npz`` per run kind under ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    _write_csv(result.table, out / "results.csv")
    (out / "spec.json").write_text(json.dumps(result.spec, indent=2, sort_keys=True))
    for kind, tr in result.traces.items():
        tr.save(out / f"traces_{kind}.npz")
    return out


def summarize(table: pd.DataFrame) -> pd.DataFrame:
    """Mean over runs of the headline indices, one row per run kind."""
    cols = ["detection_time", "gamma", "gamma_attack_window", "max_track_err_attack", "emptied_time"]
    g = table.groupby("kind", sort=False)[cols].mean()
    g["false_alarms"] = table.groupby("kind", sort=False)["false_alarm"].sum()
    g["runs"] = table.groupby("kind", sort=False).size()
    return g


def load_traces(out):
    out = Path(out)
    return {p.stem.removeprefix("traces_"): Trace.load(p) for p in sorted(out.glob("traces_*.npz"))}


# --- detectors compared on the same traces --------------------------------------------------------------

@dataclass
class DetectorStudyResult:
    """Result of :func:`run_detector_study`.

    Attributes
    ----------
    runs : DataFrame
        One row per detector, run kind (``normal``, ``attacked``) and run.
    summary : DataFrame
        One row per detector: threshold at the target false-alarm
        probability, false-alarm rate (on attack-free runs not used for
        calibration), missed-detection rate (no alarm in the attack window),
        detection delay (over attacked runs without a false alarm before
        the onset), AUC over the attack window and over its first
        ``evaluation.early`` seconds.
    roc : DataFrame
        ROC points per detector (``pfa``, ``pd``, ``threshold``).
    examples : dict
        ``"<label>/<kind>"`` -> residual ``(N, n_r)`` of the first run, for plots.
    """

    spec: dict
    runs: pd.DataFrame
    summary: pd.DataFrame
    roc: pd.DataFrame
    examples: dict


def simulate_detector_traces(spec: dict) -> dict:
    """The traces every detector is scored on (no detector in the loop).

    ``calibration``: ``calibration.n_runs`` attack-free runs (run ids after
    the evaluation runs); ``normal`` and ``attacked``: ``sim.n_runs`` runs
    each, sharing their noise (common random numbers).
    """
    lp = _loop(spec)
    n_eval = int(spec["sim"]["n_runs"])
    n_cal = int(spec["calibration"]["n_runs"])
    common = {k: v for k, v in lp.common.items() if k not in ("n_runs", "detector_model")}
    args = (lp.plant, lp.controller, lp.reference)
    return {"calibration": simulate(*args, run_ids=np.arange(n_eval, n_eval + n_cal), **common),
            "normal": simulate(*args, run_ids=np.arange(n_eval), **common),
            "attacked": simulate(*args, attack=lp.attack, run_ids=np.arange(n_eval), **common)}


def _evaluation(spec):
    e = spec["evaluation"]
    return Evaluation(statistic=e["statistic"], window=float(e["window"]), drift=float(e["drift"]),
                      commissioning=tuple(e["commissioning"]))


def _residuals(det, setup, trace, seed):
    det.reset(setup.replace(n_runs=trace.n_runs), seed=seed)
    return det.run(trace.u_p, trace.y)


def score_detectors(spec: dict, traces: dict) -> DetectorStudyResult:
    """Score every detector of ``spec["detectors"]`` on the same stored traces.

    Nothing is simulated here: each detector is reset and run on the
    recorded ``(u_p, y)`` of each trace set.  A detector that raises gives
    a summary row with ``status="failed"`` and its message; the others go on.
    """
    lp = _loop(spec)
    ev = _evaluation(spec)
    target = float(spec["calibration"]["target_far"])
    onset, end = float(spec["attack"]["onset"]), float(spec["attack"]["end"])
    t = traces["normal"].t
    Ts = lp.common["Ts"]
    design = spec["design"]["point"] or [float(v) for v in lp.reference(np.array([0.0]))[0]]
    setup = DetectorSetup(model=lp.nominal, controller=lp.controller, x_design=tuple(design), Ts=Ts,
                          n_sub=lp.common["n_sub"], reference=lp.reference)
    seed = int(spec["sim"]["seed"])
    t_empty, _ = emptied_time(t, traces["attacked"].h)
    runs, summary, roc, examples = [], [], [], {}
    for entry in spec["detectors"]:
        label = entry["label"]
        head = {"detector": label, "registry_name": entry["name"], "params": json.dumps(entry["params"],
                                                                                        sort_keys=True)}
        try:
            det = make_detector(entry["name"], **entry["params"])
            head["information"] = "u_p, y, r (oracle)" if det.oracle else "u_p, y"
            res = {kind: _residuals(det, setup, traces[kind], seed) for kind in ("calibration", "normal", "attacked")}
            info = det.describe()
            scale = ev.scale(t, res["calibration"])
            z = {kind: ev.standardize(t, r, scale) for kind, r in res.items()}
            stat_cal = ev.statistic_of(t, z["calibration"])
            h = calibrate_threshold(monitored_max(t, stat_cal, ev.commissioning[1]), target)
            fa_idx = first_event(t, ev.alarms(t, z["normal"], [h])[:, :, 0], ev.commissioning[1])
            att_events = ev.alarms(t, z["attacked"], [h])[:, :, 0]
            att_idx = first_event(t, att_events, onset, end)
            # a delay is only measured on runs without a false alarm before the onset
            pre = first_event(t, att_events, ev.commissioning[1], onset) >= 0
            delay = np.where((att_idx >= 0) & ~pre, t[np.clip(att_idx, 0, None)] - onset, np.nan)
            hh, pfa, pd_ = roc_curve(t, ev, z["normal"], z["attacked"], onset, end)
            early = min(onset + float(spec["evaluation"]["early"]), end)
            auc_early = auc(*roc_curve(t, ev, z["normal"], z["attacked"], onset, early)[1:])
        except Exception as exc:  # a failed detector is a row, not a crash
            summary.append({**head, "status": "failed", "error": f"{type(exc).__name__}: {exc}"})
            continue
        for kind, idx in (("normal", fa_idx), ("attacked", att_idx)):
            tr = traces[kind]
            for b in range(tr.n_runs):
                runs.append({**head, "kind": kind, "run": int(tr.run_ids[b]), "alarm": bool(idx[b] >= 0),
                             "alarm_time": float(t[idx[b]]) if idx[b] >= 0 else np.nan,
                             "detection_delay": float(delay[b]) if kind == "attacked" else np.nan,
                             "alarm_before_onset": bool(pre[b]) if kind == "attacked" else bool(
                                 idx[b] >= 0 and t[idx[b]] < onset - 1e-9),
                             "emptied_time": float(t_empty[b]) if kind == "attacked" else np.nan})
        roc.extend({"detector": label, "threshold": float(a), "pfa": float(b), "pd": float(c)}
                   for a, b, c in zip(hh, pfa, pd_, strict=True))
        summary.append({**head, "status": "ok", "error": "", "statistic": ev.statistic,
                        "threshold": h, "target_far": target,
                        "far": float(np.mean(fa_idx >= 0)),
                        "far_calibration": float(np.mean(monitored_max(t, stat_cal, ev.commissioning[1]) > h)),
                        "missed_rate": float(np.mean(att_idx < 0)),
                        "delay_mean": float(np.nanmean(delay)) if np.isfinite(delay).any() else np.nan,
                        "delay_median": float(np.nanmedian(delay)) if np.isfinite(delay).any() else np.nan,
                        "delay_max": float(np.nanmax(delay)) if np.isfinite(delay).any() else np.nan,
                        "emptied_time_median": float(np.nanmedian(t_empty)) if np.isfinite(t_empty).any()
                        else np.nan,
                        "auc": auc(pfa, pd_), "auc_early": auc_early, "early_window": early - onset,
                        "n_calibration": traces["calibration"].n_runs,
                        "n_runs": traces["normal"].n_runs, **info})
        for kind in ("normal", "attacked"):
            examples[f"{label}/{kind}"] = res[kind][0]
    return DetectorStudyResult(spec=spec, runs=pd.DataFrame(runs), summary=pd.DataFrame(summary),
                               roc=pd.DataFrame(roc), examples=examples)


def run_detector_study(spec: dict) -> DetectorStudyResult:
    """Simulate once, then score every detector of the spec on the same traces."""
    return score_detectors(spec, simulate_detector_traces(spec))


def _write_csv(table, path):
    tmp = path.with_name(path.name + ".tmp")
    table.to_csv(tmp, index=False)
    tmp.replace(path)


def write_detector_study(result: DetectorStudyResult, out):
    """Write ``summary.csv``, ``runs.csv``, ``roc.csv``, ``spec.json`` and ``residuals_example.npz``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    _write_csv(result.summary, out / "summary.csv")
    _write_csv(result.runs, out / "runs.csv")
    _write_csv(result.roc, out / "roc.csv")
    (out / "spec.json").write_text(json.dumps(result.spec, indent=2, sort_keys=True))
    np.savez_compressed(out / "residuals_example.npz", **{k.replace("/", "__"): v for k, v in result.examples.items()})
    return out
