"""Checksums of a study folder's files, against accidental damage: what a reader verifies before it trusts a file.

A finished case's ``done`` file is its record: the sha256 and size of every file the case wrote (its tables, its
validated spec, its traces) and the rows of each table.  A task file carries the sha256 of its own content.  A
file that no longer matches its record is damaged (cut short, overwritten, edited by hand): ``rzda run`` computes
that case or task again (the same bytes: every task is a pure function of its spec and run ids), and
``rzda report`` names the file and says so.  A folder written before the records existed (an empty ``done``) is
read as it is.

The manifest's ``checksums`` hold the sha256, size (and rows, for a table) of the top-level tables, of
``worst_case.csv`` and of every finished case's record, written each time the tables are: a record edited with
the file it describes, or a top-level table edited after the run, no longer matches.  The checksums guard
against accidents, not against someone who rewrites them all.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
from pathlib import Path

__all__ = ["sha256_bytes", "sha256_file", "case_record", "verify_case", "remove_temporaries", "RECORD_FORMAT",
           "record_in_manifest", "forget_in_manifest", "verify_recorded", "expected_rows"]

#: The version of a case record's layout (``done``).
RECORD_FORMAT = 1


def sha256_bytes(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def sha256_file(path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def case_record(out, files, rows) -> bytes:
    """The ``done`` record of a case: ``files`` (paths inside ``out``) with their sha256 and size, and ``rows``
    ``{table: rows}``."""
    out = Path(out)
    entries = {Path(f).relative_to(out).as_posix(): {"sha256": sha256_file(f), "bytes": Path(f).stat().st_size}
               for f in files}
    return json.dumps({"format": RECORD_FORMAT, "files": entries, "rows": rows}, indent=1, sort_keys=True).encode()


def verify_case(out, case_id) -> str | None:
    """Why the finished case ``case_id`` of folder ``out`` cannot be trusted (one line naming the file), or ``None``.

    ``None`` too for a case without a record (written before records existed), for an unfinished case, and for
    trace files removed (to save space: the tables do not need them; one that is there must match).
    """
    out = Path(out)
    done = out / "cases" / case_id / "done"
    if not done.is_file():
        return None
    recorded = verify_recorded(out, f"cases/{case_id}/done")
    if recorded is not None:
        return recorded
    text = done.read_bytes()
    if not text.strip():
        return None  # a folder from before the records: nothing to check against
    try:
        record = json.loads(text)
        files = record["files"]
        assert isinstance(files, dict)
    except (ValueError, KeyError, TypeError, AssertionError):
        return f"{done}: the case's record is damaged"
    for rel, entry in sorted(files.items()):
        p = out / rel
        if not p.is_file():
            if rel.startswith("traces/"):  # traces removed to save space: the tables do not need them
                continue
            return f"{p}: is missing (the case wrote it)"
        if not _matches(p, entry):
            return f"{p}: differs from what the case wrote (its checksum does not match: damaged or edited)"
    return None


def _matches(p, entry):
    """Whether file ``p`` has the size and sha256 of ``entry``; a file hashed already and not touched since (same
    size and modification time) is not hashed again (a run combines its tables every 10 s)."""
    st = p.stat()
    key = (str(p.resolve()), st.st_size, st.st_mtime_ns, entry.get("sha256"))
    if key in _VERIFIED:
        return True
    if st.st_size != entry.get("bytes") or sha256_file(p) != entry.get("sha256"):
        return False
    _VERIFIED.add(key)
    return True


#: Files this process has hashed and found as recorded, with their size and modification time then.
_VERIFIED: set = set()


#: The temporaries a study's writes make: ``.<name>.<pid>.tmp`` (tables, records, task files) and
#: ``.<kind>.tmp.npz`` (traces).  A report's own (``.report.pdf.tmp...``) are not a run's to remove.
_TEMPORARY = re.compile(r"^\..+\.\d+\.tmp$|^\.[^.]+\.tmp\.npz$")


def remove_temporaries(out):
    """Remove the hidden temporary files an interrupted write of a study left in ``out``."""
    out = Path(out)
    for p in list(out.rglob(".*tmp*")):
        if p.is_file() and _TEMPORARY.match(p.name):
            p.unlink(missing_ok=True)


# --- the manifest's checksums ------------------------------------------------------------------------------

def _manifest(out):
    """The folder's manifest as a dict (``None``: none, or unreadable), parsed once while the file is unchanged:
    every case's check reads it, and a manifest lists every case."""
    path = Path(out) / "manifest.json"
    try:
        st = path.stat()
        key = (str(path.resolve()), st.st_size, st.st_mtime_ns)
        if _MANIFESTS.get("key") != key:
            data = json.loads(path.read_text())
            _MANIFESTS.update(key=key, data=data if isinstance(data, dict) else None)
    except (OSError, ValueError):
        return None
    data = _MANIFESTS["data"]
    return None if data is None else dict(data)  # callers that change it write it back


#: The last manifest read: ``{"key": (path, size, mtime), "data": dict}``.
_MANIFESTS: dict = {}


def _write_manifest(out, data):
    path = Path(out) / "manifest.json"
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_bytes(json.dumps(data, indent=2, default=str).encode())
    tmp.replace(path)


def record_in_manifest(out, files, rows=None):
    """Put the sha256 and size of ``files`` (paths inside ``out``; ``rows`` ``{path: rows}`` for tables) into the
    manifest's ``checksums``; nothing when the folder has no manifest."""
    out = Path(out)
    data = _manifest(out)
    if data is None:
        return
    sums = dict(data["checksums"]) if isinstance(data.get("checksums"), dict) else {}
    rows = rows or {}
    for f in files:
        f = Path(f)
        rel = f.relative_to(out).as_posix()
        entry = {"sha256": sha256_file(f), "bytes": f.stat().st_size}
        if f in rows:
            entry["rows"] = int(rows[f])
        sums[rel] = entry
    data["checksums"] = dict(sorted(sums.items()))
    _write_manifest(out, data)


def forget_in_manifest(out, rels):
    """Drop the manifest's checksums of ``rels`` (paths inside ``out``): files about to be written again."""
    data = _manifest(out)
    sums = data.get("checksums") if data else None
    if isinstance(sums, dict) and any(r in sums for r in rels):
        data["checksums"] = {k: v for k, v in sums.items() if k not in rels}
        _write_manifest(out, data)


def verify_recorded(out, rel) -> str | None:
    """Why the file ``rel`` of folder ``out`` differs from the manifest's checksum of it (one line), or ``None``
    (it matches, or the manifest has no checksum of it)."""
    out = Path(out)
    data = _manifest(out)
    sums = data.get("checksums") if data else None
    entry = sums.get(rel) if isinstance(sums, dict) else None
    if not isinstance(entry, dict):
        return None
    p = out / rel
    if not p.is_file():
        return f"{p}: is missing (the manifest records it)"
    if not _matches(p, entry):
        return f"{p}: differs from what the run wrote (its checksum in the manifest does not match: damaged or edited)"
    return None


def expected_rows(summary_status, n_eval, n_calibration) -> int:
    """The rows of a finished case's ``results.csv`` its plan gives: per detector row of its summary, an attacked
    and an attack-free row per evaluation run and a row per calibration run when the detector ran (``"ok"``),
    else one row saying why not."""
    return sum(2 * int(n_eval) + int(n_calibration) if st == "ok" else 1 for st in summary_status)
