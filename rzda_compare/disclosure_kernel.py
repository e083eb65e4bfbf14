"""The compiled kernel of the filtered disclosure ZDA's linear form
(:class:`~rzda_compare.filtered_disclosure.FilteredDisclosureZDA` on a linear model, Park et al.'s construction):
the same operations as its numpy code, in a compiled loop (:class:`~rzda_compare.components.Kernel`).

Per run, at sample ``k``: before the onset the attacker averages the plant input it reads (``u_bar``); at the
onset its output is zero and its filters start at rest for ``(u_bar, y)`` with the copy at ``z*_n - delta0``;
after it, each sample first finishes the last sample's exact step now that ``y`` at its end is known, then
writes ``alpha = C q + Dy y``.  The matrices are those of the numpy path (built once, here); the rest state
is the same linear solve, written as a product with its precomputed inverse, so the two paths agree to
round-off.
"""

from __future__ import annotations

import numpy as np

from .compiled.codegen import _each
from .components.kernel import Kernel, signal

I4, I8, I12, I16 = " " * 4, " " * 8, " " * 12, " " * 16


def _dot(row, names):
    """``(a_0 * x_0 + a_1 * x_1 + ...)`` of the locals ``row`` (coefficient names) and ``names``."""
    terms = [f"{a} * {x}" for a, x in zip(row, names, strict=True)]
    return "(" + " + ".join(terms) + ")" if terms else "0.0"


def _matrix(name, M, arrays, setup):
    """Load matrix ``M`` into locals ``name_i_j`` (through one array argument); returns the names by row."""
    M = np.atleast_2d(np.asarray(M, float))
    arrays[name] = np.ascontiguousarray(M.ravel())
    rows = []
    for i in range(M.shape[0]):
        rows.append([f"{name}_{i}_{j}" for j in range(M.shape[1])])
        setup.extend(f"{I4}{name}_{i}_{j} = {name}[{i * M.shape[1] + j}]\n" for j in range(M.shape[1]))
    return rows


def filtered_disclosure_kernel(attack, ctx):
    """The kernel of ``attack`` (reset; its class's own steps, checked by the caller) in the loop of ``ctx``, or
    ``None`` (its closed-form nonlinear form, a loop without the reference known ahead)."""
    if not attack._linear():
        return None
    if ctx.r is None or "sensors" in attack.resources().writes:
        return None
    st = attack.setup_
    m, p = ctx.plant.n_inputs, ctx.plant.n_outputs
    if m != p or st.model.n_inputs != m:
        return None
    t = np.asarray(ctx.t, float)
    on = np.flatnonzero([attack.active(tk) for tk in t])
    B = ctx.n_runs
    if on.size == 0:  # never active: nothing it writes, nothing it keeps
        return Kernel(sample=_each(m, signal("alpha", "{i}") + " = 0.0", I12))
    k_on = int(on[0])
    k_end = int(on[-1]) + 1
    if not np.all(np.diff(on) == 1):
        return None
    xs = np.asarray(ctx.r[k_on] if attack.x_star is None else attack.x_star, float)
    z_n, delta0 = attack.nf_.z_star(xs), attack._delta0(xs)
    saved = attack.lin_, attack.d0_
    try:
        L = dict(attack._build_linear(xs, None))
    finally:
        attack.lin_, attack.d0_ = saved
    n_z, n = L["n_z"], L["Ad"].shape[0]
    A22, A21, Bv2 = L["A"][n_z:, n_z:], L["A"][n_z:, :n_z], L["B"][n_z:]
    Rv = -np.linalg.solve(A22, Bv2)  # the rest of the filters: Rv (u_bar, y, d0, 1) + Rz
    Rz = -np.linalg.solve(A22, A21 @ z_n) if n_z else np.zeros(n - n_z)
    arrays, setup = {}, []
    mats = {key: _matrix(f"dz_{key}", L[key], arrays, setup) for key in ("Ad", "Bu", "By", "Bs", "Bd", "C", "Dy")}
    b1 = _matrix("dz_B1", L["B1"][:, None], arrays, setup)
    b0 = _matrix("dz_b0", np.asarray(L["b0"], float)[:, None], arrays, setup)
    an = _matrix("dz_An", L["A_n"], arrays, setup)
    rv = _matrix("dz_Rv", Rv, arrays, setup)
    rz = _matrix("dz_Rz", Rz[:, None], arrays, setup)
    start = np.concatenate([z_n - delta0, np.zeros(n - n_z)])  # the copy's part of the state at the onset
    st0 = _matrix("dz_q0", start[:, None], arrays, setup)
    arrays.update({"dz_Q": np.zeros((n, B)), "dz_PU": np.zeros((p, B)), "dz_PY": np.zeros((p, B)),
                   "dz_UB": np.zeros((m, B)), "dz_D0": np.zeros((p, B)),
                   "dz_win": np.array([k_on, k_end], dtype=np.int64),
                   "dz_gain": np.array([st.Ts / attack.observe_window])})
    setup += [f"{I4}dz_on = dz_win[0]\n", f"{I4}dz_end = dz_win[1]\n", f"{I4}dz_g = dz_gain[0]\n"]
    y = [signal("y_m", i) for i in range(p)]
    a = [signal("alpha", i) for i in range(m)]
    up = [signal("u_p", i) for i in range(m)]
    q = [f"dz_Q[{j}, b]" for j in range(n)]
    pu, py = [f"dz_PU[{i}, b]" for i in range(p)], [f"dz_PY[{i}, b]" for i in range(p)]
    d0 = [f"dz_D0[{i}, b]" for i in range(p)]
    dy = [f"dz_dy_{i}" for i in range(p)]
    # the sample phase: finish the pending step, then alpha = C q + Dy y
    step = "".join(f"{I16}{dy[i]} = {y[i]} - {py[i]}\n" for i in range(p))
    step += "".join(f"{I16}dz_n_{j} = {_dot(mats['Ad'][j], q)} + {_dot(mats['Bu'][j], pu)} + "
                    f"{_dot(mats['By'][j], py)} + {_dot(mats['Bs'][j], dy)} + {_dot(mats['Bd'][j], d0)} + "
                    f"{b1[j][0]}\n" for j in range(n))
    step += "".join(f"{I16}{q[j]} = dz_n_{j}\n" for j in range(n))
    step += "".join(f"{I16}{a[i]} = {_dot(mats['C'][i], q)} + {_dot(mats['Dy'][i], y)}\n" for i in range(m))
    sample = (f"{I12}if k <= dz_on or k >= dz_end:\n" + "".join(f"{I16}{a[i]} = 0.0\n" for i in range(m)) +
              f"{I12}else:\n" + step)
    # the update phase: the average before the onset; the rest state at it; the pending sample while active
    v = [f"dz_UB[{i}, b]" for i in range(m)] + y + d0 + ["1.0"]
    update = (f"{I12}if k < dz_on:\n" +
              "".join(f"{I16}dz_UB[{i}, b] = {up[i]} if k == 0 else dz_UB[{i}, b] + dz_g * ({up[i]} - dz_UB[{i}, b])\n"
                      for i in range(m)) +
              f"{I12}elif k == dz_on:\n" +
              ("".join(f"{I16}dz_UB[{i}, b] = {up[i]}\n" for i in range(m)) if k_on == 0 else "") +
              "".join(f"{I16}{d0[i]} = -{b0[i][0]} - {_dot(an[i], [f'dz_UB[{j}, b]' for j in range(m)])}\n"
                      for i in range(p)) +
              "".join(f"{I16}{q[j]} = {st0[j][0]}\n" for j in range(n_z)) +
              "".join(f"{I16}{q[n_z + j]} = {_dot(rv[j], v)} + {rz[j][0]}\n" for j in range(n - n_z)) +
              f"{I12}if k >= dz_on and k < dz_end:\n" +
              "".join(f"{I16}{pu[i]} = {up[i]}\n{I16}{py[i]} = {y[i]}\n" for i in range(p)))
    return Kernel(arrays=arrays, setup="".join(setup), sample=sample, update=update)

