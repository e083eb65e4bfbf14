"""Studies: spec -> cases -> tasks -> tables, resumable, on any back end.

A study spec (TOML) may sweep fields (see ``studies/README.md``).  It is
expanded into frozen :class:`Case` objects, one per point of the sweep.
Each case's runs are cut into :class:`Task` blocks of at most
``sim.block_runs`` runs; a task simulates its runs once, batched, and
reduces every detector's residuals to per-run numbers.  Because every run is
judged on its own commissioning window, the blocks are independent and the
same spec and seeds give the same tables on one core, on joblib workers or
on a Dask cluster.

Output folder::

    manifest.json     spec hash, versions, git revision, cases and their seeds
    spec.json         the spec as given
    tasks/<case>/     one pickle per finished task (what a resumed study skips)
    cases/<case>/     the case's tables, written when its last task finishes
    results.csv       row = case x detector x run kind x run (swept fields as columns)
    summary.csv       row = case x detector: threshold, false alarms, misses, delay, AUC
    scenario.csv      row = case x run kind x run: the paper's indices (with mitigation)
    traces/<case>/    run 0 of every run kind (``Trace`` npz), for figures

Every table file is written atomically (a temporary file, then a rename).
"""

from __future__ import annotations

import hashlib
import json
import os
import pickle
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from .attacks import DisclosureZDA, RobustZDA
from .detector import DetectorSetup
from .engine import MeasurementNoise, Trace, simulate
from .four_tank import FourTank, paper_pi
from .metrics import (
    AlarmRule,
    Evaluation,
    alarm_index,
    attack_success_rate,
    auc,
    calibrate_threshold,
    detection_time,
    false_alarm,
    max_tracking_error,
    reduce_statistic,
    roc_from_maxima,
)
from .mitigation import AdaptiveCompensator, NNRecovery
from .references import reference_from_spec
from .registry import make_detector
from .spec import SpecError, load_study, plant_params, reference_table, spec_hash

__all__ = ["Case", "Task", "StudyError", "expand_cases", "plan_tasks", "run_task", "finalize_case", "run_study",
           "ScenarioResult", "run_scenario", "score_scenario", "summarize", "load_traces", "summarize_detection",
           "PAPER_CLAIMS"]

#: The paper's claimed indices (Section V), shown beside the measured ones.
PAPER_CLAIMS = {
    "paper_a": {"detection_time": 0.0, "gamma": 0.0},
    "paper_b": {"detection_time": 0.0, "gamma": 0.0041},
    "paper_c": {"detection_time": 0.0, "gamma": 0.0019},
    # Scenario D: 0 for the paper's recovery, "almost 100 %" for its comparison method
    "paper_d": {"detection_time": 0.0, "gamma": 0.0, "gamma_comparison": 1.0},
}


#: Band [cm] around the reference within which a run counts as recovered after the attack.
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


class StudyError(ValueError):
    """A study that cannot start (e.g. an output folder holding another spec's results)."""


# --- the closed loop of a spec ------------------------------------------------------------------------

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
                  detector_model=nominal)
    return _Loop(plant=FourTank(plant_params(spec, "true")), nominal=nominal, controller=paper_pi(nominal),
                 reference=reference_from_spec(reference_table(spec)),
                 attack=_attack(a, nominal), common=common)


def _events(tr):
    """The plant's failure event per run (four-tank: an upper tank runs dry) as ``(time, which)``."""
    nan = np.full(tr.n_runs, np.nan)
    return tr.events.get("emptied_time", nan), tr.events.get("emptied_tank", np.zeros(tr.n_runs, int))


def _attack(a, nominal):
    kw = dict(onset=a["onset"], end=a["end"], delta0=a["delta0"], x_star=a["x_star"])
    if a["kind"] == "disclosure_zda":
        return DisclosureZDA(tau=float(a["tau"]), drive=a["drive"], **kw)
    return RobustZDA(**kw)


def _mitigator(m, variant):
    """The mitigator of a ``mitigation.variants`` entry."""
    if variant == "adaptive":
        return AdaptiveCompensator(gamma=float(m["gamma"]), tau_m=float(m["tau_m"]), sigma=float(m["sigma"]))
    return NNRecovery(lam=float(m["lam"]), variant=variant, norm=m["norm"], h_min=float(m["h_min"]),
                      x_star_window=float(m["x_star_window"]), switch=m["switch"])


def _alarm_rule(spec):
    a = spec["alarm"]
    return AlarmRule(window=tuple(a["window"]), n_sigma=float(a["n_sigma"]), floor=float(a["floor"]))


# --- paper scenarios: attack-free, attacked, attacked with recovery --------------------------------------

@dataclass
class ScenarioResult:
    spec: dict
    table: pd.DataFrame
    traces: dict  # kind -> Trace


def _scenario_traces(spec, lp, run_ids):
    rule = _alarm_rule(spec)
    m = spec["mitigation"]
    args = (lp.plant, lp.controller, lp.reference)

    def det():
        return make_detector(spec["detector"]["name"], **spec["detector"]["params"])

    kw = dict(lp.common, run_ids=run_ids)
    traces = {"normal": simulate(*args, detector=det(), **kw),
              "attacked": simulate(*args, attack=lp.attack, detector=det(), **kw)}
    for variant in m["variants"]:
        mit = _mitigator(m, variant)
        traces[f"recovery_{variant}"] = simulate(*args, attack=lp.attack, detector=det(), alarm=rule,
                                                 mitigator=mit, **kw)
    return traces


def run_scenario(spec: dict, *, Ts=None, n_sub=None, run_ids=None) -> ScenarioResult:
    """Simulate a validated (unswept) spec's scenario: attack-free, attacked, attacked with each recovery.

    All run kinds share their noise streams (common random numbers).
    ``Ts`` and ``n_sub`` override the spec (used by the convergence test);
    ``run_ids`` default to ``range(sim.n_runs)``.
    """
    lp = _loop(spec, Ts, n_sub)
    run_ids = np.arange(int(spec["sim"]["n_runs"])) if run_ids is None else np.asarray(run_ids)
    traces = _scenario_traces(spec, lp, run_ids)
    return ScenarioResult(spec=spec, table=score_scenario(spec, traces, _alarm_rule(spec)), traces=traces)


def score_scenario(spec, traces, rule):
    """Tidy table: one row per run kind and run, with every index."""
    onset, end = spec["attack"]["onset"], spec["attack"]["end"]
    normal, attacked = traces["normal"], traces["attacked"]
    t = normal.t
    rows = []
    fa_normal = false_alarm(t, alarm_index(t, normal.residual, rule), np.inf)
    win = (t >= rule.window[0]) & (t < rule.window[1])
    for kind, tr in traces.items():
        idx = alarm_index(t, tr.residual, rule)
        det = detection_time(t, idx, onset)
        fa = false_alarm(t, idx, onset)
        t_empty, tank = _events(tr)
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
                "recovery_time": recovery_time(t, tr.x[b], tr.r, end, RECOVERY_BAND),
                "emptied_time": t_empty[b], "emptied_tank": int(tank[b]),
                "residual_bias1": float(np.nanmean(normal.residual[b, win, 0])),
                "residual_bias2": float(np.nanmean(normal.residual[b, win, 1])),
                "peak_u_p": float(np.max(tr.u_p[b])),
            })
    return pd.DataFrame(rows)


def summarize(table: pd.DataFrame) -> pd.DataFrame:
    """Mean over runs of the headline scenario indices, one row per run kind."""
    cols = ["detection_time", "gamma", "gamma_attack_window", "max_track_err_attack", "emptied_time"]
    g = table.groupby("kind", sort=False)[cols].mean()
    g["false_alarms"] = table.groupby("kind", sort=False)["false_alarm"].sum()
    g["runs"] = table.groupby("kind", sort=False).size()
    return g


def load_traces(folder):
    """``kind -> Trace`` from the ``traces_<kind>.npz`` or ``<kind>.npz`` files of a folder."""
    folder = Path(folder)
    out = {}
    for p in sorted(folder.glob("*.npz")):
        out[p.stem.removeprefix("traces_")] = Trace.load(p)
    return out


# --- cases and tasks ------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Case:
    """One point of a study's sweep: a validated spec without sweeps.

    ``params`` holds ``(field path, value label)`` pairs of the swept fields;
    ``case_id`` is a short hash of the case's spec.
    """

    index: int
    case_id: str
    params: tuple
    spec: dict = field(compare=False, hash=False)

    @property
    def n_eval(self):
        return int(self.spec["sim"]["n_runs"])

    @property
    def n_calibration(self):
        return int(self.spec["calibration"]["n_runs"]) if self.spec["detectors"] else 0


@dataclass(frozen=True)
class Task:
    """A block of one case's runs: ``part`` is ``"calibration"`` or ``"evaluation"``."""

    case: Case
    part: str
    block: int
    run_ids: tuple

    @property
    def key(self):
        return f"{self.case.case_id}/{self.part}-{self.block:04d}"


def _check_detectors(spec):
    """Every detector of a case can be built: errors name the spec field."""
    entries = [("detector", spec["detector"])] + [(f"detectors[{i}]", d) for i, d in enumerate(spec["detectors"])]
    for path, d in entries:
        try:
            make_detector(d["name"], **d["params"])
        except (ValueError, TypeError) as exc:
            msg = str(exc)
            for fld in ("name", "params"):
                if msg.startswith(f"detector.{fld}: "):
                    raise SpecError(f"{path}.{fld}", msg.removeprefix(f"detector.{fld}: ")) from None
            raise SpecError(path, msg) from None


def expand_cases(data_or_path) -> tuple[dict, list[Case]]:
    """``(raw spec, cases)``: every case validated (detectors included) before anything runs."""
    raw, cases = load_study(data_or_path)
    out = []
    for c in cases:
        _check_detectors(c["spec"])
        cid = hashlib.sha256(json.dumps(c["spec"], sort_keys=True, default=str).encode()).hexdigest()[:12]
        out.append(Case(index=c["index"], case_id=f"{c['index']:04d}-{cid}", params=tuple(c["params"].items()),
                        spec=c["spec"]))
    return raw, out


def plan_tasks(cases) -> list[Task]:
    """Cut every case into blocks of at most ``sim.block_runs`` runs.

    Evaluation runs have ids ``0 .. n_runs-1`` (each simulated attack-free
    and attacked with the same noise); calibration runs come after them.
    """
    tasks = []
    for c in cases:
        size = int(c.spec["sim"]["block_runs"])
        parts = [("evaluation", 0, c.n_eval)]
        if c.n_calibration:
            parts.append(("calibration", c.n_eval, c.n_eval + c.n_calibration))
        for part, lo, hi in parts:
            for j, start in enumerate(range(lo, hi, size)):
                tasks.append(Task(case=c, part=part, block=j, run_ids=tuple(range(start, min(start + size, hi)))))
    return tasks


def _evaluation(spec):
    e = spec["evaluation"]
    return Evaluation(statistic=e["statistic"], window=float(e["window"]), drift=float(e["drift"]),
                      commissioning=tuple(e["commissioning"]))


def _setup(spec, lp):
    design = spec["design"]["point"] or [float(v) for v in lp.reference(np.array([0.0]))[0]]
    return DetectorSetup(model=lp.nominal, controller=lp.controller, x_design=tuple(design), Ts=lp.common["Ts"],
                         n_sub=lp.common["n_sub"], reference=lp.reference)


def _reduce_detectors(spec, lp, traces):
    """Per detector and trace kind: the per-run reductions of its statistic (or the detector's error)."""
    ev = _evaluation(spec)
    onset, end = float(spec["attack"]["onset"]), float(spec["attack"]["end"])
    early = min(onset + float(spec["evaluation"]["early"]), end)
    setup = _setup(spec, lp)
    seed = int(spec["sim"]["seed"])
    out = {}
    for entry in spec["detectors"]:
        label = entry["label"]
        try:
            det = make_detector(entry["name"], **entry["params"])
            red = {"oracle": bool(det.oracle)}
            for kind, tr in traces.items():
                det.reset(setup.replace(n_runs=tr.n_runs), seed=seed)
                r = det.run(tr.u_p, tr.y)
                stat = ev.statistic_of(tr.t, ev.standardize(tr.t, r))
                red[kind] = reduce_statistic(tr.t, stat, ev.commissioning[1], onset, end, early)
            red["describe"] = det.describe()
            out[label] = red
        except Exception as exc:  # a failing detector is a row, not a crash
            out[label] = {"error": f"{type(exc).__name__}: {exc}"}
    return out


def run_task(task: Task) -> dict:
    """Simulate one block and reduce it; never raises (a failure is returned with its message).

    Returns ``{"key", "status", "error", "detectors", "scenario", "traces", "t_window", "emptied", "run_ids"}``.
    """
    spec = task.case.spec
    out = {"key": task.key, "status": "ok", "error": "", "run_ids": list(task.run_ids)}
    try:
        lp = _loop(spec)
        run_ids = np.asarray(task.run_ids)
        args = (lp.plant, lp.controller, lp.reference)
        if task.part == "calibration":
            traces = {"calibration": simulate(*args, run_ids=run_ids, **lp.common)}
        elif spec["mitigation"]["variants"]:
            traces = _scenario_traces(spec, lp, run_ids)
            out["scenario"] = score_scenario(spec, traces, _alarm_rule(spec)).to_dict("records")
        else:
            traces = {"normal": simulate(*args, run_ids=run_ids, **lp.common),
                      "attacked": simulate(*args, attack=lp.attack, run_ids=run_ids, **lp.common)}
        passive = {k: v for k, v in traces.items() if k in ("calibration", "normal", "attacked")}
        out["detectors"] = _reduce_detectors(spec, lp, passive)
        if task.part == "evaluation":
            t = traces["normal"].t
            onset, end = float(spec["attack"]["onset"]), float(spec["attack"]["end"])
            out["t_window"] = t[(t >= onset - 1e-9) & (t < end - 1e-9)]
            out["emptied"] = _events(traces["attacked"])[0]
            if task.block == 0 and spec["sim"]["save_traces"]:
                out["traces"] = {k: tr.run(0) for k, tr in traces.items()}
    except Exception as exc:  # a failed block fails its case, with the message
        out.update(status="failed", error=f"{type(exc).__name__}: {exc}")
    return out


# --- from task results to tables -----------------------------------------------------------------------

def _case_columns(case):
    cols = {"case": case.index, "case_id": case.case_id}
    cols.update({k: v for k, v in case.params})
    return cols


def finalize_case(case: Case, results: list[dict]) -> dict:
    """The case's tables from its task results: ``{"results", "summary", "scenario"}`` DataFrames.

    Thresholds are calibrated here, on the calibration runs of all blocks.
    A failed task gives the case rows with ``status="failed"``.
    """
    spec = case.spec
    head = _case_columns(case)
    failed = [r for r in results if r["status"] != "ok"]
    labels = [d["label"] for d in spec["detectors"]]
    entries = {d["label"]: d for d in spec["detectors"]}
    if failed:
        msg = failed[0]["error"]
        rows = [{**head, "detector": lab, "status": "failed", "error": msg} for lab in labels] or [
            {**head, "detector": "", "status": "failed", "error": msg}]
        return {"results": pd.DataFrame(rows), "summary": pd.DataFrame(rows),
                "scenario": pd.DataFrame([{**head, "status": "failed", "error": msg}])}
    ev_res = sorted((r for r in results if r["key"].split("/")[1].startswith("evaluation")), key=lambda r: r["key"])
    cal_res = sorted((r for r in results if r["key"].split("/")[1].startswith("calibration")), key=lambda r: r["key"])
    scenario = pd.DataFrame([{**head, "status": "ok", "error": "", **row} for r in ev_res
                             for row in r.get("scenario", [])])
    target = float(spec["calibration"]["target_far"])
    onset = float(spec["attack"]["onset"])
    rows, summary = [], []
    for lab in labels:
        entry = entries[lab]
        base = {**head, "detector": lab, "registry_name": entry["name"],
                "params": json.dumps(entry["params"], sort_keys=True)}
        errs = [r["detectors"][lab]["error"] for r in ev_res + cal_res if "error" in r["detectors"][lab]]
        if errs:
            rows.append({**base, "status": "failed", "error": errs[0]})
            summary.append({**base, "status": "failed", "error": errs[0]})
            continue
        oracle = ev_res[0]["detectors"][lab]["oracle"]
        base["information"] = "u_p, y, r (oracle)" if oracle else "u_p, y"

        def cat(res, kind, name, lab=lab):
            return np.concatenate([r["detectors"][lab][kind][name] for r in res])

        cal_max = cat(cal_res, "calibration", "max_monitored")
        h = max(calibrate_threshold(cal_max, target), Evaluation.threshold_floor)
        t_w = ev_res[0]["t_window"]
        run_ids = np.concatenate([r["run_ids"] for r in ev_res])
        emptied = np.concatenate([r["emptied"] for r in ev_res])
        stat_w = np.concatenate([r["detectors"][lab]["attacked"]["stat_window"] for r in ev_res])
        exceed = stat_w > h
        first = np.where(exceed.any(axis=1), np.argmax(exceed, axis=1), -1)
        pre = cat(ev_res, "attacked", "max_pre") > h
        delay = np.where((first >= 0) & ~pre, t_w[np.clip(first, 0, None)] - onset, np.nan)
        cal_ids = np.concatenate([r["run_ids"] for r in cal_res])
        for i, rid in enumerate(cal_ids):
            rows.append({**base, "status": "ok", "error": "", "kind": "calibration", "run": int(rid),
                         "max_monitored": cal_max[i], "threshold": h, "alarm": bool(cal_max[i] > h)})
        for kind in ("normal", "attacked"):
            mm, mw, me, mp = (cat(ev_res, kind, n) for n in ("max_monitored", "max_window", "max_early", "max_pre"))
            for i, rid in enumerate(run_ids):
                row = {**base, "status": "ok", "error": "", "kind": kind, "run": int(rid), "max_monitored": mm[i],
                       "max_pre": mp[i], "max_window": mw[i], "max_early": me[i], "threshold": h}
                if kind == "normal":
                    row["alarm"] = bool(mm[i] > h)
                else:
                    row.update(alarm=bool(first[i] >= 0), alarm_before_onset=bool(pre[i]),
                               detection_delay=float(delay[i]), emptied_time=float(emptied[i]))
                rows.append(row)
        describe = ev_res[0]["detectors"][lab]["describe"]
        summary.append({**base, "status": "ok", "error": "", **_detection_scores(
            h, target, cal_max, cat(ev_res, "normal", "max_monitored"), first, delay, emptied,
            (cat(ev_res, "normal", "max_window"), cat(ev_res, "attacked", "max_window")),
            (cat(ev_res, "normal", "max_early"), cat(ev_res, "attacked", "max_early"))), **describe})
    return {"results": pd.DataFrame(rows), "summary": pd.DataFrame(summary), "scenario": scenario}


def _detection_scores(h, target, cal_max, normal_max, first, delay, emptied, window, early):
    finite = np.isfinite(delay)
    return {"threshold": h, "target_far": target,
            "far": float(np.mean(normal_max > h)), "far_calibration": float(np.mean(cal_max > h)),
            "missed_rate": float(np.mean(first < 0)),
            "delay_mean": float(np.mean(delay[finite])) if finite.any() else np.nan,
            "delay_median": float(np.median(delay[finite])) if finite.any() else np.nan,
            "delay_max": float(np.max(delay[finite])) if finite.any() else np.nan,
            "emptied_time_median": float(np.nanmedian(emptied)) if np.isfinite(emptied).any() else np.nan,
            "auc": auc(*roc_from_maxima(*window)[1:]), "auc_early": auc(*roc_from_maxima(*early)[1:]),
            "n_calibration": int(cal_max.size), "n_runs": int(normal_max.size)}


def summarize_detection(results: pd.DataFrame, target_far: float) -> pd.DataFrame:
    """Recalibrate a stored ``results.csv`` at another false-alarm target, without simulating.

    Uses the per-run maxima only: threshold, false-alarm and detection rates
    (alarm anywhere in the attack window) and AUC per case and detector.
    """
    need = {"case", "detector", "kind", "max_monitored", "max_window"}
    missing = sorted(need - set(results.columns))
    if missing:
        raise ValueError(f"results table is missing column(s) {missing}")
    ok = results[results.get("status", "ok") == "ok"]
    rows = []
    for (case, det), g in ok.groupby(["case", "detector"], sort=True):
        cal = g[g.kind == "calibration"].max_monitored.to_numpy()
        nrm, att = g[g.kind == "normal"], g[g.kind == "attacked"]
        h = max(calibrate_threshold(cal, target_far), Evaluation.threshold_floor)
        rows.append({"case": case, "detector": det, "threshold": h, "target_far": target_far,
                     "far": float(np.mean(nrm.max_monitored.to_numpy() > h)),
                     "detected_rate": float(np.mean(att.max_window.to_numpy() > h)),
                     "auc": auc(*roc_from_maxima(nrm.max_window.to_numpy(), att.max_window.to_numpy())[1:])})
    return pd.DataFrame(rows)


# --- the runner -----------------------------------------------------------------------------------------

def _atomic_bytes(path: Path, data: bytes):
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_bytes(data)
    tmp.replace(path)


def _atomic_csv(table: pd.DataFrame, path: Path):
    _atomic_bytes(path, table.to_csv(index=False).encode())


def _versions():
    from importlib.metadata import PackageNotFoundError, version

    out = {"python": sys.version.split()[0]}
    for name in ("rzda-compare", "numpy", "scipy", "pandas", "control", "filterpy", "joblib", "dask"):
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = None
    return out


def _git_revision():
    import subprocess

    here = Path(__file__).resolve().parent.parent
    try:
        rev = subprocess.run(["git", "-C", str(here), "rev-parse", "HEAD"], capture_output=True, text=True,
                             timeout=5)
        if rev.returncode != 0:
            return None
        dirty = subprocess.run(["git", "-C", str(here), "status", "--porcelain"], capture_output=True, text=True,
                               timeout=5).stdout.strip()
        return rev.stdout.strip() + ("+dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return None


def _prepare_out(out: Path, raw: dict, cases: list[Case]):
    """Create or check the output folder; refuse one that holds another spec's results."""
    h = spec_hash(raw)
    manifest = out / "manifest.json"
    if manifest.exists():
        try:
            old = json.loads(manifest.read_text())
        except (OSError, ValueError) as exc:
            raise StudyError(f"--out {out}: manifest.json cannot be read ({exc}); remove the folder or choose "
                             "another") from None
        if old.get("spec_hash") != h:
            raise StudyError(f"--out {out}: holds the results of another spec ({old.get('spec_name')!r}, hash "
                             f"{str(old.get('spec_hash'))[:12]}); choose another folder or remove it")
        return old
    if out.exists() and any(out.iterdir()):
        raise StudyError(f"--out {out}: is not empty and holds no study manifest; choose another folder")
    out.mkdir(parents=True, exist_ok=True)
    info = {"spec_name": raw.get("name"), "spec_hash": h, "versions": _versions(), "git_revision": _git_revision(),
            "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "cases": [{"case": c.index, "case_id": c.case_id, "params": dict(c.params),
                       "seed": int(c.spec["sim"]["seed"]), "evaluation_runs": [0, c.n_eval],
                       "calibration_runs": [c.n_eval, c.n_eval + c.n_calibration]} for c in cases]}
    _atomic_bytes(manifest, json.dumps(info, indent=2, default=str).encode())
    _atomic_bytes(out / "spec.json", json.dumps(raw, indent=2, sort_keys=True, default=str).encode())
    return info


def _task_path(out, task):
    return out / "tasks" / task.case.case_id / f"{task.part}-{task.block:04d}.pkl"


def _write_case(out, case, tables, traces):
    folder = out / "cases" / case.case_id
    folder.mkdir(parents=True, exist_ok=True)
    for name, table in tables.items():
        _atomic_csv(table, folder / f"{name}.csv")
    if traces:
        tdir = out / "traces" / case.case_id
        tdir.mkdir(parents=True, exist_ok=True)
        for kind, tr in traces.items():
            tmp = tdir / f".{kind}.tmp.npz"
            tr.save(tmp)
            tmp.replace(tdir / f"{kind}.npz")
    _atomic_bytes(folder / "done", b"")


def _combine(out, cases):
    """Concatenate the finished cases' tables in case order into the top-level tables."""
    frames = {"results": [], "summary": [], "scenario": []}
    for c in cases:
        folder = out / "cases" / c.case_id
        if not (folder / "done").exists():
            continue
        for name in frames:
            p = folder / f"{name}.csv"
            if p.exists() and p.stat().st_size > 1:
                try:
                    frames[name].append(pd.read_csv(p))
                except pd.errors.EmptyDataError:
                    pass
    tables = {}
    for name, fs in frames.items():
        table = pd.concat(fs, ignore_index=True) if fs else pd.DataFrame()
        _atomic_csv(table, out / f"{name}.csv")
        tables[name] = table
    return tables


@dataclass
class StudyResult:
    """What :func:`run_study` produced: the three tables and the counts."""

    out: Path
    results: pd.DataFrame
    summary: pd.DataFrame
    scenario: pd.DataFrame
    n_cases: int
    n_failed: int
    n_computed: int
    wall_time: float

    @property
    def failed(self):
        return self.n_failed > 0


def run_study(spec, out, *, jobs=1, scheduler=None, dask_workers=None, progress="auto",
              retry_failed=False) -> StudyResult:
    """Run a study; resumable: finished tasks and cases in ``out`` are not computed again.

    Parameters
    ----------
    spec : path or dict
        The study spec (TOML path or raw dictionary).
    out : path
        Output folder (created; refused if it holds another spec's results).
    jobs : int
        Local worker processes (joblib) when > 1.
    scheduler : str, optional
        Address of a Dask scheduler (``tcp://host:8786``).
    dask_workers : int, optional
        Start a local Dask cluster with this many worker processes.
    progress : {"auto", "bar", "lines", "none"}
        Progress report on standard error.
    retry_failed : bool
        Compute cases that failed in an earlier run again.
    """
    from .backends import Progress, execute

    t0 = time.perf_counter()
    out = Path(out)
    raw, cases = expand_cases(spec)
    if not isinstance(jobs, int) or jobs < 1:
        raise StudyError(f"--jobs must be an integer >= 1 (got {jobs!r})")
    _prepare_out(out, raw, cases)
    tasks = plan_tasks(cases)
    by_case = {c.case_id: [t for t in tasks if t.case.case_id == c.case_id] for c in cases}
    done_cases = {c.case_id for c in cases if (out / "cases" / c.case_id / "done").exists()}
    if retry_failed:
        for c in cases:
            p = out / "cases" / c.case_id / "summary.csv"
            if c.case_id in done_cases and p.exists() and "failed" in p.read_text():
                done_cases.discard(c.case_id)
                (out / "cases" / c.case_id / "done").unlink()
                for t in by_case[c.case_id]:
                    _task_path(out, t).unlink(missing_ok=True)
    results = {}
    todo = []
    for t in tasks:
        if t.case.case_id in done_cases:
            continue
        p = _task_path(out, t)
        if p.exists():
            results[t.key] = pickle.loads(p.read_bytes())
        else:
            todo.append(t)
    bar = Progress(total=len(cases), done=len(done_cases), mode=progress, name=raw.get("name", ""))

    def finish_ready():
        for c in cases:
            if c.case_id in done_cases:
                continue
            keys = [t.key for t in by_case[c.case_id]]
            if all(k in results for k in keys):
                res = [results[k] for k in keys]
                tables = finalize_case(c, res)
                failed = any(r["status"] != "ok" for r in res) or (
                    not tables["summary"].empty and (tables["summary"]["status"] != "ok").any())
                traces = next((r.get("traces") for r in res if r.get("traces")), None)
                _write_case(out, c, tables, traces)
                done_cases.add(c.case_id)
                _combine(out, cases)
                bar.case_done(c, failed)

    finish_ready()  # cases whose tasks all finished before an interruption
    for res in execute(todo, jobs=jobs, scheduler=scheduler, dask_workers=dask_workers):
        task = next(t for t in todo if t.key == res["key"])
        p = _task_path(out, task)
        p.parent.mkdir(parents=True, exist_ok=True)
        _atomic_bytes(p, pickle.dumps(res))
        results[res["key"]] = res
        finish_ready()
    bar.close()
    tables = _combine(out, cases)
    n_failed = 0  # from the case files, so cases finished before a resume count too
    for c in cases:
        p = out / "cases" / c.case_id / "summary.csv"
        if p.exists() and p.stat().st_size > 1:
            try:
                n_failed += bool((pd.read_csv(p).get("status", pd.Series(["ok"])) != "ok").any())
            except pd.errors.EmptyDataError:
                pass
    return StudyResult(out=out, results=tables["results"], summary=tables["summary"], scenario=tables["scenario"],
                       n_cases=len(cases), n_failed=n_failed, n_computed=len(todo),
                       wall_time=time.perf_counter() - t0)
