"""The ``rzda`` command: ``rzda run SPEC --out DIR``, ``rzda reproduce``, ``rzda list``.

Exit status: 0 success, 1 a run failed, 2 invalid input (nothing written).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

__all__ = ["main"]

PAPER_SPECS = ("paper_a", "paper_b", "paper_c")


def _fmt(v, nd=4):
    if v is None or (isinstance(v, float) and not np.isfinite(v)):
        return "-"
    return f"{v:.{nd}g}"


def _print_summary(name, table, out=None):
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


def _load_and_check(path):
    from .registry import make_detector
    from .spec import SpecError, load_spec

    spec = load_spec(path)
    make_detector(spec["detector"]["name"], **spec["detector"]["params"])
    for i, d in enumerate(spec["detectors"]):
        try:
            make_detector(d["name"], **d["params"])
        except (ValueError, TypeError) as exc:
            msg = str(exc)
            for field in ("name", "params"):
                if msg.startswith(f"detector.{field}: "):
                    raise SpecError(f"detectors[{i}].{field}", msg.removeprefix(f"detector.{field}: ")) from None
            raise SpecError(f"detectors[{i}]", msg) from None
    return spec


def _print_detector_summary(name, summary, out=None):
    out = sys.stdout if out is None else out
    print(f"\n== {name}: thresholds at a false-alarm probability of "
          f"{summary['target_far'].dropna().iloc[0]:g} per run" if "target_far" in summary else f"\n== {name}",
          file=out)
    print(f"{'detector':<30}{'threshold':>11}{'FAR':>7}{'missed':>8}{'delay [s]':>11}{'AUC':>7}"
          f"{'AUC early':>10}  information", file=out)
    for _, row in summary.iterrows():
        if row["status"] != "ok":
            print(f"{row['detector']:<30} FAILED: {row['error']}", file=out)
            continue
        print(f"{row['detector']:<30}{_fmt(row['threshold']):>11}{row['far']:>7.2f}{row['missed_rate']:>8.2f}"
              f"{_fmt(row['delay_median']):>11}{row['auc']:>7.3f}{row['auc_early']:>10.3f}  {row['information']}",
              file=out)


def cmd_run(args):
    from .study import run_detector_study, run_scenario, write_detector_study, write_scenario

    spec = _load_and_check(args.spec)
    t0 = time.perf_counter()
    if spec["detectors"]:
        res = run_detector_study(spec)
        out = write_detector_study(res, args.out)
        if not args.quiet:
            _print_detector_summary(spec["name"], res.summary)
            print(f"wrote {out}/summary.csv, runs.csv, roc.csv ({time.perf_counter() - t0:.1f} s)")
        return 1 if (res.summary["status"] != "ok").any() else 0
    res = run_scenario(spec)
    out = write_scenario(res, args.out)
    if not args.quiet:
        _print_summary(spec["name"], res.table)
        print(f"wrote {out}/results.csv and traces ({time.perf_counter() - t0:.1f} s)")
    return 0


def _studies_dir():
    here = Path(__file__).resolve().parent.parent / "studies"
    if here.is_dir():
        return here
    from importlib.resources import files

    return Path(str(files("rzda_compare") / "studies"))


def cmd_reproduce(args):
    from .study import run_scenario, write_scenario

    specs = [_load_and_check(_studies_dir() / f"{n}.toml") for n in PAPER_SPECS]
    out = Path(args.out)
    tables = []
    t0 = time.perf_counter()
    for spec in specs:
        res = run_scenario(spec)
        write_scenario(res, out / spec["name"])
        tables.append(res.table)
        if not args.quiet:
            _print_summary(spec["name"], res.table)
    table = pd.concat(tables, ignore_index=True)
    tmp = out / "results.csv.tmp"
    table.to_csv(tmp, index=False)
    tmp.replace(out / "results.csv")
    if not args.quiet:
        print(f"\nwrote {out}/results.csv ({time.perf_counter() - t0:.1f} s)")
    return 0


def cmd_list(args):
    from .registry import available_detectors

    for name, target in available_detectors().items():
        print(f"{name:<20} {target}")
    return 0


def build_parser():
    p = argparse.ArgumentParser(prog="rzda", description="Robust zero-dynamics attack detection, compared.")
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="run a study spec (TOML)")
    r.add_argument("spec", help="path of the TOML spec")
    r.add_argument("--out", required=True, help="output folder")
    r.add_argument("--quiet", action="store_true")
    r.set_defaults(func=cmd_run)
    rp = sub.add_parser("reproduce", help="run the paper's scenarios A-C")
    rp.add_argument("--out", default="reports/reproduction")
    rp.add_argument("--quiet", action="store_true")
    rp.set_defaults(func=cmd_reproduce)
    ls = sub.add_parser("list", help="list registered detectors")
    ls.set_defaults(func=cmd_list)
    return p


def main(argv=None):
    from .spec import SpecError

    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (SpecError, ValueError, TypeError) as exc:
        print(f"rzda: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
