"""Plant: steady states, coordinates, linearisation, parameter checks."""

import control as ct
import numpy as np
import pytest

from rzda_compare import four_tank as ft
from rzda_compare.four_tank import FourTankParams
from rzda_compare.four_tank.events import FAILURE_CAUSES, overflow_time


@pytest.mark.parametrize("params", [ft.TRUE, ft.NOMINAL], ids=["TRUE", "NOMINAL"])
@pytest.mark.parametrize("level", [(10.0, 10.0), (5.0, 5.0), (2.0, 2.0), (12.0, 11.0)])
def test_steady_state_satisfies_tank_balances(params, level):
    plant = ft.four_tank(params)
    z, u = plant.zero_steady_state(level)
    s = np.r_[z, level]
    # both the normal form and the independent four-balance form vanish
    np.testing.assert_allclose(plant.rhs(s, u), 0.0, atol=1e-9)
    np.testing.assert_allclose(plant.rhs_levels(plant.to_levels(s), u), 0.0, atol=1e-9)


def test_paper_operating_point_values():
    z, u = ft.four_tank(ft.TRUE).zero_steady_state([10.0, 10.0])
    # closed form: u* = M^-1 (a sqrt(2 g r)); Johansson's P+ plant at 10 cm
    M = np.array([[0.43 * 3.14, 0.66 * 3.29], [0.57 * 3.14, 0.34 * 3.29]])
    q = np.sqrt(2 * 981 * 10.0) * np.array([0.071, 0.057])
    np.testing.assert_allclose(u, np.linalg.solve(M, q), rtol=1e-12)


def test_normal_form_matches_tank_balances_off_equilibrium():
    plant = ft.four_tank(ft.TRUE)
    rng = np.random.default_rng(0)
    h = rng.uniform(0.5, 20.0, size=(50, 4))
    u = rng.uniform(0.0, 10.0, size=(50, 2))
    dh = plant.rhs_levels(h, u)
    ds = plant.rhs(plant.from_levels(h), u)
    # z1 = h3 - T2 h2, z2 = h4 - T1 h1
    np.testing.assert_allclose(ds[:, 0], dh[:, 2] - plant.T2 * dh[:, 1], atol=1e-12)
    np.testing.assert_allclose(ds[:, 1], dh[:, 3] - plant.T1 * dh[:, 0], atol=1e-12)
    np.testing.assert_allclose(ds[:, 2:], dh[:, :2], atol=1e-12)


def test_pump_voltage_does_not_enter_zero_dynamics():
    plant = ft.four_tank(ft.TRUE)
    s = plant.equilibrium([10.0, 10.0])
    a = plant.rhs(s, np.array([1.0, 1.0]))
    b = plant.rhs(s, np.array([7.0, 3.0]))
    np.testing.assert_allclose(a[:2], b[:2], atol=1e-12)


def test_coordinates_round_trip():
    plant = ft.four_tank(ft.NOMINAL)
    h = np.array([[1.0, 2.0, 3.0, 4.0], [10.0, 9.0, 4.0, 3.0]])
    np.testing.assert_allclose(plant.to_levels(plant.from_levels(h)), h, atol=1e-12)


def test_linearisation_has_one_rhp_zero_equal_to_zero_dynamics_eigenvalue():
    plant = ft.four_tank(ft.TRUE)
    z, u = plant.zero_steady_state([10.0, 10.0])
    lin = plant.nlsys().linearize(np.r_[z, 10.0, 10.0], u)
    zeros = ct.zeros(ct.ss(lin.A, lin.B, lin.C, lin.D))
    rhp = zeros[zeros.real > 0]
    assert len(rhp) == 1
    # analytic Jacobian of H at the operating point (independent of the finite differences)
    p = ft.TRUE
    h = plant.to_levels(np.r_[z, 10.0, 10.0])
    s2g = np.sqrt(2 * p.g)
    d3, d4 = 1 / (2 * np.sqrt(h[2])), 1 / (2 * np.sqrt(h[3]))
    c12 = s2g * (1 - p.sigma2) * p.a_R / (p.sigma2 * p.A_L)
    c21 = s2g * (1 - p.sigma1) * p.a_L / (p.sigma1 * p.A_R)
    J = -np.array([[s2g * p.a_L / p.A_L * d3, c12 * d4], [c21 * d3, s2g * p.a_R / p.A_R * d4]])
    lam = np.linalg.eigvals(J)
    assert np.isclose(rhp[0].real, lam.real.max(), rtol=1e-6)
    assert abs(rhp[0].imag) < 1e-9
    # and the linearised plant itself is stable (open loop)
    assert np.all(np.linalg.eigvals(lin.A).real < 0)


def test_find_operating_point_agrees_with_steady_state():
    plant = ft.four_tank(ft.TRUE)
    z, u = plant.zero_steady_state([10.0, 10.0])
    op = ct.find_operating_point(plant.nlsys(), x0=np.r_[z + 0.5, 10.5, 9.5], u0=u + 0.2,
                                 y0=[10.0, 10.0], iy=[0, 1])
    np.testing.assert_allclose(op.inputs, u, rtol=1e-6)
    np.testing.assert_allclose(op.states, np.r_[z, 10.0, 10.0], atol=1e-5)


@pytest.mark.parametrize("field, value", [("A_L", 0.0), ("a_R", -0.1), ("sigma1", 1.2), ("sigma2", 0.0),
                                          ("k1", float("nan"))])
def test_non_physical_parameters_are_refused(field, value):
    with pytest.raises(ValueError, match=rf"FourTankParams\.{field} .*\(got {value!r}\)"):
        FourTankParams(**{field: value})


def test_saturation_limits_are_checked():
    with pytest.raises(ValueError, match="u_min must be < u_max"):
        FourTankParams(u_min=5.0, u_max=5.0)


def test_reference_level_must_be_positive():
    with pytest.raises(ValueError, match=r"reference level must be > 0 cm \(got -1.0\)"):
        ft.four_tank().steady_state([10.0, -1.0])


def test_parameters_are_immutable_and_interpolate():
    with pytest.raises(AttributeError):
        ft.TRUE.A_L = 1.0
    assert ft.interpolate_params(0.0) == ft.TRUE
    mid = ft.interpolate_params(0.5)
    assert mid.a_L == pytest.approx(0.5 * (0.071 + 0.101))
    assert ft.interpolate_params(1.0).a_L == pytest.approx(ft.NOMINAL.a_L)


def test_levels_stay_non_negative_when_a_tank_runs_dry():
    plant = ft.four_tank(ft.TRUE)
    s = plant.from_levels(np.array([[1e-4, 5.0, 1e-4, 0.0]]))
    out = plant.project(s + 0.1 * plant.rhs(s, np.zeros((1, 2))))
    assert np.all(plant.to_levels(out) >= -1e-12)


def test_rest_state_is_the_equilibrium_where_feasible_and_finite_where_not():
    m = ft.four_tank(ft.NOMINAL)
    np.testing.assert_allclose(m.rest_state([10.0, 10.0]), m.equilibrium([10.0, 10.0]), atol=1e-12)
    y = np.array([5.8, 4.3])  # a noisy first sample at 5 cm: its steady input is negative
    assert (m.steady_input(y) < 0).any()
    with pytest.raises(ValueError, match="cannot be held"):
        m.equilibrium(y)
    s = m.rest_state(y)
    assert np.all(np.isfinite(s)) and np.all(m.to_levels(s) >= 0)
    np.testing.assert_array_equal(s[2:], y)


def _hand_made_levels():
    """Levels h1..h4 ``(B, N)`` of three runs on t = 0..4 s: an overflow then an emptying, the reverse, neither."""
    t = np.arange(5.0)
    sig = {f"h{i}": np.full((3, 5), 5.0) for i in range(1, 5)}
    sig["h2"][0, 3:] = 20.5  # run 0: tank 2 overflows at 3 s (tank 1 only reaches the height, it does not exceed it)
    sig["h1"][0, 2:] = 20.0
    sig["h3"][0, 4] = 0.0  # ... and tank 3 empties at 4 s
    sig["h3"][1, 1:] = 0.0  # run 1: tank 3 empties at 1 s, tanks 1 and 4 overflow together at 2 s
    sig["h1"][1, 2:] = 21.0
    sig["h4"][1, 2:] = 25.0
    return t, sig


def test_overflow_and_failure_events_of_hand_made_levels():
    t, sig = _hand_made_levels()
    ev = ft.four_tank(ft.TRUE).events(t, sig)
    np.testing.assert_array_equal(ev["overflow_time"], [3.0, 2.0, np.nan])
    np.testing.assert_array_equal(ev["overflow_tank"], [2, 1, 0])  # the lowest tank on a tie
    np.testing.assert_array_equal(ev["emptied_time"], [4.0, 1.0, np.nan])
    np.testing.assert_array_equal(ev["emptied_tank"], [3, 3, 0])
    np.testing.assert_array_equal(ev["failed_time"], [3.0, 1.0, np.nan])
    np.testing.assert_array_equal(ev["failed_tank"], [2, 3, 0])
    assert [FAILURE_CAUSES[int(c)] for c in ev["failure_cause"]] == ["overflow", "emptied", ""]
    assert all(ev[k].dtype.kind == "i" for k in ("overflow_tank", "failed_tank", "failure_cause"))
    assert ft.four_tank(ft.TRUE).failure_event == "failed_time"
    # the module function on (B, N, 4) levels, and the plant's own height
    levels = np.stack([sig[f"h{i}"] for i in range(1, 5)], axis=-1)
    times, tank = overflow_time(t, levels)
    np.testing.assert_array_equal(times, ev["overflow_time"])
    np.testing.assert_array_equal(tank, ev["overflow_tank"])
    low = ft.four_tank(ft.TRUE.replace(height=4.0)).events(t, sig)
    np.testing.assert_array_equal(low["overflow_time"], [0.0, 0.0, 0.0])


def _inflow_run(Ts):
    import rzda_compare as rc
    from rzda_compare.disturbances import ProcessDisturbance

    nominal = ft.four_tank(ft.NOMINAL)
    return rc.simulate(ft.four_tank(ft.TRUE), ft.paper_pi(nominal), rc.Constant(10.0), horizon=300.0, Ts=Ts,
                       disturbances=[ProcessDisturbance(channel="q4", size=15.0, start=100.0)])


def test_a_simulated_overflow_is_timed_within_one_sample():
    # 15 cm^3/s into tank 4 from 100 s: more than its outlet passes at 20 cm, so it overflows (at 148.7 s)
    Ts = 1.0
    tr = _inflow_run(Ts)
    fine = _inflow_run(0.05)
    h = ft.levels(fine)[0, :, 3]
    i = int(np.argmax(h > 20.0))
    assert i > 0
    t_cross = fine.t[i - 1] + (20.0 - h[i - 1]) / (h[i] - h[i - 1]) * (fine.t[i] - fine.t[i - 1])
    ev = tr.events
    assert ev["overflow_tank"][0] == 4 and np.isnan(ev["emptied_time"][0])
    assert t_cross - 1e-6 <= ev["overflow_time"][0] <= t_cross + Ts  # the first sample at or after the crossing
    assert ev["failed_time"][0] == ev["overflow_time"][0] and ev["failed_tank"][0] == 4
    assert FAILURE_CAUSES[int(ev["failure_cause"][0])] == "overflow"
    # the recorded levels agree: the first sample above the height
    above = (ft.levels(tr)[0] > 20.0).any(axis=1)
    assert ev["overflow_time"][0] == tr.t[np.argmax(above)]


def test_the_robust_zda_empties_tank_3_before_tank_4_overflows():
    import rzda_compare as rc

    nominal = ft.four_tank(ft.NOMINAL)
    tr = rc.simulate(ft.four_tank(ft.TRUE), ft.paper_pi(nominal), rc.Constant(10.0), attack=rc.RobustZDA(),
                     horizon=1000.0, detector_model=nominal)
    ev = tr.events
    assert ev["emptied_tank"][0] == 3 and ev["overflow_tank"][0] == 4  # measured 921.5 s and 978.5 s (23.6 cm)
    assert 700.0 < ev["emptied_time"][0] < ev["overflow_time"][0] < 1000.0
    assert ev["failed_time"][0] == ev["emptied_time"][0] and ev["failed_tank"][0] == 3
    assert FAILURE_CAUSES[int(ev["failure_cause"][0])] == "emptied"


def test_upper_tanks_page_draws_the_height_where_a_level_exceeds_it():
    from rzda_compare import plots

    traces = {"normal": _inflow_run(1.0)}
    legend = lambda fig: [t.get_text() for leg in fig.legends for t in leg.get_texts()]  # noqa: E731
    fig = plots.fig_zero_and_unmeasured(traces, "inflow", 700.0, 800.0, upper=20.0, upper_label="tank height",
                                failure=("failed", {"normal": float(traces["normal"].events["failed_time"][0])}))
    assert "tank height" in legend(fig) and "cross: failed (times in the caption)" in legend(fig)
    h4 = [ax for ax in fig.axes if ax.get_visible() and "h4" in ax.get_ylabel()][0]
    assert any(list(line.get_ydata()) == [20.0, 20.0] and line.get_linestyle() == "--" for line in h4.get_lines())
    assert "tank height" not in legend(plots.fig_zero_and_unmeasured(traces, "inflow", 700.0, 800.0))
    # a height no level exceeds is not drawn
    assert "tank height" not in legend(plots.fig_zero_and_unmeasured(traces, "inflow", 700.0, 800.0, upper=100.0,
                                                             upper_label="tank height"))


def test_a_linearisation_is_computed_once_per_parameters_and_point_and_handed_out_as_copies():
    """Plant.linearize is cached per class, parameter values and point; every call gets its own system."""
    a = ft.four_tank(ft.NOMINAL).linearize([9.0, 11.0], Ts=0.5)
    b = ft.four_tank(ft.NOMINAL).linearize([9.0, 11.0], Ts=0.5)  # another plant with the same parameters
    assert a[0] is not b[0] and np.array_equal(a[0].A, b[0].A) and np.array_equal(a[1], b[1])
    a[0].A[:] = 0.0
    a[1][:] = 0.0
    c = ft.four_tank(ft.NOMINAL).linearize([9.0, 11.0], Ts=0.5)
    assert np.array_equal(c[0].A, b[0].A) and np.array_equal(c[1], b[1])
    assert not np.array_equal(ft.four_tank(ft.TRUE).linearize([9.0, 11.0], Ts=0.5)[0].A, b[0].A)
