"""Suggested PI gains for a new plant (rzda_compare.control.tuning), checked by the closed loop's poles."""

import numpy as np
import pytest

from rzda_compare import four_tank as ft
from rzda_compare.control import PIController, closed_loop_poles, suggest_pi
from rzda_compare.van_de_vusse import VanDeVusse


@pytest.mark.parametrize("plant, y", [(ft.four_tank(ft.TRUE), [10.0, 10.0]), (VanDeVusse.from_spec("literature"),
                                                                            [1.117])])
def test_the_suggested_gains_stabilise_the_linearised_loop_with_the_stated_margin(plant, y):
    s = suggest_pi(plant, y)
    poles = closed_loop_poles(plant, PIController(s.kp, s.ki, plant), y)  # python-control's linearisation
    assert s.slowest_pole < 0 and s.margin == -s.slowest_pole
    assert poles.real.max() == pytest.approx(s.slowest_pole, rel=1e-9, abs=1e-12)
    sys, _, _ = plant.linearize(y)
    G0 = -np.asarray(sys.C) @ np.linalg.solve(np.asarray(sys.A), np.asarray(sys.B))
    assert np.allclose(s.static_gain, G0)


def test_a_plant_no_searched_pi_stabilises_is_said_so():
    from rzda_compare.hydro_turbine import HydroTurbine

    with pytest.raises(ValueError, match=r"no decentralised PI of the searched family stabilises the linear loop"):
        suggest_pi(HydroTurbine.from_spec("NU"), [0.0])


def test_a_plant_given_as_the_first_argument_of_the_pi_says_where_it_goes():
    plant = ft.four_tank(ft.TRUE)
    with pytest.raises(TypeError, match=r"PIController\(kp, ki, model\): the plant is the model"):
        PIController(plant, [1.0, 1.0], [0.01, 0.01])


def test_rzda_plant_suggest_pi_prints_the_gains_and_the_decay_rate(capsys):
    from rzda_compare.cli import main

    assert main(["plant", "van_de_vusse", "--suggest-pi"]) == 0
    out = capsys.readouterr().out
    assert "suggested PI (channel i on output i): kp = [" in out and "slowest pole of the linearised loop -" in out
