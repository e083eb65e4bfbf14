"""The pages of a detector study beyond its verdict maps: what each piece of information buys, the attack matrix and
the detector-aware attack, and delay against the mean time between false alarms."""

from __future__ import annotations

import numpy as np

from .. import plots
from ..conclusions import information_table, study_changes
from .common import _name, _Page, _true_plant


def _lorden_pages(st):
    """Delay against the mean time between false alarms, worst over the onsets (a study sweeping the onset)."""
    from ..conclusions import lorden_table
    from ..conclusions.lorden import ONSET

    tr, name = st.get("tradeoff"), _name(st)
    if tr is None or ONSET not in tr or tr[ONSET].nunique() < 2:
        return []
    t = lorden_table(tr)
    if not len(t):
        return []
    onsets = ", ".join(f"{v:g}" for v in sorted(tr[ONSET].unique()))
    keys = list(t.attrs.get("conditions", []))
    parts = list(t.groupby(keys, sort=False)) if keys else [((), t)]
    return [_Page(f"{name}/lorden" + (f":{i}" if i else ""), f"{name}: delay against the mean time between false "
                  "alarms" + (f" ({', '.join(f'{k} {v}' for k, v in zip(keys, np.atleast_1d(cond), strict=True))})"
                              if keys else ""),
                  lambda g=g: plots.fig_delay_mtbfa(g, name, subtitle=st["case0"].description),
                  f"Per detector, one point per calibration target: the mean time between false alarms of the "
                  f"attack-free runs (per hour of monitored operation, a Poisson rate from the per-run rate) and "
                  f"the worst, over the onsets {onsets} s, of the mean delay of the runs that had not alarmed before "
                  "the onset: Lorden's worst-case delay (Basseville & Nikiforov 1993, sec. 6.3) with the history "
                  "before the onset searched only as far as the runs' noise goes, so a lower bound. A miss counts "
                  "as the attack's whole window (open marker: some did).") for i, (cond, g) in enumerate(parts)]


def _attack_pages(st):
    """The attack x detector matrix (a study that sweeps ``attack``) and the detector-aware attack's damage under
    each detector (``worst_case.csv`` in the folder: ``rzda worst-case``)."""
    sm, name, pages = st["summary"], _name(st), []
    desc = st["case0"].description
    if "attack" in sm and sm["attack"].nunique() > 1:
        pages.append(_Page(f"{name}/attack_matrix", f"{name}: attack x detector",
                           lambda: plots.fig_attack_matrix(sm, name, subtitle=desc), ""))
    wc = st.get("worst_case")
    if wc is not None and len(wc):
        from ..conclusions import worst_case_table

        unit = _zero_unit(st["case0"])
        t = worst_case_table(wc, sm, st["spec"])
        if len(t):
            pages.append(_Page(f"{name}/worst_case", f"{name}: the detector-aware attack",
                               lambda: plots.fig_worst_case(t, name, unit, subtitle=desc), ""))
    search = st.get("attack_search")
    if search is not None and len(search):
        from ..conclusions.resources import STEALTHY_SHARE, resource_table

        unit = _zero_unit(st["case0"])
        rt = resource_table(search, st["spec"])
        if len(rt):
            cfg = st["spec"].get("attack_search", {})
            pages.append(_Page(
                f"{name}/attack_search", f"{name}: the worst case by the attacker's channels",
                lambda: plots.fig_attack_search(rt, name, unit, subtitle=desc),
                f"A cell: over the legitimate conditions, the largest median damage (the zero dynamics' excursion "
                f"from the attack-free twin while no alarm is attributable) of the attack found by rzda "
                f"attack-search for that detector and those channels, counted where it is stealthy in at least "
                f"{STEALTHY_SHARE:.0%} of the scored runs; 'plant fails' where the plant fails unseen in most runs; "
                f"then the linearised loop's bound over the searched family (<=), or the channels it is blind to. "
                f"Budget {cfg.get('budget', 300)} candidate evaluations of {cfg.get('n_train', 20)} runs per "
                "search. Knowing nothing: the attacker keeps its readings within the noise of the attack-free "
                "ones."))
    return pages


def _zero_unit(spec):
    """The unit of the plant's zero coordinates when they share one (``" cm"``), or ``""``."""
    units = {s.unit for s in _true_plant(spec).zero_signals()}
    return f" {units.pop()}" if len(units) == 1 and "" not in units else ""


def _information_pages(st):
    """One page per calibration policy: what each piece of information buys (a study with a legitimate change
    swept by ``sweep.zip`` and detectors of more than one information set)."""
    sm, name = st["summary"], _name(st)
    if "information" not in sm or sm["information"].nunique() < 2 or not (st["spec"].get("sweep") or {}).get("zip"):
        return []
    info = information_table(sm, study_changes(sm, st["spec"]))
    return [_Page(f"{name}/information:{group}", f"{name}: what each piece of information buys ({group})",
                  lambda group=group: plots.fig_information_table(info, name, group, subtitle=st["case0"].description),
                  "") for group in dict.fromkeys(info["group"])]
