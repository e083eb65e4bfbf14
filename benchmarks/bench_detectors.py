"""Residual computation CPU time per detector: one 1200 s trace and a batch of 100, on both back ends.

The traces are those of scenario A (true plant, robust ZDA 700-1000 s) with
0.1 cm measurement noise, simulated once; each detector is then reset and
``run`` on the stored ``(u_p, y)`` (4801 samples per run at Ts = 0.25 s), with
``DetectorSetup.backend`` ``"compiled"`` (the default) and ``"numpy"`` (the
reference path); the last column is their ratio for the batch.

Reference points a user would reach for instead, in the same run:

* ``ukf[filterpy]``: one ``filterpy.kalman.UnscentedKalmanFilter`` per run
  (the ``backend="filterpy"`` path of the same detector, numerically equal
  to the batched one).  It costs the same for every run, so the batch of
  100 is timed on ``--per-run-samples`` runs and scaled linearly (marked ``*``).
* ``luenberger[ct.forced_response]``: the same observer as a python-control
  ``StateSpace`` simulated with ``control.forced_response``, one call per run.

Usage: ``python benchmarks/bench_detectors.py [--batch 100] [--repeat 3] [--quick]``.
"""

import argparse
import time

import control as ct
import numpy as np

import rzda_compare as rc
from rzda_compare import four_tank as ft
from rzda_compare.detector import measure_signals
from rzda_compare.registry import available_detectors, make_detector

HORIZON = 1200.0


def traces(B, horizon=HORIZON):
    nominal = ft.four_tank(ft.NOMINAL)
    ctrl = ft.paper_pi(nominal)
    ref = rc.Constant(10.0)
    tr = rc.simulate(ft.four_tank(ft.TRUE), ctrl, ref, horizon=horizon, attack=rc.RobustZDA(),
                     noise=rc.MeasurementNoise(std=0.1), n_runs=B)
    quiet = rc.simulate(ft.four_tank(ft.TRUE), ctrl, ref, horizon=horizon, noise=rc.MeasurementNoise(std=0.1),
                        run_ids=[B])  # an attack-free commissioning record, for detectors that learn from data
    setup = rc.DetectorSetup(model=nominal, controller=ctrl, x_design=(10.0, 10.0), reference=ref,
                             commissioning={"t": quiet.t, "u_p": quiet.u_p[0], "y": quiet.y[0]})
    return tr, setup


def inputs_for(det, tr, setup, runs):
    """``(setup, u_p, y)`` for a detector: ``y`` carries the extra signals it measures (their noise included)."""
    extra = det.extra_measurements(setup.model)
    u, y = tr.u_p[:runs], tr.y[:runs]
    if extra:
        signals = {k: v[:runs] for k, v in tr.signals.items()}
        y = np.concatenate([y, measure_signals(signals, extra, 0, tr.run_ids[:runs])], axis=-1)
        setup = setup.replace(measured=tuple(n for n, _ in extra))
    return setup, u, y


def time_detector(det, setup, u, y, repeat, backend="compiled"):
    """Best CPU time of reset + run (the compiled kernels are built, or loaded from the cache, beforehand)."""
    det.clone().reset(setup.replace(n_runs=u.shape[0], backend=backend)).run(u[:, :3], y[:, :3])
    best = np.inf
    for _ in range(repeat):
        d = det.clone()
        t0 = time.process_time()
        d.reset(setup.replace(n_runs=u.shape[0], backend=backend))
        d.run(u, y)
        best = min(best, time.process_time() - t0)
    return best


def time_forced_response(setup, u, y, repeat):
    """The Luenberger observer as a python-control system, one forced_response call per run."""
    d = make_detector("luenberger").reset(setup.replace(n_runs=1))
    # observer: s+ = (A - L C) s + [B, L] [u - u*; y - x*],  innovation = -C s + (y - x*)
    obs = ct.ss(d.A_ - d.L_ @ d.C_, np.hstack([d.B_, d.L_]), -d.C_, np.hstack([np.zeros((2, 2)), np.eye(2)]),
                setup.Ts)
    best = np.inf
    for _ in range(repeat):
        t0 = time.process_time()
        out = []
        for b in range(u.shape[0]):
            U = np.vstack([(u[b] - d.u_eq_).T, (y[b] - d.s_eq_[2:]).T])
            s0 = ft.four_tank(ft.NOMINAL).equilibrium(y[b, 0]) - d.s_eq_
            out.append(ct.forced_response(obs, U=U, X0=s0).outputs.T)
        best = min(best, time.process_time() - t0)
    same = d.clone().reset(setup.replace(n_runs=u.shape[0])).run(u, y)
    return best, float(np.max(np.abs(np.stack(out) - same)))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=100)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--per-run-samples", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="a few seconds: 100 s traces, a batch of 4, once")
    args = ap.parse_args()
    horizon = HORIZON
    if args.quick:
        horizon, args.batch, args.repeat, args.per_run_samples = 100.0, 4, 1, 1
    tr, setup = traces(args.batch, horizon)
    u, y = tr.u_p, tr.y
    rows = []
    for name in available_detectors():
        det = make_detector(name)
        s1, u1, y1 = inputs_for(det, tr, setup, 1)
        sb, ub, yb = inputs_for(det, tr, setup, args.batch)
        rows.append((name, time_detector(det, s1, u1, y1, args.repeat), time_detector(det, sb, ub, yb, args.repeat),
                     "", time_detector(det, sb, ub, yb, args.repeat, backend="numpy")))
    n = args.per_run_samples
    fp = make_detector("ukf", backend="filterpy")
    one = time_detector(fp, setup, u[:1], y[:1], 1)
    some = time_detector(fp, setup, u[:n], y[:n], 1)
    rows.append(("ukf[filterpy]", one, some * args.batch / n, "*", None))
    t_fr1, _ = time_forced_response(setup, u[:1], y[:1], args.repeat)
    t_frb, err = time_forced_response(setup, u, y, 1)
    rows.append(("luenberger[ct.forced_response]", t_fr1, t_frb, "", None))
    N = u.shape[1]
    print(f"residuals of {N} samples ({horizon:g} s at Ts = {setup.Ts:g} s); CPU time, best of {args.repeat}")
    print(f"{'detector':<32}{'1 run [s]':>11}{f'{args.batch} runs [s]':>14}{'per run-sample [us]':>21}"
          f"{'numpy back end':>16}")
    for name, t1, tb, mark, tn in rows:
        vs = f"{tn / tb:>15.1f}x" if tn is not None else ""
        print(f"{name:<32}{t1:>11.3f}{tb:>13.2f}{mark:1}{tb / (args.batch * N) * 1e6:>21.2f}{vs}")
    print("(numpy back end: its time for the batch over the compiled one's)")
    by = {r[0]: r for r in rows}
    ukf, fast = by["ukf"], min((r for r in rows if "[" not in r[0]), key=lambda r: r[2])
    print(f"\nukf (batched) vs {fast[0]}: {ukf[2] / fast[2]:.1f}x slower for {args.batch} runs")
    print(f"ukf (batched) vs ukf[filterpy]: {by['ukf[filterpy]'][2] / ukf[2]:.0f}x faster for {args.batch} runs, "
          f"{by['ukf[filterpy]'][1] / ukf[1]:.1f}x for 1 run")
    lu, lf = by["luenberger"], by["luenberger[ct.forced_response]"]
    print(f"luenberger vs ct.forced_response: {lf[2] / lu[2]:.0f}x faster for {args.batch} runs, "
          f"{lf[1] / lu[1]:.1f}x for 1 run (same residuals to {err:.1e} cm)")
    if n < args.batch:
        print(f"* timed on {n} runs and scaled linearly to {args.batch}")


if __name__ == "__main__":
    main()
