"""The data-driven baseline: exact recovery of a known linear map, its residual, its commissioning record."""

import numpy as np
import pytest

import rzda_compare as rc
from rzda_compare import four_tank as ft
from rzda_compare.base import ParamError
from rzda_compare.detectors.data_driven import DataDriven
from rzda_compare.testing import contract_commissioning, contract_setup

#: a known FIR map y -> u: three output lags (L, p, m) and an intercept
H_TRUE = np.array([[[-0.75, 0.1], [0.02, 0.06]], [[0.3, -0.05], [0.0, 0.01]], [[-0.1, 0.0], [0.04, -0.02]]])
C_TRUE = np.array([3.1, 2.9])
#: a known ARX map: u[k] = c + H0 y[k] + H1 y[k-1] + G u[k-1]
ARX_H = H_TRUE[:2]
ARX_G = np.array([[[0.6, 0.1], [-0.05, 0.5]]])
TS = 0.25


def _fir(y):
    N = y.shape[0]
    u = np.broadcast_to(C_TRUE, (N, 2)).copy()
    for l in range(H_TRUE.shape[0]):
        u[l:] += y[:N - l] @ H_TRUE[l]
    return u


def _arx(y, u0):
    N = y.shape[0]
    u = np.empty((N, 2))
    u[0] = u0
    for k in range(1, N):
        u[k] = C_TRUE + y[k] @ ARX_H[0] + y[k - 1] @ ARX_H[1] + u[k - 1] @ ARX_G[0]
    return u


def _record(u, y):
    return {"t": TS * np.arange(u.shape[0]), "u_p": u, "y": y}


def _setup(record, n_runs=1):
    return contract_setup(n_runs).replace(commissioning=record)


def _outputs(seed, N=400):
    return 10.0 + np.random.default_rng(seed).standard_normal((N, 2))


def test_recovers_a_known_fir_map_exactly():
    y = _outputs(0)
    det = DataDriven(lags=3, ridge=0.0).reset(_setup(_record(_fir(y), y)))
    np.testing.assert_allclose(det.coef_y_, H_TRUE, atol=1e-10)
    np.testing.assert_allclose(det.intercept_, C_TRUE, atol=1e-8)
    assert det.coef_u_.shape == (0, 2, 2) and det.describe()["fit_residual_rms"] < 1e-10


def test_recovers_a_known_arx_map_exactly():
    y = _outputs(0)
    u = _arx(y, [3.0, 3.0])
    det = DataDriven(lags=2, input_lags=1, ridge=0.0).reset(_setup(_record(u, y)))
    np.testing.assert_allclose(det.coef_y_, ARX_H, atol=1e-10)
    np.testing.assert_allclose(det.coef_u_, ARX_G, atol=1e-10)
    np.testing.assert_allclose(det.intercept_, C_TRUE, atol=1e-8)


def test_a_small_ridge_barely_moves_an_exact_fit():
    y = _outputs(0)
    det = DataDriven(lags=3).reset(_setup(_record(_fir(y), y)))  # the default ridge, 1e-6
    np.testing.assert_allclose(det.coef_y_, H_TRUE, atol=1e-5)


def test_residual_is_zero_without_attack_and_the_offset_under_an_input_step():
    y0 = _outputs(0)
    det = DataDriven(lags=3, ridge=0.0).reset(_setup(_record(_fir(y0), y0), n_runs=2))
    y = np.stack([_outputs(1), _outputs(2)])  # fresh runs of the same relation
    u = np.stack([_fir(y[0]), _fir(y[1])])
    k0, offset = 3, np.array([0.05, -0.02])  # from sample 3 on, every regressor is inside the run
    clean = det.run(u, y)
    np.testing.assert_allclose(clean[:, k0:], 0.0, atol=1e-9)
    u_att = u.copy()
    u_att[:, 250:] += offset
    r = DataDriven(lags=3, ridge=0.0).reset(_setup(_record(_fir(y0), y0), n_runs=2)).run(u_att, y)
    np.testing.assert_allclose(r[:, k0:250], 0.0, atol=1e-9)
    np.testing.assert_allclose(r[:, 250:], np.broadcast_to(offset, (2, 150, 2)), atol=1e-9)


def test_with_past_inputs_the_residual_sees_only_the_increment_of_an_input_step():
    # an integrating controller in incremental form, u[k] = u[k-1] + c + H0 y[k] + H1 y[k-1] (a PI's structure)
    G = np.eye(2)[None]
    y0, y = _outputs(0), _outputs(5)

    def loop(y, offset, k_step):
        u_c, u_p = np.empty((y.shape[0], 2)), np.empty((y.shape[0], 2))
        u_c[0] = [3.0, 3.0]
        for k in range(y.shape[0]):
            if k:
                u_c[k] = 0.01 * C_TRUE + y[k] @ ARX_H[0] + y[k - 1] @ ARX_H[1] + u_c[k - 1] @ G[0]
            u_p[k] = u_c[k] + offset * (k >= k_step)
        return u_p

    det = DataDriven(lags=2, input_lags=1, ridge=0.0).reset(_setup(_record(loop(y0, 0.0, 0), y0)))
    np.testing.assert_allclose(det.coef_u_, G, atol=1e-9)
    offset = np.array([0.05, -0.02])
    r = det.run(loop(y, offset, 250)[None], y[None])[0]
    np.testing.assert_allclose(r[1:250], 0.0, atol=1e-9)
    np.testing.assert_allclose(r[250], offset, atol=1e-9)  # the step's first sample ...
    np.testing.assert_allclose(r[251:], 0.0, atol=1e-9)  # ... and nothing after: the residual is its increment


def test_identifies_the_proportional_gain_of_the_loop():
    # at a constant reference u[k] = const + kp (r - y[k]) + (integral of older errors): the weight of y[k] is -kp
    setup = contract_setup(1, quiet=True, commissioning=True)
    det = DataDriven(lags=1, ridge=0.0).reset(setup)
    np.testing.assert_allclose(det.coef_y_[0], -np.diag(ft.PAPER_KP), atol=2e-3)


def test_fit_window_selects_the_fitted_rows():
    y = _outputs(0)
    u = _fir(y)
    u[:100] += 1.0  # a disturbed start, outside the window
    rec = _record(u, y)
    det = DataDriven(lags=3, ridge=0.0, fit_window=[30.0, 100.0]).reset(_setup(rec))
    np.testing.assert_allclose(det.coef_y_, H_TRUE, atol=1e-10)
    with pytest.raises(ParamError, match=r"params.fit_window: must satisfy t0 < t1 \(got \[5.0, 5.0\]\)"):
        DataDriven.validate_params({"fit_window": [5.0, 5.0]})


def test_needs_the_commissioning_record():
    assert DataDriven.needs_commissioning and not DataDriven.oracle
    with pytest.raises(ValueError, match=r"DataDriven learns from commissioning data: it needs "
                                         r"DetectorSetup.commissioning"):
        DataDriven().reset(contract_setup(1))


@pytest.mark.parametrize("params, message", [
    ({"lags": 40}, r"the commissioning record gives 61 regression rows \(N = 100 samples, lags = 40, "
                   r"input_lags = 0, fit_window = None\); the fit has 81 unknowns"),
    ({"lags": 2, "fit_window": [0.0, 1.0]}, r"gives 3 regression rows .* the fit has 5 unknowns"),
    ({"lags": 0}, r"DataDriven.lags must be an integer >= 1 \(got 0\)"),
    ({"input_lags": 1.5}, r"DataDriven.input_lags must be an integer >= 0 \(got 1.5\)"),
])
def test_refuses_a_record_too_short_for_its_lags_and_bad_lags(params, message):
    y = _outputs(0, N=100)
    with pytest.raises(ValueError, match=message):
        DataDriven(**params).reset(_setup(_record(_fir(y), y)))


def test_the_contract_commissioning_record_is_another_run_of_the_loop():
    rec = contract_commissioning()
    setup = contract_setup(commissioning=True)
    u_p, y = rc.testing.contract_trace()
    assert rec["u_p"].shape == u_p.shape[1:] and rec["y"].shape == y.shape[1:]
    assert not np.allclose(rec["y"], y[0])  # other noise
    np.testing.assert_array_equal(setup.commissioning["y"], rec["y"])
    with pytest.raises(ValueError):  # read-only in the setup
        setup.commissioning["y"][0, 0] = 0.0


@pytest.mark.parametrize("record, message", [
    ({"t": TS * np.arange(10), "u_p": np.zeros((10, 3)), "y": np.zeros((10, 2))},
     r"DetectorSetup.commissioning\['u_p'\] must have shape \(10, 2\)"),
    ({"t": TS * np.arange(10), "u_p": np.zeros((10, 2)), "y": np.zeros(10)},
     r"DetectorSetup.commissioning\['y'\] must have shape \(10, 2\)"),
    ({"t": np.zeros((10, 1)), "u_p": np.zeros((10, 2)), "y": np.zeros((10, 2))},
     r"DetectorSetup.commissioning\['t'\] must be a 1-d array"),
    ({"t": 0.5 * np.arange(10), "u_p": np.zeros((10, 2)), "y": np.zeros((10, 2))},
     r"DetectorSetup.commissioning\['t'\] must be sampled every Ts = 0.25 s"),
    ({"t": TS * np.arange(10), "u_p": np.zeros((10, 2)), "y": np.r_[np.zeros((7, 2)), np.full((3, 2), np.nan)]},
     r"DetectorSetup.commissioning\['y'\] has a non-finite value at sample 7"),
])
def test_setup_checks_the_commissioning_record(record, message):
    with pytest.raises(ValueError, match=message):
        contract_setup(1).replace(commissioning=record)


def test_setup_commissioning_must_be_a_mapping_of_the_three_arrays():
    with pytest.raises(TypeError, match="DetectorSetup.commissioning must be a mapping with arrays 't'"):
        contract_setup(1).replace(commissioning={"u_p": np.zeros((3, 2)), "y": np.zeros((3, 2))})


@pytest.mark.parametrize("backend", ["numpy", "compiled"])
def test_the_predictors_filter_is_scipys_fir_to_round_off(backend):
    """The lagged sums are scipy.signal.lfilter's FIR (to round-off: lfilter's order is BLAS's, this one's fixed)."""
    from types import SimpleNamespace

    from scipy.signal import lfilter

    from rzda_compare.detectors.data_driven import DataDriven

    rng = np.random.default_rng(2)
    x, b, H = rng.normal(size=(3, 500)), rng.normal(size=4), 5
    d = DataDriven()
    d.setup_ = SimpleNamespace(backend=backend)
    np.testing.assert_allclose(d._fir(x, b, H), lfilter(b, [1.0], x, axis=1)[:, H:], rtol=1e-12, atol=1e-12)
