"""Checksums of a study folder's files, against accidental damage: what a reader verifies before it trusts a file.

A finished case's ``done`` file is its record: the sha256 and size of every file the case wrote (its tables, its
validated spec, its traces) and the rows of each table.  A task file carries the sha256 of its own content.  A
file that no longer matches its record is damaged (cut short, overwritten, edited by hand): ``rzda run`` computes
that case or task again (the same bytes: every task is a pure function of its spec and run ids), and
``rzda report`` names the file and says so.  A folder written before the records existed (an empty ``done``) is
read as it is.  The checksums guard against accidents, not against someone who rewrites them too.
"""

from __future__ import annotations

import hashlib
import json
import re
from pathlib import Path

__all__ = ["sha256_bytes", "sha256_file", "case_record", "verify_case", "remove_temporaries", "RECORD_FORMAT"]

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
        st = p.stat()
        key = (str(p.resolve()), st.st_size, st.st_mtime_ns, entry.get("sha256"))
        if key in _VERIFIED:  # hashed already and not touched since (a run combines its tables every 10 s)
            continue
        if st.st_size != entry.get("bytes") or sha256_file(p) != entry.get("sha256"):
            return f"{p}: differs from what the case wrote (its checksum does not match: damaged or edited)"
        _VERIFIED.add(key)
    return None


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
