"""The model-free baseline: a causal moving average of the plant input, checked against np.convolve."""

import numpy as np
import pytest

import rzda_compare as rc
from rzda_compare.detectors.input_drift import InputDrift
from rzda_compare.testing import contract_setup


def _setup(n_runs=3):
    return contract_setup(n_runs, commissioning=True)


def _by_hand(u, w, u_ref):
    """Causal moving average of each run and channel (the first w - 1 samples over what is there), minus u_ref."""
    B, N, m = u.shape
    out = np.empty_like(u)
    count = np.minimum(np.arange(1, N + 1), w)
    for b in range(B):
        for j in range(m):
            out[b, :, j] = np.convolve(u[b, :, j], np.ones(w))[:N] / count - u_ref[j]
    return out


def _inputs(n_runs=3, N=200, seed=1):
    rng = np.random.default_rng(seed)
    u = 3.0 + 0.1 * rng.standard_normal((n_runs, N, 2))
    u[:, 120:] += [0.5, -0.2]  # a step in the input's mean
    return u, 10.0 + rng.standard_normal((n_runs, N, 2))


@pytest.mark.parametrize("window, w", [(2.0, 8), (0.25, 1), (0.1, 1), (20.0, 80)])
def test_residual_is_the_moving_average_of_the_input(window, w):
    u, y = _inputs()
    setup = _setup()
    det = InputDrift(window=window).reset(setup)
    assert det.n_window_ == w
    u_ref = setup.commissioning["u_p"].mean(axis=0)
    np.testing.assert_allclose(det.run(u, y), _by_hand(u, w, u_ref), atol=1e-12)


def test_continues_across_calls_and_ignores_the_output():
    u, y = _inputs()
    whole = InputDrift(window=2.0).reset(_setup()).run(u, y)
    det = InputDrift(window=2.0).reset(_setup())
    parts = np.concatenate([det.run(u[:, :5], y[:, :5]), det.run(u[:, 5:77], y[:, 5:77]),
                            np.stack([det.update(u[:, k], y[:, k]) for k in range(77, 200)], axis=1)], axis=1)
    np.testing.assert_allclose(parts, whole, atol=1e-12)
    other_y = InputDrift(window=2.0).reset(_setup()).run(u, -y)
    assert np.array_equal(other_y, whole)  # u_p only


def test_a_step_in_the_input_mean_is_reached_after_one_window():
    u = np.full((1, 200, 2), 3.0)
    u[:, 120:] += [0.5, -0.2]
    setup = _setup(1)
    r = InputDrift(window=2.0).reset(setup).run(u, np.zeros_like(u))[0] - (3.0 - setup.commissioning["u_p"].mean(0))
    np.testing.assert_allclose(r[:120], 0.0, atol=1e-12)
    np.testing.assert_allclose(r[127:], [[0.5, -0.2]] * 73, atol=1e-12)
    np.testing.assert_allclose(r[123], [0.25, -0.1], atol=1e-12)  # half the window after the step


def test_window_must_be_positive():
    with pytest.raises(ValueError, match=r"InputDrift.window must be > 0 s \(got 0.0\)"):
        InputDrift(window=0.0).reset(_setup(1))
    with pytest.raises(ValueError, match="params.window: must be > 0 s"):
        InputDrift.validate_params({"window": -1.0})


def test_the_baseline_is_the_commissioning_mean_not_the_run_start():
    # a plant that moved since commissioning (its input is 0.4 V higher from the first sample) shows as a change
    setup = _setup(1)
    u_ref = setup.commissioning["u_p"].mean(axis=0)
    u = np.broadcast_to(u_ref + 0.4, (1, 100, 2)).copy()
    r = InputDrift(window=2.0).reset(setup).run(u, np.zeros_like(u))
    np.testing.assert_allclose(r, 0.4, atol=1e-12)
    with pytest.raises(ValueError, match="learns from commissioning data"):
        InputDrift().reset(contract_setup(1))


@pytest.mark.parametrize("plant", ["four_tank", "van_de_vusse"])
def test_the_window_sums_are_numpys_sum_over_the_window_view(plant):
    """The moving average's numbers are those of numpy's sum over the sliding window (its order of addition
    depends on the layout: sequential with several inputs, the four-tank's two pumps; pairwise with one, the
    reactor's feed)."""
    from rzda_compare.detector import DetectorSetup
    from rzda_compare.registry import resolve

    model = resolve("plant", plant)()
    m = model.n_inputs
    u = np.random.default_rng(m).normal(5.0, 1.0, (3, 600, m))
    y = np.ones((3, 600, model.n_outputs))
    ctrl = rc.PIController([1.0] * m, [0.1] * m, model)
    det = InputDrift(window=20.0)
    det.reset(DetectorSetup(model=model, controller=ctrl, n_runs=3,
                            commissioning={"t": np.arange(100) * 0.25, "u_p": u[0, :100], "y": y[0, :100]}))
    w = det.n_window_
    seq = np.concatenate([np.zeros((3, w - 1, m)), u], axis=1)
    want = np.lib.stride_tricks.sliding_window_view(seq, w, axis=1).sum(axis=-1)
    np.testing.assert_array_equal(det.run(u, y), want / np.minimum(np.arange(1, 601), w)[None, :, None] - det.u_ref_)


def test_a_long_window_is_a_compiled_moving_sum_equal_to_numpys_to_round_off_and_the_same_in_pieces():
    from rzda_compare.compiled.linear import LONG_WINDOW
    from rzda_compare.detector import DetectorSetup
    from rzda_compare.hydro_turbine import HydroTurbine

    model = HydroTurbine()
    ctrl = rc.LTIController([1.8124, -18.8558, 0.1523], [0.01, 1.0, 0.0], model=model)
    u = 0.011 + np.cumsum(np.random.default_rng(1).normal(0.0, 1e-5, (2, 30000, 1)), axis=1)
    record = {"t": np.arange(500) * 0.001, "u_p": u[0, :500], "y": np.zeros((500, 1))}
    out = {}
    for backend, cuts in (("numpy", [0, 30000]), ("compiled", [0, 30000]), ("pieces", [0, 7, 12000, 30000])):
        det = InputDrift(window=20.0)
        det.reset(DetectorSetup(model=model, controller=ctrl, n_runs=2, Ts=0.001, commissioning=record,
                                backend="numpy" if backend == "numpy" else "compiled"))
        assert det.n_window_ == 20000 > LONG_WINDOW and (det._long is None) == (backend == "numpy")
        out[backend] = np.concatenate([det.run(u[:, a:b], u[:, a:b]) for a, b in zip(cuts[:-1], cuts[1:], strict=True)],
                                      axis=1)
    np.testing.assert_allclose(out["compiled"], out["numpy"], rtol=0, atol=1e-15)
    np.testing.assert_array_equal(out["pieces"], out["compiled"])
    assert np.abs(out["numpy"]).max() > 1e-4
