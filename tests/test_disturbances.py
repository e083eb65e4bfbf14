"""Disturbances: the engine against independent forms (solve_ivp on the tank balances, equivalent parameter changes)."""

import dataclasses

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import rzda_compare as rc
from rzda_compare import four_tank as ft
from rzda_compare.base import ParamError
from rzda_compare.disturbances import (
    ActuatorDrift,
    DisturbanceSetup,
    ParameterChange,
    ProcessDisturbance,
    SensorDrift,
    profile,
)
from rzda_compare.spec import SpecError, load_study
from rzda_compare.van_de_vusse import van_de_vusse, vdv_pi


def _loop():
    return ft.four_tank(ft.TRUE), ft.paper_pi()


def test_an_inflow_into_tank_3_matches_solve_ivp_on_the_four_tank_balances():
    plant, ctrl = _loop()
    Ts, horizon, q3, start = 0.5, 300.0, 1.5, 100.0
    tr = rc.simulate(plant, ctrl, rc.Constant(10.0), Ts=Ts, n_sub=20, horizon=horizon,
                     disturbances=[ProcessDisturbance(channel="q3", size=q3, start=start)])
    # the same loop written independently: tank balances with q3 / A_L added to tank 3, solve_ivp between samples
    r = np.array([10.0, 10.0])
    x0, u0 = plant.steady_state(r)
    h = plant.to_levels(x0)
    c = ctrl.integrator_for(u0, r)
    N = int(round(horizon / Ts)) + 1
    out = np.zeros((N, 4))
    for k in range(N):
        out[k] = h
        e = r - h[:2]
        u = np.clip(ctrl.u_ff(r) + np.array(ctrl.kp) * e + np.array(ctrl.ki) * c, 0, 10)
        c = c + Ts * e
        q = np.array([0, 0, q3 / plant.params.A_L, 0]) if k * Ts >= start else np.zeros(4)
        sol = solve_ivp(lambda _t, hh, u=u, q=q: plant.rhs_levels(hh, u) + q, (0, Ts), h, method="LSODA",
                        rtol=1e-10, atol=1e-12)
        h = sol.y[:, -1]
    got = np.stack([tr.signals[f"h{i}"][0] for i in range(1, 5)], axis=-1)
    assert np.abs(got - out).max() < 1e-6
    # and the inflow did move tank 3 by more than a centimetre
    assert out[-1, 2] - out[0, 2] > 1.0


def test_a_feed_concentration_step_is_the_plant_with_that_feed_concentration():
    plant = van_de_vusse()
    ctrl = vdv_pi(plant)
    y0 = float(plant.setpoints.get(next(iter(plant.presets)), [0.9])[0]) if plant.setpoints else 0.9
    ref = rc.Constant([y0])
    dc = 0.3
    a = rc.simulate(plant, ctrl, ref, horizon=600.0, disturbances=[ProcessDisturbance(channel="cA0", size=dc,
                                                                                       start=0.0)])
    b = rc.simulate(plant, ctrl, ref, horizon=600.0,
                    disturbances=[ParameterChange(at=0.0, params={"cA0": plant.params.cA0 + dc})])
    assert np.abs(a.state - b.state).max() < 1e-12
    assert np.abs(a.state[0, -1] - a.state[0, 0]).max() > 1e-3


def test_an_actuator_gain_step_is_the_plant_with_scaled_pump_gains():
    plant, ctrl = _loop()
    d = -0.04
    a = rc.simulate(plant, ctrl, rc.Constant(10.0), horizon=400.0,
                    disturbances=[ActuatorDrift(shape="step", size=d, start=100.0, stop=None)])
    p = plant.params
    b = rc.simulate(plant, ctrl, rc.Constant(10.0), horizon=400.0,
                    disturbances=[ParameterChange(at=100.0, params={"k1": p.k1 * (1 + d), "k2": p.k2 * (1 + d)})])
    assert np.abs(a.state - b.state).max() < 1e-9
    # u_p is recorded as commanded: the loop raises it to make up for the weaker pumps
    assert (a.u_p[0, -1] > a.u_p[0, 0]).all()


def test_a_valve_change_keeps_the_levels_continuous_and_records_the_original_coordinates():
    plant, ctrl = _loop()
    tr = rc.simulate(plant, ctrl, rc.Constant(10.0), horizon=6000.0, Ts=1.0,
                     disturbances=[ParameterChange(at=100.0, params={"sigma1": 0.38})])
    k = 100
    levels = np.stack([tr.signals[f"h{i}"][0] for i in range(1, 5)], axis=-1)
    assert np.abs(levels[k] - levels[k - 1]).max() < 0.05  # one sample of flow, no jump
    changed = dataclasses.replace(plant.params, sigma1=0.38)
    assert np.allclose(plant.to_levels(tr.state[0, -1]), levels[-1])
    # after the change the plant settles where the changed plant holds h1 = h2 = 10
    x_star, _ = ft.four_tank(changed).steady_state(np.array([10.0, 10.0]))
    assert np.abs(levels[-1] - ft.four_tank(changed).to_levels(x_star)).max() < 0.05


def test_random_walk_runs_are_the_same_alone_or_in_a_batch_and_differ_between_runs():
    plant, ctrl = _loop()
    dist = ProcessDisturbance(channel="q1", shape="random_walk", size=0.05, start=50.0)
    both = rc.simulate(plant, ctrl, rc.Constant(10.0), horizon=200.0, n_runs=2, seed=4, disturbances=[dist])
    one = rc.simulate(plant, ctrl, rc.Constant(10.0), horizon=200.0, run_ids=[1], seed=4, disturbances=[dist])
    assert np.array_equal(both.state[1], one.state[0])
    assert np.abs(both.state[0] - both.state[1]).max() > 1e-3


def test_profiles_step_ramp_and_walk():
    t = np.arange(0, 10.0, 0.5)
    rngs = [np.random.default_rng(0)]
    assert np.array_equal(profile(t, "step", 2.0, 2.0, 4.0, rngs, 1)[0], np.where((t >= 2) & (t < 4), 2.0, 0.0))
    ramp = profile(t, "ramp", 3.0, 2.0, 8.0, rngs, 1)[0]
    assert np.allclose(ramp, 3.0 * np.clip((t - 2) / 6, 0, 1))
    walk = profile(t, "random_walk", 1.0, 2.0, 6.0, [np.random.default_rng(1)], 1)[0]
    assert np.all(walk[t < 2] == 0) and np.all(walk[t >= 6] == walk[np.searchsorted(t, 6.0) - 1])


@pytest.mark.parametrize("backend", ["compiled", "numpy"])
def test_a_drifting_sensor_moves_the_reading_not_the_plant_until_the_loop_answers(backend):
    """The reading of h1 jumps by 1 cm at 100 s; the controller then takes the true h1 down, so that the reading
    returns to the set-point; before the controller answers the true level has not moved."""
    plant, ctrl = _loop()
    drift = SensorDrift(output="h1", size=1.0, shape="step", start=100.0)
    a = rc.simulate(plant, ctrl, rc.Constant(10.0), horizon=2000.0, disturbances=[drift], backend=backend)
    k = int(np.searchsorted(a.t, 100.0))
    assert a.y[0, k, 0] - a.signals["h1"][0, k] == pytest.approx(1.0, abs=1e-9)  # the reading, not the tank
    assert a.signals["h1"][0, k] == pytest.approx(a.signals["h1"][0, k - 1], abs=1e-6)
    assert a.y[0, -1, 0] == pytest.approx(10.0, abs=0.05) and a.signals["h1"][0, -1] == pytest.approx(9.0, abs=0.05)
    with pytest.raises(ParamError, match="no measured output 'h9'.*h1, h2"):
        SensorDrift(output="h9").check_plant(plant)


def test_a_disturbance_refuses_a_channel_or_parameter_the_plant_does_not_have():
    plant = ft.four_tank(ft.TRUE)
    with pytest.raises(ParamError, match="no disturbance input or state 'q9'.*q1, q2, q3, q4"):
        ProcessDisturbance(channel="q9").reset(DisturbanceSetup(plant=plant, t=np.arange(3.0), run_ids=(0,)))
    with pytest.raises(ParamError, match="params.sigma9: unknown parameter"):
        ParameterChange(params={"sigma9": 0.3}).check_plant(plant)
    with pytest.raises(ParamError, match="stop: is required"):
        ProcessDisturbance.validate_params({"channel": "q1", "start": 800.0, "shape": "ramp"}, "d")


def _spec(**extra):
    return {"name": "d", "plant": {"kind": "four_tank"}, "attack": {"kind": "robust_zda"},
            "reference": {"level": 10.0}, "detectors": [{"kind": "nominal_residual"}],
            "calibration": {"n_runs": 100}, **extra}


@pytest.mark.parametrize("entry, msg", [
    ({"kind": "process", "params": {"channel": "q7", "start": 800.0}},
     "disturbances[0].params.channel: FourTank has no"),
    ({"kind": "process", "params": {"channel": "q1", "start": 800.0}, "during": "sometimes"},
     "disturbances[0].during: must be one of"),
    ({"kind": "process", "params": {"start": 800.0}}, "disturbances[0].params.channel: is required"),
    ({"kind": "process", "params": {"channel": "q1"}}, "disturbances[0].params.start: is required"),
    ({"kind": "parameter_change", "params": {"at": 800.0, "params": {"A_L": -3.0}}}, "disturbances[0].params"),
    ({"kind": "actuator_drift", "params": {"input": "u3", "start": 800.0, "stop": 1100.0}},
     "disturbances[0].params.input: FourTank has no input"),
    ({"kind": "process", "params": {"channel": "q1", "shape": "ramp", "start": 900.0, "stop": 800.0}},
     "disturbances[0].params.stop: must be > start"),
])
def test_spec_refuses_bad_disturbances_naming_the_field(entry, msg):
    with pytest.raises(SpecError) as err:
        load_study(_spec(disturbances=[entry]))
    assert msg in str(err.value)


def test_a_disturbance_size_and_the_calibration_policy_are_swept():
    spec = _spec(disturbances=[{"kind": "process", "params": {"channel": "q3", "size": [0.0, 1.0], "start": 800.0}}],
                 calibration={"n_runs": 100, "policy": ["per_case", "commissioned"]})
    _, cases = load_study(spec)
    assert [c["params"] for c in cases] == [
        {"calibration.policy": p, "disturbances[0].params.size": s}
        for p in ("per_case", "commissioned") for s in (0.0, 1.0)]
    with pytest.raises(SpecError, match="calibration.policy: must be one of"):
        load_study(_spec(calibration={"policy": "daily"}))
