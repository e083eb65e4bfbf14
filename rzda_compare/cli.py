"""The ``rzda`` command: ``rzda run SPEC --out DIR``, ``rzda report DIR``, ``rzda reproduce``, ``rzda list``,
``rzda plant NAME``.

Exit status: 0 success, 1 some case or detector failed (the others
completed), 2 invalid input (nothing simulated or written).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np
import pandas as pd

__all__ = ["main"]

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


def _fmt(v, nd=4):
    from .style import fmt

    return "-" if v is None else fmt(v, nd)


def _print_scenario(name, table, out=None, claim=None):
    out = sys.stdout if out is None else out
    from .study import summarize

    s = summarize(table)
    claim = claim or {}
    events = [c for c in s.columns if c.endswith("_time") and c != "detection_time"]
    print(f"\n== {name}", file=out)
    print(f"{'run kind':<22}{'detection [s]':>14}{'gamma':>10}{'gamma(window)':>15}{'max|x-r|':>15}"
          + "".join(f"{e.replace('_time', ' at [s]'):>16}" for e in events) + f"{'false alarms':>14}", file=out)
    for kind, row in s.iterrows():
        print(f"{kind:<22}{_fmt(row.detection_time):>14}{_fmt(row.gamma):>10}"
              f"{_fmt(row.gamma_attack_window):>15}{_fmt(row.max_track_err_attack):>15}"
              + "".join(f"{_fmt(row[e]):>16}" for e in events) + f"{int(row.false_alarms):>14}", file=out)
    if claim:
        print("paper claims: " + ", ".join(f"{k.replace('_', ' ')} {v:g}" for k, v in claim.items()), file=out)


def _ci(row, name, fmt):
    """``value [lo,hi]`` of a summary score, each formatted by ``fmt`` (the value alone without an interval)."""
    v = row.get(name, np.nan)
    if v is None or not np.isfinite(v):
        return "-"
    lo, hi = row.get(f"{name}_lo", np.nan), row.get(f"{name}_hi", np.nan)
    if lo is None or hi is None or not (np.isfinite(lo) and np.isfinite(hi)):
        return fmt(v)
    return f"{fmt(v)} [{fmt(lo)},{fmt(hi)}]"


def _f2(v):
    from .style import fixed

    return fixed(v, 2)


def _f1(v):
    from .style import fixed

    return fixed(v, 1)


def _print_detection(name, summary, out=None):
    out = sys.stdout if out is None else out
    target = summary["target_far"].dropna()
    print(f"\n== {name}" + (f": thresholds at a false-alarm probability of {target.iloc[0]:g} per run"
                            if len(target) else ""), file=out)
    from .spec import swept_columns

    swept = swept_columns(summary)
    ok = summary[summary["status"] == "ok"]
    cells = [(_ci(row, "far", _f2), _ci(row, "missed_rate", _f2), _ci(row, "delay_median", _f1),
              _ci(row, "auc", _f2), _ci(row, "auc_early", _f2)) for _, row in ok.iterrows()]
    heads = ("FAR", "missed", "delay [s]", "AUC", "AUC early")
    widths = [max([len(h)] + [len(c[j]) for c in cells]) + 2 for j, h in enumerate(heads)]
    w_det = max([len("detector")] + [len(str(d)) for d in summary["detector"]]) + 2
    lead = "".join(f"{c:>18}  " for c in swept)
    print(f"{lead}{'detector':<{w_det}}{'threshold':>9}" + "".join(f"{h:>{w}}" for h, w in zip(heads, widths,
                                                                                               strict=True))
          + "  information", file=out)
    it = iter(cells)
    for _, row in summary.iterrows():
        lead = "".join(f"{str(row[c]):>18}  " for c in swept)
        if row["status"] != "ok":
            print(f"{lead}{str(row['detector']):<{w_det}} FAILED: {row['error']}", file=out)
            continue
        print(f"{lead}{row['detector']:<{w_det}}{_fmt(row['threshold']):>9}"
              + "".join(f"{c:>{w}}" for c, w in zip(next(it), widths, strict=True)) + f"  {row['information']}"
              + (" (oracle)" if str(row.get("oracle", "")).lower() == "true" else ""),
              file=out)
    if "far_lo" in ok:
        from .stats import INTERVALS

        print(f"[lo,hi]: {INTERVALS}", file=out)
    notes = ok["calibration_note"].dropna() if "calibration_note" in ok else pd.Series(dtype=str)
    for note in dict.fromkeys(n for n in notes.astype(str) if n):
        print(f"note: {note}", file=out)


def _print_study(name, res):
    claim = (res.spec or {}).get("claims") or {}
    if not res.summary.empty and "target_far" in res.summary:
        _print_detection(name, res.summary)
    elif not res.summary.empty:
        for _, row in res.summary.iterrows():
            print(f"case {row['case']}: FAILED: {row['error']}")
    if not res.scenario.empty and "kind" in res.scenario:
        from .spec import swept_columns

        for case, g in res.scenario.groupby("case", sort=True):
            ok = g[g["status"] == "ok"]
            if len(ok):
                label = ", ".join(f"{c}={g[c].iloc[0]}" for c in swept_columns(g))
                title = name if res.n_cases == 1 else f"{name} case {case}" + (f" ({label})" if label else "")
                _print_scenario(title, ok, claim=claim)


def _progress_mode(args):
    return "none" if args.quiet else "auto"


def cmd_run(args):
    from .study import run_study
    from .study.store import StudyInterrupted

    try:
        res = run_study(args.spec, args.out, jobs=args.jobs, scheduler=args.scheduler,
                        dask_workers=args.dask_workers, progress=_progress_mode(args),
                        retry_failed=args.retry_failed, force=args.force, allow_imports=args.allow_imports)
    except StudyInterrupted as exc:
        again = " --allow-imports" if args.allow_imports else ""
        print(f"rzda: {exc}; resume with: rzda run {_quote(args.spec)} --out {_quote(args.out)}{again}",
              file=sys.stderr)
        return 130
    import signal

    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)  # the study is complete: print its tables
    try:
        if not args.quiet:
            _print_study(res.spec.get("name", ""), res)
            print(f"\n{res.n_cases} case(s), {res.n_failed} failed, {res.n_computed} task(s) computed; "
                  f"wrote {res.out}/results.csv, summary.csv, scenario.csv ({res.wall_time:.1f} s)")
        if res.n_failed_kept:
            print(f"rzda: {res.n_failed_kept} case(s) failed in an earlier run and were not computed again; "
                  "add --retry-failed to compute them again", file=sys.stderr)
    finally:
        signal.signal(signal.SIGINT, previous)
    return 1 if res.failed else 0


def _quote(text):
    import shlex

    return shlex.quote(str(text))


def _studies_dir():
    here = Path(__file__).resolve().parent.parent / "studies"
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
    from .report import build_report
    from .spec import read_spec_file
    from .study import expand_cases, run_study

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
    from .study.store import check_out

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


def cmd_report(args):
    import contextlib

    from .registry import allow_imports
    from .report import build_report

    with allow_imports() if args.allow_imports else contextlib.nullcontext():
        pdf = build_report(args.dirs, args.pdf)
    if not args.quiet:
        print(f"wrote {pdf}")
    return 0


def cmd_list(args):
    from .registry import GROUPS, available, resolve

    for kind in GROUPS:
        print(f"{kind}s:")
        for name, target in available(kind).items():
            print(f"  {name:<22} {target}")
            if kind == "detector":
                print(f"  {'':<22} {_information_words(resolve('detector', name))}")
    return 0


def _information_words(cls):
    """A detector class's information set with its default parameters, in words (``rzda list``)."""
    try:
        return cls().information().label()
    except Exception as exc:  # noqa: BLE001 - a plugin that cannot be built with its defaults still lists
        return f"(information set unknown with the default parameters: {type(exc).__name__}: {exc})"


def plant_report(name, at=None, preset=None):
    """Lines describing a registered plant at output set-points (``rzda plant``)."""
    from .control import closed_loop_poles
    from .plant import PlantError
    from .registry import resolve

    cls = resolve("plant", name)
    preset = preset or next(iter(cls.presets), None)
    plant = cls.from_spec(preset)
    lines = [f"{name} ({cls.__name__}), preset {preset!r} (presets: {', '.join(cls.presets) or 'none'})",
             "  states:  " + ", ".join(s.label() for s in plant.states),
             "  inputs:  " + ", ".join(s.label() for s in plant.inputs)
             + f", limits {plant.u_min.tolist()} .. {plant.u_max.tolist()}",
             "  outputs: " + ", ".join(s.label() for s in plant.outputs)
             + f", set-points in ({plant.y_min.tolist()}, {plant.y_max.tolist()}]"]
    points = [_check_setpoint(plant, name, y) for y in at] if at else [_declared_setpoint(cls, plant, preset)]
    seen = []
    for y in points:
        if any(np.array_equal(y, s) for s in seen):
            raise ValueError(f"--at {','.join(f'{v:g}' for v in y)}: the same set-point is given twice")
        seen.append(y)
    for y in points:
        at = ", ".join(f"{o.name} = {v:g} {o.unit}" for o, v in zip(plant.outputs, y, strict=True))
        lines.append(f"\nat y*: {at}:")
        try:
            d = plant.describe_at(y)
        except PlantError as exc:
            lines.append(f"  no steady state: {exc}")
            continue
        lines.append("  steady state x*: " + ", ".join(f"{s.name} = {v:.6g} {s.unit}"
                                                       for s, v in zip(plant.states, d["x_star"], strict=True)))
        if hasattr(plant, "signals"):
            sig = plant.signals(d["x_star"])
            extra = [k for k in sig if k not in {s.name for s in plant.states}]
            if extra:
                lines.append("  signals: " + ", ".join(f"{k} = {float(sig[k]):.6g}" for k in sig))
        lines.append("  steady input u*: " + ", ".join(f"{s.name} = {v:.6g} {s.unit}"
                                                      for s, v in zip(plant.inputs, d["u_star"], strict=True)))
        ev = np.sort_complex(d["zero_dynamics_eigenvalues"])
        lines.append("  zero-dynamics eigenvalues [1/s]: " + ", ".join(_c(e) for e in ev))
        zs = np.sort_complex(np.asarray(d["invariant_zeros"]))
        lines.append("  invariant zeros of the linearisation (control.zeros) [1/s]: "
                     + (", ".join(_c(z) for z in zs) or "none"))
        if d["robust_zda"]:
            lines.append(f"  robust ZDA: exists (non-minimum phase: an unstable zero-dynamics mode at "
                         f"{max(e.real for e in ev):+.4g} 1/s)")
        else:
            lines.append("  robust ZDA: none grows (minimum phase: every zero-dynamics mode is stable)")
        ctrl_table = cls.controller_of.get(preset)
        if ctrl_table:
            from .registry import resolve as _r

            kw = {k: v for k, v in ctrl_table.items() if k != "kind"}
            nominal = cls.from_spec(cls.nominal_of.get(preset, preset))
            ctrl = _r("controller", ctrl_table["kind"])(**kw, model=nominal)
            poles = closed_loop_poles(plant, ctrl, y)
            lines.append(f"  closed loop with the preset's controller ({ctrl_table['kind']}, feedforward from "
                         f"{cls.nominal_of.get(preset, preset)!r}): slowest pole {poles.real.max():+.4g} 1/s")
    return lines


def _c(z):
    z = complex(z)
    return f"{z.real:+.5g}" if abs(z.imag) < 1e-12 else f"{z.real:+.5g}{z.imag:+.5g}j"


def cmd_fields(args):
    from .spec import fields_markdown

    print(fields_markdown(), end="")
    return 0


def _declared_setpoint(cls, plant, preset):
    """The preset's declared operating point (``Plant.setpoints``), else the middle of the output range."""
    y = cls.setpoints.get(preset) if preset in getattr(cls, "setpoints", {}) else None
    return np.asarray(y if y is not None else 0.5 * (plant.y_min + plant.y_max), float).reshape(plant.n_outputs)


def _check_setpoint(plant, name, y):
    """One ``--at`` point: as many numbers as the plant has outputs, each inside its set-point range."""
    y = np.asarray(y, float)
    given = ",".join(f"{v:g}" for v in y)
    outs = plant.outputs
    if y.size != plant.n_outputs:
        example = ",".join(f"{v:g}" for v in 0.5 * (plant.y_min + plant.y_max))
        raise ValueError(f"--at {given}: {name} has {plant.n_outputs} output(s) ({', '.join(s.name for s in outs)});"
                         f" give {plant.n_outputs} number(s) separated by commas per set-point, e.g. --at {example}")
    lo, hi = np.broadcast_to(plant.y_min, y.shape), np.broadcast_to(plant.y_max, y.shape)
    for s, v, a, b in zip(outs, y, lo, hi, strict=True):
        if not (a < v <= b):
            raise ValueError(f"--at {given}: {s.name} = {v:g} {s.unit} is outside the set-point range ({a:g}, {b:g}] "
                             f"{s.unit} of {name}")
    return y


def _setpoints(texts):
    """``--at 10,10 5,5`` as lists of finite numbers; a ValueError naming ``--at`` otherwise."""
    out = []
    for text in texts:
        try:
            pt = [float(v) for v in text.split(",")]
        except ValueError:
            raise ValueError(f"--at {text!r}: give numbers separated by commas, e.g. --at 10,10") from None
        if not all(np.isfinite(pt)):
            raise ValueError(f"--at {text!r}: set-points must be finite numbers")
        out.append(pt)
    return out


def cmd_plant(args):
    at = _setpoints(args.at) if args.at else None
    for line in plant_report(args.name, at, args.preset):
        print(line)
    return 0


def _positive_int(text):
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1 (got {text!r})") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1 (got {v})")
    return v


def _version():
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("rzda-compare")
    except PackageNotFoundError:  # pragma: no cover - running from a source tree that is not installed
        return "unknown (not installed)"


class _Parser(argparse.ArgumentParser):
    """Usage errors in one line (exit 2), like every other error of the command."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


class _Help(argparse.HelpFormatter):
    """Help that states each option's default (when it has one worth stating)."""

    def _get_help_string(self, action):
        text = action.help or ""
        d = action.default
        if "%(default)" not in text and d not in (None, False, argparse.SUPPRESS) and action.option_strings:
            text += " (default: %(default)s)"
        return text


def build_parser():
    fmt = _Help
    p = _Parser(prog="rzda", description="Robust zero-dynamics attack detection, compared.",
                                epilog="exit status: 0 success, 1 some case or detector failed, 2 invalid input "
                                "(nothing simulated or written), 130 interrupted (resumable)")
    p.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    _add = sub.add_parser

    def add_parser(name, **kw):
        return _add(name, formatter_class=fmt, description=kw.get("help"), **kw)

    sub.add_parser = add_parser
    r = sub.add_parser("run", help="run a study spec (TOML); resumes an interrupted run in the same --out")
    r.add_argument("spec", help="path of the TOML spec")
    r.add_argument("--out", required=True, help="output folder")
    r.add_argument("--jobs", type=_positive_int, default=1, help="local worker processes (joblib)")
    r.add_argument("--scheduler", default=None, help="Dask scheduler address, e.g. tcp://host:8786")
    r.add_argument("--dask-workers", type=_positive_int, default=None, help="start a local Dask cluster")
    r.add_argument("--retry-failed", action="store_true", help="compute failed cases again")
    r.add_argument("--force", action="store_true",
                   help="resume a folder written by another version of the code (with a warning)")
    r.add_argument("--quiet", action="store_true", help="no progress and no summary")
    r.add_argument("--allow-imports", action="store_true",
                   help="let the spec name components as module:Class (imports and runs that module; off: only "
                        "registered names)")
    r.set_defaults(func=cmd_run)
    rp = sub.add_parser("reproduce", help="the paper's scenarios, the detectors compared, moderate sweeps, one PDF")
    rp.add_argument("--out", default="reports/reproduction", help="output folder (one sub-folder per study)")
    rp.add_argument("--jobs", type=_positive_int, default=max(1, min(2, os.cpu_count() or 1)),
                    help="local worker processes (up to 2 by default)")
    rp.add_argument("--quick", action="store_true", help="a pipeline check (Ts = 1 s, a few runs), not results")
    rp.add_argument("--quiet", action="store_true", help="no progress and no tables")
    rp.set_defaults(func=cmd_reproduce)
    rep = sub.add_parser("report", help="write a PDF report from stored study folders (no simulation)")
    rep.add_argument("dirs", nargs="+", help="study output folder(s)")
    rep.add_argument("--pdf", default=None, help="output file (default: <first folder>/report.pdf)")
    rep.add_argument("--quiet", action="store_true", help="print nothing on success")
    rep.add_argument("--allow-imports", action="store_true",
                     help="let the stored specs name plants as module:Class (imports that module)")
    rep.set_defaults(func=cmd_report)
    ls = sub.add_parser("list", help="list the registered plants, controllers, attacks, detectors and mitigators")
    ls.set_defaults(func=cmd_list)
    fl = sub.add_parser("fields", help="the parameter tables of every registered component (markdown)")
    fl.set_defaults(func=cmd_fields)
    pl = sub.add_parser("plant", help="a registered plant at output set-points: steady state, zero dynamics, zeros")
    pl.add_argument("name", help="registry name (rzda list)")
    pl.add_argument("--at", nargs="+", default=None, metavar="Y",
                    help="output set-point(s), components separated by commas: --at 10,10 5,5 "
                    "(a negative first component: --at=-5,5)")
    pl.add_argument("--preset", default=None, help="parameter set (default: the plant's first)")
    pl.set_defaults(func=cmd_plant)
    return p


def main(argv=None):
    from .report import ReportError
    from .spec import SpecError
    from .study import StudyError

    args = build_parser().parse_args(argv)
    try:
        try:
            return args.func(args)
        finally:
            if getattr(args, "jobs", 1) > 1:
                from .study.backends import shutdown_workers

                shutdown_workers()
    except (SpecError, StudyError, ReportError, ValueError, TypeError) as exc:
        print(f"rzda: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("rzda: interrupted", file=sys.stderr)
        return 130


def _one_line(exc):
    return " ".join(str(exc).split())


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
