"""The detector contract: one ``check_*`` per property a study relies on, and the runners
(:func:`check_detector`, :func:`parametrize_with_checks`)."""

from __future__ import annotations

import copy
import inspect
import pickle

import numpy as np

from ..detector import Detector, NotResetError
from .loop import (
    _N_BATCH,
    QUIET_BOUND,
    _by_update,
    _close,
    _equal,
    _fresh,
    _name,
    _setup_for,
    contract_trace,
)

# --- the checks ---------------------------------------------------------------------------------------

def check_init_stores_params(d):
    """``__init__`` stores each hyperparameter unchanged under its own name and builds no run state."""
    name = _name(d)
    sig = inspect.signature(type(d).__init__)
    expected = [p.name for p in sig.parameters.values()
                if p.name != "self" and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)]
    params = d.get_params()
    assert sorted(params) == sorted(expected), (
        f"{name}: get_params() keys {sorted(params)} differ from the __init__ parameters {sorted(expected)}")
    given = copy.deepcopy(params)
    fresh = type(d)(**given)
    for k, v in given.items():
        assert hasattr(fresh, k), f"{name}: __init__ does not store parameter {k!r} as an attribute"
        assert _equal(getattr(fresh, k), v), (
            f"{name}: __init__ changed parameter {k!r}: given {v!r}, stored {getattr(fresh, k)!r}")
    state = sorted(a for a in vars(fresh) if a.endswith("_") and not a.startswith("__"))
    assert not state, f"{name}: __init__ sets run state {state} (run state belongs in reset)"


def check_clone(d):
    """``clone()`` gives a new, unreset instance with equal parameters and the same ``repr``."""
    name = _name(d)
    c = d.clone()
    assert c is not d and type(c) is type(d), f"{name}: clone() must return a new {name}"
    for k, v in d.get_params().items():
        assert _equal(c.get_params()[k], v), f"{name}: clone() changed parameter {k!r}"
    assert repr(c) == repr(d), f"{name}: repr of the clone differs: {c!r} != {d!r}"
    assert not hasattr(c, "setup_"), f"{name}: clone() must return an unreset instance"


def check_update_before_reset(d):
    """``update`` and ``run`` before ``reset`` raise ``NotResetError`` naming the detector."""
    name = _name(d)
    u_p, y = contract_trace(detector=d)
    for method, args in (("update", (u_p[:, 0], y[:, 0])), ("run", (u_p, y))):
        try:
            getattr(d.clone(), method)(*args)
        except NotResetError as exc:
            assert name in str(exc), f"{name}: the NotResetError of {method}() does not name the detector: {exc}"
        else:
            raise AssertionError(f"{name}: {method}() before reset() did not raise NotResetError")


def check_output_shape(d):
    """``update`` returns a finite float array ``(B, n_r)``; ``run`` returns ``(B, N, n_r)``."""
    name = _name(d)
    u_p, y = contract_trace(detector=d)
    det = _fresh(d)
    n_r = det.n_residuals_
    r = np.asarray(det._update(np.array(u_p[:, 0]), np.array(y[:, 0])))  # the hook itself: its own shape
    assert r.shape == (_N_BATCH, n_r), (
        f"{name}: update() returned shape {r.shape}, expected ({_N_BATCH}, {n_r}) (n_residuals_ = {n_r})")
    det = _fresh(d)
    det.update(u_p[:, 0], y[:, 0])
    R = _fresh(d).run(u_p, y)
    assert np.all(np.isfinite(R)), f"{name}: run() returned non-finite residuals on the contract trace"


def _expect_value_error(d, call, sample, what):
    name = _name(d)
    try:
        call()
    except ValueError as exc:
        msg = str(exc)
        assert name in msg and f"sample {sample}" in msg, (
            f"{name}: the error for {what} must name the detector and 'sample {sample}' (got: {msg})")
    else:
        raise AssertionError(f"{name}: {what} did not raise ValueError")


def check_bad_input(d):
    """Wrong shapes and non-finite inputs raise ``ValueError`` naming the detector and the sample."""
    u_p, y = contract_trace(detector=d)
    det = _fresh(d)
    _expect_value_error(d, lambda: det.update(u_p[:2, 0], y[:2, 0]), 0, "update() with a wrong batch size")
    det = _fresh(d)
    det.update(u_p[:, 0], y[:, 0])
    bad = y[:, 1].copy()
    bad[1, 0] = np.nan
    _expect_value_error(d, lambda: det.update(u_p[:, 1], bad), 1, "update() with a NaN in y")
    bad = u_p[:, 1].copy()
    bad[0, -1] = np.inf
    _expect_value_error(d, lambda: _fresh(d).update(bad, y[:, 1]), 0, "update() with an inf in u_p")
    bad = y.copy()
    bad[2, 7, -1] = np.nan
    _expect_value_error(d, lambda: _fresh(d).run(u_p, bad), 7, "run() with a NaN in y")


def check_seed_determinism(d):
    """The same seed and inputs give the same outputs (to round-off)."""
    name = _name(d)
    u_p, y = contract_trace(detector=d)
    ok, err = _close(_fresh(d, seed=7).run(u_p, y), _fresh(d, seed=7).run(u_p, y))
    assert ok, f"{name}: two runs with seed 7 differ (max {err:.3g})"


def check_reset_clears_state(d):
    """A reused instance, reset again, gives what a fresh instance gives."""
    name = _name(d)
    u_p, y = contract_trace(detector=d)
    det = _fresh(d)
    det.run(u_p, y)
    det.reset(_setup_for(d), seed=0)
    ok, err = _close(det.run(u_p, y), _fresh(d).run(u_p, y))
    assert ok, f"{name}: after reset() the outputs differ from a fresh instance (max {err:.3g}; state survived reset)"


def check_inputs_not_mutated(d):
    """``update`` and ``run`` leave their input arrays unchanged."""
    name = _name(d)
    u_p, y = contract_trace(detector=d)
    u0, y0 = u_p.copy(), y.copy()
    _by_update(_fresh(d), u_p, y)
    _fresh(d).run(u_p, y)
    assert np.array_equal(u_p, u0) and np.array_equal(y, y0), f"{name}: update() or run() modified its inputs"


def check_pickle(d):
    """A detector pickled mid-run continues exactly as the original (workers need it)."""
    name = _name(d)
    u_p, y = contract_trace(detector=d)
    half = u_p.shape[1] // 2
    try:
        pickle.loads(pickle.dumps(d.clone()))
        det = _fresh(d)
        det.run(u_p[:, :half], y[:, :half])
        twin = pickle.loads(pickle.dumps(det))
    except Exception as exc:
        raise AssertionError(f"{name}: cannot be pickled ({type(exc).__name__}: {exc})") from None
    ok, err = _close(twin.run(u_p[:, half:], y[:, half:]), det.run(u_p[:, half:], y[:, half:]))
    assert ok, f"{name}: the unpickled copy continues differently from the original (max {err:.3g})"


def check_batch_equals_single(d):
    """A batch of B runs gives the B single runs (to 1e-9): runs must not see each other."""
    name = _name(d)
    u_p, y = contract_trace(detector=d)
    batch = _fresh(d).run(u_p, y)
    for b in range(_N_BATCH):
        ok, err = _close(_fresh(d, n_runs=1).run(u_p[b:b + 1], y[b:b + 1])[0], batch[b])
        assert ok, f"{name}: run {b} in a batch of {_N_BATCH} differs from the same run alone (max {err:.3g})"


def check_run_matches_update(d):
    """``run`` over a trace equals ``update`` sample by sample (to 1e-9)."""
    name = _name(d)
    u_p, y = contract_trace(detector=d)
    ok, err = _close(_fresh(d).run(u_p, y), _by_update(_fresh(d), u_p, y))
    assert ok, f"{name}: run() differs from repeated update() (max {err:.3g})"


def check_quiet_on_nominal_plant(d):
    """At rest at the design point, without attack, noise or mismatch: ``max |residual| <= QUIET_BOUND``."""
    name = _name(d)
    u_p, y = contract_trace(quiet=True, detector=d)
    r = _fresh(d, n_runs=1, quiet=True).run(u_p, y)
    peak = float(np.max(np.abs(r)))
    assert peak <= QUIET_BOUND, (
        f"{name}: max |residual| = {peak:.3g} on the attack-free exact nominal plant (bound {QUIET_BOUND})")


def check_design_point_declared(d):
    """A detector that declares ``uses_design_point = False`` gives the same residual at another design point
    (to round-off): a study then counts each of its conditions once, whatever the design point."""
    name = _name(d)
    if d.uses_design_point:
        return
    u_p, y = contract_trace(detector=d)
    setup = _setup_for(d)
    moved = setup.replace(x_design=tuple(0.8 * np.asarray(setup.x_design, float)))
    ok, err = _close(d.clone().reset(moved, seed=0).run(u_p, y), _fresh(d).run(u_p, y))
    assert ok, (f"{name}: declares uses_design_point = False, but its residual changes when the design point "
                f"moves to 0.8 of its value (max {err:.3g}); declare uses_design_point = True")


#: Every check, in the order they run.
CHECKS = (check_init_stores_params, check_clone, check_update_before_reset, check_output_shape, check_bad_input,
          check_seed_determinism, check_reset_clears_state, check_inputs_not_mutated, check_pickle,
          check_batch_equals_single, check_run_matches_update, check_quiet_on_nominal_plant,
          check_design_point_declared)


def check_detector(detector) -> list[dict]:
    """Run every contract check on ``detector``; one row ``{detector, check, passed, message}`` per check.

    Never raises for a failing check: the failure is the row's ``message``.
    """
    if not isinstance(detector, Detector):
        raise TypeError(f"check_detector() needs a Detector instance (got {type(detector).__name__})")
    rows = []
    for check in CHECKS:
        try:
            check(detector)
            rows.append({"detector": repr(detector), "check": check.__name__, "passed": True, "message": ""})
        except Exception as exc:  # a check that errors is a failed check, with its message
            msg = str(exc) if isinstance(exc, AssertionError) else f"{type(exc).__name__}: {exc}"
            rows.append({"detector": repr(detector), "check": check.__name__, "passed": False, "message": msg})
    return rows


def parametrize_with_checks(detectors, plants=None):
    """A ``pytest.mark.parametrize`` decorator over ``(detector, check)`` for every detector, check and plant.

    Parameters
    ----------
    detectors : list of Detector
        The detectors to check (unreset).
    plants : list of tuple, optional
        ``(kind, preset)`` contract loops to run each check on; default every registered plant's
        (:func:`~rzda_compare.testing.contract_plants`).

    Returns
    -------
    pytest.MarkDecorator
        The test receives ``detector`` and ``check`` and calls ``check(detector)``; each check runs on its
        plant, and is skipped with the reason where the detector cannot run there (:meth:`Detector.skip`).
    """
    import pytest

    from .loop import contract_plants

    plants = contract_plants() if plants is None else [tuple(p) for p in plants]
    cases = [(d, on_plant(c, p)) for p in plants for d in detectors for c in CHECKS]
    ids = [f"{p[0]}-{d!r}-{c.__name__}" for p in plants for d in detectors for c in CHECKS]
    return pytest.mark.parametrize("detector, check", cases, ids=ids)


def on_plant(check, plant):
    """``check`` run on the contract loop of ``plant``, skipped where the component cannot run there.

    Parameters
    ----------
    check : callable
        A contract check taking one component.
    plant : tuple of str
        ``(kind, preset)``.

    Returns
    -------
    callable
        The check, with the same ``__name__``; it calls ``pytest.skip`` with the component's
        :meth:`~rzda_compare.base.Hyperparameters.skip` reason, if any.
    """
    import functools

    from .loop import contract_loop, using_plant

    @functools.wraps(check)
    def run(obj):
        with using_plant(plant):
            reason = obj.skip(contract_loop()[0]) if hasattr(obj, "skip") else None
            if reason:
                import pytest

                pytest.skip(f"{plant[0]}: {reason}")
            return check(obj)

    run.plant = tuple(plant)
    return run
