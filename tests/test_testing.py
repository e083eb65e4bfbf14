"""The contract suite itself: each check catches the fault it is for, with a pinned message."""

import numpy as np
import pytest

from rzda_compare.detector import Detector
from rzda_compare.testing import CHECKS, check_detector, parametrize_with_checks


class Good(Detector):
    """A minimal correct detector: the measured output minus the design point."""

    uses_design_point = True

    def __init__(self, gain=1.0):
        self.gain = gain

    def _reset(self, setup, rng):
        self.x_ = np.asarray(setup.x_design)

    def _update(self, u_p, y):
        return self.gain * (y - self.x_) * 0.01


class SetsStateInInit(Good):
    def __init__(self, gain=1.0):
        self.gain = gain
        self.cache_ = {}


class ChangesParam(Good):
    def __init__(self, gain=1.0):
        self.gain = float(gain) * 2


class NoResetCheck(Good):
    def update(self, u_p, y):
        return np.zeros((np.shape(y)[0], 2))


class WrongShape(Good):
    def _update(self, u_p, y):
        return np.zeros((y.shape[0], 3))


class Unseeded(Good):
    def _update(self, u_p, y):
        return np.random.default_rng().standard_normal(y.shape) * 0.01


class KeepsState(Good):
    def _reset(self, setup, rng):
        self.x_ = np.asarray(setup.x_design)
        if not hasattr(self, "acc_"):
            self.acc_ = np.zeros((setup.n_runs, 2))

    def _update(self, u_p, y):
        self.acc_ = self.acc_ + 1e-4
        return self.acc_


class MutatesInput(Good):
    def _update(self, u_p, y):
        y -= 0.0 * y + 1e-3  # in place
        return super()._update(u_p, y)


class Unpicklable(Good):
    def _reset(self, setup, rng):
        super()._reset(setup, rng)
        self.f_ = lambda v: v


class MixesRuns(Good):
    def _update(self, u_p, y):
        return 0.01 * (y - y.mean(axis=0))


class FastRunDisagrees(Good):
    def _run(self, u_p, y):
        return super()._run(u_p, y) + 1e-3


class Loud(Good):
    def _update(self, u_p, y):
        return y


class HidesDesignPoint(Good):
    uses_design_point = False


class SilentNaN(Good):
    def update(self, u_p, y):
        self._check_reset("update")
        return self._update(np.asarray(u_p), np.asarray(y))


def _failures(det):
    return {r["check"]: r["message"] for r in check_detector(det) if not r["passed"]}


def test_a_correct_detector_passes_every_check():
    rows = check_detector(Good())
    assert [r["check"] for r in rows] == [c.__name__ for c in CHECKS]
    assert all(r["passed"] for r in rows), rows


@pytest.mark.parametrize("det, check, message", [
    (SetsStateInInit(), "check_init_stores_params",
     "SetsStateInInit: __init__ sets run state ['cache_'] (run state belongs in reset)"),
    (ChangesParam(), "check_init_stores_params",
     "ChangesParam: __init__ changed parameter 'gain': given 2.0, stored 4.0"),
    (NoResetCheck(), "check_update_before_reset",
     "NoResetCheck: update() before reset() did not raise NotResetError"),
    (WrongShape(), "check_output_shape",
     "WrongShape: update() returned shape (3, 3), expected (3, 2) (n_residuals_ = 2)"),
    (KeepsState(), "check_reset_clears_state",
     "KeepsState: after reset() the outputs differ from a fresh instance (max 0.0601; state survived reset)"),
    (MutatesInput(), "check_inputs_not_mutated", "MutatesInput: update() or run() modified its inputs"),
    (Unpicklable(), "check_pickle",
     "Unpicklable: cannot be pickled (AttributeError: Can't pickle local object "
     "'Unpicklable._reset.<locals>.<lambda>')"),
    (MixesRuns(), "check_batch_equals_single",
     "MixesRuns: run 0 in a batch of 3 differs from the same run alone (max 0.0015)"),
    (FastRunDisagrees(), "check_run_matches_update",
     "FastRunDisagrees: run() differs from repeated update() (max 0.001)"),
    (Loud(), "check_quiet_on_nominal_plant",
     "Loud: max |residual| = 10 on the attack-free exact nominal plant (bound 0.5)"),
    (SilentNaN(), "check_bad_input", "SilentNaN: update() with a wrong batch size did not raise ValueError"),
    (HidesDesignPoint(), "check_design_point_declared",
     "HidesDesignPoint: declares uses_design_point = False, but its residual changes when the design point moves "
     "to 0.8 of its value (max 0.02); declare uses_design_point = True"),
])
def test_each_check_catches_its_fault(det, check, message):
    fails = _failures(det)
    assert fails.get(check) == message, fails


def test_unseeded_randomness_is_caught():
    fails = _failures(Unseeded())
    assert fails["check_seed_determinism"].startswith("Unseeded: two runs with seed 7 differ (max ")


def test_check_detector_needs_an_instance():
    with pytest.raises(TypeError, match="needs a Detector instance"):
        check_detector(Good)


@parametrize_with_checks([Good(), Good(gain=2.0)])
def test_parametrize_with_checks_runs_every_check(detector, check):
    check(detector)


# --- attacks, mitigators and plants: every registered one passes its suite ----------------------------------

from rzda_compare.testing import check_components  # noqa: E402

COMPONENT_CASES = [pytest.param(obj, check, id=f"{getattr(check, 'plant', ('plant',))[0]}-{obj!r}-{check.__name__}")
                   for kind in ("attack", "mitigator", "plant") for obj, check in check_components(kind)]


@pytest.mark.parametrize("obj, check", COMPONENT_CASES)
def test_every_registered_component_passes_its_suite_on_every_shipped_plant(obj, check):
    check(obj)  # skipped, with the reason, where the component cannot run on the plant (Hyperparameters.skip)


def test_a_component_that_cannot_run_on_a_plant_is_skipped_with_the_reason():
    from rzda_compare.disclosure_attack import DisclosureZDA

    pairs = [(o, c) for o, c in check_components("attack") if isinstance(o, DisclosureZDA)
             and c.plant[0] == "van_de_vusse"]
    assert pairs
    with pytest.raises(pytest.skip.Exception, match="van_de_vusse: DisclosureZDA needs the output dynamics F"):
        pairs[0][1](pairs[0][0])


def test_the_attack_suite_catches_an_attack_that_keeps_state_between_runs():
    from rzda_compare.attacks import RobustZDA
    from rzda_compare.testing import check_attack

    class Drifting(RobustZDA):
        """Grows by 1 mV per run it has seen: reset() keeps state."""

        def _reset(self, setup, rng):
            super()._reset(setup, rng)
            self.runs_seen = getattr(self, "runs_seen", -1) + 1

        def _alpha(self, y):
            return super()._alpha(y) + 1e-3 * self.runs_seen

    rows = {r["check"]: r for r in check_attack(Drifting(onset=20.0, end=60.0))}
    assert not rows["check_attack_reuse"]["passed"]
    assert rows["check_attack_reuse"]["message"].startswith("Drifting: a reused attack object gives another signal")
    assert not rows["check_attack_batch_equals_single"]["passed"]  # the single runs reuse one object too
    assert all(r["passed"] for k, r in rows.items() if k not in ("check_attack_reuse",
                                                                 "check_attack_batch_equals_single"))


def test_the_plant_suite_catches_a_wrong_steady_state():
    from rzda_compare.four_tank import FourTank
    from rzda_compare.testing import check_plant

    class Off(FourTank):
        def steady_state(self, x_ref):
            x, u = super().steady_state(x_ref)
            return x, u * 1.01

    rows = {r["check"]: r for r in check_plant(Off())}
    assert not rows["check_plant_steady_state"]["passed"]
    assert rows["check_plant_steady_state"]["message"].startswith("Off: x' = ")


class StoresUnderAnotherName(Good):
    def __init__(self, gain=1.0):
        self.k = gain


def test_a_parameter_stored_under_another_name_is_a_failed_check_not_an_error():
    det = StoresUnderAnotherName()
    assert repr(det) == "StoresUnderAnotherName(<parameters not stored under their names>)"
    failures = _failures(det)
    assert "check_init_stores_params" in failures
    assert ("StoresUnderAnotherName: __init__ takes 'gain' but stores no attribute 'gain'"
            in failures["check_init_stores_params"])
    parametrize_with_checks([det])  # the ids are built without raising


def test_a_detector_overriding_reset_instead_of_the_hook_is_refused_at_class_definition():
    with pytest.raises(TypeError, match=r"Mine overrides reset\(\); a detector implements _reset\(\) instead"):
        class Mine(Detector):
            def reset(self, setup, seed=None):
                return self

            def update(self, u_p, y):
                return y


def test_the_plant_suite_tries_a_reference_step_and_names_a_loop_that_diverges(monkeypatch):
    """The docs' example plant passes; made unstable, its suite fails with the sample and the hint."""
    from pathlib import Path

    from rzda_compare.testing import check_plant

    monkeypatch.syspath_prepend(str(Path(__file__).resolve().parent.parent / "docs" / "examples"))
    from my_plant import TankAndStore

    class Unstable(TankAndStore):
        def rhs(self, x, u):
            return super().rhs(x, u) + 5.0 * np.asarray(x)

    rows = {r["check"]: r for r in check_plant(TankAndStore())}
    assert rows["check_plant_step"]["passed"]
    row = next(r for r in check_plant(Unstable()) if r["check"] == "check_plant_step")
    assert not row["passed"] and "the state is not finite from sample" in row["message"]
    assert "sim.n_sub" in row["message"] and "contract_scales['Ts']" in row["message"]
