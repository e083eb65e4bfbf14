"""Wall time of the 1000-run Monte-Carlo study on the compiled and the numpy back end, and how their tables agree.

The study is ``benchmarks/mc_1000.toml``: scenario B conditions, all six
detector entries including the UKF, 1000 evaluation runs (each attack-free
and attacked) and 1000 calibration runs.  Each back end runs it from an
empty output folder with ``--jobs`` workers (``[sim] backend``); then the
per-run table (``results.csv``) of the two is compared detector by detector:
the largest relative difference of the per-run maxima of the detection
statistic, and how many alarm decisions and detection delays differ.

The compiled back end rounds like the numpy one except in reductions
(matrix products, sums) and ``exp``-like functions, so most detectors agree
to about 1e-12.  The UKF does not: under measurement noise its recursion
amplifies round-off (a relative change of 1e-15 in ``y`` moves its residual
by tens of percent within a few hundred samples, on either back end), so its
per-run values differ and only its scores (rates, AUC) are comparable, within
their intervals.

Usage: ``python benchmarks/bench_study.py [--jobs 2] [--backends compiled numpy] [--quick]``.
"""

import argparse
import copy
import os
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

from rzda_compare.spec import read_spec_file
from rzda_compare.study import expand_cases, plan_tasks, run_study

HERE = Path(__file__).resolve().parent


def compare(a, b):
    """Per detector: largest relative difference of the per-run statistics, and differing decisions."""
    rows = []
    key = ["detector", "kind", "run"]
    m = a.merge(b, on=key, suffixes=("_a", "_b"))
    for det, g in m.groupby("detector", sort=False):
        rel = 0.0
        for col in ("max_monitored", "max_window", "max_early"):
            x, y = g[f"{col}_a"].to_numpy(float), g[f"{col}_b"].to_numpy(float)
            rel = max(rel, float(np.nanmax(np.abs(x - y) / np.maximum(np.abs(x), 1e-12))))
        alarms = int((g["alarm_a"].astype(bool) != g["alarm_b"].astype(bool)).sum())
        da, db = g["detection_delay_a"].to_numpy(float), g["detection_delay_b"].to_numpy(float)
        delays = int(np.sum(~((da == db) | (np.isnan(da) & np.isnan(db)))))
        rows.append({"detector": det, "max rel. diff of maxima": rel, "alarms differing": alarms,
                     "delays differing": delays, "rows": len(g)})
    return pd.DataFrame(rows)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spec", default=str(HERE / "mc_1000.toml"))
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--backends", nargs="+", default=["compiled", "numpy"], choices=["compiled", "numpy"])
    ap.add_argument("--quick", action="store_true", help="a few seconds: the same spec at Ts = 1 s, 4 + 20 runs")
    args = ap.parse_args()
    base = read_spec_file(args.spec)
    if args.quick:
        base["sim"].update(Ts=1.0, n_runs=4, block_runs=4)
        base["calibration"].update(n_runs=20, target_far=0.05)
    _, cases = expand_cases(base)
    n_tasks = len(plan_tasks(cases))
    runs = sum(2 * c.n_eval + c.n_calibration for c in cases)
    name = "mc_1000 (quick)" if args.quick else Path(args.spec).name
    print(f"{name}: {len(cases)} case(s), {runs} simulated runs of {base['sim']['horizon']:g} s, {n_tasks} tasks, "
          f"--jobs {args.jobs}; {os.cpu_count()} cores")
    times, tables = {}, {}
    with tempfile.TemporaryDirectory() as tmp:
        for backend in args.backends:
            spec = copy.deepcopy(base)
            spec["sim"]["backend"] = backend
            out = Path(tmp) / backend
            t0 = time.perf_counter()
            res = run_study(spec, out, jobs=args.jobs, progress="none")
            times[backend] = time.perf_counter() - t0
            tables[backend] = {n: pd.read_csv(out / f"{n}.csv") for n in ("results", "summary")}
            print(f"  {backend:<9} {times[backend]:7.1f} s wall ({runs / times[backend]:.0f} runs/s), failed cases: "
                  f"{res.n_failed}")
    first = args.backends[0]
    for other in args.backends[1:]:
        print(f"\n{other} / {first} wall time: {times[other] / times[first]:.1f}x")
        print(compare(tables[first]["results"], tables[other]["results"]).to_string(index=False))
    s = tables[first]["summary"]
    cols = ["detector", "threshold", "far", "missed_rate", "delay_median", "auc", "auc_early"]
    print(f"\n{first} back end:")
    print(s[cols].to_string(index=False))
    for other in args.backends[1:]:
        print(f"\n{other} back end:")
        print(tables[other]["summary"][cols].to_string(index=False))


if __name__ == "__main__":
    main()
