"""Throughput of the batched engine against what a user would write instead, in CPU time.

The closed loop of scenario A (true plant, PI with nominal feedforward, robust
ZDA from 700 s to 1000 s, 1200 s horizon, Ts = 0.25 s, one RK4 step per
sample) simulated by:

* ``rzda_compare.simulate`` on its compiled back end (the default) and on its numpy
  back end, at several batch sizes, recording what a detection study reads (``y``, ``u_p``
  and the state);
* a compiled single-run loop: the same model written by hand for numba (plant, PI, attack,
  projection, recording the state, ``y`` and ``u_p``), one run at a time: the reference for
  one run;
* the same loop with the batch innermost (each phase of a sample a loop over the runs, which
  the compiler vectorises), recording run-major ``(B, N, k)`` as the engine does, and time-major
  ``(N, B, k)``: the reference for the cost of a run-step in a batch;
* the engine's loop alone (its component list compiled, batch innermost) and the plant's run-by-run
  loop kernel;
* a plain per-run Python loop of the same sampled-data model (controller, attack, one RK4
  step of the plant per sample), written with scalar ``math`` (the fastest peer without a
  compiler) and with the plant's numpy ``rhs`` (what a researcher writes first);
* python-control: the same loop as one discrete-time ``nlsys`` (its update is the sample:
  controller, attack, one RK4 step) run by ``input_output_response``, once per run;
* python-control ``input_output_response`` per sample on the continuous plant with the
  held input (one call per sample period), and the same with ``scipy.integrate.solve_ivp``;
* for context only, both tools on the loop approximated as one continuous ODE (continuous
  PI, no sampling): a different, smoother model that adaptive steps cross quickly.

The per-run peers cost the same for every run: they are timed on one run (on
``--peer-horizon`` seconds, scaled to the horizon for the per-sample tools) and
scaled to the batch, as stated in the output.  The headlines are the engine's
cost per run-step at the largest batch against the hand-written batch loop and
the fastest peer, and one run's ``simulate`` against the single-run loop.
Usage: ``python benchmarks/bench_engine.py [--batches 1 100 1000] [--quick]``.
"""

import argparse
import time

import control as ct
import numpy as np
from _hand_written import (  # the loops it is timed against, beside this file
    closed_loop_ode,
    compiled_batch_reference,
    compiled_reference,
    rk4_step,
    sampled_loop,
    scalar_loop,
)
from scipy.integrate import solve_ivp

import rzda_compare as rc
from rzda_compare import four_tank as ft
from rzda_compare.attacks import rk4_autonomous

HORIZON, TS = 1200.0, rc.DEFAULT_TS


def cpu(fn, repeat=1):
    """Best CPU time of ``repeat`` calls of ``fn()`` (this process; the engine runs in it)."""
    best = np.inf
    for _ in range(repeat):
        t0 = time.process_time()
        fn()
        best = min(best, time.process_time() - t0)
    return best


def time_engine(B, horizon=HORIZON, repeat=1, backend="compiled"):
    """The engine on ``B`` runs, recording what a detection study reads."""
    f, s0, plant, ctrl, attack = closed_loop_ode()
    return cpu(lambda: rc.simulate(plant, ctrl, rc.Constant(10.0), attack=attack, horizon=horizon, Ts=TS,
                                   n_runs=B, backend=backend, record=("y", "u_p")), repeat)


def time_layouts(B, horizon, repeat):
    """The engine's loop alone (the component list compiled by ``compile_loop``, batch innermost, no ``simulate``
    around it) and the plant's run-by-run loop kernel (``PlantKernels.closed_loop``), per run-step."""
    from rzda_compare.compiled import plant_kernels
    from rzda_compare.components import LoopContext, compile_loop
    from rzda_compare.engine.loop import default_components

    f, s0, plant, ctrl, attack = closed_loop_ode()
    kern = plant_kernels(plant)
    N = int(round(horizon / TS)) + 1
    r = np.full((N, 2), 10.0)
    t = np.arange(N) * TS
    attack.reset(rc.AttackSetup(model=ctrl.model, Ts=TS, n_runs=B))
    alpha = attack.open_loop_signal(t, r)
    x0, u0 = plant.steady_state(r[0])
    S0, C0 = np.tile(x0, (B, 1)), np.tile(ctrl.initial_state_at(u0, r[0], TS), (B, 1))
    ctx = LoopContext(plant=plant, t=t, Ts=TS, n_sub=1, seed=0, run_ids=np.arange(B), r=r)
    ahead = np.broadcast_to(alpha[:, None], (N, B, 2))

    def engine():
        loop = default_components(plant, ctrl, state=S0, c0=C0, Ts=TS, attack=attack, ahead=ahead)
        return compile_loop(loop, ctx, r, ["state", "y", "u_p"])

    args = (S0, C0, r, ctrl.u_ff_sequence(r), alpha, None, ctrl.law_kernel(TS), TS, TS, 1)
    out = {"batch": cpu(engine, max(repeat, 3)) / (B * N),
           "run": cpu(lambda: kern.closed_loop(*args, keep_uc=False), max(repeat, 3)) / (B * N)}
    a, b = engine(), kern.closed_loop(*args, keep_uc=False)
    out["equal"] = all(np.array_equal(a[k], x) for k, x in zip(("state", "y"), b[:2], strict=True)) and \
        np.array_equal(a["u_p"], b[3])
    return out


def time_scalar_loop(horizon, repeat):
    return cpu(lambda: scalar_loop(horizon), repeat)


def time_python_loop(horizon, repeat):
    """The plain per-run loop: the same sampled-data model, one RK4 step of the plant per sample."""
    plant = ft.four_tank(ft.TRUE)
    return cpu(lambda: sampled_loop(rk4_step(plant), horizon), repeat)


def time_nlsys_discrete(horizon, repeat):
    """python-control: the sampled loop as one discrete-time nlsys (update = one sample), one call per run."""
    f, s0, plant, ctrl, attack = closed_loop_ode()
    r = np.array([10.0, 10.0])
    nf = ctrl.model.normal_form()
    xs, zn = r, nf.z_star(r)
    kp, ki, uff = np.array(ctrl.kp), np.array(ctrl.ki), ctrl.u_ff(r)
    step = rk4_step(plant)

    def update(t, x, u, params):
        s, c, d = x[:4], x[4:6], x[6:8]
        e = r - s[2:]
        v = uff + kp * e + ki * c
        if 700.0 <= t < 1000.0:
            v = v + nf.du_star(d + zn, zn, xs)
            d = rk4_autonomous(lambda w: nf.H(w + zn, xs), d, TS, 1)
        return np.concatenate([step(s, np.clip(v, 0, 10)), c + TS * e, d])

    sys = ct.nlsys(update, None, states=8, inputs=0, outputs=8, dt=TS, name="loop")
    T = np.arange(0, horizon + TS / 2, TS)
    x0 = np.concatenate([s0[:6], 0.05 * nf.unstable_direction(r)])
    return cpu(lambda: ct.input_output_response(sys, T, 0, x0), repeat)


def time_iosys_zoh(horizon):
    plant = ft.four_tank(ft.TRUE)
    sys = ct.nlsys(lambda t, x, u, params: plant.rhs(np.asarray(x), np.asarray(u)), None, states=4, inputs=2,
                   outputs=4, name="plant")
    T = np.array([0.0, TS])

    def step(s, u):
        return ct.input_output_response(sys, T, np.column_stack([u, u]), s).states[:, -1]

    return cpu(lambda: sampled_loop(step, horizon))


def time_solve_ivp_zoh(horizon):
    plant = ft.four_tank(ft.TRUE)

    def step(s, u):
        return solve_ivp(lambda t, x: plant.rhs(x, u), (0.0, TS), s).y[:, -1]

    return cpu(lambda: sampled_loop(step, horizon))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batches", type=int, nargs="+", default=[1, 100, 1000])
    ap.add_argument("--horizons", type=float, nargs="+", default=[300.0, 1200.0, 4800.0],
                    help="horizons [s] of the scaling table (at the largest batch)")
    ap.add_argument("--repeat", type=int, default=3, help="best of this many")
    ap.add_argument("--peer-horizon", type=float, default=120.0,
                    help="seconds simulated by the per-sample peers (scaled to the horizon)")
    ap.add_argument("--quick", action="store_true", help="a few seconds: short horizon, small batches")
    a = ap.parse_args()
    horizon = HORIZON
    if a.quick:
        horizon, a.batches, a.repeat, a.peer_horizon, a.horizons = 100.0, [1, 10], 1, 10.0, [50.0, 100.0]
    scale = horizon / a.peer_horizon
    N = int(round(horizon / TS)) + 1
    reference = compiled_reference()
    t_ref = cpu(lambda: reference(horizon), max(a.repeat, 3))
    peers = {
        "compiled single-run loop (numba, hand-written)": t_ref,
        "plain Python loop (scalar math, RK4)": time_scalar_loop(horizon, a.repeat),
        "plain Python loop (numpy RK4)": time_python_loop(horizon, a.repeat),
        "python-control discrete nlsys (same RK4)": time_nlsys_discrete(horizon, a.repeat),
        "python-control input_output_response per sample": time_iosys_zoh(a.peer_horizon) * scale,
        "solve_ivp per sample": time_solve_ivp_zoh(a.peer_horizon) * scale,
    }
    cont_io = cpu(lambda: ct.input_output_response(
        ct.nlsys(lambda t, x, u, p: closed_loop_ode()[0](t, x), None, states=8, inputs=0, outputs=8),
        np.arange(0, horizon + TS / 2, TS), 0, closed_loop_ode()[1]))
    cont_ivp = cpu(lambda: solve_ivp(closed_loop_ode()[0], (0, horizon), closed_loop_ode()[1],
                                     t_eval=np.arange(0, horizon + TS / 2, TS)))
    f, s0, plant, ctrl, attack = closed_loop_ode()
    eng = rc.simulate(plant, ctrl, rc.Constant(10.0), attack=attack, horizon=horizon, Ts=TS).state[0, -1]
    loop = sampled_loop(rk4_step(ft.four_tank(ft.TRUE)), horizon)
    print(f"scenario A loop, {horizon:g} s at Ts = {TS:g} s ({N} samples), CPU time, best of {a.repeat}; "
          f"per-sample peers timed on {a.peer_horizon:g} s and scaled x{scale:g}")
    print(f"  same model: the final state differs from the engine's by {np.max(np.abs(reference(horizon) - eng)):.1e} "
          f"cm (compiled loop), {np.max(np.abs(loop - eng)):.1e} cm (numpy loop) and "
          f"{np.max(np.abs(scalar_loop(horizon) - eng)):.1e} cm (scalar loop, which does not clip an emptied tank)")
    print(f"\n{'one run of':<52}{'CPU [s]':>10}{'per run-step [ns]':>19}")
    for name, t in peers.items():
        print(f"  {name:<50}{t:>10.4f}{t / N * 1e9:>19.0f}")
    print(f"  for context, the loop as one continuous ODE: input_output_response {cont_io:.3f} s, solve_ivp "
          f"{cont_ivp:.3f} s per run")
    fastest = min((k for k in peers if not k.startswith("compiled")), key=peers.get)
    refs = {"run": compiled_batch_reference("run"), "time": compiled_batch_reference("time")}
    print(f"\n{'runs':>6}{'what':>32}{'CPU [s]':>10}{'per run [ms]':>14}{'per run-step [ns]':>19}"
          f"{'vs batch loop':>15}   {fastest} / engine")
    last = {}
    for B in a.batches:
        for lay, label in (("run", "hand-written batch, (B, N, k)"), ("time", "hand-written batch, (N, B, k)")):
            t_lay = cpu(lambda B=B, lay=lay: refs[lay](horizon, B), max(a.repeat, 3))
            last["batch " + lay] = t_lay / (B * N)
            if lay == "run":
                tb = t_lay
            print(f"{B:>6}{label:>32}{t_lay:>10.3f}{t_lay / B * 1e3:>14.2f}{t_lay / (B * N) * 1e9:>19.0f}"
                  f"{t_lay / tb:>14.2f}x")
        for backend in ("compiled", "numpy"):
            te = time_engine(B, horizon, a.repeat, backend)
            step = te / (B * N)
            last[backend] = step
            print(f"{B:>6}{'engine, ' + backend:>32}{te:>10.3f}{te / B * 1e3:>14.2f}{step * 1e9:>19.0f}"
                  f"{te / tb:>14.2f}x{peers[fastest] * B / te:>9.1f}x")
        if B == 1:
            te_one = time_engine(1, horizon, max(a.repeat, 3), "compiled")
    t_layout = time_layouts(a.batches[-1], horizon, a.repeat)
    print(f"\nthe engine's loop alone at {a.batches[-1]} runs, per run-step: its component list compiled, batch "
          f"innermost {t_layout['batch'] * 1e9:.0f} ns, the plant's run-by-run kernel {t_layout['run'] * 1e9:.0f} ns "
          f"({t_layout['run'] / t_layout['batch']:.1f}x); the same numbers bit for bit: {t_layout['equal']}")
    print(f"\nheadline at {a.batches[-1]} runs: the compiled engine costs {last['compiled'] / last['batch run']:.2f}x "
          f"the hand-written batch-innermost loop (numba) that records the same (B, N, k) arrays per run-step "
          f"({last['compiled'] / last['batch time']:.2f}x the one recording time-major (N, B, k), its natural layout), "
          f"and is "
          f"{peers[fastest] / (last['compiled'] * N):.0f}x faster than the fastest peer without a compiler "
          f"({fastest}); the numpy back end is {last['numpy'] / last['compiled']:.1f}x slower than the compiled one")
    if 1 in a.batches:
        print(f"headline for one run: simulate costs {te_one * 1e3:.2f} ms, the hand-written single-run loop "
              f"{t_ref * 1e3:.2f} ms: {(te_one - t_ref) * 1e3:.2f} ms more ({te_one / t_ref:.0f}x)")
    B = a.batches[-1]
    print(f"\nscaling with the horizon at {B} runs (compiled): per run-step [ns]")
    for hz in a.horizons:
        n = int(round(hz / TS)) + 1
        print(f"  {hz:>8g} s{time_engine(B, hz, a.repeat) / (B * n) * 1e9:>10.0f}")


if __name__ == "__main__":
    main()
