"""Engine: against solve_ivp at tight tolerance, batch = singles, noise scaling."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import rzda_compare as rc
from rzda_compare import four_tank as ft
from rzda_compare.detectors.nominal_residual import NominalResidual


def _reference_loop(plant, ctrl, attack, r_level, Ts, horizon):
    """The same sampled-data loop written independently: four tank balances, solve_ivp between samples."""
    nominal = ctrl.model
    r = np.array([r_level, r_level])
    z0, u0 = plant.zero_steady_state(r)
    h = plant.to_levels(np.r_[z0, r])
    c = ctrl.integrator_for(u0, r)
    xs = r.copy()
    zn, _ = nominal.zero_steady_state(xs)
    delta = None
    N = int(round(horizon / Ts)) + 1
    out = np.zeros((N, 4))
    for k in range(N):
        t = k * Ts
        out[k] = h
        y = h[:2]
        e = r - y
        u_c = ctrl.u_ff(r) + np.array(ctrl.kp) * e + np.array(ctrl.ki) * c
        c = c + Ts * e
        alpha = np.zeros(2)
        if attack.onset <= t < attack.end:
            if delta is None:
                delta = 0.05 * nominal.normal_form().unstable_direction(xs)
            alpha = -(nominal.F(delta + zn, xs) - nominal.F(zn, xs)) / nominal.g_diag
            sol = solve_ivp(lambda _t, d: nominal.H(d + zn, xs), (0, Ts), delta, rtol=1e-11, atol=1e-12)
            delta = sol.y[:, -1]
        u = np.clip(u_c + alpha, 0, 10)
        sol = solve_ivp(lambda _t, hh, u=u: plant.rhs_levels(np.maximum(hh, 0), u), (0, Ts), h,
                        method="LSODA", rtol=1e-9, atol=1e-11)
        h = np.maximum(sol.y[:, -1], 0.0)
    return out


@pytest.mark.slow
def test_engine_matches_solve_ivp_on_scenario_a():
    plant = ft.four_tank(ft.TRUE)
    ctrl = ft.paper_pi()
    attack = rc.RobustZDA(onset=700.0, end=1000.0, delta0=0.05)
    Ts = 0.5
    # until tank 3 runs dry (the sqrt is not Lipschitz at an empty tank)
    tr = rc.simulate(plant, ctrl, rc.Constant(10.0), attack=attack, Ts=Ts, horizon=900.0)
    ref = _reference_loop(plant, ctrl, attack, 10.0, Ts, 900.0)
    err = np.abs(ft.levels(tr)[0] - ref).max()
    assert err < 1e-3, err
    # and the attack did move the upper tanks by centimetres in that time
    assert np.abs(ref[-1, 2:] - ref[0, 2:]).max() > 2.0


def test_batch_equals_single_runs():
    plant = ft.four_tank(ft.TRUE)
    ctrl = ft.paper_pi()
    kw = dict(attack=rc.RobustZDA(), noise=rc.MeasurementNoise(std=0.05), Ts=1.0, horizon=800.0, seed=7,
              alarm=rc.AlarmRule(window=(400, 700), n_sigma=5, floor=0.05))
    batch = rc.simulate(plant, ctrl, rc.Constant(10.0), n_runs=3, detector=NominalResidual(),
                        mitigator=rc.NNRecovery(), **kw)
    for i in range(3):
        one = rc.simulate(plant, ctrl, rc.Constant(10.0), run_ids=[i], detector=NominalResidual(),
                          mitigator=rc.NNRecovery(), **kw)
        for name in ("y", "state", "u_p", "residual", "z_r"):
            np.testing.assert_allclose(getattr(batch, name)[i], getattr(one, name)[0], rtol=1e-11, atol=1e-11,
                                       err_msg=name)
    # different runs see different noise
    assert not np.allclose(batch.y[0], batch.y[1])


def test_loop_at_rest_stays_at_rest():
    plant = ft.four_tank(ft.TRUE)
    tr = rc.simulate(plant, ft.paper_pi(), rc.Constant(10.0), horizon=600.0)
    assert np.abs(ft.levels(tr)[0] - ft.levels(tr)[0, :1]).max() < 1e-9


def test_noise_power_is_a_spectral_density():
    noise = rc.MeasurementNoise(power=0.01, ts=0.1)
    assert noise.sigma == pytest.approx(np.sqrt(0.1))
    t = np.arange(0, 2000, 0.5)
    n = noise.sample(t, seed=0, run_ids=[0], n_out=2)
    assert n[0].std() == pytest.approx(np.sqrt(0.1), rel=0.05)
    with pytest.raises(ValueError, match="noise_ts must be > 0"):
        rc.MeasurementNoise(power=0.01)


def test_noise_held_over_its_sample_time_is_independent_of_Ts():
    noise = rc.MeasurementNoise(std=0.1, ts=1.0)
    a = noise.sample(np.arange(0, 10, 0.5), seed=3, run_ids=[0], n_out=2)
    b = noise.sample(np.arange(0, 10, 0.25), seed=3, run_ids=[0], n_out=2)
    np.testing.assert_array_equal(a[0], b[0][::2])


def test_trace_to_pandas_and_save(tmp_path):
    tr = rc.simulate(ft.four_tank(), ft.paper_pi(), rc.Constant(10.0), horizon=10.0, Ts=1.0, n_runs=2)
    df = tr.to_pandas()
    assert len(df) == 2 * 11
    assert {"t", "run", "r_h1", "y_h2", "h3", "z1", "u_p_u2", "alpha_u1", "z_r_u1", "residual1"} <= set(df.columns)
    tr.save(tmp_path / "t.npz")
    back = rc.Trace.load(tmp_path / "t.npz")
    np.testing.assert_array_equal(ft.levels(back), ft.levels(tr))
    assert back.names == tr.names and back.units["h3"] == "cm"
    assert back.info["Ts"] == 1.0 and back.info["seed"] == 0  # info survives the round trip
    assert "2 run(s) x 11 samples" in repr(tr)  # not every array


@pytest.mark.parametrize("kw, msg", [({"Ts": -0.5}, "Ts must be"), ({"n_sub": 0}, "n_sub must be"),
                                     ({"horizon": 0.0}, "horizon must be")])
def test_bad_simulation_arguments(kw, msg):
    with pytest.raises(ValueError, match=msg):
        rc.simulate(ft.four_tank(), ft.paper_pi(), rc.Constant(10.0), **kw)


class _SensorBias(rc.Attack):
    """A constant bias on the measured outputs from the onset (a sensor-channel attack, for the engine's tests)."""

    writes = ("sensors",)
    parameters = {"onset": rc.Param(10.0, "start", unit="s"), "end": rc.Param(1e9, "end", unit="s"),
                  "size": rc.Param(0.5, "bias", unit="output units"),
                  "x_star": rc.Param(None, "unused", nullable=True, type="numbers")}

    def _reset(self, setup, rng):
        self.m_ = setup.model.n_inputs

    def _start(self, x_star, y):
        pass

    def _alpha(self, y):
        return np.zeros((self.setup_.n_runs, self.m_))

    def _advance(self, y, u_p):
        pass

    def _beta(self, t, r, y):
        return np.full_like(y, self.size)


@pytest.mark.parametrize("backend", ["numpy", "compiled"])
def test_a_sensor_attack_changes_what_the_controller_sees_and_not_the_recorded_true_output(backend):
    model = ft.four_tank(ft.NOMINAL)
    ctrl = ft.paper_pi(model)
    tr = rc.simulate(model, ctrl, rc.Constant(10.0), horizon=3000.0, attack=_SensorBias(onset=100.0, size=0.5),
                     backend=backend)
    before, late = tr.t < 100.0, tr.t > 2900.0
    assert np.all(tr.beta[:, before] == 0.0) and np.all(tr.beta[:, tr.t >= 100.0] == 0.5)
    # the controller holds what it sees at the reference, so the true output settles 0.5 cm below it
    assert np.abs(tr.y[0, late] - 10.0).max() < 0.05
    assert np.abs(tr.x[0, late] - 9.5).max() < 0.05
    # what the sensors measured is the true output (no noise here): y minus the injection
    assert np.allclose(tr.y - tr.beta, tr.x, atol=1e-12)


def test_the_sensor_injection_is_saved_and_loaded_with_the_trace(tmp_path):
    model = ft.four_tank(ft.NOMINAL)
    tr = rc.simulate(model, ft.paper_pi(model), rc.Constant(10.0), horizon=50.0, attack=_SensorBias(onset=10.0))
    tr.save(tmp_path / "t.npz")
    back = rc.Trace.load(tmp_path / "t.npz")
    assert np.array_equal(back.beta, tr.beta) and back.beta[0, -1, 0] == 0.5


def test_noise_drawn_time_major_is_the_same_values():
    noise = rc.MeasurementNoise(power=0.01, ts=0.1)
    t = np.arange(401) * 0.25
    a = noise.sample(t, 5, [0, 3, 7], 2)
    np.testing.assert_array_equal(noise.sample(t, 5, [0, 3, 7], 2, time_major=True), a.swapaxes(0, 1))


def test_signals_and_events_are_computed_when_read_and_pickle_as_dicts():
    import pickle

    tr = rc.simulate(ft.four_tank(ft.TRUE), ft.paper_pi(ft.four_tank(ft.NOMINAL)), rc.Constant(10.0), horizon=50.0,
                     n_runs=2)
    assert tr.signals._value is None and tr.events._value is None  # nothing computed yet
    np.testing.assert_array_equal(tr.signals["h3"], tr.state[..., 0] + tr.state[..., 3] * ft.four_tank(ft.TRUE).T2)
    assert set(tr.events) >= {"emptied_time"} and len(tr.signals) == 4
    back = pickle.loads(pickle.dumps(tr))
    assert type(back.signals) is dict and back.signals.keys() == tr.signals.keys()


def test_the_feedforward_of_a_reference_is_computed_once_per_held_stretch_and_equals_every_row():
    ctrl = ft.paper_pi(ft.four_tank(ft.NOMINAL))
    r = np.repeat([[10.0, 10.0], [8.0, 9.0], [10.0, 10.0], [5.0, 5.0]], [3, 1, 4, 2], axis=0)
    np.testing.assert_array_equal(ctrl.u_ff_sequence(r), np.stack([ctrl.u_ff(row) for row in r]))
    assert ctrl.u_ff_sequence(np.zeros((0, 2))).shape == (0, 2)
