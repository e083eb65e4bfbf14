"""The contract loop every check runs on: a registered plant's exact nominal model under its own
controller, a reference step, measurement noise; its traces and the detector setups built from it."""

from __future__ import annotations

import contextlib
import contextvars
import functools

import numpy as np

from ..detector import DetectorSetup
from ..engine import MeasurementNoise, simulate
from ..references import Constant, Steps
from ..registry import resolve

#: The contract plant the checks run on now (:func:`using_plant`); ``None``: the first of :func:`contract_plants`.
_PLANT = contextvars.ContextVar("contract_plant", default=None)

#: Loose bound on ``max |residual|`` on the noise-free attack-free nominal trace (in the detector's units).
QUIET_BOUND = 0.5
_N_BATCH = 3
#: The contract loop's length and reference step, in samples (150 s and 50 s at the default 0.25 s)
_N_SAMPLES = 600
_STEP_SAMPLE = 200


def contract_plants() -> tuple:
    """``((plant kind, preset), ...)``: one contract loop per registered plant, in registry order.

    Returns
    -------
    tuple
        For each registered plant, the nominal model of its first preset that declares a controller
        (``controller_of``) and a set-point (``setpoints``), or that preset; plants without one are left out.
    """
    from ..registry import available

    out = []
    for name in available("plant"):
        cls = resolve("plant", name)
        ok = [p for p in cls.presets if p in cls.controller_of and p in cls.setpoints]
        if ok:  # the nominal model of the first such preset, when it has a controller too (the defender's model)
            nominal = cls.nominal_of.get(ok[0], ok[0])
            out.append((name, nominal if nominal in ok else ok[0]))
    return tuple(out)


@contextlib.contextmanager
def using_plant(plant):
    """Run the contract checks inside the block on ``plant`` (``(kind, preset)``, see :func:`contract_plants`).

    Parameters
    ----------
    plant : tuple of str
        A registered plant kind and one of its presets.

    Yields
    ------
    tuple
        ``plant``.
    """
    token = _PLANT.set(tuple(plant))
    try:
        yield tuple(plant)
    finally:
        _PLANT.reset(token)


def current_plant() -> tuple:
    """The ``(kind, preset)`` the contract checks run on now (:func:`using_plant`, else the first contract plant).

    Returns
    -------
    tuple
    """
    return _PLANT.get() or contract_plants()[0]


def contract_loop(plant=None):
    """``(model, controller, design point)`` of the contract loop: a registered plant's preset with its controller.

    Parameters
    ----------
    plant : tuple of str, optional
        ``(kind, preset)``; default :func:`current_plant`.

    Returns
    -------
    tuple
        The exact nominal model, its controller and its declared set-point.
    """
    name, preset = plant or current_plant()
    cls = resolve("plant", name)
    model = cls.from_spec(preset)
    table = dict(cls.controller_of[preset])
    ctrl = resolve("controller", table.pop("kind"))(**table, model=model)
    return model, ctrl, np.asarray(cls.setpoints[preset], float)


def contract_scales(plant=None) -> dict:
    """The contract loop's scales for ``plant`` (``(kind, preset)``; default :func:`current_plant`), from the
    plant class's :attr:`~rzda_compare.plant.Plant.contract_scales`.

    Returns
    -------
    dict
        ``Ts`` [s]; ``horizon`` [s] (600 samples); ``step_time`` [s] (sample 200); ``levels``, the reference
        before and after the step; ``noise_std``; ``attack_onset`` [s] or ``None`` (the attack's own default).
    """
    name, _ = plant or current_plant()
    declared = dict(getattr(resolve("plant", name), "contract_scales", {}) or {})
    _, _, y0 = contract_loop(plant)
    Ts = float(declared.get("Ts", 0.25))
    step = declared.get("step")
    after = 1.1 * y0 if step is None else y0 + np.broadcast_to(np.asarray(step, float), y0.shape)
    noise = declared.get("noise_std")
    return {"Ts": Ts, "horizon": _N_SAMPLES * Ts, "step_time": _STEP_SAMPLE * Ts, "levels": (y0, after),
            "noise_std": 0.05 * _scale(y0) if noise is None else float(noise),
            "attack_onset": declared.get("attack_onset")}


def _reference(plant=None):
    sc = contract_scales(plant)
    return Steps(levels=sc["levels"], times=(sc["step_time"],))


def contract_setup(n_runs=_N_BATCH, quiet=False, commissioning=False) -> DetectorSetup:
    """The ``DetectorSetup`` of the contract loop (exact nominal model, at its design point).

    Its ``reference`` is that of :func:`contract_trace` with the same
    ``quiet``.  ``commissioning=True`` adds an attack-free record of that
    loop with 0.05 cm noise and another seed (:func:`contract_commissioning`).
    """
    model, ctrl, y0 = contract_loop()
    return DetectorSetup(model=model, controller=ctrl, x_design=tuple(y0), Ts=contract_scales()["Ts"],
                         n_runs=n_runs, reference=Constant(y0) if quiet else _reference(),
                         commissioning=contract_commissioning(quiet) if commissioning else None)


def _trace(quiet):
    return _trace_of(current_plant(), bool(quiet))


@functools.lru_cache(maxsize=8)
def _trace_of(plant, quiet):
    model, ctrl, y0 = contract_loop(plant)
    sc = contract_scales(plant)
    if quiet:  # at rest at the design point, no noise
        return simulate(model, ctrl, Constant(y0), horizon=sc["horizon"], Ts=sc["Ts"], n_runs=1)
    return simulate(model, ctrl, _reference(plant), horizon=sc["horizon"], Ts=sc["Ts"],
                    noise=MeasurementNoise(std=sc["noise_std"]), seed=3, n_runs=_N_BATCH)


def _scale(y0):
    """The noise scale of a contract loop: 0.05 of it is 0.05 output units at a 10-unit set-point (the four-tank's
    0.05 cm at 10 cm), so every plant's loop is as noisy relative to its operating point."""
    return float(np.max(np.abs(y0))) / 10.0


def _commissioning(quiet):
    return _commissioning_of(current_plant(), bool(quiet))


@functools.lru_cache(maxsize=8)
def _commissioning_of(plant, quiet):
    model, ctrl, y0 = contract_loop(plant)
    sc = contract_scales(plant)
    ref = Constant(y0) if quiet else _reference(plant)
    tr = simulate(model, ctrl, ref, horizon=sc["horizon"], Ts=sc["Ts"], noise=MeasurementNoise(std=sc["noise_std"]),
                  seed=4, n_runs=1)
    return tr.t, tr.measured_input[0], tr.y[0]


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

    Default: 3 runs ``(3, N, p)`` with a 10 % reference step at 50 s (10 -> 11 cm on the four-tank)
    and 0.05 cm measurement noise.  ``quiet=True``: one run at rest at the
    design point (10 cm), no noise.  For a ``detector`` that asks for extra
    measurements (:meth:`Detector.extra_measurements`) they are appended to
    ``y``, measured as the study runner measures them (with their noise,
    none when ``quiet``).
    """
    tr = _trace(bool(quiet))
    y = tr.y.copy()
    extra = () if detector is None else tuple(detector.extra_measurements(contract_loop()[0]))
    if extra:
        from ..detector import measure_signals

        if quiet:
            extra = tuple((n, 0.0) for n, _ in extra)
        y = np.concatenate([y, measure_signals(tr.signals, extra, 3, tr.run_ids)], axis=-1)
    return tr.measured_input.copy(), y


def _name(d):
    return type(d).__name__


def _setup_for(d, n_runs=_N_BATCH, quiet=False):
    setup = contract_setup(n_runs, quiet, commissioning=bool(getattr(d, "needs_commissioning", False)))
    extra = tuple(n for n, _ in d.extra_measurements(contract_loop()[0]))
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
