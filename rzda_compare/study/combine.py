"""The top-level tables of a study folder (``results.csv``, ``summary.csv``, ...), rebuilt from verified case files.

:func:`combine` reads only finished cases whose files match their record, checks each case's ``results.csv``
against the rows its plan gives (:func:`~rzda_compare.study.integrity.expected_rows`), writes the tables and
puts their checksums and rows, and those of the case records, into the manifest.
"""

from __future__ import annotations

import io

import pandas as pd

from .integrity import expected_rows, record_in_manifest, verify_case
from .store import StudyError, _atomic_bytes

__all__ = ["TABLES", "PARTIAL_TABLES", "combine"]


#: The top-level tables, and those a running study keeps up to date (:func:`combine` with ``partial``): the per-run
#: tables are written when the study ends or is interrupted
TABLES = ("results", "summary", "scenario", "tradeoff")
PARTIAL_TABLES = ("summary", "scenario")


def combine(out, cases, *, partial=False):
    """Concatenate the finished cases' tables in case order into the top-level tables (``partial``: only the
    small ones, :data:`PARTIAL_TABLES`, while a study runs); returns ``{name: DataFrame}``."""
    frames = {name: [] for name in (PARTIAL_TABLES if partial else TABLES)}
    texts = {name: [] for name in frames}
    records = []
    for c in cases:
        folder = out / "cases" / c.case_id
        if not (folder / "done").exists():
            continue
        damaged = verify_case(out, c.case_id)
        if damaged is not None:  # the runner checks every finished case before it starts: this is new damage
            raise StudyError(f"{damaged}; run the same command again: it computes case {c.index} again")
        records.append(folder / "done")
        read = {}
        for name in frames:
            p = folder / f"{name}.csv"
            if p.exists() and p.stat().st_size > 1:
                with open(p, encoding="utf-8", newline="") as fh:  # the text as written, line ends included
                    text = fh.read()
                try:
                    read[name] = pd.read_csv(io.StringIO(text))
                except pd.errors.EmptyDataError:
                    continue
                frames[name].append(read[name])
                texts[name].append(text)
        if "results" in frames and "summary" in read:  # the rows the case's plan gives (the last write checks)
            want = expected_rows(read["summary"]["status"], _evaluation_runs(c, read["summary"]), c.n_calibration)
            got = len(read.get("results", ()))
            if got != want:
                raise StudyError(f"{folder / 'results.csv'}: has {got} row(s) where case {c.index}'s plan gives "
                                 f"{want}; remove {folder / 'done'} and run the same command again to compute it again")
    tables, rows = {}, {}
    for name, fs in frames.items():
        table = pd.concat(fs, ignore_index=True) if fs else pd.DataFrame()
        _atomic_bytes(out / f"{name}.csv", _stacked_csv(table, fs, texts[name]))
        tables[name] = table
        rows[out / f"{name}.csv"] = len(table)
    record_in_manifest(out, [*rows, *records], rows)
    return tables


def _stacked_csv(table, parts, texts):
    """The CSV text of ``table``, the concatenation of ``parts`` read from ``texts``: those texts one after
    another under one header when every part has the same columns of the same types and each line ends in a
    newline alone (the text pandas writes, row for row, without formatting a per-run table of a sweep again),
    else pandas' own.  Either file reads as ``table``.  The stacked one keeps the case files' own text where
    pandas, writing what it read, would differ: a field it reads as missing (``NA``, ``None``) it writes
    empty, the integers of a column with gaps as floats; a study's tables have neither (the tests compare the
    bytes)."""
    heads = {t.partition("\n")[0] for t in texts}
    if len(heads) == 1 and all(t.endswith("\n") and "\r" not in t for t in texts) and \
            all(f.dtypes.equals(parts[0].dtypes) for f in parts[1:]):
        return (texts[0] + "".join(t.partition("\n")[2] for t in texts[1:])).encode()
    return table.to_csv(index=False).encode()


def _evaluation_runs(case, summary):
    """The evaluation runs a finished case has: its plan's, or for a sequential design the runs its stages added
    (``n_runs`` of its summary; one of the stages' ends, else the plan's first stage, which the check refuses)."""
    if not case.sequential or "n_runs" not in summary:
        return case.n_eval
    ok = summary.loc[summary["status"] == "ok", "n_runs"]
    ends = {hi for _, hi in case.stages()}
    return int(ok.iloc[0]) if len(ok) and int(ok.iloc[0]) in ends else case.n_eval
