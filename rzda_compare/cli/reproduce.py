"""``rzda reproduce``: the paper's scenarios, the detectors compared, moderate sweeps and the fair
test, in one PDF."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from .tables import (
    _print_study,
    _progress_mode,
)

PAPER_SPECS = ("paper_a", "paper_b", "paper_c", "paper_d")
#: What ``rzda reproduce`` runs, in order: the paper's scenarios, the detectors at the design
#: point, moderate versions of three sweeps, and the fair test whose verdict the report's summary states.
REPRODUCE = PAPER_SPECS + ("detectors_at_design_point", "operating_points", "references", "noise",
                           "where_linear_fails")
#: run as shipped (their own run counts), never the moderate version
AS_SHIPPED = PAPER_SPECS + ("detectors_at_design_point", "where_linear_fails")
#: The moderate versions: fewer runs per case than the shipped sweeps.
MODERATE = {"sim.n_runs": 30, "calibration.n_runs": 100}
#: ``--quick``: a pipeline check in about a minute (coarse Ts, a few runs), not results.
QUICK = {"sim.Ts": 1.0, "sim.n_runs": 2, "sim.block_runs": 10, "calibration.n_runs": 20,
         "calibration.target_far": 0.05}
#: ``--quick``, per study: fewer swept values (the fair test keeps its policies and variations, 8 of 32 cases)
QUICK_SWEEPS = {"where_linear_fails": {"plant.mismatch": 1.0, "design.point": [7.0, 7.0]}}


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
        raw.setdefault(section, {})[key] = value
    return raw


def reproduce(out, *, jobs=1, quick=False, progress="auto", names=REPRODUCE):
    """Run the reproduction studies into ``out/<name>`` and write ``out/report.pdf``; returns the failure flag."""
    from ..report import build_report
    from ..spec import read_spec_file
    from ..study import expand_cases, run_study

    raws = []
    for name in names:
        raw = read_spec_file(_studies_dir() / f"{name}.toml")
        if name not in AS_SHIPPED:
            raw = _override(raw, MODERATE)
        if quick:
            raw = _override(_override(raw, QUICK), QUICK_SWEEPS.get(name, {}))
        expand_cases(raw)  # validate every study before running any
        raws.append((name, raw))
    out = Path(out)
    from ..study.store import check_out

    check_out(out)
    failed = False
    folders = []
    for name, raw in raws:
        res = run_study(raw, out / name, jobs=jobs, progress=progress)
        failed |= res.failed
        folders.append(out / name)
        if progress != "none":
            _print_study(name, res)
    tables = [pd.read_csv(f / "scenario.csv") for f in folders if (f / "scenario.csv").stat().st_size > 1]
    tmp = out / ".scenario.csv.tmp"
    pd.concat(tables, ignore_index=True).to_csv(tmp, index=False)
    tmp.replace(out / "scenario.csv")
    build_report(folders, out / "report.pdf", title="rzda-compare: reproduction of Behnia et al. (2025)")
    return failed


def cmd_reproduce(args):
    import time

    t0 = time.perf_counter()
    failed = reproduce(args.out, jobs=args.jobs, quick=args.quick, progress=_progress_mode(args))
    if not args.quiet:
        print(f"\nwrote {args.out}/report.pdf and {args.out}/scenario.csv ({time.perf_counter() - t0:.1f} s)")
    return 1 if failed else 0
