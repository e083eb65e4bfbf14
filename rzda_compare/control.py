"""Controllers: the contract, the decentralised PI with static feedforward, and any LTI controller.

A controller's state (the integrators) is an array passed in and out, so
one controller object serves a whole batch of runs and also the detector's
copy of the loop (the paper's detector closes the nominal model with *the
same* controller).  It is built for a model: the feedforward is that
model's steady input at the reference.

References
----------
.. [1] Behnia et al., arXiv 2506.03298 (2025), eq. (contsim).
.. [2] K.J. Åström, T. Hägglund, *Advanced PID Control*, ISA 2006, §3.5
   (anti-windup by conditional integration).
"""

from __future__ import annotations

import numpy as np

from .base import Hyperparameters, Param
from .plant import Plant

__all__ = ["Controller", "PIController", "LTIController", "closed_loop_poles", "loop_step", "kalman_gain",
           "ANTI_WINDUP", "DISCRETISATIONS"]

ANTI_WINDUP = ("none", "conditional")
#: how an LTI controller given in continuous time is run at the sample period (``control.c2d`` methods)
DISCRETISATIONS = ("tustin", "zoh", "foh", "backward_diff", "euler")


class Controller(Hyperparameters):
    """Base class of controllers: ``u = output(c, r, y)``, ``(u, c_next) = step(c, r, y, Ts)``.

    Subclasses store their hyperparameters in ``__init__`` (the model the
    feedforward comes from is one of them) and implement
    :meth:`initial_state`, :meth:`output` and :meth:`step`.
    """

    #: number of controller state entries per run
    n_state = 0

    def initial_state(self, u_target, r):  # pragma: no cover - abstract
        """Controller state whose output is ``u_target`` when ``y = r`` (a loop at rest)."""
        raise NotImplementedError

    def initial_state_at(self, u_target, r, Ts):
        """:meth:`initial_state` for the law run at sample period ``Ts`` (the engine's call; default: the same)."""
        return self.initial_state(u_target, r)

    def state_for_output(self, u_target, r, y, Ts):
        """A state whose output is ``u_target`` for reference ``r`` and measurement ``y`` (a detector's replica of
        the controller starts there, matching the first plant input it sees).

        Parameters
        ----------
        u_target, r, y : arrays ``(..., m)``, ``(..., p)``, ``(..., p)``
        Ts : float
            The sample period the law runs at.

        Returns
        -------
        ndarray ``(..., n_state)``
        """
        raise NotImplementedError(f"{type(self).__name__} does not say which state gives a required output "
                                  "(Controller.state_for_output)")

    def output(self, c, r, y):  # pragma: no cover - abstract
        raise NotImplementedError

    def step(self, c, r, y, Ts):  # pragma: no cover - abstract
        """Output for this sample and the state at the next one."""
        raise NotImplementedError

    def state_space(self):
        """The controller's law in continuous time from the error ``e = r - y`` to its output, when it is LTI.

        Returns
        -------
        tuple of ndarray or None
            ``(A, B, C, D)`` of ``c' = A c + B e``, ``u = C c + D e`` (plus the feedforward); ``None`` when the
            law is not linear time-invariant (the default).  The loop's stability check
            (:func:`closed_loop_poles`) uses it.
        """
        return None

    def u_ff(self, r):
        """Static feedforward ``u_ff(r)`` (default none)."""
        m = getattr(self, "model", None)
        return np.zeros(np.shape(r)[:-1] + ((m.n_inputs if m is not None else np.shape(r)[-1]),))

    def pi_form(self):
        """The controller's law as a decentralised PI, when it is one: what compiled paths run.

        Returns
        -------
        tuple of ndarray or None
            ``(kp, ki)`` (one gain per channel) when ``output`` is ``u_ff(r) + kp (r - y) + ki c`` and
            ``step`` integrates ``c' = r - y`` with no anti-windup; ``None`` otherwise (the default: the
            loop runs on numpy, and detectors that rebuild a PI refuse the controller).
        """
        return None


class PIController(Controller):
    """Decentralised PI with static feedforward, ``u = u_ff(r) + kp e + ki c``, ``c' = e``.

    The error is ``e = r - y`` (the paper prints ``y - r``, with which its
    gains give a diverging loop).  The feedforward is the steady input of
    ``model`` at the reference (paper eq. contsim).

    Parameters
    ----------
    kp, ki : sequence of floats, one per channel
        Diagonal proportional [input unit per output unit] and integral
        [same, per s] gains.
    model : Plant
        The model the feedforward is built from (the nominal model).
    feedforward : bool
        Use the static feedforward (default True).
    anti_windup : {"none", "conditional"}
        ``"conditional"``: a channel's integrator holds while its output is
        outside the model's input limits and the error would push it further.
    """

    parameters = {
        "kp": Param([1.0], "proportional gains, one per channel", unit="input unit per output unit", type="numbers"),
        "ki": Param([0.01], "integral gains, one per channel (non-zero)", unit="input unit per output unit per s",
                    type="numbers"),
        "feedforward": Param(True, "add the nominal model's steady input at the reference"),
        "anti_windup": Param("none", "integrator anti-windup", choices=ANTI_WINDUP),
    }

    @classmethod
    def _param_names(cls):
        return [*cls.parameters, "model"]

    def __init__(self, kp, ki, model, feedforward=True, anti_windup="none"):
        self.kp = tuple(float(v) for v in np.ravel(kp))
        self.ki = tuple(float(v) for v in np.ravel(ki))
        if not isinstance(model, Plant):
            raise TypeError(f"PIController.model must be a Plant (got {type(model).__name__})")
        m = model.n_inputs
        if len(self.kp) != m or len(self.ki) != m:
            raise ValueError(f"PIController.kp and ki must have {m} entries, one per input of {model.name} "
                             f"(got {list(kp)!r} and {list(ki)!r})")
        if not all(np.isfinite(v) for v in self.kp + self.ki):
            raise ValueError(f"PIController.kp and ki must be finite (got {list(kp)!r}, {list(ki)!r})")
        if any(v == 0 for v in self.ki):
            raise ValueError(f"PIController.ki entries must be non-zero (got {list(ki)!r})")
        if anti_windup not in ANTI_WINDUP:
            raise ValueError(f"PIController.anti_windup must be one of {list(ANTI_WINDUP)} (got {anti_windup!r})")
        self.model = model
        self.feedforward = bool(feedforward)
        self.anti_windup = anti_windup
        self._kp = np.array(self.kp)
        self._ki = np.array(self.ki)
        self.n_state = m

    @property
    def proportional_gain(self):
        """``kp`` as an array, one gain per output (read-only copy)."""
        return self._kp.copy()

    @property
    def integral_gain(self):
        """``ki`` as an array, one gain per output (read-only copy)."""
        return self._ki.copy()

    def pi_form(self):
        """``(kp, ki)`` without anti-windup, unless a subclass changes :meth:`output` or :meth:`step`.

        Returns
        -------
        tuple of ndarray or None
        """
        own = type(self).output is PIController.output and type(self).step is PIController.step
        return (self.proportional_gain, self.integral_gain) if own and self.anti_windup == "none" else None

    def state_space(self):
        """``(0, I, diag(ki), diag(kp))``: the integrators ``c' = e`` and ``u = kp e + ki c`` (anti-windup aside)."""
        m = len(self.kp)
        return np.zeros((m, m)), np.eye(m), np.diag(self._ki), np.diag(self._kp)

    def __repr__(self):
        return (f"PIController(kp={self.kp}, ki={self.ki}, model={self.model!r}, "
                f"feedforward={self.feedforward}, anti_windup={self.anti_windup!r})")

    def u_ff(self, r):
        """Static feedforward ``u_ff(r)``."""
        if not self.feedforward:
            return np.zeros(np.shape(r)[:-1] + (self.model.n_inputs,))
        return self.model.steady_input(r, check=False)

    def output(self, c, r, y):
        """Controller output ``u_c`` for integrator state ``c``, reference ``r`` and measurement ``y``."""
        return self.u_ff(r) + self._kp * (r - y) + self._ki * c

    def _u_ff_held(self, r):
        """``u_ff(r)``, computed again only when ``r`` changes (a reference is mostly held)."""
        last = getattr(self, "_held", None)
        if last is None or last[0].shape != np.shape(r) or not (last[0] == r).all():  # array_equal, without its checks
            r = np.array(r, dtype=float)
            last = self._held = (r, self.u_ff(r))
        return last[1]

    def u_ff_sequence(self, r):
        """``u_ff`` of every row of ``r`` ``(N, p)``, each row computed as :meth:`step` computes it (once per
        stretch where the row is held: a reference is mostly held)."""
        r = np.asarray(r, dtype=float)
        if len(r) == 0:
            return np.zeros((0, self.model.n_inputs))
        start = np.flatnonzero(np.concatenate([[True], np.any(r[1:] != r[:-1], axis=1)]))  # where r changes
        held = np.stack([self.u_ff(np.array(r[k])) for k in start])
        return np.repeat(held, np.diff(np.append(start, len(r))), axis=0)

    def step(self, c, r, y, Ts):
        """``(u_c, c_next)``: the output now and the integrator after one sample of ``Ts``."""
        e = r - y
        u = self._u_ff_held(r) + self._kp * e + self._ki * c
        if self.anti_windup == "none":
            return u, c + Ts * e
        m = self.model
        push = self._ki * e  # the direction the integrator moves the output
        hold = ((u >= m.u_max) & (push > 0)) | ((u <= m.u_min) & (push < 0))
        return u, np.where(hold, c, c + Ts * e)

    def initial_state(self, u_target, r):
        """Integrator state that makes the output ``u_target`` when ``y = r`` (a loop at rest)."""
        return (np.asarray(u_target, float) - self.u_ff(r)) / self._ki

    integrator_for = initial_state

    def state_for_output(self, u_target, r, y, Ts):
        """The integrators ``(u_target - u_ff(r) - kp (r - y)) / ki``."""
        return (u_target - self.u_ff(r) - self.proportional_gain * (r - y)) / self.integral_gain


class LTIController(Controller):
    """A linear time-invariant controller given as a transfer function, run at the sample period.

    ``U(s) = (num(s) / den(s)) E(s)`` with ``e = r - y``, the same on every channel (decentralised), plus the
    model's steady input at the reference when ``feedforward`` is on.  It is discretised at the loop's
    sample period with ``control.c2d`` (``method``) and runs as a state space, one state vector per run.

    Parameters
    ----------
    num, den : sequence of floats
        Coefficients of the numerator and the denominator, highest power first (python-control's
        convention); the transfer function must be proper.
    model : Plant
        The model the controller is built for (the nominal model): its channels and feedforward.
    method : str
        Discretisation (one of :data:`DISCRETISATIONS`), default ``"tustin"``.
    feedforward : bool
        Add the model's steady input at the reference (default False: an integrator in ``den`` holds it).

    Examples
    --------
    Park et al.'s band-limited PD with integral action on their hydro-turbine power system:

    >>> from rzda_compare.hydro_turbine import HydroTurbine
    >>> c = LTIController([1.8124, -18.8558, 0.1523], [0.01, 1.0, 0.0], model=HydroTurbine())
    >>> c.n_state
    2
    """

    parameters = {
        "num": Param([1.0], "numerator coefficients of the transfer function from e = r - y, highest power first",
                     type="numbers"),
        "den": Param([1.0, 0.0], "denominator coefficients, highest power first (proper: not of lower degree)",
                     type="numbers"),
        "method": Param("tustin", "how the continuous-time law is run at the sample period (control.c2d)",
                        choices=DISCRETISATIONS),
        "feedforward": Param(False, "add the nominal model's steady input at the reference"),
    }

    @classmethod
    def _param_names(cls):
        return [*cls.parameters, "model"]

    def __init__(self, num, den, model, method="tustin", feedforward=False):
        import control as ct

        self.num = tuple(float(v) for v in np.ravel(num))
        self.den = tuple(float(v) for v in np.ravel(den))
        if not isinstance(model, Plant):
            raise TypeError(f"LTIController.model must be a Plant (got {type(model).__name__})")
        if not self.num or not self.den or not all(np.isfinite(v) for v in self.num + self.den):
            raise ValueError(f"LTIController.num and den must be non-empty lists of finite numbers "
                             f"(got {list(num)!r}, {list(den)!r})")
        den_t = np.trim_zeros(np.array(self.den), "f")
        num_t = np.trim_zeros(np.array(self.num), "f")
        if den_t.size == 0:
            raise ValueError("LTIController.den must not be all zeros")
        if num_t.size > den_t.size:
            raise ValueError(f"LTIController: the transfer function must be proper (numerator of degree "
                             f"{num_t.size - 1} over a denominator of degree {den_t.size - 1})")
        if method not in DISCRETISATIONS:
            raise ValueError(f"LTIController.method must be one of {list(DISCRETISATIONS)} (got {method!r})")
        self.model = model
        self.method = method
        self.feedforward = bool(feedforward)
        siso = ct.ss(ct.tf(list(num_t) if num_t.size else [0.0], list(den_t)))
        m = model.n_inputs
        A1, B1, C1, D1 = (np.atleast_2d(np.asarray(M, float)) for M in (siso.A, siso.B, siso.C, siso.D))
        self._siso = (A1, B1, C1, D1)
        eye = np.eye(m)
        self._ss = (np.kron(eye, A1), np.kron(eye, B1), np.kron(eye, C1), np.kron(eye, D1))
        self.n_state = self._ss[0].shape[0]
        self._discrete = {}

    def state_space(self):
        return tuple(M.copy() for M in self._ss)

    def discrete(self, Ts):
        """``(Ad, Bd, Cd, Dd)`` of the law at sample period ``Ts`` (cached per ``Ts``)."""
        import control as ct

        Ts = float(Ts)
        if Ts not in self._discrete:
            A, B, C, D = self._ss
            if A.size == 0:  # a static gain
                self._discrete[Ts] = (A, B, C, D)
            else:
                sd = ct.c2d(ct.ss(A, B, C, D), Ts, method=self.method)
                self._discrete[Ts] = tuple(np.asarray(M, float) for M in (sd.A, sd.B, sd.C, sd.D))
        return self._discrete[Ts]

    def u_ff(self, r):
        if not self.feedforward:
            return super().u_ff(r)
        return self.model.steady_input(r, check=False)

    def output(self, c, r, y):
        """The controller output for state ``c``, reference ``r`` and measurement ``y`` (continuous-time ``C``, ``D``).

        The sampled law's output map depends on the discretisation; :meth:`step` gives it at the period run.
        """
        _, _, C, D = self._ss
        return self.u_ff(r) + np.asarray(c) @ C.T + (np.asarray(r) - np.asarray(y)) @ D.T

    def step(self, c, r, y, Ts):
        """``(u_c, c_next)`` of the law discretised at ``Ts``."""
        Ad, Bd, Cd, Dd = self.discrete(Ts)
        e = np.asarray(r, float) - np.asarray(y, float)
        c = np.asarray(c, float)
        u = self.u_ff(r) + c @ Cd.T + e @ Dd.T
        return u, c @ Ad.T + e @ Bd.T

    def initial_state(self, u_target, r, Ts=None):
        """A controller state at rest (``e = 0``) whose output is ``u_target``.

        Least squares on ``A c = 0``, ``C c = u_target - u_ff(r)`` (continuous time), or with ``Ts`` on
        ``(Ad - I) c = 0``, ``Cd c = u_target - u_ff(r)`` of the law run at ``Ts``; exact when the law has an
        integrator on every channel.
        """
        n = self.n_state
        if Ts is None:
            A, _, C, _ = self._ss
        else:
            Ad, _, C, _ = self.discrete(Ts)
            A = Ad - np.eye(n)
        need = np.asarray(u_target, float) - self.u_ff(r)
        flat = need.reshape(-1, need.shape[-1])
        rhs = np.concatenate([np.zeros((flat.shape[0], n)), flat], axis=-1)
        sol, *_ = np.linalg.lstsq(np.vstack([A, C]), rhs.T, rcond=None)
        return sol.T.reshape(need.shape[:-1] + (n,))

    def initial_state_at(self, u_target, r, Ts):
        return self.initial_state(u_target, r, Ts=Ts)

    def state_for_output(self, u_target, r, y, Ts):
        """Least squares on ``Cd c = u_target - u_ff(r) - Dd (r - y)`` and ``(Ad - I) c = -Bd (r - y)``: the
        output matches, and the state moves as little as the error allows."""
        Ad, Bd, Cd, Dd = self.discrete(Ts)
        n = self.n_state
        e = np.asarray(r, float) - np.asarray(y, float)
        need = np.asarray(u_target, float) - self.u_ff(r) - e @ Dd.T
        need, e = np.broadcast_arrays(need, e)
        flat_need, flat_e = need.reshape(-1, need.shape[-1]), e.reshape(-1, e.shape[-1])
        rhs = np.concatenate([-(flat_e @ Bd.T), flat_need], axis=-1)
        sol, *_ = np.linalg.lstsq(np.vstack([Ad - np.eye(n), Cd]), rhs.T, rcond=None)
        return sol.T.reshape(need.shape[:-1] + (n,))

    def __repr__(self):
        return (f"LTIController(num={list(self.num)}, den={list(self.den)}, model={self.model!r}, "
                f"method={self.method!r}, feedforward={self.feedforward})")


def closed_loop_poles(plant, controller: Controller, x_ref, sign=+1):
    """Poles [1/s] of ``plant`` linearised at ``x_ref`` in closed loop with the controller's linear law.

    ``sign=+1``: ``e = r - y`` (the corrected reading); ``sign=-1``: ``e = y - r``
    (as printed).  The controller's law is its :meth:`Controller.state_space` (a PI's: ``c' = e``,
    ``u = kp e + ki c``).

    Parameters
    ----------
    plant : Plant
        The plant, linearised at ``x_ref``.
    controller : Controller
        A controller with a linear law (:meth:`Controller.state_space`).
    x_ref : array_like, shape (p,)
        The output set-point.
    sign : {+1, -1}
        The error's sign convention.

    Returns
    -------
    numpy.ndarray of complex
        The closed loop's eigenvalues (states, then the controller's).

    Raises
    ------
    TypeError
        If the controller's law is not linear (``state_space()`` is ``None``).
    """
    law = controller.state_space()
    if law is None:
        raise TypeError(f"{type(controller).__name__} has no linear law (state_space() is None): its loop's poles "
                        "are not defined")
    Ac, Bc, Cc, Dc = law
    sys, _, _ = plant.linearize(x_ref)
    A, B, C = np.asarray(sys.A), np.asarray(sys.B), np.asarray(sys.C)
    # e = sign * (r - y) with r = 0 in deviations: e = -sign * C x
    Acl = np.block([[A - sign * B @ Dc @ C, B @ Cc], [-sign * Bc @ C, Ac]])
    return np.linalg.eigvals(Acl)


def loop_step(controller, c, r, y, Ts):
    """One sample of a controller in a detector's copy of the loop: ``(u, c_next)``.

    A PI runs by its integrators, ``u = u_ff(r) + kp (r - y) + ki c``, ``c' = r - y`` (the paper's nominal loop:
    no anti-windup, whatever the controller's own setting); any other controller by its :meth:`Controller.step`.

    Parameters
    ----------
    controller : Controller
    c : ndarray ``(B, n_state)``
    r, y : ndarray ``(B, p)``
    Ts : float

    Returns
    -------
    tuple of ndarray
    """
    if isinstance(controller, PIController):
        return controller.output(c, r, y), c + Ts * (r - y)
    return controller.step(c, r, y, Ts)


def loop_rest_state(controller, model, y, Ts):
    """The state of a detector's copy of the loop at rest at output ``y``: a PI's zero integrators (its feedforward
    holds the model's steady input), another controller's state whose output is the model's steady input.

    Parameters
    ----------
    controller : Controller
    model : Plant
    y : ndarray ``(B, p)``
    Ts : float

    Returns
    -------
    ndarray ``(B, n_state)``
    """
    y = np.asarray(y, float)
    if isinstance(controller, PIController):
        return np.zeros(y.shape[:-1] + (controller.n_state,))
    return np.asarray(controller.state_for_output(model.steady_input(y, check=False), y, y, Ts), float)


#: :func:`kalman_gain`'s gains by their matrices (the last 256)
_GAINS: dict = {}


def kalman_gain(A, G, C, Q, R):
    """The stationary Kalman predictor's gain ``L`` of ``control.dlqe(A, G, C, Q, R)``, solved once per process for
    equal matrices: a study resets the same observer at the same design point in every case and block.

    Parameters
    ----------
    A, G, C, Q, R : array_like
        As :func:`control.dlqe`.

    Returns
    -------
    ndarray
        A copy of the gain (the caller may change it).
    """
    mats = [np.asarray(a, float) for a in (A, G, C, Q, R)]
    key = tuple((a.shape, a.tobytes()) for a in mats)
    L = _GAINS.get(key)
    if L is None:
        import control as ct

        if len(_GAINS) >= 256:
            _GAINS.clear()
        L = _GAINS[key] = np.asarray(ct.dlqe(*mats)[0], float)
    return L.copy()
