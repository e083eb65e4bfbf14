"""Batched sampled-data closed-loop simulation of the attacked four-tank loop.

At every sample ``t_k = k Ts`` (zero-order hold on everything computed):

1. measure ``y_k = x(t_k) + n_k``;
2. controller ``u_c = u_ff(r) + kp (r - y) + ki c`` (``c += Ts (r - y)``);
3. attack ``alpha_k`` (its state integrated with RK4 over the sample);
4. recovery ``z_r`` (the mitigator's correction from the previous sample); ``u_p = sat(u_c + alpha - z_r)``;
5. the paired detector's residual ``u_p - u_mc``; alarm; the mitigator updates its correction;
6. the plant is integrated over ``[t_k, t_k + Ts)`` with ``n_sub`` RK4 steps, ``u_p`` held,
   and projected on the physical set (no negative level).

All arrays carry a leading batch axis of ``B`` runs; one call simulates all
runs of a case.  Run ``i`` draws its noise from
``SeedSequence(seed, spawn_key=(i,))``, so it is identical alone or in a batch.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .attacks import RobustZDA, rk4_autonomous  # noqa: F401  (RobustZDA: the type of ``attack``)
from .control import PIController
from .detector import Detector, DetectorSetup
from .metrics import AlarmRule, CommissionedAlarm
from .mitigation import Mitigator, MitigatorSetup
from .plants.four_tank import FourTank

__all__ = ["MeasurementNoise", "Trace", "simulate", "DEFAULT_TS", "DEFAULT_N_SUB"]

#: Default sample period [s] and RK4 sub-steps, chosen by the convergence
#: test in ``benchmarks/convergence.py`` (see README).
DEFAULT_TS = 0.25
DEFAULT_N_SUB = 1


@dataclass(frozen=True)
class MeasurementNoise:
    """Additive Gaussian measurement noise on ``y``.

    Give either ``std`` [cm] or ``power`` (a spectral density, Simulink's
    band-limited white noise parameter) with its sample time ``ts`` [s];
    then ``std = sqrt(power / ts)``.  A value is held for ``ts`` seconds
    (``ts = None``: a new value every controller sample).
    """

    std: float | None = None
    power: float | None = None
    ts: float | None = None

    def __post_init__(self):
        if self.std is not None and self.power is not None:
            raise ValueError("noise: give noise_std or noise_power, not both")
        if self.std is not None and not (self.std >= 0 and math.isfinite(self.std)):
            raise ValueError(f"noise.noise_std must be >= 0 (got {self.std!r})")
        if self.power is not None:
            if not self.power >= 0:
                raise ValueError(f"noise.noise_power must be >= 0 (got {self.power!r})")
            if self.ts is None or not self.ts > 0:
                raise ValueError(f"noise.noise_ts must be > 0 with noise_power (got {self.ts!r})")
        if self.ts is not None and not self.ts > 0:
            raise ValueError(f"noise.noise_ts must be > 0 (got {self.ts!r})")

    @property
    def sigma(self):
        if self.power is not None:
            return math.sqrt(self.power / self.ts)
        return float(self.std or 0.0)

    def sample(self, t, seed, run_ids):
        """Noise ``(B, N, 2)`` at sample times ``t`` for runs ``run_ids``."""
        t = np.asarray(t)
        B = len(run_ids)
        out = np.zeros((B, len(t), 2))
        if self.sigma == 0:
            return out
        if self.ts is None:
            idx = np.arange(len(t))
        else:
            idx = np.floor(t / self.ts + 1e-9).astype(int)
        n = int(idx.max()) + 1
        for b, i in enumerate(run_ids):
            rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(int(i),)))
            out[b] = self.sigma * rng.standard_normal((n, 2))[idx]
        return out


@dataclass
class Trace:
    """Sampled signals of ``B`` runs on ``N`` samples (arrays ``(B, N, k)``, time ``(N,)``).

    Attributes
    ----------
    t : time [s]
    r : reference [cm], ``(N, 2)``
    y : measured levels h1, h2 [cm] (with noise)
    x : true levels h1, h2 [cm]
    z : zero dynamics z1, z2 [cm]
    h : levels h1..h4 [cm]
    u_c : controller output [V]
    alpha : attack signal [V]
    z_r : recovery signal (NN output) [V]
    u_p : plant input, after saturation [V]
    residual : the in-loop detector's residual ``u_p - u_mc`` [V] (``nan`` without one)
    u_mc : the nominal model's controller output [V]
    alarm : in-loop alarm state ``(B, N)``
    y_mc : output of the in-loop detector's nominal model [cm] (``nan`` when it has none)
    """

    t: np.ndarray
    r: np.ndarray
    y: np.ndarray
    x: np.ndarray
    z: np.ndarray
    h: np.ndarray
    u_c: np.ndarray
    alpha: np.ndarray
    z_r: np.ndarray
    u_p: np.ndarray
    residual: np.ndarray
    u_mc: np.ndarray
    alarm: np.ndarray
    run_ids: np.ndarray
    info: dict = field(default_factory=dict)
    y_mc: np.ndarray | None = None

    @property
    def n_runs(self):
        return self.y.shape[0]

    def run(self, i):
        """The trace of one run (by position in the batch) as a batch of 1."""
        sl = slice(i, i + 1)
        kw = {k: getattr(self, k)[sl] for k in ("y", "x", "z", "h", "u_c", "alpha", "z_r", "u_p",
                                                "residual", "u_mc", "alarm")}
        y_mc = None if self.y_mc is None else self.y_mc[sl]
        return Trace(t=self.t, r=self.r, run_ids=self.run_ids[sl], info=dict(self.info), y_mc=y_mc, **kw)

    def to_pandas(self):
        """Long table: one row per run and sample, one column per signal component."""
        import pandas as pd

        B, N = self.y.shape[:2]
        cols = {"run": np.repeat(self.run_ids, N), "t": np.tile(self.t, B),
                "r1": np.tile(self.r[:, 0], B), "r2": np.tile(self.r[:, 1], B)}
        for name, labels in (("y", ("y1", "y2")), ("h", ("h1", "h2", "h3", "h4")), ("z", ("z1", "z2")),
                             ("u_c", ("u_c1", "u_c2")), ("alpha", ("alpha1", "alpha2")),
                             ("z_r", ("z_r1", "z_r2")), ("u_p", ("u_p1", "u_p2")),
                             ("residual", ("res1", "res2")), ("u_mc", ("u_mc1", "u_mc2"))):
            arr = getattr(self, name)
            for j, lab in enumerate(labels):
                cols[lab] = arr[:, :, j].ravel()
        cols["alarm"] = self.alarm.ravel()
        return pd.DataFrame(cols)

    def save(self, path):
        """Write the arrays to a compressed ``.npz`` file."""
        arrays = {k: getattr(self, k) for k in ("t", "r", "y", "x", "z", "h", "u_c", "alpha", "z_r",
                                                "u_p", "residual", "u_mc", "alarm", "run_ids")}
        if self.y_mc is not None:
            arrays["y_mc"] = self.y_mc
        np.savez_compressed(path, **arrays)

    @classmethod
    def load(cls, path):
        with np.load(path) as d:
            return cls(**{k: d[k] for k in d.files})


def simulate(plant: FourTank, controller: PIController, reference, *, horizon=1200.0,
             Ts=DEFAULT_TS, n_sub=DEFAULT_N_SUB, attack: RobustZDA | None = None,
             detector: Detector | None = None, alarm: AlarmRule | None = None,
             mitigator: Mitigator | None = None, noise: MeasurementNoise | None = None,
             seed=0, n_runs=1, run_ids=None, x0=None, detector_model: FourTank | None = None):
    """Simulate ``n_runs`` runs of the sampled-data loop; returns a :class:`Trace`.

    Parameters
    ----------
    plant : FourTank
        The true plant.
    controller : PIController
        The loop's controller.
    reference : callable
        ``reference(t) -> (N, 2)`` levels [cm] (see :mod:`rzda_compare.references`).
    horizon : float
        Simulated time [s]; samples at ``0, Ts, ..., horizon``.
    Ts : float
        Sample period [s] of controller, attack, detector and recovery.
    n_sub : int
        RK4 sub-steps per sample for the plant (and the model-based blocks).
    attack : RobustZDA or DisclosureZDA, optional
    detector : Detector, optional
        The in-loop detector whose residual is recorded and drives the
        alarm; it is reset here with the ``detector_model`` (nominal).
    alarm : AlarmRule, optional
        Alarm rule that switches the mitigator on (needs ``detector``).
    mitigator : Mitigator, optional
        Recovery; its correction is subtracted from the plant input from the
        next sample on (switched on per run by the alarm, at onset, or always).
    noise : MeasurementNoise, optional
    seed : int
        Seed of the noise streams.
    n_runs : int
        Batch size ``B`` (ignored when ``run_ids`` is given).
    run_ids : sequence of int, optional
        Which runs of the seed to simulate (default ``range(n_runs)``).
    x0 : None or array (4,) of levels h1..h4
        Initial plant levels; ``None`` starts the loop at rest at ``r(0)``
        (plant at its steady state, integrator holding the steady input).
    detector_model : FourTank, optional
        The defender's nominal model (default: the controller's model).

    Returns
    -------
    Trace
    """
    if not (isinstance(Ts, (int, float)) and Ts > 0 and math.isfinite(Ts)):
        raise ValueError(f"Ts must be a finite number > 0 (got {Ts!r})")
    if not (isinstance(n_sub, int) and n_sub >= 1):
        raise ValueError(f"n_sub must be an integer >= 1 (got {n_sub!r})")
    if not horizon > 0:
        raise ValueError(f"horizon must be > 0 (got {horizon!r})")
    if mitigator is not None and getattr(mitigator, "switch", "alarm") == "alarm" and (detector is None or
                                                                                     alarm is None):
        raise ValueError("a mitigator with switch='alarm' needs an in-loop detector and an alarm rule")
    run_ids = np.arange(n_runs) if run_ids is None else np.asarray(run_ids, dtype=int)
    B = len(run_ids)
    N = int(round(horizon / Ts)) + 1
    t = np.arange(N) * Ts
    r_all = np.asarray(reference(t), float)
    if r_all.shape != (N, 2):
        raise ValueError(f"reference(t) must return shape ({N}, 2) (got {r_all.shape})")
    if not np.all(r_all > 0):
        raise ValueError(f"reference level must be > 0 cm (got min {r_all.min():g})")
    n_all = (noise or MeasurementNoise()).sample(t, seed, run_ids)

    # initial state: loop at rest at r(0)
    r0 = r_all[0]
    if x0 is None:
        s0 = plant.equilibrium(r0)
        u0 = plant.steady_input(r0)
    else:
        s0 = plant.from_levels(np.asarray(x0, float))
        u0 = controller.u_ff(r0)
    state = np.tile(s0, (B, 1))
    c = np.tile(controller.integrator_for(u0, r0), (B, 1))

    dmodel = detector_model or controller.model
    if detector is not None:
        detector.reset(DetectorSetup(model=dmodel, controller=controller, Ts=float(Ts), n_runs=B,
                                     n_sub=n_sub, x_design=tuple(r0)), seed=seed)
    cal = CommissionedAlarm(alarm, B) if (alarm is not None and detector is not None) else None
    if mitigator is not None:
        mitigator.reset(MitigatorSetup(model=dmodel, controller=controller, Ts=float(Ts), n_runs=B, n_sub=n_sub,
                                       reference=reference, onset=None if attack is None else attack.onset),
                        seed=seed)
    correction = np.zeros((B, 2))

    shape2 = (B, N, 2)
    rec = {k: np.zeros(shape2) for k in ("y", "u_c", "alpha", "z_r", "u_p", "u_mc")}
    rec["residual"] = np.full(shape2, np.nan)
    rec["y_mc"] = np.full(shape2, np.nan)
    rec["state"] = np.zeros((B, N, 4))
    rec["alarm"] = np.zeros((B, N), dtype=bool)
    h = Ts / n_sub
    att = None  # the attack's state
    Kp, Ki = controller._kp, controller._ki

    for k in range(N):
        tk = t[k]
        rk = r_all[k]
        rec["state"][:, k] = state
        y = state[:, 2:] + n_all[:, k]
        rec["y"][:, k] = y
        e = rk - y
        u_c = controller.u_ff(rk) + Kp * e + Ki * c
        c = c + Ts * e
        alpha = np.zeros((B, 2))
        attacking = attack is not None and attack.onset - 1e-9 <= tk < attack.end - 1e-9
        if attacking:
            if att is None:
                xs = rk if attack.x_star is None else np.asarray(attack.x_star, float)
                att = attack.start(xs, B, y)
            alpha = attack.alpha(att, y)
        z_r = correction
        u_p = plant.saturate(u_c + alpha - z_r)
        if attacking:
            att = attack.advance(att, y, u_p, h, n_sub)
        elif attack is not None and tk < attack.onset:
            attack.observe(u_p, Ts)  # an attacker with disclosure resources watches the loop
        res = al = None
        if detector is not None:
            res = detector.update(u_p, y)
            rec["residual"][:, k] = res
            rec["u_mc"][:, k] = getattr(detector, "u_mc_", np.nan)
            rec["y_mc"][:, k] = getattr(detector, "y_model_", np.nan)
            if cal is not None:
                al = cal.update(tk, res)
                rec["alarm"][:, k] = al
        if mitigator is not None:
            correction = mitigator.update(y, res, al, None if cal is None else cal.mean)
        rec["u_c"][:, k] = u_c
        rec["alpha"][:, k] = alpha
        rec["z_r"][:, k] = z_r
        rec["u_p"][:, k] = u_p
        state = rk4_autonomous(lambda s, u=u_p: plant.rhs(s, u), state, h, n_sub, plant.project)

    st = rec.pop("state")
    levels = plant.to_levels(st)
    info = {"Ts": float(Ts), "n_sub": n_sub, "seed": seed,
            "attack": repr(attack), "mitigator": repr(mitigator), "detector": repr(detector)}
    if mitigator is not None and hasattr(mitigator, "x_star_"):
        info["nn_x_star"] = mitigator.x_star_.copy()
    if cal is not None and cal.mean is not None:
        info["baseline_mean"] = cal.mean.copy()
        info["baseline_thr"] = cal.thr.copy()
    return Trace(t=t, r=r_all, x=st[:, :, 2:], z=st[:, :, :2], h=levels, run_ids=run_ids,
                 info=info, **rec)
