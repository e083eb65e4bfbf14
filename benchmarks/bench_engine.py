"""Throughput of the batched engine against what a user would write instead.

The closed loop of scenario A (true plant, PI with nominal feedforward, robust
ZDA from 700 s to 1000 s, 1200 s horizon) simulated three ways in one process:

* ``rzda_compare.simulate``: the batched sampled-data engine (Ts = 0.5 s, RK4, 2 sub-steps);
* python-control ``input_output_response`` on the same loop written as one
  continuous ``nlsys`` (plant, PI and attack generator), output every 0.5 s;
* a per-run ``scipy.integrate.solve_ivp`` loop on the same ODE (RK45, default tolerances).

The two per-run tools cost the same for every run, so they are timed on
``--per-run-samples`` runs and scaled to the batch size (stated as such in the output).
Usage: ``python benchmarks/bench_engine.py [--batches 1 100 1000]``.
"""

import argparse
import time

import control as ct
import numpy as np
from scipy.integrate import solve_ivp

import rzda_compare as rc

HORIZON, TS = 1200.0, 0.5


def closed_loop_ode():
    plant, nominal = rc.four_tank(rc.TRUE), rc.four_tank(rc.NOMINAL)
    ctrl = rc.paper_pi(nominal)
    attack = rc.RobustZDA(onset=700.0, end=1000.0, delta0=0.05, model=nominal)
    r = np.array([10.0, 10.0])
    d0, xs, zn = attack.start(r, 1)
    kp, ki = np.array(ctrl.kp), np.array(ctrl.ki)
    uff = ctrl.u_ff(r)

    def f(t, s):
        x, c, d = s[2:4], s[4:6], s[6:8]
        on = 700.0 <= t < 1000.0
        alpha = attack.alpha(d, xs, zn) if on else np.zeros(2)
        u = uff + kp * (r - x) + ki * c + alpha
        ds = plant.rhs(s[:4], u)
        dd = nominal.H(d + zn, xs) if on else np.zeros(2)
        return np.concatenate([ds, r - x, dd])

    z0, u0 = plant.steady_state(r)
    s0 = np.concatenate([z0, r, ctrl.integrator_for(u0, r), d0[0]])
    return f, s0, plant, ctrl, attack


def time_engine(B):
    f, s0, plant, ctrl, attack = closed_loop_ode()
    t0 = time.perf_counter()
    rc.simulate(plant, ctrl, rc.Constant(10.0), attack=attack, horizon=HORIZON, Ts=TS, n_runs=B)
    return time.perf_counter() - t0


def time_iosys(n):
    f, s0, *_ = closed_loop_ode()
    sys = ct.nlsys(lambda t, x, u, params: f(t, x), None, states=8, inputs=0, outputs=8, name="loop")
    T = np.arange(0, HORIZON + TS / 2, TS)
    t0 = time.perf_counter()
    for _ in range(n):
        ct.input_output_response(sys, T, 0, s0)
    return (time.perf_counter() - t0) / n


def time_solve_ivp(n):
    f, s0, *_ = closed_loop_ode()
    T = np.arange(0, HORIZON + TS / 2, TS)
    t0 = time.perf_counter()
    for _ in range(n):
        solve_ivp(f, (0, HORIZON), s0, t_eval=T)
    return (time.perf_counter() - t0) / n


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--batches", type=int, nargs="+", default=[1, 100, 1000])
    ap.add_argument("--per-run-samples", type=int, default=3)
    a = ap.parse_args()
    per_io = time_iosys(a.per_run_samples)
    per_ivp = time_solve_ivp(a.per_run_samples)
    print(f"per run: input_output_response {per_io:.3f} s, solve_ivp {per_ivp:.3f} s "
          f"(mean of {a.per_run_samples} runs; scaled linearly to the batch below)")
    print(f"{'runs':>6}{'engine [s]':>12}{'engine runs/s':>15}{'iosys runs/s':>14}{'ivp runs/s':>12}"
          f"{'x iosys':>10}{'x solve_ivp':>13}")
    for B in a.batches:
        te = time_engine(B)
        print(f"{B:>6}{te:>12.2f}{B / te:>15.1f}{1 / per_io:>14.2f}{1 / per_ivp:>12.2f}"
              f"{per_io * B / te:>10.1f}{per_ivp * B / te:>13.1f}")


if __name__ == "__main__":
    main()
