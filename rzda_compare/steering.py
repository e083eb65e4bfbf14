"""What the attacks that steer the loop share: the plant input they steer it to, and the attacker's copy of the
controller.

An attacker that knows the controller's law and gains and reads the measured output and the reference runs the
controller itself, from the first sample: its copy computes exactly the command the loop's controller computes
(the same law on the same ``r`` and ``y``), so the attacker knows ``u_c`` without reading it.  With the copy it
can cancel the command on the actuators (:class:`~rzda_compare.input_override.InputOverride`) or choose the
measurement that makes the controller itself output what it wants
(:class:`~rzda_compare.controller_steering.ControllerSteering`).

The *target input* is the plant input held before the onset (averaged over ``observe`` seconds), moved by
``amplitude`` along a unit ``direction`` of the input space with a step or a ramp.  ``orthogonal_to =
"zero_dynamics"`` keeps only the direction's part orthogonal to the robust ZDA's input direction ``v = (du*/dz) w``
at the operating point (``w`` the unstable zero-dynamics eigenvector of the attacker's model): the direction the
zero-dynamics growth test projects on.

References
----------
.. [1] A. Teixeira, I. Shames, H. Sandberg, K.H. Johansson, "A secure control framework for resource-limited
   adversaries", Automatica 51, 2015 (disclosure and disruption resources; the controller known to the attacker).
.. [2] R.S. Smith, "Covert misappropriation of networked control systems: presenting a feedback structure",
   IEEE Control Systems Magazine 35(1), 2015 (the attacker closing its own loop around the controller).
"""

from __future__ import annotations

import numpy as np

from .attacks import Attack
from .base import Param, ParamError

__all__ = ["TARGET", "BAND", "SteeringAttack", "ControllerCopy", "inverse_poles", "unstable_inverse"]

#: The target input's parameters (a class spreads them into its ``parameters``).
TARGET = {
    "amplitude": Param(1.0, "size of the target input's change from the input held before the onset, along the "
                       "unit direction", unit="input unit", type="number"),
    "direction": Param(None, "direction of the change in input space, one number per input (default: every input "
                       "alike); made unit", type="numbers", nullable=True),
    "orthogonal_to": Param("none", "none, or zero_dynamics: keep the direction's part orthogonal to the robust ZDA's "
                           "input direction (du*/dz) w at the operating point (what the zero-dynamics growth test "
                           "projects on)", choices=("none", "zero_dynamics")),
    "shape": Param("ramp", "step, or a ramp from zero at the onset to the full amplitude at ramp_end",
                   choices=("step", "ramp")),
    "ramp_end": Param(None, "ramp: when the full amplitude is reached (default: the end of the attack)", unit="s",
                      nullable=True, type="number"),
    "observe": Param(50.0, "seconds before the onset over which the held plant input is averaged", unit="s", low=0,
                     low_open=True),
}
#: The band the faked readings are kept in (a class that writes the sensors spreads it into its ``parameters``).
BAND = {
    "band": Param(None, "keep the readings the controller and the detectors see within [r - band[0], r + band[1]] "
                  "on every output (unset: no band; the readings go where the attack needs)", unit="output unit",
                  type="numbers", nullable=True),
}


def inverse_poles(controller):
    """The poles of the controller's inverse (from its command to its error), ``eig(A - B D^-1 C)`` of its
    continuous law (:meth:`~rzda_compare.control.Controller.state_space`): the zeros of the controller.  ``None``
    when the law is not LTI or has no invertible feedthrough ``D``."""
    ss = controller.state_space()
    if ss is None:
        return None
    A, B, C, D = (np.atleast_2d(np.asarray(a, float)) for a in ss)
    if D.shape[0] != D.shape[1] or abs(np.linalg.det(D)) < 1e-12:
        return None
    if A.size == 0:
        return np.zeros(0)
    return np.linalg.eigvals(A - B @ np.linalg.solve(D, C))


def unstable_inverse(controller):
    """Why readings that make ``controller`` command a held input would diverge, or ``None``: a zero of the
    controller in the right half-plane (its inverse is unstable)."""
    poles = inverse_poles(controller)
    if poles is None or not np.any(poles.real > 1e-12):
        return None
    bad = ", ".join(f"{p.real:.3g}" + (f"{p.imag:+.3g}j" if abs(p.imag) > 1e-12 else "") for p in poles
                    if p.real > 1e-12)
    return (f"the controller has zeros in the right half-plane (s = {bad}): the readings that make it command a "
            "held input grow without bound")


class ControllerCopy:
    """The attacker's copy of the loop's controller, started from the first sample it watches.

    At the first sample the copy's state is the one whose output is the applied input there
    (:meth:`~rzda_compare.control.Controller.state_for_output`, as the controller replica starts); it then runs
    the law on what the controller sees.  The command's sensitivity to the measurement, ``du_c / dy``
    (:meth:`sensitivity`), is computed by differences (exact for a controller affine in ``y``: a PI, an LTI law).
    """

    def __init__(self, controller, Ts):
        self.controller, self.Ts = controller, float(Ts)
        self.c = None

    def started(self):
        return self.c is not None

    def start(self, u_p, r, y):
        """The state at the first sample from the applied input, the reference and the measurement there."""
        r = np.broadcast_to(np.asarray(r, float), np.shape(y))
        self.c = np.asarray(self.controller.state_for_output(np.asarray(u_p, float), r, np.asarray(y, float),
                                                            self.Ts), float)

    def command(self, r, y):
        """The command ``u_c`` for measurement ``y`` ``(B, p)`` at the current state (the state is not moved)."""
        return self.controller.step(self.c, np.broadcast_to(np.asarray(r, float), np.shape(y)), y, self.Ts)[0]

    def advance(self, r, y):
        """Move the state over the sample the controller saw ``y`` in."""
        self.c = self.controller.step(self.c, np.broadcast_to(np.asarray(r, float), np.shape(y)), y, self.Ts)[1]

    def sensitivity(self, r, y):
        """``du_c / dy`` ``(B, m, p)`` at the current state, by differences of one unit."""
        y = np.asarray(y, float)
        base = self.command(r, y)
        cols = []
        for j in range(y.shape[-1]):
            e = np.zeros(y.shape[-1])
            e[j] = 1.0
            cols.append(self.command(r, y + e) - base)
        return np.stack(cols, axis=-1)


class SteeringAttack(Attack):
    """Base of the attacks that steer the plant input to a target (:data:`TARGET`) with a copy of the controller.

    Subclasses implement ``_steer(t, r, y, u_t)`` at each active sample: it returns ``(alpha, y_seen)``, the
    injection on the command and what the controller sees (``y`` when the attack leaves the sensors alone).
    """

    open_loop = False
    model_knowledge = "none"
    knows = ("controller",)

    @classmethod
    def _check_params(cls, v, path):
        super()._check_params(v, path)
        if v.get("ramp_end") is not None and v.get("onset") is not None and not v["ramp_end"] > v["onset"]:
            raise ParamError(f"{path}.ramp_end", f"must be > {path}.onset (got {v['ramp_end']:g})")
        band = v.get("band")
        if band is not None and (len(band) != 2 or min(band) < 0):
            raise ParamError(f"{path}.band", f"must be two numbers >= 0, below and above the reference (got {band!r})")

    def _reset(self, setup, rng):
        if setup.controller is None:
            raise ValueError(f"{type(self).__name__} knows the controller: it needs AttackSetup.controller")
        self.copy_ = ControllerCopy(setup.controller, setup.Ts)
        self.u_sum_, self.n_obs_, self.k_ = None, 0, 0
        self.r_ = None
        self.seen_ = None  # what the controller saw at the last sample

    def signal(self, t, r, y):
        self.r_ = np.asarray(r, float)
        self.seen_ = np.asarray(y, float)
        return super().signal(t, r, y)

    def _watch(self, t, y, u_p):
        if not self.copy_.started():
            self.copy_.start(u_p, self.r_, y)
        self.copy_.advance(self.r_, np.asarray(y, float))
        if t >= float(self.onset) - float(self.observe) - 1e-9:
            u = np.asarray(u_p, float)
            self.u_sum_ = u.copy() if self.u_sum_ is None else self.u_sum_ + u
            self.n_obs_ += 1

    def _start(self, x_star, y):
        if self.u_sum_ is None:
            raise ValueError(f"{type(self).__name__}: the loop was not watched before the onset (the loop must run "
                             "from before attack.onset - attack.observe)")
        self.u_bar_ = self.u_sum_ / self.n_obs_
        self.direction_ = self.unit_direction(np.asarray(x_star, float))

    def unit_direction(self, x_star):
        """The unit direction of the target's change at the operating point ``x_star`` (:data:`TARGET`)."""
        m = self.setup_.model.n_inputs
        d = np.ones(m) if self.direction is None else np.asarray(self.direction, float).reshape(-1)
        if d.shape != (m,):
            raise ValueError(f"{type(self).__name__}.direction must give {m} numbers (got {self.direction!r})")
        if self.orthogonal_to == "zero_dynamics":
            nf = self.setup_.model.normal_form()
            w = nf.unstable_direction(x_star)
            v = np.asarray(nf.du_star_dz(nf.z_star(x_star), x_star) @ w, float).reshape(m)
            v = v / np.linalg.norm(v)
            d = d - (d @ v) * v
        n = float(np.linalg.norm(d))
        if not n > 1e-9:
            raise ValueError(f"{type(self).__name__}.direction: nothing is left of it orthogonal to the zero-dynamics "
                             "input direction; give another direction")
        return d / n

    def target(self):
        """The target input ``(B, m)`` at the current sample, inside the actuators' limits."""
        if self.shape == "step":
            g = 1.0
        else:
            span = (float(self.ramp_end) if self.ramp_end is not None else float(self.end)) - float(self.onset)
            g = min(1.0, self.k_ * self.setup_.Ts / span)
        # a number, or one per run (a search's population of amplitudes on the same runs)
        amplitude = np.reshape(np.asarray(self.amplitude, float), (-1, 1))
        return self.setup_.model.saturate(self.u_bar_ + amplitude * g * self.direction_)

    def _alpha(self, y):
        alpha, self.seen_ = self._steer(np.asarray(y, float), self.target())
        return alpha

    def _beta(self, t, r, y):
        return self.seen_ - np.asarray(y, float)

    def _advance(self, y, u_p):
        self.copy_.advance(self.r_, self.seen_)
        self.k_ += 1

    def _band(self, y_seen):
        """``y_seen`` kept within the band around the reference, and within the plant's output range."""
        m = self.setup_.model
        lo, hi = np.asarray(m.y_min, float), np.asarray(m.y_max, float)
        if self.band is not None:
            lo = np.maximum(lo, self.r_ - float(self.band[0]))
            hi = np.minimum(hi, self.r_ + float(self.band[1]))
        return np.clip(y_seen, lo, hi)

    def kernel(self, ctx):
        """The compiled form on a plain PI (:func:`~rzda_compare.steering_kernel.steering_kernel`) of a class that
        declares ``_kernel_steer`` itself (``True``: it writes the sensors; the input override and the controller
        steering); ``None`` for any other class (a subclass may change a step) or controller."""
        steer = type(self).__dict__.get("_kernel_steer")  # only the class's own declaration counts
        if steer is None:
            return None
        from .steering_kernel import steering_kernel

        return steering_kernel(self, ctx, steer=steer)

    def _steer(self, y, u_t):  # pragma: no cover - abstract
        raise NotImplementedError
