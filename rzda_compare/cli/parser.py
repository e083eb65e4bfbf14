"""The ``rzda`` command line: the parser (one-line usage errors, defaults in the help) and ``main``."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from .commands import (
    _positive_int,
    cmd_attack_search,
    cmd_fields,
    cmd_list,
    cmd_plant,
    cmd_report,
    cmd_run,
    cmd_schema,
    cmd_worst_case,
)
from .failures import EXIT_STATUS, Terminated, outside_failure, terminate_as_interrupt
from .reproduce import (
    cmd_reproduce,
)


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
                                "(nothing simulated or written), 3 a worker or the Dask scheduler lost, 4 no space "
                                "left, 5 out of memory (3-5: finished tasks saved, run again to resume), 130 "
                                "interrupted, 143 terminated (both resumable)")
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
    wc = sub.add_parser("worst-case", help="the detector-aware attack against every detector of a study's cases: "
                        "the most damaging stealthy attack of the scaled robust ZDA family (worst_case.csv)")
    wc.add_argument("spec", help="path of the TOML spec (its [worst_case] section sets the search)")
    wc.add_argument("--out", required=True, help="output folder (resumes the searches saved there)")
    wc.add_argument("--jobs", type=_positive_int, default=1, help="local worker processes")
    wc.add_argument("--detectors", nargs="+", default=None, metavar="LABEL", help="only these detector labels")
    wc.add_argument("--quiet", action="store_true", help="no progress and no table")
    wc.set_defaults(func=cmd_worst_case)
    sr = sub.add_parser("attack-search", help="the worst case by resource class: the most damaging stealthy attack "
                        "signal per detector, case and attacker's channels and knowledge (attack_search.csv)")
    sr.add_argument("spec", help="path of the TOML spec (its [attack_search] section sets the search)")
    sr.add_argument("--out", required=True, help="output folder (resumes the searches saved there)")
    sr.add_argument("--jobs", type=_positive_int, default=1, help="local worker processes")
    sr.add_argument("--detectors", nargs="+", default=None, metavar="LABEL", help="only these detector labels")
    sr.add_argument("--quiet", action="store_true", help="no progress and no table")
    sr.set_defaults(func=cmd_attack_search)
    rp = sub.add_parser("reproduce", help="a registered paper's reproduction: its studies run, one PDF")
    rp.add_argument("--paper", default=None, help="the reproduction (`rzda list`; default: the only one registered)")
    rp.add_argument("--out", default="reports/reproduction", help="output folder (one sub-folder per study)")
    rp.add_argument("--jobs", type=_positive_int, default=max(1, min(2, os.cpu_count() or 1)),
                    help="local worker processes (up to 2 by default)")
    rp.add_argument("--quick", action="store_true", help="a pipeline check (Ts = 1 s, a few runs), not results")
    rp.add_argument("--quiet", action="store_true", help="no progress and no tables")
    rp.set_defaults(func=cmd_reproduce)
    rep = sub.add_parser("report", help="write a PDF report from stored study folders (no simulation)")
    rep.add_argument("dirs", nargs="+", help="study output folder(s)")
    rep.add_argument("--pdf", default=None, help="output file (default: <first folder>/report.pdf)")
    rep.add_argument("--jobs", type=_positive_int, default=1,
                     help="processes that draw the pages (the same pages whatever the number)")
    rep.add_argument("--quiet", action="store_true", help="print nothing on success")
    rep.add_argument("--allow-imports", action="store_true",
                     help="let the stored specs name plants as module:Class (imports that module)")
    rep.set_defaults(func=cmd_report)
    ls = sub.add_parser("list", help="list the registered plants, controllers, attacks, detectors and mitigators")
    ls.set_defaults(func=cmd_list)
    fl = sub.add_parser("fields", help="the parameter tables of every registered component (markdown)")
    fl.set_defaults(func=cmd_fields)
    sc = sub.add_parser("schema", help="the JSON Schema of a study spec, for editors (from the declarations)")
    sc.add_argument("--out", type=Path, default=None, help="write it to this file (default: print it)")
    sc.set_defaults(func=cmd_schema)
    pl = sub.add_parser("plant", help="a registered plant at output set-points: steady state, zero dynamics, zeros")
    pl.add_argument("name", help="registry name (rzda list)")
    pl.add_argument("--at", nargs="+", default=None, metavar="Y",
                    help="output set-point(s), components separated by commas: --at 10,10 5,5 "
                    "(a negative first component: --at=-5,5)")
    pl.add_argument("--preset", default=None, help="parameter set (default: the plant's first)")
    pl.add_argument("--suggest-pi", action="store_true",
                    help="also suggest decentralised PI gains that stabilise the linearised loop at each set-point, "
                         "with its slowest decay rate (rzda_compare.control.suggest_pi)")
    pl.add_argument("--allow-imports", action="store_true",
                    help="NAME may be module:Class (imports that module and runs its code)")
    pl.set_defaults(func=cmd_plant)
    return p


def main(argv=None):
    from ..report import ReportError
    from ..spec import SpecError
    from ..study import StudyError

    args = build_parser().parse_args(argv)
    if argv is None:  # the command, not a call from a program: its exit need not sweep what it made
        from ..study.process import quick_exit

        quick_exit()
        terminate_as_interrupt()  # SIGTERM saves what is finished, as Ctrl-C does
    try:
        try:
            return args.func(args)
        finally:
            if getattr(args, "jobs", 1) > 1:
                from ..study.backends import shutdown_workers

                shutdown_workers()
    except (SpecError, StudyError, ReportError, ValueError, TypeError) as exc:
        print(f"rzda: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except Terminated:
        print("rzda: terminated", file=sys.stderr)
        return EXIT_STATUS["terminated"]
    except KeyboardInterrupt:
        print("rzda: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # from outside the spec: a lost worker, a full disk, no memory
        known = outside_failure(exc)
        if known is None:
            raise
        print(f"rzda: error: {known[1]}", file=sys.stderr)
        return known[0]


def _one_line(exc):
    return " ".join(str(exc).split())
