"""Every registered detector passes the contract suite; each baseline is checked against its reference."""

import numpy as np
import pytest

import rzda_compare as rc
from rzda_compare import four_tank as ft
from rzda_compare.detector import DetectorSetup
from rzda_compare.detectors.augmented_observer import AugmentedObserver
from rzda_compare.detectors.controller_replica import ControllerReplica
from rzda_compare.detectors.linear_zda_filter import LinearZDAFilter
from rzda_compare.detectors.luenberger import Luenberger
from rzda_compare.detectors.nominal_residual import NominalResidual
from rzda_compare.detectors.ukf import UKF
from rzda_compare.registry import available_detectors, make_detector
from rzda_compare.testing import contract_setup, parametrize_with_checks

REGISTERED = [make_detector(name) for name in available_detectors()]
VARIANTS = [Luenberger(gain="place"), LinearZDAFilter(project=True), UKF(normalize=False),
            AugmentedObserver(drive="u_p"), AugmentedObserver(drive="command")]


def test_every_builtin_detector_is_registered():
    assert set(available_detectors()) >= {"nominal_residual", "luenberger", "ukf", "linear_zda_filter",
                                          "controller_replica", "input_drift", "data_driven"}


@parametrize_with_checks(REGISTERED + VARIANTS)
def test_contract(detector, check):
    check(detector)


@pytest.mark.slow
@parametrize_with_checks([UKF(backend="filterpy")], plants=[("four_tank", "P+ nominal")])
@pytest.mark.slow
def test_contract_filterpy_backend(detector, check):
    # the reference implementation (one filterpy filter per run): its contract on one plant (its code does not
    # depend on the plant), its numbers against the compiled filter's in test_ukf_batched_equals_filterpy
    check(detector)


@pytest.fixture(scope="module")
def attacked():
    """Scenario A loop (mismatched plant), noise 0.05 cm, 2 runs, to 900 s."""
    nominal = ft.four_tank(ft.NOMINAL)
    ctrl = ft.paper_pi(nominal)
    ref = rc.Constant(10.0)
    tr = rc.simulate(ft.four_tank(ft.TRUE), ctrl, ref, horizon=900.0, attack=rc.RobustZDA(),
                     noise=rc.MeasurementNoise(std=0.05), n_runs=2)
    setup = rc.DetectorSetup(model=nominal, controller=ctrl, x_design=(10.0, 10.0), n_runs=2, reference=ref)
    return tr, setup


def test_linearization_matches_finite_differences_of_the_plant():
    m = ft.four_tank(ft.NOMINAL)
    sys, s_eq, u_eq = m.linearize([10.0, 10.0])
    eps = 1e-6
    J = np.column_stack([(m.rhs(s_eq + e, u_eq) - m.rhs(s_eq - e, u_eq)) / (2 * eps) for e in eps * np.eye(4)])
    np.testing.assert_allclose(sys.A, J, rtol=1e-5, atol=1e-9)  # python-control uses forward differences
    np.testing.assert_allclose(np.diag(sys.B[2:]), m.g_diag)
    np.testing.assert_allclose(m.rhs(s_eq, u_eq), 0, atol=1e-12)


def test_luenberger_gain_is_the_stationary_kalman_gain():
    import control as ct

    d = Luenberger(q_std=0.02, r_std=0.2).reset(contract_setup(1))
    L, _, _ = ct.dlqe(d.A_, np.eye(4), d.C_, 0.02 ** 2 * np.eye(4), 0.2 ** 2 * np.eye(2))
    np.testing.assert_allclose(d.L_, L)
    assert np.all(np.abs(d.observer_poles_) < 1)
    p = Luenberger(gain="place", poles=[0.9, 0.91, 0.92, 0.93]).reset(contract_setup(1))
    np.testing.assert_allclose(np.sort(p.observer_poles_.real), [0.9, 0.91, 0.92, 0.93], atol=1e-8)


@pytest.mark.parametrize("bad, message", [
    ({"gain": "kalman"}, "Luenberger.gain must be 'dlqe' or 'place'"),
    ({"gain": "place", "poles": [1.1, 0.5, 0.5, 0.5]}, "Luenberger.poles must be 4 values inside the unit circle"),
])
def test_luenberger_bad_hyperparameters(bad, message):
    with pytest.raises(ValueError, match=message):
        Luenberger(**bad).reset(contract_setup(1))


@pytest.mark.slow
def test_ukf_batched_equals_filterpy(attacked):
    tr, setup = attacked
    sl = slice(2000, 2400)  # around the attack onset (700 s = sample 2800 is outside; mid-run is enough)
    u, y = tr.u_p[:, :2400], tr.y[:, :2400]
    a = UKF().reset(setup).run(u, y)
    b = UKF(backend="filterpy").reset(setup).run(u, y)
    np.testing.assert_allclose(a[:, sl], b[:, sl], atol=1e-8)
    assert np.abs(a[:, sl]).max() > 0.5  # whitened innovations of unit size, not zeros


def test_ukf_bad_backend():
    with pytest.raises(ValueError, match="UKF.backend must be 'batched' or 'filterpy'"):
        UKF(backend="cuda").reset(contract_setup(1))


def test_linear_zda_filter_equals_its_python_control_system(attacked):
    import control as ct

    tr, setup = attacked
    d = LinearZDAFilter().reset(setup.replace(n_runs=1))
    r = d.run(tr.u_p[:1], tr.y[:1])[0]
    sysd = d.filter_system()
    dy = tr.y[0] - np.asarray(setup.x_design)
    w0 = np.concatenate([d.dc_ @ dy[0], np.zeros(2)])
    resp = ct.forced_response(sysd, T=tr.t, U=dy.T, X0=w0)
    np.testing.assert_allclose(r, tr.u_p[0] - (d.u_eq_ + resp.outputs.T), atol=1e-9)


def test_linear_zda_filter_zero_and_direction(attacked):
    tr, setup = attacked
    d = LinearZDAFilter().reset(setup)
    m = setup.model
    z_eq, _ = m.zero_steady_state(np.array([10.0, 10.0]))
    eig = np.linalg.eigvals(m.zero_dynamics_jacobian(z_eq, np.array([10.0, 10.0])))
    assert d.zero_ == pytest.approx(eig.real.max(), rel=1e-6)  # the RHP zero is the unstable zero-dynamics pole
    a = tr.alpha[0, int(800 / 0.25)]
    cos = abs(a @ d.zero_direction_) / np.linalg.norm(a)
    assert cos > 0.99  # the robust ZDA pushes along the linear input zero direction


def test_linear_zda_filter_agrees_with_the_nonlinear_detector_near_the_design_point(attacked):
    tr, setup = attacked
    k = int(750 / 0.25)
    a = LinearZDAFilter().reset(setup).run(tr.u_p[:, :k], tr.y[:, :k])
    b = NominalResidual().reset(setup).run(tr.u_p[:, :k], tr.y[:, :k])
    assert np.abs(a - b).max() < 0.02  # volts, against a residual bias of about 2.8 V


def test_controller_replica_recovers_the_attack_exactly(attacked):
    tr, setup = attacked
    r = ControllerReplica().reset(setup).run(tr.u_p, tr.y)
    inside = (tr.u_c + tr.alpha > 0) & (tr.u_c + tr.alpha < 10)  # away from saturation
    np.testing.assert_allclose(r[inside], tr.alpha[inside], atol=1e-9)
    assert ControllerReplica.oracle and not NominalResidual.oracle


def test_the_controller_law_without_the_reference_recovers_the_attack_at_the_commissioned_set_point(attacked):
    from rzda_compare.detectors.controller_law import ControllerLaw

    tr, setup = attacked
    record = {"t": tr.t, "u_p": np.full((tr.t.size, 2), 5.0), "y": np.full((tr.t.size, 2), 10.0)}
    law = ControllerLaw().reset(setup.replace(reference=None, commissioning=record))
    np.testing.assert_allclose(law.setpoint_, [10.0, 10.0])
    r = law.run(tr.u_p, tr.y)
    inside = (tr.u_c + tr.alpha > 0) & (tr.u_c + tr.alpha < 10)  # away from saturation
    np.testing.assert_allclose(r[inside], tr.alpha[inside], atol=1e-9)  # the reference is the set-point
    info = law.information()
    assert not law.oracle and set(info.knows) == {"controller", "commissioning"} and "reference" not in info.knows


def test_the_controller_law_reads_a_reference_step_as_an_input_deviation():
    from rzda_compare.detectors.controller_law import ControllerLaw

    nominal = ft.four_tank(ft.NOMINAL)
    ctrl = ft.paper_pi(nominal)
    ref = rc.Steps(levels=(10.0, 11.0), times=(300.0,))
    tr = rc.simulate(nominal, ctrl, ref, horizon=600.0, n_runs=1)
    setup = rc.DetectorSetup(model=nominal, controller=ctrl, x_design=(10.0, 10.0), n_runs=1, reference=ref)
    record = {"t": tr.t, "u_p": tr.u_p[0], "y": np.full((tr.t.size, 2), 10.0)}
    law = ControllerLaw().reset(setup.replace(reference=None, commissioning=record)).run(tr.u_p, tr.y)
    oracle = ControllerReplica().reset(setup).run(tr.u_p, tr.y)
    before, after = tr.t < 300.0, tr.t > 310.0
    assert np.abs(law[0, before]).max() < 1e-9 and np.abs(oracle[0]).max() < 1e-9
    assert np.abs(law[0, after]).max() > 0.1  # without the reference, the step is an input deviation


def test_the_zero_dynamics_growth_test_tracks_the_attack_along_its_direction():
    from rzda_compare.detectors.zero_dynamics_growth import ZeroDynamicsGrowth

    nominal = ft.four_tank(ft.NOMINAL)
    ctrl = ft.paper_pi(nominal)
    tr = rc.simulate(ft.four_tank(ft.TRUE), ctrl, rc.Constant(10.0), horizon=900.0, attack=rc.RobustZDA(), n_runs=1)
    before = tr.t < 700.0
    record = {"t": tr.t[before], "u_p": tr.u_p[0][before], "y": tr.y[0][before]}
    setup = rc.DetectorSetup(model=nominal, controller=ctrl, x_design=(10.0, 10.0), n_runs=1, commissioning=record)
    det = ZeroDynamicsGrowth().reset(setup)
    assert det.rate_ == pytest.approx(float(np.max(nominal.normal_form().eigenvalues([10.0, 10.0]).real)))
    r = det.run(tr.u_p, tr.y)[0, :, 0]
    signature = tr.alpha[0] @ det.direction_  # the attack's input along the zero dynamics' input direction
    late = tr.t >= 800.0
    assert np.abs(r[before]).max() < 1e-6  # at rest: no growth
    np.testing.assert_allclose(r[late], signature[late], rtol=0.1)  # the growing component is the attack's


def test_oracle_needs_the_reference():
    with pytest.raises(ValueError, match="ControllerReplica is an oracle detector: it needs DetectorSetup.reference"):
        ControllerReplica().reset(contract_setup(1).replace(reference=None))


@pytest.mark.parametrize("name", sorted(available_detectors()))
def test_a_first_sample_that_no_steady_state_explains_is_handled(name):
    # noise at 5 cm can give a first sample whose steady pump voltage is negative
    det = make_detector(name)
    setup = contract_setup(1, commissioning=det.needs_commissioning)
    y = np.array([[5.8, 4.3]])
    extra = [n for n, _ in det.extra_measurements(setup.model)]
    if extra:  # the extra sensors read plausible upper levels
        setup = setup.replace(measured=tuple(extra))
        y = np.concatenate([y, np.full((1, len(extra)), 5.0)], axis=1)
    u = np.array([[2.0, 2.0]])
    det.reset(setup)
    r = det.run(np.repeat(u[:, None], 5, axis=1), np.repeat(y[:, None], 5, axis=1))
    assert np.all(np.isfinite(r))


def test_every_detector_declares_what_it_reads_and_knows():
    from rzda_compare.detector import KNOWLEDGE, Information
    from rzda_compare.detectors.augmented_observer import AugmentedObserver

    sets = {name: make_detector(name).information() for name in available_detectors()}
    for name, info in sets.items():
        assert set(info.knows) <= set(KNOWLEDGE) and {"u_p", "y"} & set(info.reads), name
    assert sets["nominal_residual"] == Information(("u_p", "y"), ("nominal_model", "controller"))  # order is free
    oracles = {"controller_replica", "nominal_reference"}  # the two that know the reference
    assert all(sets[n].oracle for n in oracles) and not any(i.oracle for n, i in sets.items() if n not in oracles)
    assert sets["nominal_reference"] == Information(("u_p", "y"), ("nominal_model", "controller", "reference"))
    assert sets["input_drift"] == Information(("u_p",), ("commissioning",))
    assert sets["luenberger"].knows == ("nominal_model",) and sets["data_driven"].knows == ("commissioning",)
    # a parameter moves the set: the measured signals, and what drives the model
    loop = AugmentedObserver(measure=["h3"]).information()
    up = AugmentedObserver(measure=["h3"], drive="u_p").information()
    assert loop.reads == ("u_p", "y", "h3") and loop.knows == ("controller", "nominal_model")
    assert up.knows == ("nominal_model",) and loop.includes(up) and not up.includes(loop)
    command = AugmentedObserver(measure=["h3"], drive="command").information()
    assert command.knows == ("controller", "nominal_model", "commissioning") and command.includes(loop)
    with pytest.raises(ValueError, match="unknown item"):
        Information(knows=("telepathy",))


def test_the_zero_dynamics_growth_over_a_long_window_is_a_carried_fit_equal_to_the_products_to_round_off():
    from rzda_compare.compiled.linear import LONG_WINDOW
    from rzda_compare.hydro_turbine import HydroTurbine

    model = HydroTurbine()
    ctrl = rc.LTIController([1.8124, -18.8558, 0.1523], [0.01, 1.0, 0.0], model=model)
    rng = np.random.default_rng(2)
    u = 0.011 + np.cumsum(rng.normal(0.0, 1e-5, (2, 20000, 1)), axis=1)
    u[:, 12000:] += 1e-4 * np.expm1(0.25 * 0.001 * np.arange(8000))[None, :, None]  # growth at the zeros' rate
    record = {"t": np.arange(500) * 0.001, "u_p": u[0, :500], "y": np.zeros((500, 1))}
    out = {}
    for backend in ("numpy", "compiled"):
        d = make_detector("zero_dynamics_growth")
        d.reset(DetectorSetup(model=model, controller=ctrl, n_runs=2, Ts=0.001, x_design=(0.0,), backend=backend,
                              commissioning=record))
        assert d.n_window_ == 8000 > LONG_WINDOW
        out[backend] = np.concatenate([d.run(u[:, :9000], u[:, :9000]), d.run(u[:, 9000:], u[:, 9000:])], axis=1)
    scale = np.abs(out["numpy"]).max()
    assert scale > 1e-5
    np.testing.assert_allclose(out["compiled"], out["numpy"], rtol=0, atol=1e-10 * scale)
