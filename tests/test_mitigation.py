"""The mitigator contract over every mitigator; the Scenario D baseline; the disclosure attack."""

import pickle

import numpy as np
import pytest

import rzda_compare as rc
from rzda_compare import four_tank as ft
from rzda_compare.detector import NotResetError
from rzda_compare.disclosure_attack import DisclosureZDA
from rzda_compare.mitigation import MitigatorSetup
from rzda_compare.mitigators import AdaptiveCompensator, NNRecovery

ALARM = rc.AlarmRule(window=(400.0, 700.0), floor=0.05)  # the four-tank's in-loop alarm

MITIGATORS = [NNRecovery(switch="always"), NNRecovery(variant="literal", switch="always"),
              AdaptiveCompensator()]
IDS = [repr(m) for m in MITIGATORS]
B = 3


def _setup(n_runs=B):
    m = ft.four_tank(ft.NOMINAL)
    return MitigatorSetup(model=m, controller=ft.paper_pi(m), Ts=0.25, n_runs=n_runs, reference=rc.Constant(10.0))


def _inputs(n=200, seed=0):
    rng = np.random.default_rng(seed)
    y = 10.0 + 0.05 * rng.standard_normal((B, n, 2))
    res = 0.1 * rng.standard_normal((B, n, 2))
    return y, res


def _drive(mit, y, res, baseline=None):
    return np.stack([mit.update(y[:, k], res[:, k], None, baseline) for k in range(y.shape[1])], axis=1)


@pytest.mark.parametrize("mit", MITIGATORS, ids=IDS)
def test_init_stores_parameters_and_clone_round_trips(mit):
    params = mit.get_params()
    assert type(mit)(**params).get_params() == params
    c = mit.clone()
    assert c is not mit and repr(c) == repr(mit) and not hasattr(c, "setup_")
    assert not [a for a in vars(type(mit)(**params)) if a.endswith("_")]


@pytest.mark.parametrize("mit", MITIGATORS, ids=IDS)
def test_update_before_reset_and_bad_input_name_the_mitigator_and_sample(mit):
    name = type(mit).__name__
    with pytest.raises(NotResetError, match=f"{name}.update\\(\\) called before reset"):
        mit.clone().update(np.full((B, 2), 10.0))
    m = mit.clone().reset(_setup())
    m.update(np.full((B, 2), 10.0))
    bad = np.full((B, 2), 10.0)
    bad[1, 0] = np.nan
    with pytest.raises(ValueError, match=f"{name}.update\\(\\) at sample 1: non-finite value in y"):
        m.update(bad)
    with pytest.raises(ValueError, match=f"{name}.update\\(\\) at sample 1: expected y of shape \\(3, 2\\)"):
        m.update(np.full((2, 2), 10.0))


@pytest.mark.parametrize("mit", MITIGATORS, ids=IDS)
def test_shapes_determinism_reset_and_batch(mit):
    y, res = _inputs()
    a = _drive(mit.clone().reset(_setup(), seed=1), y, res)
    assert a.shape == (B, y.shape[1], 2) and np.all(np.isfinite(a))
    np.testing.assert_allclose(_drive(mit.clone().reset(_setup(), seed=1), y, res), a, rtol=0, atol=1e-12)
    used = mit.clone().reset(_setup())
    _drive(used, y, res)
    used.reset(_setup())
    np.testing.assert_allclose(_drive(used, y, res), a, rtol=0, atol=1e-12)
    for b in range(B):
        one = _drive(mit.clone().reset(_setup(1)), y[b:b + 1], res[b:b + 1])
        np.testing.assert_allclose(one[0], a[b], rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("mit", MITIGATORS, ids=IDS)
def test_pickle_mid_run_continues_identically(mit):
    y, res = _inputs()
    m = mit.clone().reset(_setup())
    _drive(m, y[:, :100], res[:, :100])
    twin = pickle.loads(pickle.dumps(m))
    np.testing.assert_allclose(_drive(twin, y[:, 100:], res[:, 100:]), _drive(m, y[:, 100:], res[:, 100:]),
                               rtol=1e-9, atol=1e-12)


def test_the_onset_switch_is_an_oracle_and_needs_the_onset():
    assert NNRecovery(switch="onset").oracle and not NNRecovery().oracle
    with pytest.raises(ValueError, match="switch='onset' is an oracle: it needs MitigatorSetup.onset"):
        NNRecovery(switch="onset").reset(_setup())
    with pytest.raises(ValueError, match="NNRecovery.switch must be one of"):
        NNRecovery(switch="sometimes").reset(_setup())


def _attack_free_with_recovery_on(mit, horizon=1200.0, plant="P+"):
    """The attack-free loop with the recovery switched on at 700 s (an oracle switch on a null attack)."""
    from rzda_compare.detectors.nominal_residual import NominalResidual

    nominal = ft.FourTank.from_spec(f"{plant} nominal")
    ctrl = ft.paper_pi(nominal) if plant == "P+" else ft.p_minus_pi(nominal)
    kw = dict(horizon=horizon, noise=rc.MeasurementNoise(std=0.05), n_runs=2, detector=NominalResidual(),
              detector_model=nominal, alarm=ALARM)
    true, ref = ft.FourTank.from_spec(plant), rc.Constant(10.0)
    base = rc.simulate(true, ctrl, ref, **kw)
    # delta0 = 0: alpha is round-off (below 1e-9 V up to 1200 s; the copy sits on an unstable equilibrium)
    null = rc.RobustZDA(onset=700.0, end=horizon, delta0=[0.0, 0.0])
    return base, rc.simulate(true, ctrl, ref, mitigator=mit, attack=null, **kw)


@pytest.mark.parametrize("mit, bound", [(NNRecovery(switch="onset"), 0.1), (AdaptiveCompensator(), 0.05)],
                         ids=["nn_bias_aware", "adaptive"])
def test_switched_on_without_an_attack_a_recovery_moves_the_plant_by_about_the_noise(mit, bound):
    base, tr = _attack_free_with_recovery_on(mit)
    assert np.abs(tr.alpha).max() < 1e-6
    assert np.abs(tr.z_r).max() > 0  # it is on and acting
    # measured 0.064 cm (bias_aware NN) and 0.020 cm (adaptive) against sigma = 0.05 cm of noise
    assert np.abs(tr.x - base.x).max() < bound


def test_the_literal_recovery_switched_on_without_an_attack_learns_the_bias_and_moves_the_plant():
    base, tr = _attack_free_with_recovery_on(NNRecovery(variant="literal", switch="onset"))
    assert np.abs(tr.x - base.x).max() > 10.0  # measured 58 cm: the mismatch bias is learned as attack


@pytest.mark.slow
def test_the_pi_aware_error_keeps_the_loop_still_after_the_attack():
    # P+ scenario A on a 2400 s horizon: bias_aware drifts by 8.9 cm over 1800-2400 s, pi_aware 0.39 cm
    from rzda_compare.detectors.nominal_residual import NominalResidual

    nominal = ft.four_tank(ft.NOMINAL)
    out = {}
    for variant in ("bias_aware", "pi_aware"):
        tr = rc.simulate(ft.four_tank(ft.TRUE), ft.paper_pi(nominal), rc.Constant(10.0), horizon=2400.0,
                         detector=NominalResidual(), detector_model=nominal, alarm=ALARM,
                         mitigator=NNRecovery(variant=variant), attack=rc.RobustZDA())
        late = tr.t >= 1800
        out[variant] = np.abs(tr.x[0, late] - 10.0).max()
    assert out["bias_aware"] > 5.0
    assert out["pi_aware"] < 1.0


@pytest.mark.slow
def test_after_the_attack_the_nn_cancels_the_pi_integral_action_and_both_drift():
    # the known limitation of the paper's recovery when it keeps running: its error u_p - u_mc - b
    # contains every change of u_p the PI makes, so it cancels the PI's integral action; u_c and z_r
    # ramp together while u_p = u_c - z_r stays bounded.  On P- (minimum phase) both run away.
    from rzda_compare.detectors.nominal_residual import NominalResidual

    nominal = ft.FourTank.from_spec("P- nominal")
    tr = rc.simulate(ft.FourTank.from_spec("P-"), ft.p_minus_pi(nominal), rc.Constant(10.0), horizon=2400.0,
                     detector=NominalResidual(), detector_model=nominal, alarm=ALARM,
                     mitigator=NNRecovery(switch="onset"), attack=rc.RobustZDA(delta0=[-0.05, 0.0]))
    late = tr.t >= 2300
    assert np.abs(tr.z_r[0, late, 0]).min() > 100.0 and np.abs(tr.u_c[0, late, 0]).min() > 100.0  # measured 500 V
    assert np.abs(tr.u_p[0, late]).max() <= 10.0
    assert np.abs(tr.u_c[0, late, 0] - tr.z_r[0, late, 0] - tr.u_p[0, late, 0]).max() < 1e-9 + 10.0


def test_scenario_d_the_adaptive_baseline_does_not_stop_the_attack():
    from rzda_compare.cli.reproduce import _studies_dir
    from rzda_compare.study import expand_cases, run_scenario

    raw = rc.spec.read_spec_file(_studies_dir() / "paper_d.toml")
    raw["mitigators"][1]["params"]["gamma"] = 0.01  # the largest rate of the sweep
    _, cases = expand_cases(raw)
    res = run_scenario(cases[0].spec)
    g = res.table.set_index("kind")
    assert g.loc["recovery_bias_aware", "gamma"] < 0.1  # measured 0.073
    assert g.loc["recovery_adaptive", "gamma"] > 0.95  # measured 0.992: tank 3 still runs dry
    assert np.isfinite(g.loc["recovery_adaptive", "emptied_time"])
    assert np.isnan(g.loc["recovery_bias_aware", "emptied_time"])


def test_disclosure_attack_keeps_the_output_still_early_on_the_mismatched_plant():
    nominal = ft.four_tank(ft.NOMINAL)
    ctrl = ft.paper_pi(nominal)
    kw = dict(horizon=1000.0, detector_model=nominal)
    plant, ref = ft.four_tank(ft.TRUE), rc.Constant(10.0)
    open_loop = rc.simulate(plant, ctrl, ref, attack=rc.RobustZDA(), **kw)
    dob = rc.simulate(plant, ctrl, ref, attack=DisclosureZDA(tau=5.0), **kw)
    w = (dob.t >= 700) & (dob.t < 850)
    # documented: max |y - r| <= 0.06 cm over 700-850 s with tau = 5 s (measured 0.040), against 0.14 cm
    # for the open-loop eq. (2) attack over 700-800 s
    assert np.abs(dob.x[0, w] - 10.0).max() < 0.06
    assert np.abs(open_loop.x[0, w] - 10.0).max() > 0.1
    assert np.abs(dob.alpha[0, w]).max() > 0.02  # it is attacking


def test_disclosure_attack_is_a_spec_kind():
    _, (case,) = rc.study.expand_cases({"name": "d", "plant": {"kind": "four_tank"},
                                        "attack": {"kind": "disclosure_zda", "tau": 2.0},
                                                 "detectors": [{"kind": "nominal_residual"}]})
    attack = rc.study.build_loop(case.spec).attack()
    assert isinstance(attack, DisclosureZDA) and attack.tau == 2.0
    with pytest.raises(rc.SpecError, match=r"attack.kind: unknown attack 'zda' \(registered: [a-z_, ]*disclosure_zda"):
        rc.validate_spec({"name": "d", "plant": {"kind": "four_tank"}, "attack": {"kind": "zda"}})


def test_disclosure_attack_driven_by_x_star_is_stealthier_while_the_zero_dynamics_diverge():
    nominal = ft.four_tank(ft.NOMINAL)
    ctrl = ft.paper_pi(nominal)
    kw = dict(horizon=1000.0, detector_model=nominal)
    plant, ref = ft.four_tank(ft.TRUE), rc.Constant(10.0)
    normal = rc.simulate(plant, ctrl, ref, **kw)
    runs = {name: rc.simulate(plant, ctrl, ref, attack=att, **kw) for name, att in (
        ("open_loop", rc.RobustZDA()), ("dob", DisclosureZDA(drive="reference")))}
    out = {}
    for name, tr in runs.items():
        t_empty, tank = (tr.events["emptied_time"], tr.events["emptied_tank"])
        assert tank[0] == 3 and 700 < t_empty[0] < 1000  # the zero dynamics diverge: tank 3 runs dry
        w = (tr.t >= 700) & (tr.t < t_empty[0])
        out[name] = np.abs(tr.x[0, w] - 10.0).max()
        assert np.abs(tr.z[0] - normal.z[0]).max() > 5.0
    # documented: max |y - r| until tank 3 is empty < 0.6 cm (measured 0.56) against 0.81 cm for eq. (2)
    assert out["dob"] < 0.6 < out["open_loop"]
