"""The paper's figure types for one scenario: outputs and inputs, residuals, the zero dynamics, the
recovery signal, the cases of a sweep, and the recovery indices."""

from __future__ import annotations

import numpy as np

from .. import style
from ..style import run_kind_name, run_kind_style
from .page import (
    _clip_to,
    _unit,
    mark_event,
    new_page,
    page_legend,
    plot_attack_window,
    plot_limits,
    plot_residual_band,
    plot_run_kinds,
)


def fig_scenario_outputs(traces, title, onset, end, *, names=None, clip=(), u_limits=None, subtitle=""):
    """Measured outputs against the reference (left) and the plant inputs with their limits (right).

    ``clip``: run kinds that must not set the axes (a failed recovery); ``u_limits = (lo, hi)`` per input.
    """
    first = next(iter(traces.values()))
    p, m = first.y.shape[2], first.u_p.shape[2]
    rows = max(p, m)
    fig, axes = new_page(rows, 2, title=f"{title}: outputs and plant inputs", subtitle=subtitle, sharex=True,
                         top=0.8)
    outs, ins = first.names.get("outputs", []), first.names.get("inputs", [])
    for j in range(p):
        ax = axes[j, 0]
        ax.plot(first.t, first.r[:, j], color=style.EVENT_COLORS["reference"], ls=(0, (6, 3)), lw=1.0,
                label="reference")
        att = traces.get("attacked")
        noisy = att is not None and not np.allclose(att.y[0, :, j], att.x[0, :, j])
        # a sensor attack (beta) changes what the controller and the detectors see: drawn in colour, beside the truth
        spoofed = att is not None and getattr(att, "beta", None) is not None and bool(np.any(att.beta[0, :, j]))
        if noisy:  # the sensors' noise would hide the runs: draw the true outputs, one measured run behind them
            ax.plot(att.t, att.y[0, :, j], color=style.EVENT_COLORS["alpha"] if spoofed else "0.75",
                    lw=0.7 if spoofed else 0.5, zorder=1,
                    label="measured, attacked run: what the controller sees (sensor attack)" if spoofed
                    else "measured, attacked run")
        plot_run_kinds(ax, first.t, {k: (tr.x if noisy else tr.y)[0, :, j] for k, tr in traces.items()},
                       names=names, clip=clip)
        y_mc = att.extra.get("y_model") if att is not None else None
        if y_mc is not None and np.isfinite(y_mc).any():
            ax.plot(att.t, y_mc[0, :, j], color=style.EVENT_COLORS["model"], ls=":", lw=1.2,
                    label="nominal model in the detector, attacked run")
        n = outs[j] if j < len(outs) else f"y{j + 1}"
        ax.set_ylabel(style.signal_label(n, _unit(first, n), "true output" if noisy else "measured"))
        plot_attack_window(ax, onset, end)
    for j in range(m):
        ax = axes[j, 1]
        plot_run_kinds(ax, first.t, {k: tr.u_p[0, :, j] for k, tr in traces.items()}, names=names)
        if u_limits is not None:
            plot_limits(ax, u_limits[0][j], u_limits[1][j])
        n = ins[j] if j < len(ins) else f"u{j + 1}"
        ax.set_ylabel(style.signal_label(n, _unit(first, n), "plant input"))
        plot_attack_window(ax, onset, end)
    for i in range(rows):
        for k in range(2):
            if (k == 0 and i >= p) or (k == 1 and i >= m):
                axes[i, k].set_visible(False)
        axes[-1, 0].set_xlabel("time [s]")
        axes[-1, 1].set_xlabel("time [s]")
    page_legend(fig, axes)
    return fig


def fig_residuals(traces, title, onset, end, *, band=None, alarm=None, twin_alarm=None, subtitle=""):
    """The in-loop residual with its alarm band and the alarm instant (top), the residual minus the attack
    and the attack (bottom), per channel.

    ``band = (t0, mean, thr)`` with ``mean``/``thr`` per channel; ``alarm``: time of the alarm [s] or ``None``;
    ``twin_alarm``: time of the attack-free twin run's first alarm [s] (``None`` or ``nan``: it does not alarm).
    """
    tr = traces["attacked"]
    n = tr.residual.shape[2]
    fig, axes = new_page(2, n, title=f"{title}: residuals of the paper's detector", subtitle=subtitle, sharex=True,
                         top=0.8)
    ins = tr.names.get("inputs", [])
    for j in range(n):
        unit = _unit(tr, ins[j]) if j < len(ins) else ""
        ax = axes[0, j]
        if "normal" in traces:
            s = run_kind_style("normal")
            ax.plot(traces["normal"].t, traces["normal"].residual[0, :, j], color=s["color"], lw=1.0, label=s["name"])
        s = run_kind_style("attacked")
        ax.plot(tr.t, tr.residual[0, :, j], color=s["color"], lw=1.0, label="attacked")
        if band is not None:
            plot_residual_band(ax, band[0], tr.t[-1], band[1][j], band[2][j])
        if alarm is not None and np.isfinite(alarm):
            mark_event(ax, alarm, f"alarm at {alarm:.1f} s ({alarm - onset:.1f} s after onset)")
        if twin_alarm is not None and np.isfinite(twin_alarm):
            mark_event(ax, twin_alarm, f"attack-free twin's alarm at {twin_alarm:.1f} s", color="0.35", ls=":")
        if band is not None and alarm is not None and np.isfinite(alarm):
            _zoom(ax, tr, traces.get("normal"), j, band, alarm, onset)
        ax.set_ylabel(f"residual r{j + 1} = u_p{j + 1} - u_mc{j + 1} [{unit}]")
        plot_attack_window(ax, onset, end)
        ax = axes[1, j]
        ax.plot(tr.t, tr.alpha[0, :, j], color=style.EVENT_COLORS["alpha"], lw=1.0, label="attack alpha")
        ax.plot(tr.t, tr.residual[0, :, j] - tr.alpha[0, :, j], color="#2a6fb0", lw=1.0,
                label="residual minus attack, r - alpha")
        ax.set_ylabel(f"channel {j + 1} [{unit}]")
        ax.set_xlabel("time [s]")
        plot_attack_window(ax, onset, end, label=False)
    page_legend(fig, axes)
    return fig


def _zoom(ax, tr, normal, j, band, alarm, onset):
    """An inset around the alarm where the band is too thin to see on the panel's scale."""
    lo, hi = ax.get_ylim()
    if 2 * band[2][j] > 0.08 * (hi - lo):
        return
    t0, t1 = onset - 0.5 * max(alarm - onset, 10.0), alarm + 0.6 * max(alarm - onset, 10.0)
    sel = (tr.t >= t0) & (tr.t <= t1)
    # the left corner (upper or lower, its title included) that the panel's own traces cross least
    xf = (tr.t - ax.get_xlim()[0]) / np.ptp(ax.get_xlim())
    crossing = []
    for y0, y1 in ((0.58, 0.98), (0.06, 0.46)):
        n = 0
        for r in [tr.residual[0, :, j]] + ([normal.residual[0, :, j]] if normal is not None else []):
            yf = (r - lo) / (hi - lo)
            n += int(np.sum((xf > 0.1) & (xf < 0.48) & (yf > y0) & (yf < y1)))
        crossing.append(n)
    box = (0.12, 0.6, 0.34, 0.32) if crossing[0] <= crossing[1] else (0.12, 0.08, 0.34, 0.32)
    ins = ax.inset_axes(box)
    if normal is not None:
        ins.plot(normal.t[sel], normal.residual[0, sel, j], color=run_kind_style("normal")["color"], lw=0.9)
    ins.plot(tr.t[sel], tr.residual[0, sel, j], color=run_kind_style("attacked")["color"], lw=1.0)
    m, w = band[1][j], band[2][j]
    ins.fill_between([t0, t1], [m - w] * 2, [m + w] * 2, color=style.EVENT_COLORS["threshold"], alpha=0.15, lw=0)
    for v in (m - w, m + w):
        ins.axhline(v, color=style.EVENT_COLORS["threshold"], lw=0.7, ls="--")
    ins.axvline(alarm, color=style.EVENT_COLORS["alarm"], lw=1.0, ls="-.")
    ins.axvline(onset, color="0.4", lw=0.8, ls=":")
    r = tr.residual[0, sel, j]
    span = max(3 * w, float(np.nanmax(np.abs(r - m))) if np.isfinite(r).any() else w)
    ins.set_ylim(m - min(span, 4 * w), m + min(span, 4 * w))
    ins.set_xlim(t0, t1)
    ins.tick_params(labelsize=6)
    ins.set_title("zoom: the alarm", fontsize=7, pad=2)


def _upper_line(ax, name, upper, series, label):
    """The upper limit of signal ``name`` (``upper``: a number or ``{signal: number}``) as a thin dashed line
    where one of ``series`` goes above it inside the axes' limits; the limit, or ``None`` where none is given."""
    top = upper.get(name) if isinstance(upper, dict) else upper
    top = float(top) if top is not None and np.isfinite(top) else None
    if top is not None:
        lo, hi = ax.get_ylim()
        if lo < top < hi and any(np.nanmax(np.asarray(y, float)) > top for y in series):
            ax.axhline(top, color=style.EVENT_COLORS["saturation"], lw=0.7, ls=(0, (4, 3)), label=label)
            ax.set_ylim(lo, hi)
    return top


def fig_zero_and_unmeasured(traces, title, onset, end, *, names=None, clip=(), failure=None, subtitle="",
                            upper=None, upper_label="upper limit"):
    """Zero coordinates (top) and the plant's unmeasured signals (bottom), one line per run kind.

    ``failure = (event, {kind: time})``: where a run left the plant's operating region (four-tank: a tank
    emptied or overflowed), marked on the unmeasured signal that reached its lower limit there, or
    crossed ``upper`` there.  ``upper``: a number, or ``{signal: number}``, the signals' upper limit
    (four-tank: the tank height); on a panel where a run goes above it, a thin dashed line labelled
    ``upper_label`` (not drawn where only an off-scale run, see ``clip``, goes above it).  The trace
    does not carry the plant's parameters, so the caller passes it.
    """
    first = next(iter(traces.values()))
    outs = set(first.names.get("outputs", []))
    hidden = [s for s in first.signals if s not in outs]
    nz = first.z.shape[2]
    n = max(nz, len(hidden), 1)
    fig, axes = new_page(2, n, title=f"{title}: zero dynamics and unmeasured states", subtitle=subtitle,
                         sharex=True, top=0.8)
    zn = first.names.get("zero", [])
    for j in range(nz):
        ax = axes[0, j]
        plot_run_kinds(ax, first.t, {k: tr.z[0, :, j] for k, tr in traces.items()}, names=names, clip=clip)
        name = zn[j] if j < len(zn) else f"z{j + 1}"
        ax.set_ylabel(style.signal_label(name, _unit(first, name), "zero dynamics"))
        plot_attack_window(ax, onset, end)
    for j, name in enumerate(hidden):
        ax = axes[1, j]
        plot_run_kinds(ax, first.t, {k: tr.signals[name][0] for k, tr in traces.items()}, names=names, clip=clip)
        ax.set_ylabel(style.signal_label(name, _unit(first, name), "not measured"))
        plot_attack_window(ax, onset, end, label=False)
        top = _upper_line(ax, name, upper, [tr.signals[name][0] for tr in traces.values()], upper_label)
        if failure is not None:
            event, times = failure
            for kind, te in times.items():
                if not np.isfinite(te) or kind not in traces:
                    continue
                tr = traces[kind]
                i = int(np.clip(np.searchsorted(tr.t, te), 0, tr.t.size - 1))
                y = tr.signals[name][0]
                crossed = top is not None and y[i] > top and (i == 0 or not y[i - 1] > top)
                if crossed or y[i] <= np.nanmin(y) + 1e-2 * max(1e-9, np.nanmax(y) - np.nanmin(y)):
                    lo, hi = ax.get_ylim()  # an off-scale run's failure is marked at the edge it left by
                    ax.plot([te], [min(max(y[i], lo), hi)], marker="X", ms=9, color=style.EVENT_COLORS["empty"],
                            ls="none",
                            clip_on=False, zorder=6,
                            label=f"cross: {event} (times in the caption)")
    for j in range(n):
        axes[1, j].set_xlabel("time [s]")
        for i, count in ((0, nz), (1, len(hidden))):
            if j >= count:
                axes[i, j].set_visible(False)
    page_legend(fig, axes)
    return fig


def fig_recovery_signal(traces, title, onset, end, *, names=None, subtitle=""):
    """Each mitigator's output (its correction) against the attack ``alpha``, one row per mitigator, each
    row on its own scale (a recovery that fails cannot squeeze the others)."""
    rec = {k: tr for k, tr in traces.items() if k.startswith("recovery")}
    n = next(iter(traces.values())).alpha.shape[2]
    fig, axes = new_page(max(len(rec), 1), n, title=f"{title}: recovery signal against the attack",
                         subtitle=subtitle, sharex=True, hspace=0.45, top=0.83)
    names = names or {}
    for i, (kind, tr) in enumerate(rec.items()):
        s = run_kind_style(kind)
        ins = tr.names.get("inputs", [])
        for j in range(n):
            ax = axes[i, j]
            unit = _unit(tr, ins[j]) if j < len(ins) else ""
            ax.plot(tr.t, tr.alpha[0, :, j], color=style.EVENT_COLORS["alpha"], lw=1.0, label="attack alpha")
            ax.plot(tr.t, tr.z_r[0, :, j], color=s["color"], ls=s["ls"], lw=1.2,
                    label=f"{names.get(kind, s['name'])}: its output")
            a, z = np.abs(tr.alpha[0, :, j]), np.abs(tr.z_r[0, :, j])
            if np.isfinite(z).any() and np.nanmax(z) > 3 * max(np.nanmax(a), 1e-9):  # it would squeeze alpha
                _clip_to(ax, tr.t, [tr.alpha[0, :, j]], {kind: tr.z_r[0, :, j]})
            ax.set_ylabel(f"channel {j + 1} [{unit}]")
            ax.set_title(names.get(kind, s["name"]), fontsize=9, loc="left")
            plot_attack_window(ax, onset, end, label=i == 0 and j == 0)
    for j in range(n):
        axes[-1, j].set_xlabel("time [s]")
    page_legend(fig, axes, y=0.9)
    return fig


def fig_cases(traces_by_case, labels, title, onset, end, *, names=None, subtitle="", upper=None,
              upper_label="upper limit"):
    """Every case of a swept scenario on one page: zero coordinates (top) and unmeasured signals (bottom).

    A run kind whose trace is the same in every case is drawn once; one that differs is drawn per case in
    its colour with a line style per case, labelled by ``labels[case]``.  ``upper``: the unmeasured signals'
    upper limit, drawn where a run goes above it (as :func:`fig_zero_and_unmeasured`).
    """
    names = names or {}
    cases = sorted(traces_by_case)
    first = traces_by_case[cases[0]]
    any_tr = next(iter(first.values()))
    outs = set(any_tr.names.get("outputs", []))
    hidden = [s for s in any_tr.signals if s not in outs]
    nz = any_tr.z.shape[2]
    n = max(nz, len(hidden), 1)
    fig, axes = new_page(2, n, title=f"{title}: all {len(cases)} cases", subtitle=subtitle, sharex=True, top=0.8)
    dashes = ("-", "--", ":", "-.", (0, (1, 1)), (0, (5, 1)))

    def same(kind):
        ref = first[kind].z[0]
        return all(kind in traces_by_case[c] and traces_by_case[c][kind].z[0].shape == ref.shape
                   and np.allclose(traces_by_case[c][kind].z[0], ref, equal_nan=True) for c in cases)

    for kind in first:
        s = run_kind_style(kind)
        each = [cases[0]] if same(kind) else cases
        for k, c in enumerate(each):
            tr = traces_by_case[c].get(kind)
            if tr is None:
                continue
            others = [d for d in dashes if d != s["ls"]]
            ls = s["ls"] if k == 0 else others[(k - 1) % len(others)]
            lab = names.get(kind, s["name"]) + ("" if len(each) == 1 else f", {labels.get(c, c)}")
            for j in range(nz):
                axes[0, j].plot(tr.t, tr.z[0, :, j], color=s["color"], ls=ls, lw=1.1, label=lab)
            for j, name in enumerate(hidden):
                axes[1, j].plot(tr.t, tr.signals[name][0], color=s["color"], ls=ls, lw=1.1, label=lab)
    zn = any_tr.names.get("zero", [])
    for j in range(n):
        for i, count in ((0, nz), (1, len(hidden))):
            ax = axes[i, j]
            if j >= count:
                ax.set_visible(False)
                continue
            plot_attack_window(ax, onset, end, label=i == 0 and j == 0)
            name = (zn[j] if j < len(zn) else f"z{j + 1}") if i == 0 else hidden[j]
            if i == 1:
                _upper_line(ax, name, upper, [tr.signals[name][0] for trs in traces_by_case.values()
                                              for tr in trs.values()], upper_label)
            ax.set_ylabel(style.signal_label(name, _unit(any_tr, name), "zero dynamics" if i == 0 else "not measured"))
        axes[1, j].set_xlabel("time [s]")
    page_legend(fig, axes, ncol=3)
    return fig


def fig_mitigation(scenario, title, claims=None, *, names=None, case_labels=None, subtitle="", xmax=None):
    """Attack success rate gamma per recovery (and case), on linear axes with the paper's values.

    One row per case and recovery; a filled dot for the whole run, a hollow one for the attack window,
    each with its 95 % bootstrap interval over runs when there are several runs.  The right panel spans
    0 to past 1 (a value beyond it is drawn at its edge with a triangle and its number); where some values
    are small, the left panel zooms on them.  The paper's values are vertical black lines on both.
    """
    from ..stats import mean_interval

    names = names or {}
    rec = scenario[scenario["kind"].astype(str).str.startswith("recovery")]
    claims = claims or {}
    paper = [v for k, v in claims.items() if k.startswith("gamma")]
    cases = list(dict.fromkeys(rec["case"])) if "case" in rec else [None]
    rows = []
    for case in cases:
        g = rec if case is None else rec[rec["case"] == case]
        for kind, h in g.groupby("kind", sort=False):
            label = names.get(kind, run_kind_name(kind))
            if case_labels and case in case_labels and len(cases) > 1:
                label = f"{label}\n{case_labels[case]}"
            vals = {}
            for col in ("gamma", "gamma_attack_window"):
                x = h[col].to_numpy(float)
                x = x[np.isfinite(x)]
                vals[col] = (x.mean() if x.size else np.nan, *mean_interval(x), x.size)
            rows.append((kind, label, vals))
    top = xmax or max([1.2] + [1.15 * p for p in paper])
    finite = [v[0] for _, _, vals in rows for v in vals.values() if np.isfinite(v[0])]
    small = [v for v in finite if v < 0.1 * top]
    zoom = max(small) * 1.35 if small and max(small) > 0 else None
    fig, axes = new_page(1, 2 if zoom else 1, title=f"{title}: attack success rate gamma per recovery",
                         subtitle=subtitle, left=0.24, bottom=0.26, wspace=0.08, sharey=True,
                         width_ratios=[1, 2] if zoom else None)
    panels = [(axes[0, 0], zoom), (axes[0, 1], top)] if zoom else [(axes[0, 0], top)]
    for ax, edge in panels:
        for i, (kind, _, vals) in enumerate(rows):
            s = run_kind_style(kind)
            for col, dy, face in (("gamma", -0.12, s["color"]), ("gamma_attack_window", 0.12, "white")):
                v, lo, hi, n = vals[col]
                if not np.isfinite(v):
                    continue
                y = i + dy
                if v > edge:
                    ax.plot([edge], [y], marker=">", ms=8, mfc=face, mec=s["color"], mew=1.5, clip_on=False,
                            ls="none")
                    if edge == top:
                        ax.text(edge * 0.985, y, f"{v:.3g} (off scale)", ha="right", va="center", fontsize=7.5)
                    continue
                if np.isfinite(lo):
                    ax.plot([lo, min(hi, edge)], [y, y], color=s["color"], lw=1.6)
                ax.plot([v], [y], marker="o", ms=7, mfc=face, mec=s["color"], mew=1.5, ls="none")
                ax.text(v + 0.012 * edge, y, f"{v:.3g}", ha="left", va="center", fontsize=7.5)
        per_label = {k.removeprefix("gamma_"): v for k, v in claims.items() if k.startswith("gamma_")}
        if "gamma" in claims:
            ax.axvline(claims["gamma"], color=style.EVENT_COLORS["paper"], ls=(0, (5, 3)), lw=1.2,
                       label=f"paper{', the other recoveries' if per_label else ''}: {claims['gamma']:g}")
        for label, v in per_label.items():  # claims.gamma_<label>: the paper's value for one recovery
            ax.axvline(v, color=style.EVENT_COLORS["paper"], ls=":", lw=1.6,
                       label=f"paper, {style.run_kind_name(f'recovery_{label}')}: {v:g}")
        if edge >= 1.0 and 1.0 not in paper:
            ax.axvline(1.0, color="0.5", lw=0.8, label="1 = as bad as no recovery")
        ax.set_xlim(-0.02 * edge, edge)
        ax.grid(axis="y", visible=False)
    ax0 = axes[0, 0]
    ax0.plot([], [], marker="o", color="0.3", ls="none", label="gamma over the whole run")
    ax0.plot([], [], marker="o", mfc="white", mec="0.3", ls="none", label="gamma over the attack window")
    ax0.set_yticks(range(len(rows)), [r[1] for r in rows])
    ax0.set_ylim(len(rows) - 0.5, -0.6)
    if zoom:
        ax0.set_title(f"zoom: 0 to {zoom:.2g}", fontsize=9)
        axes[0, 1].set_title("full range", fontsize=9)
    fig.supxlabel("attack success rate gamma = ||z_r - z_n|| / ||z_a - z_n|| [-] (0: the attack undone; "
                  "1: no better than no recovery)", y=0.2, fontsize=9)
    page_legend(fig, [a for a, _ in panels], ncol=5, y=0.16)
    return fig
