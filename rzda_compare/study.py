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
from .engine import MeasurementNoise, Trace, simulate
from .metrics import (
    AlarmRule,
    alarm_index,
    attack_success_rate,
    detection_time,
    emptied_time,
    false_alarm,
    max_tracking_error,
)
from .mitigation import NNRecovery
from .plants.four_tank import FourTank
from .references import reference_from_spec
from .registry import make_detector
from .spec import plant_params, reference_table

__all__ = ["ScenarioResult", "run_scenario", "write_scenario"]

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


def run_scenario(spec: dict, *, Ts=None, n_sub=None) -> ScenarioResult:
    """Simulate a validated scenario spec; returns the per-run table and the traces.

    ``Ts`` and ``n_sub`` override the spec (used by the convergence test).
    """
    sim = spec["sim"]
    Ts = float(sim["Ts"] if Ts is None else Ts)
    n_sub = int(sim["n_sub"] if n_sub is None else n_sub)
    plant = FourTank(plant_params(spec, "true"))
    nominal = FourTank(plant_params(spec, "nominal"))
    ctrl = paper_pi(nominal)
    ref = reference_from_spec(reference_table(spec))
    a = spec["attack"]
    attack = RobustZDA(onset=a["onset"], end=a["end"], delta0=a["delta0"], x_star=a["x_star"], model=nominal)
    rule = AlarmRule(window=tuple(spec["alarm"]["window"]), n_sigma=float(spec["alarm"]["n_sigma"]),
                     floor=float(spec["alarm"]["floor"]))
    m = spec["mitigation"]
    common = dict(horizon=float(sim["horizon"]), Ts=Ts, n_sub=n_sub, noise=_noise(spec), seed=int(sim["seed"]),
                  n_runs=int(sim["n_runs"]), detector_model=nominal)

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
    tmp = out / "results.csv.tmp"
    result.table.to_csv(tmp, index=False)
    tmp.replace(out / "results.csv")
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
