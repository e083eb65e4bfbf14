"""Storage of a study folder: manifest, task results, case tables, atomic writes, resume.

Output folder::

    manifest.json     spec hash, versions, git revision, cases and their seeds; ``checksums``: sha256, size
                      and rows of the top-level tables and the sha256 of every case record
    spec.json         the spec as given
    tasks/<case>/     one ``.npz`` per finished task of an unfinished case (what a resumed study
                      skips); removed when the case's tables are written
    cases/<case>/     the case's tables, written when its last task finishes, and ``done``: the record of the
                      sha256 of every file the case wrote (tables, spec, traces), checked by every reader
    results.csv       row = case x detector x run kind x run (swept fields as columns)
    summary.csv       row = case x detector: threshold, false alarms, misses, delay, AUC, their 95 % intervals
    scenario.csv      row = case x run kind x run: the paper's indices (with mitigation)
    traces/<case>/    run 0 of every run kind (``Trace`` npz), for figures

Every table file is written atomically (a temporary file, then a rename); a task file carries the sha256 of
its content.  A damaged file is computed again by ``rzda run`` (:mod:`rzda_compare.study.integrity`).
Nothing in the folder is read with pickle: task results are numpy arrays
(``allow_pickle=False``) and JSON, so a folder someone hands you cannot run
code when it is resumed or reported.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import shutil
import sys
import time
from functools import lru_cache
from pathlib import Path

import numpy as np
import pandas as pd

from ..spec import spec_hash
from .cases import Case
from .integrity import case_record, remove_temporaries

__all__ = ["RESULTS_FORMAT", "StudyError", "StudyInterrupted", "check_out", "code_version", "prepare_out",
           "task_path", "write_task", "read_task", "drop_tasks", "write_case"]


class StudyError(ValueError):
    """A study that cannot start (e.g. an output folder holding another spec's results)."""


class StudyInterrupted(KeyboardInterrupt):
    """Ctrl-C during a study: what is saved and how to resume (``str(err)`` is one line)."""

    def __init__(self, out, cases_done, n_cases, tasks_saved):
        self.out, self.cases_done, self.n_cases, self.tasks_saved = out, cases_done, n_cases, tasks_saved
        super().__init__(f"interrupted; {cases_done} of {n_cases} case(s) finished and {tasks_saved} task(s) of "
                         f"unfinished cases are saved in {out}")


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


def _git_revision(here=None):
    """The source revision: git's, when the package runs from a checkout; else the one its build recorded
    (``rzda_compare/_revision.txt``, written by ``setup.py`` when installed with ``pip install .`` or from a
    wheel); ``None`` when neither is known."""
    import subprocess

    here = Path(__file__).resolve().parent.parent if here is None else Path(here)
    if (here.parent / ".git").exists():
        try:
            rev = subprocess.run(["git", "-C", str(here), "rev-parse", "HEAD"], capture_output=True, text=True,
                                 timeout=5)
            if rev.returncode == 0:
                dirty = subprocess.run(["git", "-C", str(here), "status", "--porcelain"], capture_output=True,
                                       text=True, timeout=5).stdout.strip()
                return rev.stdout.strip() + ("+dirty" if dirty else "")
        except (OSError, subprocess.SubprocessError):
            pass
    recorded = here / "_revision.txt"
    return recorded.read_text().strip() or None if recorded.exists() else None


_ROOT = Path(__file__).resolve().parent.parent


@lru_cache(maxsize=1)
def _package_version():
    import hashlib
    from importlib.metadata import PackageNotFoundError, version

    h = hashlib.sha256()
    for f in sorted(_ROOT.rglob("*.py")):
        h.update(f.relative_to(_ROOT).as_posix().encode())
        h.update(f.read_bytes())
    try:
        v = version("rzda-compare")
    except PackageNotFoundError:
        v = None
    return v, h.hexdigest()[:16]


def _component_sources(cases):
    """``{module: hash}`` of the source files of the components a study names from outside the package."""
    import hashlib

    from ..registry import resolve

    out = {}
    for c in cases or ():
        s = c.spec
        named = [("plant", s.plant.kind), ("controller", s.controller.kind),
                 ("attack", s.attack.kind)]
        named += [("detector", s.detector.kind)] if s.detector is not None else []
        named += [("detector", d.kind) for d in s.detectors]
        named += [("mitigator", m.kind) for m in s.mitigators]
        named += [("disturbance", d.kind) for d in s.disturbances]
        named += [("component", c.kind) for c in s.components] + [("metric", m.kind) for m in s.metrics]
        for group, kind in named:
            mod = sys.modules.get(resolve(group, kind).__module__)
            f = getattr(mod, "__file__", None)
            if not f or mod.__name__ in out or Path(f).resolve().is_relative_to(_ROOT):
                continue
            out[mod.__name__] = hashlib.sha256(Path(f).read_bytes()).hexdigest()[:16]
    return dict(sorted(out.items()))


#: The version of a study folder's layout and columns, in its manifest (``results_format``): 2 adds the loop's
#: components (``[[components]]``; traces with ``u_m`` where the readback is not exact) and the study's metrics
#: (``metric_<label>`` columns); a folder without it is of format 1.
RESULTS_FORMAT = 2


def code_version(cases=None):
    """``{"version", "source", "components"}``: the package version, a hash of its Python source files,
    and hashes of the source files of components the study takes from elsewhere (your ``module:Class``,
    another package's plugin).

    A resumed study refuses a folder written by other code (its finished
    tasks would be mixed with results of this code).
    """
    v, src = _package_version()
    return {"version": v, "source": src, "components": _component_sources(cases)}


def check_out(out: Path):
    """Refuse an ``--out`` that is empty or a file (before anything is written)."""
    if not str(out) or str(out) == ".":
        raise StudyError(f"--out {str(out)!r}: give a folder name for the study (not the current folder)")
    if out.exists() and not out.is_dir():
        raise StudyError(f"--out {out}: is a file, not a folder; choose a folder")


def _hidden(p: Path):
    return p.name.startswith(".")


def prepare_out(out: Path, raw: dict, cases: list[Case], *, force=False):
    """Create or check the output folder; refuse one that holds another spec's results or other code's.

    ``force`` resumes a folder written by another code version, with a warning.
    """
    h = spec_hash(raw)
    manifest = out / "manifest.json"
    code = code_version(cases)
    if manifest.exists():
        try:
            old = json.loads(manifest.read_text())
            if not isinstance(old, dict):
                raise ValueError("not a JSON object")
        except (OSError, ValueError) as exc:
            raise StudyError(f"{manifest}: cannot be read ({exc}); remove the folder or choose another") from None
        if old.get("spec_hash") != h:
            raise StudyError(f"--out {out}: holds the results of another spec ({old.get('spec_name')!r}, hash "
                             f"{str(old.get('spec_hash'))[:12]}); choose another folder or remove it")
        was = old.get("code") or {}
        if was != code:
            changed = sorted(m for m in set(code["components"]) | set(was.get("components") or {})
                             if code["components"].get(m) != (was.get("components") or {}).get(m))
            if was and was.get("source") == code["source"] and changed:
                msg = (f"--out {out}: module(s) {', '.join(changed)} changed since this folder was written, so its "
                       "finished tasks could differ from what the code computes now")
            else:
                what = (f"rzda-compare {was.get('version')} (source {was.get('source')})" if was
                        else "a version of rzda-compare that recorded no code version")
                msg = (f"--out {out}: was written by {what}; this is rzda-compare {code['version']} (source "
                       f"{code['source']}), so its finished tasks could differ from what this code computes")
            if not force:
                raise StudyError(msg + "; run into a new folder, or pass --force to resume anyway")
            print(f"rzda: warning: {msg}; resuming anyway (--force)", file=sys.stderr)
        return old
    if out.exists() and any(not _hidden(p) for p in out.iterdir()):
        raise StudyError(f"--out {out}: is not empty and holds no study manifest; choose another folder")
    out.mkdir(parents=True, exist_ok=True)
    remove_temporaries(out)  # what an interrupted write of an earlier run left (the lock is ours: no run writes now)
    info = {"results_format": RESULTS_FORMAT, "spec_name": raw.get("name"), "spec_hash": h, "code": code,
            "spec_folder": cases[0].folder if cases else None,  # where a report looks for the spec's modules
            "versions": _versions(),
            "git_revision": _git_revision(), "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "cases": [{"case": c.index, "case_id": c.case_id, "params": dict(c.params),
                       "seed": int(c.spec.sim.seed), "evaluation_runs": [0, c.n_eval_max],
                       "calibration_runs": [c.n_eval_max, c.n_eval_max + c.n_calibration],
                       **({"stages": c.stages()} if c.sequential else {})} for c in cases]}
    _atomic_bytes(manifest, json.dumps(info, indent=2, default=str).encode())
    _atomic_bytes(out / "spec.json", json.dumps(raw, indent=2, sort_keys=True, default=str).encode())
    return info


def task_path(out, task):
    return out / "tasks" / task.case.case_id / f"{task.part}-{task.block:04d}.npz"


def drop_tasks(out, case):
    """Remove a case's task files (once its tables are written they are not read again)."""
    folder = out / "tasks" / case.case_id
    if folder.exists():
        shutil.rmtree(folder, ignore_errors=True)
    try:
        (out / "tasks").rmdir()
    except OSError:
        pass


def write_case(out, case, tables, traces):
    """A finished case: its tables, its traces, the validated spec it ran (``spec.json``), then ``done``, the record
    of their checksums (:func:`~rzda_compare.study.integrity.case_record`)."""
    folder = out / "cases" / case.case_id
    folder.mkdir(parents=True, exist_ok=True)
    # the default loop and scores (no [[components]], no [[metrics]]) are written as before the sections existed
    dump = case.spec.model_dump(exclude={k for k in ("components", "metrics") if not getattr(case.spec, k)} |
                                ({"sequential"} if not case.sequential else set()))
    _atomic_bytes(folder / "spec.json", json.dumps(dump, indent=2, sort_keys=True, default=str).encode())
    written = [folder / "spec.json"]
    for name, table in tables.items():
        _atomic_csv(table, folder / f"{name}.csv")
        written.append(folder / f"{name}.csv")
    if traces:
        tdir = out / "traces" / case.case_id
        tdir.mkdir(parents=True, exist_ok=True)
        for kind, tr in traces.items():
            tmp = tdir / f".{kind}.tmp.npz"
            tr.save(tmp)
            tmp.replace(tdir / f"{kind}.npz")
            written.append(tdir / f"{kind}.npz")
    # last: the record of what the case wrote, which every reader checks the files against
    _atomic_bytes(folder / "done", case_record(out, written, {name: len(t) for name, t in tables.items()}))


def _encode(obj, arrays):
    """JSON-able structure with every array (and trace) moved into ``arrays``."""
    from ..engine import Trace

    if isinstance(obj, dict):
        if not all(isinstance(k, str) for k in obj):
            raise TypeError(f"task result keys must be strings (got {sorted(map(repr, obj))})")
        return {k: _encode(v, arrays) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_encode(v, arrays) for v in obj]
    if isinstance(obj, Trace):
        buf = io.BytesIO()
        obj.save(buf, compress=False)  # a task file lives until its case is written
        key = f"a{len(arrays)}"
        arrays[key] = np.frombuffer(buf.getvalue(), dtype=np.uint8)
        return {"__trace__": key}
    if isinstance(obj, np.ndarray):
        if obj.dtype == object:
            raise TypeError("task results cannot hold object arrays")
        key = f"a{len(arrays)}"
        arrays[key] = obj
        return {"__array__": key}
    if isinstance(obj, np.generic):
        return obj.item()
    if obj is None or isinstance(obj, (bool, int, float, str)):
        return obj
    raise TypeError(f"task results cannot hold {type(obj).__name__}")


def _decode(node, arrays):
    from ..engine import Trace

    if isinstance(node, dict):
        if set(node) == {"__array__"}:
            return arrays[node["__array__"]]
        if set(node) == {"__trace__"}:
            return Trace.load(io.BytesIO(arrays[node["__trace__"]].tobytes()))
        return {k: _decode(v, arrays) for k, v in node.items()}
    if isinstance(node, list):
        return [_decode(v, arrays) for v in node]
    return node


def write_task(out, task, result):
    """Store a finished task's result (what a resumed study reads instead of computing it).

    Arrays go into an ``.npz`` file, the rest into a JSON string inside it:
    no pickle, so reading a task file never runs code.
    """
    p = task_path(out, task)
    p.parent.mkdir(parents=True, exist_ok=True)
    arrays = {}
    meta = json.dumps(_encode(result, arrays))
    buf = io.BytesIO()
    np.savez(buf, __meta__=np.array(meta), __sha256__=np.array(_task_digest(meta, arrays)), **arrays)
    _atomic_bytes(p, buf.getvalue())


def _task_digest(meta, arrays):
    """sha256 of a task file's content: its JSON and every array's name, type, shape and bytes, in name order."""
    h = hashlib.sha256(meta.encode())
    for k in sorted(arrays):
        a = np.ascontiguousarray(arrays[k])
        h.update(f"{k}:{a.dtype.str}:{a.shape}".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def read_task(out, task):
    """A stored task result, or ``None`` when the task has not finished.

    A damaged file (cut short, not written by :func:`write_task`) is removed
    with a warning and its task is computed again.
    """
    p = task_path(out, task)
    if not p.exists():
        return None
    try:
        with np.load(p, allow_pickle=False) as d:
            arrays = {k: d[k] for k in d.files}
        meta = str(arrays.pop("__meta__"))
        digest = str(arrays.pop("__sha256__")) if "__sha256__" in arrays else None
        if digest is not None and digest != _task_digest(meta, arrays):
            raise ValueError("its checksum does not match its content (damaged or edited)")
        result = _decode(json.loads(meta), arrays)
        if not isinstance(result, dict) or result.get("key") != task.key:
            raise ValueError("not the result of this task")
    except Exception as exc:  # noqa: BLE001 - any damage means: compute it again
        print(f"rzda: warning: {p}: cannot be read ({type(exc).__name__}: {exc}); computing this task again",
              file=sys.stderr)
        p.unlink(missing_ok=True)
        return None
    return result


def __getattr__(name):
    """The run lock, which moved to :mod:`rzda_compare.study.lock`, for one release with a DeprecationWarning."""
    if name == "FolderLock":
        import importlib
        import warnings

        lock = importlib.import_module("rzda_compare.study.lock")  # lock imports this module: no cycle at import
        warnings.warn("rzda_compare.study.store.FolderLock moved to rzda_compare.study.lock.FolderLock; this name "
                      "goes in the next release", DeprecationWarning, stacklevel=2)
        return lock.FolderLock
    raise AttributeError(f"module 'rzda_compare.study.store' has no attribute {name!r}")

