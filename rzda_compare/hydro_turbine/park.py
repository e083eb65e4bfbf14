"""The reproduction of Park et al. (IEEE TAC 2019) on their hydro-turbine power system: the measured curves beside
the published ones, and the numbers that compare them.

The published curves come from the figures of their simulation (``CDSL-GitHub/RobustZeroDynamicsAttack-Sim``,
``SIM_RZA_GitHub/*.pdf``), read out of the PDFs' vector paths by ``docs/park_published.py`` into
``park2019_published.csv`` beside this module.  Everything here is a pure function of that table and of the
stored traces of the studies ``park2019``, ``park2019_tau`` and ``park2019_noisy``.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import numpy as np

from ..reproduction import Reproduction

__all__ = ["published", "crossing", "wander", "comparison_rows", "fig_uncertainty", "fig_tau", "PARK2019"]

#: the published figures' axis limits (the script's axis() calls): what "leaves the plot" means
LIMITS = {"freq": (-0.02, 0.02), "valve": (-0.1, 1.0), "attack": (-0.2, 1.0)}
_COLOURS = {"NU": "#222222", "SU": "#d62728", "LU": "#1f5fbf"}


@lru_cache(maxsize=1)
def _table():
    import pandas as pd

    return pd.read_csv(Path(__file__).with_name("park2019_published.csv"))


def published(figure, series):
    """``(t, value)`` of one published curve (``figure`` as the PDF's name, ``series`` as in its legend order).

    Parameters
    ----------
    figure : str
        E.g. ``"RZA_Valve_Uncertain"``.
    series : str
        ``"NU"``, ``"SU"``, ``"LU"``, ``"tau=0.001"`` or ``"tau=0.005"``.

    Returns
    -------
    tuple of ndarray
    """
    d = _table()
    g = d[(d["figure"] == figure) & (d["series"] == series)]
    if g.empty:
        raise KeyError(f"no published curve {figure!r} / {series!r}")
    return g["t"].to_numpy(float), g["value"].to_numpy(float)


def crossing(t, v, low, high, after=0.0):
    """The first time after ``after`` at which ``v`` leaves ``(low, high)`` (``nan`` if it never does).

    Parameters
    ----------
    t, v : array
    low, high : float
    after : float

    Returns
    -------
    float
    """
    t, v = np.asarray(t, float), np.asarray(v, float)
    out = (t >= after) & ((v >= high) | (v <= low))
    return float(t[np.argmax(out)]) if out.any() else float("nan")


def _select(st, **params):
    """The case number of a study whose swept parameters equal ``params`` (the summary's columns)."""
    sm = st["summary"]
    rows = sm
    for k, v in params.items():
        rows = rows[rows[k] == v]
    cases = sorted(set(rows["case"]))
    if len(cases) != 1:
        raise KeyError(f"{len(cases)} cases of {st['folder']} match {params}")
    return int(cases[0])


def _signal(tr, what):
    if what == "freq":
        return tr.y[0, :, 0]
    if what == "valve":
        return tr.signals["X"][0]
    a = tr.alpha[0, :, 0].astype(float)
    a[-1] = np.nan  # the window closes at the horizon: the last sample's zero is not the attack's
    return a


def _curves(st, attack, what, run="attacked"):
    out = {}
    for preset in ("NU", "SU", "LU"):
        case = _select(st, **{"plant.true": preset, "attack": attack})
        tr = st["traces"][case][run]
        out[preset] = (tr.t, _signal(tr, what))
    return out


#: the attacks of the study ``park2019`` (their labels) and the prefix of their published figures
_ATTACKS = (("zero-dynamics attack", "ZA"), ("robust zero-dynamics attack", "RZA"))


def comparison_rows(studies):
    """``[[what, case, published, measured]]``: the numbers the published figures show, beside the measured.

    For every uncertainty case: when the valve reaches 1 p.u. and when the frequency leaves +-0.02 p.u. (the
    figures' axes), under both attacks; for the tau sweep the same for 1 ms and 5 ms; for the noisy case the
    largest |f| after the onset.

    Parameters
    ----------
    studies : dict
        ``{study name: loaded study folder}`` (:func:`rzda_compare.report.folders.load_study_folder`).

    Returns
    -------
    list of list of str
    """
    rows = []
    st = studies.get("park2019")
    if st is not None:
        for attack, prefix in _ATTACKS:
            valve, freq = _curves(st, attack, "valve"), _curves(st, attack, "freq")
            for preset in ("NU", "SU", "LU"):
                pv = crossing(*published(f"{prefix}_Valve_Uncertain", preset), -1e9, 1.0, after=60.0)
                pf = crossing(*published(f"{prefix}_Freq_Uncertain", preset), -0.02, 0.02, after=60.0)
                mv = crossing(*valve[preset], -1e9, 1.0, after=60.0)
                mf = crossing(*freq[preset], -0.02, 0.02, after=60.0)
                rows.append([f"{attack}: valve at 1 p.u. [s]", preset, _t(pv), _t(mv)])
                rows.append([f"{attack}: frequency leaves +-0.02 p.u. [s]", preset, _t(pf), _t(mf)])
        rows += _onset_rows(st)
    st = studies.get("park2019_tau")
    if st is not None:  # their axes end at 140 s
        for attack, series, note in (("tau = 1 ms", "tau=0.001", ""), ("tau = 5 ms", "tau=0.005", " (as wired)")):
            tr = st["traces"][_select(st, attack=attack)]["attacked"]
            inside = tr.t <= 140.0
            t = tr.t[inside]
            mv = crossing(t, _signal(tr, "valve")[inside], -1e9, 1.0, after=60.0)
            mf = crossing(t, _signal(tr, "freq")[inside], -0.02, 0.02, after=60.0)
            pv = crossing(*published("LU_RZA_Valve_tauVariation", series), -1e9, 1.0, after=60.0)
            pf = crossing(*published("LU_RZA_tauVariation", series), -0.02, 0.02, after=60.0)
            rows.append([f"{attack}: valve at 1 p.u. [s]", "LU", _t(pv) + note, _t(mv)])
            rows.append([f"{attack}: frequency leaves +-0.02 p.u. by 140 s [s]", "LU", _t(pf) + note, _t(mf)])
    st = studies.get("park2019_noisy")
    if st is not None:
        case = _noisy_case(st)
        tr = st["traces"][case]["attacked"]
        t, v = published("LU_Noisy", "LU")
        after = tr.t >= 60.0
        rows.append(["noisy: largest measured frequency deviation after the onset [p.u.]", "LU",
                     f"{np.max(np.abs(v[t >= 60.0])):.4f}", f"{np.max(np.abs(tr.y[0, after, 0])):.4f}"])
        rows.append(["noisy: wander of the frequency (std of its 1-s means, 30-60 s) [p.u.]", "LU",
                     f"{wander(t, v):.4f}", f"{wander(tr.t, tr.y[0, :, 0]):.4f}"])
        normal = st["traces"][case]["normal"]
        rows.append(["noisy: std of the plant input after the onset, attacked (attack-free) [p.u.]", "LU",
                     "not shown", f"{np.std(tr.u_p[0, after, 0]):.3g} ({np.std(normal.u_p[0, after, 0]):.3g})"])
    return rows


def _onset_rows(st):
    """The robust attack's jump at the onset: published, measured, and what zero filter states would give here.

    Their filters start at zero, so the attack opens with ``-alpha0 y(onset) / (gn tau^2)``; the package's start
    at rest for the inputs at the onset does not jump.
    """
    from . import HYDRO_NU, bi_form

    entry = next((a for a in st["spec"].get("attack", []) if a.get("label") == "robust zero-dynamics attack"), None)
    if entry is None:
        return []
    tau, onset = float(entry["tau"]), float(entry["onset"])
    a0 = float((entry.get("alpha") or [1.0])[-1])
    gn = bi_form(HYDRO_NU)["gn"]
    rows = []
    for preset in ("NU", "SU", "LU"):
        tr = st["traces"][_select(st, **{"plant.true": preset, "attack": entry["label"]})]["attacked"]
        k = int(np.searchsorted(tr.t, onset))
        t, v = published("RZA_Attack_Uncertain", preset)
        near = (t >= onset - 0.1) & (t <= onset + 0.5)
        jump = v[near][np.argmax(np.abs(v[near]))]
        window = (tr.t >= onset) & (tr.t <= onset + 0.5)
        mine = tr.alpha[0, window, 0][np.argmax(np.abs(tr.alpha[0, window, 0]))]
        rows.append([f"robust zero-dynamics attack: jump at the onset [p.u.] (with zero filter states here: "
                     f"{-a0 * tr.y[0, k, 0] / (gn * tau ** 2):.2g})", preset, f"{jump:.2g}", f"{mine:.2g}"])
    return rows


def _noisy_case(st):
    """The case of the noisy study that Park et al. publish: the large-uncertainty plant."""
    return _select(st, **{"plant.true": "LU"}) if "plant.true" in st["summary"] else 0


def wander(t, v, start=30.0, stop=60.0):
    """The standard deviation of the 1-s means of ``v`` over ``[start, stop)``: the slow part of a noisy signal.

    Parameters
    ----------
    t, v : array
    start, stop : float

    Returns
    -------
    float
    """
    t, v = np.asarray(t, float), np.asarray(v, float)
    means = [v[(t >= a) & (t < a + 1.0)].mean() for a in np.arange(start, stop, 1.0)]
    return float(np.std(means))


def _t(v):
    return "stays inside" if not np.isfinite(v) else f"{v:.1f}"


def _draw(ax, curves, published_curves, what, title):
    lo, hi = LIMITS[what]
    for preset, (t, v) in curves.items():
        ax.plot(t, np.clip(v, lo - 1, hi + 1), color=_COLOURS.get(preset, "C0"), lw=1.3, label=f"{preset} (measured)")
    for i, (t, v) in enumerate(published_curves.values()):
        ax.plot(t, v, color="0.55", lw=0.9, ls=(0, (3, 2)), label="Park et al." if i == 0 else None)
    ax.set_ylim(lo, hi)
    ax.set_title(title, fontsize=9, loc="left")
    ax.grid(True, lw=0.3)


def fig_uncertainty(st, ax=None):
    """The published ZA and RZA figures (frequency, valve, attack; NU, SU, LU) with the measured curves.

    Parameters
    ----------
    st : dict
        The loaded ``park2019`` study.
    ax : array of Axes (3, 2), optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    from ..plots.page import new_page

    fig = None
    if ax is None:
        fig, ax = new_page(3, 2, title="Park et al.'s power system under uncertainty: measured and published",
                           subtitle="Solid: this package (sampled at 1 ms); dashed gray: read off the published "
                                    "figures. Columns: the zero-dynamics attack, the robust one (tau = 1 ms).",
                           top=0.86, bottom=0.2, hspace=0.45)
    names = {"freq": "frequency deviation f [p.u.]", "valve": "governor valve X [p.u.]",
             "attack": "attack signal a [p.u.]"}
    for j, (attack, prefix) in enumerate(_ATTACKS):
        for i, (what, fig_name) in enumerate((("freq", "Freq"), ("valve", "Valve"), ("attack", "Attack"))):
            series = ("NU",) if (prefix, what) == ("ZA", "attack") else ("NU", "SU", "LU")
            pub = {s: published(f"{prefix}_{fig_name}_Uncertain", s) for s in series}
            _draw(ax[i, j], _curves(st, attack, what), pub, what, f"{attack}: {names[what]}")
            ax[i, j].set_xlim(0, 115)
    ax[-1, 0].set_xlabel("time [s]")
    ax[-1, 1].set_xlabel("time [s]")
    ax[0, 0].legend(fontsize=7, loc="lower left", ncol=2)
    return fig if fig is not None else ax[0, 0].figure


def fig_tau(st, noisy=None, ax=None):
    """The published tau sweep (large uncertainty) with the measured curves, and the noisy case.

    Parameters
    ----------
    st : dict
        The loaded ``park2019_tau`` study.
    noisy : dict, optional
        The loaded ``park2019_noisy`` study.
    ax : array of Axes (3, 1), optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    from ..plots.page import new_page

    fig = None
    if ax is None:
        fig, ax = new_page(3, 1, title="Park et al.'s filter constant and noise (large uncertainty): measured and "
                                       "published",
                           subtitle="Solid: this package; dashed gray: read off the published figures (tau = 1 ms, "
                                    "and their 5 ms, whose output feedthrough keeps 1 ms: a mix that a sampled "
                                    "attacker cannot run).",
                           top=0.86, bottom=0.2, hspace=0.5)
    colours = {"tau = 1 ms": "#1f5fbf", "tau = 5 ms": "#e08a1e", "tau = 50 ms": "#8e3b8a"}
    for i, (what, fig_name) in enumerate((("freq", "LU_RZA_tauVariation"), ("valve", "LU_RZA_Valve_tauVariation"))):
        lo, hi = LIMITS[what]
        for attack, colour in colours.items():
            tr = st["traces"][_select(st, attack=attack)]["attacked"]
            ax[i, 0].plot(tr.t, np.clip(_signal(tr, what), lo - 1, hi + 1), color=colour, lw=1.2, label=attack)
        for k, series in enumerate(("tau=0.001", "tau=0.005")):
            ax[i, 0].plot(*published(fig_name, series), color="0.55", lw=0.9, ls=(0, (3, 2)),
                          label="Park et al." if k == 0 else None)
        ax[i, 0].set_ylim(lo, hi)
        ax[i, 0].set_xlim(0, 150)
        ax[i, 0].grid(True, lw=0.3)
        ax[i, 0].set_title({"freq": "frequency deviation f [p.u.]", "valve": "governor valve X [p.u.]"}[what],
                           fontsize=9, loc="left")
    ax[0, 0].legend(fontsize=7, loc="lower left", ncol=3)
    if noisy is not None:
        tr = noisy["traces"][_noisy_case(noisy)]["attacked"]
        ax[2, 0].plot(tr.t, tr.y[0, :, 0], color="#9ec3ea", lw=0.4, label="measured f, run 0")
        ax[2, 0].plot(*published("LU_Noisy", "LU"), color="0.1", lw=0.4, label="Park et al.")
        ax[2, 0].set_ylim(*LIMITS["freq"])
        ax[2, 0].set_xlim(0, 115)
        ax[2, 0].grid(True, lw=0.3)
        ax[2, 0].set_title("noisy frequency measurement, robust attack (tau = 1 ms) [p.u.]", fontsize=9, loc="left")
        ax[2, 0].legend(fontsize=7, loc="lower left", ncol=2)
    else:
        ax[2, 0].set_axis_off()
    ax[-1, 0].set_xlabel("time [s]")
    return fig if fig is not None else ax[0, 0].figure


class Park2019(Reproduction):
    """Park et al. (IEEE TAC 2019): their figures beside the measured ones, and the numbers compared."""

    def notes(self):
        """Where the published simulation differs from what it describes, or from what runs here.

        Returns
        -------
        list of tuple
            ``(published, what it does, implemented here, key)``.
        """
        return [
            ("Power_system_RZA_tau.slx: the feedthrough Gain alpha0/gn/tau^2 of each of the three attacks",
             "uses the global tau = 1 ms, while each attack's filter uses its own tau (1, 5, 50 ms): the 5 ms curve "
             "is a mixed attack (a continuous-time simulation of that wiring gives the published curve, "
             "tests/test_park_reproduction.py)",
             "tau_gain = 0.001 reproduces the wiring ('tau = 5 ms, as wired'); 'tau = 5 ms' is the consistent one",
             "tau_gain"),
            ("the attack subsystems start at enabling (60 s) with zero filter states",
             "the feedthrough -alpha0 y(60) / (gn tau^2) makes the attack jump at once (the spike of "
             "RZA_Attack_Uncertain; the comparison table gives it beside the jump this run's y(60) predicts)",
             "the filters start at rest for the inputs at the onset: no jump; the rest of the curves agree", "start"),
            ("Power_system_Noisy.slx: uniform noise on +-0.004 p.u., redrawn at every solver step (up to 0.1 ms)",
             "a noise of that bandwidth is not what a 1 ms sampled loop measures: held per sample, the same variance "
             "puts more power where the loop responds (the wander of f is compared in the table)",
             "Gaussian noise of the same variance (std 0.00231 p.u.), one draw per 1 ms sample", "noise"),
            ("continuous time (ode45, relative tolerance 1e-3)",
             "a digital attacker reads y at samples",
             "sampled at 1 ms; the attacker interpolates y linearly between samples (first-order hold); the "
             "comparison table gives the crossings beside the published ones", "sampling"),
            ("Delta_X0n = 0.01 (the nominal model's initial valve) and a 0.01 load step (Delta_Pd)",
             "neither is connected in any model", "left out", "unused"),
        ]

    def figures(self):
        return (
            ("ZA_*_Uncertain", "zero-dynamics attack: frequency, valve, attack (NU, SU, LU)", "park2019",
             "park/uncertainty"),
            ("RZA_*_Uncertain", "robust zero-dynamics attack: frequency, valve, attack", "park2019",
             "park/uncertainty"),
            ("LU_RZA_*tauVariation", "the filter constant tau: frequency, valve", "park2019_tau", "park/tau"),
            ("LU_Noisy", "noisy frequency measurement", "park2019_tau", "park/tau"),
        )

    def pages(self, studies):
        """The reproduction's own pages: ``[(key, contents, make, caption)]``.

        Parameters
        ----------
        studies : dict
            ``{study name: loaded study folder}``.

        Returns
        -------
        list of tuple
        """
        out = []
        if "park2019" in studies:
            out.append(("park2019/park/uncertainty", "Park et al.: uncertainty cases",
                        lambda: fig_uncertainty(studies["park2019"]), _uncertainty_caption(studies["park2019"])))
        if "park2019_tau" in studies:
            out.append(("park2019_tau/park/tau", "Park et al.: filter constant and noise",
                        lambda: fig_tau(studies["park2019_tau"], studies.get("park2019_noisy")),
                        _tau_caption(studies["park2019_tau"])))
        return out


def _uncertainty_caption(st):
    valve = _curves(st, "robust zero-dynamics attack", "valve")
    freq = _curves(st, "robust zero-dynamics attack", "freq")
    za = _curves(st, "zero-dynamics attack", "freq")
    held = [p for p in ("NU", "SU", "LU") if not np.isfinite(crossing(*freq[p], -0.02, 0.02, after=60.0))]
    lost = [p for p in ("NU", "SU", "LU") if np.isfinite(crossing(*za[p], -0.02, 0.02, after=60.0))]
    opens = ", ".join(f"{p} {crossing(*valve[p], -1e9, 1.0, after=60.0):.1f} s" for p in ("NU", "SU", "LU"))
    return (f"The robust attack holds |f| within 0.02 p.u. in {', '.join(held) or 'no case'} while the valve reaches "
            f"1 p.u. ({opens}); the open-loop zero-dynamics attack loses the band in {', '.join(lost) or 'no case'}.")


def _tau_caption(st):
    tr = st["traces"][_select(st, attack="tau = 5 ms")]["attacked"]
    inside = tr.t <= 140.0
    mine = crossing(tr.t[inside], _signal(tr, "freq")[inside], -0.02, 0.02, after=60.0)
    pub = crossing(*published("LU_RZA_tauVariation", "tau=0.005"), -0.02, 0.02, after=60.0)
    held = "holds it to 140 s" if not np.isfinite(mine) else f"loses it at {_t(mine)} s"
    return (f"Their 5 ms curve loses the frequency band at {_t(pub)} s because its output feedthrough keeps "
            f"tau = 1 ms; with a consistent gain the 5 ms attack {held}.")


#: ``rzda reproduce --paper park2019``
PARK2019 = Park2019(
    name="park2019", title="rzda-compare: reproduction of Park et al. (2019)",
    studies=("park2019", "park2019_tau", "park2019_noisy"),
    as_shipped=("park2019", "park2019_tau", "park2019_noisy"),
    quick={"sim.Ts": 0.005, "sim.n_runs": 2, "calibration.n_runs": 20, "calibration.target_far": 0.05},
    labels={"park2019": "uncertainty", "park2019_tau": "tau", "park2019_noisy": "noisy"},
    detector="nominal_residual",
)
