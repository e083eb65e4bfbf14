"""``rzda reproduce``: a registered paper's reproduction (:mod:`rzda_compare.reproduction`), run and
reported in one PDF."""

from __future__ import annotations

import sys
from pathlib import Path

import pandas as pd

from .tables import (
    _print_study,
    _progress_mode,
)


def _studies_dir():
    here = Path(__file__).resolve().parents[2] / "studies"
    if here.is_dir():
        return here
    from importlib.resources import files

    return Path(str(files("rzda_compare") / "studies"))


def _override(raw, changes):
    import copy

    raw = copy.deepcopy(raw)
    for path, value in changes.items():
        section, key = path.split(".")
        if section == "calibration" and not raw.get("detectors"):
            continue
        if key == "n_runs" and section == "sim":
            value = min(value, int(raw.get("sim", {}).get("n_runs", 1)))
        if value is None and section not in raw:  # unsetting what the study does not set
            continue
        raw.setdefault(section, {})[key] = value
    return raw


def reproduce(out, *, jobs=1, quick=False, progress="auto", paper=None, names=None):
    """Run a reproduction's studies into ``out/<name>`` and write ``out/report.pdf``; returns the failure flag.

    Parameters
    ----------
    out : path
        The output folder (one study folder per study, the merged ``scenario.csv``, ``report.pdf``).
    jobs : int
        Worker processes.
    quick : bool
        The reproduction's ``quick`` version: a pipeline check, not results.
    progress : str
        ``"auto"``, ``"bar"``, ``"lines"`` or ``"none"``.
    paper : str or Reproduction, optional
        The reproduction (default: the only one registered).
    names : sequence of str, optional
        A subset of its studies (default all).

    Returns
    -------
    bool
        Whether any case failed.
    """
    from ..report import build_report
    from ..reproduction import Reproduction, get_reproduction
    from ..spec import read_spec_file
    from ..study import run_studies

    rep = paper if isinstance(paper, Reproduction) else get_reproduction(paper)
    raws = []
    for name in rep.studies if names is None else names:
        raw = read_spec_file(_studies_dir() / f"{name}.toml")
        if name not in rep.as_shipped:
            raw = _override(raw, rep.moderate)
        if quick:
            raw = _override(_override(raw, rep.quick), rep.quick_sweeps.get(name, {}))
        raws.append((name, raw))  # run_studies validates every study before it runs any
    out = Path(out)
    from ..study.store import check_out

    check_out(out)
    folders = [out / name for name, _ in raws]
    # the studies side by side: their tasks through one pool of workers
    results = run_studies([(raw, f) for (_, raw), f in zip(raws, folders, strict=True)], jobs=jobs, progress=progress)
    failed = any(res.failed for res in results)
    if progress != "none":
        for (name, _), res in zip(raws, results, strict=True):
            _print_study(name, res)
    tables = [pd.read_csv(f / "scenario.csv") for f in folders if (f / "scenario.csv").stat().st_size > 1]
    tmp = out / ".scenario.csv.tmp"
    (pd.concat(tables, ignore_index=True) if tables else pd.DataFrame()).to_csv(tmp, index=False)  # no recoveries
    tmp.replace(out / "scenario.csv")
    build_report(folders, out / "report.pdf", title=rep.title, reproduction=rep, jobs=jobs)
    return failed


def cmd_reproduce(args):
    import time

    from ..reproduction import get_reproduction

    try:
        get_reproduction(args.paper)
    except ValueError as exc:
        print(f"rzda: error: {exc}", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    failed = reproduce(args.out, jobs=args.jobs, quick=args.quick, progress=_progress_mode(args), paper=args.paper)
    if not args.quiet:
        print(f"\nwrote {args.out}/report.pdf and {args.out}/scenario.csv ({time.perf_counter() - t0:.1f} s)")
    return 1 if failed else 0
