"""Attacks: the robust ZDA's maps, its onset value, and no state kept between runs."""

import numpy as np
import pytest

import rzda_compare as rc
from rzda_compare import four_tank as ft


def _setup(n_runs=1):
    return rc.AttackSetup(model=ft.four_tank(ft.NOMINAL), Ts=0.25, n_runs=n_runs)


def test_alpha_at_onset_is_small_not_zero_and_grows():
    # with the corrected second term alpha(onset) = u*(delta0 + z*) - u*(z*): at delta0 = 0.05 cm along
    # the unstable eigenvector this is (0.027, -0.031) V, not a step of volts (the printed form's)
    att = rc.RobustZDA().reset(_setup())
    r = np.array([10.0, 10.0])
    a0 = att.signal(700.0, r, r[None])[0]
    np.testing.assert_allclose(a0, [0.0267, -0.0307], atol=5e-4)
    for _ in range(400):
        att.advance(700.0, r[None], r[None])
    assert np.abs(att.signal(800.0, r, r[None])).max() > 5 * np.abs(a0).max()


def test_the_attack_map_is_the_normal_forms_input_difference():
    nominal = ft.four_tank(ft.NOMINAL)
    att = rc.RobustZDA().reset(_setup())
    r = np.array([10.0, 10.0])
    a0 = att.signal(700.0, r, r[None])[0]
    nf = nominal.normal_form()
    z = nf.z_star(r)
    delta = 0.05 * nf.unstable_direction(r)
    np.testing.assert_allclose(a0, nf.u_star(z + delta, r) - nf.u_star(z, r), rtol=1e-12, atol=1e-15)
    assert (nominal.signals(nf.state(z + delta, r))["h3"] < nominal.signals(nf.state(z, r))["h3"])  # lowers h3


@pytest.mark.parametrize("attack", [rc.RobustZDA(), rc.DisclosureZDA(), rc.DisclosureZDA(drive="reference")],
                         ids=["robust_zda", "disclosure_output", "disclosure_reference"])
def test_a_reused_attack_object_gives_the_same_signal(attack):
    # before the Attack contract a DisclosureZDA kept its pre-onset average of u_p between runs
    plant, nominal = ft.four_tank(ft.TRUE), ft.four_tank(ft.NOMINAL)
    kw = dict(horizon=760.0, attack=attack, detector_model=nominal, noise=rc.MeasurementNoise(std=0.05))
    first = rc.simulate(plant, ft.paper_pi(nominal), rc.Constant(10.0), **kw).alpha
    second = rc.simulate(plant, ft.paper_pi(nominal), rc.Constant(10.0), **kw).alpha
    np.testing.assert_array_equal(first, second)


def test_window_and_declared_parameters():
    with pytest.raises(rc.ParamError, match=r"attack.onset: must be < attack.end \(got 900 >= 800\)"):
        rc.RobustZDA.validate_params({"onset": 900.0, "end": 800.0, "delta0": 0.05}, "attack")
    with pytest.raises(rc.ParamError, match=r"attack.delta0: is required"):  # the plant's default: see the spec
        rc.RobustZDA.validate_params({"onset": 700.0, "end": 800.0}, "attack")
    with pytest.raises(rc.ParamError, match=r"attack.tau: must be > 0 s \(got 0\)"):
        rc.DisclosureZDA.validate_params({"tau": 0.0, "onset": 700.0, "end": 800.0, "delta0": 0.05}, "attack")
    with pytest.raises(rc.NotResetError, match="RobustZDA.signal"):
        rc.RobustZDA().signal(0.0, np.zeros(2), np.zeros((1, 2)))


def test_a_minimum_phase_model_has_no_direction_to_grow_along():
    att = rc.RobustZDA().reset(rc.AttackSetup(model=ft.FourTank.from_spec("P- nominal")))
    with pytest.raises(rc.PlantError, match="minimum phase"):
        att.signal(700.0, np.array([10.0, 10.0]), np.full((1, 2), 10.0))


def test_the_disclosure_attack_on_a_plant_without_closed_forms_is_refused_before_running():
    with pytest.raises(rc.SpecError, match=r"^attack.kind: DisclosureZDA needs the output dynamics F .* VanDeVusse"):
        rc.spec.load_study({"name": "d", "plant": {"kind": "van_de_vusse"}, "reference": {"level": 1.117},
                            "attack": {"kind": "disclosure_zda"}})


def _filtered_runs(plant_kind, **kw):
    from rzda_compare.filtered_disclosure import FilteredDisclosureZDA

    plant, nominal = ft.four_tank(plant_kind), ft.four_tank(ft.NOMINAL)
    out = {}
    for name, a in (("robust", rc.RobustZDA(onset=700.0, end=1000.0, delta0=0.05)),
                    ("filtered", FilteredDisclosureZDA(onset=700.0, end=1000.0, delta0=0.05, **kw))):
        out[name] = rc.simulate(plant, ft.paper_pi(nominal), rc.Constant(10.0), horizon=1000.0, attack=a,
                                detector_model=nominal)
    return out


def test_the_filtered_disclosure_form_on_the_exact_model_is_a_zero_dynamics_attack():
    runs = _filtered_runs(ft.NOMINAL)
    f, r = runs["filtered"], runs["robust"]
    t = f.t
    assert np.all(f.alpha[0, t == 700.0] == 0.0)  # the filter starts at alpha = 0
    # it moves the zero state the way the robust ZDA does and empties tank 3 within 10 s of it
    assert f.z[0, t == 850.0, 0] < f.z[0, t == 699.0, 0] - 1.0 and r.z[0, t == 850.0, 0] < r.z[0, t == 699.0, 0] - 1.0
    assert abs(float(f.events["failed_time"][0]) - float(r.events["failed_time"][0])) < 10.0
    win = (t >= 700.0) & (t < 850.0)
    assert np.abs(f.y[0, win] - 10.0).max() < 0.05  # the output stays within 0.05 cm for 150 s


def test_the_filtered_disclosure_form_under_mismatch_hides_better_than_the_open_loop_attack():
    runs = _filtered_runs(ft.TRUE)
    t = runs["robust"].t
    win = (t >= 700.0) & (t < 850.0)
    dev = {k: float(np.abs(tr.y[0, win] - 10.0).max()) for k, tr in runs.items()}
    # measured: 0.030 cm against 0.336 cm; its feedback cancels what the nominal model gets wrong
    assert dev["filtered"] < 0.2 * dev["robust"]


def test_the_filtered_disclosure_form_adds_nothing_at_rest_under_mismatch():
    from rzda_compare.filtered_disclosure import FilteredDisclosureZDA

    plant, nominal = ft.four_tank(ft.TRUE), ft.four_tank(ft.NOMINAL)
    a = FilteredDisclosureZDA(onset=700.0, end=1000.0, delta0=[0.0, 0.0])  # no offset: nothing to drive
    tr = rc.simulate(plant, ft.paper_pi(nominal), rc.Constant(10.0), horizon=1000.0, attack=a, detector_model=nominal)
    # the discrepancy of the loop at rest (volts under the paper's mismatch) is not cancelled: the input stays put
    assert np.abs(tr.alpha[0]).max() < 1e-6


def test_the_filtered_disclosure_attack_under_its_old_module_is_found_with_a_deprecation_warning():
    import rzda_compare.disclosure_attack as old
    from rzda_compare.filtered_disclosure import FilteredDisclosureZDA

    with pytest.warns(DeprecationWarning, match="moved to rzda_compare.filtered_disclosure"):
        assert old.FilteredDisclosureZDA is FilteredDisclosureZDA
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        old.nothing  # noqa: B018
