"""Throughput of the batched engine against what a user would write instead.

The closed loop of scenario A (true plant, PI with nominal feedforward, robust
ZDA from 700 s to 1000 s, 1200 s horizon) simulated three ways in one process:

* ``rzda_compare.simulate``: the batched sampled-data engine (default Ts = 0.25 s, one RK4 step per sample);
* python-control ``input_output_response`` on the same sampled-data loop: one call per
  sample period for the plant with the held input (there is no mixed continuous/discrete
  simulation in python-control), controller and attack updated in Python between calls;
* the same with ``scipy.integrate.solve_ivp`` (RK45, default tolerances) per sample period;
* for context only, both tools on the loop approximated as one continuous ODE (continuous
  PI, no sampling): a different, smoother model that adaptive steps cross in a few hundred steps.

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
from rzda_compare import four_tank as ft
from rzda_compare.attacks import rk4_autonomous

HORIZON, TS = 1200.0, rc.DEFAULT_TS


def closed_loop_ode():
    plant, nominal = ft.four_tank(ft.TRUE), ft.four_tank(ft.NOMINAL)
    ctrl = ft.paper_pi(nominal)
    attack = rc.RobustZDA(onset=700.0, end=1000.0, delta0=0.05)
    r = np.array([10.0, 10.0])
    nf = nominal.normal_form()  # the attack's maps, written out for the per-run reference loops
    xs, zn = r, nf.z_star(r)
    d0 = (0.05 * nf.unstable_direction(r))[None]
    kp, ki = np.array(ctrl.kp), np.array(ctrl.ki)
    uff = ctrl.u_ff(r)

    def f(t, s):
        x, c, d = s[2:4], s[4:6], s[6:8]
        on = 700.0 <= t < 1000.0
        alpha = nf.du_star(d + zn, zn, xs) if on else np.zeros(2)
        u = uff + kp * (r - x) + ki * c + alpha
        ds = plant.rhs(s[:4], u)
        dd = nominal.H(d + zn, xs) if on else np.zeros(2)
        return np.concatenate([ds, r - x, dd])

    z0, u0 = plant.zero_steady_state(r)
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


def sampled_loop(step):
    """The sampled-data loop (ZOH at TS) with ``step(s, u) -> s`` integrating the plant over one sample."""
    f, s0, plant, ctrl, attack = closed_loop_ode()
    r = np.array([10.0, 10.0])
    nf = ctrl.model.normal_form()
    xs, zn = r, nf.z_star(r)
    d = 0.05 * nf.unstable_direction(r)
    kp, ki, uff = np.array(ctrl.kp), np.array(ctrl.ki), ctrl.u_ff(r)
    s, c = s0[:4].copy(), s0[4:6].copy()
    for k in range(int(round(HORIZON / TS)) + 1):
        t = k * TS
        e = r - s[2:]
        u = uff + kp * e + ki * c
        c = c + TS * e
        if 700.0 <= t < 1000.0:
            u = u + nf.du_star(d + zn, zn, xs)
            d = rk4_autonomous(lambda v: nf.H(v + zn, xs), d, TS, 1)
        s = step(s, np.clip(u, 0, 10))
    return s


def time_iosys_zoh(n):
    plant = ft.four_tank(ft.TRUE)
    sys = ct.nlsys(lambda t, x, u, params: plant.rhs(np.asarray(x), np.asarray(u)), None, states=4, inputs=2,
                   outputs=4, name="plant")
    T = np.array([0.0, TS])

    def step(s, u):
        return ct.input_output_response(sys, T, np.column_stack([u, u]), s).states[:, -1]

    t0 = time.perf_counter()
    for _ in range(n):
        sampled_loop(step)
    return (time.perf_counter() - t0) / n


def time_solve_ivp_zoh(n):
    plant = ft.four_tank(ft.TRUE)

    def step(s, u):
        return solve_ivp(lambda t, x: plant.rhs(x, u), (0.0, TS), s).y[:, -1]

    t0 = time.perf_counter()
    for _ in range(n):
        sampled_loop(step)
    return (time.perf_counter() - t0) / n


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--batches", type=int, nargs="+", default=[1, 100, 1000])
    ap.add_argument("--per-run-samples", type=int, default=3)
    a = ap.parse_args()
    per_io = time_iosys_zoh(1)
    per_ivp = time_solve_ivp_zoh(1)
    cont_io = time_iosys(a.per_run_samples)
    cont_ivp = time_solve_ivp(a.per_run_samples)
    print("same sampled-data loop (ZOH at Ts, plant integrated over each sample), per run: "
          f"input_output_response {per_io:.2f} s, solve_ivp {per_ivp:.2f} s (1 run each, scaled linearly below)")
    print("for context, the loop approximated as one continuous ODE (continuous PI, default tolerances), per run: "
          f"input_output_response {cont_io:.3f} s, solve_ivp {cont_ivp:.3f} s (mean of {a.per_run_samples})")
    print(f"{'runs':>6}{'engine [s]':>12}{'engine runs/s':>15}{'iosys runs/s':>14}{'ivp runs/s':>12}"
          f"{'x iosys':>10}{'x solve_ivp':>13}")
    for B in a.batches:
        te = time_engine(B)
        print(f"{B:>6}{te:>12.2f}{B / te:>15.1f}{1 / per_io:>14.2f}{1 / per_ivp:>12.2f}"
              f"{per_io * B / te:>10.1f}{per_ivp * B / te:>13.1f}")


if __name__ == "__main__":
    main()
