"""The standard blocks' kernels (:class:`~rzda_compare.components.kernel.Kernel`): the plant (with the
disturbances that add inputs or gains), the output sensors, an open-loop attack, the controller's law, the
saturation and the exact readback, each the same operations as the block's numpy code."""

from __future__ import annotations

import numpy as np

from ..compiled import disturbed_loop, plant_kernels
from ..compiled.codegen import _consts, _each, _emit, _rk4_block
from .kernel import Kernel, signal

I4, I8, I12, I16 = " " * 4, " " * 8, " " * 12, " " * 16


def _disturbed_rate(plant, s, u, w, dx):
    """``x'`` of the true plant under disturbances: ``rhs(s, u)`` plus the declared inputs' and the channels'
    parts (``w``, ``dx`` may be ``None``); one definition for the numpy and the compiled step."""
    d = plant.rhs(s, u)
    if w is not None:
        d = d + plant.disturbance_rhs(s, plant.saturate(u), w)
    if dx is not None:
        d = d + dx
    return d


def plant_kernel(block, ctx):
    """The true plant: its state ``X`` (n, B) in place, the held input ``U``; ``None`` when a part cannot be
    traced or the plant's parameters switch during the run."""
    plant, applied = block.plant, block.applied
    if block.switches or (applied is not None and applied.plants):
        return None
    base = plant_kernels(plant, warn=False)
    if base is None:
        return None
    n, m = plant.n_states, plant.n_inputs
    q, gain, arrays = 0, False, {}
    parts = {"rhs": base.parts["rhs"], "proj": base.parts["proj"], "out": base.parts["out"]}
    if applied is not None and not applied.empty:
        nw = 0 if applied.w is None else applied.w.shape[-1]
        nd = 0 if applied.dx is None else applied.dx.shape[-1]

        def rate(s, v):
            return _disturbed_rate(plant, s, v[:m], v[m:m + nw] if nw else None, v[m + nw:] if nd else None)

        dist = disturbed_loop(plant, rate, nw + nd, applied.gain is not None, key=(nw, nd, _disturbed_rate))
        if dist is None:
            return None
        parts["rhs"], q, gain = dist.parts["rhs"], nw + nd, applied.gain is not None
        B = ctx.n_runs
        tm = lambda a: np.ascontiguousarray(np.swapaxes(np.broadcast_to(a, (B,) + a.shape[-2:]), 0, 1))  # noqa: E731
        if gain:
            arrays["pl_G"] = tm(applied.gain)
        if q:
            arrays["pl_E"] = np.concatenate([tm(a) for a in (applied.w, applied.dx) if a is not None], axis=-1)
    arrays.update({"pl_X": np.array(np.transpose(block.state0), dtype=float, order="C"),  # a copy: advanced in place
                   "pl_U": np.empty((m + q, ctx.n_runs)), "c_rhs": parts["rhs"].consts,
                   "c_proj": parts["proj"].consts, "c_out": parts["out"].consts})
    key = ("plant", gain) + ((0, 0) if applied is None or applied.empty else (nw, nd))
    return Kernel(arrays=arrays, **_lines(base, key, lambda: _plant_lines(parts, n, m, q, gain)))


def _lines(owner, key, build):
    """The kernel's lines, generated once per traced parts (kept on ``owner``, the plant's cached kernels): a
    loop of one run is built in a millisecond."""
    cache = owner.__dict__.setdefault("_kernel_lines", {})
    if key not in cache:
        cache[key] = build()
    return cache[key]


def _plant_lines(parts, n, m, q, gain):
    held = "pl_U[{i}, b] = " + signal("u_p", "{i}") + (" * pl_G[k, b, {i}]" if gain else "")
    return dict(
        setup=_consts(parts, I4),
        sample=_each(n, signal("state", "{i}") + " = pl_X[{i}, b]", I12) +
        _emit(parts["out"], {"x": signal("state")}, "c_out_{}", signal("y_true"), "o", I12),
        update=_each(m, held, I12) + "".join(f"{I12}pl_U[{m + j}, b] = pl_E[k, b, {j}]\n" for j in range(q)),
        substep=_each(n, "x_{i} = pl_X[{i}, b]", I16) + _each(m + q, "up_{i} = pl_U[{i}, b]", I16) +
        _rk4_block(parts["rhs"], parts["proj"], n, "up_{}", I16, "r", local=True) +
        _each(n, "pl_X[{i}, b] = x_{i}", I16))


def sensor_kernel(block, ctx):
    """``y_m = y_true (+ noise[k, b])`` (one source with and without noise: ``sn_noise`` of no samples)."""
    p = ctx.plant.n_outputs
    noise = np.zeros((0, ctx.n_runs, p)) if block.noise is None else np.ascontiguousarray(block.noise, dtype=float)
    y, yt = signal("y_m", "{i}"), signal("y_true", "{i}")
    return Kernel(arrays={"sn_noise": noise}, setup=f"{I4}sn_noisy = sn_noise.shape[0] > 0\n",
                  sample=f"{I12}if sn_noisy:\n" + _each(p, f"{y} = {yt} + sn_noise[k, b, {{i}}]", I16) +
                  f"{I12}else:\n" + _each(p, f"{y} = {yt}", I16))


def attack_kernel(block, ctx):
    """An open-loop attack's signal computed ahead (the same for every run); any other attack's own kernel
    (:meth:`~rzda_compare.attacks.Attack.kernel`), or ``None``."""
    if block.ahead is None:
        return block.attack.kernel(ctx)
    m = ctx.plant.n_inputs
    if block.ahead_beta is not None or block.ahead.strides[1] != 0:  # per run: a population of signal attacks
        arrays = {"at_alpha": np.ascontiguousarray(block.ahead, dtype=float)}
        sample = _each(m, signal("alpha", "{i}") + " = at_alpha[k, b, {i}]", I12)
        if block.sensors:
            if block.ahead_beta is None:
                return None
            arrays["at_beta"] = np.ascontiguousarray(block.ahead_beta, dtype=float)
            sample += _each(ctx.plant.n_outputs, signal("beta", "{i}") + " = at_beta[k, b, {i}]", I12)
        return Kernel(arrays=arrays, sample=sample)
    if block.sensors:
        return None
    ahead = np.ascontiguousarray(block.ahead[:, 0, :], dtype=float)  # open loop: one signal for every run
    return Kernel(arrays={"at_alpha": ahead}, step=_each(m, "at_a_{i} = at_alpha[k, {i}]", I8),
                  sample=_each(m, signal("alpha", "{i}") + " = at_a_{i}", I12))


def controller_kernel(block, ctx):
    """The controller's law kernel (:meth:`~rzda_compare.control.Controller.law_kernel`) on ``e = r - y``, with
    its feedforward of the reference computed ahead; ``None`` without a law kernel."""
    ctrl, p = block.controller, ctx.plant.n_outputs
    law = ctrl.law_kernel(block.Ts)
    if law is None or ctx.r is None or getattr(law, "p", law.m) != p or law.m != ctx.plant.n_inputs:
        return None
    m, nc = law.m, law.n_state
    c0 = np.asarray(block.c0, float).reshape(ctx.n_runs, nc)
    return Kernel(
        arrays={"ct_C": np.array(c0.T, order="C"), "ct_uff": np.ascontiguousarray(ctrl.u_ff_sequence(ctx.r)),
                "ct_law": np.asarray(law.consts, float)},
        setup=law.load("ct_law", I4), step=_each(m, "ct_f_{i} = ct_uff[k, {i}]", I8),
        sample=_each(p, "ct_e_{i} = " + signal("r", "{i}") + " - " + signal("y", "{i}"), I12) +
        _each(nc, "ct_c_{i} = ct_C[{i}, b]", I12) +
        law.output(signal("u_c"), "ct_f_{}", "ct_e_{}", "ct_c_{}", I12) +
        law.update("ct_C[{}, b]", "ct_e_{}", "ct_c_{}", I12))


def saturation_kernel(block, ctx):
    """``u_p = sat(u_cmd)``, the plant's saturation traced."""
    base = plant_kernels(block.plant, warn=False)
    if base is None:
        return None
    sat = base.parts["sat"]
    return Kernel(arrays={"c_sat": sat.consts}, **_lines(base, ("saturation",), lambda: dict(
        setup=_consts({"sat": sat}, I4),
        sample=_emit(sat, {"u": signal("u_cmd")}, "c_sat_{}", signal("u_p"), "v", I12))))
