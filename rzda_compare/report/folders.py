"""Reading a stored study folder for a report, every table and trace checked (``load_study_folder``)."""

from __future__ import annotations

import json
import zipfile
from collections.abc import Mapping
from pathlib import Path

import pandas as pd

from ..engine import Trace
from ..spec import Spec, SpecError, expand_spec, validate_spec
from ..study.integrity import verify_case, verify_recorded
from ..study.store import code_version


class ReportError(ValueError):
    """A folder that cannot be reported on; the message says what is missing."""


_TABLES = {
    "summary": {"case", "detector", "status"},
    "results": {"case", "detector", "kind", "status", "max_window", "max_early"},
    "scenario": {"case", "kind", "gamma", "gamma_attack_window", "detection_time"},
}


def _rerun(folder, command="run"):
    """How to rewrite a study folder's files: ``rzda run SPEC --out FOLDER`` again, with ``--force`` when the
    folder was written by another version of the code (the run refuses it otherwise)."""
    try:
        was = (json.loads((Path(folder) / "manifest.json").read_text()).get("code") or {}).get("source")
    except (OSError, ValueError, AttributeError):
        was = None
    force = " --force" if was is not None and was != code_version()["source"] else ""
    why = (" (--force: the folder was written by another version of rzda-compare; or run into a new folder)"
           if force else "")
    return f"run the study's `rzda {command} SPEC --out {folder}{force}` again to rewrite it{why}"


def _csv(p, folder=None):
    """A table written by the study runner, or :class:`ReportError` naming the file when it is damaged (against
    the manifest's checksum of it too, where the manifest has one)."""
    folder = p.parent if folder is None else folder
    rerun = _rerun(folder, {"worst_case.csv": "worst-case", "attack_search.csv": "attack-search"}.get(p.name, "run"))
    damaged = verify_recorded(p.parent, p.name)
    if damaged is not None:
        raise ReportError(f"{damaged}; {rerun}")
    data = p.read_bytes()
    if not data:
        raise ReportError(f"{p}: is empty (0 bytes; the runner writes at least a line); {rerun}")
    if not data.endswith(b"\n"):
        raise ReportError(f"{p}: is cut short (its last line is incomplete); {rerun}")
    try:
        return pd.read_csv(p, low_memory=False)  # whole columns: a flag only some rows carry keeps one type
    except pd.errors.EmptyDataError:
        return pd.DataFrame()
    except (pd.errors.ParserError, UnicodeDecodeError, ValueError) as exc:
        raise ReportError(f"{p}: cannot be read as a table ({' '.join(str(exc).split())}); {rerun}") from None


def _case_rows(folder, name):
    """Rows the finished cases wrote for table ``name`` (``None`` when the folder has no case tables)."""
    cases = folder / "cases"
    if not cases.is_dir():
        return None
    n = 0
    for d in sorted(cases.iterdir()):
        p = d / f"{name}.csv"
        if (d / "done").exists() and p.exists() and p.stat().st_size > 1:
            n += len(_csv(p, folder))
    return n


def _read_table(folder, name):
    p = folder / f"{name}.csv"
    if not p.exists():
        raise ReportError(f"{p}: is missing (run `rzda run SPEC --out {folder}` first)")
    t = _csv(p)
    expected = _case_rows(folder, name)
    if expected is not None and len(t) != expected:
        raise ReportError(f"{p}: has {len(t)} row(s) but the finished cases wrote {expected}; the file is damaged "
                          f"or was edited; {_rerun(folder)}")
    if len(t):
        ok = t[t["status"] == "ok"] if "status" in t else t
        need = _TABLES[name] if len(ok) else {"case", "status"}
        missing = sorted(need - set(t.columns))
        if missing:
            raise ReportError(f"{p}: is missing column(s) {missing}")
    return t


def load_study_folder(folder) -> dict:
    """Everything a report needs from one study folder, checked.

    Raises
    ------
    ReportError
        If the folder, its manifest, a table or a needed column is missing.
    """

    folder = Path(folder)
    if not folder.is_dir():
        raise ReportError(f"{folder}: no such folder")
    man = folder / "manifest.json"
    if not man.exists():
        raise ReportError(f"{folder}: no study results here (manifest.json is missing)")
    manifest = _json(man)
    spec = _json(folder / "spec.json") if (folder / "spec.json").exists() else {}
    cases_dir = folder / "cases"
    for d in sorted(cases_dir.iterdir()) if cases_dir.is_dir() else []:
        damaged = verify_case(folder, d.name)  # every finished case's files against the record it wrote
        if damaged is not None:
            raise ReportError(f"{damaged}; {_rerun(folder)}: it computes that case again and rewrites the tables "
                              "(the same `rzda reproduce --out DIR` for a folder of a reproduction; --allow-imports "
                              "for a spec that names module:Class)")
    tables = {name: _read_table(folder, name) for name in _TABLES}
    # written since the trade-off pages exist; older folders have none
    tables["tradeoff"] = _csv(folder / "tradeoff.csv") if (folder / "tradeoff.csv").exists() else pd.DataFrame()
    # the detector-aware attack's searches (rzda worst-case into the study's folder), when there are any
    tables["worst_case"] = (_csv(folder / "worst_case.csv") if (folder / "worst_case.csv").exists()
                            else pd.DataFrame())
    # the worst case by resource class (rzda attack-search), when there is one
    tables["attack_search"] = (_csv(folder / "attack_search.csv") if (folder / "attack_search.csv").exists()
                               else pd.DataFrame())
    if all(t.empty for t in tables.values()):
        raise ReportError(f"{folder}: the study has no finished case yet (all tables are empty)")
    traces = {}
    for case in manifest.get("cases", []):
        tdir = folder / "traces" / case["case_id"]
        if tdir.is_dir():
            traces[case["case"]] = _Traces(sorted(tdir.glob("*.npz")))
    return {"folder": folder, "manifest": manifest, "spec": spec, "case0": _first_case(folder, spec, manifest),
            "traces": traces,
            **tables}


def _first_case(folder, spec, manifest):
    """The validated spec of the study's first case (:class:`~rzda_compare.spec.Spec`): what case 0 ran.

    Read from ``cases/<id>/spec.json``, written when the case finished; a folder without it (an unfinished
    case 0, or a folder from before) has its first case validated again from ``spec.json``.
    """

    cases = manifest.get("cases") or []
    stored = folder / "cases" / cases[0]["case_id"] / "spec.json" if cases else None
    if stored is not None and stored.exists():
        return Spec.from_validated(_json(stored))
    try:
        return validate_spec(expand_spec(spec)[0]["data"])
    except SpecError as exc:
        raise ReportError(f"{folder}/spec.json: {exc}") from None


def _incomplete(st):
    """One line per reason the folder's results are not final (unfinished cases)."""

    folder, cases = st["folder"], st["manifest"].get("cases", [])
    done = sum((folder / "cases" / c["case_id"] / "done").exists() for c in cases)
    out = []
    if done < len(cases):
        out.append(f"{folder}: {done} of {len(cases)} case(s) finished; the report shows those only")
    return out  # a folder a run is writing to is refused before (build_report)


def _json(p):
    try:
        data = json.loads(p.read_text())
    except (OSError, ValueError) as exc:
        raise ReportError(f"{p}: cannot be read ({' '.join(str(exc).split())})") from None
    if not isinstance(data, dict):
        raise ReportError(f"{p}: is not a JSON object (got {type(data).__name__})")
    if p.name == "manifest.json":
        cases = data.get("cases", [])
        if not isinstance(cases, list) or not all(isinstance(c, dict) and isinstance(c.get("case_id"), str)
                                                  and isinstance(c.get("case"), int) for c in cases):
            raise ReportError(f"{p}: 'cases' is not a list of {{case, case_id}} entries; the manifest is damaged")
    return data


class _Traces(Mapping):
    """A case's traces by kind (``{kind: Trace}``), each read when a page first asks for it: a report draws the
    traces of few of a sweep's cases.  Every file's directory is read here, so a truncated or foreign file is a
    :class:`ReportError` before any page is made; an entry damaged inside is one when its page is drawn (the
    report then leaves nothing behind)."""

    def __init__(self, paths):
        self._paths = {p.stem: p for p in paths}
        self._read = {}
        for p in paths:
            try:
                with zipfile.ZipFile(p) as zf:
                    zf.namelist()
            except Exception as exc:  # noqa: BLE001 - zipfile, OSError
                raise _unreadable(p, exc) from None

    def __getitem__(self, kind):
        if kind not in self._read:
            self._read[kind] = _trace(Trace, self._paths[kind])
        return self._read[kind]

    def __contains__(self, kind):  # without reading the trace
        return kind in self._paths

    def __iter__(self):
        return iter(self._paths)

    def __len__(self):
        return len(self._paths)


def _trace(Trace, p):
    try:
        return Trace.load(p)
    except Exception as exc:  # noqa: BLE001 - a damaged npz raises zipfile, OSError, ValueError or KeyError
        raise _unreadable(p, exc) from None


def _unreadable(p, exc):
    return ReportError(f"{p}: cannot be read as a trace ({type(exc).__name__}: {exc})")


def spec_folders(folders) -> list:
    """The folders the studies' spec files were in (``spec_folder`` of each manifest, where it is recorded):
    where a report looks for a spec's ``module:Class`` modules, with the opt-in."""
    out = []
    for f in folders:
        try:
            folder = json.loads((Path(f) / "manifest.json").read_text()).get("spec_folder")
        except (OSError, ValueError, AttributeError):
            continue
        if isinstance(folder, str) and folder not in out:
            out.append(folder)
    return out

