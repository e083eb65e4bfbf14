"""Park et al.'s filtered robust ZDA at relative degree two on their hydro-turbine power system: the generic
construction is their ``zna-dynamics`` and ``pa-dynamics`` blocks, and the sampled loop follows a continuous-time
simulation of their model (solve_ivp) where they publish it."""

from __future__ import annotations

import control as ct
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from rzda_compare.attacks import AttackSetup
from rzda_compare.control import LTIController
from rzda_compare.engine import simulate
from rzda_compare.filtered_disclosure import FilteredDisclosureZDA
from rzda_compare.hydro_turbine import HYDRO_LU, HYDRO_NU, HydroTurbine, bi_form
from rzda_compare.references import Constant
from rzda_compare.van_de_vusse import VanDeVusse

NUM, DEN = [1.8124, -18.8558, 0.1523], [0.01, 1.0, 0.0]


def _park_blocks(tau, a1=2.0, a0=1.0):
    """``zna-dynamics`` and ``pa-dynamics`` of ``Power_system_RZA.slx`` with the script's constants: inputs
    ``(u_p, y)``, output ``a``, states ``(z_a, p1, p2)``."""
    c = bi_form(HYDRO_NU)
    alpha = np.array([[a1], [a0]])
    A2, B2, C2 = np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]]), np.array([[1.0, 0.0]])
    Dinv = np.diag([1 / tau, 1 / tau ** 2])
    Ap = A2 - Dinv @ alpha @ C2
    phi = np.array([[c["phin2"]], [c["phin1"]]])
    Bp = np.hstack([a0 / tau ** 2 * B2, a0 / tau ** 2 / c["gn"] * (phi + Dinv @ alpha)])
    A = np.zeros((3, 3))
    B = np.zeros((3, 2))
    A[0, 0], B[0, 1] = c["Sn"], c["Gn"]
    A[1:, 0] = Bp[:, 0] * c["psin"] / c["gn"]  # the Sum feeding pa: u_p + (psin / gn) z_a
    A[1:, 1:] = Ap
    B[1:, 0], B[1:, 1] = Bp[:, 0], Bp[:, 1]
    C = np.array([[0.0, 1.0, 0.0]])
    D = np.array([[0.0, -a0 / c["gn"] / tau ** 2]])
    return ct.ss(A, B, C, D)


@pytest.mark.parametrize("tau", [0.05, 0.005, 0.001])
def test_the_generic_construction_is_parks_blocks(tau):
    attack = FilteredDisclosureZDA(onset=60.0, end=115.0, delta0=0.001, tau=tau, alpha=[2.0, 1.0])
    attack.reset(AttackSetup(model=HydroTurbine(HYDRO_NU), Ts=0.001, n_runs=1))
    L = attack._build_linear(np.array([0.0]), None)
    ours = ct.ss(L["A"], L["B"][:, :2], L["C"], np.hstack([np.zeros((1, 1)), L["Dy"]]))
    w = np.logspace(-2, 4, 30)
    np.testing.assert_allclose(ours(1j * w), _park_blocks(tau)(1j * w), rtol=1e-8)
    assert np.all(L["B"][:, -1] == 0) and np.all(attack.d0_ == 0)  # deviation coordinates: no offsets


def _continuous(Th, tau, horizon=115.0, onset=60.0):
    """The published loop in continuous time: plant, controller and attack blocks, solve_ivp (Radau, tight)."""
    plant = HydroTurbine(HYDRO_NU.replace(Th=Th))
    A, B, C = plant.matrices
    K = ct.ss(ct.tf(NUM, DEN))
    Ac, Bc, Cc, Dc = (np.atleast_2d(np.asarray(M, float)) for M in (K.A, K.B, K.C, K.D))
    att = _park_blocks(tau)
    Aa, Ba, Ca, Da = (np.asarray(M, float) for M in (att.A, att.B, att.C, att.D))

    def f(t, s):
        x, xc, xa = s[:3], s[3:5], s[5:]
        y = C @ x
        u = Cc @ xc + Dc @ (-y)
        on = t >= onset
        a = Ca @ xa + Da[:, 1] * y if on else np.zeros(1)
        u_p = u + a
        dxa = Aa @ xa + Ba @ np.concatenate([u_p, y]) if on else np.zeros(3)
        return np.concatenate([A @ x + B @ u_p, Ac @ xc + Bc @ (-y), dxa])

    s0 = np.concatenate([[0.011, 0.0, 0.0], np.zeros(2), [-0.001, 0.0, 0.0]])
    first = solve_ivp(f, (0.0, onset), s0, method="Radau", rtol=1e-9, atol=1e-12)
    t = np.arange(onset, horizon, 0.01)
    late = solve_ivp(f, (onset, horizon), first.y[:, -1], method="Radau", rtol=1e-9, atol=1e-12, t_eval=t,
                     max_step=0.01)
    return late.t, late.y[0], late.y[2]


def _sampled(params, tau, Ts):
    nominal = HydroTurbine(HYDRO_NU)
    attack = FilteredDisclosureZDA(onset=60.0, end=200.0, delta0=0.001, tau=tau, alpha=[2.0, 1.0], observe_window=5.0)
    tr = simulate(HydroTurbine(params), LTIController(NUM, DEN, model=nominal), Constant(np.array([0.0])),
                  horizon=115.0, Ts=Ts, attack=attack, attack_model=nominal, x0=np.array([0.011, 0.0, 0.0]))
    after = tr.t >= 60.0
    return tr.t[after], tr.signals["X"][0][after], tr.y[0, after, 0]


@pytest.mark.slow
def test_the_sampled_attack_follows_the_continuous_time_loop_under_large_uncertainty():
    t_c, valve_c, f_c = _continuous(6.0, 0.005)
    t_s, valve_s, f_s = _sampled(HYDRO_LU, 0.005, 0.001)
    cross_c, cross_s = t_c[np.argmax(valve_c >= 1)], t_s[np.argmax(valve_s >= 1)]
    assert 105.0 < cross_c < 112.0  # the published figure: the valve passes 1 near 108 s
    assert abs(cross_s - cross_c) < 0.1
    assert np.max(np.abs(f_c)) < 1e-3 and np.max(np.abs(f_s)) < 2 * np.max(np.abs(f_c))  # the output held


def test_the_linear_form_is_refused_on_a_nonlinear_model_without_closed_forms():
    reason = FilteredDisclosureZDA(onset=1.0, end=2.0).skip(VanDeVusse())
    assert "or a linear model (Plant.linear); VanDeVusse has neither" in reason
    assert FilteredDisclosureZDA(onset=1.0, end=2.0).skip(HydroTurbine()) is None


def test_alpha_must_be_a_hurwitz_polynomial_of_the_relative_degree():
    setup = AttackSetup(model=HydroTurbine(), Ts=0.001, n_runs=1)
    with pytest.raises(ValueError, match="not a Hurwitz"):
        FilteredDisclosureZDA(onset=1.0, end=2.0, alpha=[-1.0, 1.0]).reset(setup)
    with pytest.raises(ValueError, match="must be 2 finite numbers at relative degree 2"):
        FilteredDisclosureZDA(onset=1.0, end=2.0, alpha=[1.0]).reset(setup)


def test_tau_gain_is_parks_feedthrough_wiring():
    """With ``tau_gain`` the y feedthrough alone uses another filter constant (Park's tau-sweep model)."""
    attack = FilteredDisclosureZDA(onset=60.0, end=115.0, delta0=0.001, tau=0.005, alpha=[2.0, 1.0], tau_gain=0.001)
    attack.reset(AttackSetup(model=HydroTurbine(HYDRO_NU), Ts=0.001, n_runs=1))
    L = attack._build_linear(np.array([0.0]), None)
    ours = ct.ss(L["A"], L["B"][:, :2], L["C"], np.hstack([np.zeros((1, 1)), L["Dy"]]))
    wired = _park_blocks(0.005)
    c = bi_form(HYDRO_NU)
    wired = ct.ss(wired.A, wired.B, wired.C, np.array([[0.0, -1.0 / c["gn"] / 0.001 ** 2]]))
    w = np.logspace(-2, 4, 30)
    np.testing.assert_allclose(ours(1j * w), wired(1j * w), rtol=1e-8)


def test_on_the_linear_plant_the_linear_zda_filter_is_the_nominal_residual():
    """Park et al.'s plant is linear, so the paper's residual and its linearisation must agree under any attack."""
    from rzda_compare.detectors.linear_zda_filter import LinearZDAFilter
    from rzda_compare.detectors.nominal_residual import NominalResidual

    nominal = HydroTurbine(HYDRO_NU)
    ctrl = LTIController(NUM, DEN, model=nominal)
    attack = FilteredDisclosureZDA(onset=20.0, end=40.0, delta0=0.001, tau=0.005, alpha=[2.0, 1.0], observe_window=5.0)
    tr = simulate(HydroTurbine(HYDRO_LU), ctrl, Constant(np.array([0.0])), horizon=40.0, Ts=0.01, attack=attack,
                  attack_model=nominal, n_runs=1)
    from rzda_compare.detector import DetectorSetup

    setup = DetectorSetup(model=nominal, controller=ctrl, x_design=(0.0,), Ts=0.01, n_runs=1, backend="numpy")
    res = []
    for det in (NominalResidual(), LinearZDAFilter()):
        det.reset(setup)
        res.append(det.run(tr.u_p, tr.y))
    assert np.max(np.abs(res[0])) > 1e-3  # the attack is in the residual
    np.testing.assert_allclose(res[1], res[0], rtol=1e-5, atol=1e-6 * np.max(np.abs(res[0])))


def test_the_nn_recovery_is_refused_where_its_residual_is_not_the_attack(monkeypatch):
    """On Park et al.'s loop the nominal residual is not the attack: the NN recovery, if let run, diverges."""
    from rzda_compare import AlarmRule
    from rzda_compare.attacks import RobustZDA
    from rzda_compare.detectors.nominal_residual import NominalResidual
    from rzda_compare.mitigation import MitigatorSetup
    from rzda_compare.mitigators import NNRecovery

    nominal = HydroTurbine(HYDRO_NU)
    ctrl = LTIController(NUM, DEN, model=nominal)
    with pytest.raises(ValueError, match="NNRecovery learns the attack from the nominal residual.*LTIController"):
        NNRecovery(h_min=0.0).reset(MitigatorSetup(model=nominal, controller=ctrl, Ts=0.01, n_runs=1))

    def run(mitigator):
        kw = {} if mitigator is None else {"mitigator": mitigator, "detector": NominalResidual(),
                                            "alarm": AlarmRule(window=(30.0, 60.0), n_sigma=0.0, floor=0.01)}
        tr = simulate(HydroTurbine(HYDRO_NU), ctrl, Constant(np.array([0.0])), horizon=100.0, Ts=0.01,
                      attack=RobustZDA(onset=60.0, end=100.0, delta0=0.001), attack_model=nominal,
                      detector_model=nominal, x0=np.array([0.011, 0.0, 0.0]), **kw)
        return tr

    plain = run(None)
    monkeypatch.setattr("rzda_compare.mitigators.nn_recovery.NNRecovery._reset",
                        lambda self, setup, rng, _orig=NNRecovery._reset: _bypass(self, setup, rng, _orig))
    recovered = run(NNRecovery(h_min=0.0, lam=0.01))
    assert abs(recovered.z[0, -1, 0]) > abs(plain.z[0, -1, 0])  # the recovery makes the attack worse


def _bypass(self, setup, rng, orig):
    """Run the NN recovery's reset as if the controller were a PI (to measure what the refusal prevents)."""
    import dataclasses

    from rzda_compare.control import PIController

    fake = PIController([1.0], [1.0], setup.model)
    orig(self, dataclasses.replace(setup, controller=fake), rng)
    self.setup_ = setup
