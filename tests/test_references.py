"""References: one value for every output, or one per output; checked against a plant where they meet it."""

import numpy as np
import pytest

import rzda_compare as rc
from rzda_compare import four_tank as ft
from rzda_compare.references import reference_for


def test_one_value_for_every_output_or_one_per_output():
    t = np.array([0.0, 100.0, 400.0])
    assert rc.Constant(10.0)(t).shape == (3, 1)
    assert rc.Constant([10.0, 8.0])(t).tolist() == [[10.0, 8.0]] * 3
    np.testing.assert_array_equal(reference_for(rc.Constant(10.0), 2)(t), np.full((3, 2), 10.0))
    steps = rc.Steps(levels=(5.0, 3.7), times=(300.0,))
    assert steps(t)[:, 0].tolist() == [5.0, 5.0, 3.7]
    assert rc.Sine(offset=1.0, amplitude=0.1, omega=0.05)(t).shape == (3, 1)
    assert rc.Ramp(start=1.0, stop=2.0, t0=0.0, t1=400.0)(t)[:, 0].tolist() == [1.0, 1.25, 2.0]


@pytest.mark.parametrize("kw, message", [
    (dict(levels=(1.0, 2.0), times=()), "one entry more than reference.times"),
    (dict(levels=(1.0, 2.0, 3.0), times=(500.0, 300.0)), "reference.times: must increase"),
    (dict(levels=(1.0, [2.0, 3.0]), times=(300.0,)), "every level as a number, or every level with the same length"),
])
def test_bad_steps_are_refused(kw, message):
    with pytest.raises(ValueError, match=message):
        rc.Steps(**kw)


def test_the_engine_refuses_a_reference_outside_the_plants_range():
    plant = ft.four_tank()
    with pytest.raises(ValueError, match=r"reference: h1 must lie in \(0, 20\] cm for FourTank \(got 0 at t = 301 s\)"):
        rc.simulate(plant, ft.paper_pi(), rc.Steps(levels=(10.0, 0.0), times=(300.0,)), horizon=400.0, Ts=1.0)


def test_step_times_are_those_of_a_steps_reference_however_wrapped():
    from rzda_compare.references import Constant, Shifted, Sine, Steps, step_times

    steps = Steps([0.0, 1.0, 2.0], [550.0, 800.0])
    assert step_times(reference_for(Shifted([10.0, 10.0], reference_for(steps, 2)), 2)) == (550.0, 800.0)
    assert step_times(Constant(10.0)) == () and step_times(Sine(10.0, 1.0, 0.01)) == ()
