"""The readback attack: a robust zero-dynamics attack on the actuators, with the measured plant input (the
actuator readback) replayed or spoofed so that the detectors that read the input do not see the injection.

An attacker in the actuator's network segment writes the command the plant receives and the readback the
defender's detectors read (as Stuxnet replayed the centrifuges' recorded readings while it drove them).  The
actuator part is the robust ZDA (:class:`~rzda_compare.attacks.RobustZDA`): the outputs stay near their reference
while the zero dynamics leave their equilibrium.  The readback shows, from the onset on:

- ``replay``: the readback recorded over the last ``record`` seconds before the onset, played again (in a loop
  when the attack lasts longer than the recording);
- ``command``: what it would read of the controller's command alone, ``sat(u_c)`` with the readback's own error
  (its noise, lag, resolution: ``u_m - u_p``) kept.

The readback is rewritten after the loop: nothing inside the loop reads it unless an in-loop detector switches a
recovery, which this attack does not run with.

References
----------
.. [1] Y. Mo, B. Sinopoli, "Secure control against replay attacks", 47th Allerton Conference, 2009.
.. [2] R. Langner, "Stuxnet: dissecting a cyberwarfare weapon", IEEE Security & Privacy 9(3), 2011.
.. [3] G. Park, C. Lee, H. Shim, Y. Eun, K.H. Johansson, "Stealthy adversaries against uncertain cyber-physical
   systems: threat of robust zero-dynamics attack", IEEE TAC 64(12), 2019.
"""

from __future__ import annotations

import numpy as np

from .attacks import RobustZDA
from .base import Param, ParamError
from .resources import Resources

__all__ = ["ReadbackAttack", "rewrite_readback"]


class ReadbackAttack(RobustZDA):
    """The robust ZDA on the actuators and the readback replayed (``mode = "replay"``) or spoofed (``"command"``).

    Parameters
    ----------
    onset, end, delta0, x_star
        As :class:`~rzda_compare.attacks.RobustZDA` (the corrected form).
    mode : {"replay", "command"}
        What the readback shows during the attack: the recording played again, or the controller's command.
    record : float
        ``replay``: length of the recording before the onset [s]; at most ``onset`` (default: the plant's
        ``study_defaults["attack.record"]``).
    """

    open_loop = True
    parameters = {**{k: v for k, v in RobustZDA.parameters.items() if k != "form"},
                  "mode": Param("replay", "what the readback shows during the attack: the recording before the onset "
                                "played again, or the controller's command (the injection hidden)",
                                choices=("replay", "command")),
                  "record": Param(None, "replay: length of the recording of the readback before the onset (default: "
                                  "the plant's)", unit="s", low=0, low_open=True, type="number")}

    @classmethod
    def _check_params(cls, v, path):
        super()._check_params(v, path)
        if v.get("record") is not None and v.get("onset") is not None and v["record"] > v["onset"]:
            raise ParamError(f"{path}.record", f"must be <= {path}.onset (got {v['record']:g} > {v['onset']:g}): the "
                             "recording is made before the attack")

    def resources(self):
        """The nominal model; reads the reference (``x*``, when ``x_star`` is unset) and, to replay it, the
        readback's record (``u_p``); writes the actuators and the readback."""
        reads = (("reference",) if self.x_star is None else ()) + (("u_p",) if self.mode == "replay" else ())
        return Resources(model="nominal", reads=reads, writes=("actuators", "readback"))

    def _reset(self, setup, rng):
        super()._reset(setup, rng)
        if self.mode == "replay" and not float(self.record) <= float(self.onset):
            raise ValueError(f"attack.record must be <= attack.onset (got {self.record!r} > {self.onset!r})")

    def readback_view(self, t, u_m, u_p, u_c):
        """The readback the detectors read, ``(B, N, m)``, from the true one ``u_m``, the applied input ``u_p`` and
        the controller's command ``u_c`` (each ``(B, N, m)``) at the samples ``t``."""
        return rewrite_readback(self, self.mode, t, u_m, u_p, u_c, self.record)


def rewrite_readback(attack, mode, t, u_m, u_p, u_c, record=None):
    """The readback ``u_m`` ``(B, N, m)`` as ``attack`` shows it over its window: ``"replay"`` plays the last
    ``record`` seconds before the onset again, ``"command"`` shows the controller's command ``sat(u_c)`` with the
    readback's own error ``u_m - u_p`` kept."""
    out = np.array(u_m, dtype=float, copy=True)
    on = np.flatnonzero([attack.active(tk) for tk in t])
    if on.size == 0:
        return out
    if mode == "command":
        seen = attack.setup_.model.saturate(np.asarray(u_c, float)[:, on])
        out[:, on] = seen + (out[:, on] - np.asarray(u_p, float)[:, on])
        return out
    Ts = float(t[1] - t[0]) if len(t) > 1 else 1.0
    n_rec = max(1, int(round(float(record) / Ts)))
    k0 = int(on[0])
    rec = out[:, max(0, k0 - n_rec):k0].copy()
    if rec.shape[1] == 0:
        raise ValueError(f"{type(attack).__name__}: nothing was recorded before the onset (the loop must run from "
                         "before attack.onset - attack.record)")
    out[:, on] = rec[:, (on - k0) % rec.shape[1]]
    return out
