"""Storage of a study folder: manifest, task results, case tables, atomic writes, resume.

Output folder::

    manifest.json     spec hash, versions, git revision, cases and their seeds
    spec.json         the spec as given
    tasks/<case>/     one file per finished task (what a resumed study skips)
    cases/<case>/     the case's tables, written when its last task finishes
    results.csv       row = case x detector x run kind x run (swept fields as columns)
    summary.csv       row = case x detector: threshold, false alarms, misses, delay, AUC
    scenario.csv      row = case x run kind x run: the paper's indices (with mitigation)
    traces/<case>/    run 0 of every run kind (``Trace`` npz), for figures

Every table file is written atomically (a temporary file, then a rename).
"""

from __future__ import annotations

import json
import os
import pickle
import sys
import time
from pathlib import Path

import pandas as pd

from ..spec import spec_hash
from .cases import Case

__all__ = ["StudyError", "prepare_out", "task_path", "write_task", "read_task", "write_case", "combine"]


class StudyError(ValueError):
    """A study that cannot start (e.g. an output folder holding another spec's results)."""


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


def prepare_out(out: Path, raw: dict, cases: list[Case]):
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


def task_path(out, task):
    return out / "tasks" / task.case.case_id / f"{task.part}-{task.block:04d}.pkl"


def write_case(out, case, tables, traces):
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


def combine(out, cases):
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


def write_task(out, task, result):
    """Store a finished task's result (what a resumed study reads instead of computing it)."""
    p = task_path(out, task)
    p.parent.mkdir(parents=True, exist_ok=True)
    _atomic_bytes(p, pickle.dumps(result))


def read_task(out, task):
    """A stored task result, or ``None`` when the task has not finished."""
    p = task_path(out, task)
    return pickle.loads(p.read_bytes()) if p.exists() else None
