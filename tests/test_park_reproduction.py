"""Park et al.'s reproduction: the curves read off their PDFs agree with a continuous-time simulation of their
model, the as-wired tau sweep explains their 5 ms curve, and the study's numbers and pages come from its traces."""

from __future__ import annotations

import numpy as np
import pytest
from test_park_attack import _continuous, _park_blocks  # noqa: F401  (the published loop in continuous time)

from rzda_compare.hydro_turbine.park import PARK2019, comparison_rows, crossing, published
from rzda_compare.reproduction import get_reproduction


def test_every_published_figure_is_read():
    for fig, series in [("ZA_Freq_Uncertain", "NU"), ("ZA_Attack_Uncertain", "NU"), ("RZA_Valve_Uncertain", "LU"),
                        ("LU_RZA_tauVariation", "tau=0.005"), ("LU_Noisy", "LU")]:
        t, v = published(fig, series)
        assert len(t) > 300 and t.min() < 1.0 and np.all(np.diff(t) >= 0)
    with pytest.raises(KeyError, match="no published curve"):
        published("RZA_Valve_Uncertain", "XU")


def test_crossing_is_the_first_exit_after_the_onset():
    t = np.linspace(0.0, 10.0, 101)
    assert crossing(t, t - 5.0, -1.0, 1.0, after=0.0) == 0.0  # -5 is outside at once
    assert crossing(t, t - 5.0, -10.0, 1.0, after=0.0) == pytest.approx(6.0)
    assert np.isnan(crossing(t, 0 * t, -1.0, 1.0))


@pytest.mark.slow
@pytest.mark.parametrize("Th, preset", [(6.0, "LU")])
def test_the_published_valve_is_a_continuous_time_simulation_of_their_model(Th, preset):
    """Their RZA figures, read off the PDF, against solve_ivp of their blocks: the reading and the model agree."""
    t, valve, f = _continuous(Th, 0.001)
    pub = crossing(*published("RZA_Valve_Uncertain", preset), -1e9, 1.0, after=60.0)
    assert abs(crossing(t, valve, -1e9, 1.0, after=60.0) - pub) < 0.2


@pytest.mark.slow
def test_their_5_ms_curve_is_the_attack_whose_feedthrough_keeps_1_ms():
    """Power_system_RZA_tau.slx: the Gain alpha0/gn/tau^2 reads the global tau = 1 ms for every attack."""
    import control as ct
    from scipy.integrate import solve_ivp
    from test_park_attack import DEN, NUM

    from rzda_compare.hydro_turbine import HYDRO_LU, HYDRO_NU, HydroTurbine, bi_form

    gn = bi_form(HYDRO_NU)["gn"]
    att = _park_blocks(0.005)
    D = np.array([[0.0, -1.0 / gn / 0.001 ** 2]])  # as wired
    A, B, C = HydroTurbine(HYDRO_LU).matrices
    K = ct.ss(ct.tf(NUM, DEN))
    Ac, Bc, Cc, Dc = (np.atleast_2d(np.asarray(M, float)) for M in (K.A, K.B, K.C, K.D))
    Aa, Ba, Ca = (np.asarray(M, float) for M in (att.A, att.B, att.C))

    def f(t, s):
        x, xc, xa = s[:3], s[3:5], s[5:]
        y = C @ x
        on = t >= 60.0
        u_p = Cc @ xc + Dc @ (-y) + ((Ca @ xa + D[:, 1] * y) if on else 0.0)
        dxa = Aa @ xa + Ba @ np.concatenate([u_p, y]) if on else np.zeros(3)
        return np.concatenate([A @ x + B @ u_p, Ac @ xc + Bc @ (-y), dxa])

    s0 = np.concatenate([[0.011, 0.0, 0.0], np.zeros(2), [-0.001, 0.0, 0.0]])
    s60 = solve_ivp(f, (0.0, 60.0), s0, method="Radau", rtol=1e-9, atol=1e-12).y[:, -1]
    late = solve_ivp(f, (60.0, 140.0), s60, method="Radau", rtol=1e-8, atol=1e-11, t_eval=np.arange(60.0, 140.0, 0.01))
    for fig, row, low, high in (("LU_RZA_tauVariation", 2, -0.02, 0.02),
                                ("LU_RZA_Valve_tauVariation", 0, -1e9, 1.0)):
        pub = crossing(*published(fig, "tau=0.005"), low, high, after=60.0)
        assert abs(crossing(late.t, late.y[row], low, high, after=60.0) - pub) < 0.3


def test_the_reproduction_is_registered_and_the_four_tank_paper_stays_the_default():
    assert get_reproduction("park2019") is PARK2019
    assert get_reproduction().name == "behnia2025"
    assert [key for *_, key in PARK2019.notes()] == ["tau_gain", "start", "noise", "sampling", "unused"]


@pytest.mark.slow
def test_the_study_reproduces_the_published_numbers_and_draws_its_pages(tmp_path):
    """The shipped study at a coarser sample period (10 ms): its numbers beside the published ones, its pages."""
    from rzda_compare.report.folders import load_study_folder
    from rzda_compare.spec import read_spec_file
    from rzda_compare.study import run_study

    spec = read_spec_file("studies/park2019.toml")
    spec["sim"]["Ts"] = 0.01
    spec["detectors"] = [{"kind": "nominal_residual"}]  # the pages and numbers read the traces, not the detectors
    run_study(spec, tmp_path / "park2019", jobs=1, progress="none")
    st = load_study_folder(tmp_path / "park2019")
    rows = comparison_rows({"park2019": st})
    crossings = [r for r in rows if "jump" not in r[0]]
    assert len(crossings) == 12 and len(rows) == 15
    for what, preset, pub, mine in rows:  # the package's start at rest does not jump (theirs does, by ~0.5 on NU)
        if "jump" in what:
            assert abs(float(mine)) < 0.01 and (preset != "NU" or float(pub) > 0.4), (what, preset, pub, mine)
    for what, preset, pub, mine in crossings:
        if pub == "stays inside" or mine == "stays inside":
            assert pub == mine, (what, preset, pub, mine)
        else:
            assert abs(float(pub) - float(mine)) < 0.3, (what, preset, pub, mine)
    ((key, contents, make, cap),) = PARK2019.pages({"park2019": st})
    assert key == "park2019/park/uncertainty" and "NU, SU, LU" in cap
    fig = make()
    assert len(fig.axes) == 6
