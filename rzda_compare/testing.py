"""The detector contract suite, for the package's detectors and for yours.

Run every check on a detector and get one row per check::

    from rzda_compare.testing import check_detector
    rows = check_detector(MyDetector())
    assert all(r["passed"] for r in rows), rows

or let pytest run one test per check (the pattern of scikit-learn's estimator checks [1]_)::

    from rzda_compare.testing import parametrize_with_checks

    @parametrize_with_checks([MyDetector(), MyDetector(gain=2.0)])
    def test_my_detector(detector, check):
        check(detector)

Each ``check_*`` function takes an unreset detector (it is never modified:
checks work on clones) and raises ``AssertionError`` with a message that
starts with the detector's class name.  The test loop is the exact nominal
plant (true plant = nominal model, so no model mismatch) under the paper's
PI with a reference step from 10 to 11 cm at 50 s and 0.05 cm measurement
noise, designed at 10 cm; the quiet check uses the same loop at rest at
10 cm without noise.  A detector with ``needs_commissioning`` gets, as
``DetectorSetup.commissioning``, one attack-free run of the same loop (the
same reference, 0.05 cm noise) with another seed than the checked trace.

References
----------
.. [1] scikit-learn, ``sklearn.utils.estimator_checks.parametrize_with_checks``
   (the pattern followed here).
"""

from __future__ import annotations

import copy
import functools
import inspect
import pickle

import numpy as np

from .detector import Detector, DetectorSetup, NotResetError
from .engine import MeasurementNoise, simulate
from .references import Constant, Steps
from .registry import resolve

__all__ = ["CHECKS", "check_detector", "parametrize_with_checks", "contract_setup", "contract_trace",
           "contract_commissioning", "QUIET_BOUND", "CONTRACT_PLANT", "ATTACK_CHECKS", "MITIGATOR_CHECKS",
           "PLANT_CHECKS", "check_attack", "check_mitigator", "check_plant", "check_components"]

#: The contract loop runs on this registered plant and preset (exact nominal model, no mismatch).
CONTRACT_PLANT = ("four_tank", "P+ nominal")

#: Loose bound on ``max |residual|`` on the noise-free attack-free nominal trace (in the detector's units).
QUIET_BOUND = 0.5
_N_BATCH = 3
_HORIZON = 150.0


def contract_loop(plant=CONTRACT_PLANT):
    """``(model, controller, design point)`` of the contract loop: a registered plant's preset with its PI."""
    name, preset = plant
    cls = resolve("plant", name)
    model = cls.from_spec(preset)
    table = dict(cls.controller_of[preset])
    ctrl = resolve("controller", table.pop("kind"))(**table, model=model)
    return model, ctrl, np.asarray(cls.setpoints[preset], float)


def _reference(y0):
    return Steps(levels=(y0, 1.1 * y0), times=(50.0,))


def contract_setup(n_runs=_N_BATCH, quiet=False, commissioning=False) -> DetectorSetup:
    """The ``DetectorSetup`` of the contract loop (exact nominal model, at its design point).

    Its ``reference`` is that of :func:`contract_trace` with the same
    ``quiet``.  ``commissioning=True`` adds an attack-free record of that
    loop with 0.05 cm noise and another seed (:func:`contract_commissioning`).
    """
    model, ctrl, y0 = contract_loop()
    return DetectorSetup(model=model, controller=ctrl, x_design=tuple(y0), Ts=0.25,
                         n_runs=n_runs, reference=Constant(y0) if quiet else _reference(y0),
                         commissioning=contract_commissioning(quiet) if commissioning else None)


@functools.lru_cache(maxsize=2)
def _trace(quiet):
    model, ctrl, y0 = contract_loop()
    if quiet:  # at rest at the design point, no noise
        return simulate(model, ctrl, Constant(y0), horizon=_HORIZON, n_runs=1)
    return simulate(model, ctrl, _reference(y0), horizon=_HORIZON, noise=MeasurementNoise(std=0.05), seed=3,
                    n_runs=_N_BATCH)


@functools.lru_cache(maxsize=2)
def _commissioning(quiet):
    model, ctrl, y0 = contract_loop()
    ref = Constant(y0) if quiet else _reference(y0)
    tr = simulate(model, ctrl, ref, horizon=_HORIZON, noise=MeasurementNoise(std=0.05), seed=4, n_runs=1)
    return tr.t, tr.u_p[0], tr.y[0]


def contract_commissioning(quiet=False) -> dict:
    """An attack-free commissioning record ``{"t", "u_p", "y"}`` of the contract loop (fresh copies).

    One run of the loop of :func:`contract_trace` with the same ``quiet``
    reference (the 10 -> 11 cm step, or at rest at 10 cm), always with
    0.05 cm measurement noise and seed 4 (the checked trace uses seed 3).
    """
    t, u_p, y = _commissioning(bool(quiet))
    return {"t": t.copy(), "u_p": u_p.copy(), "y": y.copy()}


def contract_trace(quiet=False, detector=None):
    """``(u_p, y)`` arrays of the contract loop (fresh copies on every call).

    Default: 3 runs ``(3, N, 2)`` with a 10 -> 11 cm reference step at 50 s
    and 0.05 cm measurement noise.  ``quiet=True``: one run at rest at the
    design point (10 cm), no noise.  For a ``detector`` that asks for extra
    measurements (:meth:`Detector.extra_measurements`) they are appended to
    ``y``, measured as the study runner measures them (with their noise,
    none when ``quiet``).
    """
    tr = _trace(bool(quiet))
    y = tr.y.copy()
    extra = () if detector is None else tuple(detector.extra_measurements())
    if extra:
        from .detector import measure_signals

        if quiet:
            extra = tuple((n, 0.0) for n, _ in extra)
        y = np.concatenate([y, measure_signals(tr.signals, extra, 3, tr.run_ids)], axis=-1)
    return tr.u_p.copy(), y


def _name(d):
    return type(d).__name__


def _setup_for(d, n_runs=_N_BATCH, quiet=False):
    setup = contract_setup(n_runs, quiet, commissioning=bool(getattr(d, "needs_commissioning", False)))
    extra = tuple(n for n, _ in d.extra_measurements())
    return setup.replace(measured=extra) if extra else setup


def _fresh(d, n_runs=_N_BATCH, seed=0, quiet=False):
    return d.clone().reset(_setup_for(d, n_runs, quiet), seed=seed)


def _by_update(d, u_p, y):
    return np.stack([np.asarray(d.update(u_p[:, k], y[:, k])) for k in range(u_p.shape[1])], axis=1)


def _close(a, b):
    """Equal to round-off: ``max |a - b| <= 1e-9 (1 + max |b|)``.

    Bit-for-bit equality is not asked for: numpy's vectorised reductions can
    round differently on differently aligned copies of the same data.
    """
    a, b = np.asarray(a), np.asarray(b)
    if a.shape != b.shape:
        return False, float("inf")
    if a.size == 0:
        return True, 0.0
    err = float(np.max(np.abs(a - b)))
    return err <= 1e-9 * (1 + float(np.max(np.abs(b)))), err


def _equal(a, b):
    try:
        if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
            return np.array_equal(a, b)
        return bool(a == b) and type(a) is type(b)
    except Exception:
        return a is b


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
    bad[0, 1] = np.inf
    _expect_value_error(d, lambda: _fresh(d).update(bad, y[:, 1]), 0, "update() with an inf in u_p")
    bad = y.copy()
    bad[2, 7, 1] = np.nan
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


#: Every check, in the order they run.
CHECKS = (check_init_stores_params, check_clone, check_update_before_reset, check_output_shape, check_bad_input,
          check_seed_determinism, check_reset_clears_state, check_inputs_not_mutated, check_pickle,
          check_batch_equals_single, check_run_matches_update, check_quiet_on_nominal_plant)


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


def parametrize_with_checks(detectors):
    """A ``pytest.mark.parametrize`` decorator over ``(detector, check)`` for every detector and check.

    The test receives ``detector`` and ``check`` and calls ``check(detector)``.
    """
    import pytest

    cases = [(d, c) for d in detectors for c in CHECKS]
    ids = [f"{d!r}-{c.__name__}" for d, c in cases]
    return pytest.mark.parametrize("detector, check", cases, ids=ids)


# --- attacks, mitigators, plants ---------------------------------------------------------------------------

def _attack_loop(attack, n_runs=_N_BATCH, seed=3):
    model, ctrl, y0 = contract_loop()
    a = attack.clone().fill_defaults(model)
    horizon = min(float(a.end), float(a.onset) + 200.0) + 10.0
    return simulate(model, ctrl, Constant(y0), horizon=horizon, attack=a, noise=MeasurementNoise(std=0.05),
                    seed=seed, n_runs=n_runs), a


def check_attack_before_reset(a):
    """``signal`` before ``reset`` raises ``NotResetError`` naming the attack."""
    name = _name(a)
    try:
        a.clone().signal(0.0, np.zeros(2), np.zeros((1, 2)))
    except NotResetError as exc:
        assert name in str(exc), f"{name}: the NotResetError of signal() does not name the attack: {exc}"
    else:
        raise AssertionError(f"{name}: signal() before reset() did not raise NotResetError")


def check_attack_window(a):
    """The attack is zero outside ``[onset, end)``, finite and ``(B, m)`` inside, and moves the input."""
    name = _name(a)
    a = a.clone().fill_defaults(contract_loop()[0])
    tr, _ = _attack_loop(a)
    t = tr.t
    outside = (t < a.onset - 1e-9) | (t >= a.end - 1e-9)
    assert tr.alpha.shape == tr.u_p.shape, f"{name}: alpha has shape {tr.alpha.shape}, expected {tr.u_p.shape}"
    assert np.all(tr.alpha[:, outside] == 0), f"{name}: nonzero attack outside [onset, end)"
    assert np.all(np.isfinite(tr.alpha)), f"{name}: non-finite attack signal"
    assert np.abs(tr.alpha[:, ~outside]).max() > 0, f"{name}: the attack never moves the plant input"


def check_attack_reuse(a):
    """The same attack object simulated twice gives the same signal: ``reset`` keeps nothing from a run."""
    name = _name(a)
    model, ctrl, y0 = contract_loop()
    att = a.clone().fill_defaults(model)
    kw = dict(horizon=min(float(att.end), float(att.onset) + 200.0) + 10.0, attack=att,
              noise=MeasurementNoise(std=0.05), seed=3, n_runs=_N_BATCH)
    first = simulate(model, ctrl, Constant(y0), **kw).alpha
    second = simulate(model, ctrl, Constant(y0), **kw).alpha
    ok, err = _close(second, first)
    assert ok, f"{name}: a reused attack object gives another signal (max {err:.3g}); reset() keeps state"


def check_attack_batch_equals_single(a):
    """Run ``b`` of a batch is the same run alone (to 1e-9)."""
    name = _name(a)
    batch, _ = _attack_loop(a)
    model, ctrl, y0 = contract_loop()
    att = a.clone()
    for b in range(_N_BATCH):
        one = simulate(model, ctrl, Constant(y0), horizon=batch.t[-1], attack=att,
                       noise=MeasurementNoise(std=0.05), seed=3, run_ids=[b])
        ok, err = _close(one.alpha[0], batch.alpha[b])
        assert ok, f"{name}: run {b} in a batch differs from the same run alone (max {err:.3g})"


#: The attack checks (the shared parameter checks first).
ATTACK_CHECKS = (check_init_stores_params, check_clone, check_attack_before_reset, check_attack_window,
                 check_attack_reuse, check_attack_batch_equals_single)


def _mitigator_setup(n_runs=_N_BATCH):
    from .mitigation import MitigatorSetup

    model, ctrl, y0 = contract_loop()
    return MitigatorSetup(model=model, controller=ctrl, Ts=0.25, n_runs=n_runs, reference=Constant(y0),
                          onset=50.0)


def check_mitigator_before_reset(m):
    """``update`` before ``reset`` raises ``NotResetError`` naming the mitigator."""
    name = _name(m)
    try:
        m.clone().update(np.zeros((1, 2)))
    except NotResetError as exc:
        assert name in str(exc), f"{name}: the NotResetError of update() does not name the mitigator: {exc}"
    else:
        raise AssertionError(f"{name}: update() before reset() did not raise NotResetError")


def _feed(m, n=400, alarm_at=200):
    _, y = contract_trace()
    u_p, _ = contract_trace()
    setup = _mitigator_setup()
    mit = m.clone().reset(setup, seed=0)
    out = []
    for k in range(n):
        alarm = np.full(_N_BATCH, k >= alarm_at)
        res = u_p[:, k] - u_p[:, 0] + 0.05
        out.append(mit.update(y[:, k], res, alarm, np.zeros_like(res), u_c=u_p[:, k]))
    return np.stack(out, axis=1), mit


def check_mitigator_output(m):
    """``update`` returns a finite ``(B, m)`` correction, zero on every run not switched on."""
    name = _name(m)
    out, mit = _feed(m)
    assert out.shape == (_N_BATCH, 400, 2), f"{name}: update() returned shape {out.shape[::2]}, expected (3, 2)"
    assert np.all(np.isfinite(out)), f"{name}: non-finite correction"
    if m.switch == "alarm":
        assert np.all(out[:, :200] == 0), f"{name}: nonzero correction before its alarm"


def check_mitigator_reset_clears_state(m):
    """The same inputs after ``reset`` give the same corrections (nothing kept from the last run)."""
    name = _name(m)
    a, _ = _feed(m)
    b, _ = _feed(m)
    ok, err = _close(a, b)
    assert ok, f"{name}: two resets with the same inputs differ (max {err:.3g})"


MITIGATOR_CHECKS = (check_init_stores_params, check_clone, check_mitigator_before_reset, check_mitigator_output,
                    check_mitigator_reset_clears_state)


def check_plant_dimensions(p):
    """``f``, ``g``, ``h``, ``rhs`` have the declared shapes, batched and per point alike."""
    name = _name(p)
    y0 = np.asarray(type(p).setpoints.get(_preset_of(p), 0.5 * (p.y_min + p.y_max)), float)
    x, u = p.steady_state(y0)
    n, m, q = p.n_states, p.n_inputs, p.n_outputs
    assert x.shape == (n,) and u.shape == (m,), f"{name}: steady_state gives shapes {x.shape}, {u.shape}"
    X = np.stack([x, 1.01 * x, 0.99 * x])
    U = np.stack([u, u, u])
    assert np.asarray(p.f(X)).shape == (3, n), f"{name}: f(x) of a batch has shape {np.shape(p.f(X))}"
    assert np.asarray(p.g(X)).shape == (3, n, m), f"{name}: g(x) of a batch has shape {np.shape(p.g(X))}"
    assert np.asarray(p.h(X)).shape == (3, q), f"{name}: h(x) of a batch has shape {np.shape(p.h(X))}"
    for i in range(3):
        ok, err = _close(p.rhs(X, U)[i], p.rhs(X[i], U[i]))
        assert ok, f"{name}: rhs of a batch differs from rhs of its rows (max {err:.3g})"
    ok, err = _close(p.rhs(X, U), p.f(X) + np.einsum("bij,bj->bi", p.g(X), p.saturate(U)))
    assert ok, f"{name}: rhs(x, u) differs from f(x) + g(x) sat(u) (max {err:.3g})"


def _preset_of(p):
    cls = type(p)
    return next((k for k, v in cls.presets.items() if getattr(p, "params", None) == v), next(iter(cls.presets), None))


def check_plant_steady_state(p):
    """At the steady state of a set-point the model is at rest and its output is the set-point."""
    name = _name(p)
    y0 = np.asarray(type(p).setpoints.get(_preset_of(p), 0.5 * (p.y_min + p.y_max)), float)
    x, u = p.steady_state(y0)
    xdot = p.rhs(x, u)
    assert np.max(np.abs(xdot)) <= 1e-9 * (1 + np.max(np.abs(x))), f"{name}: x' = {xdot} at the steady state"
    assert np.allclose(p.h(x), y0, atol=1e-12), f"{name}: h(x*) = {p.h(x)} differs from y* = {y0}"
    assert np.allclose(p.project(x), x), f"{name}: project() moves the steady state"
    big = np.asarray(p.u_max) + 5.0
    ok, _ = _close(p.rhs(x, big), p.rhs(x, np.asarray(p.u_max, float)))
    assert ok, f"{name}: rhs() does not saturate the input at u_max"


def check_plant_zero_dynamics(p):
    """The zero-dynamics eigenvalues equal the invariant zeros of the linearisation (python-control), to 1e-6."""
    import control as ct

    name = _name(p)
    y0 = np.asarray(type(p).setpoints.get(_preset_of(p), 0.5 * (p.y_min + p.y_max)), float)
    ev = np.sort_complex(np.asarray(p.normal_form().eigenvalues(y0), complex))
    zs = np.sort_complex(np.asarray(ct.zeros(p.linearize(y0)[0]), complex))
    assert ev.shape == zs.shape, f"{name}: {ev.size} zero-dynamics eigenvalues but {zs.size} invariant zeros"
    err = float(np.max(np.abs(ev - zs))) if ev.size else 0.0
    assert err <= 1e-6 * (1 + float(np.max(np.abs(zs)))), (
        f"{name}: zero-dynamics eigenvalues {ev} differ from the invariant zeros {zs} (max {err:.3g})")


def check_plant_signals(p):
    """``signals(x)`` names every signal of ``signal_list()`` with the batch shape of ``x``."""
    name = _name(p)
    y0 = np.asarray(type(p).setpoints.get(_preset_of(p), 0.5 * (p.y_min + p.y_max)), float)
    x, _ = p.steady_state(y0)
    X = np.stack([x, x])
    sig = p.signals(X[None])
    names = [s.name for s in p.signal_list()]
    assert sorted(sig) == sorted(names), f"{name}: signals() gives {sorted(sig)}, signal_list() names {names}"
    for k, v in sig.items():
        assert np.shape(v) == (1, 2), f"{name}: signal {k!r} has shape {np.shape(v)}, expected (1, 2)"


PLANT_CHECKS = (check_plant_dimensions, check_plant_steady_state, check_plant_zero_dynamics, check_plant_signals)


def _rows(obj, checks, what):
    rows = []
    for check in checks:
        try:
            check(obj)
            rows.append({what: repr(obj), "check": check.__name__, "passed": True, "message": ""})
        except Exception as exc:  # a check that errors is a failed check, with its message
            msg = str(exc) if isinstance(exc, AssertionError) else f"{type(exc).__name__}: {exc}"
            rows.append({what: repr(obj), "check": check.__name__, "passed": False, "message": msg})
    return rows


def check_attack(attack) -> list[dict]:
    """Every attack check on ``attack`` (an unreset :class:`~rzda_compare.attacks.Attack`); one row per check."""
    return _rows(attack, ATTACK_CHECKS, "attack")


def check_mitigator(mitigator) -> list[dict]:
    """Every mitigator check on ``mitigator``; one row per check."""
    return _rows(mitigator, MITIGATOR_CHECKS, "mitigator")


def check_plant(plant) -> list[dict]:
    """Every plant check on a :class:`~rzda_compare.plant.Plant` instance; one row per check."""
    return _rows(plant, PLANT_CHECKS, "plant")


def check_components(kind):
    """``(instance, check)`` pairs for every registered component of ``kind`` (``"attack"``, ``"mitigator"``,
    ``"plant"``, ``"detector"``) with its default parameters (plants: every preset), for ``pytest.mark.parametrize``.
    """
    from .registry import available

    checks = {"attack": ATTACK_CHECKS, "mitigator": MITIGATOR_CHECKS, "plant": PLANT_CHECKS, "detector": CHECKS}[kind]
    objs = []
    for name in available(kind):
        cls = resolve(kind, name)
        objs.extend([cls.from_spec(p) for p in cls.presets] if kind == "plant" else [cls()])
    return [(o, c) for o in objs for c in checks]
