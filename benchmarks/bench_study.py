"""Wall time of a 1000-run Monte-Carlo study with ``--jobs 1`` and ``--jobs 2``, and the speed-up.

The study is ``benchmarks/mc_1000.toml``: scenario B conditions, all six
detector entries including the UKF, 1000 evaluation runs (each attack-free
and attacked) and 1000 calibration runs, in blocks of 100 runs.  Both runs
start from an empty output folder; the script checks that they write the
same tables, value for value.

Usage: ``python benchmarks/bench_study.py [--jobs 1 2] [--spec PATH] [--quick]``.
"""

import argparse
import os
import tempfile
import time
from pathlib import Path

import pandas as pd

from rzda_compare.spec import read_spec_file
from rzda_compare.study import expand_cases, plan_tasks, run_study

HERE = Path(__file__).resolve().parent


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spec", default=str(HERE / "mc_1000.toml"))
    ap.add_argument("--jobs", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--quick", action="store_true", help="a few seconds: the same spec at Ts = 1 s, 4 + 20 runs")
    args = ap.parse_args()
    spec = args.spec
    if args.quick:
        spec = read_spec_file(args.spec)
        spec["sim"].update(Ts=1.0, n_runs=4, block_runs=4)
        spec["calibration"].update(n_runs=20, target_far=0.05)
    args.spec = spec
    _, cases = expand_cases(args.spec)
    n_tasks = len(plan_tasks(cases))
    runs = sum(2 * c.n_eval + c.n_calibration for c in cases)
    name = spec if isinstance(spec, str) else "mc_1000 (quick)"
    print(f"{name}: {len(cases)} case(s), {runs} simulated runs, {n_tasks} tasks; {os.cpu_count()} cores")
    times, tables = {}, {}
    with tempfile.TemporaryDirectory() as tmp:
        for j in args.jobs:
            out = Path(tmp) / f"jobs{j}"
            t0 = time.perf_counter()
            res = run_study(args.spec, out, jobs=j, progress="none")
            times[j] = time.perf_counter() - t0
            tables[j] = {n: pd.read_csv(out / f"{n}.csv") for n in ("results", "summary")}
            print(f"--jobs {j}: {times[j]:.1f} s ({runs / times[j]:.1f} runs/s), failed cases: {res.n_failed}")
    base = args.jobs[0]
    for j in args.jobs[1:]:
        for name in tables[base]:
            pd.testing.assert_frame_equal(tables[base][name], tables[j][name], check_exact=True)
        print(f"speed-up of --jobs {j} over --jobs {base}: {times[base] / times[j]:.2f}x (tables identical)")
    s = tables[args.jobs[-1]]["summary"]
    cols = ["detector", "threshold", "far", "missed_rate", "delay_median", "auc", "auc_early"]
    print(s[cols].to_string(index=False))


if __name__ == "__main__":
    main()
