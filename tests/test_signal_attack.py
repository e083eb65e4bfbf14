"""The signal attack: injections on a basis of hat functions, one set of coefficients per run."""

import numpy as np
import pytest

import rzda_compare as rc
from rzda_compare import four_tank as ft
from rzda_compare.signal_attack import SignalAttack, hat_basis


def test_the_hat_basis_interpolates_the_knots_and_sums_to_one_on_the_window():
    t = np.arange(0.0, 1000.0, 0.25)
    phi = hat_basis(t, 700.0, 1000.0, 20)
    on = (t >= 700.0) & (t < 1000.0)
    assert np.allclose(phi[on].sum(axis=1), 1.0) and np.all(phi[~on] == 0)
    at_knot = hat_basis(np.linspace(700.0, 1000.0, 20)[3:4], 700.0, 1000.0, 20)[0]
    assert at_knot[3] == 1.0 and np.count_nonzero(at_knot) == 1


def _loop():
    model = ft.four_tank(ft.NOMINAL)
    return model, ft.paper_pi(model)


def test_per_run_coefficients_on_the_compiled_loop_equal_the_numpy_loop_sample_by_sample():
    model, ctrl = _loop()
    rng = np.random.default_rng(0)
    a = SignalAttack(onset=300.0, end=500.0, n_basis=8, alpha=rng.normal(0, 0.2, (6, 8, 2)),
                     beta=rng.normal(0, 0.2, (6, 8, 2)), readback="command")
    runs = [rc.simulate(model, ctrl, rc.Constant(10.0), horizon=500.0, attack=a, noise=rc.MeasurementNoise(std=0.1),
                        run_ids=np.tile([0, 1, 2], 2), backend=b) for b in ("compiled", "numpy")]
    for name in ("y", "u_p", "u_m", "x", "alpha", "beta"):
        assert np.allclose(getattr(runs[0], name), getattr(runs[1], name), atol=1e-12, rtol=0), name


def test_a_run_id_given_twice_gets_the_same_noise_and_a_candidate_its_own_signal():
    model, ctrl = _loop()
    c = np.zeros((2, 8, 2))
    c[1, 3:] = 0.3  # the second candidate injects, the first does not
    a = SignalAttack(onset=300.0, end=500.0, n_basis=8, alpha=np.repeat(c, 2, axis=0))
    tr = rc.simulate(model, ctrl, rc.Constant(10.0), horizon=500.0, attack=a, noise=rc.MeasurementNoise(std=0.1),
                     run_ids=[4, 5, 4, 5])
    free = rc.simulate(model, ctrl, rc.Constant(10.0), horizon=500.0, noise=rc.MeasurementNoise(std=0.1),
                       run_ids=[4, 5])
    assert np.array_equal(tr.y[:2], free.y) and not np.allclose(tr.y[2:], free.y)
    assert np.allclose(tr.alpha[2:, -1], 0.0)  # the window ends at 500 s (exclusive)


def test_the_resources_follow_the_coefficients():
    assert SignalAttack(alpha=[[0.0, 0.0]] * 20).resources().writes == ("actuators",)
    assert SignalAttack(beta=[[0.0, 0.0]] * 20, readback="replay").resources().writes == ("sensors", "readback")


def test_coefficients_of_the_wrong_shape_are_refused_at_reset():
    model, _ = _loop()
    with pytest.raises(ValueError, match=r"SignalAttack.alpha must have shape \(20, 2\) or \(3, 20, 2\)"):
        SignalAttack(onset=300.0, end=500.0, alpha=np.zeros((5, 2))).reset(rc.AttackSetup(model=model, n_runs=3))


def test_with_coefficients_it_passes_the_attack_contract_on_every_shipped_plant():
    from rzda_compare.testing import check_attack, contract_loop, contract_plants, using_plant

    for plant in contract_plants():
        with using_plant(plant):
            model = contract_loop()[0]
            m, p = model.n_inputs, model.n_outputs
            a = SignalAttack(n_basis=6, alpha=np.full((6, m), 1e-3), beta=np.full((6, p), 1e-3), readback="command")
            failed = [r for r in check_attack(a) if not r["passed"]]
            assert not failed, (plant, failed)
