"""``rzda run``, ``rzda report``, ``rzda list``, ``rzda fields`` and ``rzda plant``."""

from __future__ import annotations

import argparse
import sys

import numpy as np

from .failures import EXIT_STATUS, Terminated
from .tables import (
    _print_study,
    _progress_mode,
)


def cmd_run(args):
    from ..study import run_study
    from ..study.store import StudyInterrupted

    try:
        res = run_study(args.spec, args.out, jobs=args.jobs, scheduler=args.scheduler,
                        dask_workers=args.dask_workers, progress=_progress_mode(args),
                        retry_failed=args.retry_failed, force=args.force, allow_imports=args.allow_imports)
    except StudyInterrupted as exc:
        again = " --allow-imports" if args.allow_imports else ""
        terminated = isinstance(exc.__context__, Terminated)  # SIGTERM, raised where Ctrl-C is
        text = str(exc).replace("interrupted", "terminated", 1) if terminated else str(exc)
        print(f"rzda: {text}; resume with: rzda run {_quote(args.spec)} --out {_quote(args.out)}{again}",
              file=sys.stderr)
        return EXIT_STATUS["terminated" if terminated else "interrupted"]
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


def cmd_worst_case(args):
    from ..detector_aware import run_worst_case

    def say(line):
        print(line, file=sys.stderr, flush=True)

    table = run_worst_case(args.spec, args.out, jobs=args.jobs, detectors=args.detectors,
                           progress=None if args.quiet else say)
    if not args.quiet:
        cols = [c for c in ("case", "detector", "status", "delta0", "gain", "stealthy_rate", "damage_median",
                            "success_rate") if c in table]
        print(table[cols].to_string(index=False))
        print(f"\nwrote {args.out}/worst_case.csv ({len(table)} searches)")
    return 0


def cmd_attack_search(args):
    from ..search_study import run_attack_search

    def say(line):
        print(line, file=sys.stderr, flush=True)

    table = run_attack_search(args.spec, args.out, jobs=args.jobs, detectors=args.detectors,
                              progress=None if args.quiet else say)
    if not args.quiet:
        cols = [c for c in ("case", "detector", "resources", "knows", "status", "start", "stealthy_rate",
                            "damage_median", "evaluations") if c in table]
        print(table[cols].to_string(index=False))
        print(f"\nwrote {args.out}/attack_search.csv ({len(table)} rows)")
    return 0


def cmd_report(args):
    import contextlib

    from ..registry import allow_imports
    from ..report import build_report

    with allow_imports() if args.allow_imports else contextlib.nullcontext():
        pdf = build_report(args.dirs, args.pdf, jobs=args.jobs)
    if not args.quiet:
        print(f"wrote {pdf}")
    return 0


def cmd_list(args):
    from ..registry import GROUPS, available, resolve

    for kind in GROUPS:
        print(f"{kind}s:")
        for name, target in available(kind).items():
            print(f"  {name:<22} {target}")
            if kind in ("detector", "attack"):
                print(f"  {'':<22} {_declared_words(kind, resolve(kind, name))}")
    from ..reproduction import available_reproductions

    print("reproductions (rzda reproduce --paper NAME):")
    for name, rep in available_reproductions().items():
        print(f"  {name:<22} {rep.title} ({len(rep.studies)} studies)")
    return 0


def _declared_words(kind, cls):
    """A detector's information set, or an attack's resources, with its default parameters, in words (``rzda
    list``)."""
    what = "information set" if kind == "detector" else "resources"
    try:
        obj = cls()
        return obj.information().label() if kind == "detector" else obj.resources().label()
    except Exception as exc:  # noqa: BLE001 - a plugin that cannot be built with its defaults still lists
        return f"({what} unknown with the default parameters: {type(exc).__name__}: {exc})"


def plant_report(name, at=None, preset=None, suggest=False):
    """Lines describing a registered plant at output set-points (``rzda plant``); ``suggest``: PI gains too."""
    from ..control import closed_loop_poles
    from ..plant import PlantError
    from ..registry import resolve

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
        rd, measured = d["relative_degree"], d["measured_relative_degree"]
        lines.append("  relative degree: " + ", ".join(f"{o.name} {r}" for o, r in zip(plant.outputs, rd, strict=True))
                     + ("" if tuple(measured) == tuple(rd) else f" (declared; measured at x*: {measured})")
                     + f"; {len(d['zero_dynamics_eigenvalues'])} zero-dynamics state(s)")
        ev = np.sort_complex(d["zero_dynamics_eigenvalues"])
        lines.append("  zero-dynamics eigenvalues [1/s]: " + (", ".join(_c(e) for e in ev) or "none"))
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
            from ..registry import resolve as _r

            kw = {k: v for k, v in ctrl_table.items() if k != "kind"}
            nominal = cls.from_spec(cls.nominal_of.get(preset, preset))
            ctrl = _r("controller", ctrl_table["kind"])(**kw, model=nominal)
            poles = closed_loop_poles(plant, ctrl, y)
            lines.append(f"  closed loop with the preset's controller ({ctrl_table['kind']}, feedforward from "
                         f"{cls.nominal_of.get(preset, preset)!r}): slowest pole {poles.real.max():+.4g} 1/s")
        if suggest:
            lines += _suggested_pi(plant, y)
    return lines


def _suggested_pi(plant, y):
    from ..control import suggest_pi

    try:
        s = suggest_pi(plant, y)
    except ValueError as exc:
        return [f"  suggested PI: none ({exc})"]
    fmt = ", ".join
    return [f"  suggested PI (channel i on output i): kp = [{fmt(f'{v:.4g}' for v in s.kp)}], "
            f"ki = [{fmt(f'{v:.4g}' for v in s.ki)}]; slowest pole of the linearised loop {s.slowest_pole:+.4g} 1/s "
            f"(it decays at {s.margin:.4g} 1/s at least; near y* only: check it in a study)"]


def _c(z):
    z = complex(z)
    return f"{z.real:+.5g}" if abs(z.imag) < 1e-12 else f"{z.real:+.5g}{z.imag:+.5g}j"


def cmd_fields(args):
    from ..spec import fields_markdown

    print(fields_markdown(), end="")
    return 0


def cmd_schema(args):
    """``rzda schema``: the JSON Schema of a spec file (framework sections and every registered component)."""
    import json

    from ..spec import json_schema

    text = json.dumps(json_schema(), indent=2) + "\n"
    if args.out is None:
        print(text, end="")
    else:
        args.out.write_text(text)
        print(f"wrote {args.out}")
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
    import contextlib

    from ..registry import allow_imports

    at = _setpoints(args.at) if args.at else None
    with allow_imports() if args.allow_imports else contextlib.nullcontext():
        for line in plant_report(args.name, at, args.preset, suggest=args.suggest_pi):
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
