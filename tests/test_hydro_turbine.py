"""Park et al.'s hydro-turbine power system: the model against the published block diagram, its relative degree
two, and the generic normal form against the Byrnes–Isidori form printed in the published script."""

from __future__ import annotations

import control as ct
import numpy as np
import pytest

from rzda_compare.hydro_turbine import HYDRO_LU, HYDRO_NU, HYDRO_SU, HydroTurbine, HydroTurbineParams, bi_form
from rzda_compare.numerical_normal_form import NumericalNormalForm, measured_relative_degree
from rzda_compare.registry import resolve

PRESETS = [HYDRO_NU, HYDRO_SU, HYDRO_LU]
IDS = ["NU", "SU", "LU"]
TOL = 1e-8


def test_presets_are_the_published_constants():
    assert (HYDRO_NU.Klm, HYDRO_NU.Tlm, HYDRO_NU.Tg, HYDRO_NU.R) == (1.0, 6.0, 0.2, 0.05)
    assert [p.Th for p in PRESETS] == [4.0, 5.0, 6.0]  # Thn, Th1, Th2
    assert resolve("plant", "hydro_turbine") is HydroTurbine
    assert set(HydroTurbine.nominal_of.values()) == {"NU"}


@pytest.mark.parametrize("field", ["Klm", "Tlm", "Th", "Tg", "R"])
def test_params_refuse_non_positive_values_naming_the_field(field):
    with pytest.raises(ValueError, match=f"HydroTurbineParams.{field} must be a finite number > 0"):
        HydroTurbineParams(**{field: 0.0})


@pytest.mark.parametrize("params", PRESETS, ids=IDS)
def test_transfer_function_is_the_published_block_diagram(params):
    """Governor, turbine and load-and-machine blocks of ``Power_system_RZA.slx``, closed with the droop 1/R."""
    p = params
    gov = ct.ss(-1 / p.Tg, 1 / p.Tg, 1, 0)
    turb = ct.ss(-2 / p.Th, 6 / p.Th, 1, -2)
    load = ct.ss(-1 / p.Tlm, p.Klm / p.Tlm, 1, 0)
    forward = load * turb * gov
    published = ct.feedback(forward, 1 / p.R)  # Sum '-+': governor input u - f / R
    A, B, C = HydroTurbine(p).matrices
    ours = ct.ss(A, B, C, 0)
    w = np.logspace(-3, 3, 25)
    np.testing.assert_allclose(ours(1j * w), published(1j * w), rtol=1e-10)


@pytest.mark.parametrize("params", PRESETS, ids=IDS)
def test_steady_state_is_an_equilibrium(params):
    plant = HydroTurbine(params)
    for y in (0.0, 0.01, -0.2):
        x, u = plant.steady_state(np.array([y]))
        np.testing.assert_allclose(plant.dynamics(x, u), 0.0, atol=1e-14)
        assert plant.h(x)[0] == y


@pytest.mark.parametrize("params", PRESETS, ids=IDS)
def test_relative_degree_is_two_and_measured_so(params):
    plant = HydroTurbine(params)
    nf = plant.normal_form()
    assert isinstance(nf, NumericalNormalForm) and nf.relative_degree == (2,) and nf.n_z == 1
    assert measured_relative_degree(plant, plant.equilibrium(np.array([0.0]))) == (2,)
    assert nf.check(np.array([0.0]))


@pytest.mark.parametrize("params", PRESETS, ids=IDS)
def test_generic_normal_form_is_the_published_byrnes_isidori_form(params):
    """``APn = [Sn Gn 0; 0 0 1; psin phin1 phin2]``, ``BPn = [0; 0; gn]``, ``CPn = [0 1 0]`` (with ``Th``)."""
    plant = HydroTurbine(params)
    nf = plant.normal_form()
    bi = bi_form(params)
    APn = np.array([[bi["Sn"], bi["Gn"], 0.0], [0.0, 0.0, 1.0], [bi["psin"], bi["phin1"], bi["phin2"]]])
    x0 = plant.equilibrium(np.array([0.0]))
    T = np.stack([(nf.coordinates(x0 + e) - nf.coordinates(x0 - e)) / 2 for e in np.eye(3)], axis=-1)
    A, B, C = plant.matrices
    np.testing.assert_allclose(T @ A @ np.linalg.inv(T), APn, rtol=TOL, atol=TOL)
    np.testing.assert_allclose((T @ B).ravel(), [0.0, 0.0, bi["gn"]], atol=TOL)
    np.testing.assert_allclose(C @ np.linalg.inv(T), [[0.0, 1.0, 0.0]], atol=TOL)
    np.testing.assert_allclose(nf.decoupling(x0), [[bi["gn"]]], rtol=TOL)
    for y in (0.0, 0.01, -0.2):
        Y = np.array([y])
        for z in (0.3, -0.05, 2.0):
            Z = np.array([z])
            np.testing.assert_allclose(nf.H(Z, Y), bi["Sn"] * z + bi["Gn"] * y, rtol=TOL, atol=TOL)
            # y'' = psin z + phin1 y + phin2 y' + gn u = 0 with y' = 0
            np.testing.assert_allclose(nf.u_star(Z, Y), -(bi["psin"] * z + bi["phin1"] * y) / bi["gn"],
                                       rtol=TOL, atol=TOL)
            np.testing.assert_allclose(nf.zero_coordinates(nf.state(Z, Y)), Z, rtol=TOL, atol=TOL)
            np.testing.assert_allclose(plant.h(nf.state(Z, Y)), Y, atol=TOL)


@pytest.mark.parametrize("params", PRESETS, ids=IDS)
def test_zero_dynamics_eigenvalue_is_the_turbine_zero_and_control_zeros(params):
    plant = HydroTurbine(params)
    d = plant.describe_at(np.array([0.0]))
    np.testing.assert_allclose(d["zero_dynamics_eigenvalues"], [1 / params.Th], rtol=TOL)
    np.testing.assert_allclose(np.asarray(d["invariant_zeros"]).real, [1 / params.Th], rtol=TOL)
    assert d["robust_zda"] and d["relative_degree"] == (2,)
    v = plant.normal_form().unstable_direction(np.array([0.0]))
    assert v.shape == (1,) and v[0] == 1.0


def test_the_affine_maps_of_the_linear_plant_are_the_general_derivation():
    plant = HydroTurbine(HYDRO_LU)
    nf = plant.normal_form()
    general = NumericalNormalForm(plant)
    general._affine = None  # the general path, evaluated point by point
    rng = np.random.default_rng(0)
    z, y = rng.normal(size=(5, 1)), 0.1 * rng.normal(size=(5, 1))
    np.testing.assert_allclose(nf.H(z, y), general.H(z, y), rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(nf.u_star(z, y), general.u_star(z, y), rtol=1e-10, atol=1e-12)
