"""The van de Vusse CSTR plugin, each fact checked against a computation that does not use the module's formulas.

Independent computations used here: the steady state from ``np.roots`` of
the steady-state polynomials (not the module's closed forms), the peak by a
bounded scalar optimisation of ``cB(D)``, the zero-dynamics eigenvalue by
hand-differentiating ``cA'`` with ``cB`` held, the linearisation by hand.
"""

from __future__ import annotations

import control as ct
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import minimize_scalar

from rzda_compare.control import PIController, closed_loop_poles
from rzda_compare.numerical_normal_form import NumericalNormalForm
from rzda_compare.plant import PlantError
from rzda_compare.van_de_vusse import (
    VDV_KI,
    VDV_KP,
    VDV_NOMINAL,
    VDV_TRUE,
    VanDeVusse,
    VanDeVusseParams,
    operating_curve,
    peak,
    van_de_vusse,
    vdv_pi,
)

K1, K2, K3, CA0 = 50.0, 100.0, 10.0, 10.0  # the literature's values, written again
H = 3600.0
LEFT = (0.3, 0.6, 0.9, 1.117, 1.2, 1.26)


def ca_of_d(D, k1=K1, k3=K3):
    """Steady cA at dilution rate D: the positive root of k3 cA^2 + (k1 + D) cA - D cA0 (np.roots)."""
    r = np.roots([k3, k1 + D, -D * CA0])
    return float(np.max(r.real))


def cb_of_d(D, k1=K1, k3=K3):
    return k1 * ca_of_d(D, k1, k3) / (K2 + D)


def roots_for_cb(cB):
    """Both steady cA for a given cB (np.roots of (k3 cB + k1) cA^2 + ((k1 - k2) cB - k1 cA0) cA + k2 cA0 cB)."""
    r = np.roots([K3 * cB + K1, (K1 - K2) * cB - K1 * CA0, K2 * CA0 * cB])
    return np.sort(r.real)


def d_from_cb_balance(cA, cB):
    """D from the cB balance (the module uses the cA balance)."""
    return (K1 * cA - K2 * cB) / cB


def analytic_zd_eigenvalue(cA, cB):
    """d/dcA [-k1 cA - k3 cA^2 + D*(cA) (cA0 - cA)] / 3600 with D*(cA) = (k1 cA - k2 cB) / cB  [1/s]."""
    D = (K1 * cA - K2 * cB) / cB
    return (-K1 - 2 * K3 * cA + (K1 / cB) * (CA0 - cA) - D) / H


def independent_peak():
    res = minimize_scalar(lambda D: -cb_of_d(D), bounds=(1.0, 199.0), method="bounded",
                          options={"xatol": 1e-10})
    return res.x, -res.fun


@pytest.fixture(scope="module")
def plant():
    return van_de_vusse(VDV_TRUE)


# --- parameters ---------------------------------------------------------------------------------------

def test_params_are_the_literature_values_and_nominal_is_ten_percent_high():
    assert (VDV_TRUE.k1, VDV_TRUE.k2, VDV_TRUE.k3, VDV_TRUE.cA0, VDV_TRUE.D_max) == (50.0, 100.0, 10.0, 10.0, 200.0)
    assert VDV_NOMINAL.k1 == pytest.approx(1.1 * VDV_TRUE.k1)
    assert VDV_NOMINAL.k3 == pytest.approx(1.1 * VDV_TRUE.k3)
    assert (VDV_NOMINAL.k2, VDV_NOMINAL.cA0, VDV_NOMINAL.D_max) == (VDV_TRUE.k2, VDV_TRUE.cA0, VDV_TRUE.D_max)


@pytest.mark.parametrize("field, value", [("k1", -1.0), ("k2", 0.0), ("k3", float("nan")), ("cA0", float("inf")),
                                          ("D_max", -5.0)])
def test_params_refuse_non_physical_values_naming_the_field(field, value):
    with pytest.raises(ValueError, match=rf"VanDeVusseParams\.{field}"):
        VanDeVusseParams(**{field: value})


def test_signals_units_and_limits(plant):
    assert [s.name for s in plant.states] == ["cA", "cB"]
    assert [(s.name, s.unit) for s in plant.inputs] == [("D", "1/h")]
    assert [s.name for s in plant.outputs] == ["cB"]
    assert plant.output_index == (1,)
    assert plant.zda_sign == ("cA", +1)
    np.testing.assert_array_equal(plant.u_min, [0.0])
    np.testing.assert_array_equal(plant.u_max, [200.0])
    np.testing.assert_array_equal(plant.y_min, [0.0])
    np.testing.assert_allclose(plant.y_max, [independent_peak()[1]], rtol=1e-9)


# --- the model ---------------------------------------------------------------------------------------

def test_dynamics_are_the_balances_per_second(plant):
    rng = np.random.default_rng(0)
    x = rng.uniform(0.1, 5.0, size=(3, 4, 2))
    D = rng.uniform(0.0, 100.0, size=(3, 4, 1))
    cA, cB, d = x[..., 0], x[..., 1], D[..., 0]
    per_hour = np.stack([-K1 * cA - K3 * cA**2 + d * (CA0 - cA), K1 * cA - K2 * cB - d * cB], axis=-1)
    assert plant.f(x).shape == (3, 4, 2)
    assert plant.g(x).shape == (3, 4, 2, 1)
    np.testing.assert_allclose(plant.rhs(x, D), per_hour / H, rtol=1e-13, atol=1e-15)
    # saturation of the dilution rate at [0, D_max]
    np.testing.assert_allclose(plant.rhs(x[0, 0], [250.0]), plant.rhs(x[0, 0], [200.0]), rtol=1e-14)
    np.testing.assert_allclose(plant.rhs(x[0, 0], [-3.0]), plant.rhs(x[0, 0], [0.0]), rtol=1e-14)


def test_project_keeps_concentrations_non_negative(plant):
    np.testing.assert_array_equal(plant.project(np.array([[-0.1, 0.5], [2.0, -3.0]])), [[0.0, 0.5], [2.0, 0.0]])


# --- steady states -------------------------------------------------------------------------------------

@pytest.mark.parametrize("cB", LEFT)
def test_steady_state_is_an_equilibrium_and_matches_the_quadratic(plant, cB):
    x, u = plant.steady_state([cB])
    residual = plant.f(x) + plant.g(x)[..., 0] * u
    assert np.max(np.abs(residual)) < 1e-9 / H  # 1e-9 mol/(L h)
    cA_small = roots_for_cb(cB)[0]
    assert x[0] == pytest.approx(cA_small, rel=1e-9)
    assert x[1] == cB
    assert u[0] == pytest.approx(d_from_cb_balance(cA_small, cB), rel=1e-8)


def test_steady_state_is_batched(plant):
    y = np.array([[[0.6], [1.0]], [[1.117], [1.2]]])
    x, u = plant.steady_state(y)
    assert x.shape == (2, 2, 2) and u.shape == (2, 2, 1)
    for idx in np.ndindex(2, 2):
        x1, u1 = plant.steady_state(y[idx])
        np.testing.assert_allclose(x[idx], x1, rtol=1e-15)
        np.testing.assert_allclose(u[idx], u1, rtol=1e-15)


def test_doyle_operating_point(plant):
    D = 34.3
    cA_expected, cB_expected = ca_of_d(D), cb_of_d(D)
    # Doyle, Ogunnaike & Pearson (1995): cA = 3.0, cB = 1.117 mol/L at F/V = 0.5714 1/min = 34.3 1/h
    assert cB_expected == pytest.approx(1.117, abs=1e-3)
    assert cA_expected == pytest.approx(3.0, abs=1e-3)
    x, u = plant.steady_state([cB_expected])
    assert x[0] == pytest.approx(cA_expected, rel=1e-9)
    assert u[0] == pytest.approx(D, rel=1e-9)


def test_peak_matches_a_scalar_optimisation(plant):
    D_opt, cB_opt = independent_peak()
    D_peak, cA_peak, cB_peak = peak(VDV_TRUE)
    assert D_peak == pytest.approx(D_opt, rel=1e-6)
    assert cB_peak == pytest.approx(cB_opt, rel=1e-12)
    assert cA_peak == pytest.approx(ca_of_d(D_opt), rel=1e-6)
    assert (plant.D_peak, plant.cB_peak) == (D_peak, cB_peak)
    # the steady state at the peak exists (both roots meet)
    x, u = plant.steady_state([cB_peak])
    assert u[0] == pytest.approx(D_peak, rel=1e-6)


def test_peak_of_the_nominal_model():
    p = VDV_NOMINAL
    res = minimize_scalar(lambda D: -cb_of_d(D, p.k1, p.k3), bounds=(1.0, 199.0), method="bounded",
                          options={"xatol": 1e-10})
    D_peak, _, cB_peak = peak(p)
    assert (D_peak, cB_peak) == (pytest.approx(res.x, rel=1e-6), pytest.approx(-res.fun, rel=1e-12))


@pytest.mark.parametrize("cB", LEFT)
def test_steady_state_is_on_the_left_branch(plant, cB):
    x, u = plant.steady_state([cB])
    D_peak = independent_peak()[0]
    assert u[0] < D_peak
    # the other root is a steady state too, on the right of the peak: the choice matters
    cA_big = roots_for_cb(cB)[1]
    D_big = d_from_cb_balance(cA_big, cB)
    assert D_big > D_peak
    assert ca_of_d(D_big) == pytest.approx(cA_big, rel=1e-9)


def test_operating_curve_is_the_left_branch(plant):
    curve = operating_curve(VDV_TRUE, 30)
    assert set(curve) >= {"D", "cA", "cB"}
    D_peak, cB_peak = independent_peak()
    assert np.all(np.diff(curve["D"]) > 0) and np.all(np.diff(curve["cB"]) > 0)
    assert curve["D"][-1] == pytest.approx(D_peak, rel=1e-6)
    assert curve["cB"][-1] == pytest.approx(cB_peak, rel=1e-12)
    for D, cA, cB in zip(curve["D"], curve["cA"], curve["cB"], strict=True):
        assert cA == pytest.approx(ca_of_d(D), rel=1e-10)
        assert cB == pytest.approx(cb_of_d(D), rel=1e-10)
    x, u = plant.steady_state(curve["cB"][:-1, None])  # steady_state returns the same branch
    np.testing.assert_allclose(u[:, 0], curve["D"][:-1], rtol=1e-8)


@pytest.mark.parametrize("cB", [1.27, 1.5, 10.0])
def test_setpoint_above_the_peak_is_refused(plant, cB):
    with pytest.raises(PlantError, match="cB") as info:
        plant.steady_state([cB])
    msg = str(info.value)
    assert f"{cB:g}" in msg
    assert "1.26599" in msg  # the maximum attainable cB, the peak
    with pytest.raises(PlantError, match="cB"):
        plant.check_setpoint([cB])


@pytest.mark.parametrize("cB", [0.0, -0.5])
def test_setpoint_not_positive_is_refused(plant, cB):
    with pytest.raises(PlantError, match=r"cB\* = .* must be > 0"):
        plant.steady_state([cB])


def test_setpoint_needing_more_than_d_max_is_refused():
    small = VanDeVusse(VanDeVusseParams(D_max=30.0))
    assert small.y_max[0] == pytest.approx(cb_of_d(30.0), rel=1e-12)
    with pytest.raises(PlantError, match=r"D\* = 40.* outside the input limits \[0, 30\]"):
        small.steady_state([cb_of_d(40.0)])


def test_steady_input_without_check_never_raises(plant):
    u = plant.steady_input(np.array([[-1.0], [5.0]]), check=False)
    assert np.all(np.isfinite(u)) and np.all((u >= 0) & (u <= plant.u_max))
    assert u[1, 0] == pytest.approx(independent_peak()[0], rel=1e-6)


@pytest.mark.parametrize("cB", [0.6, 0.9, 1.117, 1.2])
def test_steady_gain_matches_the_curve(plant, cB):
    D = plant.steady_state([cB])[1][0]
    h = 1e-4
    fd = (cb_of_d(D + h) - cb_of_d(D - h)) / (2 * h)
    assert plant.steady_gain([cB])[0] == pytest.approx(fd, rel=1e-6)
    assert fd > 0


# --- zero dynamics ------------------------------------------------------------------------------------

def test_normal_form_is_the_generic_derivation(plant):
    assert type(plant.normal_form()) is NumericalNormalForm
    assert NumericalNormalForm(plant).check([1.117])


@pytest.mark.parametrize("cB", LEFT)
def test_zero_dynamics_eigenvalue_is_the_analytic_derivative(plant, cB):
    ev = plant.normal_form().eigenvalues([cB])
    assert ev.shape == (1,)
    cA = roots_for_cb(cB)[0]
    assert ev[0].real == pytest.approx(analytic_zd_eigenvalue(cA, cB), rel=1e-8)


@pytest.mark.parametrize("cB", [0.6, 0.9, 1.117, 1.2])
def test_invariant_zero_equals_the_zero_dynamics_eigenvalue(plant, cB):
    sys, x, u = plant.linearize([cB])
    z = np.asarray(ct.zeros(sys))
    assert z.shape == (1,)
    ev = plant.normal_form().eigenvalues([cB])[0]
    assert z[0].real == pytest.approx(ev.real, rel=1e-6)
    assert abs(z[0].imag) < 1e-12


def test_zero_dynamics_are_unstable_on_the_whole_left_branch_and_change_sign_at_the_peak(plant):
    nf = plant.normal_form()
    # at the Doyle et al. point: non-minimum phase, about 169 1/h
    ev = nf.eigenvalues([cb_of_d(34.3)])[0].real
    assert ev > 0 and ev * H == pytest.approx(169.0, abs=0.5)
    curve = operating_curve(VDV_TRUE, 40)
    generic = np.array([nf.eigenvalues([cB])[0].real for cB in curve["cB"][:-1]])
    analytic = np.array([analytic_zd_eigenvalue(ca_of_d(D), cb_of_d(D)) for D in curve["D"][:-1]])
    np.testing.assert_allclose(generic, analytic, rtol=1e-7)
    np.testing.assert_allclose(curve["zero_dynamics_eigenvalue"][:-1], analytic, rtol=1e-9)
    assert np.all(generic > 0)
    assert np.all(np.diff(generic) < 0)  # the instability weakens monotonically towards the peak
    # at the peak the eigenvalue is 0 (the DC gain vanishes there, so does the zero) ...
    D_peak, cB_peak = independent_peak()
    assert abs(analytic_zd_eigenvalue(ca_of_d(D_peak), cB_peak)) < 1e-8
    assert abs(nf.eigenvalues([plant.cB_peak])[0]) < 1e-8
    # ... and negative (minimum phase) right of it: the sign changes at the peak, nowhere else
    for D in (D_peak + 5.0, 100.0, 150.0):
        cA, cB = ca_of_d(D), cb_of_d(D)
        J = nf.jacobian(np.array([cA]), np.array([cB]))
        assert J[0, 0] < 0
        assert J[0, 0] == pytest.approx(analytic_zd_eigenvalue(cA, cB), rel=1e-7)


def test_unstable_direction_raises_ca(plant):
    v = plant.normal_form().unstable_direction([1.117])
    np.testing.assert_allclose(v, [1.0])
    assert plant.describe_at([1.117])["robust_zda"]


# --- integration, engine-independent --------------------------------------------------------------------

@pytest.mark.parametrize("cB", [0.6, 1.117, 1.2])
def test_steady_state_stays_put_under_solve_ivp(plant, cB):
    x, u = plant.steady_state([cB])
    sol = solve_ivp(lambda t, s: plant.rhs(s, u), (0.0, 3600.0), x, method="LSODA", rtol=1e-10, atol=1e-13,
                    t_eval=np.linspace(0.0, 3600.0, 13))
    assert sol.success
    assert np.max(np.abs(sol.y - x[:, None])) < 1e-8


# --- the PI -------------------------------------------------------------------------------------------

def hand_linearisation(cA, cB, D):
    A = np.array([[-K1 - 2 * K3 * cA - D, 0.0], [K1, -K2 - D]]) / H
    B = np.array([[CA0 - cA], [-cB]]) / H
    C = np.array([[0.0, 1.0]])
    return A, B, C


def hand_poles(kp, ki, cB):
    cA = roots_for_cb(cB)[0]
    A, B, C = hand_linearisation(cA, cB, d_from_cb_balance(cA, cB))
    Acl = np.block([[A - kp * B @ C, ki * B], [-C, np.zeros((1, 1))]])
    return np.sort_complex(np.linalg.eigvals(Acl))


def test_vdv_pi_defaults_to_the_nominal_model():
    pi = vdv_pi()
    assert isinstance(pi, PIController)
    assert pi.kp == VDV_KP and pi.ki == VDV_KI
    assert isinstance(pi.model, VanDeVusse) and pi.model.params == VDV_NOMINAL
    assert vdv_pi(VDV_TRUE).model.params == VDV_TRUE
    # the feedforward is the nominal model's steady input (mismatched: not the plant's)
    assert pi.u_ff(np.array([1.117]))[0] == pytest.approx(
        van_de_vusse(VDV_NOMINAL).steady_state([1.117])[1][0], rel=1e-12)


@pytest.mark.parametrize("params", [VDV_TRUE, VDV_NOMINAL], ids=["true", "nominal"])
def test_pi_closed_loop_is_stable_along_the_left_branch(params):
    plant = van_de_vusse(params)
    pi = vdv_pi()
    slowest = -np.inf
    for cB in np.linspace(0.6, 1.2, 13):
        poles = closed_loop_poles(plant, pi, [cB])
        assert np.all(poles.real < 0), (cB, poles)
        slowest = max(slowest, float(np.max(poles.real)))
        if params is VDV_TRUE:
            np.testing.assert_allclose(np.sort_complex(poles), hand_poles(pi.kp[0], pi.ki[0], cB),
                                       rtol=1e-5, atol=1e-9)
    if params is VDV_TRUE:
        assert slowest == pytest.approx(-0.00477, abs=2e-5)  # the value stated in vdv_pi's docstring


def test_pi_gain_sign_matters(plant):
    """The steady-state gain dcB/dD > 0 on the left branch: reversed gains give an unstable loop."""
    kp, ki = VDV_KP[0], VDV_KI[0]
    assert ki > 0
    for cB in (0.6, 1.117, 1.2):
        assert np.max(hand_poles(-kp, -ki, cB).real) > 0
