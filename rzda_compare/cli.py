"""The ``rzda`` command: ``rzda run SPEC --out DIR``, ``rzda reproduce``, ``rzda list``.

Exit status: 0 success, 1 some case or detector failed (the others
completed), 2 invalid input (nothing simulated or written).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd

__all__ = ["main"]

PAPER_SPECS = ("paper_a", "paper_b", "paper_c")


def _fmt(v, nd=4):
    if v is None or (isinstance(v, float) and not np.isfinite(v)):
        return "-"
    return f"{v:.{nd}g}"


def _print_scenario(name, table, out=None):
    out = sys.stdout if out is None else out
    from .study import PAPER_CLAIMS, summarize

    s = summarize(table)
    claim = PAPER_CLAIMS.get(name, {})
    print(f"\n== {name}", file=out)
    print(f"{'run kind':<22}{'detection [s]':>14}{'gamma':>10}{'gamma(window)':>15}"
          f"{'max|x-r| [cm]':>15}{'emptied at [s]':>16}{'false alarms':>14}", file=out)
    for kind, row in s.iterrows():
        print(f"{kind:<22}{_fmt(row.detection_time):>14}{_fmt(row.gamma):>10}"
              f"{_fmt(row.gamma_attack_window):>15}{_fmt(row.max_track_err_attack):>15}"
              f"{_fmt(row.emptied_time):>16}{int(row.false_alarms):>14}", file=out)
    if claim:
        print(f"paper claims: detection time {claim['detection_time']:g} s, gamma {claim['gamma']:g}", file=out)


def _print_detection(name, summary, out=None):
    out = sys.stdout if out is None else out
    target = summary["target_far"].dropna()
    print(f"\n== {name}" + (f": thresholds at a false-alarm probability of {target.iloc[0]:g} per run"
                            if len(target) else ""), file=out)
    swept = [c for c in summary.columns if "." in c]
    lead = "".join(f"{c:>18}  " for c in swept)
    print(f"{lead}{'detector':<30}{'threshold':>11}{'FAR':>7}{'missed':>8}{'delay [s]':>11}{'AUC':>7}"
          f"{'AUC early':>10}  information", file=out)
    for _, row in summary.iterrows():
        lead = "".join(f"{str(row[c]):>18}  " for c in swept)
        if row["status"] != "ok":
            print(f"{lead}{str(row['detector']):<30} FAILED: {row['error']}", file=out)
            continue
        print(f"{lead}{row['detector']:<30}{_fmt(row['threshold']):>11}{row['far']:>7.2f}{row['missed_rate']:>8.2f}"
              f"{_fmt(row['delay_median']):>11}{row['auc']:>7.3f}{row['auc_early']:>10.3f}  {row['information']}",
              file=out)


def _print_study(name, res):
    if not res.summary.empty and "target_far" in res.summary:
        _print_detection(name, res.summary)
    elif not res.summary.empty:
        for _, row in res.summary.iterrows():
            print(f"case {row['case']}: FAILED: {row['error']}")
    if not res.scenario.empty and "kind" in res.scenario:
        for case, g in res.scenario.groupby("case", sort=True):
            ok = g[g["status"] == "ok"]
            if len(ok):
                _print_scenario(name if g["case"].nunique() == 1 and res.n_cases == 1 else f"{name} case {case}", ok)


def _progress_mode(args):
    return "none" if args.quiet else "auto"


def cmd_run(args):
    from .study import run_study

    res = run_study(args.spec, args.out, jobs=args.jobs, scheduler=args.scheduler, dask_workers=args.dask_workers,
                    progress=_progress_mode(args), retry_failed=args.retry_failed)
    if not args.quiet:
        import json

        name = json.loads((Path(args.out) / "manifest.json").read_text()).get("spec_name", "")
        _print_study(name, res)
        print(f"\n{res.n_cases} case(s), {res.n_failed} failed, {res.n_computed} task(s) computed; "
              f"wrote {res.out}/results.csv, summary.csv, scenario.csv ({res.wall_time:.1f} s)")
    return 1 if res.failed else 0


def _studies_dir():
    here = Path(__file__).resolve().parent.parent / "studies"
    if here.is_dir():
        return here
    from importlib.resources import files

    return Path(str(files("rzda_compare") / "studies"))


def cmd_reproduce(args):
    import time

    from .study import expand_cases, run_study

    specs = [_studies_dir() / f"{n}.toml" for n in PAPER_SPECS]
    for p in specs:  # validate all before running any
        expand_cases(p)
    out = Path(args.out)
    t0 = time.perf_counter()
    tables, failed = [], False
    for p, name in zip(specs, PAPER_SPECS, strict=True):
        res = run_study(p, out / name, jobs=args.jobs, progress=_progress_mode(args))
        failed |= res.failed
        tables.append(res.scenario)
        if not args.quiet:
            _print_study(name, res)
    table = pd.concat(tables, ignore_index=True)
    out.mkdir(parents=True, exist_ok=True)
    tmp = out / ".scenario.csv.tmp"
    table.to_csv(tmp, index=False)
    tmp.replace(out / "scenario.csv")
    if not args.quiet:
        print(f"\nwrote {out}/scenario.csv ({time.perf_counter() - t0:.1f} s)")
    return 1 if failed else 0


def cmd_list(args):
    from .registry import available_detectors

    for name, target in available_detectors().items():
        print(f"{name:<20} {target}")
    return 0


def _positive_int(text):
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1 (got {text!r})") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1 (got {v})")
    return v


def build_parser():
    p = argparse.ArgumentParser(prog="rzda", description="Robust zero-dynamics attack detection, compared.")
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="run a study spec (TOML); resumes an interrupted run in the same --out")
    r.add_argument("spec", help="path of the TOML spec")
    r.add_argument("--out", required=True, help="output folder")
    r.add_argument("--jobs", type=_positive_int, default=1, help="local worker processes (joblib)")
    r.add_argument("--scheduler", default=None, help="Dask scheduler address, e.g. tcp://host:8786")
    r.add_argument("--dask-workers", type=_positive_int, default=None, help="start a local Dask cluster")
    r.add_argument("--retry-failed", action="store_true", help="compute failed cases again")
    r.add_argument("--quiet", action="store_true", help="no progress and no summary")
    r.set_defaults(func=cmd_run)
    rp = sub.add_parser("reproduce", help="run the paper's scenarios A-C")
    rp.add_argument("--out", default="reports/reproduction")
    rp.add_argument("--jobs", type=_positive_int, default=1)
    rp.add_argument("--quiet", action="store_true")
    rp.set_defaults(func=cmd_reproduce)
    ls = sub.add_parser("list", help="list registered detectors")
    ls.set_defaults(func=cmd_list)
    return p


def main(argv=None):
    from .spec import SpecError
    from .study import StudyError

    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (SpecError, StudyError, ValueError, TypeError) as exc:
        print(f"rzda: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
